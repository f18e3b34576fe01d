"""ECG R peaks, offline and streaming, with artefacts flagged: beats when there is no BP.

The QRS complexes are found by ``wfdb.processing.XQRS``, the QRS detector of PhysioNet's
WFDB Python package (Xie, McCullum, Johnson, Pollard, Gow and Moody, *Waveform Database
Software Package (WFDB) for Python*, PhysioNet, 2023). XQRS follows Pan and Tompkins,
*A real-time QRS detection algorithm*, IEEE Transactions on Biomedical Engineering 32(3):
230-236 (1985): a 5-20 Hz band-pass, a moving-wave integration (here with a Ricker wavelet
of the QRS width) squared, thresholds learnt from the first beats and then adapted to the
recent QRS and noise peaks, a refractory period and a back-search at a lower threshold when
no beat came within 1.66 recent RR intervals. It was chosen because it is maintained by
PhysioNet and ``wfdb`` is already a dependency of this project (the WFDB importer reads
records with it): neurokit2 or BioSPPy would bring their own dependency trees (matplotlib,
scikit-learn and more) for the same job. ``wfdb`` is imported inside the functions that run
it, as :mod:`bcg_nodes.core.bp_import` does, so importing this module costs nothing.

On top of XQRS, per run of finite samples:

1. XQRS is run at about 250 Hz (:data:`XQRS_FS_HZ`; the ECG decimated by an integer,
   anti-aliased): its Ricker wavelet is 4 samples wide whatever the rate, so at 1 kHz it is
   far narrower than a QRS and learning fails (wfdb-python issues 136 and 389);
2. the *polarity* of the lead: XQRS is run, the median QRS of its detections (the ECG
   band-passed 0.5-40 Hz, +-``search_s`` about each) is formed, and the lead is negative
   when that median beat's largest excursion is negative; XQRS is then run again on the
   negated ECG, because its learning phase looks for upright complexes (wfdb-python
   issue 130);
3. each detection is *refined* to the R wave: the extremum of the band-passed ECG, in the
   lead's sign, within ``search_s`` of it; two refined peaks closer than the refractory
   period are one beat (the larger is kept). On a lead whose QRS is mostly negative (a QS
   complex) the peak is that deflection's extremum: one fiducial point per beat all the same;
4. artefacts are *flagged*, not searched (:class:`~bcg_nodes.core.spans.FlaggedSpan`,
   channel ``'ecg'``): non-finite samples, flat lines (a lead off: ``flat_s`` with a range
   under ``flat_tolerance_v``), saturation (``clip_s`` or more of samples repeating the
   run's largest or smallest value, entered and left steeply: a clipped wave at a rail),
   and finite runs shorter than ``min_run_s``.
   A peak within ``search_s`` of a flagged span is not reported.

:func:`detect_r_peaks` runs this on a whole signal. :class:`RPeakDetector` streams it with
:class:`~bcg_nodes.core.blockwise.BlockRunner` (blocks of ``block_s``, ``context_s`` of
context on each side, the refractory period as the minimum separation), so a stream cut into
any chunks gives exactly the peaks and spans of the stream fed at once, in one window of
memory; the blocks' thresholds are learnt afresh, so its peaks can differ from
:func:`detect_r_peaks`' on the same signal where XQRS's adaptive state matters (a beat at
the threshold). Latency: up to ``block_s + context_s``.

Units: the ECG in V (SI), times in s, rates in Hz; XQRS's thresholds are in mV, so the ECG
is handed to it in mV.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage, signal

from bcg_nodes.core.blockwise import BlockRunner
from bcg_nodes.core.checks import positive, positive_fields
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.plausibility import possible_runs
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['MIN_FS_HZ', 'XQRS_FS_HZ', 'RPeak', 'RPeakConfig', 'RPeakDetector', 'detect_r_peaks']

MIN_FS_HZ = 100.0
"""The lowest ECG sample rate accepted (Hz): a QRS lasts about 0.1 s, and XQRS's 5-20 Hz
band-pass and the 40 Hz refinement filter need the rate well above 40 Hz."""

XQRS_FS_HZ = 250.0
"""XQRS is run on the ECG decimated by the integer nearest ``fs / XQRS_FS_HZ`` (module
docstring)."""

CHANNEL = 'ecg'
_CLIP_TOLERANCE_V = 1e-9  # a rail repeats one value: "equal" to within 1 nV


@dataclass(frozen=True)
class RPeakConfig:
    """Parameters of the R-peak detector (SI units; XQRS's defaults where it has one).

    Attributes
    ----------
    hr_min_bpm, hr_init_bpm, hr_max_bpm : float
        XQRS's heart-rate bounds and initial value (bpm): RR intervals beyond 60/hr_min are
        not averaged into the recent RR, beats closer than 60/hr_max are not learnt from.
    qrs_width_s : float
        Expected QRS width (s): the width of XQRS's integration wavelet.
    refractory_s : float
        No second beat within this time of a beat (s); also the streaming runner's minimum
        separation between peaks.
    search_s : float
        Half-width of the window about an XQRS detection in which the R wave's extremum is
        taken, and the margin about a flagged span in which no peak is reported (s).
    highpass_hz, lowpass_hz : float
        Band of the zero-phase filter (2nd-order Butterworth, forwards and backwards) the R
        wave is located and its amplitude read on (Hz); ``lowpass_hz`` below fs/2.
    min_run_s : float
        A run of finite samples shorter than this is flagged, not searched (s).
    flat_s : float
        A window this long whose range is below ``flat_tolerance_v`` is a flat line (s).
    flat_tolerance_v : float
        Range under which a window is flat (V).
    clip_s : float
        A run this long (and of 3 samples or more) of samples repeating the finite run's
        largest or smallest value, entered and left steeply, is saturation (s).
    block_s, context_s : float
        Streaming: samples per block and of context on each side (s).
    """

    hr_min_bpm: float = 25.0
    hr_init_bpm: float = 75.0
    hr_max_bpm: float = 200.0
    qrs_width_s: float = 0.1
    refractory_s: float = 0.2
    search_s: float = 0.06
    highpass_hz: float = 0.5
    lowpass_hz: float = 40.0
    min_run_s: float = 2.0
    flat_s: float = 1.0
    flat_tolerance_v: float = 20e-6
    clip_s: float = 0.02
    block_s: float = 10.0
    context_s: float = 3.0

    def __post_init__(self) -> None:
        positive_fields(self, {'hr_min_bpm': 'bpm', 'hr_init_bpm': 'bpm', 'hr_max_bpm': 'bpm'})
        if not self.hr_min_bpm < self.hr_init_bpm < self.hr_max_bpm:
            raise ParameterError(
                'RPeakConfig: give hr_min_bpm < hr_init_bpm < hr_max_bpm '
                f'(got {self.hr_min_bpm:g}, {self.hr_init_bpm:g}, {self.hr_max_bpm:g} bpm)'
            )
        if self.highpass_hz >= self.lowpass_hz:
            raise ParameterError(
                f'RPeakConfig.highpass_hz = {self.highpass_hz:g} Hz must be below '
                f'lowpass_hz = {self.lowpass_hz:g} Hz'
            )
        if 2.0 * self.search_s > self.refractory_s + self.qrs_width_s:
            raise ParameterError(
                f'RPeakConfig.search_s = {self.search_s:g} s is too wide: the search windows '
                'of two beats would overlap (keep 2 search_s <= refractory_s + qrs_width_s)'
            )
        if self.min_run_s < 10.0 * self.qrs_width_s:
            raise ParameterError(
                f'RPeakConfig.min_run_s = {self.min_run_s:g} s: give at least 10 QRS widths '
                f'({10.0 * self.qrs_width_s:g} s), what XQRS filters need'
            )
        if self.context_s < self.min_run_s:
            raise ParameterError(
                f'RPeakConfig.context_s = {self.context_s:g} s must be at least '
                f'min_run_s = {self.min_run_s:g} s (a block needs that much signal beside it)'
            )
        if self.clip_s >= self.flat_s:
            raise ParameterError('RPeakConfig.clip_s must be shorter than flat_s')


@dataclass(frozen=True)
class RPeak:
    """One R peak.

    Attributes
    ----------
    index : int
        Sample of the R wave's extremum (a stream sample index when streaming).
    amplitude : float
        The ECG band-passed ``highpass_hz``-``lowpass_hz`` at the peak (V); negative on an
        inverted lead.
    rr_s : float or None
        Time since the previous R peak (s); None for the first peak and when a flagged span
        lies between the two.
    """

    index: int
    amplitude: float
    rr_s: float | None = None


def _check_fs(fs: float, config: RPeakConfig) -> float:
    fs = positive('ECG', 'fs', fs, 'Hz')
    if fs < MIN_FS_HZ:
        raise ParameterError(
            f'ECG sample rate {fs:g} Hz is too low for QRS detection: '
            f'resample the ECG to at least {MIN_FS_HZ:g} Hz'
        )
    if config.lowpass_hz >= fs / 2.0:
        raise ParameterError(
            f'RPeakConfig.lowpass_hz = {config.lowpass_hz:g} Hz must be below half the '
            f'sample rate ({fs / 2.0:g} Hz)'
        )
    return fs


def _samples(seconds: float, fs: float) -> int:
    return max(1, round(seconds * fs))


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True in ``mask``."""
    return possible_runs(mask.astype(np.float64), low=0.5, high=math.inf)


def _flat_mask(x: np.ndarray, n: int, tolerance: float) -> np.ndarray:
    """True for each sample of a window of ``n`` (made odd) samples of the finite ``x``
    whose range is below ``tolerance``."""
    n = n | 1
    half = n // 2
    flat = np.zeros(x.size, dtype=bool)
    if x.size < n:
        return flat
    ptp = ndimage.maximum_filter1d(x, n) - ndimage.minimum_filter1d(x, n)
    flat[half : x.size - half] = ptp[half : x.size - half] < tolerance  # whole windows only
    return ndimage.maximum_filter1d(flat.astype(np.uint8), n).astype(bool)


def _clip_mask(x: np.ndarray, n: int) -> np.ndarray:
    """True for the samples of saturation in the finite ``x``: a run of ``n`` or more
    samples repeating its largest or smallest value, entered and left steeply (``n // 2``
    samples outside the run, the signal is at least a tenth of its range from that value;
    a rounded wave top, quantised, repeats its value too, but leaves it gently)."""
    out = np.zeros(x.size, dtype=bool)
    step, steep = max(1, n // 2), 0.1 * (float(x.max()) - float(x.min()))
    for level in (float(x.max()), float(x.min())):
        for a, b in _true_runs(np.abs(x - level) <= _CLIP_TOLERANCE_V):
            beside = [x[max(0, a - step)]] if a > 0 else []
            beside += [x[min(x.size - 1, b - 1 + step)]] if b < x.size else []
            if b - a >= n and beside and all(abs(v - level) >= steep for v in beside):
                out[a:b] = True
    return out


def _xqrs(x_v: np.ndarray, fs: float, config: RPeakConfig) -> np.ndarray:
    """XQRS's QRS indices (int, ascending, at ``fs``) on a finite ECG run (V), run at
    about :data:`XQRS_FS_HZ`."""
    from wfdb.processing import XQRS

    q = max(1, round(fs / XQRS_FS_HZ))
    x = signal.resample_poly(x_v, 1, q) if q > 1 else x_v
    conf = XQRS.Conf(
        hr_init=config.hr_init_bpm,
        hr_max=config.hr_max_bpm,
        hr_min=config.hr_min_bpm,
        qrs_width=config.qrs_width_s,
        ref_period=config.refractory_s,
    )
    xqrs = XQRS(sig=x * 1e3, fs=fs / q, conf=conf)  # XQRS thresholds are in mV
    xqrs.detect(verbose=False)
    return np.unique(np.asarray(xqrs.qrs_inds, dtype=np.int64)) * q


def _polarity(y: np.ndarray, qrs: np.ndarray, half: int) -> int:
    """+1 or -1: the sign of the largest excursion of the median QRS of ``y`` about
    ``qrs`` (+1 when no QRS has a whole window)."""
    whole = qrs[(qrs >= half) & (qrs + half < y.size)]
    if not whole.size:
        return 1
    template = np.median(y[whole[:, None] + np.arange(-half, half + 1)], axis=0)
    return 1 if float(template.max()) >= -float(template.min()) else -1


def _run_peaks(x: np.ndarray, fs: float, config: RPeakConfig) -> list[tuple[int, float]]:
    """(index in the run, amplitude V) of the R peaks of a finite run ``x`` (V)."""
    sos = signal.butter(2, [config.highpass_hz, config.lowpass_hz], 'bandpass', fs=fs, output='sos')
    y = signal.sosfiltfilt(sos, x)
    half = _samples(config.search_s, fs)
    qrs = _xqrs(x, fs, config)
    sign = _polarity(y, qrs, half)
    if sign < 0:
        qrs = _xqrs(-x, fs, config)
    found: list[tuple[int, float]] = []
    refractory = _samples(config.refractory_s, fs)
    for i in qrs.tolist():
        lo, hi = max(0, i - half), min(y.size, i + half + 1)
        k = lo + int(np.argmax(sign * y[lo:hi]))
        if k == 0 or k == y.size - 1:  # the run's edge, not a turning point: no R wave there
            continue
        if found and k - found[-1][0] < refractory:
            if abs(y[k]) > abs(found[-1][1]):
                found[-1] = (k, float(y[k]))
            continue
        found.append((k, float(y[k])))
    return found


def _detect(
    window: np.ndarray, first_index: int, *, fs: float, config: RPeakConfig
) -> tuple[list[RPeak], list[FlaggedSpan]]:
    """R peaks (``rr_s`` unset) and flagged spans of ``window`` (V, shape (n,)), whose
    sample 0 is index ``first_index``; in those indices."""
    x = np.asarray(window, dtype=np.float64)
    bad: list[tuple[int, int, str, str]] = []
    finite = _true_runs(np.isfinite(x))
    edges = [0, *(e for run in finite for e in run), x.size]
    for a, b in zip(edges[::2], edges[1::2]):
        if b > a:
            bad.append((a, b, 'non-finite samples', 'NaN or inf ECG samples'))
    flat_n, clip_n = _samples(config.flat_s, fs), max(3, _samples(config.clip_s, fs))
    peaks: list[tuple[int, float]] = []
    for a, b in finite:
        if b - a < _samples(config.min_run_s, fs):
            detail = f'{(b - a) / fs:.3g} s of finite ECG between gaps'
            bad.append((a, b, 'too short for QRS detection', detail))
            continue
        run = x[a:b]
        for mask, reason, detail in (
            (
                _flat_mask(run, flat_n, config.flat_tolerance_v),
                'flat line',
                f'range under {config.flat_tolerance_v * 1e3:g} mV for {config.flat_s:g} s '
                '(lead off?)',
            ),
            (
                _clip_mask(run, clip_n),
                'saturation',
                f'{config.clip_s * 1e3:g} ms or more at the signal extreme (clipped)',
            ),
        ):
            bad.extend((a + s, a + e, reason, detail) for s, e in _true_runs(mask))
        peaks.extend((a + k, amp) for k, amp in _run_peaks(run, fs, config))
    margin = _samples(config.search_s, fs)
    kept = [
        RPeak(index=first_index + k, amplitude=amp)
        for k, amp in peaks
        if not any(s - margin <= k < e + margin for s, e, _, _ in bad)
    ]
    spans = [
        FlaggedSpan(first_index + s, first_index + e, reason, CHANNEL, detail)
        for s, e, reason, detail in sorted(bad)
    ]
    return kept, spans


class _Intervals:
    """Sets ``rr_s`` on peaks arriving in stream order, with the spans found so far."""

    def __init__(self, fs: float) -> None:
        self.fs = fs
        self.reset()

    def reset(self) -> None:
        self._last: int | None = None
        self._spans: list[FlaggedSpan] = []  # spans that may lie after the last peak

    def assign(self, peaks: Sequence[RPeak], spans: Sequence[FlaggedSpan]) -> list[RPeak]:
        # A span before a peak is always known when the peak is: no peak lies within a
        # span, and the runner emits a span once a block after its end has been run.
        self._spans.extend(spans)
        out = []
        for p in peaks:
            q = self._last
            gap = q is None or any(s.start < p.index and s.stop > q for s in self._spans)
            rr = None if gap else (p.index - q) / self.fs
            out.append(replace(p, rr_s=rr))
            self._last = p.index
            self._spans = [s for s in self._spans if s.stop > p.index]
        return out


def detect_r_peaks(
    ecg: np.ndarray, fs: float, *, config: RPeakConfig = RPeakConfig()
) -> tuple[list[RPeak], list[FlaggedSpan]]:
    """R peaks and flagged spans of a whole ECG in one pass (module docstring).

    Parameters
    ----------
    ecg : ndarray, shape (n,)
        One ECG lead (V); NaN / inf where samples are missing.
    fs : float
        Sample rate (Hz), at least :data:`MIN_FS_HZ`.
    config : RPeakConfig
        Detector parameters.

    Returns
    -------
    (peaks, spans)
        The R peaks in sample order (indices into ``ecg``) and the flagged spans (channel
        ``'ecg'``).

    Raises
    ------
    ParameterError
        ``fs`` below :data:`MIN_FS_HZ` or not a rate, or ``config.lowpass_hz`` >= fs/2.
    InputError
        ``ecg`` not 1-D, or shorter than ``config.min_run_s``.
    """
    fs = _check_fs(fs, config)
    x = np.asarray(ecg, dtype=np.float64)
    if x.ndim != 1:
        raise InputError(f'ECG must be one lead, a 1-D array; got shape {x.shape}')
    need = _samples(config.min_run_s, fs)
    if x.size < need:
        raise InputError(
            f'ECG of {x.size} samples ({x.size / fs:.3g} s) is too short for QRS detection: '
            f'give at least {config.min_run_s:g} s ({need} samples at {fs:g} Hz)'
        )
    peaks, spans = _detect(x, 0, fs=fs, config=config)
    return _Intervals(fs).assign(peaks, spans), spans


class RPeakDetector:
    """Streaming R-peak detector: chunks of any size in, the same peaks out.

    Parameters
    ----------
    fs : float
        Sample rate (Hz), at least :data:`MIN_FS_HZ`.
    config : RPeakConfig
        Detector parameters (``block_s``, ``context_s`` and ``refractory_s`` set the
        streaming).
    """

    def __init__(self, fs: float, config: RPeakConfig = RPeakConfig()) -> None:
        self.fs = _check_fs(fs, config)
        self.config = config
        self.runner = BlockRunner(
            functools.partial(_detect, fs=self.fs, config=config),
            block=_samples(config.block_s, self.fs),
            context=_samples(config.context_s, self.fs),
            min_separation=_samples(config.refractory_s, self.fs),
        )
        self._intervals = _Intervals(self.fs)

    @property
    def samples_seen(self) -> int:
        """Stream samples received so far."""
        return self.runner.samples_seen

    def process(self, x: np.ndarray) -> tuple[list[RPeak], list[FlaggedSpan]]:
        """Take the next ECG samples (V, shape (n,)); return the peaks and spans (stream
        indices) that became final."""
        peaks, spans = self.runner.process(x)
        return self._intervals.assign(peaks, spans), spans

    def flush(self) -> tuple[list[RPeak], list[FlaggedSpan]]:
        """End of stream: the remaining peaks and spans; the detector then starts over."""
        peaks, spans = self.runner.flush()
        out = self._intervals.assign(peaks, spans)
        self._intervals.reset()
        return out, spans

    def reset(self) -> None:
        """Forget the stream: the next sample is stream index 0."""
        self.runner.reset()
        self._intervals.reset()
