"""Beat onsets (feet) of an arterial pressure wave, streaming, with artefacts flagged.

Detection follows Zong et al. 2003 ("An open-source algorithm to detect onset of arterial
blood pressure pulses", Computers in Cardiology 30:259-262), the detector behind PhysioNet's
``wabp``:

1. low-pass the pressure (2nd-order Butterworth, 16 Hz);
2. the *slope sum function* SSF[n] = sum over the last 128 ms of the positive first
   differences — it peaks on every systolic upstroke whatever the baseline;
3. a beat is a crossing of an adaptive threshold by the SSF (a fraction of the median SSF
   peak of recent beats, learnt from the first seconds), followed by a refractory period;
4. the onset is then placed on the raw pressure by the **intersecting-tangent** method
   (the foot used for pulse-transit timing): the tangent at the steepest point of the
   upstroke meets the horizontal through the pressure minimum before it. The slope is taken
   from a local least-squares (Savitzky-Golay) fit, so noise does not move the foot, and the
   result has sub-sample resolution.

Artefacts are flagged, not counted as beats: non-finite samples, physically impossible
ones (:mod:`bcg_nodes.core.plausibility`; held out of the filter state like non-finite
samples, so no magnitude reaches the beats after them), pressure outside a
physiological range (default 20-300 mmHg), flat lines (flush, saturation, a disconnected
transducer) and pulses far smaller than recent beats. A beat whose search window touches a
flagged span is not reported; the span is.

Streaming: chunks of any size; the result does not depend on how the stream is cut (every
decision is made by sample index on buffered data). Look-ahead: an onset is emitted once
``latency_s`` (default 0.40 s) of samples after it have arrived, plus an initial learning
period (``learn_s``, 3 s) before the first detection; memory is bounded by ``buffer_s``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from bcg_nodes.core.checks import positive_fields
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.kernels import sosfilt
from bcg_nodes.core.plausibility import possible
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.units import PA_PER_MMHG as MMHG

__all__ = ['FlaggedSpan', 'Onset', 'OnsetConfig', 'OnsetDetector', 'detect_onsets', 'savgol']


@dataclass(frozen=True)
class OnsetConfig:
    """Parameters of the onset detector (SI units; defaults after Zong et al. 2003).

    Attributes
    ----------
    lowpass_hz : float
        Cut-off of the low-pass applied before the slope sum (Hz).
    ssf_window_s : float
        Slope-sum window (s).
    threshold_fraction : float
        An SSF crossing of this fraction of the recent median SSF peak starts a beat.
    refractory_s : float
        No second beat within this time of a beat (s); 0.25 s allows up to 240 bpm.
    learn_s : float
        Initial period whose largest SSF peak seeds the threshold (s).
    upstroke_s : float
        The SSF peak (end of the upstroke) is searched this long after the crossing (s).
    foot_search_s : float
        The pressure minimum before the upstroke is searched this long before it (s).
    slope_window_s : float
        Length of the local least-squares fit used for the slope (s).
    min_pa, max_pa : float
        Physiological pressure range; samples outside are flagged (Pa).
    flat_s : float
        A run this long with no pressure change is flagged as a flat line (s).
    flat_tolerance_pa : float
        A window of ``flat_s`` whose range (max - min) is below this is flat (Pa).
    min_pulse_fraction : float
        A pulse whose SSF peak is below this fraction of the recent median is flagged as an
        artefact rather than counted.
    latency_s : float
        Look-ahead: an onset is final when this much signal after it has arrived (s).
    """

    lowpass_hz: float = 16.0
    ssf_window_s: float = 0.128
    threshold_fraction: float = 0.45
    refractory_s: float = 0.25
    learn_s: float = 3.0
    upstroke_s: float = 0.20
    foot_search_s: float = 0.15
    slope_window_s: float = 0.064
    min_pa: float = 20.0 * MMHG
    max_pa: float = 300.0 * MMHG
    flat_s: float = 0.30
    flat_tolerance_pa: float = 0.5 * MMHG
    min_pulse_fraction: float = 0.25
    latency_s: float = 0.40
    buffer_s: float = 4.0

    def __post_init__(self) -> None:
        positive_fields(self)
        if self.latency_s < self.upstroke_s + self.slope_window_s:
            raise ParameterError('OnsetConfig.latency_s must cover upstroke_s + slope_window_s')
        if self.latency_s <= self.flat_s:
            raise ParameterError('OnsetConfig.latency_s must exceed flat_s')
        if self.buffer_s < self.latency_s + self.foot_search_s + self.ssf_window_s + 1.0:
            raise ParameterError('OnsetConfig.buffer_s is too short for the search windows')


@dataclass(frozen=True)
class Onset:
    """A beat onset: the foot of a pressure pulse.

    Attributes
    ----------
    index : float
        Foot position in (fractional) samples since the stream began.
    sample_index : int
        ``index`` rounded to the nearest sample.
    time : float
        Foot time (s) since the stream's first sample: ``index / sample_rate``.
    upstroke_index : int
        Sample of the steepest upstroke.
    pulse_pa : float
        Pulse pressure of this beat (max in the upstroke window minus the foot minimum, Pa).
    """

    index: float
    sample_index: int
    time: float
    upstroke_index: int
    pulse_pa: float


_REASONS = {
    1: 'non-finite samples',
    2: 'pressure outside the physiological range',
    3: 'flat line',
    4: 'physically impossible pressure (outside -50 to 500 mmHg)',
}


class OnsetDetector:
    """Streaming beat-onset detector for an arterial pressure signal.

    Parameters
    ----------
    sample_rate : float
        Hz, at least 4 x ``config.lowpass_hz``.
    config : OnsetConfig, optional

    Feed each chunk of pressure (Pa) to :meth:`process` and call :meth:`flush` at the end of
    the stream; both return the onsets and flagged spans that became final, in index order.
    """

    def __init__(self, sample_rate: float, config: OnsetConfig = OnsetConfig()) -> None:
        if not (math.isfinite(sample_rate) and sample_rate >= 4 * config.lowpass_hz):
            raise ParameterError(
                f'sample_rate must be finite and >= {4 * config.lowpass_hz:g} Hz '
                f'(4 x the low-pass cut-off), got {sample_rate!r}'
            )
        self.sample_rate = fs = float(sample_rate)
        self.config = config
        self._sos = signal.butter(2, config.lowpass_hz, fs=fs, output='sos')
        self._w = max(2, round(config.ssf_window_s * fs))
        self._ones = np.ones(self._w)
        self._look = round(config.latency_s * fs)
        self._keep = round(config.buffer_s * fs)
        self._learn_n = round(config.learn_s * fs)
        self._flat_n = round(config.flat_s * fs)
        self._refractory = round(config.refractory_s * fs)
        self._up_n = round(config.upstroke_s * fs)
        self._back_n = round(config.foot_search_s * fs) + self._w
        self._slope_n = max(5, round(config.slope_window_s * fs) | 1)
        self.reset()

    @property
    def latency_s(self) -> float:
        """Look-ahead after an onset before it is emitted (s)."""
        return self._look / self.sample_rate

    @property
    def samples_seen(self) -> int:
        """Samples received since the stream began (or the last reset)."""
        return self._n

    @property
    def buffered_samples(self) -> int:
        """Samples held in memory now (bounded by ``config.buffer_s`` plus one chunk)."""
        return int(self._raw.size)

    @property
    def pending_from(self) -> int:
        """No onset reported from now on lies before this sample index."""
        start = self._scan if self._peaks else self._learn_at
        return max(0, min(start, self._last_event + self._learn_n) - self._back_n)

    def reset(self) -> None:
        """Forget the stream: the next sample is index 0 and the threshold is learnt again."""
        self._raw = np.empty(0)  # pressure, NaN where not finite (Pa)
        self._ssf = np.empty(0)  # slope sum function
        self._reason = np.empty(0, np.int8)  # artefact code per sample (0 = good)
        self._base = 0  # stream index of buffer element 0
        self._n = 0  # samples received
        self._zi = None  # low-pass state
        self._last_low = 0.0
        self._last_good = None
        self._ssf_zi = np.zeros(self._w - 1)  # slope-sum (moving sum) state
        self._peaks: list[float] = []  # SSF peaks of recent beats
        self._learn_at = 0  # start of the next learning window
        self._scan = 0  # next index to look for a crossing at
        self._last_event = 0  # last beat or learning (index)
        self._spans_upto = 0  # spans are reported up to this index
        self._open_code = 0  # artefact run still open at _spans_upto
        self._open_start = 0

    def process(self, p0: np.ndarray) -> tuple[list[Onset], list[FlaggedSpan]]:
        """Feed a chunk of pressure samples (Pa, shape (n,)); return what became final."""
        x = np.asarray(p0, dtype=np.float64).ravel()
        if x.size:
            self._append(x)
        return self._detect(self._n - self._look)

    def flush(self) -> tuple[list[Onset], list[FlaggedSpan]]:
        """End of the stream: decide on everything still buffered."""
        return self._detect(self._n, final=True)

    # -- buffering ------------------------------------------------------------------------

    def _append(self, x: np.ndarray) -> None:
        cfg = self.config
        lo, hi = (float(x.min()), float(x.max())) if x.size else (math.nan, math.nan)
        clean = lo >= cfg.min_pa and hi <= cfg.max_pa  # all finite and in range (NaN: no)
        if clean:
            reason = np.zeros(x.size, np.int8)
        else:  # non-finite and impossible samples become NaN: held, never filtered
            finite = np.isfinite(x)
            ok = possible(x)
            reason = np.zeros(x.size, np.int8)
            with np.errstate(invalid='ignore'):
                reason[(x < cfg.min_pa) | (x > cfg.max_pa)] = 2
            reason[finite & ~ok] = 4
            reason[~finite] = 1
            x = np.where(ok, x, np.nan)
        # flat lines: a run of flat_s whose range stays below flat_tolerance_pa (a flush,
        # saturation, a stuck transducer); windows reach back into the buffer, and a flat
        # window is marked whole (never behind the look-ahead: flat_s < latency_s)
        self._raw = np.concatenate((self._raw, x))
        self._reason = np.concatenate((self._reason, reason))
        tail = self._raw[max(0, self._raw.size - x.size - self._flat_n + 1) :]
        if tail.size >= self._flat_n:
            flat = _flat_windows(tail, self._flat_n, cfg.flat_tolerance_pa)
            if flat.size:
                start = self._raw.size - tail.size
                mark = np.zeros(tail.size + 1, np.int64)
                np.add.at(mark, flat, 1)
                np.add.at(mark, flat + self._flat_n, -1)
                covered = np.cumsum(mark[:-1]) > 0
                seg = self._reason[start:]
                seg[covered & (seg == 0)] = 3
        if clean and self._zi is not None:  # the usual chunk: nothing to hold or flag
            self._last_good = float(x[-1])
            low, self._zi = sosfilt(self._sos, x, self._zi)
            du = np.empty(x.size)
            du[0] = low[0] - self._last_low
            np.subtract(low[1:], low[:-1], out=du[1:])
            np.clip(du, 0.0, None, out=du)
            self._last_low = float(low[-1])
            self._add_ssf(du)
            self._n += x.size
            return
        # low-pass and slope sum, holding the last good value through bad samples; leading
        # bad samples take the first good value (they are flagged, so it only keeps the
        # filter quiet). lfilter/sosfilt with carried state make this chunking-exact.
        held = _hold_last(x, self._last_good)
        good = np.flatnonzero(np.isfinite(held))
        if good.size:
            self._last_good = float(held[good[-1]])
        if self._zi is None and good.size:
            first = held[good[0]]
            held[: good[0]] = first
            self._zi = signal.sosfilt_zi(self._sos) * first
            self._last_low = float(first)
        if self._zi is None:
            du = np.zeros(x.size)
        else:
            low, self._zi = sosfilt(self._sos, held, self._zi)
            du = np.clip(np.diff(np.concatenate(([self._last_low], low))), 0.0, None)
            self._last_low = float(low[-1])
        self._add_ssf(du)
        self._n += x.size

    def _add_ssf(self, du: np.ndarray) -> None:
        # the moving sum, as lfilter(ones, 1.0, du, zi) computes it (its FIR path)
        full = np.convolve(self._ones, du)
        full[: self._w - 1] += self._ssf_zi
        ssf, self._ssf_zi = full[: du.size], full[du.size :]
        self._ssf = np.concatenate((self._ssf, ssf))

    # -- detection ------------------------------------------------------------------------

    def _detect(self, horizon: int, final: bool = False) -> tuple[list[Onset], list[FlaggedSpan]]:
        onsets: list[Onset] = []
        b = self._base
        relearn_n = 2 * self._learn_n
        while True:
            if not self._peaks:  # learn the threshold
                ws = self._learn_at
                if ws + self._learn_n > horizon and not (final and ws < horizon):
                    break
                we = min(ws + self._learn_n, self._n)
                good = self._ssf[ws - b : we - b][self._reason[ws - b : we - b] == 0]
                self._learn_at = we
                if good.size >= (we - ws) // 2 and good.max() > 0:
                    self._peaks = [float(good.max())]
                    self._scan = max(self._scan, ws)
                    self._last_event = we
                continue
            lo = max(self._scan, b + 1)
            if lo >= horizon:
                break
            thr = self.config.threshold_fraction * _median(self._peaks)
            stale = self._last_event + relearn_n  # no beat for this long: learn again
            # a crossing at or after `stale` counts as none: search no further (this keeps
            # each search bounded on long inputs)
            s = self._ssf[lo - 1 - b : min(horizon, stale + 1) - b]
            up = np.flatnonzero((s[1:] > thr) & (s[:-1] <= thr))
            if up.size == 0 or lo + int(up[0]) >= stale:
                if stale <= horizon:
                    self._peaks, self._learn_at = [], stale - self._learn_n
                    self._scan = self._learn_at
                    continue
                self._scan = horizon
                break
            cross = lo + int(up[0])
            onset = self._foot(cross, min(cross + self._up_n, self._n))
            if onset is None:
                self._scan = cross + 1
                continue
            onsets.append(onset)
            self._scan = cross + self._refractory
            self._last_event = cross
        spans = self._spans(horizon, final)
        self._trim()
        return onsets, spans

    def _foot(self, cross: int, end: int) -> Onset | None:
        """Locate the foot of the pulse whose SSF crossed the threshold at ``cross``."""
        cfg, fs, b = self.config, self.sample_rate, self._base
        start = max(b, cross - self._back_n)
        if self._reason[start - b : end - b].any():
            return None
        peak = float(self._ssf[cross - b : end - b].max())
        if peak < cfg.min_pulse_fraction * _median(self._peaks):
            return None
        raw = self._raw[start - b : end - b]
        if raw.size < self._slope_n + 2:
            return None
        slope = savgol(raw, self._slope_n, 2, deriv=1, delta=1.0 / fs)
        smooth = savgol(raw, self._slope_n, 2)
        top = cross - start + int(np.argmax(smooth[cross - start :]))  # end of the upstroke
        k = int(np.argmax(slope[: top + 1]))  # steepest point
        if slope[k] <= 0:
            return None
        j = int(np.argmin(smooth[: k + 1]))  # minimum before it
        foot = min(float(k), max(float(j), k + float((smooth[j] - smooth[k]) / slope[k] * fs)))
        self._peaks = (self._peaks + [peak])[-8:]
        index = start + foot
        return Onset(
            index, int(round(index)), index / fs, start + k, float(smooth[top] - smooth[j])
        )

    def _spans(self, horizon: int, final: bool) -> list[FlaggedSpan]:
        """Flagged spans that ended before ``horizon`` (all of them when ``final``)."""
        b, lo = self._base, self._spans_upto
        hi = self._n if final else max(lo, horizon)
        codes = self._reason[lo - b : hi - b]
        spans: list[FlaggedSpan] = []
        if not self._open_code and not final and not codes.any():  # nothing flagged
            self._spans_upto = hi
            return spans
        # the indices where the artefact code changes (vs the one still open before lo)
        changes = (
            np.flatnonzero(codes != np.concatenate(([self._open_code], codes[:-1])))
            if codes.size
            else []
        )
        for i in list(changes):
            code = int(codes[i])
            if self._open_code:
                spans.append(FlaggedSpan(self._open_start, lo + i, _REASONS[self._open_code]))
            self._open_code, self._open_start = code, lo + i
        if final and self._open_code:
            spans.append(FlaggedSpan(self._open_start, hi, _REASONS[self._open_code]))
            self._open_code = 0
        self._spans_upto = hi
        return spans

    def _trim(self) -> None:
        """Drop samples no search, learning window or span report can need again."""
        needed = [
            self._n - self._keep,
            self._scan - self._back_n,
            self._spans_upto,
            self._learn_at if not self._peaks else self._last_event + self._learn_n,
        ]
        drop = min(needed) - self._base
        if drop > 0:
            self._raw, self._ssf = self._raw[drop:], self._ssf[drop:]
            self._reason = self._reason[drop:]
            self._base += drop


@functools.lru_cache(maxsize=64)
def _savgol_operator(
    window: int, polyorder: int, deriv: int, delta: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay coefficients (scipy's) and the linear maps that give the
    ``window // 2`` edge values of mode 'interp' (the fitted polynomial's value or
    derivative) from the first / last ``window`` samples."""
    from scipy.ndimage import convolve1d  # noqa: F401  (imported once, here)

    coeffs = signal.savgol_coeffs(window, polyorder, deriv=deriv, delta=delta)
    t = np.arange(window, dtype=np.float64)
    fit = np.linalg.pinv(np.vander(t, polyorder + 1, increasing=True))  # x -> coefficients
    half = window // 2

    def evaluate(points: np.ndarray) -> np.ndarray:  # coefficients -> deriv-th derivative
        powers = np.arange(polyorder + 1)
        factor = np.ones(polyorder + 1)
        for d in range(deriv):
            factor = factor * np.maximum(powers - d, 0)
        expo = np.maximum(powers - deriv, 0)
        return factor * points[:, None] ** expo / delta**deriv

    head = evaluate(t[:half]) @ fit
    tail = evaluate(t[window - half :]) @ fit
    for a in (coeffs, head, tail):
        a.setflags(write=False)
    return coeffs, head, tail


def savgol(
    x: np.ndarray, window: int, polyorder: int, deriv: int = 0, delta: float = 1.0
) -> np.ndarray:
    """``scipy.signal.savgol_filter(x, window, polyorder, deriv, delta, mode='interp')`` for
    a 1-D float64 ``x``, to rounding (~1e-15 relative): scipy's coefficients, the interior
    by direct convolution, the edges from the same least-squares polynomial by a cached
    linear map instead of a polyfit per call."""
    from scipy.ndimage import convolve1d

    x = np.asarray(x, dtype=np.float64)
    if window > x.size:
        raise InputError(
            "If mode is 'interp', window_length must be less than or equal to the size of x."
        )
    coeffs, head, tail = _savgol_operator(int(window), int(polyorder), int(deriv), float(delta))
    half = window // 2
    if window % 2:  # the interior by numpy's direct convolution (cheaper
        y = np.empty(x.size)  # per call than ndimage's; equal to rounding)
        y[half : x.size - half] = np.convolve(x, coeffs, 'valid')
    else:
        y = convolve1d(x, coeffs, mode='constant')
    if half:
        y[:half] = head @ x[:window]
        y[x.size - half :] = tail @ x[x.size - window :]
    return y


def _median(values: list[float]) -> float:
    """``float(np.median(values))`` for a short list, without numpy's overhead (the same
    value: the middle one, or the mean of the two middle ones computed as (a + b) / 2)."""
    v = sorted(values)
    n = len(v)
    if n % 2:
        return float(v[n // 2])
    return (float(v[n // 2 - 1]) + float(v[n // 2])) / 2.0  # np.mean of the two


def _flat_windows(x: np.ndarray, n: int, tolerance: float) -> np.ndarray:
    """Start indices of the windows of ``n`` samples of ``x`` whose range (max - min) is
    below ``tolerance`` (a window holding NaN is not flat): the indices where
    ``np.ptp(sliding_window_view(x, n), axis=1) < tolerance``. Windows are taken in groups
    of n // 2 starts; a group is skipped at once when the span all its windows share already
    has a range of at least ``tolerance`` (the usual case: a pulse)."""
    count = x.size - n + 1
    group = max(1, n // 2)
    found = []
    for g in range(0, count, group):
        m = min(group, count - g)
        with np.errstate(invalid='ignore'):
            shared = x[g + m - 1 : g + n]
            if float(shared.max()) - float(shared.min()) >= tolerance:
                continue
            found.append(g + np.flatnonzero(_window_range(x[g : g + m + n - 1], n) < tolerance))
    return np.concatenate(found) if found else np.empty(0, np.int64)


def _window_range(x: np.ndarray, n: int) -> np.ndarray:
    """max - min of every window of ``n`` consecutive samples (NaN if one is NaN), as
    ``np.ptp(sliding_window_view(x, n), axis=1)``."""
    windows = np.lib.stride_tricks.as_strided(
        x, (x.size - n + 1, n), (x.strides[0],) * 2, writeable=False
    )
    with np.errstate(invalid='ignore'):
        return windows.max(axis=1) - windows.min(axis=1)


def _hold_last(x: np.ndarray, last: float | None) -> np.ndarray:
    """Replace NaN by the last finite value before it (or ``last`` for leading NaN)."""
    out = x.copy()
    bad = ~np.isfinite(out)
    if not bad.any():
        return out
    idx = np.where(~bad, np.arange(out.size), -1)
    np.maximum.accumulate(idx, out=idx)
    fill = np.where(idx >= 0, out[np.clip(idx, 0, None)], np.nan if last is None else last)
    return np.where(bad, fill, out)


def detect_onsets(
    p0: np.ndarray, sample_rate: float, config: OnsetConfig = OnsetConfig()
) -> tuple[list[Onset], list[FlaggedSpan]]:
    """Onsets and flagged spans of a whole pressure signal (Pa, shape (n,)) in one call."""
    detector = OnsetDetector(sample_rate, config)
    onsets, spans = detector.process(p0)
    more, more_spans = detector.flush()
    return onsets + more, spans + more_spans
