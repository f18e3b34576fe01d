"""Calibration of the body model to experimental wave amplitudes (Yousefian et al. 2019, eq. 4).

The paper (Section 2.4, "Model Calibration") calibrates the model as follows: the
representative (group-average) aortic BP waves give the typical force BCG (eq. 1); the
transfer functions :math:`H_s(s)`, :math:`H_w(s)` (eq. 2) give the typical scale
displacement and wrist acceleration; ``c5``, ``k5`` and the high-sensitivity damping ``c14``
are tuned to minimise (eq. 4)

.. math:: J = \\sum_{w} \\frac{\\left(A_w^{(M)} - A_w^{(E)}\\right)^2}{A_w^{(E)}}

over the amplitudes of the scale I, J, K and wrist J, K, L waves (M = model,
E = experiment). :func:`calibrate` does this with :mod:`scipy.optimize` in log-parameter
space, within bounds; :func:`objective` is ``J`` for one parameter set.

Typical beat: the periodic steady state
---------------------------------------
The representative beat is one period ``T`` of P0, P1, P2 (``averaging.representative_waves``:
P0's foot at sample 0). Its force BCG ``F`` (eq. 1) is periodic, and the model's response
to the beat repeated for ever is computed exactly, in the frequency domain: with ``F_k``
the discrete Fourier coefficients of the ``N`` samples of one period,
:math:`y(t) = \\sum_k H(j\\omega_k) F_k e^{j\\omega_k t}`, :math:`\\omega_k = 2\\pi k/T`,
:math:`|k| < N/2` (the Nyquist bin is dropped), ``H`` from
:func:`bcg_nodes.core.body.frequency_response` (the continuous model, no discretisation
error). This equals the last beat of the streaming filter run on the beat repeated many
times (:func:`bcg_nodes.core.pipeline.run_model`; 8 repeats agree to 1e-4 of the
peak-to-peak at 500 Hz). One evaluation is a ``(N/2) x 5 x 5`` complex solve plus the wave
search, about 1 ms at ~500 Hz.

Waves are found in ``y`` sampled at ``N`` points with the project's detector
(:func:`bcg_nodes.core.waves.detect_waves`, default windows :data:`~bcg_nodes.core.waves.SCALE`,
:data:`~bcg_nodes.core.waves.WRIST`, onset = P0's foot, end = one period later). Each
wave's time and value are then refined to the exact extremum of the band-limited periodic
``y(t)`` by Newton steps on its Fourier series (the detector's three-point parabola
differs by ~1e-4 relative at 500 Hz, but jumps when the extreme sample changes, which would
make ``J`` stair-stepped).

Amplitude definitions and units
-------------------------------
Scale amplitudes in **micrometres**, wrist amplitudes in **mm/s^2** (the units of the paper's
Table 2; ``J`` is computed in these units, so its scale terms are in um and its wrist terms
in mm/s^2, as eq. 4 is printed). Two kinds of amplitude, either can be targeted
(:class:`Targets`):

* **wave-to-wave** (``scale_ij``, ``scale_jk``, ``wrist_jk``, ``wrist_kl``): the value at
  the second wave minus the value at the first, signed by the second wave's polarity, i.e.
  ``J - I`` and ``J - K`` (scale), ``J - K`` and ``L - K`` (wrist): positive when the peak
  lies above the valley. These are the Table 2 quantities (the detector's
  ``PairResult.amplitude`` up to the sign).
* **wave** (``scale_i`` ... ``wrist_l``): the value at the wave minus the value at the beat
  onset (P0's foot), signed by the wave's polarity (a valley's amplitude is its depth below
  the onset level). The literal quantities of eq. 4; offset-free, like the pairs (a scale
  displacement has an arbitrary static offset). Table 2 gives none, so they have no
  default.

Default targets (:class:`Targets`), from Table 2's experimental row (N = 10, mean):
scale I-J 1.72 um and J-K 1.65 um; wrist J-K 73 mm/s^2 and K-L 52 mm/s^2. Eq. 4 has three
terms per signal, Table 2 reports two wave-to-wave amplitudes per signal: the I-J and J-K
(scale) and J-K and K-L (wrist) amplitudes span the same three waves of each signal, so the
default ``J`` has these four terms. (The paper's own targets, averages over its Data 2
subjects of per-wave amplitudes, are not printed; Table 2's experimental wave-to-wave means
over the same 10 subjects are the closest printed quantities.) Because eq. 4 divides each
squared error by its target, ``J`` has the units of the amplitudes, so with these units a
wrist term (tens of mm/s^2) weighs far more than a scale term (about 1 um): a 1 % error
costs ``1e-4 A_E``, 0.0073 for the wrist J-K against 0.00017 for the scale I-J. That is
eq. 4 as printed; rescale the targets' units yourself if another balance is wanted.

Detector note: the default :data:`~bcg_nodes.core.waves.SCALE` K window is 0.02-0.15 s
after J (the deepest valley in it wins). The typical scale beat near Table 1 has two valleys
of about equal depth after J, ~90 ms and ~200 ms after it; the 0.15 s window holds only the
first (the paper's scale J-K interval is 92 ms). On the test suite's representative beat
(``cohort.generate_cohort(20, rng=2019)``, 500 Hz) no default-window wave amplitude steps when
c14, c5 or k5 alone moves over 0.25-4 x Table 1. With a longer window, e.g.
``{'scale': SCALE.with_windows(K=(0.02, 0.20))}``, both valleys compete: which one is K
switches with the parameters (on that beat at about 0.97, 0.99 and 1.02 x c14, and at
0.49, 1.08 and 1.46 x c5), and ``J`` steps there.

A missing wave (no local extremum in its window) gives each term that needs it the finite
value ``MISSING_FACTOR * A_E`` (that of an error of ``sqrt(MISSING_FACTOR) = 10`` times the
target), so ``J`` is never NaN.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from bcg_nodes.core.aorta import AortaParams, force_bcg
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import representative_waves
from bcg_nodes.core.body import BodyParams, frequency_response
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.waves import SCALE, WRIST, SignalResult, SignalSpec, detect_waves

__all__ = [
    'DEFAULT_FREE',
    'DEFAULT_RANGE',
    'METHODS',
    'MISSING_FACTOR',
    'TERMS',
    'CalibrationResult',
    'HistoryEntry',
    'Targets',
    'calibrate',
    'check_free',
    'model_amplitudes',
    'objective',
    'penalty',
]

#: The paper's calibrated parameters (Section 3: spinal damping c14, scale c5, k5).
DEFAULT_FREE: tuple[str, ...] = ('c14', 'c5', 'k5')
#: A term whose model amplitude is missing counts ``MISSING_FACTOR * A_E``.
MISSING_FACTOR: float = 100.0
#: Default bounds: ``[nominal / DEFAULT_RANGE, nominal * DEFAULT_RANGE]`` (0.25x .. 4x).
DEFAULT_RANGE: float = 4.0

_SCALE_UNIT = 1e6  # m -> um
_WRIST_UNIT = 1e3  # m/s^2 -> mm/s^2
#: Every amplitude term: name -> (signal, from wave or None for the onset, to wave).
TERMS: dict[str, tuple[str, str | None, str]] = {
    'scale_ij': ('scale', 'I', 'J'),
    'scale_jk': ('scale', 'J', 'K'),
    'wrist_jk': ('wrist', 'J', 'K'),
    'wrist_kl': ('wrist', 'K', 'L'),
    'scale_i': ('scale', None, 'I'),
    'scale_j': ('scale', None, 'J'),
    'scale_k': ('scale', None, 'K'),
    'wrist_j': ('wrist', None, 'J'),
    'wrist_k': ('wrist', None, 'K'),
    'wrist_l': ('wrist', None, 'L'),
}
_UNITS = {'scale': 'µm', 'wrist': 'mm/s²'}  # display spelling, as every table and figure


# ============================================================================================
# Targets and the penalty (eq. 4)
# ============================================================================================


@dataclasses.dataclass(frozen=True)
class Targets:
    """Experimental amplitudes :math:`A^{(E)}` of eq. 4; ``None`` leaves a term out.

    Scale values in micrometres, wrist values in mm/s^2 (definitions in the module notes).
    Defaults: Table 2, experiment (N = 10) means.

    Parameters
    ----------
    scale_ij, scale_jk : float or None
        Scale displacement I-J (``J - I``) and J-K (``J - K``) amplitudes, um
        (default 1.72 and 1.65).
    wrist_jk, wrist_kl : float or None
        Wrist acceleration J-K (``J - K``) and K-L (``L - K``) amplitudes, mm/s^2
        (default 73 and 52).
    scale_i, scale_j, scale_k, wrist_j, wrist_k, wrist_l : float or None
        Single-wave amplitudes relative to the value at the beat onset, signed by the
        wave's polarity (um, mm/s^2); default None (not in Table 2).

    Raises
    ------
    ValueError
        If a value is not None and not a finite number > 0, or no term is set.

    Examples
    --------
    >>> Targets().terms()
    {'scale_ij': 1.72, 'scale_jk': 1.65, 'wrist_jk': 73.0, 'wrist_kl': 52.0}
    >>> Targets(wrist_jk=None, wrist_kl=None).terms()
    {'scale_ij': 1.72, 'scale_jk': 1.65}
    """

    scale_ij: float | None = 1.72
    scale_jk: float | None = 1.65
    wrist_jk: float | None = 73.0
    wrist_kl: float | None = 52.0
    scale_i: float | None = None
    scale_j: float | None = None
    scale_k: float | None = None
    wrist_j: float | None = None
    wrist_k: float | None = None
    wrist_l: float | None = None

    def __post_init__(self) -> None:
        for name in TERMS:
            value = getattr(self, name)
            if value is None:
                continue
            unit = _UNITS[TERMS[name][0]]
            real = not isinstance(value, bool) and isinstance(
                value, (int, float, np.integer, np.floating)
            )
            if not real or not math.isfinite(float(value)) or float(value) <= 0.0:
                raise ParameterError(
                    f'Targets.{name} = {value!r} is not allowed: a target amplitude must be '
                    f'finite and > 0 ({unit}), since eq. 4 divides by it; use None to leave '
                    f'the term out'
                )
            object.__setattr__(self, name, float(value))
        if not self.terms():
            raise ParameterError('Targets: every term is None; set at least one target amplitude')

    def terms(self) -> dict[str, float]:
        """The set targets, ``{term: A_E}`` (um or mm/s^2), in :data:`TERMS` order."""
        return {name: getattr(self, name) for name in TERMS if getattr(self, name) is not None}

    @classmethod
    def from_amplitudes(
        cls, amplitudes: Mapping[str, float], terms: Sequence[str] | None = None
    ) -> Targets:
        """Targets equal to given (e.g. model) amplitudes; every other term None.

        Parameters
        ----------
        amplitudes : mapping
            ``{term: amplitude}``, e.g. from :func:`model_amplitudes`.
        terms : sequence of str, optional
            The terms to keep; default the four Table 2 pair terms.
        """
        keep = ('scale_ij', 'scale_jk', 'wrist_jk', 'wrist_kl') if terms is None else terms
        unknown = sorted(set(keep) - set(TERMS))
        if unknown:
            raise ParameterError(f'unknown term(s) {unknown}; valid terms: {", ".join(TERMS)}')
        values: dict[str, float | None] = {name: None for name in TERMS}
        values.update({name: float(amplitudes[name]) for name in keep})
        return cls(**values)


def penalty(model: Mapping[str, float], targets: Targets = Targets()) -> float:
    """The penalty J of eq. 4: ``sum((A_M - A_E)**2 / A_E)`` over the set target terms.

    Parameters
    ----------
    model : mapping
        Model amplitudes ``{term: A_M}`` in the target units (um, mm/s^2); a term that is
        absent or not finite (a missing wave) contributes ``MISSING_FACTOR * A_E``.
    targets : Targets

    Returns
    -------
    float
        J, finite, >= 0 (um for scale terms plus mm/s^2 for wrist terms, as printed).

    Examples
    --------
    >>> penalty({'scale_ij': 2.0, 'scale_jk': 1.0}, Targets(scale_ij=1.0, scale_jk=2.0,
    ...         wrist_jk=None, wrist_kl=None))
    1.5
    """
    total = 0.0
    for name, target in targets.terms().items():
        value = model.get(name, math.nan)
        if value is None or not math.isfinite(value):
            total += MISSING_FACTOR * target
        else:
            total += (value - target) ** 2 / target
    return float(total)


# ============================================================================================
# The typical beat and its wave amplitudes
# ============================================================================================


class _Beat:
    """One period of the force BCG as Fourier coefficients; steady-state responses."""

    def __init__(
        self,
        force: NDArray[np.float64],
        period: float,
        onset: float,
        n_out: int,
        specs: tuple[SignalSpec, SignalSpec],
    ) -> None:
        n_in = force.size
        coef = np.fft.rfft(force) / n_in
        k_max = min((n_in - 1) // 2, (n_out - 1) // 2)  # drop Nyquist bins
        coef = coef[: k_max + 1]
        self.omega = 2.0 * np.pi * np.arange(k_max + 1) / period  # rad/s
        coef = coef * np.exp(1j * self.omega * onset)  # onset moved to t = 0
        self.coef = coef
        self.freq = self.omega / (2.0 * np.pi)
        self.period = period
        self.n = n_out
        self.fs = n_out / period
        self.specs = specs

    @classmethod
    def prepare(
        cls,
        waves_or_force: AorticWaves | Sequence[AorticWaves] | ArrayLike,
        fs: float | None,
        aorta: AortaParams,
        specs: Mapping[str, SignalSpec] | None,
    ) -> _Beat:
        spec = (
            (SCALE, WRIST)
            if specs is None
            else (specs.get('scale', SCALE), specs.get('wrist', WRIST))
        )
        if fs is not None and not (math.isfinite(fs) and fs > 0):
            raise ParameterError(f'fs = {fs!r} Hz is not allowed: it must be finite and > 0')
        if isinstance(waves_or_force, AorticWaves) or (
            isinstance(waves_or_force, Sequence)
            and waves_or_force
            and all(isinstance(w, AorticWaves) for w in waves_or_force)
        ):
            waves = waves_or_force
            if not (isinstance(waves, AorticWaves) and waves.periodic):
                waves = representative_waves(waves)  # type: ignore[arg-type]
            assert isinstance(waves, AorticWaves)
            onset = 0.0
            if waves.onset_times is not None and waves.onset_times.size:
                onset = float(waves.onset_times[0] - waves.start_time)
            force = force_bcg(waves.p0, waves.p1, waves.p2, aorta)
            period = waves.duration
            n_out = force.size if fs is None else int(round(period * fs))
        else:
            force = np.asarray(waves_or_force, dtype=np.float64)
            if fs is None:
                raise ParameterError('fs (Hz) is required when the input is a force array')
            if force.ndim != 1 or force.size < 16:
                raise InputError(
                    f'the force must be one period of the force BCG (N) as a '
                    f'1-D array of >= 16 samples, got shape {force.shape}'
                )
            if not np.isfinite(force).all():
                raise InputError('the force holds non-finite samples')
            period, onset, n_out = force.size / fs, 0.0, force.size
        if n_out < 16:
            raise ParameterError(f'{n_out} samples per beat is too few; raise fs')
        return cls(force, period, onset, n_out, spec)

    # -- responses ------------------------------------------------------------------------

    def response(self, params: BodyParams) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """Fourier coefficients of x5 (um) and a2 (mm/s^2), k = 0..k_max."""
        h = frequency_response(params, self.freq, ('x5', 'a2'))
        return h[0] * self.coef * _SCALE_UNIT, h[1] * self.coef * _WRIST_UNIT

    def samples(self, c: NDArray[np.complex128]) -> NDArray[np.float64]:
        """The periodic signal at ``n`` points of one period (t = 0 is the onset)."""
        full = np.zeros(self.n // 2 + 1, dtype=complex)
        full[: c.size] = c
        return np.fft.irfft(full * self.n, n=self.n)

    def _eval(
        self, c: NDArray[np.complex128], t: NDArray[np.float64], order: int
    ) -> NDArray[np.float64]:
        """``d^order y / dt^order`` at times ``t`` (s) of the Fourier series ``c``."""
        e = np.exp(1j * np.outer(t, self.omega)) @ (c * (1j * self.omega) ** order)
        return 2.0 * e.real - (c[0] * (0 if order else 1)).real

    def refine(
        self, c: NDArray[np.complex128], t: NDArray[np.float64], polarity: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Values at the exact extrema of the series near times ``t`` (s).

        Newton steps on dy/dt, each within half a sample and all within one sample of the
        start; where the curvature has the wrong sign the value at ``t`` is kept.
        """
        dt = 1.0 / self.fs
        d_c = c * (1j * self.omega)
        dd_c = d_c * (1j * self.omega)
        tk = t.copy()
        for _ in range(6):
            e = np.exp(1j * np.outer(tk, self.omega))
            d1, d2 = 2.0 * (e @ d_c).real, 2.0 * (e @ dd_c).real
            ok = polarity * d2 < 0.0
            step = np.where(ok, np.clip(-d1 / np.where(ok, d2, 1.0), -0.5 * dt, 0.5 * dt), 0.0)
            tk = np.clip(tk + step, t - dt, t + dt)
            if np.all(np.abs(step) < 1e-9 * dt):
                break
        tk = np.where(ok, tk, t)
        return self._eval(c, tk, 0)

    def waves(
        self, c: NDArray[np.complex128], spec: SignalSpec
    ) -> tuple[SignalResult, dict[str, float]]:
        """Detector result on the samples and the refined value of each found wave."""
        m = 3
        y = self.samples(c)
        x = np.concatenate([y[-m:], y, y[:m]])
        found = detect_waves(x, self.fs, float(m), spec, end=float(m + self.n))
        hits = [w for w in found.waves if w.found]
        if not hits:
            return found, {}
        values = self.refine(
            c,
            np.array([w.time_after_onset for w in hits]),
            np.array([float(w.polarity) for w in hits]),
        )
        return found, {w.label: float(v) for w, v in zip(hits, values)}

    def amplitudes(self, params: BodyParams) -> dict[str, float]:
        """Every :data:`TERMS` amplitude (um, mm/s^2), NaN where a wave is missing."""
        out: dict[str, float] = {}
        for signal, c, spec in zip(('scale', 'wrist'), self.response(params), self.specs):
            result, values = self.waves(c, spec)
            base = float(self._eval(c, np.zeros(1), 0)[0])
            polarity = {w.label: w.polarity for w in result.waves}
            for name, (sig, first, second) in TERMS.items():
                if sig != signal:
                    continue
                ref = base if first is None else values.get(first, math.nan)
                value = values.get(second, math.nan)
                out[name] = polarity.get(second, 1) * (value - ref)
        return {name: out[name] for name in TERMS}


def model_amplitudes(
    params: BodyParams,
    waves_or_force: AorticWaves | Sequence[AorticWaves] | ArrayLike,
    fs: float | None = None,
    *,
    aorta: AortaParams = AortaParams(),
    specs: Mapping[str, SignalSpec] | None = None,
) -> dict[str, float]:
    """Wave amplitudes of the model's periodic steady-state typical beat.

    Parameters
    ----------
    params : BodyParams
    waves_or_force : AorticWaves, sequence of AorticWaves, or array_like
        A periodic representative beat (``averaging.representative_waves``; P0's foot at its
        first onset time), multi-beat waves or a group of recordings (reduced with
        ``averaging.representative_waves``), or one period of the force BCG (N) starting at the
        beat onset.
    fs : float, optional
        Hz. Required for a force array (its sample rate). For waves: the rate at which the
        response is sampled for the wave search (``round(T fs)`` points per period ``T``);
        default the waves' own rate.
    aorta : AortaParams
        Areas of eq. 1.
    specs : mapping, optional
        ``{'scale': SignalSpec, 'wrist': SignalSpec}``; default
        :data:`~bcg_nodes.core.waves.SCALE`, :data:`~bcg_nodes.core.waves.WRIST`.

    Returns
    -------
    dict
        ``{term: amplitude}`` for every term of :data:`TERMS` (scale um, wrist mm/s^2;
        definitions in the module notes), NaN where a wave is missing.
    """
    return _Beat.prepare(waves_or_force, fs, aorta, specs).amplitudes(params)


def objective(
    params: BodyParams,
    waves_or_force: AorticWaves | Sequence[AorticWaves] | ArrayLike,
    fs: float | None = None,
    *,
    targets: Targets = Targets(),
    aorta: AortaParams = AortaParams(),
    specs: Mapping[str, SignalSpec] | None = None,
) -> float:
    """J of eq. 4 for one parameter set: ``penalty(model_amplitudes(...), targets)``.

    Arguments as in :func:`model_amplitudes`. Returns a finite float >= 0.
    """
    return penalty(model_amplitudes(params, waves_or_force, fs, aorta=aorta, specs=specs), targets)


# ============================================================================================
# Calibration
# ============================================================================================


@dataclasses.dataclass(frozen=True)
class HistoryEntry:
    """The optimiser's state after one iteration (iteration 0 = the start).

    Attributes
    ----------
    iteration : int
    j : float
        J (eq. 4) at ``values``.
    values : dict
        The free parameters, SI units (N*s/m, N/m, kg).
    n_evaluations : int
        Objective evaluations so far.
    stage : str
        ``'start'``; ``'global'`` (a differential-evolution generation's best) or
        ``'polish'`` (a Nelder-Mead iteration after it); ``'local'`` (an iteration of a
        local method); ``'best'`` (the best point evaluated, when no iteration ended there).
    """

    iteration: int
    j: float
    values: dict[str, float]
    n_evaluations: int
    stage: str


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes
    ----------
    params : BodyParams
        The calibrated parameters (the best point evaluated; the others as given).
    initial : BodyParams
        The starting parameters.
    free : tuple of str
        The optimised parameter names.
    bounds : dict
        ``{name: (low, high)}``, SI units.
    j_before, j_after : float
        J (eq. 4) at ``initial`` and at ``params``.
    amplitudes_before, amplitudes_after : dict
        Model amplitudes of the targeted terms (um, mm/s^2), NaN if missing.
    targets : Targets
    history : tuple of HistoryEntry
        Per iteration, starting with iteration 0 (the start).
    success : bool
        The optimiser's verdict.
    message : str
        The optimiser's message.
    method : str
    n_iterations, n_evaluations : int
    at_bound : tuple of str
        Free parameters that ended within 0.1 % (in log space) of a bound.
    sample_rate : float
        Hz, of the beat the waves were searched in.
    """

    params: BodyParams
    initial: BodyParams
    free: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    j_before: float
    j_after: float
    amplitudes_before: dict[str, float]
    amplitudes_after: dict[str, float]
    targets: Targets
    history: tuple[HistoryEntry, ...]
    success: bool
    message: str
    method: str
    n_iterations: int
    n_evaluations: int
    at_bound: tuple[str, ...]
    sample_rate: float

    def summary(self) -> str:
        """A few lines: J before / after, the free parameters, the amplitudes vs targets."""
        lines = [
            f'calibration ({self.method}, {self.n_iterations} iterations, '
            f'{self.n_evaluations} evaluations, success={self.success}): '
            f'J {self.j_before:.4g} -> {self.j_after:.4g}'
        ]
        for name in self.free:
            a, b = getattr(self.initial, name), getattr(self.params, name)
            flag = '  (at bound)' if name in self.at_bound else ''
            lines.append(f'  {name}: {a:.6g} -> {b:.6g} ({b / a:.4f}x){flag}')
        for name, target in self.targets.terms().items():
            unit = _UNITS[TERMS[name][0]]
            lines.append(
                f'  {name}: {self.amplitudes_before[name]:.4g} -> '
                f'{self.amplitudes_after[name]:.4g} {unit} (target {target:.4g})'
            )
        return '\n'.join(lines)


def _resolve_bounds(
    params: BodyParams, free: tuple[str, ...], bounds: Mapping[str, tuple[float, float]] | None
) -> dict[str, tuple[float, float]]:
    out = {}
    given = dict(bounds or {})
    unknown = sorted(set(given) - set(free))
    if unknown:
        raise ParameterError(
            f'bounds given for {unknown}, which are not free parameters {list(free)}'
        )
    for name in free:
        nominal = getattr(params, name)
        low, high = given.get(name, (nominal / DEFAULT_RANGE, nominal * DEFAULT_RANGE))
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            raise ParameterError(
                f'bounds for {name} = ({low!r}, {high!r}) are not allowed: '
                f'they must be finite with 0 < low < high (SI units)'
            )
        if not low <= nominal <= high:
            raise ParameterError(
                f'the start {name} = {nominal:g} lies outside its bounds ({low:g}, {high:g})'
            )
        out[name] = (float(low), float(high))
    return out


def check_free(free: Sequence[str]) -> tuple[str, ...]:
    """The free parameter names as a tuple, checked: >= 1, known BodyParams names, no repeat.

    Raises
    ------
    ParameterError
        Naming the empty, unknown or repeated names (and the valid ones).
    """
    if isinstance(free, str):
        free = (free,)
    free = tuple(free)
    if not free:
        raise ParameterError('free is empty: name at least one BodyParams parameter')
    unknown = sorted(set(free) - set(BodyParams.names()))
    if unknown:
        raise ParameterError(
            f'unknown free parameter(s) {unknown}; valid names: {", ".join(BodyParams.names())}'
        )
    if len(set(free)) != len(free):
        raise ParameterError(f'free names a parameter twice: {list(free)}')
    return free


#: Methods :func:`calibrate` accepts.
METHODS: tuple[str, ...] = ('differential_evolution', 'Nelder-Mead', 'Powell', 'L-BFGS-B')


def _default_options(method: str, n: int) -> dict[str, Any]:
    if method == 'differential_evolution':
        return {'popsize': 15, 'tol': 1e-7, 'atol': 0.0, 'maxiter': 300, 'init': 'sobol', 'rng': 0}
    if method == 'Nelder-Mead':
        return {'xatol': 1e-8, 'fatol': 1e-14, 'maxiter': 400 * n, 'adaptive': n > 3}
    if method == 'Powell':
        return {'xtol': 1e-8, 'ftol': 1e-14, 'maxiter': 200 * n}
    return {'ftol': 1e-15, 'gtol': 1e-12, 'eps': 1e-7}


def calibrate(
    waves_or_force: AorticWaves | Sequence[AorticWaves] | ArrayLike,
    fs: float | None = None,
    *,
    params: BodyParams = BodyParams(),
    free: Sequence[str] = DEFAULT_FREE,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    targets: Targets = Targets(),
    method: str = 'differential_evolution',
    aorta: AortaParams = AortaParams(),
    specs: Mapping[str, SignalSpec] | None = None,
    options: Mapping[str, Any] | None = None,
) -> CalibrationResult:
    """Tune some body parameters to minimise J (eq. 4) on the typical beat (Section 2.4).

    The optimiser works on ``u_i = ln(theta_i / theta_i0)`` (``theta_i0`` = the start) within
    the log bounds, so every free parameter moves on a relative scale and stays > 0.

    J is piecewise smooth: it steps where the detector switches a wave to another extremum
    or a wave goes missing (``MISSING_FACTOR``), and local searches stall on such a step.
    The default windows avoid the known switch (the scale K valley ~90 ms after J against
    one ~200 ms after J, which a scale K window reaching 0.20 s after J lets compete near
    Table 1's values; module notes), but other beats, ``specs`` or parameters may still
    have steps. Hence the default is a global search.

    Parameters
    ----------
    waves_or_force, fs, aorta, specs
        The typical beat, as in :func:`model_amplitudes`.
    params : BodyParams
        Start; the parameters not in `free` stay fixed at these values. Default Table 1.
    free : sequence of str
        BodyParams names to optimise; default :data:`DEFAULT_FREE` = ``('c14', 'c5', 'k5')``
        (the paper's). Any of the 17 parameters may be added.
    bounds : mapping, optional
        ``{name: (low, high)}`` in SI units (N*s/m, N/m, kg); a free parameter not listed
        gets ``(start / 4, start * 4)``. The start must lie inside.
    targets : Targets
        Experimental amplitudes; default Table 2 (experiment).
    method : str
        One of :data:`METHODS`:

        * ``'differential_evolution'`` (default): :func:`scipy.optimize.differential_evolution`
          over the box (seeded, ``rng=0``; Sobol initial population of 64 for three
          parameters, the start among them; stops when the population's J spread is below
          1e-7 of its mean or 1e-10 of the starting J), then a Nelder-Mead polish (steps
          0.02 in ``ln theta``) from its best point. About 4000 evaluations (~3-5 s) for
          three parameters.
        * ``'Nelder-Mead'``: local, from the start, initial simplex steps of 0.1 in
          ``ln theta`` (~10 %); robust to steps in J but may stop on one.
        * ``'Powell'``: local; its long line searches may jump to another basin.
        * ``'L-BFGS-B'``: local, finite-difference gradient; fastest where J is smooth.
    options : mapping, optional
        Overrides for the method's options (:func:`scipy.optimize.minimize` ``options``,
        or :func:`~scipy.optimize.differential_evolution` keywords).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ValueError
        On an unknown or repeated free parameter, invalid bounds, an unsupported method or
        an invalid beat.
    """
    free = check_free(free)
    if method not in METHODS:
        raise ParameterError(f'method {method!r} is not supported; use one of {METHODS}')
    if not isinstance(targets, Targets):
        raise TypeError(f'targets must be a Targets, got {type(targets).__name__}')
    box = _resolve_bounds(params, free, bounds)
    beat = _Beat.prepare(waves_or_force, fs, aorta, specs)
    start = np.array([getattr(params, n) for n in free])
    lows = np.array([math.log(box[n][0] / s) for n, s in zip(free, start)])
    highs = np.array([math.log(box[n][1] / s) for n, s in zip(free, start)])
    log_bounds = list(zip(lows, highs))

    def to_params(u: NDArray[np.float64]) -> BodyParams:
        values = {}
        for n, s, x, lo, hi in zip(free, start, u, lows, highs):
            # on (or within rounding of) a bound: the bound itself, exactly
            values[n] = (
                box[n][0]
                if x <= lo + 1e-12
                else box[n][1]
                if x >= hi - 1e-12
                else float(s * math.exp(x))
            )
        return params.replace(**values)

    cache: dict[bytes, float] = {}
    best: list[Any] = [math.inf, np.zeros(len(free))]

    def fun(u: NDArray[np.float64]) -> float:
        u = np.clip(np.asarray(u, dtype=np.float64), lows, highs)
        key = u.tobytes()
        if key not in cache:
            value = penalty(beat.amplitudes(to_params(u)), targets)
            cache[key] = value
            if value < best[0]:
                best[0], best[1] = value, u.copy()
        return cache[key]

    history: list[HistoryEntry] = []

    def record(u: NDArray[np.float64], stage: str) -> None:
        u = np.clip(np.asarray(u, dtype=np.float64), lows, highs)
        p = to_params(u)
        history.append(
            HistoryEntry(len(history), fun(u), {n: getattr(p, n) for n in free}, len(cache), stage)
        )

    def callback_for(stage: str) -> Any:
        def callback(intermediate_result: scipy.optimize.OptimizeResult) -> None:
            record(intermediate_result.x, stage)

        return callback

    u0 = np.zeros(len(free))
    record(u0, 'start')
    opts = _default_options(method, len(free))
    if method == 'differential_evolution':  # an exact fit (J -> 0) also stops the search
        opts['atol'] = 1e-10 * history[0].j
    opts.update(options or {})
    if method == 'differential_evolution':
        glob = scipy.optimize.differential_evolution(
            fun, log_bounds, x0=u0, polish=False, callback=callback_for('global'), **opts
        )
        polish = _nelder_mead(
            fun,
            best[1],
            log_bounds,
            0.02,
            callback_for('polish'),
            _default_options('Nelder-Mead', len(free)),
        )
        success = bool(polish.success)
        message = f'global: {glob.message}; polish: {polish.message}'
    elif method == 'Nelder-Mead':
        res = _nelder_mead(fun, u0, log_bounds, 0.1, callback_for('local'), opts)
        success, message = bool(res.success), str(res.message)
    else:
        res = scipy.optimize.minimize(
            fun, u0, method=method, bounds=log_bounds, callback=callback_for('local'), options=opts
        )
        success, message = bool(res.success), str(res.message)
    u_best = best[1]
    if history[-1].j > best[0]:  # the best evaluated point ends the history
        record(u_best, 'best')
    final = to_params(u_best)
    amps_after = beat.amplitudes(final)
    amps_before = beat.amplitudes(params)
    terms = targets.terms()
    at_bound = tuple(
        n for n, x, lo, hi in zip(free, u_best, lows, highs) if min(x - lo, hi - x) < 1e-3
    )
    return CalibrationResult(
        params=final,
        initial=params,
        free=free,
        bounds=box,
        j_before=history[0].j,
        j_after=penalty(amps_after, targets),
        amplitudes_before={n: amps_before[n] for n in terms},
        amplitudes_after={n: amps_after[n] for n in terms},
        targets=targets,
        history=tuple(history),
        success=success,
        message=message,
        method=method,
        n_iterations=len(history) - 1,
        n_evaluations=len(cache),
        at_bound=at_bound,
        sample_rate=beat.fs,
    )


def _nelder_mead(
    fun: Any,
    u0: NDArray[np.float64],
    bounds: list[tuple[float, float]],
    step: float,
    callback: Any,
    options: dict[str, Any],
) -> scipy.optimize.OptimizeResult:
    """Bounded Nelder-Mead with an initial simplex of ``step`` along each axis (inward)."""
    opts = dict(options)
    if 'initial_simplex' not in opts:
        simplex = [np.asarray(u0, dtype=np.float64)]
        for i, (lo, hi) in enumerate(bounds):
            v = simplex[0].copy()
            v[i] = v[i] + step if v[i] + step <= hi else v[i] - step
            simplex.append(np.clip(v, lo, hi))
        opts['initial_simplex'] = np.array(simplex)
    return scipy.optimize.minimize(
        fun, u0, method='Nelder-Mead', bounds=bounds, callback=callback, options=opts
    )
