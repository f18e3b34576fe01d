"""Statistics of beat features: mean, SD, SE, median and quartiles, counts, wave presence,
and the reasons beats were invalid.

Over beats (:func:`summarise_beats`, one recording) and over subjects
(:func:`summarise_subjects`, the mean ± SE of the subjects' means, as the paper's Table 2
reports N = 20 subjects). Only valid beats count; a missing wave lowers its presence rate
and is left out of its statistics (never filled). Signals come in one order,
:data:`~bcg_nodes.core.beat_table.SIGNAL_FIELDS` (scale, wrist, force), in every summary.

Each statistic is a :class:`Description` dict, ``{'mean', 'sd', 'se', 'median', 'q1', 'q3',
'n'}``: mean, standard deviation (ddof = 1), standard error SD / sqrt(n), median and the
quartiles (numpy's linear interpolation, as ``pandas.describe``) of the n finite values;
None where undefined (no values; SD and SE of one value). Summaries are plain nested dicts,
JSON-ready, with SI units in the key names (``interval_s``, ``time_s``, ``amplitude`` in the
signal's ``unit``, ``heart_rate_bpm``). Invalid beats are tallied by the kind of their
reason (:func:`reason_kind`: the reason with its numbers written ``#``), each of a beat's
``'; '``-joined reasons once.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.beat_table import SIGNAL_FIELDS
from bcg_nodes.core.waves import SIGNALS

__all__ = [
    'Description',
    'MeanSE',
    'describe',
    'mean_se',
    'reason_kind',
    'reason_tally',
    'split_reasons',
    'summarise_beats',
    'summarise_subjects',
]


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


@dataclass(frozen=True)
class Description:
    """Mean, SD (ddof = 1), SE (SD / sqrt(n)), median, quartiles q1 and q3, and the count n
    of the finite values; NaN where undefined."""

    mean: float
    sd: float
    se: float
    median: float
    q1: float
    q3: float
    n: int

    def as_dict(self) -> dict[str, float | int | None]:
        """``{'mean', 'sd', 'se', 'median', 'q1', 'q3', 'n'}``, None for NaN."""
        values = (self.mean, self.sd, self.se, self.median, self.q1, self.q3)
        names = ('mean', 'sd', 'se', 'median', 'q1', 'q3')
        out: dict[str, float | int | None] = {
            k: float(v) if math.isfinite(v) else None for k, v in zip(names, values)
        }
        out['n'] = self.n
        return out


def describe(values: Iterable[float]) -> Description:
    """:class:`Description` of the finite values (None values are skipped too)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    m = mean_se(a)
    q1, median, q3 = np.percentile(a, [25, 50, 75]) if a.size else (math.nan,) * 3
    return Description(m.mean, m.sd, m.se, float(median), float(q1), float(q3), m.n)


_NUMBER = re.compile(r'\d+(?:\.\d+)?(?:e[-+]?\d+)?')


def reason_kind(reason: str) -> str:
    """A reason with its numbers (sample indices, durations ...) written ``#``, so that the
    beats invalid for the same rule count together: ``'gap in the limb stream at samples
    6000-6500'`` -> ``'gap in the limb stream at samples #-#'``."""
    return _NUMBER.sub('#', reason.strip())


def reason_tally(records: Iterable[Any]) -> dict[str, int]:
    """Invalid beats per reason kind (:func:`reason_kind`), most frequent first (ties by
    name). A beat with several ``'; '``-joined reasons (:func:`split_reasons`) counts once
    under each, so the counts may add up to more than the invalid beats."""
    counts: Counter[str] = Counter()
    for r in records:
        if not r.valid:
            kinds = {reason_kind(part) for part in split_reasons(str(r.invalid_reason))} - {''}
            counts.update(kinds or {'(no reason given)'})
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def split_reasons(text: str) -> list[str]:
    """A beat's ``invalid_reason`` into its reasons: split at the ``'; '`` that join them,
    not at one inside parentheses (``'limb BCG settling after ... (the body filter restarts
    at rest; 3 s)'`` is one reason)."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += {'(': 1, ')': -1}.get(ch, 0)
        if depth == 0 and text.startswith('; ', i):
            parts.append(text[start:i])
            start = i + 2
    return [*parts, text[start:]]


def summarise_beats(records: Sequence[BeatRecord]) -> dict[str, Any]:
    """Per-signal summary of one recording's beats.

    ``records`` are BeatRecords or BeatFeatures messages (the same fields). Returns
    ``{'beats': n, 'valid_beats': m, 'invalid_reasons': {kind: count}, 'heart_rate_bpm': D,
    'signals': {signal: {'unit': .., 'waves': {label: {'presence': f, 'found': k, 'time_s':
    D, 'amplitude': D}}, 'pairs': {'I-J': {'interval_s': D, 'amplitude': D}}}}}``, each ``D``
    a :class:`Description` dict over the valid beats (:func:`reason_tally` for the reasons).
    """
    valid = [r for r in records if r.valid]
    out: dict[str, Any] = {
        'beats': len(records),
        'valid_beats': len(valid),
        'invalid_reasons': reason_tally(records),
        'heart_rate_bpm': describe(60.0 / r.duration for r in valid).as_dict(),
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
                'time_s': describe(x.time_after_onset for x in found).as_dict(),
                'amplitude': describe(x.amplitude for x in found).as_dict(),
            }
        pairs = {}
        for i, p in enumerate(first.pairs):
            ok = [res.pairs[i] for res in results if res.pairs[i].valid]
            pairs[f'{p.from_label}-{p.to_label}'] = {
                'interval_s': describe(x.interval for x in ok).as_dict(),
                'amplitude': describe(x.amplitude for x in ok).as_dict(),
            }
        out['signals'][first.signal] = {'unit': first.unit, 'waves': waves, 'pairs': pairs}
    return out


def summarise_subjects(summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Across subjects: mean ± SE of each subject's mean, and per-wave subject presence.

    ``summaries`` maps a subject id to its :func:`summarise_beats` result. A wave is
    *present* in a subject when it was found in at least half of the subject's valid beats.
    Each statistic is a :class:`Description` dict over the subjects' means (``se`` is the
    cohort's SE); ``heart_rate_bpm`` likewise, ``invalid_reasons`` the subjects' tallies
    added up. Signals in :data:`~bcg_nodes.core.beat_table.SIGNAL_FIELDS` order.
    """
    subjects = list(summaries.values())
    reasons: Counter[str] = Counter()
    for s in subjects:
        reasons.update(s.get('invalid_reasons', {}))
    out: dict[str, Any] = {
        'subjects': len(subjects),
        'invalid_reasons': dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
        'heart_rate_bpm': describe(_mean(s['heart_rate_bpm']) for s in subjects).as_dict(),
        'signals': {},
    }
    held = {name for s in subjects for name in s['signals']}
    order = [SIGNALS[f].signal for f in SIGNAL_FIELDS]
    signals = [n for n in order if n in held] + sorted(held - set(order))
    for name in signals:
        rows = [s['signals'][name] for s in subjects if name in s['signals']]
        first = rows[0]
        waves = {}
        for label in first['waves']:
            present = [r['waves'][label]['presence'] >= 0.5 for r in rows]
            waves[label] = {
                'present_in': int(sum(present)),
                'presence': sum(present) / len(rows),
                'time_s': describe(_mean(r['waves'][label]['time_s']) for r in rows).as_dict(),
                'amplitude': describe(
                    _mean(r['waves'][label]['amplitude']) for r in rows
                ).as_dict(),
            }
        pairs = {}
        for key in first['pairs']:
            pairs[key] = {
                'interval_s': describe(
                    _mean(r['pairs'][key]['interval_s']) for r in rows
                ).as_dict(),
                'amplitude': describe(_mean(r['pairs'][key]['amplitude']) for r in rows).as_dict(),
            }
        out['signals'][name] = {'unit': first['unit'], 'waves': waves, 'pairs': pairs}
    return out


def _mean(d: Mapping[str, Any]) -> float:
    return math.nan if d['mean'] is None else float(d['mean'])
