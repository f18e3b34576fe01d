"""BCG wave detection in one beat: I/J/K of the scale BCG, J/K/L of the wrist BCG, I/J/K of force.

One detector serves every signal: a :class:`SignalSpec` lists the waves in order, each a
peak or a valley searched in a window. The first wave's window is timed from the beat onset
(the foot of P0); each later wave's window from the wave before it, so the search follows the
beat's own timing. In each window the detector takes the most extreme *local* extremum of
the right polarity (a true turning point, not the window's edge) and refines its time and
value by a parabola through the three samples around it (sub-sample resolution). A wave that
is not there is reported missing with the reason, and so are the waves after it — nothing is
invented.

Default windows (s), chosen around the paper's intervals (scale I-J 70 ms, J-K 92 ms; wrist
J-K 62 ms, K-L 70 ms; force I-J 66 ms, J-K 96 ms; Table 2) with room for ±20 % PWV and heart
rates to 180 bpm:

========================  ======  =================  =================  =================
signal                    unit    1st wave (onset+)  2nd (after 1st)    3rd (after 2nd)
========================  ======  =================  =================  =================
scale displacement x5     m       I valley 0-0.15    J peak 0.02-0.15   K valley 0.02-0.15
wrist acceleration ẍ2     m/s^2   J peak 0.02-0.15   K valley 0.02-0.12 L peak 0.02-0.15
force BCG F               N       I valley 0-0.10    J peak 0.02-0.15   K valley 0.02-0.20
========================  ======  =================  =================  =================

Windows never reach past the end of the beat. The scale K window stops 0.15 s after J: the
scale BCG often has a second, late valley of similar depth about 0.2 s after J (the
after-waves), and a longer window lets K jump between the two from beat to beat (seen in
calibration as a jump of J, eq. 4); K is the valley that follows J.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['FORCE', 'PEAK', 'SCALE', 'SIGNALS', 'VALLEY', 'WRIST', 'PairResult',
           'SignalResult', 'SignalSpec', 'WaveResult', 'WaveSpec', 'detect_waves']

PEAK, VALLEY = 1, -1


@dataclass(frozen=True)
class WaveSpec:
    """One wave to look for.

    Attributes
    ----------
    label : str
        I, J, K or L.
    polarity : int
        :data:`PEAK` or :data:`VALLEY`.
    start_s, end_s : float
        Search window (s) after the previous wave, or after the onset for the first wave.
    """

    label: str
    polarity: int
    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if self.polarity not in (PEAK, VALLEY):
            raise ValueError(f'wave {self.label}: polarity must be PEAK (1) or VALLEY (-1), '
                             f'got {self.polarity!r}')
        if not (math.isfinite(self.start_s) and math.isfinite(self.end_s)
                and 0 <= self.start_s < self.end_s):
            raise ValueError(f'wave {self.label}: window must satisfy 0 <= start_s < end_s, '
                             f'got {self.start_s!r}..{self.end_s!r} s')


@dataclass(frozen=True)
class SignalSpec:
    """The waves of one signal, in order. ``signal`` and ``unit`` name the signal."""

    signal: str
    unit: str
    waves: tuple[WaveSpec, ...]

    def with_windows(self, **windows: tuple[float, float]) -> SignalSpec:
        """A copy with some windows changed, e.g. ``SCALE.with_windows(K=(0.02, 0.25))``."""
        labels = [w.label for w in self.waves]
        unknown = sorted(set(windows) - set(labels))
        if unknown:
            raise ValueError(f'{self.signal} has waves {", ".join(labels)}, not {unknown}')
        return SignalSpec(self.signal, self.unit, tuple(
            WaveSpec(w.label, w.polarity, *windows.get(w.label, (w.start_s, w.end_s)))
            for w in self.waves))


SCALE = SignalSpec('scale_displacement', 'm', (
    WaveSpec('I', VALLEY, 0.0, 0.15), WaveSpec('J', PEAK, 0.02, 0.15),
    WaveSpec('K', VALLEY, 0.02, 0.15)))
"""Scale displacement x5: I (valley), J (peak), K (valley)."""
WRIST = SignalSpec('wrist_acceleration', 'm/s^2', (
    WaveSpec('J', PEAK, 0.02, 0.15), WaveSpec('K', VALLEY, 0.02, 0.12),
    WaveSpec('L', PEAK, 0.02, 0.15)))
"""Wrist acceleration ẍ2: J (peak), K (valley), L (peak)."""
FORCE = SignalSpec('force', 'N', (
    WaveSpec('I', VALLEY, 0.0, 0.10), WaveSpec('J', PEAK, 0.02, 0.15),
    WaveSpec('K', VALLEY, 0.02, 0.20)))
"""Force BCG: I (valley), J (peak), K (valley)."""
SIGNALS = {'scale': SCALE, 'wrist': WRIST, 'force': FORCE}


@dataclass(frozen=True)
class WaveResult:
    """A wave found (or not) in one beat; fields as in ``bcg_msgs/Wave``."""

    label: str
    polarity: int
    found: bool
    missing_reason: str
    time_after_onset: float   # s; NaN when not found
    amplitude: float          # signal value at the wave (signal unit); NaN when not found


@dataclass(frozen=True)
class PairResult:
    """Two consecutive waves; fields as in ``bcg_msgs/WavePair``."""

    from_label: str
    to_label: str
    valid: bool
    interval: float           # s; NaN when not valid
    amplitude: float          # to-wave minus from-wave value (signal unit); NaN when not valid


@dataclass(frozen=True)
class SignalResult:
    """The waves of one signal in one beat; fields as in ``bcg_msgs/SignalWaves``."""

    signal: str
    unit: str
    waves: tuple[WaveResult, ...]
    pairs: tuple[PairResult, ...]

    def wave(self, label: str) -> WaveResult:
        """The wave with this label."""
        return next(w for w in self.waves if w.label == label)

    def pair(self, from_label: str, to_label: str) -> PairResult:
        """The pair from_label-to_label, e.g. ``pair('I', 'J')``."""
        return next(p for p in self.pairs
                    if (p.from_label, p.to_label) == (from_label, to_label))


def detect_waves(x: np.ndarray, sample_rate: float, onset: float, spec: SignalSpec,
                 end: float | None = None) -> SignalResult:
    """Find the waves of ``spec`` in one beat of a signal.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal around the beat, in ``spec.unit``; sample 0 is at index 0 of this array.
    sample_rate : float
        Hz.
    onset : float
        Beat onset as a fractional index into ``x``.
    spec : SignalSpec
    end : float, optional
        Beat end (next onset) as a fractional index into ``x``; windows stop there. Default:
        the end of ``x``.

    Returns
    -------
    SignalResult
        Times are seconds after the onset; amplitudes are signal values at the waves.
    """
    x = np.asarray(x, dtype=np.float64)
    fs = float(sample_rate)
    stop = (x.size - 1) if end is None else min(end, x.size - 1)
    waves: list[WaveResult] = []
    anchor, anchor_name = onset, 'the onset'
    for w in spec.waves:
        if anchor is None:
            waves.append(_missing(w, f'not searched: wave {anchor_name} is missing'))
            continue
        lo, hi = anchor + w.start_s * fs, min(anchor + w.end_s * fs, stop)
        where = f'{w.start_s:.3f}-{w.end_s:.3f} s after {anchor_name}'
        if hi <= lo:
            waves.append(_missing(w, f'window {where} lies past the end of the beat'))
            anchor, anchor_name = None, w.label
            continue
        found = _extremum(x, math.ceil(lo), math.floor(hi), w.polarity)
        if found is None:
            kind = 'maximum' if w.polarity == PEAK else 'minimum'
            waves.append(_missing(w, f'no local {kind} {where}'))
            anchor, anchor_name = None, w.label
            continue
        position, value = found
        waves.append(WaveResult(w.label, w.polarity, True, '', (position - onset) / fs, value))
        anchor, anchor_name = position, w.label
    pairs = tuple(_pair(a, b) for a, b in zip(waves, waves[1:]))
    return SignalResult(spec.signal, spec.unit, tuple(waves), pairs)


def _extremum(x: np.ndarray, lo: int, hi: int, polarity: int) -> tuple[float, float] | None:
    """Most extreme strict local extremum in x[lo..hi] (inclusive), refined by a parabola."""
    lo, hi = max(lo, 1), min(hi, x.size - 2)
    if hi < lo:
        return None
    s = x[lo - 1:hi + 2] if polarity > 0 else -x[lo - 1:hi + 2]
    mid = s[1:-1]
    is_turn = (mid > s[:-2]) & (mid >= s[2:])
    # the largest turning value, first one on ties (as argmax over the turns alone)
    k = int(np.argmax(np.where(is_turn, mid, -np.inf)))
    if not is_turn[k]:
        return None
    k += lo
    a, b, c = float(x[k - 1]), float(x[k]), float(x[k + 1])
    denom = a - 2 * b + c
    shift = 0.0 if denom == 0 else min(0.5, max(-0.5, 0.5 * (a - c) / denom))
    return k + shift, b - 0.25 * (a - c) * shift


def _missing(w: WaveSpec, reason: str) -> WaveResult:
    return WaveResult(w.label, w.polarity, False, reason, math.nan, math.nan)


def _pair(a: WaveResult, b: WaveResult) -> PairResult:
    if a.found and b.found:
        return PairResult(a.label, b.label, True, b.time_after_onset - a.time_after_onset,
                          b.amplitude - a.amplitude)
    return PairResult(a.label, b.label, False, math.nan, math.nan)
