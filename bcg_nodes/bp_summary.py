"""What a stream of BP-feature estimates (``bcg_msgs/BpEstimate``) amounts to, for the
replay's summary and the monitor's line (no ROS here).

:func:`estimates_summary` gives plain data in SI units, with the keys of ``bcg estimate BAG
--json``'s summary that apply to a live stream (``beats``, ``valid_beats``,
``invalid_reasons``, per estimate ``unit``, ``valid``, ``calibrated``, ``mean``);
:func:`summary_lines` and :func:`estimate_line` render it in display units (PWV m/s, PTT ms,
pressures mmHg: :data:`SHOWN`, which the BP figures use too). Estimates are core
``bp_estimator.BpEstimate`` records or messages of either flavour (same field names).
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from bcg_nodes.core.bp_estimator import ESTIMATES
from bcg_nodes.core.units import pa_to_mmhg

__all__ = ['SHOWN', 'estimate_line', 'estimates_summary', 'shown', 'summary_lines']

SHOWN: dict[str, tuple[str, str]] = {
    'pwv': ('PWV', 'm/s'),
    'ptt': ('PTT', 'ms'),
    'pp': ('PP', 'mmHg'),
    'ppa': ('PPA', ''),
    'dbp': ('DBP', 'mmHg'),
    'mbp': ('MBP', 'mmHg'),
    'sbp': ('SBP', 'mmHg'),
}
"""Per estimate: its label and display unit."""
_NUMBER = re.compile(r'-?\d+(?:\.\d+)?(?:e[-+]?\d+)?')
"""A number in a reason: tallied as ``#`` (every 'Mahalanobis distance # beyond #' is one)."""


def shown(name: str, values: Any) -> np.ndarray:
    """SI values of an estimate in its display unit (:data:`SHOWN`)."""
    v = np.asarray(values, dtype=float)
    unit = SHOWN[name][1]
    if unit == 'mmHg':
        return pa_to_mmhg(v)
    return v * 1e3 if unit == 'ms' else v


def estimates_summary(estimates: Sequence[Any]) -> dict[str, Any]:
    """Counts and per-beat means of estimates (SI; ``mean`` None when none is valid).

    Keys: ``beats``, ``valid_beats``, ``invalid_reasons`` (reason -> beats, the 5 most
    common, numbers in a reason as ``#``), ``estimates`` (per name in
    ``bp_estimator.ESTIMATES``: ``unit``, ``valid``, ``calibrated``, ``mean``).
    """
    reasons = Counter(_NUMBER.sub('#', str(e.invalid_reason)) for e in estimates if not e.valid)
    out: dict[str, Any] = {
        'beats': len(estimates),
        'valid_beats': sum(bool(e.valid) for e in estimates),
        'invalid_reasons': dict(reasons.most_common(5)),
        'estimates': {},
    }
    for name, unit in ESTIMATES.items():
        values = [getattr(e, name) for e in estimates]
        ok = [float(v.value) for v in values if v.valid]
        out['estimates'][name] = {
            'unit': unit,
            'valid': len(ok),
            'calibrated': sum(bool(v.valid and v.calibrated) for v in values),
            'mean': math.fsum(ok) / len(ok) if ok else None,
        }
    return out


def summary_lines(summary: dict[str, Any], title: str) -> list[str]:
    """:func:`estimates_summary` as text lines: ``title: N beats (K valid)``, then per
    estimate with a valid value its per-beat mean in its display unit and its counts, then
    the invalid beats' reasons."""
    lines = [f'{title}: {summary["beats"]} beats ({summary["valid_beats"]} valid)']
    for name, s in summary['estimates'].items():
        if not s['valid']:
            continue
        label, unit = SHOWN[name]
        head = f'{label} ({unit})' if unit else label
        lines.append(
            f'  {head:<12} mean {float(shown(name, s["mean"])):>8.2f}   valid {s["valid"]:>5}   '
            f'calibrated {s["calibrated"]:>5}'
        )
    not_in = [SHOWN[n][0] for n, s in summary['estimates'].items() if not s['valid']]
    if not_in:
        lines.append(f'  no valid value: {", ".join(not_in)}')
    for why, n in summary['invalid_reasons'].items():
        lines.append(f'  invalid ({n} beats): {why}')
    return lines


def estimate_line(estimate: Any, names: Sequence[str] = ('pwv', 'pp', 'dbp', 'sbp')) -> str:
    """One estimate in one line: ``beat 12: PWV 7.41 m/s, PP 40.2 mmHg*, ...`` (``*``
    calibrated; an estimate not valid is left out), or ``beat 12 invalid: REASON``."""
    if not estimate.valid:
        return f'beat {int(estimate.beat_index)} invalid: {estimate.invalid_reason}'
    parts = []
    for name in names:
        v = getattr(estimate, name)
        if v.valid:
            label, unit = SHOWN[name]
            mark = '*' if v.calibrated else ''
            value = float(shown(name, float(v.value)))
            parts.append(f'{label} {value:.2f}{" " + unit if unit else ""}{mark}')
    return f'beat {int(estimate.beat_index)}: {", ".join(parts)}'
