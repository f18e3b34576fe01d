"""Statistics of beat features: mean ± standard error, counts and wave presence.

Over beats (:func:`summarise_beats`, one recording) and over subjects
(:func:`summarise_subjects`, the mean ± SE of the subjects' means, as the paper's Table 2
reports N = 20 subjects). Only valid beats count; a missing wave lowers its presence rate
and is left out of its means (never filled).

Summaries are plain nested dicts, JSON-ready, with SI units in the key names
(``interval_s``, ``amplitude`` in the signal's ``unit``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bcg_nodes.core.analysis import BeatRecord

__all__ = ['MeanSE', 'mean_se', 'summarise_beats', 'summarise_subjects']

SIGNAL_FIELDS = ('scale', 'wrist', 'force')


@dataclass(frozen=True)
class MeanSE:
    """Mean, standard error (SD / sqrt(n)), SD (ddof = 1) and count of finite values."""

    mean: float
    se: float
    sd: float
    n: int

    def as_dict(self) -> dict[str, float | int | None]:
        def clean(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {'mean': clean(self.mean), 'se': clean(self.se), 'sd': clean(self.sd), 'n': self.n}


def mean_se(values: Iterable[float]) -> MeanSE:
    """Mean ± SE of the finite values (NaN for the mean of none; SE NaN for one value)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return MeanSE(math.nan, math.nan, math.nan, 0)
    sd = float(a.std(ddof=1)) if a.size > 1 else math.nan
    return MeanSE(
        float(a.mean()), sd / math.sqrt(a.size) if a.size > 1 else math.nan, sd, int(a.size)
    )


def summarise_beats(records: Sequence[BeatRecord]) -> dict[str, Any]:
    """Per-signal summary of one recording's beats.

    Returns ``{'beats': n, 'valid_beats': m, 'heart_rate_bpm': MeanSE-dict, 'signals':
    {signal: {'unit': .., 'waves': {label: {'presence': f, 'found': k, 'time_s': .., 'amplitude':
    ..}}, 'pairs': {'I-J': {'interval_s': .., 'amplitude': .., 'n': ..}}}}}``.
    """
    valid = [r for r in records if r.valid]
    out: dict[str, Any] = {
        'beats': len(records),
        'valid_beats': len(valid),
        'heart_rate_bpm': mean_se(60.0 / r.duration for r in valid).as_dict(),
        'signals': {},
    }
    for field in SIGNAL_FIELDS:
        results = [getattr(r, field) for r in valid]
        if not results:
            continue
        first = results[0]
        waves = {}
        for i, w in enumerate(first.waves):
            found = [res.waves[i] for res in results if res.waves[i].found]
            waves[w.label] = {
                'presence': len(found) / len(results),
                'found': len(found),
                'time_s': mean_se(x.time_after_onset for x in found).as_dict(),
                'amplitude': mean_se(x.amplitude for x in found).as_dict(),
            }
        pairs = {}
        for i, p in enumerate(first.pairs):
            ok = [res.pairs[i] for res in results if res.pairs[i].valid]
            pairs[f'{p.from_label}-{p.to_label}'] = {
                'interval_s': mean_se(x.interval for x in ok).as_dict(),
                'amplitude': mean_se(x.amplitude for x in ok).as_dict(),
            }
        out['signals'][first.signal] = {'unit': first.unit, 'waves': waves, 'pairs': pairs}
    return out


def summarise_subjects(summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Across subjects: mean ± SE of each subject's mean, and per-wave subject presence.

    ``summaries`` maps a subject id to its :func:`summarise_beats` result. A wave is
    *present* in a subject when it was found in at least half of the subject's valid beats.
    """
    subjects = list(summaries.values())
    out: dict[str, Any] = {'subjects': len(subjects), 'signals': {}}
    signals = sorted({name for s in subjects for name in s['signals']})
    for name in signals:
        rows = [s['signals'][name] for s in subjects if name in s['signals']]
        first = rows[0]
        waves = {}
        for label in first['waves']:
            present = [r['waves'][label]['presence'] >= 0.5 for r in rows]
            waves[label] = {
                'present_in': int(sum(present)),
                'presence': sum(present) / len(rows),
                'time_s': mean_se(_mean(r['waves'][label]['time_s']) for r in rows).as_dict(),
                'amplitude': mean_se(_mean(r['waves'][label]['amplitude']) for r in rows).as_dict(),
            }
        pairs = {}
        for key in first['pairs']:
            pairs[key] = {
                'interval_s': mean_se(_mean(r['pairs'][key]['interval_s']) for r in rows).as_dict(),
                'amplitude': mean_se(_mean(r['pairs'][key]['amplitude']) for r in rows).as_dict(),
            }
        out['signals'][name] = {'unit': first['unit'], 'waves': waves, 'pairs': pairs}
    return out


def _mean(d: Mapping[str, Any]) -> float:
    return math.nan if d['mean'] is None else float(d['mean'])
