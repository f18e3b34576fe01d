"""Beat-by-beat BP features from the limb BCG: the estimator the node, the CLI and the
evaluation all run.

A :class:`BpEstimator` takes analysed beats (`analysis.BeatRecord`: the scale I/J/K and
wrist J/K/L waves of the model's or a measured BCG) in any grouping and gives one
:class:`BpEstimate` per beat: the aortic PWV (m/s), the root -> iliac-bifurcation pulse
transit time PTT (s), the aortic pulse pressure PP (Pa), the pulse-pressure amplification
PPA (1) and, once calibrated, DBP, MBP and SBP (Pa); each an :class:`Estimate` with an SD,
a validity flag with its reason and whether a calibration is in it.

Two estimators
--------------
* ``'ridge'`` (data-driven): one `bp_regression.RidgeModel` per estimate on the beat's 32
  wave features (`bp_dataset.FEATURES`), trained on simulated cohorts
  (:func:`train_ridge`; the product ships one, :data:`SHIPPED_MODEL`). Per beat; its SD is
  the cross-validated population error, after calibration the within-person error.
* ``'model'`` (model-based): `bp_inversion.invert` of the last ``ensemble_beats`` valid
  beats (median features) through the forward model (BP propagation -> force -> body),
  with the body given (e.g. fitted per person by `fit`), Table 1 (``body_prior='table1'``)
  or unknown and marginalised (``'marginalise'``, ±20 % draws). It estimates PWV, PP and
  PTT = outlet distance / PWV; PPA is not separable from PWV in the waves, so it is not
  estimated (invalid, with that reason).

What the waves cannot carry, and calibration
--------------------------------------------
A constant pressure cancels in eq. 1 (the force is a sum of pressure *differences*), so the
DBP level is not in the waves: DBP is invalid until a reading calibrates it
(``'not in the waves: needs a cuff reading'``). A :class:`Reading` (a cuff's SBP / DBP, a
tonometer's PWV or PTT, at a time on the beats' clock) is set beside the raw estimates of
the valid beats within ``window_s`` around it (their mean). One reading gives an offset for
PWV and PTT and a ratio for PP (an unknown body acts on the amplitudes as a gain); two or
more whose references differ enough (:data:`MIN_SPAN`) give offset and scale
(:func:`calibration_for`). Then

* ``dbp`` is the latest reading's DBP (held: its SD :data:`DBP_HOLD_SD`, the training
  population's within-person DBP change),
* ``sbp = dbp + pp`` and ``mbp = dbp + form_factor * pp`` (the form factor is the training
  cohort's median (MBP - DBP) / PP, the model-based estimator's the shipped bundles', else
  1/3).

A reading is applied once the beats have passed ``time_s + window_s / 2``; estimates before
that are uncalibrated (``calibrated=False``). The rule is the same for a live stream and an
offline pass, and the estimates do not depend on how the beats are grouped into calls.

Memory is bounded: the model-based window (``ensemble_beats``), and the raw estimates of the
last ``history_s`` seconds (to serve a reading arriving late).

Conventions: SI (Pa, m/s, s); heart rate bpm. Values are NaN exactly when not valid.
"""

from __future__ import annotations

import functools
import json
import math
import os
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bcg_nodes.core import bp_regression
from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.bp_dataset import FEATURES, BpDataset, beat_features
from bcg_nodes.core.bp_inversion import BODY_PRIORS, BeatLibrary, invert
from bcg_nodes.core.checks import RngLike
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.files import read_bounded
from bcg_nodes.core.units import mmhg_to_pa, pressure_unit, to_pa

__all__ = [
    'CALIBRATION_KINDS',
    'MAX_REDUCED_CHI2',
    'MIN_SPAN',
    'ONE_READING',
    'SCALE_LIMITS',
    'DATASET_TARGETS',
    'DBP_HOLD_SD',
    'ESTIMATES',
    'ESTIMATORS',
    'SENSORS',
    'SHIPPED_MODEL',
    'BpEstimate',
    'BpEstimator',
    'Estimate',
    'Reading',
    'RidgeBundle',
    'as_arrays',
    'calibration_for',
    'default_form_factor',
    'estimate_beats',
    'fit_calibration',
    'load_bundles',
    'parse_reading',
    'save_bundles',
    'train_ridge',
]

ESTIMATES: dict[str, str] = {
    'pwv': 'm/s',
    'ptt': 's',
    'pp': 'Pa',
    'ppa': '',
    'dbp': 'Pa',
    'mbp': 'Pa',
    'sbp': 'Pa',
}
"""The estimates of a beat and their SI units ('' dimensionless)."""
ESTIMATORS = ('ridge', 'model')
SENSORS = ('scale', 'wrist', 'both')
DATASET_TARGETS: dict[str, str] = {
    'pwv': 'aortic_pwv_m_s',
    'ptt': 'ptt_outlet_s',
    'pp': 'pp_pa',
    'ppa': 'ppa',
    'dbp': 'dbp_pa',
    'mbp': 'mbp_pa',
    'sbp': 'sbp_pa',
}
"""The `bp_dataset.TARGETS` column that is the truth of each estimate."""
RIDGE_ESTIMATES = ('pwv', 'ptt', 'pp', 'ppa')
"""What the data-driven estimator learns (the rest follow from calibration)."""
CALIBRATION_KINDS = ('offset', 'ratio', 'offset_scale')
DBP_HOLD_SD = mmhg_to_pa(4.2)
"""SD of a held DBP (Pa): the within-person DBP change of the training population
(`bp_dataset.Interventions.dbp_ratio` SD 0.06 x 70 mmHg)."""
SHIPPED_MODEL = Path(__file__).resolve().parent.parent / 'models' / 'bp_ridge.json'
"""The trained ridge estimators the product ships (one per sensor)."""

ONE_READING: dict[str, str] = {'pwv': 'offset', 'ptt': 'offset', 'pp': 'ratio'}
"""The calibration of each calibrated raw estimate from one reading (or several that do not
span :data:`MIN_SPAN`): PPA and the levels are not calibrated this way."""
MIN_SPAN: dict[str, float] = {'pwv': 2.0, 'ptt': 0.02, 'pp': mmhg_to_pa(15.0)}
"""The least spread of the readings' reference values (m/s, s, Pa) for which two or more
readings fit offset *and* scale; below it the fitted scale is mostly the raw estimates' noise
(with a scale from any two differing readings, the evaluation's two-reading PWV MAE was
about 3 m/s against 0.7 m/s from one reading)."""
SCALE_LIMITS = (0.5, 2.0)
"""A fitted scale outside these is not believed: the one-reading kind is used instead."""
MAX_REDUCED_CHI2 = 100.0
"""The model-based estimator's limit on an inversion's reduced chi-square (see
:class:`BpEstimator`)."""

_SIGNALS = {'scale': ('scale',), 'wrist': ('wrist',), 'both': ('scale', 'wrist')}
_BUNDLE_FORMAT = 'limb-bcg bp ridge bundles'
_MAX_JSON_BYTES = 50_000_000
_HISTORY_CAP = 4096  # raw estimates kept at most, whatever history_s says


# --- records --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """One estimated quantity of one beat (mirrors ``bcg_msgs/BpValue``); SI units."""

    value: float
    sd: float
    valid: bool
    reason: str
    calibrated: bool

    @classmethod
    def invalid(cls, reason: str, calibrated: bool = False) -> Estimate:
        return cls(math.nan, math.nan, False, reason, calibrated)


@dataclass(frozen=True)
class BpEstimate:
    """The BP features of one beat (mirrors ``bcg_msgs/BpEstimate``; module docstring)."""

    beat_index: int
    onset_sample_index: int
    onset_time: float
    estimator: str
    sensor: str
    n_beats: int
    heart_rate_bpm: float
    valid: bool
    invalid_reason: str
    pwv: Estimate
    ptt: Estimate
    pp: Estimate
    ppa: Estimate
    dbp: Estimate
    mbp: Estimate
    sbp: Estimate


@dataclass(frozen=True)
class Reading:
    """A reference reading at ``time_s`` (s, the beats' onset clock): any of a cuff's
    ``sbp`` / ``dbp`` (Pa), a ``pwv`` (m/s) or ``ptt`` (s); NaN where not measured.
    The valid beats within ``window_s`` around ``time_s`` give its raw estimate."""

    time_s: float
    sbp: float = math.nan
    dbp: float = math.nan
    pwv: float = math.nan
    ptt: float = math.nan
    window_s: float = 20.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.time_s) or self.time_s < 0:
            raise ParameterError(f'reading time {self.time_s!r} s must be finite and >= 0')
        if not (math.isfinite(self.window_s) and 1.0 <= self.window_s <= 600.0):
            raise ParameterError(f'reading window {self.window_s!r} s must be within 1-600 s')
        has_sbp, has_dbp = math.isfinite(self.sbp), math.isfinite(self.dbp)
        if has_sbp != has_dbp:
            raise ParameterError('a cuff reading needs both sbp and dbp (or neither)')
        if has_sbp:
            for name in ('sbp', 'dbp'):
                v = getattr(self, name)
                if not mmhg_to_pa(20.0) <= v <= mmhg_to_pa(300.0):
                    raise ParameterError(
                        f'reading {name} = {v:g} Pa ({v / mmhg_to_pa(1.0):.1f} mmHg) is outside '
                        '20-300 mmHg: is the unit right?'
                    )
            if not self.sbp > self.dbp:
                raise ParameterError(f'reading sbp {self.sbp:g} Pa must exceed dbp {self.dbp:g} Pa')
        if math.isfinite(self.pwv) and not 2.0 <= self.pwv <= 30.0:
            raise ParameterError(f'reading pwv = {self.pwv:g} m/s is outside 2-30 m/s')
        if math.isfinite(self.ptt) and not 0.01 <= self.ptt <= 0.5:
            raise ParameterError(f'reading ptt = {self.ptt:g} s is outside 0.01-0.5 s')
        if not (has_sbp or math.isfinite(self.pwv) or math.isfinite(self.ptt)):
            raise ParameterError('a reading needs sbp and dbp, pwv or ptt')

    def reference(self, name: str) -> float:
        """The reading's value of an estimate (NaN when it has none): pp is sbp - dbp."""
        if name == 'pp':
            return self.sbp - self.dbp
        return float(getattr(self, name)) if name in ('pwv', 'ptt', 'dbp') else math.nan


def parse_reading(text: str) -> Reading:
    """A :class:`Reading` from ``'t=30,sbp=120,dbp=80,unit=mmHg'`` or ``'t=30,pwv=7.5'``.

    Keys: ``t`` (s), ``sbp``, ``dbp`` (in ``unit``: mmHg, kPa or Pa, required with them),
    ``pwv`` (m/s), ``ptt`` (s), ``window`` (s).

    Raises
    ------
    ParameterError
        A malformed item, an unknown key, a missing unit or an implausible value (the
        message names it).
    """
    items: dict[str, str] = {}
    for part in str(text).split(','):
        key, sep, value = part.partition('=')
        key = key.strip().lower()
        if not sep or not key or not value.strip():
            raise ParameterError(
                f'reading {text!r}: {part.strip()!r} is not KEY=VALUE '
                "(e.g. 't=30,sbp=120,dbp=80,unit=mmHg' or 't=30,pwv=7.5')"
            )
        if key in items:
            raise ParameterError(f'reading {text!r}: {key} given twice')
        items[key] = value.strip()
    known = {'t', 'sbp', 'dbp', 'pwv', 'ptt', 'window', 'unit'}
    unknown = sorted(set(items) - known)
    if unknown:
        raise ParameterError(
            f'reading {text!r}: unknown key {", ".join(unknown)} (keys: {", ".join(sorted(known))})'
        )
    if 't' not in items:
        raise ParameterError(f'reading {text!r}: needs t=SECONDS (its time on the beats clock)')

    def number(key: str) -> float:
        try:
            v = float(items[key])
        except ValueError:
            raise ParameterError(
                f'reading {text!r}: {key}={items[key]!r} is not a number'
            ) from None
        if not math.isfinite(v):
            raise ParameterError(f'reading {text!r}: {key} must be finite')
        return v

    values: dict[str, float] = {'time_s': number('t')}
    if 'window' in items:
        values['window_s'] = number('window')
    for key in ('pwv', 'ptt'):
        if key in items:
            values[key] = number(key)
    pressures = [k for k in ('sbp', 'dbp') if k in items]
    if pressures and 'unit' not in items:
        raise ParameterError(f'reading {text!r}: give the pressure unit (unit=mmHg, kPa or Pa)')
    if 'unit' in items and not pressures:
        raise ParameterError(f'reading {text!r}: unit= is for sbp / dbp, none given')
    if pressures:
        unit = pressure_unit(items['unit'])
        for key in pressures:
            values[key] = to_pa(number(key), unit)
    return Reading(**values)


# --- calibration ----------------------------------------------------------------------------


def fit_calibration(raw: np.ndarray, reference: np.ndarray, kind: str) -> tuple[float, float]:
    """``(offset, scale)`` with ``calibrated = offset + scale * raw`` from readings.

    Parameters
    ----------
    raw, reference : ndarray, shape (k,)
        Per reading: the raw estimate (mean of its beats) and the reference value.
    kind : {'offset', 'ratio', 'offset_scale'}
        'offset' (k >= 1): mean difference; 'ratio' (k >= 1): mean reference over mean raw;
        'offset_scale' (k >= 2, raw not all equal): least squares.

    Raises
    ------
    InputError
        Sizes differ, a value is not finite, too few readings, or the raw values do not
        vary / are zero for the kind.
    ParameterError
        An unknown kind.
    """
    if kind not in CALIBRATION_KINDS:
        raise ParameterError(f'calibration kind {kind!r}: choose from {CALIBRATION_KINDS}')
    x = np.asarray(raw, dtype=float).ravel()
    y = np.asarray(reference, dtype=float).ravel()
    if x.size != y.size or x.size == 0:
        raise InputError(f'{x.size} raw estimates for {y.size} readings: need one per reading')
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError('calibration values must be finite')
    if kind == 'offset':
        return float((y - x).mean()), 1.0
    if kind == 'ratio':
        if not abs(x.mean()) > 0:
            raise InputError('ratio calibration: the raw estimate is zero')
        return 0.0, float(y.mean() / x.mean())
    if x.size < 2:
        raise InputError(f'offset_scale calibration needs 2 or more readings, got {x.size}')
    dx = x - x.mean()
    if not float(dx @ dx) > 0:
        raise InputError('offset_scale calibration: the readings have the same raw estimate')
    scale = float(dx @ (y - y.mean())) / float(dx @ dx)
    return float(y.mean() - scale * x.mean()), scale


def calibration_for(name: str, raw: np.ndarray, reference: np.ndarray) -> tuple[float, float, str]:
    """The calibration of estimate ``name`` from readings: ``(offset, scale, kind)``.

    One reading: :data:`ONE_READING`'s kind. Two or more: offset and scale when their
    references span :data:`MIN_SPAN` and the scale is within :data:`SCALE_LIMITS`, else the
    one-reading kind over all of them. The rule of :class:`BpEstimator` and of the
    evaluation (`bp_evaluation`).

    Raises
    ------
    InputError, ParameterError
        As :func:`fit_calibration`; ``name`` not calibrated this way.
    """
    if name not in ONE_READING:
        raise ParameterError(f'{name!r} is not calibrated from readings ({", ".join(ONE_READING)})')
    x = np.asarray(raw, dtype=float).ravel()
    y = np.asarray(reference, dtype=float).ravel()
    if x.size >= 2 and np.ptp(y) >= MIN_SPAN[name] and np.ptp(x) > 0:
        offset, scale = fit_calibration(x, y, 'offset_scale')
        if SCALE_LIMITS[0] <= scale <= SCALE_LIMITS[1]:
            return offset, scale, 'offset_scale'
    kind = ONE_READING[name]
    offset, scale = fit_calibration(x, y, kind)
    return offset, scale, kind


# --- the trained data-driven estimator --------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RidgeBundle:
    """The ridge models of one sensor, one per estimate in `RIDGE_ESTIMATES` (or fewer).

    ``form_factor``: the training cohort's median (MBP - DBP) / PP; ``training``: the
    dataset's metadata (how it was simulated: subjects, noise, seed)."""

    sensor: str
    models: dict[str, bp_regression.RidgeModel]
    form_factor: float
    training: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            'sensor': self.sensor,
            'form_factor': self.form_factor,
            'training': self.training,
            'models': {k: m.as_dict() for k, m in self.models.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RidgeBundle:
        try:
            sensor = str(d['sensor'])
            models = {str(k): bp_regression.RidgeModel.from_dict(v) for k, v in d['models'].items()}
            bundle = cls(sensor, models, float(d['form_factor']), dict(d.get('training', {})))
        except (KeyError, TypeError, AttributeError, ValueError) as err:
            raise InputError(f'saved BP bundle is malformed: {err!r}') from None
        if sensor not in SENSORS or not models or any(k not in ESTIMATES for k in models):
            raise InputError(f'saved BP bundle: sensor {sensor!r}, estimates {sorted(models)}')
        return bundle


def train_ridge(
    dataset: BpDataset,
    sensor: str,
    *,
    estimates: Sequence[str] = RIDGE_ESTIMATES,
    about: Mapping[str, Any] | None = None,
    rng: RngLike = 0,
) -> RidgeBundle:
    """Train the ridge models of one sensor on a simulated dataset's valid beats, with the
    cross-validation grouped by subject (`bp_regression.fit`). ``about`` (JSON-able, e.g.
    the simulation's seed) is kept in the bundle's ``training`` beside the dataset's spec and
    sizes.

    Raises
    ------
    ParameterError
        An unknown sensor or estimate.
    InputError
        Too few valid beats or subjects (`bp_regression.fit`).
    """
    if sensor not in SENSORS:
        raise ParameterError(f'sensor {sensor!r}: choose from {SENSORS}')
    bad = [e for e in estimates if e not in RIDGE_ESTIMATES]
    if bad or not estimates:
        raise ParameterError(f'estimates {list(estimates)!r}: choose from {RIDGE_ESTIMATES}')
    use = dataset.valid & np.all(
        [np.isfinite(dataset.targets[DATASET_TARGETS[e]]) for e in DATASET_TARGETS], axis=0
    )
    if not use.any():
        raise InputError('the dataset has no valid beat with complete truth')
    x = dataset.features[use]
    groups = dataset.subject_id[use]
    models = {
        e: bp_regression.fit(
            x,
            dataset.feature_names,
            dataset.targets[DATASET_TARGETS[e]][use],
            DATASET_TARGETS[e],
            groups,
            unit=ESTIMATES[e],
            sensor=sensor,
            rng=rng,
        )
        for e in estimates
    }
    t = {k: dataset.targets[DATASET_TARGETS[k]][use] for k in ('mbp', 'dbp', 'pp')}
    form = float(np.median((t['mbp'] - t['dbp']) / t['pp']))
    meta = {
        'dataset_format': dataset.metadata()['format'],
        'spec': dataset.spec,
        'n_subjects': len(dataset.draws),
        'n_beats': int(dataset.n_beats),
        'n_training_beats': int(use.sum()),
        **dict(about or {}),
    }
    return RidgeBundle(sensor, models, form, meta)


def save_bundles(
    bundles: Mapping[str, RidgeBundle], path: str | Path, overwrite: bool = False
) -> Path:
    """Write bundles (by sensor) as one JSON file, atomically (temporary sibling, rename).

    Raises
    ------
    InputError
        The file exists and ``overwrite`` is False, or no bundle.
    """
    path = Path(path)
    if not bundles:
        raise InputError('no bundle to save')
    if path.exists() and not overwrite:
        raise InputError(f'{path} exists: pass overwrite to replace it')
    data = {
        'format': _BUNDLE_FORMAT,
        'version': 1,
        'bundles': {s: b.as_dict() for s, b in bundles.items()},
    }
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.{threading.get_ident()}.tmp')
    try:
        tmp.write_text(json.dumps(data, allow_nan=False, separators=(',', ':')) + '\n')
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_bundles(path: str | Path | None = None) -> dict[str, RidgeBundle]:
    """The bundles saved at ``path`` (default :data:`SHIPPED_MODEL`), by sensor.

    Raises
    ------
    InputError
        Not a file, not JSON, or not saved bundles (the message says which).
    """
    path = SHIPPED_MODEL if path is None else Path(path)
    return _load_bundles(str(path), path.stat().st_mtime_ns if path.exists() else 0)


@functools.lru_cache(maxsize=4)
def _load_bundles(path: str, _mtime: int) -> dict[str, RidgeBundle]:
    text = read_bounded(path, _MAX_JSON_BYTES, 'BP model')
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(f'BP model {path} is not JSON: {err}') from None
    if not isinstance(data, dict) or data.get('format') != _BUNDLE_FORMAT:
        raise InputError(f'{path} is not a limb-bcg BP model ({_BUNDLE_FORMAT!r} expected)')
    return {str(s): RidgeBundle.from_dict(b) for s, b in data['bundles'].items()}


def default_form_factor() -> float:
    """(MBP - DBP) / PP for an estimator without its own bundle (the model-based one): the
    shipped bundles' (their training cohort's median), else the textbook 1/3."""
    try:
        bundles = load_bundles()
    except (OSError, InputError):
        return 1.0 / 3.0
    return float(np.median([b.form_factor for b in bundles.values()]))


@functools.lru_cache(maxsize=1)
def default_library() -> BeatLibrary:
    """The model-based estimator's default beat library (`BeatLibrary.build`, built once per
    process: tens of seconds)."""
    return BeatLibrary.build()


# --- the streaming estimator ------------------------------------------------------------------


@dataclass
class _Raw:
    """A beat's uncalibrated estimates: ``{name: (value, sd, valid, reason)}``."""

    onset_time: float
    values: dict[str, tuple[float, float, bool, str]]


@dataclass(frozen=True)
class _Applied:
    reading: Reading
    raw: dict[str, float]  # the raw estimate (mean of the reading's valid beats) per name


class BpEstimator:
    """Stateful per-beat BP-feature estimator (module docstring).

    Parameters
    ----------
    estimator : {'ridge', 'model'}
    sensor : {'scale', 'wrist', 'both'}
        Whose waves are used.
    bundle : RidgeBundle, optional
        ridge: the trained models (default the shipped bundle of ``sensor``).
    library : BeatLibrary, optional
        model: the beat library (default :func:`default_library`).
    body : BodyParams, optional
        model: the person's body (e.g. fitted), else Table 1.
    body_prior : {'table1', 'marginalise'}
        model: the body taken as known, or unknown and marginalised.
    ensemble_beats : int
        model: valid beats per inversion (the last ones), 1-100; estimates start at
        ``min(3, ensemble_beats)`` beats.
    readings : sequence of Reading
        Calibration readings (more can come with :meth:`add_reading`).
    history_s : float
        Raw estimates kept for readings that arrive late, s.
    max_reduced_chi2 : float
        model: a worse inversion is invalid. With the body unknown its misfit, not the
        noise, dominates the residual (the SD is inflated by the root of the reduced
        chi-square), hence a limit above `bp_inversion.invert`'s default of 25.
    """

    def __init__(
        self,
        estimator: str = 'ridge',
        sensor: str = 'wrist',
        *,
        bundle: RidgeBundle | None = None,
        library: BeatLibrary | None = None,
        body: BodyParams | None = None,
        body_prior: str = 'table1',
        ensemble_beats: int = 10,
        readings: Sequence[Reading] = (),
        history_s: float = 120.0,
        max_reduced_chi2: float = MAX_REDUCED_CHI2,
    ) -> None:
        if estimator not in ESTIMATORS:
            raise ParameterError(f'estimator {estimator!r}: choose from {ESTIMATORS}')
        if sensor not in SENSORS:
            raise ParameterError(f'sensor {sensor!r}: choose from {SENSORS}')
        if body_prior not in BODY_PRIORS:
            raise ParameterError(f'body_prior {body_prior!r}: choose from {BODY_PRIORS}')
        if isinstance(ensemble_beats, bool) or not isinstance(ensemble_beats, int):
            raise ParameterError(f'ensemble_beats = {ensemble_beats!r} must be an integer')
        if not 1 <= ensemble_beats <= 100:
            raise ParameterError(f'ensemble_beats = {ensemble_beats} must be within 1-100')
        if not (math.isfinite(max_reduced_chi2) and max_reduced_chi2 > 0):
            raise ParameterError(f'max_reduced_chi2 = {max_reduced_chi2!r} must be > 0')
        if not (math.isfinite(history_s) and history_s >= 0):
            raise ParameterError(f'history_s = {history_s!r} must be finite and >= 0')
        self.estimator = estimator
        self.sensor = sensor
        self.body = body
        self.body_prior = body_prior
        self.ensemble_beats = ensemble_beats
        self.history_s = float(history_s)
        self.max_reduced_chi2 = float(max_reduced_chi2)
        if estimator == 'ridge' and bundle is None:
            bundles = load_bundles()
            if sensor not in bundles:
                raise InputError(f'the shipped BP model has no {sensor!r} bundle')
            bundle = bundles[sensor]
        if bundle is not None and bundle.sensor != sensor:
            raise ParameterError(f'the bundle is for the {bundle.sensor} sensor, not {sensor}')
        self.bundle = bundle
        self.form_factor = bundle.form_factor if bundle is not None else default_form_factor()
        self._library = library
        self._window: deque[BeatRecord] = deque(maxlen=ensemble_beats)
        self._history: deque[_Raw] = deque(maxlen=_HISTORY_CAP)
        self._pending: list[Reading] = []
        self._applied: list[_Applied] = []
        self.reading_errors: list[str] = []
        """Readings that could not be used (no valid beat in their window), one line each."""
        self._calibration: dict[str, tuple[float, float, int]] = {}
        self._dbp: float = math.nan
        self._last_time = -math.inf
        for r in readings:
            self.add_reading(r)

    # -- public ----------------------------------------------------------------------------
    @property
    def calibration(self) -> dict[str, tuple[float, float, int]]:
        """Per estimate in force: ``(offset, scale, n_readings)`` (dbp: its held value)."""
        return dict(self._calibration)

    @property
    def library(self) -> BeatLibrary:
        if self._library is None:
            self._library = default_library()
        return self._library

    def add_reading(self, reading: Reading) -> None:
        """Add a reading; it is applied once the beats pass its window (module docstring)."""
        if not isinstance(reading, Reading):
            raise ParameterError(f'a reading must be a Reading, got {type(reading).__name__}')
        self._pending.append(reading)
        self._pending.sort(key=lambda r: r.time_s)
        self._apply_due(self._last_time)

    def update(self, beats: Sequence[BeatRecord]) -> list[BpEstimate]:
        """One estimate per beat, in order (beats in onset order, any grouping).

        Raises
        ------
        InputError
            A beat that is not a `BeatRecord`, or beats out of onset order.
        """
        beats = list(beats)
        for b in beats:
            if not isinstance(b, BeatRecord):
                raise InputError(f'a beat must be an analysis.BeatRecord, got {type(b).__name__}')
        raws = self._raw_ridge(beats) if self.estimator == 'ridge' else None
        out = []
        for i, b in enumerate(beats):
            if not b.onset_time >= self._last_time:
                raise InputError(
                    f'beat {b.beat_index} at {b.onset_time:.3f} s comes before the last '
                    f'estimated beat ({self._last_time:.3f} s): beats must be in onset order'
                )
            raw = raws[i] if raws is not None else self._raw_model(b)
            self._apply_due(b.onset_time)  # readings whose window ended before this beat
            self._last_time = b.onset_time
            self._history.append(raw)
            while self._history and self._history[0].onset_time < b.onset_time - self.history_s:
                self._history.popleft()
            out.append(self._estimate(b, raw))
        return out

    def finish(self) -> None:
        """The stream has ended: apply the readings still waiting for beats."""
        self._apply_due(math.inf)

    # -- raw estimates ---------------------------------------------------------------------
    def _raw_ridge(self, beats: list[BeatRecord]) -> list[_Raw]:
        assert self.bundle is not None
        if not beats:
            return []
        out = []
        for b in beats:  # one row at a time: a matrix product's rounding depends on its rows
            x = beat_features(b)[None, :]
            values = {}
            for name in RIDGE_ESTIMATES:
                model = self.bundle.models.get(name)
                p = model.predict(x, FEATURES) if model is not None else None
                if p is None:
                    values[name] = (math.nan, math.nan, False, 'not in the trained model')
                elif not b.valid:
                    values[name] = (math.nan, math.nan, False, f'beat invalid: {b.invalid_reason}')
                elif not p.valid[0]:
                    values[name] = (math.nan, math.nan, False, p.reason[0])
                else:
                    values[name] = (float(p.value[0]), float(p.sd[0]), True, '')
            out.append(_Raw(b.onset_time, values))
        return out

    def _raw_model(self, b: BeatRecord) -> _Raw:
        na = 'not estimated by the model-based estimator (not separable from PWV in the waves)'
        values: dict[str, tuple[float, float, bool, str]] = {'ppa': (math.nan, math.nan, False, na)}
        if b.valid and b.duration > 0:
            self._window.append(b)
        need = min(3, self.ensemble_beats)
        if not b.valid:
            reason = f'beat invalid: {b.invalid_reason}'
        elif len(self._window) < need:
            reason = f'{len(self._window)} of the {need} valid beats an inversion needs'
        else:
            inv = invert(
                list(self._window),
                self.library,
                body=self.body,
                body_prior=self.body_prior,
                signals=_SIGNALS[self.sensor],
                max_reduced_chi2=self.max_reduced_chi2,
            )
            for name in ('pwv', 'ptt', 'pp'):
                values[name] = (
                    (inv.estimate[name], inv.sd[name], True, '')
                    if inv.valid
                    else (math.nan, math.nan, False, inv.reason)
                )
            return _Raw(b.onset_time, values)
        for name in ('pwv', 'ptt', 'pp'):
            values[name] = (math.nan, math.nan, False, reason)
        return _Raw(b.onset_time, values)

    # -- calibration -----------------------------------------------------------------------
    def _apply_due(self, now: float) -> None:
        due = [r for r in self._pending if r.time_s + r.window_s / 2 < now]
        if not due:
            return
        self._pending = [r for r in self._pending if r not in due]
        for r in due:
            lo, hi = r.time_s - r.window_s / 2, r.time_s + r.window_s / 2
            beats = [h for h in self._history if lo <= h.onset_time <= hi]
            raw = {}
            for name in ('pwv', 'ptt', 'pp'):
                vals = [h.values[name][0] for h in beats if h.values[name][2]]
                raw[name] = float(np.mean(vals)) if vals else math.nan
            wanted = [n for n in ('pwv', 'ptt', 'pp') if math.isfinite(r.reference(n))]
            usable = [n for n in wanted if math.isfinite(raw[n])]
            if not usable and not math.isfinite(r.dbp):
                self.reading_errors.append(
                    f'reading at {r.time_s:g} s: no valid beat within {lo:g}-{hi:g} s'
                )
                continue
            if len(usable) < len(wanted):
                self.reading_errors.append(
                    f'reading at {r.time_s:g} s: no valid estimate of '
                    f'{", ".join(n for n in wanted if n not in usable)} within {lo:g}-{hi:g} s'
                )
            self._applied.append(_Applied(r, raw))
        self._refit()

    def _refit(self) -> None:
        for name in ('pwv', 'ptt', 'pp'):
            pairs = [
                (a.raw[name], a.reading.reference(name))
                for a in self._applied
                if math.isfinite(a.raw[name]) and math.isfinite(a.reading.reference(name))
            ]
            if not pairs:
                continue
            raw, ref = np.array(pairs).T
            offset, scale, _ = calibration_for(name, raw, ref)
            self._calibration[name] = (offset, scale, len(pairs))
        cuffs = [a.reading for a in self._applied if math.isfinite(a.reading.dbp)]
        if cuffs:
            self._dbp = cuffs[-1].dbp
            self._calibration['dbp'] = (self._dbp, 0.0, len(cuffs))

    # -- the estimate ----------------------------------------------------------------------
    def _value(self, name: str, raw: _Raw) -> Estimate:
        value, sd, valid, reason = raw.values[name]
        cal = self._calibration.get(name)
        if not valid:
            return Estimate.invalid(reason, cal is not None)
        if cal is None:
            return Estimate(value, sd, True, '', False)
        offset, scale, _ = cal
        if self.estimator == 'ridge' and self.bundle is not None and name in self.bundle.models:
            sd = self.bundle.models[name].within_sd
        return Estimate(offset + scale * value, abs(scale) * sd, True, '', True)

    def _estimate(self, b: BeatRecord, raw: _Raw) -> BpEstimate:
        e = {name: self._value(name, raw) for name in ('pwv', 'ptt', 'pp', 'ppa')}
        if not math.isfinite(self._dbp):
            why = 'not in the waves: needs a cuff reading'
            e['dbp'] = e['mbp'] = e['sbp'] = Estimate.invalid(why)
        elif not b.valid:  # the held DBP too: nothing of an invalid beat is reported valid
            why = f'beat invalid: {b.invalid_reason}'
            e['dbp'] = e['mbp'] = e['sbp'] = Estimate.invalid(why, True)
        else:
            e['dbp'] = Estimate(self._dbp, DBP_HOLD_SD, True, '', True)
            pp = e['pp']
            if not pp.valid:
                e['mbp'] = e['sbp'] = Estimate.invalid(f'pulse pressure invalid: {pp.reason}', True)
            else:
                e['sbp'] = Estimate(
                    self._dbp + pp.value, math.hypot(DBP_HOLD_SD, pp.sd), True, '', True
                )
                f = self.form_factor
                e['mbp'] = Estimate(
                    self._dbp + f * pp.value, math.hypot(DBP_HOLD_SD, f * pp.sd), True, '', True
                )
        if not b.valid:
            valid, reason = False, f'beat invalid: {b.invalid_reason}'
        elif not e['pwv'].valid:
            valid, reason = False, e['pwv'].reason
        else:
            valid, reason = True, ''
        n = 1 if self.estimator == 'ridge' else len(self._window)
        hr = 60.0 / b.duration if b.duration > 0 else math.nan
        return BpEstimate(
            beat_index=int(b.beat_index),
            onset_sample_index=int(b.onset_sample_index),
            onset_time=float(b.onset_time),
            estimator=self.estimator,
            sensor=self.sensor,
            n_beats=n,
            heart_rate_bpm=hr,
            valid=valid,
            invalid_reason=reason,
            **e,
        )


def estimate_beats(
    beats: Sequence[BeatRecord], *, readings: Sequence[Reading] = (), **kwargs: Any
) -> list[BpEstimate]:
    """Offline: every beat through one :class:`BpEstimator` (the node's path), in one call.

    ``kwargs`` are :class:`BpEstimator`'s; make the estimator yourself to read its
    ``calibration`` and ``reading_errors`` afterwards."""
    est = BpEstimator(readings=readings, **kwargs)
    out = est.update(beats)
    est.finish()
    return out


def as_arrays(estimates: Sequence[BpEstimate]) -> dict[str, np.ndarray]:
    """Columns over beats, shape (n,): ``beat_index``, ``onset_time``, ``valid``,
    ``heart_rate_bpm``, and per estimate ``NAME``, ``NAME_sd``, ``NAME_valid``,
    ``NAME_calibrated`` (SI)."""
    cols: dict[str, list[Any]] = {
        'beat_index': [],
        'onset_time': [],
        'valid': [],
        'heart_rate_bpm': [],
    }
    for name in ESTIMATES:
        for suffix in ('', '_sd', '_valid', '_calibrated'):
            cols[name + suffix] = []
    for e in estimates:
        cols['beat_index'].append(e.beat_index)
        cols['onset_time'].append(e.onset_time)
        cols['valid'].append(e.valid)
        cols['heart_rate_bpm'].append(e.heart_rate_bpm)
        for name in ESTIMATES:
            v: Estimate = getattr(e, name)
            cols[name].append(v.value)
            cols[name + '_sd'].append(v.sd)
            cols[name + '_valid'].append(v.valid)
            cols[name + '_calibrated'].append(v.calibrated)
    out = {}
    for k, v in cols.items():
        if k == 'beat_index':
            out[k] = np.asarray(v, dtype=np.int64)
        elif k == 'valid' or k.endswith(('_valid', '_calibrated')):
            out[k] = np.asarray(v, dtype=bool)
        else:
            out[k] = np.asarray(v, dtype=float)
    return out
