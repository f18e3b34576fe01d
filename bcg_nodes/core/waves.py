"""BCG wave detection in one beat: I/J/K of the scale BCG, J/K/L of the wrist BCG, I/J/K of force.

One detector serves every signal: a :class:`SignalSpec` lists the waves in order, each a
peak or a valley searched in a window. The first wave's window is timed from the beat onset
(the foot of P0); each later wave's window from the wave before it, so the search follows the
beat's own timing. The candidates in a window are its *local* extrema of the right polarity
(true turning points, not the window's edge). Each wave picks one of them by its rule
(:class:`WaveSpec` ``pick`` and ``min_prominence``):

* ``'extreme'`` (default): the most extreme candidate;
* ``'first'``: the earliest candidate whose prominence is at least ``min_prominence`` times
  the beat's peak-to-peak range of that signal.

Prominence has the semantics of :func:`scipy.signal.peak_prominences` (for a valley, of the
negated signal), computed over the beat (onset to end): from the candidate, go left and
right until the signal passes beyond the candidate's value or the beat ends; the base is the
higher of the two lowest points so reached (for a valley: the lower of the two highest), and
the prominence is the candidate's height above (depth below) that base. A ripple on a slope
has a tiny prominence however sharp it is, so the rule skips ripples and notches. With
``min_prominence`` > 0 an ``'extreme'`` wave likewise takes the most extreme candidate that
passes. The chosen sample's time and value are refined by a parabola through the three
samples around it (sub-sample resolution). A wave that is not there is reported missing
with the reason, and so are the waves after it -- nothing is invented.

Default windows (s), chosen around the paper's intervals (scale I-J 70 ms, J-K 92 ms; wrist
J-K 62 ms, K-L 70 ms; force I-J 66 ms, J-K 96 ms; Table 2) with room for ±20 % PWV and heart
rates to 180 bpm; every wave takes the most extreme candidate except force K:

========================  ======  =================  =================  ======================
signal                    unit    1st wave (onset+)  2nd (after 1st)    3rd (after 2nd)
========================  ======  =================  =================  ======================
scale displacement x5     m       I valley 0-0.15    J peak 0.02-0.15   K valley 0.02-0.15
wrist acceleration ẍ2     m/s^2   J peak 0.02-0.15   K valley 0.02-0.12 L peak 0.02-0.15
force BCG F               N       I valley 0-0.10    J peak 0.02-0.15   K valley 0.02-0.25,
                                                                        first with prominence
                                                                        >= 5 % of the beat's
                                                                        peak-to-peak F
========================  ======  =================  =================  ======================

Windows never reach past the end of the beat. The scale K window stops 0.15 s after J: the
scale BCG often has a second, late valley of similar depth about 0.2 s after J (the
after-waves), and a longer window lets K jump between the two from beat to beat (seen in
calibration as a jump of J, eq. 4); K is the valley that follows J.

Force K is, by the paper's definition, the valley of the force F = A_D(P1-P2) - A_A(P0-P1)
near P2's systolic peak: the *first* prominent valley after J. The deepest minimum of a long
window is often a later one (F can fall on towards P1's dicrotic notch, or have a late
diastolic trough), and a window short enough to exclude it may cut K off, or leave only a
ripple on the falling edge to pick; so force K takes ``pick='first'``, and its window can
then reach 0.25 s after J (the paper's J-K is 96 ms) without a later, deeper valley winning.

The threshold, 5 % of the beat's peak-to-peak force, sits in the gap between ripple and wave
measured on the default model cohort (``cohort.generate_cohort(20, rng=0)``, 25 s each at
500 Hz, 573 beats): the local minima skipped before K have prominences of at most 1.8 %
(small ripples of the delayed pressure differences), the valleys chosen as K at least 18.9 %
(median 54 %); any threshold from 2 % to 10 % picks the same K there. A shallower dip, e.g.
a notch on the falling edge after J, is a ripple, not K. Noisy input is another matter: on
a radial ABP record at 125 Hz (``tests/data/physionet``) the force made from it has many
local minima after J (median prominence 2.8 %, 90th percentile 10 %), so no threshold makes
the first valley well defined there; filter such pressures first. If no valley passes, K is
missing and the reason says how many local minima fell below the threshold.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from bcg_nodes.core.errors import ParameterError

__all__ = [
    'FORCE',
    'PEAK',
    'PICKS',
    'SCALE',
    'SIGNALS',
    'VALLEY',
    'WRIST',
    'PairResult',
    'SignalResult',
    'SignalSpec',
    'WaveResult',
    'WaveSpec',
    'detect_waves',
    'prominences',
]

PEAK, VALLEY = 1, -1
PICKS = ('extreme', 'first')
"""How a wave picks among the local extrema in its window (:class:`WaveSpec` ``pick``)."""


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
    pick : str
        One of :data:`PICKS`: ``'extreme'`` (default) takes the most extreme local
        extremum in the window, ``'first'`` the earliest one (of those that pass
        ``min_prominence``).
    min_prominence : float
        Smallest prominence a local extremum needs to count, as a fraction (dimensionless,
        0 <= value < 1) of the beat's peak-to-peak range of the signal (onset to end);
        prominence as :func:`scipy.signal.peak_prominences` (module docstring). Default 0:
        every local extremum counts.
    """

    label: str
    polarity: int
    start_s: float
    end_s: float
    pick: str = 'extreme'
    min_prominence: float = 0.0

    def __post_init__(self) -> None:
        if self.polarity not in (PEAK, VALLEY):
            raise ParameterError(
                f'wave {self.label}: polarity must be PEAK (1) or VALLEY (-1), '
                f'got {self.polarity!r}'
            )
        if not (
            math.isfinite(self.start_s)
            and math.isfinite(self.end_s)
            and 0 <= self.start_s < self.end_s
        ):
            raise ParameterError(
                f'wave {self.label}: window must satisfy 0 <= start_s < end_s, '
                f'got {self.start_s!r}..{self.end_s!r} s'
            )
        if self.pick not in PICKS:
            raise ParameterError(
                f'wave {self.label}: pick must be one of {PICKS}, got {self.pick!r}'
            )
        if not (math.isfinite(self.min_prominence) and 0 <= self.min_prominence < 1):
            raise ParameterError(
                f"wave {self.label}: min_prominence is a fraction of the beat's "
                f'peak-to-peak range, 0 <= min_prominence < 1, '
                f'got {self.min_prominence!r}'
            )


@dataclass(frozen=True)
class SignalSpec:
    """The waves of one signal, in order. ``signal`` and ``unit`` name the signal."""

    signal: str
    unit: str
    waves: tuple[WaveSpec, ...]

    def with_windows(self, **windows: tuple[float, float]) -> SignalSpec:
        """A copy with some windows changed, e.g. ``SCALE.with_windows(K=(0.02, 0.25))``.

        Each wave keeps its ``pick`` and ``min_prominence``.
        """
        return self._replaced(
            {label: {'start_s': lo_hi[0], 'end_s': lo_hi[1]} for label, lo_hi in windows.items()}
        )

    def with_picks(self, **picks: tuple[str, float]) -> SignalSpec:
        """A copy with some waves' ``(pick, min_prominence)`` changed, e.g.
        ``SCALE.with_picks(K=('first', 0.05))``; windows are kept."""
        return self._replaced(
            {label: {'pick': rule[0], 'min_prominence': rule[1]} for label, rule in picks.items()}
        )

    def _replaced(self, changes: dict[str, dict[str, object]]) -> SignalSpec:
        labels = [w.label for w in self.waves]
        unknown = sorted(set(changes) - set(labels))
        if unknown:
            raise ParameterError(f'{self.signal} has waves {", ".join(labels)}, not {unknown}')
        return SignalSpec(
            self.signal,
            self.unit,
            tuple(
                dataclasses.replace(w, **changes.get(w.label, {}))  # type: ignore[arg-type]
                for w in self.waves
            ),
        )


SCALE = SignalSpec(
    'scale_displacement',
    'm',
    (
        WaveSpec('I', VALLEY, 0.0, 0.15),
        WaveSpec('J', PEAK, 0.02, 0.15),
        WaveSpec('K', VALLEY, 0.02, 0.15),
    ),
)
"""Scale displacement x5: I (valley), J (peak), K (valley)."""
WRIST = SignalSpec(
    'wrist_acceleration',
    'm/s^2',
    (
        WaveSpec('J', PEAK, 0.02, 0.15),
        WaveSpec('K', VALLEY, 0.02, 0.12),
        WaveSpec('L', PEAK, 0.02, 0.15),
    ),
)
"""Wrist acceleration ẍ2: J (peak), K (valley), L (peak)."""
FORCE = SignalSpec(
    'force',
    'N',
    (
        WaveSpec('I', VALLEY, 0.0, 0.10),
        WaveSpec('J', PEAK, 0.02, 0.15),
        WaveSpec('K', VALLEY, 0.02, 0.25, pick='first', min_prominence=0.05),
    ),
)
"""Force BCG: I (valley), J (peak), K (the first valley after J with a prominence of at least
5 % of the beat's peak-to-peak force; module docstring)."""
SIGNALS = {'scale': SCALE, 'wrist': WRIST, 'force': FORCE}


@dataclass(frozen=True)
class WaveResult:
    """A wave found (or not) in one beat; fields as in ``bcg_msgs/Wave``."""

    label: str
    polarity: int
    found: bool
    missing_reason: str
    time_after_onset: float  # s; NaN when not found
    amplitude: float  # signal value at the wave (signal unit); NaN when not found


@dataclass(frozen=True)
class PairResult:
    """Two consecutive waves; fields as in ``bcg_msgs/WavePair``."""

    from_label: str
    to_label: str
    valid: bool
    interval: float  # s; NaN when not valid
    amplitude: float  # to-wave minus from-wave value (signal unit); NaN when not valid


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
        return next(p for p in self.pairs if (p.from_label, p.to_label) == (from_label, to_label))


def detect_waves(
    x: np.ndarray, sample_rate: float, onset: float, spec: SignalSpec, end: float | None = None
) -> SignalResult:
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
        Prominences and the peak-to-peak range of a wave's ``min_prominence`` use the
        samples from ``ceil(onset)`` to ``floor(end)`` only.
    """
    x = np.asarray(x, dtype=np.float64)
    fs = float(sample_rate)
    stop = (x.size - 1) if end is None else min(end, x.size - 1)
    beat = _BeatSpan(x, max(math.ceil(onset), 0), math.floor(stop))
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
        found, n_weak = _extremum(x, math.ceil(lo), math.floor(hi), w, beat)
        if found is None:
            kind = 'maximum' if w.polarity == PEAK else 'minimum'
            reason = f'no local {kind} {where}'
            if n_weak:
                kinds = kind if n_weak == 1 else kind[:-2] + 'a'
                reason += (
                    f" with prominence >= {100 * w.min_prominence:g} % of the beat's "
                    f'peak-to-peak range ({n_weak} local {kinds} below it)'
                )
            waves.append(_missing(w, reason))
            anchor, anchor_name = None, w.label
            continue
        position, value = found
        waves.append(WaveResult(w.label, w.polarity, True, '', (position - onset) / fs, value))
        anchor, anchor_name = position, w.label
    pairs = tuple(_pair(a, b) for a, b in zip(waves, waves[1:]))
    return SignalResult(spec.signal, spec.unit, tuple(waves), pairs)


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Prominences of local maxima, as :func:`scipy.signal.peak_prominences` (no ``wlen``).

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal (any unit); negate it for valleys.
    peaks : ndarray of int, shape (m,)
        Indices into ``x`` of local maxima.

    Returns
    -------
    ndarray, shape (m,)
        Prominence of each peak, in the unit of ``x``: from the peak, go left (right) while
        the signal is not above the peak's value, to the start (end) of ``x`` at most; the
        base is the higher of the two lowest values so reached; prominence = peak - base.
    """
    x = np.asarray(x, dtype=np.float64)
    return np.array([_prominence(x, int(k)) for k in np.asarray(peaks).ravel()], np.float64)


def _prominence(s: np.ndarray, k: int) -> float:
    """Prominence of the local maximum ``s[k]`` (see :func:`prominences`)."""
    v = s[k]
    higher = np.flatnonzero(s[:k] > v)
    left = s[(int(higher[-1]) + 1 if higher.size else 0) : k + 1].min()
    higher = np.flatnonzero(s[k + 1 :] > v)
    right = s[k : (k + 1 + int(higher[0]) if higher.size else s.size)].min()
    return float(v - max(left, right))


class _BeatSpan:
    """The beat's samples ``x[first..last]`` (inclusive) for prominences, made on demand."""

    def __init__(self, x: np.ndarray, first: int, last: int) -> None:
        self.x, self.first, self.last = x, first, last
        self._signed: dict[int, np.ndarray] = {}
        self._ptp: float | None = None

    def signed(self, polarity: int) -> np.ndarray:
        """The beat's samples times ``polarity`` (valleys become peaks)."""
        seg = self._signed.get(polarity)
        if seg is None:
            seg = self.x[self.first : self.last + 1]
            seg = self._signed[polarity] = seg if polarity > 0 else -seg
        return seg

    def ptp(self) -> float:
        """Peak-to-peak range of the beat (signal unit)."""
        if self._ptp is None:
            seg = self.signed(PEAK)
            self._ptp = float(seg.max() - seg.min()) if seg.size else 0.0
        return self._ptp

    def prominence(self, k: int, polarity: int) -> float:
        """Prominence of the local extremum at index ``k`` of ``x`` (signal unit)."""
        return _prominence(self.signed(polarity), k - self.first)


def _extremum(
    x: np.ndarray, lo: int, hi: int, w: WaveSpec, beat: _BeatSpan
) -> tuple[tuple[float, float] | None, int]:
    """The local extremum of wave ``w`` in x[lo..hi] (inclusive), refined by a parabola.

    Returns ``((position, value) or None, n)``, ``n`` = local extrema rejected for too small
    a prominence.
    """
    lo, hi = max(lo, 1), min(hi, x.size - 2)
    if hi < lo:
        return None, 0
    s = x[lo - 1 : hi + 2] if w.polarity > 0 else -x[lo - 1 : hi + 2]
    mid = s[1:-1]
    is_turn = (mid > s[:-2]) & (mid >= s[2:])
    n_weak = 0
    if w.pick == 'extreme' and w.min_prominence == 0:
        # the largest turning value, first one on ties (as argmax over the turns alone)
        k = int(np.argmax(np.where(is_turn, mid, -np.inf)))
        if not is_turn[k]:
            return None, 0
        k += lo
    else:
        turns = np.flatnonzero(is_turn)
        if w.pick == 'extreme':  # most extreme first, earlier first on ties
            turns = turns[np.argsort(-mid[turns], kind='stable')]
        need = w.min_prominence * beat.ptp()
        for t in turns:
            k = int(t) + lo
            if w.min_prominence == 0 or beat.prominence(k, w.polarity) >= need:
                break
            n_weak += 1
        else:
            return None, n_weak
    a, b, c = float(x[k - 1]), float(x[k]), float(x[k + 1])
    denom = a - 2 * b + c
    shift = 0.0 if denom == 0 else min(0.5, max(-0.5, 0.5 * (a - c) / denom))
    return (k + shift, b - 0.25 * (a - c) * shift), n_weak


def _missing(w: WaveSpec, reason: str) -> WaveResult:
    return WaveResult(w.label, w.polarity, False, reason, math.nan, math.nan)


def _pair(a: WaveResult, b: WaveResult) -> PairResult:
    if a.found and b.found:
        return PairResult(
            a.label,
            b.label,
            True,
            b.time_after_onset - a.time_after_onset,
            b.amplitude - a.amplitude,
        )
    return PairResult(a.label, b.label, False, math.nan, math.nan)
