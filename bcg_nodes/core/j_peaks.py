"""Beats from a BCG alone: J peaks with a heart-rate consistency constraint and a per-beat SQI.

Bed and scale BCG beat detectors that pick the largest peaks lock onto the BCG's secondary
waves or skip beats: intervals at half or twice the true one (on the BioSPPy example BCG a
naive 1-20 Hz peak picker finds 0.4 s intervals among the 0.8 s ones). This detector follows

* Brüser C, Stadlthanner K, de Waele S, Leonhardt S, "Adaptive beat-to-beat heart rate
  estimation in ballistocardiograms", IEEE Trans. Inf. Technol. Biomed. 15(5):778-786 (2011):
  the local interval from an autocorrelation of a window about twice the longest interval,
  with the BCG band-passed to remove respiration and drift;
* Paalasmaa J, Toivonen H, Partinen M, "Adaptive heartbeat modeling for beat-to-beat heart
  rate measurement in ballistocardiograms", IEEE J. Biomed. Health Inform. 19(6):1945-1952
  (2015): beats placed by their correlation with a template of the recording's own beats,
  under a heart-rate consistency constraint, the template correlation as the beat's quality;
* Sadek I, Biswas J, Abdulrazak B, "Ballistocardiogram signal processing: a review",
  Health Inf. Sci. Syst. 7:10 (2019): the J peak (the largest, headward peak of the I-J-K
  complex) as the beat's fiducial point.

The harmonic check on the period (step 3) and the peak sequence by dynamic programming
(step 5) are this module's own forms of those ideas.

The method, on each window of the stream (:class:`~bcg_nodes.core.blockwise.BlockRunner`:
blocks of ``block_s``, ``context_s`` of signal on each side):

1. **Artefacts.** Non-finite samples are flagged (``'non-finite samples'``) and replaced by
   the window's median for filtering; runs of ``clip_run_s`` at the window's extreme value
   (saturation) and spans where the moving RMS (``movement_window_s``) of the band-passed
   signal exceeds ``movement_factor`` times its median over the window (a robust level) are
   flagged ``'movement'``; both widened by ``movement_margin_s``. No beat is placed in a
   flagged span. Where the 0.1 Hz-to-``band_hz[0]`` content (respiration, drift) has more
   than ``respiration_factor`` times the RMS of the BCG band (moving RMS over 4 s), the span
   is flagged ``'respiration'`` (the band-pass removes it; beats there are still detected).
2. **Band-pass** ``band_hz``, zero phase (``sosfiltfilt``): a Butterworth high-pass of order
   4 (respiration at 0.25 Hz, 500 times the J, is removed) and a low-pass of order 2.
3. **Local period** T from the autocorrelation of the beat energy envelope (the squared
   band-passed signal, smoothed over ``envelope_s``): one burst per beat, so the J complex
   dominates the secondary waves. Each local maximum tau of the autocorrelation within the
   heart-rate range is scored by the mean autocorrelation at tau, 2 tau and 3 tau (the odd
   multiple 3 tau is what tells a true period from half of one: at half the period, 1.5 T
   falls between beats); the shortest tau scoring at least ``harmonic_ratio`` times the best
   is T (twice the period scores as well as the period itself, and is never preferred).
   When heart-rate variability smears the autocorrelation at 2 T and 3 T, a strong secondary
   wave half-way between beats can still win; so the beats of the step 5 sequence at T are
   tested for alternation (every other one, in median, smaller than ``alternation_ratio``
   times the others, and at least 90 % of them lower than both neighbours): if they
   alternate and 2 T is in the heart-rate range, the period is 2 T.
4. **Candidates**: local maxima of the band-passed signal with a prominence of at least
   ``min_prominence`` times the typical beat height. A peak's height is its fall to the
   lowest sample within ``jk_s`` after it (J to K: at high heart rates a wrist BCG's
   after-wave rises above J, but J-K stays the largest fall); the typical height is the
   median over the largest peak of every 0.7 T.
5. **Peak sequence by dynamic programming** (Viterbi): maximise the sum of the beats' rewards
   (height relative to the typical beat, capped at 2, plus, in a second pass, the beat's
   correlation with the template of the first pass' beats) minus interval penalties. An
   interval shorter than ``(1 - max_interval_change) T`` is impossible (this is what keeps the
   secondary waves between beats out: no double rate); one within ``max_interval_change``
   of k T (k = 1, 2, 3: up to two missed beats) costs ``((interval - kT) /
   (max_interval_change kT))^2 + (k - 1)`` (a skipped beat costs about a beat's reward, so
   skipping beats -- half rate -- never pays); any other longer interval breaks the chain at
   a cost of 2.
6. **Timing** in the wider band ``band_hz[0]`` to ``timing_cutoff_hz`` (high-pass order 2:
   the 20 Hz detection band alone moves a scale BCG's J by about 3 ms): each beat's maximum
   within ``timing_search_s`` of the chosen peak, then two rounds of aligning every beat
   (``jk_s`` either side) with the median template of the good beats by normalised
   cross-correlation within ``timing_search_s``; the J is the template's maximum placed by
   the beat's lag (parabolic sub-sample refinement, rounded to a sample index). Alignment
   on the whole complex keeps noise from moving J the way a single sample's maximum would.
7. **SQI**: the Pearson correlation (in [-1, 1]) of the beat (``template_s`` before and after
   J, band-passed, its unflagged samples) with the median template of the window's good beats
   (those correlating >= ``sqi_threshold`` with the median of all); a beat below
   ``sqi_threshold``, with its J within ``timing_search_s`` of a flagged sample, or in a
   window of fewer than 3 beats is ``valid = False`` with the reason.

Every threshold is a ratio or a correlation, so the input unit does not matter (raw counts,
m, m/s^2 give the same beats). Streaming: :class:`JPeakDetector` is chunk-invariant (the
beats of any chunking are those of the whole signal, :func:`detect_j_peaks`); memory is one
window (``block_s + 2 context_s``), latency up to ``block_s + context_s``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import fft, ndimage, signal

from bcg_nodes.core.blockwise import BlockRunner
from bcg_nodes.core.checks import in_range, positive
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['CHANNEL', 'JPeak', 'JPeakConfig', 'JPeakDetector', 'detect_j_peaks']

CHANNEL = 'bcg'
"""The ``channel`` of the spans this detector flags."""

_HP_ORDER = 4  # detection band: respiration 500 x the J is still removed
_TIMING_HP_ORDER = 2  # timing band: the J's shape kept (order 4 moves J more in noise)
_RESTART_COST = 2.0  # a chain break: about one beat's reward
_HEIGHT_CAP = 2.0  # a beat's height reward is capped at twice the typical beat


@dataclass(frozen=True)
class JPeakConfig:
    """Parameters of the J-peak detector (SI units; module docstring for their roles).

    Attributes
    ----------
    band_hz : (float, float)
        Detection band-pass edges, Hz.
    timing_cutoff_hz : float
        Upper edge of the timing band (lower edge ``band_hz[0]``), Hz.
    timing_search_s : float
        The J peak is searched this far either side of the detection-band peak, s.
    heart_rate_bpm : (float, float)
        Heart-rate range, bpm.
    max_interval_change : float
        Largest relative deviation of an interval from the local period (k times it).
    envelope_s : float
        Smoothing of the energy envelope for the period estimate, s.
    harmonic_ratio : float
        The shortest period scoring at least this fraction of the best is taken.
    alternation_ratio : float
        Beats at T whose heights alternate, the smaller class's median below this fraction
        of the larger's, are beats and secondary waves: the period is 2 T.
    min_prominence : float
        Candidate peaks' least prominence, fraction of the typical beat height.
    jk_s : float
        A beat's height is its fall to the lowest sample this long after the peak (J to K), s.
    template_s : (float, float)
        Template span before and after J, s.
    sqi_threshold : float
        Beats correlating less with the template are invalid (in [-1, 1]).
    movement_factor : float
        Movement: moving RMS above this multiple of its window median.
    movement_window_s : float
        Moving-RMS length for the movement test, s.
    movement_margin_s : float
        Movement and saturation spans are widened by this on each side, s.
    clip_run_s : float
        A run this long at the window's extreme value is saturation, s (at least 3 samples).
    respiration_factor : float
        Respiration / drift flagged when its RMS exceeds this multiple of the BCG band's.
    polarity : int
        +1: J is a peak of the signal as given; -1: of its negative (an inverted sensor).
    block_s, context_s : float
        Streaming block and context, s.
    """

    band_hz: tuple[float, float] = (1.0, 20.0)
    timing_cutoff_hz: float = 40.0
    timing_search_s: float = 0.02
    heart_rate_bpm: tuple[float, float] = (40.0, 150.0)
    max_interval_change: float = 0.3
    envelope_s: float = 0.1
    harmonic_ratio: float = 0.85
    alternation_ratio: float = 0.9
    min_prominence: float = 0.15
    jk_s: float = 0.15
    template_s: tuple[float, float] = (0.2, 0.4)
    sqi_threshold: float = 0.5
    movement_factor: float = 4.0
    movement_window_s: float = 0.5
    movement_margin_s: float = 0.3
    clip_run_s: float = 0.01
    respiration_factor: float = 50.0
    polarity: int = 1
    block_s: float = 8.0
    context_s: float = 4.5

    def __post_init__(self) -> None:
        own = type(self).__name__
        lo, hi = (float(f) for f in self.band_hz)
        in_range(f'{own}.band_hz[0]', lo, 0.1, 10.0, 'Hz')
        in_range(f'{own}.band_hz[1]', hi, lo * 2.0, 200.0, 'Hz')
        in_range(f'{own}.timing_cutoff_hz', self.timing_cutoff_hz, hi, 400.0, 'Hz')
        hr_lo, hr_hi = (float(f) for f in self.heart_rate_bpm)
        in_range(f'{own}.heart_rate_bpm[0]', hr_lo, 20.0, 200.0, 'bpm')
        in_range(f'{own}.heart_rate_bpm[1]', hr_hi, hr_lo * 1.2, 250.0, 'bpm')
        in_range(f'{own}.max_interval_change', self.max_interval_change, 0.05, 0.45)
        in_range(f'{own}.harmonic_ratio', self.harmonic_ratio, 0.5, 1.0)
        in_range(f'{own}.alternation_ratio', self.alternation_ratio, 0.0, 1.0)
        in_range(f'{own}.min_prominence', self.min_prominence, 0.0, 1.0)
        in_range(f'{own}.sqi_threshold', self.sqi_threshold, -1.0, 1.0)
        for name in ('timing_search_s', 'envelope_s', 'jk_s', 'movement_window_s', 'clip_run_s'):
            positive(own, name, getattr(self, name), 's')
        for name, value in zip(('template_s[0]', 'template_s[1]'), self.template_s):
            positive(own, name, value, 's')
        in_range(f'{own}.movement_margin_s', self.movement_margin_s, 0.0, 5.0, 's')
        positive(own, 'movement_factor', self.movement_factor, 'ratio')
        positive(own, 'respiration_factor', self.respiration_factor, 'ratio')
        if self.polarity not in (1, -1):
            raise ParameterError(f'{own}.polarity = {self.polarity!r}: give +1 or -1')
        in_range(f'{own}.context_s', self.context_s, 2.0 * 60.0 / hr_lo, 60.0, 's')
        in_range(f'{own}.block_s', self.block_s, 1.0, 600.0, 's')

    @property
    def period_range_s(self) -> tuple[float, float]:
        """(shortest, longest) beat period of the heart-rate range, s."""
        return 60.0 / self.heart_rate_bpm[1], 60.0 / self.heart_rate_bpm[0]


@dataclass(frozen=True)
class JPeak:
    """One beat found from the BCG alone.

    Attributes
    ----------
    index : int
        Stream sample index of the J peak.
    amplitude : float
        J height in the timing band (baseline removed), in the signal's unit.
    sqi : float
        Correlation with the template of the surrounding good beats, in [-1, 1].
    interval_s : float
        s since the previous J of the same unbroken sequence (the same window, no chain break
        and no flagged sample between them); NaN at a sequence's start.
    valid : bool
    invalid_reason : str
        Why not valid; empty when valid.
    """

    index: int
    amplitude: float
    sqi: float
    interval_s: float
    valid: bool
    invalid_reason: str = ''


@dataclass(frozen=True)
class _Owned:
    """A peak as the block runner sees it: ``index`` is the detection-band peak's sample,
    which decides the block the beat belongs to. The J's own index moves with the window's
    template by a sample or two, so a J at a block edge could otherwise be kept by neither
    block or by both."""

    index: int
    peak: JPeak


class JPeakDetector:
    """Streaming J-peak detector: chunks in, peaks and flagged spans out (module docstring).

    Parameters
    ----------
    fs : float
        Sample rate, Hz, above ``band_hz[1] / 0.45`` (the timing band's upper edge is clipped
        to 0.45 fs).
    config : JPeakConfig
    """

    def __init__(self, fs: float, config: JPeakConfig | None = None) -> None:
        self.fs = positive(type(self).__name__, 'fs', fs, 'Hz')
        self.config = config or JPeakConfig()
        if self.config.band_hz[1] >= 0.45 * self.fs:
            raise ParameterError(
                f'band_hz[1] = {self.config.band_hz[1]:g} Hz needs a sample rate above '
                f'{self.config.band_hz[1] / 0.45:g} Hz, got {self.fs:g} Hz'
            )
        c = self.config
        top = min(c.timing_cutoff_hz, 0.45 * self.fs)
        self._band = _band_pass(c.band_hz[0], c.band_hz[1], self.fs, _HP_ORDER)
        self._timing = _band_pass(c.band_hz[0], top, self.fs, _TIMING_HP_ORDER)
        self._slow = signal.butter(2, (0.1, c.band_hz[0]), 'bandpass', fs=self.fs, output='sos')
        self.runner: BlockRunner = BlockRunner(
            self._detect,
            block=max(1, round(c.block_s * self.fs)),
            context=round(c.context_s * self.fs),
            min_separation=round(0.5 * c.period_range_s[0] * self.fs),
        )

    def process(self, x: np.ndarray) -> tuple[list[JPeak], list[FlaggedSpan]]:
        """Next samples (shape (n,), any unit); the peaks and spans now final."""
        found, spans = self.runner.process(x)
        return [f.peak for f in found], spans

    def flush(self) -> tuple[list[JPeak], list[FlaggedSpan]]:
        """End of stream: the rest; the detector then starts over."""
        found, spans = self.runner.flush()
        return [f.peak for f in found], spans

    def reset(self) -> None:
        """Forget the stream: the next sample is stream index 0."""
        self.runner.reset()

    # --- one window ---------------------------------------------------------------------

    def _detect(self, w: np.ndarray, first: int) -> tuple[list[_Owned], list[FlaggedSpan]]:
        c, fs, n = self.config, self.fs, w.size
        finite = np.isfinite(w)
        spans = [
            FlaggedSpan(first + a, first + b, 'non-finite samples', CHANNEL)
            for a, b in _runs(~finite)
        ]
        if finite.sum() < 3 * round(c.period_range_s[1] * fs):
            return [], spans
        fill = float(np.median(w[finite]))
        x = c.polarity * (np.where(finite, w, fill) - fill)
        y = signal.sosfiltfilt(self._band, x)
        margin = round(c.movement_margin_s * fs)
        bad = _widen(~finite, margin)
        rms = np.sqrt(ndimage.uniform_filter1d(y * y, max(1, round(c.movement_window_s * fs))))
        level = float(np.median(rms[~bad])) if (~bad).any() else 0.0
        if not level > 0.0:
            return [], spans + [FlaggedSpan(first, first + n, 'flat line', CHANNEL)]
        clipped = _clipped(np.where(finite, w, np.nan), max(3, round(c.clip_run_s * fs)))
        moving = rms > c.movement_factor * level
        for mask, detail in ((moving, f'RMS > {c.movement_factor:g} x its median'),
                             (clipped, 'saturated')):  # fmt: skip
            wide = _widen(mask, margin) & ~_widen(~finite, 0)
            spans += [
                FlaggedSpan(first + a, first + b, 'movement', CHANNEL, detail)
                for a, b in _runs(wide)
            ]
            bad |= wide
        slow = signal.sosfiltfilt(self._slow, x)
        win = max(1, round(4.0 * fs))
        slow_rms = np.sqrt(ndimage.uniform_filter1d(slow * slow, win))
        band_rms = np.sqrt(ndimage.uniform_filter1d(y * y, win))
        spans += [
            FlaggedSpan(
                first + a, first + b, 'respiration', CHANNEL,
                f'0.1-{c.band_hz[0]:g} Hz RMS > {c.respiration_factor:g} x the BCG band',
            )
            for a, b in _runs(slow_rms > c.respiration_factor * band_rms)
        ]  # fmt: skip
        period = self._period(y, ~bad)
        if period is None:
            return [], spans
        z = signal.sosfiltfilt(self._timing, x)
        return self._beats(y, z, ~bad, period, first), spans

    def _period(self, y: np.ndarray, good: np.ndarray) -> float | None:
        """The local beat period (samples) from the energy envelope's autocorrelation."""
        c, fs = self.config, self.fs
        e = ndimage.uniform_filter1d(y * y, max(1, round(c.envelope_s * fs)))
        e = np.where(good, e - e[good].mean(), 0.0)
        m = good.astype(np.float64)
        n_fft = fft.next_fast_len(2 * e.size)
        num = np.fft.irfft(np.abs(np.fft.rfft(e, n_fft)) ** 2, n_fft)[: e.size]
        cnt = np.fft.irfft(np.abs(np.fft.rfft(m, n_fft)) ** 2, n_fft)[: e.size]
        var = num[0] / max(cnt[0], 1.0)
        if not var > 0.0:
            return None
        min_pairs = 2.0 * c.period_range_s[1] * fs
        r = np.where(cnt > min_pairs, num / np.maximum(cnt, 1.0) / var, np.nan)
        lo, hi = (round(p * fs) for p in c.period_range_s)
        hi = min(hi, r.size - 2)
        if hi <= lo:
            return None
        seg = np.nan_to_num(r[lo - 1 : hi + 2], nan=-np.inf)
        peaks = signal.argrelmax(seg)[0] + lo - 1
        if not peaks.size:
            return None

        def near(lag: float) -> float:
            half = 0.02 * fs + 0.03 * lag
            a, b = max(0, round(lag - half)), min(r.size, round(lag + half) + 1)
            vals = r[a:b]
            return float(np.nanmax(vals)) if a < b and np.isfinite(vals).any() else math.nan

        scores = []
        for tau in peaks:
            rs = [near(k * tau) for k in (1, 2, 3)]
            rs = [v for v in rs if math.isfinite(v)]
            scores.append(sum(rs) / len(rs))
        best = max(scores)
        if not best > 0.0:
            return None
        chosen = min(t for t, s in zip(peaks, scores) if s >= c.harmonic_ratio * best)
        return float(chosen)

    def _beats(
        self, y: np.ndarray, z: np.ndarray, good: np.ndarray, period: float, first: int
    ) -> list[_Owned]:
        c, fs, n = self.config, self.fs, y.size
        spaced, _ = signal.find_peaks(y, distance=max(1, round(0.7 * period)))
        spaced = spaced[good[spaced]]
        if spaced.size < 2:
            return []
        jk = max(2, round(c.jk_s * fs))
        typical = float(np.median(_drop(y, spaced, jk)))
        if not typical > 0.0:
            return []
        cand, _ = signal.find_peaks(y, prominence=c.min_prominence * typical)
        cand = cand[good[cand]]
        if cand.size < 2:
            return []
        height = np.clip(_drop(y, cand, jk) / typical, 0.0, _HEIGHT_CAP)
        pre, post = (round(s * fs) for s in c.template_s)
        segs, inside = _segments(np.where(good, y, np.nan), cand, pre, post)
        chain, breaks = self._chain(cand, height, period)
        if 2.0 * period <= c.period_range_s[1] * fs and _alternates(
            height[chain], breaks, c.alternation_ratio
        ):
            period *= 2.0  # every other beat is a secondary wave: the period is twice T
            chain, breaks = self._chain(cand, height, period)
        template = _median_template(segs[chain[inside[chain]]])
        rho = _correlate(segs, template)
        chain, breaks = self._chain(cand, height + np.nan_to_num(rho, nan=0.0), period)
        rho0 = _correlate(segs[chain], _median_template(segs[chain[inside[chain]]]))
        good_beats = chain[inside[chain] & (rho0 >= c.sqi_threshold)]
        if good_beats.size < 3:
            good_beats = chain[inside[chain]]
        template = _median_template(segs[good_beats])
        sqi = _correlate(segs[chain], template)
        half = max(1, round(c.timing_search_s * fs))
        refined = [_refine(z, int(cand[j]), half) for j in chain]
        times = _align(z, np.array([r[0] for r in refined]), np.isin(chain, good_beats), jk, half)
        peaks = []
        prev: int | None = None
        for k, j in enumerate(chain):
            p = int(cand[j])
            pos, amp = float(times[k]), refined[k][1]
            lo, hi = max(0, p - half), min(n, p + half + 1)
            reasons = []
            if good_beats.size < 3:
                reasons.append(f'{good_beats.size} beats in the window: too few for a template')
            if not good[lo:hi].all():
                reasons.append('the J peak touches a flagged span')
            q = float(sqi[k]) if math.isfinite(sqi[k]) else -1.0
            if q < c.sqi_threshold:
                reasons.append(f'SQI {q:.2f} < {c.sqi_threshold:g} (template correlation)')
            index = first + round(pos)
            joined = prev is not None and not breaks[k] and good[prev - first : p].all()
            interval = (index - prev) / fs if joined else math.nan
            peak = JPeak(index, amp, q, interval, not reasons, '; '.join(reasons))
            peaks.append(_Owned(first + p, peak))
            prev = index
        return peaks

    def _chain(
        self, t: np.ndarray, reward: np.ndarray, period: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The best peak sequence (indices into ``t``) and, per chosen peak, whether it starts
        a new sequence (a chain break or the first)."""
        tol = self.config.max_interval_change
        m = t.size
        score = np.empty(m)
        back = np.full(m, -1)
        broke = np.ones(m, dtype=bool)
        for j in range(m):
            d = (t[j] - t[:j]).astype(np.float64)
            cost = np.full(j, np.inf)
            brk = d >= (1.0 - tol) * period
            cost[brk] = _RESTART_COST
            restart = brk.copy()
            for k in (1, 2, 3):
                dev = np.abs(d - k * period) / (tol * k * period)
                ok = dev <= 1.0
                step = dev * dev + (k - 1)
                better = ok & (step < cost)
                cost[better] = step[better]
                restart[better] = False
            total = score[:j] - cost if j else np.empty(0)
            score[j] = reward[j]
            if j and np.isfinite(total).any():
                i = int(np.argmax(total))
                if total[i] > 0.0:
                    score[j] += total[i]
                    back[j] = i
                    broke[j] = bool(restart[i])
        j = int(np.argmax(score))
        out = []
        while j >= 0:
            out.append(j)
            j = int(back[j])
        chain = np.array(out[::-1], dtype=np.intp)
        return chain, broke[chain]


def detect_j_peaks(
    x: np.ndarray, fs: float, config: JPeakConfig | None = None
) -> tuple[list[JPeak], list[FlaggedSpan]]:
    """J peaks and flagged spans of a whole BCG signal (shape (n,), any unit, sample 0 =
    index 0): :class:`JPeakDetector` fed the signal in one chunk, then flushed."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise InputError(f'the BCG must be a 1-D array, got shape {x.shape}')
    det = JPeakDetector(fs, config)
    peaks, spans = det.process(x)
    more_peaks, more_spans = det.flush()
    return peaks + more_peaks, spans + more_spans


# --- helpers ------------------------------------------------------------------------------


def _band_pass(low: float, high: float, fs: float, order: int) -> np.ndarray:
    """Second-order sections of the band-pass: Butterworth high-pass of order _HP_ORDER at
    ``low`` (respiration at a quarter of it is down by (1/4)^_HP_ORDER per pass), low-pass of
    order 2 at ``high`` (Hz)."""
    hp = signal.butter(order, low, 'highpass', fs=fs, output='sos')
    return np.vstack([hp, signal.butter(2, high, 'lowpass', fs=fs, output='sos')])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True."""
    return [(s.start, s.stop) for (s,) in ndimage.find_objects(ndimage.label(mask)[0])]


def _widen(mask: np.ndarray, margin: int) -> np.ndarray:
    """``mask`` grown by ``margin`` samples on each side."""
    if margin <= 0 or not mask.any():
        return mask.copy()
    return ndimage.maximum_filter1d(mask.astype(np.uint8), 2 * margin + 1) > 0


def _alternates(h: np.ndarray, breaks: np.ndarray, ratio: float) -> bool:
    """Whether the longest unbroken run of beat heights ``h`` (at least 8) alternates: the
    median of every other beat below ``ratio`` times the median of the others, and at least
    90 % of those beats lower than both their neighbours (1/3 of them would be by chance)."""
    starts = np.flatnonzero(breaks).tolist() + [h.size]
    a, b = max(zip(starts, starts[1:]), key=lambda r: r[1] - r[0], default=(0, 0))
    run = h[a:b]
    if run.size < 8:
        return False
    even, odd = float(np.median(run[0::2])), float(np.median(run[1::2]))
    first = 0 if even < odd else 1
    if not min(even, odd) < ratio * max(even, odd):
        return False
    k = np.arange(first or 2, run.size - 1, 2)  # the smaller class, inner beats
    lower = (run[k] < run[k - 1]) & (run[k] < run[k + 1])
    return bool(k.size) and float(np.mean(lower)) >= 0.9


def _drop(y: np.ndarray, at: np.ndarray, n: int) -> np.ndarray:
    """The fall from each peak ``y[a]`` to the lowest sample of the ``n`` after it."""
    return np.array([y[a] - y[a : a + n].min() for a in at.tolist()])


def _clipped(w: np.ndarray, run: int) -> np.ndarray:
    """Runs of at least ``run`` samples equal to the window's finite max or min."""
    out = np.zeros(w.size, dtype=bool)
    for value in (np.nanmax(w), np.nanmin(w)):
        for a, b in _runs(w == value):
            if b - a >= run:
                out[a:b] = True
    return out


@functools.cache
def _offsets(pre: int, post: int) -> np.ndarray:
    return np.arange(-pre, post)


def _segments(y: np.ndarray, at: np.ndarray, pre: int, post: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``y[a - pre : a + post]`` for each ``a`` (NaN outside ``y``), and which rows are
    wholly inside and finite."""
    idx = at[:, None] + _offsets(pre, post)[None, :]
    segs = np.where((idx >= 0) & (idx < y.size), y[np.clip(idx, 0, y.size - 1)], np.nan)
    return segs, np.isfinite(segs).all(axis=1)


def _median_template(segs: np.ndarray) -> np.ndarray:
    """Sample-wise median of beat segments (NaN if there are none)."""
    if not segs.shape[0]:
        return np.full(segs.shape[1], np.nan)
    return np.median(segs, axis=0)


def _correlate(segs: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Pearson correlation of each row with the template over their common finite samples;
    NaN where undefined."""
    ok = np.isfinite(segs) & np.isfinite(template)[None, :]
    cnt = ok.sum(axis=1)
    a = np.where(ok, segs, 0.0)
    b = np.where(ok, template[None, :], 0.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        a = np.where(ok, a - a.sum(axis=1, keepdims=True) / cnt[:, None], 0.0)
        b = np.where(ok, b - b.sum(axis=1, keepdims=True) / cnt[:, None], 0.0)
        r = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    return np.where(cnt >= 3, np.clip(r, -1.0, 1.0), np.nan)


def _align(z: np.ndarray, pos: np.ndarray, good: np.ndarray, w: int, half: int) -> np.ndarray:
    """J positions (fractional indices) by alignment with the template of the good beats:
    two rounds of (median template of ``z`` within ``w`` samples of each good beat's
    position; each beat's lag of best normalised correlation within ``half``, parabola-refined);
    the J is the template's own maximum, shifted by the beat's lag. Beats too near an edge,
    or all when there are fewer than 3 good ones, keep ``pos``."""
    offsets = np.arange(-w, w + 1)
    lags = np.arange(-half, half + 1)
    ok = (pos - w - half >= 0) & (pos + w + half + 1 < z.size)
    if (good & ok).sum() < 3:
        return pos
    out = pos.copy()
    base = np.round(pos).astype(np.intp)
    for _ in range(2):
        at = np.round(out).astype(np.intp)
        template = np.median(z[at[good & ok, None] + offsets[None, :]], axis=0)
        template = template - template.mean()
        for k in np.flatnonzero(ok):
            segs = z[base[k] + lags[:, None] + offsets[None, :]]
            segs = segs - segs.mean(axis=1, keepdims=True)
            r = segs @ template / np.sqrt((segs * segs).sum(axis=1) + 1e-300)
            i = int(np.argmax(r))
            shift = 0.0
            if 0 < i < r.size - 1:
                den = r[i - 1] - 2.0 * r[i] + r[i + 1]
                shift = 0.5 * (r[i - 1] - r[i + 1]) / den if den < 0.0 else 0.0
            out[k] = base[k] + lags[i] + shift
    peak, _ = _refine(template, w, half)
    return np.where(ok, out + (peak - w), pos)


def _refine(z: np.ndarray, p: int, half: int) -> tuple[float, float]:
    """Position (fractional index) and value of the maximum of ``z`` within ``half`` samples
    of ``p``, parabola-refined; ``p`` itself when that maximum is at the search's edge."""
    lo, hi = max(1, p - half), min(z.size - 1, p + half + 1)
    if hi <= lo:
        return float(p), float(z[p])
    k = lo + int(np.argmax(z[lo:hi]))
    if k in (lo, hi - 1) and not (z[k] >= z[k - 1] and z[k] >= z[k + 1]):
        return float(p), float(z[p])
    a, b, d = z[k - 1], z[k], z[k + 1]
    den = a - 2.0 * b + d
    shift = 0.5 * (a - d) / den if den < 0.0 else 0.0
    return k + shift, float(b - 0.25 * (a - d) * shift)
