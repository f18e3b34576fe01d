"""Physiological measurements of pressure pulses: levels, amplification, delays, diastole.

The checks a cardiovascular researcher makes of arterial pressure waves, used by
`bcg paper` (its pressure-physiology section) on the generated waves:

* `beat_levels` -- per beat systolic, diastolic (foot), mean and pulse pressure;
* `foot_delay` -- foot-to-foot delay between two sites (feet by the project's onset
  detector: slope sum + intersecting tangent), the basis of a measured PWV;
* `diastolic_decay` -- how exponential a beat's late diastole is: an exponential with an
  asymptote against a straight line, fitted by least squares.

Units SI: Pa, s. Shapes: 1-D signals of one sample rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from bcg_nodes.core.errors import InputError
from bcg_nodes.core.onsets import detect_onsets

__all__ = ['BeatLevels', 'DiastolicDecay', 'beat_levels', 'diastolic_decay', 'feet', 'foot_delay']


@dataclass(frozen=True)
class BeatLevels:
    """Mean over whole beats of each beat's levels, Pa (``n`` beats)."""

    systolic: float
    diastolic: float
    mean: float
    pulse: float
    n: int


def beat_levels(p: np.ndarray, onset_indices: np.ndarray) -> BeatLevels:
    """Systolic (max), diastolic (min), mean and pulse pressure of each whole beat, averaged.

    Parameters
    ----------
    p : ndarray, shape (n,)
        Pressure, Pa.
    onset_indices : ndarray of int
        Beat onsets (samples); beat k is ``[onset[k], onset[k + 1])``.
    """
    idx = np.asarray(onset_indices, dtype=int)
    idx = idx[(idx >= 0) & (idx <= p.size)]
    beats = [p[a:b] for a, b in zip(idx[:-1], idx[1:]) if b - a > 2]
    if not beats:
        raise InputError('need at least two onsets inside the signal for one whole beat')
    sys_, dia = np.mean([b.max() for b in beats]), np.mean([b.min() for b in beats])
    return BeatLevels(
        float(sys_),
        float(dia),
        float(np.mean([b.mean() for b in beats])),
        float(np.mean([np.ptp(b) for b in beats])),
        len(beats),
    )


def feet(p: np.ndarray, fs: float) -> np.ndarray:
    """Beat feet (s) by the project's onset detector (slope sum + intersecting tangent)."""
    return np.array([o.time for o in detect_onsets(np.asarray(p, dtype=float), fs)[0]])


def foot_delay(
    reference: np.ndarray,
    delayed: np.ndarray,
    fs: float,
    *,
    max_delay: float = 0.3,
    min_pairs: int = 3,
) -> float:
    """Median foot-to-foot delay of `delayed` behind `reference`, s (NaN if fewer than
    `min_pairs` pairs).

    Each foot of `reference` (but the first and last) is paired with the first foot of
    `delayed` at or after it, within `max_delay`.
    """
    a, b = feet(reference, fs), feet(delayed, fs)
    d = []
    for t in a[1:-1]:
        k = int(np.searchsorted(b, t))
        if k < b.size and 0.0 <= b[k] - t < max_delay:
            d.append(b[k] - t)
    return float(np.median(d)) if len(d) >= min_pairs else math.nan


@dataclass(frozen=True)
class DiastolicDecay:
    """Fit of a late diastole: ``a exp(-t / tau) + c`` against a line.

    Attributes
    ----------
    tau : float
        Time constant, s (fitted within 0.05-20 s: a bound says the decay is nearly a line
        over the window).
    rms_exponential, rms_line : float
        Residual RMS of each fit, Pa.
    """

    tau: float
    rms_exponential: float
    rms_line: float

    @property
    def line_to_exponential(self) -> float:
        """How much better the exponential fits (> 1: better)."""
        return self.rms_line / max(self.rms_exponential, 1e-12)


def diastolic_decay(
    beat: np.ndarray, fs: float, *, start_fraction: float = 0.45, end_margin: float = 0.02
) -> DiastolicDecay:
    """Fit the late diastole of one beat (from `start_fraction` of it to `end_margin` s
    before its end, after the dicrotic wave): an exponential with an asymptote, and a line.

    Parameters
    ----------
    beat : ndarray
        One beat, onset to next onset, Pa.
    fs : float
        Hz.
    """
    beat = np.asarray(beat, dtype=float)
    lo, hi = int(start_fraction * beat.size), beat.size - int(end_margin * fs)
    if hi - lo < 10:
        raise InputError('the beat is too short for a diastolic fit')
    y = beat[lo:hi]
    x = np.arange(y.size) / fs
    line = np.polyval(np.polyfit(x, y, 1), x)

    def model(s: np.ndarray, a: float, k: float, c: float) -> np.ndarray:
        return a * np.exp(-s / k) + c

    try:
        (a, tau, c), _ = optimize.curve_fit(
            model,
            x,
            y,
            p0=(y[0] - y[-1], 1.0, y[-1]),
            bounds=([-np.inf, 0.05, -np.inf], [np.inf, 20.0, np.inf]),
            maxfev=20000,
        )
        expo = model(x, a, tau, c)
    except RuntimeError:  # no convergence: report the line's fit
        tau, expo = math.nan, line
    rms = lambda r: float(np.sqrt(np.mean(r**2)))  # noqa: E731
    return DiastolicDecay(float(tau), rms(y - expo), rms(y - line))
