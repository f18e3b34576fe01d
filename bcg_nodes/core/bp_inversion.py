"""Model-based BP features from the limb BCG: invert BP propagation -> force -> body.

The forward model (paper eq. 1 and eq. 2): an aortic beat P0 (root), P1 (arch), P2 (outlet)
gives the force BCG ``F = A_D(P1 - P2) - A_A(P0 - P1)``; the body's transfer functions give
the scale displacement and the wrist acceleration, whose waves (scale I, J, K; wrist J, K,
L) are what a sensor reports. :func:`invert` goes back: from the waves of one beat (or of an
ensemble) it estimates the aortic PWV, the pulse pressure and the root -> outlet transit
time, with uncertainties, a validity flag and the residual.

Parametrisation of a beat
-------------------------
A typical beat is the periodic steady beat of a :class:`~bcg_nodes.core.subject.Subject`
(`fit_subject`: the tree's resistance and compliance set to SBP / DBP), propagated to P1,
P2 by its tree and pushed through the body by
:class:`bcg_nodes.core.calibration._Beat` (the exact periodic steady-state response, one
evaluation ~1.5 ms). Its physiological quantities:

* **aortic PWV** (m/s, ``ArterialParams.aortic_pwv``): moves the P1 / P2 delays, hence the
  force's shape and every wave time. Grid axis.
* **heart rate** (bpm): not estimated but read from the beat's duration (``60 /
  duration``); it changes the ejection and the diastolic decay. Grid axis.
* **pulse pressure** (Pa): eq. 1 is linear in pressure *differences*, so a constant (DBP)
  cancels exactly and PP is nearly a gain: at fixed PWV, HR the refitted tree's wave
  amplitudes scale with PP to within ~1 % (35 vs 50 mmHg at 6 m/s, 70 bpm: scale I
  0.609 / 0.870 um = 0.700, J 0.699, for a PP ratio of 0.700). But the refit also moves the
  wave times by up to ~1 ms, and the times' sensitivity to PWV is only a few ms per m/s: a
  pure-gain PP (one PP node) turned 7.8 m/s at 45 mmHg into 8.8 m/s. So PP is a grid axis
  too (interpolated linearly in log PP; beyond the axis, a gain on the end node, and an
  estimate there is flagged invalid, see below). Its
  nodes must be dense where the generator changes regime: at 7 m/s, 70 bpm `fit_subject`
  lowers the beds' compliance from x1.57 (30 mmHg) to its bound x0.1 (37.5 mmHg; PPA 1.33
  -> 1.21), and beyond that raises the stroke volume, so a 30-45 mmHg interval put the
  scale K 11 ms and the log amplitudes 0.13 off at 37.5 mmHg (PWV 7.49 for 7.0), while a
  35-45 mmHg interval recovers 40 mmHg at 7.8 m/s as 7.88 m/s, 40.6 mmHg.
* **what the waves cannot carry**: DBP, MAP and SBP levels (a common pressure cancels in
  eq. 1; they show only through the tree's refit, far below the noise), and, separately
  from PP, any overall gain of the body or of the sensor (a ±20 % body changes the
  amplitudes by tens of %; only a per-person calibration removes it, see
  :func:`identifiability`). PPA / reflection changes the P2 shape like PWV does and is
  not separated here (fixed at the tree's own).

Library and interpolation
-------------------------
Building a beat (``fit_subject``) costs ~0.3 s, an evaluation of the body ~1.5 ms. So
:class:`BeatLibrary` builds each grid node (PWV x PP x HR) once and keeps the force's Fourier
coefficients; for a body it evaluates the node features once (cached per body) and
interpolates them between nodes: a cubic spline along PWV (linear when the axis has < 4
points), linearly along log PP and HR. Inversion then never builds a beat. The default axes
(PWV 5-12.5 m/s x 6, PP 25-60 mmHg x 8 (:data:`DEFAULT_PP`), HR 55-85 bpm x 3 at 70 mmHg
DBP: 144 nodes, ~40 s) cover an older subject's PP: with the axis stopping at 40 mmHg, the
sample bag ``bags/representative`` (9.5 m/s, 118/64 mmHg: PP 55 mmHg, 72 bpm) read
11.6 m/s (wrist) / 11.9 m/s (scale) with PP extrapolated as a gain; with the axis to
55 mmHg, 9.5 / 9.4 m/s (the DBP of 64 vs 70 mmHg and the HR of 72 bpm moved it < 0.1 m/s).
A node the tree cannot reach (12 of the 144: 5 m/s from 50 mmHg and at 45 mmHg / 70 bpm,
6.5 m/s at 60 mmHg from 70 bpm) is left unbuilt and filled from its nearest built PP node
as a gain. Above ~45 mmHg at 11 m/s the scale amplitudes hardly grow with PP (the refit
raises the stroke volume, the beds' compliance at its bound) and are not monotone between
PP nodes: the scale reads 11.0 m/s, 57.5 mmHg as 11.5-12.4 m/s (the wrist 11.25), a known
limit (the strict xfail in the tests). The features of one sensor: the wave times after
the onset (s) and the log of the wave-to-wave amplitudes (scale I-J, J-K; wrist J-K, K-L),
weighted by a per-beat noise (:class:`FeatureNoise`, divided by sqrt(n) for an ensemble of
n beats).

Estimation
----------
Least squares over (PWV, log PP) (a PWV scan with PP profiled out, then
:func:`scipy.optimize.least_squares` within the grid). With the body given (Table 1, or
fitted per person by :mod:`bcg_nodes.core.fit`) the uncertainty is the curvature's:
``cov = s2 (J^T J)^-1`` with ``s2 = max(1, reduced chi2)``. With ``body_prior='marginalise'``
the body's 17 parameters are drawn (each x U(1 - spread, 1 + spread), default ±20 %
around the given body or Table 1), the fit is repeated per draw, and the estimate is the
mixture's mean, its SD the within-draw variance plus the spread over draws, its interval
the central 95 % of the mixture.

An estimate is flagged invalid (the reason naming the value and the range) when its HR
lies outside the library's, its PWV at a grid end, its PP beyond the PP axis (extrapolated
as a gain, which moves the wave times and biases PWV), next to an unbuilt node, or its
reduced chi-square above the limit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray
from scipy import interpolate

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.calibration import _Beat
from bcg_nodes.core.checks import RngLike, generator
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.onsets import detect_onsets
from bcg_nodes.core.propagation import propagate_periodic
from bcg_nodes.core.subject import Subject, fit_subject
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg
from bcg_nodes.core.waves import SignalResult

__all__ = [
    'BODY_PRIORS',
    'DEFAULT_PP',
    'FEATURES',
    'SENSORS',
    'BeatLibrary',
    'FeatureNoise',
    'Inversion',
    'draw_bodies',
    'identifiability',
    'invert',
    'typical_waves',
]

#: Per signal: the wave times and the wave-to-wave pairs that make its feature vector.
FEATURES: dict[str, tuple[tuple[str, ...], tuple[tuple[str, str], ...]]] = {
    'scale': (('I', 'J', 'K'), (('I', 'J'), ('J', 'K'))),
    'wrist': (('J', 'K', 'L'), (('J', 'K'), ('K', 'L'))),
}
#: Sensor sets :func:`identifiability` compares.
SENSORS: dict[str, tuple[str, ...]] = {
    'scale': ('scale',),
    'wrist': ('wrist',),
    'both': ('scale', 'wrist'),
}
BODY_PRIORS = ('table1', 'marginalise')
_MODEL_UNIT = {'scale': 1e6, 'wrist': 1e3}  # _Beat.response gives um and mm/s^2
#: The default library's PP axis, Pa: 25-60 mmHg every 5 (dense where the generator changes
#: regime, module docstring); a 5 m/s tree reaches only 45 mmHg at 70 mmHg DBP (unbuilt nodes).
DEFAULT_PP: tuple[float, ...] = tuple(mmhg_to_pa(v) for v in range(25, 61, 5))
_PP_REF = mmhg_to_pa(40.0)
_DBP = mmhg_to_pa(70.0)
_LPP_REF = math.log(_PP_REF)
_OUTLET = 'iliac_bifurcation'
_EDGE = 0.01  # an estimate within 1 % of the PWV range of a grid end is at the edge


@dataclass(frozen=True)
class FeatureNoise:
    """Per-beat SD of the features: wave times (s) and log wave-to-wave amplitudes (1)."""

    time_s: float = 0.002
    log_amplitude: float = 0.05

    def __post_init__(self) -> None:
        for name in ('time_s', 'log_amplitude'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f'FeatureNoise.{name} = {v!r} must be finite and > 0')


# ============================================================================================
# Forward model: typical beat -> waves -> features
# ============================================================================================


def _beat(pwv: float, pp: float, heart_rate_bpm: float, dbp: float, fs: float) -> _Beat:
    """The periodic steady beat of a subject at these levels, ready for body responses."""
    subject = Subject(
        heart_rate_bpm=heart_rate_bpm,
        sbp=dbp + pp,
        dbp=dbp,
        arteries=ArterialParams(aortic_pwv=pwv),
    )
    fitted = fit_subject(subject)
    tree = ArterialTree(fitted.subject.arteries)
    p0 = fitted.steady_p0
    rate = p0.size * heart_rate_bpm / 60.0
    p1, p2 = propagate_periodic(p0, rate, tree)
    waves = AorticWaves(
        fs=rate,
        p0=p0,
        p1=p1,
        p2=p2,
        onset_times=np.array([_foot(p0, rate)]),
        delays=tree.aortic_delays,
        periodic=True,
        arteries=fitted.subject.arteries,
    )
    return _Beat.prepare(waves, fs, AortaParams(), None)


def _foot(p0: NDArray[np.float64], rate: float) -> float:
    """The foot of the periodic P0 (s after the ejection onset, in [0, period)), found by
    the graph's own onset detector on repeated periods, so the library's wave times count
    from the same foot as an analysed beat's (the foot lags the ejection by ~1.5 ms at
    70 bpm; counting from the ejection instead read 7.6 m/s as 8.15 m/s)."""
    period = p0.size / rate
    onsets, _ = detect_onsets(np.tile(p0, 8), rate)
    inner = [o.time for o in onsets if 2 * period <= o.time + 0.25 * period < 6 * period]
    if not inner:
        return 0.0
    lag = float(np.median([(t + 0.5 * period) % period - 0.5 * period for t in inner]))
    return lag % period


def _signal_waves(beat: _Beat, body: BodyParams) -> dict[str, SignalResult]:
    """The detector's scale and wrist waves of the beat's steady response (m, m/s^2)."""
    out = {}
    for signal, c, spec in zip(('scale', 'wrist'), beat.response(body), beat.specs):
        found, _ = beat.waves(c / _MODEL_UNIT[signal], spec)
        out[signal] = found
    return out


def typical_waves(
    pwv: float,
    pp: float,
    heart_rate_bpm: float,
    body: BodyParams | None = None,
    *,
    dbp: float = _DBP,
    fs: float = 1000.0,
) -> dict[str, SignalResult]:
    """The typical beat's waves for a parameter set (builds the beat: ~0.3 s).

    Parameters
    ----------
    pwv : float
        Aortic PWV, m/s.
    pp, dbp : float
        Aortic-root pulse and diastolic pressure, Pa.
    heart_rate_bpm : float
    body : BodyParams, optional
        Default Table 1.
    fs : float
        Sample rate of the wave search, Hz.

    Returns
    -------
    dict
        ``{'scale': SignalResult (m), 'wrist': SignalResult (m/s^2)}``.
    """
    return _signal_waves(_beat(pwv, pp, heart_rate_bpm, dbp, fs), body or BodyParams())


def _features(waves: Mapping[str, SignalResult], signals: Sequence[str]) -> NDArray[np.float64]:
    """Feature vector: per signal its wave times (s) then log |pair amplitudes|; NaN if missing."""
    out: list[float] = []
    for signal in signals:
        labels, pairs = FEATURES[signal]
        result = waves[signal]
        for label in labels:
            w = result.wave(label)
            out.append(w.time_after_onset if w.found else math.nan)
        for a, b in pairs:
            p = result.pair(a, b)
            amp = abs(p.amplitude) if p.valid else math.nan
            out.append(math.log(amp) if amp > 0 else math.nan)
    return np.array(out)


def _is_log(signals: Sequence[str]) -> NDArray[np.bool_]:
    """Which features are log amplitudes (the rest are times)."""
    return np.concatenate(
        [[False] * len(FEATURES[s][0]) + [True] * len(FEATURES[s][1]) for s in signals]
    )


def _sigma(signals: Sequence[str], noise: FeatureNoise, n_beats: int) -> NDArray[np.float64]:
    is_log = _is_log(signals)
    return np.where(is_log, noise.log_amplitude, noise.time_s) / math.sqrt(n_beats)


# ============================================================================================
# The library of beats
# ============================================================================================


@dataclass(eq=False)
class BeatLibrary:
    """Typical beats on a PWV x PP x HR grid; features interpolated between nodes.

    Build with :meth:`build` (one ``fit_subject`` per node, ~0.3 s each). ``beats[i][j][k]``
    is the beat at ``pwv[i]``, ``pp[j]``, ``heart_rate_bpm[k]``, or None where the tree
    cannot reach that PP (a compliant slow aorta at a high PP): such a node is *unbuilt*,
    its features are the nearest built PP node's of the same PWV and HR with PP as a gain
    (so the interpolation stays defined), and :func:`invert` flags an estimate in a cell
    that touches it. An axis of one value is not interpolated: a one-HR library serves
    beats within `hr_tolerance` bpm of it.
    """

    pwv: NDArray[np.float64]
    pp: NDArray[np.float64]
    heart_rate_bpm: NDArray[np.float64]
    beats: list[list[list[_Beat | None]]]
    hr_tolerance: float = 2.5
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def build(
        cls,
        pwv: Sequence[float] = (5.0, 6.5, 8.0, 9.5, 11.0, 12.5),
        pp: Sequence[float] = DEFAULT_PP,
        heart_rate_bpm: Sequence[float] = (55.0, 70.0, 85.0),
        *,
        dbp: float = _DBP,
        fs: float = 1000.0,
        hr_tolerance: float = 2.5,
    ) -> BeatLibrary:
        """Build every node (PWV m/s >= 2 values; PP Pa, HR bpm >= 1; ascending; DBP Pa; fs Hz).

        A node the tree cannot reach (`fit_subject` raises) is left unbuilt (None, see the
        class docstring) rather than failing the build: at the default axes a 5 m/s tree
        cannot reach 50 mmHg, and an axis cut to what every PWV reaches would bias every
        higher PP (module docstring).

        Raises
        ------
        ParameterError
            On a bad axis, or a (PWV, HR) at which the tree reaches no PP of the axis.
        """
        axes = []
        for name, values, least in (
            ('pwv', pwv, 2),
            ('pp', pp, 1),
            ('heart_rate_bpm', heart_rate_bpm, 1),
        ):
            a = np.asarray(values, dtype=float)
            if (
                a.ndim != 1
                or a.size < least
                or not np.all(np.isfinite(a))
                or np.any(np.diff(a) <= 0)
            ):
                raise ParameterError(
                    f'{name} must be >= {least} finite ascending values, got {values!r}'
                )
            axes.append(a)
        beats = [
            [[_reachable_beat(p, q, h, dbp, fs) for h in axes[2]] for q in axes[1]] for p in axes[0]
        ]
        for i, p in enumerate(axes[0]):
            for k, h in enumerate(axes[2]):
                if all(plane[k] is None for plane in beats[i]):
                    raise ParameterError(
                        f'the tree reaches none of PP {_mmhg_range(axes[1])} mmHg at '
                        f'{p:g} m/s, {h:g} bpm, DBP {pa_to_mmhg(dbp):g} mmHg'
                    )
        return cls(axes[0], axes[1], axes[2], beats, hr_tolerance)

    @property
    def built(self) -> NDArray[np.bool_]:
        """Which nodes were built, shape (n_pwv, n_pp, n_hr) (False: the tree cannot reach)."""
        return np.array([[[b is not None for b in row] for row in plane] for plane in self.beats])

    def node_features(self, body: BodyParams, signals: Sequence[str]) -> NDArray[np.float64]:
        """Features at every node, shape (n_pwv, n_pp, n_hr, n_features); cached per body."""
        key = (body, tuple(signals))
        if key not in self._cache:
            n = len(_is_log(signals))
            nodes = np.array(
                [
                    [
                        [
                            _features(_signal_waves(b, body), signals)
                            if b is not None
                            else np.full(n, math.nan)
                            for b in row
                        ]
                        for row in plane
                    ]
                    for plane in self.beats
                ]
            )
            self._cache[key] = _fill_unbuilt(nodes, self.built, np.log(self.pp), _is_log(signals))
        return self._cache[key]

    def model(self, body: BodyParams, signals: Sequence[str]) -> _Model:
        """The interpolated forward model for this body."""
        key = ('model', body, tuple(signals))
        if key not in self._cache:
            self._cache[key] = _Model(self, self.node_features(body, signals), signals)
        return self._cache[key]

    def covers_pp(self, pp: float) -> bool:
        """Whether a PP (Pa) lies on the library's PP axis (beyond it PP is only a gain)."""
        return bool(self.pp[0] <= pp <= self.pp[-1])

    def unbuilt_near(self, pwv: float, pp: float, hr: float) -> tuple[float, float, float] | None:
        """An unbuilt node (PWV m/s, PP Pa, HR bpm) among those bracketing the point, or None."""
        built = self.built
        corners = [
            sorted({a, b})
            for a, b, _ in (
                _linear(self.pwv, pwv),
                _linear(np.log(self.pp), math.log(pp)),
                _linear(self.heart_rate_bpm, hr),
            )
        ]
        for i in corners[0]:
            for j in corners[1]:
                for k in corners[2]:
                    if not built[i, j, k]:
                        return float(self.pwv[i]), float(self.pp[j]), float(self.heart_rate_bpm[k])
        return None

    def covers_heart_rate(self, hr: float) -> bool:
        """Whether the library serves a beat at this HR (bpm)."""
        h = self.heart_rate_bpm
        if h.size == 1:
            return abs(hr - h[0]) <= self.hr_tolerance
        return bool(h[0] <= hr <= h[-1])

    @property
    def outlet_distance(self) -> float:
        """Root -> outlet path length, m (PTT = distance / PWV)."""
        return ArterialTree(ArterialParams(aortic_pwv=float(self.pwv[0]))).site_distance(_OUTLET)


def _reachable_beat(pwv: float, pp: float, hr: float, dbp: float, fs: float) -> _Beat | None:
    """The node's beat, or None if the tree cannot reach these levels (`fit_subject`)."""
    try:
        return _beat(pwv, pp, hr, dbp, fs)
    except ParameterError:
        return None


def _fill_unbuilt(
    nodes: NDArray[np.float64],
    built: NDArray[np.bool_],
    log_pp: NDArray[np.float64],
    is_log: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Node features (n_pwv, n_pp, n_hr, n_features) with each unbuilt node set to the nearest
    built PP node's of its PWV and HR, the log amplitudes offset by the log PP ratio (gain)."""
    out = nodes.copy()
    for i, j, k in zip(*np.nonzero(~built)):
        have = np.nonzero(built[i, :, k])[0]
        src = int(have[np.argmin(np.abs(log_pp[have] - log_pp[j]))])
        out[i, j, k] = nodes[i, src, k] + is_log * (log_pp[j] - log_pp[src])
    return out


def _mmhg_range(pp: NDArray[np.float64]) -> str:
    """'25-60' (mmHg) of a PP axis in Pa."""
    return f'{pa_to_mmhg(float(pp[0])):.4g}-{pa_to_mmhg(float(pp[-1])):.4g}'


def _linear(axis: NDArray[np.float64], x: float) -> tuple[int, int, float]:
    """Bracketing nodes and weight of ``x`` on ``axis`` (clamped at the ends)."""
    if axis.size == 1:
        return 0, 0, 0.0
    j = int(np.clip(np.searchsorted(axis, x) - 1, 0, axis.size - 2))
    w = float(np.clip((x - axis[j]) / (axis[j + 1] - axis[j]), 0.0, 1.0))
    return j, j + 1, w


class _Model:
    """Interpolated features f(PWV, log PP, HR) for one body and signal set.

    Cubic spline along PWV (linear below 4 nodes), linear along HR and along log PP; beyond
    the PP axis the end node's features with the log amplitudes offset (PP as a gain).
    """

    def __init__(self, lib: BeatLibrary, nodes: NDArray[np.float64], signals: Sequence[str]):
        self.lib = lib
        self.usable = np.all(np.isfinite(nodes), axis=(0, 1, 2))  # waves the model always finds
        k = 3 if lib.pwv.size >= 4 else 1
        filled = np.where(np.isfinite(nodes), nodes, 0.0)
        self.spline = interpolate.make_interp_spline(lib.pwv, filled, k=k, axis=0)
        self.log_pp = np.log(lib.pp)
        self.is_log = _is_log(signals)

    def __call__(self, pwv: float, log_pp: float, hr: float) -> NDArray[np.float64]:
        f = self.spline(pwv)  # (n_pp, n_hr, n_features)
        a, b, w = _linear(self.lib.heart_rate_bpm, hr)
        f = (1.0 - w) * f[:, a] + w * f[:, b]
        a, b, w = _linear(self.log_pp, log_pp)
        at = (1.0 - w) * self.log_pp[a] + w * self.log_pp[b]
        return (1.0 - w) * f[a] + w * f[b] + self.is_log * (log_pp - at)


# ============================================================================================
# Observations
# ============================================================================================


@dataclass(frozen=True)
class _Observed:
    features: NDArray[np.float64]
    heart_rate_bpm: float
    n_beats: int


def _observe(observed: Any, signals: Sequence[str], heart_rate_bpm: float | None) -> _Observed:
    """Features (median over beats), HR and beat count of one beat or an ensemble."""
    if isinstance(observed, BeatRecord):
        observed = [observed]
    if isinstance(observed, Mapping):
        if heart_rate_bpm is None:
            raise InputError('heart_rate_bpm is required when the input is a mapping of waves')
        for s in signals:
            if not isinstance(observed.get(s), SignalResult):
                raise InputError(f'the input has no {s!r} SignalResult (signals={signals!r})')
        return _Observed(_features(observed, signals), float(heart_rate_bpm), 1)
    if not isinstance(observed, Sequence) or not observed:
        raise InputError(
            'observed must be a BeatRecord, a non-empty sequence of them or a mapping '
            f'signal -> SignalResult, got {type(observed).__name__}'
        )
    if not all(isinstance(b, BeatRecord) for b in observed):
        raise InputError('every beat of the ensemble must be a BeatRecord')
    beats = [b for b in observed if b.valid and b.duration > 0]
    if not beats:
        raise InputError(f'none of the {len(observed)} beats is valid')
    feats = np.array([_features({'scale': b.scale, 'wrist': b.wrist}, signals) for b in beats])
    with np.errstate(all='ignore'):
        med = np.array(
            [np.median(c[np.isfinite(c)]) if np.isfinite(c).any() else math.nan for c in feats.T]
        )
    hr = (
        60.0 / float(np.mean([b.duration for b in beats]))
        if heart_rate_bpm is None
        else float(heart_rate_bpm)
    )
    return _Observed(med, hr, len(beats))


# ============================================================================================
# Inversion
# ============================================================================================


@dataclass(frozen=True)
class Inversion:
    """Model-based BP features of one beat or ensemble.

    Attributes
    ----------
    estimate, sd : dict
        ``pwv`` (m/s), ``pp`` (Pa), ``ptt`` (s, root -> iliac bifurcation).
    interval : dict
        Central 95 % interval of each estimate (same units).
    heart_rate_bpm : float
        From the beats' duration (not estimated).
    valid : bool
    reason : str
        Why not valid ('' when valid).
    residual : float
        Reduced chi-square of the fit (median over body draws when marginalising).
    n_features, n_beats : int
    body_mode : str
        'given', 'table1' or 'marginalise'.
    signals : tuple of str
    """

    estimate: dict[str, float]
    sd: dict[str, float]
    interval: dict[str, tuple[float, float]]
    heart_rate_bpm: float
    valid: bool
    reason: str
    residual: float
    n_features: int
    n_beats: int
    body_mode: str
    signals: tuple[str, ...]


@dataclass(frozen=True)
class _Fit:
    x: NDArray[np.float64]  # (pwv m/s, log pp)
    cov: NDArray[np.float64]
    chi2: float
    dof: int
    ok: bool


def _fit(model: _Model, obs: NDArray[np.float64], sigma: NDArray[np.float64], hr: float) -> _Fit:
    use = np.isfinite(obs) & model.usable
    lib = model.lib
    if use[~model.is_log].sum() < 1 or use[model.is_log].sum() < 1:
        return _Fit(np.full(2, math.nan), np.full((2, 2), math.nan), math.nan, 0, False)
    is_log = model.is_log[use]
    y, s = obs[use], sigma[use]

    def resid(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return (model(x[0], x[1], hr)[use] - y) / s

    # scan PWV with log PP profiled out (the weighted mean offset of the log amplitudes)
    best = (math.inf, np.zeros(2))
    for p in np.linspace(lib.pwv[0], lib.pwv[-1], 41):
        f = model(p, _LPP_REF, hr)[use]
        w = 1.0 / s[is_log] ** 2
        lpp = _LPP_REF + float(np.sum(w * (y - f)[is_log]) / np.sum(w))
        x = np.array([p, lpp])
        c = float(np.sum(resid(x) ** 2))
        if c < best[0]:
            best = (c, x)
    lo = np.array([lib.pwv[0], _LPP_REF - 3.0])
    hi = np.array([lib.pwv[-1], _LPP_REF + 3.0])
    x0 = np.clip(best[1], lo + 1e-9, hi - 1e-9)
    res = scipy.optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale=[1.0, 0.1])
    dof = max(int(use.sum()) - 2, 1)
    chi2 = float(np.sum(res.fun**2))
    jac = res.jac
    try:
        cov = np.linalg.inv(jac.T @ jac) * max(1.0, chi2 / dof)
    except np.linalg.LinAlgError:
        return _Fit(res.x, np.full((2, 2), math.nan), chi2, dof, False)
    return _Fit(res.x, cov, chi2, dof, bool(res.success) and np.all(np.isfinite(cov)))


def draw_bodies(
    n: int, *, centre: BodyParams | None = None, spread: float = 0.2, rng: RngLike = 0
) -> list[BodyParams]:
    """``n`` bodies, each of the 17 parameters x U(1 - spread, 1 + spread) around ``centre``."""
    if not (isinstance(n, int) and n >= 1):
        raise ParameterError(f'n = {n!r} body draws must be an int >= 1')
    if not (0.0 <= spread < 1.0):
        raise ParameterError(f'spread = {spread!r} must be in [0, 1)')
    c = centre or BodyParams()
    gen = generator(rng)
    names = [f.name for f in dataclasses.fields(c)]
    return [
        dataclasses.replace(
            c, **{k: getattr(c, k) * float(gen.uniform(1 - spread, 1 + spread)) for k in names}
        )
        for _ in range(n)
    ]


def _summary(
    lib: BeatLibrary, fits: list[_Fit], rng: np.random.Generator
) -> tuple[dict[str, float], dict[str, float], dict[str, tuple[float, float]]]:
    """Mixture mean, SD and central 95 % interval of PWV, PP, PTT over the fits."""
    xs = np.array([f.x for f in fits])
    covs = np.array([f.cov for f in fits])
    draws = np.concatenate([rng.multivariate_normal(x, c, size=400) for x, c in zip(xs, covs)])
    dist = lib.outlet_distance
    samples = {
        'pwv': draws[:, 0],
        'pp': np.exp(draws[:, 1]),
        'ptt': dist / np.clip(draws[:, 0], 0.1, None),
    }
    mean_x = xs.mean(axis=0)
    var = covs.mean(axis=0).diagonal() + xs.var(axis=0)
    pp = math.exp(mean_x[1])
    estimate = {'pwv': float(mean_x[0]), 'pp': pp, 'ptt': dist / float(mean_x[0])}
    sd = {
        'pwv': math.sqrt(var[0]),
        'pp': pp * math.sqrt(var[1]),
        'ptt': estimate['ptt'] * math.sqrt(var[0]) / float(mean_x[0]),
    }
    interval = {
        k: (float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))) for k, v in samples.items()
    }
    return estimate, sd, interval


def invert(
    observed: Any,
    library: BeatLibrary,
    *,
    body: BodyParams | None = None,
    body_prior: str = 'table1',
    signals: Sequence[str] = ('scale', 'wrist'),
    heart_rate_bpm: float | None = None,
    noise: FeatureNoise = FeatureNoise(),
    n_draws: int = 24,
    spread: float = 0.2,
    max_reduced_chi2: float = 25.0,
    rng: RngLike = 0,
) -> Inversion:
    """Estimate PWV, PP and PTT from the waves of one beat or an ensemble.

    Parameters
    ----------
    observed : BeatRecord, sequence of BeatRecord, or mapping
        One beat, an ensemble (the valid beats' median features, HR from their mean
        duration), or ``{'scale': SignalResult, 'wrist': SignalResult}`` (m, m/s^2) with
        `heart_rate_bpm`.
    library : BeatLibrary
    body : BodyParams, optional
        The subject's body (e.g. fitted per person). None: Table 1.
    body_prior : {'table1', 'marginalise'}
        'table1': the body (given, or Table 1) is taken as known. 'marginalise': `n_draws`
        bodies are drawn ±`spread` around it and the estimates' spread over them reported.
    signals : sequence of {'scale', 'wrist'}
    heart_rate_bpm : float, optional
        Overrides the HR from the beats' duration.
    noise : FeatureNoise
        Per-beat feature SDs (divided by sqrt(n_beats)).
    max_reduced_chi2 : float
        A worse fit is reported invalid.

    Raises
    ------
    InputError
        On input that is not waves, or with no valid beat.
    ParameterError
        On an unknown signal or body prior.
    """
    signals = tuple(signals)
    if not signals or any(s not in FEATURES for s in signals) or len(set(signals)) != len(signals):
        raise ParameterError(f'signals = {signals!r}: choose from {tuple(FEATURES)}')
    if body_prior not in BODY_PRIORS:
        raise ParameterError(f'body_prior = {body_prior!r}: choose from {BODY_PRIORS}')
    obs = _observe(observed, signals, heart_rate_bpm)
    sigma = _sigma(signals, noise, obs.n_beats)
    centre = body or BodyParams()
    bodies = (
        draw_bodies(n_draws, centre=centre, spread=spread, rng=rng)
        if body_prior == 'marginalise'
        else [centre]
    )
    mode = body_prior if body_prior == 'marginalise' or body is None else 'given'
    hrs = library.heart_rate_bpm
    nan = {k: math.nan for k in ('pwv', 'pp', 'ptt')}

    def failed(reason: str, residual: float = math.nan) -> Inversion:
        return Inversion(
            nan,
            nan,
            {k: (math.nan, math.nan) for k in nan},
            obs.heart_rate_bpm,
            False,
            reason,
            residual,
            int(np.isfinite(obs.features).sum()),
            obs.n_beats,
            mode,
            signals,
        )

    if not (math.isfinite(obs.heart_rate_bpm) and library.covers_heart_rate(obs.heart_rate_bpm)):
        return failed(
            f'heart rate {obs.heart_rate_bpm:.1f} bpm outside the library '
            + (
                f'({hrs[0]:g} ± {library.hr_tolerance:g} bpm)'
                if hrs.size == 1
                else f'({hrs[0]:g}-{hrs[-1]:g} bpm)'
            )
        )
    fits = [
        _fit(library.model(b, signals), obs.features, sigma, obs.heart_rate_bpm) for b in bodies
    ]
    good = [f for f in fits if f.ok]
    if not good:
        return failed('fit failed: too few waves found or a singular fit')
    estimate, sd, interval = _summary(library, good, generator(rng))
    residual = float(np.median([f.chi2 / f.dof for f in good]))
    span = library.pwv[-1] - library.pwv[0]
    reason = ''
    if len(good) < len(fits):
        reason = f'fit failed for {len(fits) - len(good)} of {len(fits)} body draws'
    elif min(estimate['pwv'] - library.pwv[0], library.pwv[-1] - estimate['pwv']) < _EDGE * span:
        reason = (
            f'PWV {estimate["pwv"]:.2f} m/s at the grid edge '
            f'({library.pwv[0]:g}-{library.pwv[-1]:g} m/s)'
        )
    elif not library.covers_pp(estimate['pp']):
        reason = (
            f"PP {pa_to_mmhg(estimate['pp']):.1f} mmHg beyond the library's PP axis "
            f'({_mmhg_range(library.pp)} mmHg): PP extrapolated as a gain, PWV biased'
        )
    elif hole := library.unbuilt_near(estimate['pwv'], estimate['pp'], obs.heart_rate_bpm):
        reason = (
            f'PWV {estimate["pwv"]:.2f} m/s, PP {pa_to_mmhg(estimate["pp"]):.1f} mmHg next to '
            f'a node the tree cannot reach ({hole[0]:g} m/s, {pa_to_mmhg(hole[1]):.4g} mmHg, '
            f'{hole[2]:g} bpm: PP extrapolated as a gain there)'
        )
    elif residual > max_reduced_chi2:
        reason = f'poor fit: reduced chi-square {residual:.1f} > {max_reduced_chi2:g}'
    return Inversion(
        estimate,
        sd,
        interval,
        obs.heart_rate_bpm,
        not reason,
        reason,
        residual,
        int(np.isfinite(obs.features).sum()),
        obs.n_beats,
        mode,
        signals,
    )


# ============================================================================================
# Identifiability
# ============================================================================================


def identifiability(
    library: BeatLibrary,
    truths: Sequence[tuple[float, float]],
    *,
    heart_rate_bpm: float,
    n_draws: int = 24,
    spread: float = 0.2,
    noise: FeatureNoise = FeatureNoise(),
    rng: RngLike = 0,
) -> dict[str, dict[str, dict[str, float]]]:
    """How well PWV and PP are determined from each sensor when the body is unknown.

    For each of `n_draws` bodies drawn ±`spread` around Table 1 (each a "person"), the
    noise-free waves at each true ``(pwv m/s, pp Pa)`` of `truths` (the library's own
    forward model at that body) are inverted with the Table 1 body (population mode). The
    person's first truth serves as the one-reading calibration (offset for PWV, ratio for
    PP), applied to the rest.

    Returns
    -------
    dict
        ``{sensor: {feature: numbers}}``, sensor in :data:`SENSORS`, feature 'pwv' (m/s)
        or 'pp' (relative, 1): ``noise_sd`` (the curvature's SD at the true body for one
        beat of `noise`: how sensitive the waves are), ``population_bias``,
        ``population_sd``, ``population_mae`` (error over persons and truths, body
        unknown), ``calibrated_sd``, ``calibrated_mae`` (after the one-reading calibration,
        truths 2..).
    """
    if len(truths) < 2:
        raise ParameterError('identifiability needs >= 2 truths (one calibrates)')
    bodies = draw_bodies(n_draws, spread=spread, rng=rng)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for sensor, signals in SENSORS.items():
        sigma = _sigma(signals, noise, 1)
        nominal = library.model(BodyParams(), signals)
        err = np.full((n_draws, len(truths), 2), math.nan)  # pwv abs, pp relative
        noise_sd = []
        for d, b in enumerate(bodies):
            true_model = library.model(b, signals)
            for t, (pwv, pp) in enumerate(truths):
                y = true_model(pwv, math.log(pp), heart_rate_bpm)
                fit = _fit(nominal, y, sigma, heart_rate_bpm)
                if fit.ok:
                    err[d, t] = (fit.x[0] - pwv, math.exp(fit.x[1]) / pp - 1.0)
                if d == 0:
                    own = _fit(true_model, y, sigma, heart_rate_bpm)
                    noise_sd.append(
                        (math.sqrt(own.cov[0, 0]), math.sqrt(own.cov[1, 1]))
                        if own.ok
                        else (math.nan, math.nan)
                    )
        # one-reading calibration on truth 0: PWV offset, PP ratio
        cal_pwv = err[:, 1:, 0] - err[:, :1, 0]
        ratio = (1.0 + err[:, 1:, 1]) / (1.0 + err[:, :1, 1]) - 1.0
        out[sensor] = {}
        for k, (name, pop, cal) in enumerate(
            (('pwv', err[..., 0], cal_pwv), ('pp', err[..., 1], ratio))
        ):
            out[sensor][name] = {
                'noise_sd': float(np.nanmean([n[k] for n in noise_sd])),
                'population_bias': float(np.nanmean(pop)),
                'population_sd': float(np.nanstd(pop)),
                'population_mae': float(np.nanmean(np.abs(pop))),
                'calibrated_sd': float(np.nanstd(cal)),
                'calibrated_mae': float(np.nanmean(np.abs(cal))),
            }
    return out
