"""The paper's published numbers and the beat features they are stated for.

``PAPER`` holds what Yousefian et al. (Sci Rep 2019) report: pre-calibration presence of
the primary waves, the most critical parameters of the sensitivity analysis, Table 2 (mean,
SE of the experiment and of their model), the signs of the Fig. 5 PWV / PPA trends, the
Fig. 4 decomposition and the Table 3 pairings. ``FEATURES`` names the Table 2 intervals and
amplitudes as signal, wave pair, quantity and unit; :func:`feature` measures a named
feature on one beat (intervals in ms, scale amplitudes in µm, wrist amplitudes in mm/s²).
"""

from __future__ import annotations

import math

from bcg_nodes.core.analysis import BeatRecord

__all__ = ['FEATURES', 'PAPER', 'feature', 'feature_label']


PAPER = {
    'presence_pct': 95.0,
    'sensitivity': {'scale': ('m2', 'c14', 'k5'), 'wrist': ('m2', 'c14', 'k12')},
    'table2': {  # mean, SE: intervals ms, scale amplitudes µm, wrist amplitudes mm/s^2
        'experiment': {
            'scale I-J ms': (88, 2),
            'scale J-K ms': (88, 3),
            'scale I-J um': (1.72, 0.18),
            'scale J-K um': (1.65, 0.20),
            'wrist J-K ms': (62, 3),
            'wrist K-L ms': (80, 3),
            'wrist J-K mm/s2': (73, 7),
            'wrist K-L mm/s2': (52, 4),
        },
        'model': {
            'scale I-J ms': (70, 3),
            'scale J-K ms': (92, 6),
            'scale I-J um': (1.63, 0.20),
            'scale J-K um': (1.97, 0.15),
            'wrist J-K ms': (62, 2),
            'wrist K-L ms': (70, 3),
            'wrist J-K mm/s2': (75, 11),
            'wrist K-L mm/s2': (64, 8),
            'force I-J ms': (66, 3),
            'force J-K ms': (96, 6),
        },
    },
    # Fig. 5: sign of d(feature)/d(PWV or PPA) the paper states (+1 up, -1 down)
    'pwv': {
        'scale I-J ms': -1,
        'scale I-K ms': -1,
        'wrist J-K ms': -1,
        'wrist J-L ms': -1,
        'scale I amplitude': -1,
        'scale J amplitude': -1,
        'wrist J amplitude': -1,
    },
    'ppa': {'scale J-K um': +1, 'wrist K-L mm/s2': +1},
    # Fig. 4: which aortic gradient makes which wave
    'decomposition': {
        'scale I (fall)': 'ascending',
        'scale J-K (down-stroke)': 'descending',
        'wrist J': 'ascending',
        'wrist L': 'descending',
        'wrist K': 'both',
    },
    'table3': {
        'P1 onset': ('scale I', 'wrist J'),
        'P2 onset': ('scale J', 'wrist K'),
        'P2 systole': ('scale K', 'wrist L'),
    },
}


# feature name -> (signal field, pair or wave, quantity, scale to the reported unit)
FEATURES = {
    'scale I-J ms': ('scale', ('I', 'J'), 'interval', 1e3),
    'scale J-K ms': ('scale', ('J', 'K'), 'interval', 1e3),
    'scale I-J um': ('scale', ('I', 'J'), 'amplitude', 1e6),
    'scale J-K um': ('scale', ('J', 'K'), 'amplitude', 1e6),
    'wrist J-K ms': ('wrist', ('J', 'K'), 'interval', 1e3),
    'wrist K-L ms': ('wrist', ('K', 'L'), 'interval', 1e3),
    'wrist J-K mm/s2': ('wrist', ('J', 'K'), 'amplitude', 1e3),
    'wrist K-L mm/s2': ('wrist', ('K', 'L'), 'amplitude', 1e3),
    'force I-J ms': ('force', ('I', 'J'), 'interval', 1e3),
    'force J-K ms': ('force', ('J', 'K'), 'interval', 1e3),
}


def feature(record: BeatRecord, name: str, baseline: dict[str, float] | None = None) -> float:
    """A named feature of one beat in its reported unit (magnitudes for amplitudes).

    Single-wave amplitudes ('scale I amplitude') are measured from ``baseline[signal]``,
    the signal's value at the beat onset (0 when not given), in µm (scale), mm/s^2 (wrist)
    or N (force).
    """
    if name in FEATURES:
        sig, (a, b), what, scale = FEATURES[name]
        pair = getattr(record, sig).pair(a, b)
        value = getattr(pair, what) * scale
        return abs(value) if what == 'amplitude' else value
    sig, rest = name.split(' ', 1)
    if rest.endswith('amplitude'):  # 'scale I amplitude': |wave - value at onset|
        wave = getattr(record, sig).wave(rest.split()[0])
        base = (baseline or {}).get(sig, 0.0)
        scale = {'scale': 1e6, 'wrist': 1e3, 'force': 1.0}[sig]  # µm, mm/s^2, N
        return abs(wave.amplitude - base) * scale if wave.found else math.nan
    a, b = rest.split()[0].split('-')  # 'scale I-K ms'
    s = getattr(record, sig)
    wa, wb = s.wave(a), s.wave(b)
    return (wb.time_after_onset - wa.time_after_onset) * 1e3 if wa.found and wb.found else math.nan


_NAME_UNITS = {'ms': 'ms', 'um': 'µm', 'mm/s2': 'mm/s²', 'N': 'N'}
"""The unit word a feature name ends with (``'scale I-J um'``) -> its display spelling."""


def feature_label(name: str) -> str:
    """A feature name as figures show it: ``'scale I-J um'`` -> ``'scale I-J (µm)'``,
    ``'wrist K-L mm/s2'`` -> ``'wrist K-L (mm/s²)'``, ``'scale J-K ms'`` -> ``'scale J-K
    (ms)'``; a name without a unit word unchanged."""
    head, _, unit = name.rpartition(' ')
    return f'{head} ({_NAME_UNITS[unit]})' if head and unit in _NAME_UNITS else name
