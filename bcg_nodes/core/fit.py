"""Fit the body model to one person's measured ensemble BCG, with identifiability.

The paper calibrates ``c14``, ``c5`` and ``k5`` to four wave amplitudes (Yousefian et al.,
Scientific Reports 9, 2019, eq. 4; :mod:`bcg_nodes.core.calibration`). :func:`fit_body`
generalises eq. 4 from the amplitudes to the whole waveform of one person's onset-aligned
ensemble average (:class:`MeasuredEnsemble`), keeps the paper's form as an option
(``form='paper'``), and says which parameters the data determine.

The model side
--------------
The typical beat of the person's BP (one period of P0, P1, P2 with P0's foot at its onset,
e.g. :func:`bcg_nodes.core.averaging.representative_waves` of the recorded beats), or one
period of the force BCG, goes through eq. 1 and the 5-DOF body as the periodic steady state
of :class:`bcg_nodes.core.calibration._Beat` (imported, not copied: Fourier coefficients of
the force, the continuous frequency response; ~0.5 ms per parameter set). The model's scale
displacement x5 and wrist acceleration a2 are evaluated as Fourier series at the measured
samples' times ``t_i = (i - n_before) / sample_rate`` after the onset, so the measured window
may start before the onset and need not span exactly one period (the model is periodic).

The waveform cost (``form='waveform'``)
---------------------------------------
For each fitted signal ``s`` with measured ensemble ``m_s`` and model ``y_s``:

.. math:: C = \\sum_s \\sum_i w_{s,i}^2 \\left(m_{s,i} - y_s(t_i - \\tau) - b_s\\right)^2

* **Weights.** When every fitted signal has its per-sample beat-to-beat SD (and
  ``n_beats >= 2``), ``w = sqrt(n_beats) / SD``: the inverse standard error of the ensemble
  mean, so ``C`` is a chi-square (``weighting='sd'``). Otherwise ``w_s = 1 / sqrt(n_s var(m_s))``
  for every sample of signal ``s``: each signal's term is its fraction of variance unexplained,
  so scale (µm) and wrist (mm/s²) weigh alike (``weighting='variance'``).
* **Offsets.** ``b_s`` is a static offset per signal (a scale's displacement zero and an
  accelerometer's gravity / bias are arbitrary): for given parameters the weighted-least-
  squares ``b_s`` is eliminated in closed form (variable projection; Golub & Pereyra, SIAM J.
  Numer. Anal. 10, 1973), so it is fitted, not a free parameter of the optimiser, and is
  reported (SI units).
* **Time shift.** ``tau`` is one nuisance delay common to all signals, bounded by
  ``|tau| <= max_shift`` (default 5 ms; 0 turns it off): the measured onsets (the aortic-
  pressure foot of the same beats) and the model's onset may disagree by a few ms of
  filtering or foot detection. No gain is fitted: the amplitude carries the information on
  the stiffnesses.

The optimiser is :func:`scipy.optimize.least_squares` (trust-region reflective, bounded) on
``u = ln(theta / theta_start)`` and ``tau / max_shift``, started from the given parameters
and from the best ``starts - 1`` of a scrambled Sobol sample of the box (seeded); the best end
point wins. Bounds default as :func:`~bcg_nodes.core.calibration.calibrate`: ``start / 4 ..
start * 4``; a parameter within 1e-3 (in ``ln theta``) of a bound is listed in ``on_bound``.

The paper's form (``form='paper'``)
------------------------------------
The wave-to-wave amplitudes (scale I-J, J-K; wrist J-K, K-L, µm and mm/s²) are measured on the
ensemble, low-passed at ``lowpass`` (30 Hz, zero-phase: a noise wiggle on a slope is a local
extremum the detector would take), with the project's detector
(:func:`bcg_nodes.core.waves.detect_waves`, default windows, onset at sample ``n_before``),
and :func:`~bcg_nodes.core.calibration.calibrate` minimises eq. 4 to them (differential
evolution + Nelder-Mead polish). The result also reports the waveform residual of the
paper-calibrated parameters.

Identifiability
---------------
* ``'profile'`` (default): the profile likelihood (Raue et al., Bioinformatics 25, 2009):
  for each free parameter, walk from the estimate in ``ln theta`` towards each bound (steps
  starting at about two local standard errors, growing x1.8), re-optimising the other free
  parameters and the nuisances at each point, until the cost rises by the threshold
  ``chi2_1(confidence) s^2``. The noise variance ``s^2`` is the residual's,
  ``C_min / (M - P)`` (``M`` samples, ``P`` fitted parameters with the offsets), times the
  variance inflation ``tau = 1 + 2 sum_k rho_k`` of the residual's autocorrelation ``rho_k``
  (``M / tau`` independent samples; the sum is Geyer's initial positive sequence, Statistical
  Science 7, 1992): a measured ensemble's residual is band-limited, not white, and without
  the inflation the intervals would be far too narrow. The crossing is interpolated linearly
  in ``sqrt(delta C)`` (exact for a quadratic profile). A parameter is *identifiable* when both
  crossings lie inside the bounds and ``ci_high / ci_low <= max_ci_factor`` (default 1.5).
* ``'bootstrap'``: resample the beats (the ensemble must keep them,
  :meth:`MeasuredEnsemble.from_beats`) with replacement ``n_bootstrap`` times, refit each from
  the estimate (one start), and take the percentile interval (Efron & Tibshirani, *An
  Introduction to the Bootstrap*, 1993). Identifiable under the same rule, and when fewer
  than 5 % of the replicates end on a bound.
* ``'none'``: no intervals.

In every case :attr:`FitResult.correlation` is the local correlation of the estimates from
the Gauss-Newton Fisher information ``J^T J / s^2`` at the optimum (``J`` the Jacobian of the
weighted residuals in ``ln theta``; the time shift, when fitted, is its last row/column), and
each identifiability entry carries the local (Wald) standard error of ``ln theta``.

In the paper's form the profile uses eq. 4's ``J`` and a threshold from the amplitude noise:
each amplitude is a difference of two ensemble samples, so its variance is ``2 sigma_s^2``
with ``sigma_s`` the ensemble's noise (from the SD when given, else the robust second-
difference estimate ``1.4826 MAD(diff2) / sqrt(6)``), and ``delta J = chi2_1(confidence)
mean_w(2 sigma^2 / A_E)``. Four amplitudes leave no degrees of freedom for a residual estimate.

Units: SI (m, m/s², s, N*s/m, N/m, kg) in and out; internally µm and mm/s² (calibration's
units). Shapes: one ensemble signal is ``(n,)``, the beats ``(n_beats, n)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import ensemble_mean_sd
from bcg_nodes.core.bcg_filter import BandPass, LinearPhaseFilter
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.calibration import (
    _SCALE_UNIT,
    _WRIST_UNIT,
    DEFAULT_FREE,
    MISSING_FACTOR,
    TERMS,
    Targets,
    _Beat,
    _nelder_mead,
    _resolve_bounds,
    calibrate,
    check_free,
)
from bcg_nodes.core.checks import RngLike, generator
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.waves import SCALE, WRIST, SignalSpec, detect_waves

__all__ = [
    'FORMS',
    'IDENTIFIABILITY',
    'SIGNALS',
    'FitResult',
    'MeasuredEnsemble',
    'fit_body',
]

#: Cost forms :func:`fit_body` accepts.
FORMS: tuple[str, ...] = ('waveform', 'paper')
#: Identifiability methods :func:`fit_body` accepts.
IDENTIFIABILITY: tuple[str, ...] = ('profile', 'bootstrap', 'none')
#: The measured signals: scale displacement (m) and wrist acceleration (m/s^2).
SIGNALS: tuple[str, ...] = ('scale', 'wrist')

_UNIT = {'scale': _SCALE_UNIT, 'wrist': _WRIST_UNIT}  # SI -> calibration's units
_MIN_SAMPLES = 16
_BOUND_TOL = 1e-3  # ln theta: "on its bound"


# ============================================================================================
# The measured ensemble
# ============================================================================================


def _signal_array(value: object, name: str, n: int | None) -> NDArray[np.float64] | None:
    if value is None:
        return None
    a = np.array(value, dtype=float)
    if a.ndim != 1:
        raise InputError(f'MeasuredEnsemble.{name} must be a 1-D array, got shape {a.shape}')
    if a.size == 0:
        raise InputError(f'MeasuredEnsemble.{name} is empty: the ensemble has no samples')
    if n is not None and a.size != n:
        raise InputError(
            f'MeasuredEnsemble.{name} has {a.size} samples, the other signals {n}: '
            f'every signal and SD must cover the same window at one sample rate'
        )
    if not np.isfinite(a).all():
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise InputError(f'MeasuredEnsemble.{name} holds a non-finite value at sample {bad}')
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MeasuredEnsemble:
    """One person's ensemble-averaged BCG over one beat, aligned on the beat onset.

    The onset is the aortic-pressure foot of the same beats (the model's onset), at sample
    ``n_before``; sample ``i`` lies ``(i - n_before) / sample_rate`` s after it.

    Attributes
    ----------
    sample_rate : float
        Hz.
    scale : ndarray or None, shape (n,)
        Mean scale displacement, m.
    wrist : ndarray or None, shape (n,)
        Mean wrist acceleration, m/s^2.
    sd_scale, sd_wrist : ndarray or None, shape (n,)
        Per-sample beat-to-beat SD (same units), optional.
    n_beats : int
        Beats averaged (>= 1).
    n_before : int
        Samples before the onset (0 <= n_before < n).
    beats_scale, beats_wrist : ndarray or None, shape (n_beats, n)
        The beats themselves (for the bootstrap), optional; see :meth:`from_beats`.
    band : BandPass or None
        The band-pass the measured signals went through before they were averaged
        (:mod:`bcg_nodes.core.bcg_filter`, zero phase), or None. The model waveform is
        filtered the same way: its Fourier coefficients times the filter's gain at their
        frequencies (exact for the periodic steady state, the filter being linear).

    Raises
    ------
    InputError
        No signal, an empty, non-1-D or non-finite signal, lengths that differ, too short.
    ParameterError
        A sample rate, n_beats or n_before out of range.
    """

    sample_rate: float
    scale: NDArray[np.float64] | None = None
    wrist: NDArray[np.float64] | None = None
    sd_scale: NDArray[np.float64] | None = None
    sd_wrist: NDArray[np.float64] | None = None
    n_beats: int = 1
    n_before: int = 0
    beats_scale: NDArray[np.float64] | None = None
    beats_wrist: NDArray[np.float64] | None = None
    band: BandPass | None = None

    def __post_init__(self) -> None:
        fs = self.sample_rate
        if isinstance(fs, bool) or not isinstance(fs, (int, float, np.integer, np.floating)):
            raise ParameterError(f'MeasuredEnsemble.sample_rate = {fs!r} is not a number (Hz)')
        if not (math.isfinite(fs) and fs > 0):
            raise ParameterError(
                f'MeasuredEnsemble.sample_rate = {fs!r} Hz is not allowed: '
                f'it must be finite and > 0'
            )
        object.__setattr__(self, 'sample_rate', float(fs))
        if self.scale is None and self.wrist is None:
            raise InputError('MeasuredEnsemble: no signal: give scale (m) and/or wrist (m/s^2)')
        n: int | None = None
        for name in ('scale', 'wrist', 'sd_scale', 'sd_wrist'):
            a = _signal_array(getattr(self, name), name, n)
            object.__setattr__(self, name, a)
            if a is not None:
                n = a.size
        assert n is not None
        if n < _MIN_SAMPLES:
            raise InputError(f'MeasuredEnsemble: {n} samples per beat is too few (>= 16)')
        for sig in SIGNALS:
            if getattr(self, f'sd_{sig}') is not None:
                if getattr(self, sig) is None:
                    raise InputError(f'MeasuredEnsemble.sd_{sig} is given without {sig}')
                if (getattr(self, f'sd_{sig}') < 0).any():
                    raise InputError(f'MeasuredEnsemble.sd_{sig} holds a negative SD')
        nb = self.n_beats
        if isinstance(nb, bool) or not isinstance(nb, (int, np.integer)) or nb < 1:
            raise ParameterError(f'MeasuredEnsemble.n_beats = {nb!r} must be an integer >= 1')
        object.__setattr__(self, 'n_beats', int(nb))
        nf = self.n_before
        if isinstance(nf, bool) or not isinstance(nf, (int, np.integer)) or not 0 <= nf < n:
            raise ParameterError(
                f'MeasuredEnsemble.n_before = {nf!r} must be an integer in [0, {n}) samples'
            )
        object.__setattr__(self, 'n_before', int(nf))
        for sig in SIGNALS:
            beats = getattr(self, f'beats_{sig}')
            if beats is None:
                continue
            b = np.array(beats, dtype=float)
            if getattr(self, sig) is None or b.shape != (self.n_beats, n):
                raise InputError(
                    f'MeasuredEnsemble.beats_{sig} has shape {b.shape}, expected '
                    f'(n_beats, n) = ({self.n_beats}, {n}) beside a {sig} signal'
                )
            if not np.isfinite(b).all():
                raise InputError(f'MeasuredEnsemble.beats_{sig} holds non-finite values')
            b.setflags(write=False)
            object.__setattr__(self, f'beats_{sig}', b)

    @classmethod
    def from_beats(
        cls,
        sample_rate: float,
        *,
        scale: ArrayLike | None = None,
        wrist: ArrayLike | None = None,
        n_before: int = 0,
        band: BandPass | None = None,
    ) -> MeasuredEnsemble:
        """The ensemble of onset-aligned beats: mean and SD per sample, the beats kept.

        Parameters
        ----------
        sample_rate : float
            Hz.
        scale, wrist : array_like, shape (n_beats, n), optional
            The beats' windows (m, m/s^2), e.g. one signal of
            :func:`bcg_nodes.core.averaging.aligned_beats`; both must hold the same beats.
        n_before : int
            Samples of each window before the onset.
        band : BandPass, optional
            The band-pass the beats went through (class docstring).
        """
        pairs = (('scale', scale), ('wrist', wrist))
        given = {s: np.asarray(b, dtype=float) for s, b in pairs if b is not None}
        if not given:
            raise InputError('from_beats: no beats: give scale and/or wrist windows')
        shapes = {b.shape for b in given.values()}
        for s, b in given.items():
            if b.ndim != 2 or b.shape[0] == 0 or b.shape[1] == 0:
                raise InputError(f'from_beats: {s} must have shape (n_beats, n), got {b.shape}')
        if len(shapes) > 1:
            raise InputError(f'from_beats: scale and wrist beats differ in shape: {sorted(shapes)}')
        fields: dict[str, Any] = {}
        for s, b in given.items():
            mean, sd = ensemble_mean_sd(b)
            fields.update({s: mean, f'beats_{s}': b})
            if b.shape[0] > 1:
                fields[f'sd_{s}'] = sd
        n_beats = next(iter(given.values())).shape[0]
        return cls(sample_rate, n_beats=n_beats, n_before=n_before, band=band, **fields)

    @classmethod
    def from_ensemble(
        cls, ensemble: Any, sample_rate: float | None = None, band: BandPass | None = None
    ) -> MeasuredEnsemble:
        """From a :class:`bcg_nodes.core.ensemble.Ensemble` referenced on the BP onset.

        The ensemble's reference must be the aortic-pressure foot (``reference='bp_onset'``
        of :func:`~bcg_nodes.core.ensemble.whole_ensemble`), the model's onset. Its ``times``
        (s after the reference) give ``n_before`` and, unless given, the sample rate. The
        beats themselves are not kept (no bootstrap).
        """
        times = np.asarray(ensemble.times, dtype=float)
        if times.ndim != 1 or times.size < 2:
            raise InputError(f'the ensemble has {times.size} sample time(s): too few')
        step = np.diff(times)
        fs = 1.0 / float(np.mean(step)) if sample_rate is None else float(sample_rate)
        if not np.allclose(step, 1.0 / fs, rtol=1e-6, atol=0.0):
            raise InputError(f'the ensemble times are not spaced 1/{fs:g} s')
        n_before = int(np.count_nonzero(times < -0.5 / fs))
        fields: dict[str, Any] = {}
        for s in SIGNALS:
            if s in ensemble.mean:
                fields[s] = ensemble.mean[s]
                if ensemble.n_beats > 1 and s in ensemble.sd:
                    fields[f'sd_{s}'] = ensemble.sd[s]
        return cls(fs, n_beats=int(ensemble.n_beats), n_before=n_before, band=band, **fields)

    @property
    def n_samples(self) -> int:
        """Samples per signal."""
        a = self.scale if self.scale is not None else self.wrist
        assert a is not None
        return int(a.size)

    @property
    def time(self) -> NDArray[np.float64]:
        """Seconds after the onset of each sample, shape (n,)."""
        return (np.arange(self.n_samples) - self.n_before) / self.sample_rate

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals present, in :data:`SIGNALS` order."""
        return tuple(s for s in SIGNALS if getattr(self, s) is not None)

    @property
    def has_beats(self) -> bool:
        """Whether every present signal keeps its beats (needed for the bootstrap)."""
        return all(getattr(self, f'beats_{s}') is not None for s in self.signals)

    def resampled(self, rows: NDArray[np.int64]) -> MeasuredEnsemble:
        """The ensemble of the beats ``rows`` (with repeats): a bootstrap replicate."""
        if not self.has_beats:
            raise ParameterError('this ensemble keeps no beats: build it with from_beats')
        picked = {s: getattr(self, f'beats_{s}')[rows] for s in self.signals}
        return MeasuredEnsemble.from_beats(
            self.sample_rate, n_before=self.n_before, band=self.band, **picked
        )


# ============================================================================================
# The result
# ============================================================================================


def _plain(x: Any) -> Any:
    """JSON-ready: numpy scalars/arrays to floats/lists, NaN/inf to None."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_body`. SI units throughout.

    Attributes
    ----------
    params : BodyParams
        The fitted parameters (the others as given).
    free : tuple of str
    start : BodyParams
        The given parameters (the start of the local search).
    bounds : dict
        ``{name: (low, high)}``, SI units.
    form : str
        ``'waveform'`` or ``'paper'``.
    signals : tuple of str
        The signals fitted.
    weighting : str
        ``'sd'`` (inverse standard error of the mean) or ``'variance'`` (per-signal variance).
    residual : dict
        Relative RMS of the waveform residual (after offset and shift) over the RMS of the
        mean-removed measured ensemble, per signal and ``'combined'`` (root mean over signals
        of the squares). Also reported for the paper form, at its parameters.
    noise : dict
        Relative RMS of the ensemble's standard error (SD / sqrt(n_beats)) per signal, where
        the SD is known: the residual a perfect model would leave.
    cost, cost_start : float
        The minimised cost (waveform: ``C``; paper: eq. 4's J) at the fit and at the start.
    shift : float
        The fitted time shift ``tau`` (s; model delayed by ``tau``), 0 when not fitted.
    offsets : dict
        ``{signal: b_s}`` static offsets (m, m/s^2) of the waveform fit.
    n_evaluations : int
        Model evaluations, the identifiability analysis included.
    success : bool
    message : str
    on_bound : tuple of str
        Free parameters within 1e-3 (ln theta) of a bound.
    identifiability : dict
        ``{name: {'estimate', 'ci_low', 'ci_high', 'identifiable', 'reason', 'se_log'}}``
        (an open interval side reports the bound), empty for ``'none'``.
    identifiability_method : str
    confidence : float
    correlation : ndarray, shape (k, k)
        Local correlation of the estimates (``correlation_names`` order; NaN where a
        parameter has no local influence).
    correlation_names : tuple of str
        The free parameters, then ``'shift'`` when fitted.
    noise_variance : float
        ``s^2`` the profile threshold is scaled by (cost units), inflation included.
    inflation : float
        The residual-autocorrelation variance inflation (1 = white).
    threshold : float
        The profile's cost rise at the interval ends (cost units).
    profiles : dict
        ``{name: (values (SI), delta cost)}`` of the profile points, sorted by value.
    amplitudes : dict
        Paper form: ``{term: {'measured', 'model'}}`` (µm, mm/s²); empty otherwise.
    fitted : dict
        ``{signal: model waveform on the measured samples}`` (m, m/s^2), offset and shift in.
    notes : tuple of str
    """

    params: BodyParams
    free: tuple[str, ...]
    start: BodyParams
    bounds: dict[str, tuple[float, float]]
    form: str
    signals: tuple[str, ...]
    weighting: str
    residual: dict[str, float]
    noise: dict[str, float]
    cost: float
    cost_start: float
    shift: float
    offsets: dict[str, float]
    n_evaluations: int
    success: bool
    message: str
    on_bound: tuple[str, ...]
    identifiability: dict[str, dict[str, Any]]
    identifiability_method: str
    confidence: float
    correlation: NDArray[np.float64]
    correlation_names: tuple[str, ...]
    noise_variance: float
    inflation: float
    threshold: float
    profiles: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    amplitudes: dict[str, dict[str, float]]
    fitted: dict[str, NDArray[np.float64]]
    notes: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values (SI units; NaN as None); no waveforms."""
        return _plain(
            {
                'form': self.form,
                'signals': self.signals,
                'weighting': self.weighting,
                'free': self.free,
                'params': {n: getattr(self.params, n) for n in self.free},
                'start': {n: getattr(self.start, n) for n in self.free},
                'bounds': {n: list(b) for n, b in self.bounds.items()},
                'on_bound': self.on_bound,
                'residual': self.residual,
                'noise': self.noise,
                'cost': self.cost,
                'cost_start': self.cost_start,
                'shift': self.shift,
                'offsets': self.offsets,
                'n_evaluations': self.n_evaluations,
                'success': self.success,
                'message': self.message,
                'identifiability_method': self.identifiability_method,
                'confidence': self.confidence,
                'identifiability': self.identifiability,
                'correlation': {'names': self.correlation_names, 'matrix': self.correlation},
                'noise_variance': self.noise_variance,
                'inflation': self.inflation,
                'threshold': self.threshold,
                'profiles': {
                    n: {'values': v, 'delta_cost': d} for n, (v, d) in self.profiles.items()
                },
                'amplitudes': self.amplitudes,
                'notes': self.notes,
            }
        )

    def summary(self) -> str:
        """A few lines: the parameters with their intervals, the residual, the notes."""
        res = ', '.join(f'{k} {100 * v:.1f} %' for k, v in self.residual.items())
        lines = [
            f'fit ({self.form}, {"+".join(self.signals)}, {self.n_evaluations} evaluations): '
            f'relative RMS residual {res}; shift {1e3 * self.shift:.2f} ms'
        ]
        for name in self.free:
            a, b = getattr(self.start, name), getattr(self.params, name)
            flag = '  (on bound)' if name in self.on_bound else ''
            line = f'  {name}: {a:.6g} -> {b:.6g} ({b / a:.4f}x){flag}'
            ident = self.identifiability.get(name)
            if ident:
                verdict = 'identifiable' if ident['identifiable'] else 'NOT identifiable'
                line += (
                    f'; {100 * self.confidence:g} % [{ident["ci_low"]:.4g}, '
                    f'{ident["ci_high"]:.4g}] {verdict}: {ident["reason"]}'
                )
            lines.append(line)
        lines += [f'  note: {n}' for n in self.notes]
        return '\n'.join(lines)


# ============================================================================================
# The problems: residual vectors on x = (ln theta / theta_start ..., tau / max_shift)
# ============================================================================================


class _Problem:
    """A residual vector over log-parameters (and the shift); ``cost = sum r^2``."""

    smooth = True

    def __init__(self, beat: _Beat, start: BodyParams, free: tuple[str, ...], box: dict) -> None:
        self.beat = beat
        self.start = start
        self.free = free
        self.theta0 = np.array([getattr(start, n) for n in free])
        self.box = box
        self.n_evaluations = 0
        self.n_nuisance = 0
        self.n_data = 0
        self.n_hidden = 0  # parameters eliminated in closed form (offsets)

    @property
    def lows(self) -> NDArray[np.float64]:
        lo = [math.log(self.box[n][0] / s) for n, s in zip(self.free, self.theta0)]
        return np.array(lo + [-1.0] * self.n_nuisance)

    @property
    def highs(self) -> NDArray[np.float64]:
        hi = [math.log(self.box[n][1] / s) for n, s in zip(self.free, self.theta0)]
        return np.array(hi + [1.0] * self.n_nuisance)

    def params(self, x: NDArray[np.float64]) -> BodyParams:
        values = {}
        for i, n in enumerate(self.free):
            lo, hi = self.box[n]
            values[n] = float(np.clip(self.theta0[i] * math.exp(x[i]), lo, hi))
        return self.start.replace(**values)

    def residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        raise NotImplementedError

    def cost(self, x: NDArray[np.float64]) -> float:
        r = self.residuals(x)
        return float(r @ r)


class _WaveformProblem(_Problem):
    """Weighted, offset-projected waveform residuals (module notes)."""

    def __init__(
        self,
        beat: _Beat,
        start: BodyParams,
        free: tuple[str, ...],
        box: dict,
        measured: MeasuredEnsemble,
        signals: tuple[str, ...],
        max_shift: float,
    ) -> None:
        super().__init__(beat, start, free, box)
        self.signals = signals
        self.max_shift = max_shift
        self.n_nuisance = 1 if max_shift > 0 else 0
        self.n_hidden = len(signals)
        t = measured.time
        arg = np.outer(t, beat.omega)  # (n, K); Re(e^{j arg} c) = cos arg Re c - sin arg Im c
        self.basis = 2.0 * np.hstack([np.cos(arg), -np.sin(arg)])  # real: ~20x a complex matmul
        self.gain = (
            np.ones(beat.omega.size)
            if measured.band is None
            else LinearPhaseFilter(measured.sample_rate, measured.band).gain(
                beat.omega / (2 * np.pi)
            )
        )  # the measured band-pass, applied to the model's coefficients
        self.data = {s: getattr(measured, s) * _UNIT[s] for s in signals}
        self.n_data = len(signals) * t.size
        sds = [getattr(measured, f'sd_{s}') for s in signals]
        self.weighting = (
            'sd' if measured.n_beats > 1 and all(sd is not None for sd in sds) else ('variance')
        )
        self.weights: dict[str, NDArray[np.float64]] = {}
        self.noise: dict[str, float] = {}
        for s, sd in zip(signals, sds):
            m = self.data[s]
            spread = float(np.sqrt(np.mean((m - m.mean()) ** 2)))
            if spread == 0.0:
                raise InputError(f'the measured {s} ensemble is constant: nothing to fit')
            if sd is not None and measured.n_beats > 1:
                se = sd * _UNIT[s] / math.sqrt(measured.n_beats)
                self.noise[s] = float(np.sqrt(np.mean(se**2)) / spread)
            if self.weighting == 'sd':
                floor = max(1e-3 * float(np.median(se)), 1e-12 * spread)
                self.weights[s] = 1.0 / np.maximum(se, floor)
            else:
                self.weights[s] = np.full(t.size, 1.0 / (spread * math.sqrt(t.size)))
        self.spread = {
            s: float(np.sqrt(np.mean((m - m.mean()) ** 2))) for s, m in self.data.items()
        }

    def shift_of(self, x: NDArray[np.float64]) -> float:
        return float(x[-1]) * self.max_shift if self.n_nuisance else 0.0

    def model(self, x: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Model waveforms at the measured times (µm, mm/s²), offsets not yet added."""
        self.n_evaluations += 1
        coefs = self.beat.response(self.params(x))
        phase = np.exp(-1j * self.beat.omega * self.shift_of(x)) * self.gain
        names = [s for s in SIGNALS if s in self.data]
        c = np.stack([coefs[SIGNALS.index(s)] * phase for s in names], axis=1)  # (K, n_sig)
        c[0] = 0.0  # the mean: an offset, fitted separately
        y = self.basis @ np.concatenate([c.real, c.imag])
        return {s: y[:, i] for i, s in enumerate(names)}

    def parts(
        self, x: NDArray[np.float64]
    ) -> tuple[dict[str, NDArray[np.float64]], dict[str, float], dict[str, NDArray[np.float64]]]:
        """Per signal: weighted residuals, the offsets (µm, mm/s²), the model + offset."""
        res, offsets, fitted = {}, {}, {}
        for s, y in self.model(x).items():
            w2 = self.weights[s] ** 2
            d = self.data[s] - y
            b = float(np.sum(w2 * d) / np.sum(w2))
            res[s], offsets[s], fitted[s] = (d - b) * self.weights[s], b, y + b
        return res, offsets, fitted

    def residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate(list(self.parts(x)[0].values()))

    def relative_rms(self, x: NDArray[np.float64]) -> dict[str, float]:
        _, _, fitted = self.parts(x)
        out = {
            s: float(np.sqrt(np.mean((self.data[s] - fitted[s]) ** 2)) / self.spread[s])
            for s in self.signals
        }
        out['combined'] = float(np.sqrt(np.mean([v**2 for v in out.values()])))
        return out


def _measured_amplitudes(
    measured: MeasuredEnsemble,
    signals: tuple[str, ...],
    specs: Mapping[str, SignalSpec] | None,
    lowpass: float | None,
) -> tuple[dict[str, float], list[str]]:
    """The Table 2 pair amplitudes of the measured ensemble (µm, mm/s²), and notes.

    The ensemble is low-passed first (zero-phase Butterworth, order 2 each way, ``lowpass``
    Hz; None = not): a noise wiggle on a slope is a local extremum the detector may take.
    """
    spec = {'scale': SCALE, 'wrist': WRIST}
    spec.update(specs or {})
    sos = (
        None
        if lowpass is None
        else scipy.signal.butter(2, lowpass, fs=measured.sample_rate, output='sos')
    )
    out, notes = {}, []
    for s in signals:
        x = getattr(measured, s) * _UNIT[s]
        if sos is not None:
            x = scipy.signal.sosfiltfilt(sos, x)
        found = detect_waves(x, measured.sample_rate, float(measured.n_before), spec[s])
        for term, (sig, first, second) in TERMS.items():
            if sig != s or first is None:
                continue
            pair = found.pair(first, second)
            if not pair.valid:
                why = '; '.join(w.missing_reason for w in found.waves if not w.found)
                notes.append(f'measured {s} {first}-{second} amplitude left out: {why}')
                continue
            amplitude = found.wave(second).polarity * pair.amplitude
            if not amplitude > 0:
                notes.append(
                    f'measured {s} {first}-{second} amplitude {amplitude:.3g} <= 0: left out'
                )
                continue
            out[term] = float(amplitude)
    return out, notes


class _PaperProblem(_Problem):
    """Eq. 4 as residuals: ``r_w = (A_M - A_E) / sqrt(A_E)``, so ``sum r^2 = J``."""

    smooth = False

    def __init__(
        self, beat: _Beat, start: BodyParams, free: tuple[str, ...], box: dict, targets: Targets
    ) -> None:
        super().__init__(beat, start, free, box)
        self.targets = targets
        self.terms = targets.terms()
        self.n_data = len(self.terms)

    def residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self.n_evaluations += 1
        amps = self.beat.amplitudes(self.params(x))
        r = []
        for name, target in self.terms.items():
            value = amps.get(name, math.nan)
            if value is None or not math.isfinite(value):
                r.append(math.sqrt(MISSING_FACTOR * target))
            else:
                r.append((value - target) / math.sqrt(target))
        return np.array(r)


# ============================================================================================
# Optimisation
# ============================================================================================


def _local_fit(
    problem: _Problem, x0: NDArray[np.float64], fixed: int | None = None
) -> tuple[NDArray[np.float64], float, bool, str]:
    """Minimise the cost from ``x0``; ``fixed`` holds one coordinate at ``x0``'s value."""
    lows, highs = problem.lows, problem.highs
    keep = np.ones(x0.size, dtype=bool)
    if fixed is not None:
        keep[fixed] = False
    x0 = np.clip(x0, lows, highs)
    if not keep.any():
        return x0, problem.cost(x0), True, 'nothing to optimise'

    def full(z: NDArray[np.float64]) -> NDArray[np.float64]:
        x = x0.copy()
        x[keep] = z
        return x

    z0 = x0[keep]
    if problem.smooth:
        eps = 1e-9
        z0 = np.clip(z0, lows[keep] + eps, highs[keep] - eps)
        res = scipy.optimize.least_squares(
            lambda z: problem.residuals(full(z)),
            z0,
            bounds=(lows[keep], highs[keep]),
            method='trf',
            xtol=1e-10,
            ftol=1e-12,
            gtol=1e-10,
            max_nfev=100 * (z0.size + 1),
        )
        x = full(res.x)
        return x, problem.cost(x), bool(res.success), str(res.message)
    res = _nelder_mead(
        lambda z: problem.cost(full(z)),
        z0,
        list(zip(lows[keep], highs[keep])),
        0.05,
        None,
        {'xatol': 1e-6, 'fatol': 1e-12, 'maxiter': 200 * z0.size},
    )
    x = full(res.x)
    return x, problem.cost(x), bool(res.success), str(res.message)


def _sobol_starts(problem: _Problem, n: int, rng: RngLike) -> list[NDArray[np.float64]]:
    """The best ``n`` of a scrambled Sobol sample of the box (by cost)."""
    if n <= 0:
        return []
    lows, highs = problem.lows, problem.highs
    m = max(4, math.ceil(math.log2(8 * n * lows.size)))
    seed = int(generator(rng).integers(2**31))
    u = scipy.stats.qmc.Sobol(lows.size, scramble=True, rng=seed).random_base2(m)
    points = lows + u * (highs - lows)
    costs = np.array([problem.cost(p) for p in points])
    return [points[i] for i in np.argsort(costs)[:n]]


def _jacobian(problem: _Problem, x: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """Central-difference Jacobian of the residuals (steps inward at a bound)."""
    lows, highs = problem.lows, problem.highs
    cols = []
    for i in range(x.size):
        h = step
        xp, xm = x.copy(), x.copy()
        xp[i], xm[i] = min(x[i] + h, highs[i]), max(x[i] - h, lows[i])
        width = xp[i] - xm[i]
        cols.append((problem.residuals(xp) - problem.residuals(xm)) / width if width > 0 else 0)
    return np.column_stack(cols)


def _correlation(jac: NDArray[np.float64], s2: float) -> tuple[NDArray[np.float64], NDArray]:
    """Correlation matrix and standard errors from the Gauss-Newton covariance."""
    fisher = jac.T @ jac
    cov = np.linalg.pinv(fisher) * s2
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    influence = np.sqrt(np.diag(fisher))
    weak = influence <= 1e-8 * max(float(influence.max()), 1e-300)
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = cov / np.outer(sd, sd)
    corr[weak, :] = np.nan
    corr[:, weak] = np.nan
    sd[weak] = np.inf
    return corr, sd


def _inflation(problem: _Problem, x: NDArray[np.float64]) -> float:
    """Variance inflation ``tau = 1 + 2 sum_k rho_k`` of the residuals' autocorrelation.

    ``rho_k`` is pooled over the signals (each residual's autocovariance, summed, over the
    summed variance); the sum is Geyer's initial positive sequence (pairs
    ``rho_2m + rho_2m+1`` while positive). 1 for white residuals; at most ``n / 4``.
    """
    if not isinstance(problem, _WaveformProblem):
        return 1.0
    res = list(problem.parts(x)[0].values())
    n = res[0].size
    size = 1 << (2 * n - 1).bit_length()
    acov = np.zeros(n)
    for r in res:
        f = np.fft.rfft(r - r.mean(), size)
        acov += np.fft.irfft(f * np.conj(f), size)[:n]
    if acov[0] <= 0:
        return 1.0
    rho = acov / acov[0]
    tau = -1.0
    for m in range(n // 2):
        pair = rho[2 * m] + rho[2 * m + 1]
        if pair <= 0:
            break
        tau += 2.0 * pair
    return float(np.clip(tau, 1.0, n / 4.0))


# ============================================================================================
# Identifiability
# ============================================================================================


def _verdict(
    est: float, low: float, high: float, closed: tuple[bool, bool], factor: float, what: str
) -> tuple[bool, str]:
    if not closed[0] or not closed[1]:
        side = ' and '.join(
            s for s, c in zip(('the lower bound', 'the upper bound'), closed) if not c
        )
        return False, f'{what} interval reaches {side}: not determined by the data'
    ratio = high / low
    span = f'x{low / est:.3f}..x{high / est:.3f} of the estimate'
    if ratio > factor:
        return False, f'{what} interval {span} is wider than x{factor:g}'
    return True, f'{what} interval {span}, closed within the bounds'


def _profile(
    problem: _Problem,
    x_hat: NDArray[np.float64],
    cost_hat: float,
    i: int,
    threshold: float,
    se: float,
    notes: list[str],
) -> tuple[tuple[float, float], tuple[bool, bool], list[tuple[float, float]]]:
    """Walk the profile of coordinate ``i`` both ways; the crossings (ln theta) and points."""
    lows, highs = problem.lows, problem.highs
    points = [(float(x_hat[i]), 0.0)]
    ends, closed = [lows[i], highs[i]], [False, False]
    step0 = float(np.clip(2.0 * se if math.isfinite(se) else 0.2, 0.01, 0.25))
    name = problem.free[i]
    for side, direction in enumerate((-1.0, 1.0)):
        x, prev_u, prev_d, step = x_hat.copy(), float(x_hat[i]), 0.0, step0
        bound = lows[i] if direction < 0 else highs[i]
        if abs(prev_u - bound) < _BOUND_TOL:
            continue
        for _ in range(20):
            u = prev_u + direction * step
            u = max(u, bound) if direction < 0 else min(u, bound)
            x = x.copy()
            x[i] = u
            x, c, _, _ = _local_fit(problem, x, fixed=i)
            delta = c - cost_hat
            if delta < -1e-6 * max(abs(cost_hat), 1e-300) and delta < -1e-3 * threshold:
                notes.append(
                    f'the {name} profile found a lower cost ({c:.6g} < {cost_hat:.6g}): '
                    f'the fit ended in a local minimum'
                )
            delta = max(delta, 0.0)
            points.append((u, delta))
            if delta >= threshold:
                a, b = math.sqrt(prev_d), math.sqrt(delta)
                f = (math.sqrt(threshold) - a) / (b - a) if b > a else 1.0
                ends[side], closed[side] = prev_u + f * (u - prev_u), True
                break
            if u == bound:
                break
            prev_u, prev_d, step = u, delta, step * 1.8
    points.sort()
    return (ends[0], ends[1]), (closed[0], closed[1]), points


# ============================================================================================
# fit_body
# ============================================================================================


def _check_choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ParameterError(f'{name} = {value!r} is not supported; use one of {allowed}')


def fit_body(
    typical_beat: AorticWaves | ArrayLike,
    measured: MeasuredEnsemble,
    *,
    free: Sequence[str] = DEFAULT_FREE,
    params: BodyParams = BodyParams(),
    bounds: Mapping[str, tuple[float, float]] | None = None,
    form: str = 'waveform',
    signals: Sequence[str] | None = None,
    identifiability: str = 'profile',
    aorta: AortaParams = AortaParams(),
    force_rate: float | None = None,
    max_shift: float = 0.005,
    starts: int = 4,
    specs: Mapping[str, SignalSpec] | None = None,
    lowpass: float | None = 30.0,
    confidence: float = 0.95,
    max_ci_factor: float = 1.5,
    n_bootstrap: int = 100,
    rng: RngLike = 0,
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Calibrate body parameters to one person's measured ensemble BCG (module notes).

    Parameters
    ----------
    typical_beat : AorticWaves or array_like
        One representative beat of the person's aortic BP (periodic, P0's foot at its onset;
        multi-beat waves are reduced with ``representative_waves``), or one period of the
        force BCG (N) from the onset, at ``force_rate``.
    measured : MeasuredEnsemble
        The person's ensemble over one beat, aligned on the same onset.
    free : sequence of str
        BodyParams names to fit; default ``('c14', 'c5', 'k5')`` (the paper's).
    params : BodyParams
        Start; the parameters not in `free` stay at these values. Default Table 1.
    bounds : mapping, optional
        ``{name: (low, high)}`` SI; default ``start / 4 .. start * 4``.
    form : str
        ``'waveform'`` (default) or ``'paper'`` (eq. 4 on the measured amplitudes).
    signals : sequence of str, optional
        Signals to fit, of ``('scale', 'wrist')``; default every signal the ensemble holds.
    identifiability : str
        ``'profile'`` (default), ``'bootstrap'`` (the ensemble must keep its beats) or
        ``'none'``.
    aorta : AortaParams
        Areas of eq. 1.
    force_rate : float, optional
        Hz of a force-array typical beat; default the ensemble's rate.
    max_shift : float
        Bound of the nuisance time shift, s (waveform form; 0 = no shift). Default 5 ms.
    starts : int
        Local searches (waveform form): from the start and from the best ``starts - 1``
        points of a Sobol sample of the box. >= 1.
    specs : mapping, optional
        Wave windows for the paper form (``{'scale': SignalSpec, 'wrist': SignalSpec}``).
    lowpass : float or None
        Paper form: Hz of the zero-phase low-pass applied to the ensemble before its waves
        are measured (default 30; None = none). Its bias on a noise-free ensemble of the
        test suite's subject: -1.7 % (scale I-J), -1.1 % (wrist J-K), < 0.3 % (the others).
    confidence : float
        Of the intervals, in (0, 1); default 0.95.
    max_ci_factor : float
        ``ci_high / ci_low`` above which a parameter counts as not identifiable (> 1).
    n_bootstrap : int
        Bootstrap replicates (>= 10).
    rng : Generator, int or None
        Seeds the Sobol starts and the bootstrap.
    progress : callable, optional
        Called with one line per stage (for a CLI's stderr).

    Returns
    -------
    FitResult

    Raises
    ------
    ParameterError
        An unknown / repeated free name, invalid bounds, an unknown form, signal or method,
        an out-of-range option.
    InputError
        An unusable beat or ensemble (no signal asked for, rates or lengths that do not fit).
    """
    say = progress or (lambda line: None)
    free = check_free(free)
    _check_choice('form', form, FORMS)
    _check_choice('identifiability', identifiability, IDENTIFIABILITY)
    if not isinstance(measured, MeasuredEnsemble):
        raise InputError(f'measured must be a MeasuredEnsemble, got {type(measured).__name__}')
    sigs = measured.signals if signals is None else tuple(signals)
    if isinstance(signals, str):
        sigs = (signals,)
    for s in sigs:
        _check_choice('signal', s, SIGNALS)
    if not sigs or len(set(sigs)) != len(sigs):
        raise ParameterError(f'signals = {list(sigs)}: name each of {SIGNALS} at most once')
    absent = [s for s in sigs if getattr(measured, s) is None]
    if absent:
        raise InputError(f'the measured ensemble has no {", ".join(absent)} signal to fit')
    sigs = tuple(s for s in SIGNALS if s in sigs)
    if not (math.isfinite(max_shift) and 0.0 <= max_shift <= 0.05):
        raise ParameterError(f'max_shift = {max_shift!r} s must be in [0, 0.05]')
    if not (isinstance(starts, (int, np.integer)) and starts >= 1):
        raise ParameterError(f'starts = {starts!r} must be an integer >= 1')
    if lowpass is not None and not (
        math.isfinite(lowpass) and 0 < lowpass < 0.5 * measured.sample_rate
    ):
        raise ParameterError(
            f'lowpass = {lowpass!r} Hz must lie in (0, {0.5 * measured.sample_rate:g}) '
            f'(the Nyquist frequency), or be None'
        )
    if not (0.0 < confidence < 1.0):
        raise ParameterError(f'confidence = {confidence!r} must lie in (0, 1)')
    if not (math.isfinite(max_ci_factor) and max_ci_factor > 1.0):
        raise ParameterError(f'max_ci_factor = {max_ci_factor!r} must be finite and > 1')
    if identifiability == 'bootstrap':
        if not measured.has_beats or measured.n_beats < 2:
            raise ParameterError(
                "identifiability='bootstrap' needs the beats: build the ensemble with "
                'MeasuredEnsemble.from_beats from >= 2 beats'
            )
        if not n_bootstrap >= 10:
            raise ParameterError(f'n_bootstrap = {n_bootstrap!r} must be >= 10')
    box = _resolve_bounds(params, free, bounds)
    is_waves = isinstance(typical_beat, AorticWaves) or (
        isinstance(typical_beat, Sequence)
        and bool(typical_beat)
        and all(isinstance(w, AorticWaves) for w in typical_beat)
    )
    rate = measured.sample_rate if is_waves or force_rate is None else force_rate
    beat = _Beat.prepare(typical_beat, rate, aorta, specs)  # type: ignore[arg-type]
    span = measured.n_samples / measured.sample_rate
    if span > 1.5 * beat.period:
        raise InputError(
            f'the ensemble spans {span:.3f} s ({measured.n_samples} samples at '
            f'{measured.sample_rate:g} Hz), more than 1.5 periods of the typical beat '
            f'({beat.period:.3f} s): check the sample rates'
        )
    notes: list[str] = []
    waveform = _WaveformProblem(
        beat, params, free, box, measured, sigs, max_shift if form == 'waveform' else 0.0
    )
    problem: _Problem
    amplitudes: dict[str, dict[str, float]] = {}
    if form == 'waveform':
        problem = waveform
        x0 = np.zeros(len(free) + waveform.n_nuisance)
        cost_start = problem.cost(x0)
        say(f'fit: waveform, {len(free)} free, {starts} start(s)')
        candidates = [x0] + _sobol_starts(problem, starts - 1, rng)
        best: tuple[Any, ...] | None = None
        for x_start in candidates:
            out = _local_fit(problem, x_start)
            if best is None or out[1] < best[1]:
                best = out
        assert best is not None
        x_hat, cost_hat, success, message = best
    else:
        measured_amps, amp_notes = _measured_amplitudes(measured, sigs, specs, lowpass)
        notes += amp_notes
        if not measured_amps:
            raise InputError('no wave-to-wave amplitude could be measured on the ensemble')
        targets = Targets.from_amplitudes(measured_amps, tuple(measured_amps))
        problem = _PaperProblem(beat, params, free, box, targets)
        say(f'fit: paper eq. 4 on {", ".join(measured_amps)}')
        cal = calibrate(
            typical_beat,  # type: ignore[arg-type]
            rate,
            params=params,
            free=free,
            bounds=box,
            targets=targets,
            aorta=aorta,
            specs=specs,
        )
        problem.n_evaluations += cal.n_evaluations
        x_hat = np.log(np.array([getattr(cal.params, n) for n in free]) / problem.theta0)
        x_hat = np.clip(x_hat, problem.lows, problem.highs)
        cost_hat, cost_start = problem.cost(x_hat), cal.j_before
        success, message = cal.success, cal.message
        model_amps = beat.amplitudes(problem.params(x_hat))
        amplitudes = {
            t: {'measured': a, 'model': float(model_amps[t])} for t, a in measured_amps.items()
        }
    fitted_params = problem.params(x_hat)
    x_wave = np.log(np.array([getattr(fitted_params, n) for n in free]) / waveform.theta0)
    if waveform.n_nuisance:
        x_wave = np.append(x_wave, x_hat[-1])
    residual = waveform.relative_rms(x_wave)
    _, offsets, fitted = waveform.parts(x_wave)

    lows, highs = problem.lows, problem.highs
    on_bound = tuple(
        n for n, x, lo, hi in zip(free, x_hat, lows, highs) if min(x - lo, hi - x) < _BOUND_TOL
    )
    for n in on_bound:
        notes.append(f'{n} ended on its bound ({getattr(fitted_params, n):.6g})')

    # noise variance and the local (Fisher) picture
    if form == 'waveform':
        dof = problem.n_data - x_hat.size - problem.n_hidden
        inflation = _inflation(problem, x_hat)
        s2 = max(cost_hat, 1e-300) / max(dof, 1) * inflation
        jac = _jacobian(problem, x_hat, 1e-5)
    else:
        inflation = 1.0
        sigma = {s: _ensemble_noise(measured, s) for s in sigs}
        terms = problem.targets.terms()  # type: ignore[attr-defined]
        s2 = float(np.mean([2.0 * sigma[TERMS[t][0]] ** 2 / a for t, a in terms.items()]))
        jac = _jacobian(problem, x_hat, 1e-3)
    corr, se = _correlation(jac, s2)
    names = free + (('shift',) if problem.n_nuisance else ())
    threshold = float(scipy.stats.chi2.ppf(confidence, 1)) * s2

    ident: dict[str, dict[str, Any]] = {}
    profiles: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    if identifiability == 'profile':
        say(f'identifiability: profile likelihood of {", ".join(free)}')
        for i, name in enumerate(free):
            (lo_u, hi_u), closed, points = _profile(
                problem, x_hat, cost_hat, i, threshold, float(se[i]), notes
            )
            theta0 = problem.theta0[i]
            est, low, high = (theta0 * math.exp(v) for v in (x_hat[i], lo_u, hi_u))
            ok, reason = _verdict(est, low, high, closed, max_ci_factor, 'profile')
            if name in on_bound:
                ok, reason = False, 'estimate on its bound; ' + reason
            ident[name] = {
                'estimate': est,
                'ci_low': low,
                'ci_high': high,
                'identifiable': ok,
                'reason': reason,
                'se_log': float(se[i]),
            }
            u, d = np.array(points).T
            profiles[name] = (theta0 * np.exp(u), d)
    elif identifiability == 'bootstrap':
        say(f'identifiability: bootstrap, {n_bootstrap} replicates over {measured.n_beats} beats')
        ident = _bootstrap(
            measured,
            beat,
            params,
            free,
            box,
            sigs,
            form,
            specs,
            problem,
            x_hat,
            se,
            confidence,
            max_ci_factor,
            n_bootstrap,
            rng,
            waveform.max_shift,
            lowpass,
        )
    return FitResult(
        params=fitted_params,
        free=free,
        start=params,
        bounds=box,
        form=form,
        signals=sigs,
        weighting=waveform.weighting,
        residual=residual,
        noise=dict(waveform.noise),
        cost=float(cost_hat),
        cost_start=float(cost_start),
        shift=waveform.shift_of(x_wave),
        offsets={s: offsets[s] / _UNIT[s] for s in sigs},
        n_evaluations=problem.n_evaluations + (waveform.n_evaluations if form == 'paper' else 0),
        success=bool(success),
        message=message,
        on_bound=on_bound,
        identifiability=ident,
        identifiability_method=identifiability,
        confidence=float(confidence),
        correlation=corr,
        correlation_names=names,
        noise_variance=float(s2),
        inflation=float(inflation),
        threshold=threshold,
        profiles=profiles,
        amplitudes=amplitudes,
        fitted={s: fitted[s] / _UNIT[s] for s in sigs},
        notes=tuple(dict.fromkeys(notes)),
    )


def _ensemble_noise(measured: MeasuredEnsemble, signal: str) -> float:
    """The ensemble's per-sample noise SD (µm, mm/s²): SE from the SD, else diff2's MAD."""
    sd = getattr(measured, f'sd_{signal}')
    if sd is not None and measured.n_beats > 1:
        return float(np.sqrt(np.mean(sd**2)) / math.sqrt(measured.n_beats)) * _UNIT[signal]
    d2 = np.diff(getattr(measured, signal) * _UNIT[signal], 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _bootstrap(
    measured: MeasuredEnsemble,
    beat: _Beat,
    params: BodyParams,
    free: tuple[str, ...],
    box: dict,
    sigs: tuple[str, ...],
    form: str,
    specs: Mapping[str, SignalSpec] | None,
    problem: _Problem,
    x_hat: NDArray[np.float64],
    se: NDArray[np.float64],
    confidence: float,
    factor: float,
    n_bootstrap: int,
    rng: RngLike,
    max_shift: float,
    lowpass: float | None,
) -> dict[str, dict[str, Any]]:
    """Percentile intervals over beat-resampled refits (module notes)."""
    gen = generator(rng)
    samples = []
    for _ in range(n_bootstrap):
        rows = gen.integers(0, measured.n_beats, measured.n_beats)
        replicate = measured.resampled(rows)
        rep: _Problem
        if form == 'waveform':
            rep = _WaveformProblem(beat, params, free, box, replicate, sigs, max_shift)
        else:
            amps, _ = _measured_amplitudes(replicate, sigs, specs, lowpass)
            keep = {t: a for t, a in amps.items() if t in problem.targets.terms()}  # type: ignore[attr-defined]
            if not keep:
                continue
            rep = _PaperProblem(beat, params, free, box, Targets.from_amplitudes(keep, tuple(keep)))
        x, _, _, _ = _local_fit(rep, x_hat.copy())
        problem.n_evaluations += rep.n_evaluations
        samples.append(x[: len(free)])
    u = np.array(samples)
    alpha = 0.5 * (1.0 - confidence)
    out = {}
    for i, name in enumerate(free):
        theta0 = problem.theta0[i]
        lo_u, hi_u = np.quantile(u[:, i], [alpha, 1.0 - alpha])
        at_bound = np.mean(
            (u[:, i] - problem.lows[i] < _BOUND_TOL) | (problem.highs[i] - u[:, i] < _BOUND_TOL)
        )
        closed = (lo_u - problem.lows[i] >= _BOUND_TOL, problem.highs[i] - hi_u >= _BOUND_TOL)
        est, low, high = (theta0 * math.exp(v) for v in (x_hat[i], lo_u, hi_u))
        ok, reason = _verdict(est, low, high, closed, factor, f'bootstrap ({len(u)} replicates)')
        if at_bound >= 0.05:
            ok, reason = (
                False,
                f'{100 * at_bound:.0f} % of the replicates end on a bound; ' + reason,
            )
        out[name] = {
            'estimate': est,
            'ci_low': low,
            'ci_high': high,
            'identifiable': ok,
            'reason': reason,
            'se_log': float(se[i]),
        }
    return out
