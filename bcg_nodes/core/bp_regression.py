"""The data-driven BP estimator: ridge regression on per-beat wave features, with calibration.

One model per target: PWV (m/s), PP / SBP / DBP / MBP (Pa) or PTT (s) (:func:`target_unit`;
any other target name works with its unit given). Trained on a per-beat feature matrix,
shape (n_beats, n_features), with named columns (wave times, intervals and amplitudes of
the scale, wrist and force signals and the heart rate, in SI units, as the simulated
cohorts give them; any named-column matrix is accepted).

Why plain numpy and not scikit-learn: scikit-learn is not a dependency of the project
(numpy and scipy are the core's only ones), ridge regression has a closed form that is a few
lines and exact (one SVD per cross-validation fold gives every alpha at once), and a fitted
model is saved as JSON of plain numbers instead of a pickle.

Fitting (:func:`fit`)
---------------------
1. Features: all columns, or one sensor's (``sensor='scale' | 'wrist' | 'both'``,
   :func:`sensor_columns`: the columns named ``scale_...`` and/or ``wrist_...``, plus the
   columns of no sensor, such as the heart rate; ``force_...`` columns, the model's own
   force BCG, only with ``sensor=None``).
2. Missing values (a wave not found: NaN or inf) are *imputed*, not dropped: by the training
   median of the feature, plus a 0/1 missing-indicator column for each feature that was
   missing in some training beat (so the fit learns what a missing wave says). A beat is
   never dropped for a missing wave; one with too many (more than ``max_missing`` of the
   features) is flagged invalid at prediction. A feature with no finite training value is an
   error (pick a sensor without it).
3. Standardisation: each design column (features and indicators) to mean 0, SD 1 over the
   training beats (a constant column is left with scale 1 and gets coefficient 0).
4. Ridge: ``beta = argmin (1/n) |y - ybar - Z beta|^2 + alpha |beta|^2``, i.e.
   ``(Z'Z + n alpha I)^-1 Z'(y - ybar)``; alpha per beat, so comparable across data sizes.
5. alpha: the one of ``alphas`` (default ``logspace(-6, 2, 33)``) with the smallest RMSE of
   grouped k-fold cross-validation (``folds``, default 5): whole subjects (``groups``) are
   held out, and the imputation and standardisation are refitted on each training fold,
   so the CV error is that of a subject never seen. Without ``groups`` each beat is its own
   group (optimistic when beats of a subject are alike).
6. Uncertainty: ``residual_sd``, the RMS of the held-out residuals at the chosen alpha (the
   population error, between-subject offsets included), and ``within_sd``, the RMS of the
   held-out residuals about each subject's mean residual (what is left after a per-person
   offset calibration), with the degrees of freedom of the subject means removed.
7. Training range: the Mahalanobis distance of each beat's standardised (imputed) features
   from the training centre, with the pseudo-inverse of their covariance; the limit is the
   ``mahalanobis_quantile`` (default 0.999) quantile of the training beats' own distances.

Prediction (:meth:`RidgeModel.predict`) gives :class:`Prediction`: the value, its SD (the
CV ``residual_sd``), a validity flag and the reason (``'; '``-joined): too many missing
features, or out of the training range (distance beyond the limit).

Per-person calibration (:func:`calibrate`), as cuff-less BP needs: a few beats with cuff
values, grouped into readings; each reading's mean prediction of its valid beats is set
beside its cuff value. ``mode='offset'`` (one reading or more): ``cuff = pred + offset``,
offset the mean difference. ``mode='offset_scale'`` (two readings or more, with different
predictions): ``cuff = offset + scale * pred`` by least squares. The
:class:`CalibratedModel` predicts ``offset + scale * pred`` with SD ``|scale| * within_sd``;
it keeps the model's trend within a person (which an offset cannot improve: see
``trend_r`` of :func:`bcg_nodes.core.agreement.agreement`).

:func:`save` / :func:`load`: a fitted model as JSON (plain numbers, :meth:`RidgeModel.as_dict`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bcg_nodes.core.checks import RngLike, generator
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.files import read_bounded

__all__ = [
    'DEFAULT_ALPHAS',
    'FORMAT',
    'SENSORS',
    'TARGET_UNITS',
    'UNIT_SUFFIXES',
    'CalibratedModel',
    'Prediction',
    'RidgeModel',
    'calibrate',
    'fit',
    'grouped_folds',
    'load',
    'save',
    'sensor_columns',
    'target_unit',
]

TARGET_UNITS: dict[str, str] = {
    'pwv': 'm/s',
    'pp': 'Pa',
    'sbp': 'Pa',
    'dbp': 'Pa',
    'mbp': 'Pa',
    'ptt': 's',
    'ppa': '',
}
"""The BP targets and their SI units ('' dimensionless: PPA, the pulse-pressure amplification).
A name not listed takes its unit from its suffix (:data:`UNIT_SUFFIXES`: ``aortic_pwv_m_s``
m/s, ``sbp_pa`` Pa, ``ptt_arch_s`` s), as the simulated dataset names its targets."""
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (('_m_s', 'm/s'), ('_pa', 'Pa'), ('_s', 's'))
"""Target-name suffixes and their units, the first that matches."""
SENSORS: dict[str, tuple[str, ...]] = {
    'scale': ('scale_',),
    'wrist': ('wrist_',),
    'both': ('scale_', 'wrist_'),
}
"""The column-name prefixes of each sensor subset."""
_SENSOR_PREFIXES = ('scale_', 'wrist_', 'force_')
DEFAULT_ALPHAS = tuple(float(a) for a in np.logspace(-6, 2, 33))
"""The ridge penalties searched by default (per beat, on standardised features)."""
FORMAT = 'limb-bcg ridge bp model'
"""The ``format`` key of a saved model."""
_VERSION = 1
_MAX_JSON_BYTES = 50_000_000


def target_unit(name: str) -> str:
    """The SI unit of a target: :data:`TARGET_UNITS`, else by :data:`UNIT_SUFFIXES`.

    Raises:
        ParameterError: a name with no known unit (pass the unit to :func:`fit`).
    """
    if name in TARGET_UNITS:
        return TARGET_UNITS[name]
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    raise ParameterError(
        f'target {name!r} has no known unit: pass unit= (known: {", ".join(TARGET_UNITS)}, '
        f'or a name ending {", ".join(s for s, _ in UNIT_SUFFIXES)})'
    )


def sensor_columns(columns: Sequence[str], sensor: str | None) -> tuple[str, ...]:
    """The columns of one sensor subset (module docstring, step 1), in their given order;
    all columns for ``sensor=None``.

    Raises:
        ParameterError: an unknown sensor.
    """
    if sensor is None:
        return tuple(columns)
    if sensor not in SENSORS:
        raise ParameterError(f'sensor must be one of {sorted(SENSORS)} or None, got {sensor!r}')
    own = SENSORS[sensor]
    return tuple(c for c in columns if c.startswith(own) or not c.startswith(_SENSOR_PREFIXES))


def grouped_folds(groups: np.ndarray, folds: int, rng: RngLike = 0) -> np.ndarray:
    """The fold (0 .. k-1) of each beat, shape (n,): whole groups to a fold, the groups
    shuffled and dealt into ``k = min(folds, n_groups)`` folds of near-equal group counts.

    Raises:
        InputError: fewer than two groups. ParameterError: ``folds`` < 2.
    """
    if folds < 2:
        raise ParameterError(f'folds must be at least 2, got {folds}')
    _, inverse = np.unique(groups, return_inverse=True)
    n_groups = int(inverse.max()) + 1 if inverse.size else 0
    if n_groups < 2:
        raise InputError(f'cross-validation needs at least 2 subjects, got {n_groups}')
    order = generator(rng).permutation(n_groups)
    fold_of_group = np.empty(n_groups, dtype=int)
    fold_of_group[order] = np.arange(n_groups) % min(folds, n_groups)
    return fold_of_group[inverse]


@dataclass(frozen=True, eq=False)
class _Design:
    """Imputation and standardisation fitted on training beats (p features, k indicators)."""

    medians: np.ndarray  # (p,)
    indicators: np.ndarray  # (k,) feature indices with a missing-indicator column
    mean: np.ndarray  # (p + k,)
    scale: np.ndarray  # (p + k,)

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Standardised design, shape (n, p + k), from raw features (n, p)."""
        missing = ~np.isfinite(x)
        filled = np.where(missing, self.medians, x)
        raw = np.hstack([filled, missing[:, self.indicators].astype(float)])
        return (raw - self.mean) / self.scale


def _fit_design(x: np.ndarray, columns: Sequence[str]) -> _Design:
    missing = ~np.isfinite(x)
    empty = [c for c, m in zip(columns, missing.all(axis=0)) if m]
    if empty:
        raise InputError(
            f'no finite training value of {", ".join(empty)}: leave them out (choose a sensor)'
        )
    medians = np.array([np.median(col[np.isfinite(col)]) for col in x.T])
    indicators = np.flatnonzero(missing.any(axis=0))
    raw = np.hstack([np.where(missing, medians, x), missing[:, indicators].astype(float)])
    mean, sd = raw.mean(axis=0), raw.std(axis=0)
    return _Design(medians, indicators, mean, np.where(sd > 0, sd, 1.0))


def _ridge_path(z: np.ndarray, y: np.ndarray, alphas: np.ndarray) -> np.ndarray:
    """Coefficients for each alpha, shape (p, n_alphas), of centred ``y`` on ``z`` (n, p)."""
    u, s, vt = np.linalg.svd(z, full_matrices=False)
    uty = u.T @ (y - y.mean())
    shrink = s[:, None] / (s[:, None] ** 2 + z.shape[0] * alphas[None, :])
    return vt.T @ (shrink * uty[:, None])


@dataclass(frozen=True)
class Prediction:
    """Per-beat estimates of one target, shapes (n,): ``value`` and ``sd`` in ``unit``."""

    target: str
    unit: str
    value: np.ndarray
    sd: np.ndarray
    valid: np.ndarray
    reason: tuple[str, ...]
    mahalanobis: np.ndarray
    missing_fraction: np.ndarray


@dataclass(frozen=True, eq=False)
class RidgeModel:
    """A fitted ridge estimator of one target (module docstring); arrays over the design
    columns (``columns`` then ``indicator_columns``' indicators) or the features."""

    target: str
    unit: str
    sensor: str | None
    columns: tuple[str, ...]
    medians: np.ndarray
    indicator_columns: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    alpha: float
    alphas: tuple[float, ...]
    cv_rmse: tuple[float, ...]
    residual_sd: float
    within_sd: float
    precision: np.ndarray
    mahalanobis_limit: float
    max_missing: float
    target_range: tuple[float, float]
    n_beats: int
    n_subjects: int
    folds: int

    def _design(self) -> _Design:
        index = {c: i for i, c in enumerate(self.columns)}
        ind = np.array([index[c] for c in self.indicator_columns], dtype=int)
        return _Design(self.medians, ind, self.mean, self.scale)

    def _matrix(self, features: np.ndarray, columns: Sequence[str]) -> np.ndarray:
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[1] != len(columns):
            raise InputError(
                f'features of shape {x.shape} with {len(columns)} column names: '
                'need (n_beats, n_columns)'
            )
        index = {c: i for i, c in enumerate(columns)}
        absent = [c for c in self.columns if c not in index]
        if absent:
            raise InputError(f'the model needs columns missing here: {", ".join(absent)}')
        return x[:, [index[c] for c in self.columns]]

    def predict(self, features: np.ndarray, columns: Sequence[str]) -> Prediction:
        """Estimates for beats ``features`` (n, m) with column names ``columns`` (m; any
        order, extra columns ignored).

        Raises:
            InputError: a column the model needs is absent, or the shape is wrong.
        """
        x = self._matrix(features, columns)
        z = self._design().transform(x)
        value = z @ self.coef + self.intercept
        p = len(self.columns)
        zf = z[:, :p]
        dist = np.sqrt(np.maximum(np.einsum('ij,jk,ik->i', zf, self.precision, zf), 0.0))
        missing = (~np.isfinite(x)).mean(axis=1)
        reasons = []
        for d, m in zip(dist, missing):
            why = []
            if m > self.max_missing:
                why.append(f'{m:.0%} of the features missing (limit {self.max_missing:.0%})')
            if d > self.mahalanobis_limit:
                why.append(
                    f'out of the training range: Mahalanobis distance {d:.3g} '
                    f'beyond {self.mahalanobis_limit:.3g}'
                )
            reasons.append('; '.join(why))
        return Prediction(
            target=self.target,
            unit=self.unit,
            value=value,
            sd=np.full(len(x), self.residual_sd),
            valid=np.array([not r for r in reasons], dtype=bool),
            reason=tuple(reasons),
            mahalanobis=dist,
            missing_fraction=missing,
        )

    def as_dict(self) -> dict[str, Any]:
        """The model as plain JSON numbers, lists and strings (SI units)."""
        return {
            'format': FORMAT,
            'version': _VERSION,
            'target': self.target,
            'unit': self.unit,
            'sensor': self.sensor,
            'columns': list(self.columns),
            'medians': self.medians.tolist(),
            'indicator_columns': list(self.indicator_columns),
            'mean': self.mean.tolist(),
            'scale': self.scale.tolist(),
            'coef': self.coef.tolist(),
            'intercept': float(self.intercept),
            'alpha': float(self.alpha),
            'alphas': list(self.alphas),
            'cv_rmse': list(self.cv_rmse),
            'residual_sd': float(self.residual_sd),
            'within_sd': float(self.within_sd) if math.isfinite(self.within_sd) else None,
            'precision': self.precision.tolist(),
            'mahalanobis_limit': float(self.mahalanobis_limit),
            'max_missing': float(self.max_missing),
            'target_range': list(self.target_range),
            'n_beats': self.n_beats,
            'n_subjects': self.n_subjects,
            'folds': self.folds,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RidgeModel:
        """The model of :meth:`as_dict`.

        Raises:
            InputError: not a saved model of this format, or inconsistent sizes.
        """
        if not isinstance(d, Mapping) or d.get('format') != FORMAT:
            raise InputError(f"not a saved BP model (its 'format' is not {FORMAT!r})")
        if d.get('version') != _VERSION:
            raise InputError(f'saved BP model version {d.get("version")!r}: need {_VERSION}')
        try:
            model = cls(
                target=str(d['target']),
                unit=str(d['unit']),
                sensor=None if d['sensor'] is None else str(d['sensor']),
                columns=tuple(str(c) for c in d['columns']),
                medians=np.asarray(d['medians'], dtype=float),
                indicator_columns=tuple(str(c) for c in d['indicator_columns']),
                mean=np.asarray(d['mean'], dtype=float),
                scale=np.asarray(d['scale'], dtype=float),
                coef=np.asarray(d['coef'], dtype=float),
                intercept=float(d['intercept']),
                alpha=float(d['alpha']),
                alphas=tuple(float(a) for a in d['alphas']),
                cv_rmse=tuple(float(a) for a in d['cv_rmse']),
                residual_sd=float(d['residual_sd']),
                within_sd=math.nan if d['within_sd'] is None else float(d['within_sd']),
                precision=np.asarray(d['precision'], dtype=float).reshape(
                    len(d['columns']), len(d['columns'])
                ),
                mahalanobis_limit=float(d['mahalanobis_limit']),
                max_missing=float(d['max_missing']),
                target_range=(float(d['target_range'][0]), float(d['target_range'][1])),
                n_beats=int(d['n_beats']),
                n_subjects=int(d['n_subjects']),
                folds=int(d['folds']),
            )
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise InputError(f'saved BP model is incomplete or malformed: {err!r}') from None
        p, k = len(model.columns), len(model.indicator_columns)
        sizes = (model.medians.size, model.mean.size, model.scale.size, model.coef.size)
        if sizes != (p, p + k, p + k, p + k) or not set(model.indicator_columns) <= set(
            model.columns
        ):
            raise InputError(f'saved BP model has inconsistent sizes {sizes} for {p} + {k}')
        return model


@dataclass(frozen=True, eq=False)
class CalibratedModel:
    """A model calibrated to one person: ``offset + scale * model`` (module docstring)."""

    model: RidgeModel
    mode: str
    offset: float
    scale: float
    n_readings: int
    residuals: np.ndarray = field(repr=False)

    def predict(self, features: np.ndarray, columns: Sequence[str]) -> Prediction:
        """The calibrated estimates; SD ``|scale| * within_sd``; validity as the model's."""
        raw = self.model.predict(features, columns)
        n = raw.value.size
        return Prediction(
            target=raw.target,
            unit=raw.unit,
            value=self.offset + self.scale * raw.value,
            sd=np.full(n, abs(self.scale) * self.model.within_sd),
            valid=raw.valid,
            reason=raw.reason,
            mahalanobis=raw.mahalanobis,
            missing_fraction=raw.missing_fraction,
        )


def _check_alphas(alphas: Sequence[float] | None) -> np.ndarray:
    a = np.asarray(DEFAULT_ALPHAS if alphas is None else alphas, dtype=float).ravel()
    if a.size == 0 or not (np.isfinite(a).all() and (a > 0).all()):
        raise ParameterError('alphas must be one or more finite positive numbers')
    return a


def fit(
    features: np.ndarray,
    columns: Sequence[str],
    target: np.ndarray,
    target_name: str,
    groups: Sequence[object] | np.ndarray | None = None,
    *,
    unit: str | None = None,
    sensor: str | None = None,
    alphas: Sequence[float] | None = None,
    folds: int = 5,
    max_missing: float = 0.2,
    mahalanobis_quantile: float = 0.999,
    rng: RngLike = 0,
) -> RidgeModel:
    """Fit a ridge model of ``target`` (n,) on ``features`` (n, m) named ``columns`` (m),
    with a subject id per beat ``groups`` (n,) for the grouped cross-validation (module
    docstring). ``unit`` defaults to :data:`TARGET_UNITS` of ``target_name``; ``rng`` seeds
    the assignment of subjects to folds.

    Raises:
        InputError: shapes disagree, a target is not finite, a feature has no finite value,
            fewer than two subjects.
        ParameterError: unknown target without a unit, unknown sensor, bad alphas / folds /
            limits.
    """
    if unit is None:
        unit = target_unit(target_name)
    if not 0.0 <= max_missing <= 1.0:
        raise ParameterError(f'max_missing must be within [0, 1], got {max_missing}')
    if not 0.0 < mahalanobis_quantile <= 1.0:
        raise ParameterError(
            f'mahalanobis_quantile must be within (0, 1], got {mahalanobis_quantile}'
        )
    alpha_grid = _check_alphas(alphas)
    x_all = np.asarray(features, dtype=float)
    columns = [str(c) for c in columns]
    if x_all.ndim != 2 or x_all.shape[1] != len(columns):
        raise InputError(
            f'features of shape {x_all.shape} with {len(columns)} column names: '
            'need (n_beats, n_columns)'
        )
    if len(set(columns)) != len(columns):
        raise InputError('feature column names must be unique')
    used = sensor_columns(columns, sensor)
    if not used:
        raise InputError(f'no feature column for sensor {sensor!r} among {columns}')
    x = x_all[:, [columns.index(c) for c in used]]
    y = np.asarray(target, dtype=float).ravel()
    if y.size != x.shape[0]:
        raise InputError(f'{y.size} target values for {x.shape[0]} beats: need one per beat')
    if not np.isfinite(y).all():
        raise InputError(f'{int((~np.isfinite(y)).sum())} of {y.size} target values are not finite')
    g = np.arange(y.size) if groups is None else np.asarray(groups).ravel()
    if g.size != y.size:
        raise InputError(f'{g.size} subject ids for {y.size} beats: need one per beat')

    # Grouped cross-validation: every alpha at once per fold.
    fold = grouped_folds(g, folds, rng)
    k = int(fold.max()) + 1
    held = np.empty((y.size, alpha_grid.size))
    for f in range(k):
        train, test = fold != f, fold == f
        design = _fit_design(x[train], used)
        coefs = _ridge_path(design.transform(x[train]), y[train], alpha_grid)
        held[test] = design.transform(x[test]) @ coefs + y[train].mean()
    resid = held - y[:, None]
    rmse = np.sqrt((resid**2).mean(axis=0))
    best = int(np.argmin(rmse))
    r = resid[:, best]
    _, inverse, counts = np.unique(g, return_inverse=True, return_counts=True)
    centred = r - (np.bincount(inverse, weights=r) / counts)[inverse]
    dof = y.size - counts.size
    within = math.sqrt(float(centred @ centred) / dof) if dof > 0 else math.nan

    # The final fit on all beats.
    design = _fit_design(x, used)
    z = design.transform(x)
    coef = _ridge_path(z, y, alpha_grid[best : best + 1])[:, 0]
    p = len(used)
    zf = z[:, :p]
    precision = np.linalg.pinv(zf.T @ zf / max(y.size - 1, 1), rcond=1e-10, hermitian=True)
    dist = np.sqrt(np.maximum(np.einsum('ij,jk,ik->i', zf, precision, zf), 0.0))
    return RidgeModel(
        target=target_name,
        unit=unit,
        sensor=sensor,
        columns=tuple(used),
        medians=design.medians,
        indicator_columns=tuple(used[i] for i in design.indicators),
        mean=design.mean,
        scale=design.scale,
        coef=coef,
        intercept=float(y.mean()),
        alpha=float(alpha_grid[best]),
        alphas=tuple(float(a) for a in alpha_grid),
        cv_rmse=tuple(float(v) for v in rmse),
        residual_sd=float(rmse[best]),
        within_sd=within,
        precision=precision,
        mahalanobis_limit=float(np.quantile(dist, mahalanobis_quantile)),
        max_missing=float(max_missing),
        target_range=(float(y.min()), float(y.max())),
        n_beats=int(y.size),
        n_subjects=int(counts.size),
        folds=k,
    )


def calibrate(
    model: RidgeModel,
    features: np.ndarray,
    columns: Sequence[str],
    cuff_values: float | Sequence[float] | np.ndarray,
    mode: Literal['offset', 'offset_scale'] = 'offset',
    readings: Sequence[object] | np.ndarray | None = None,
) -> CalibratedModel:
    """Calibrate ``model`` to one person from beats ``features`` (n, m) named ``columns``
    and their cuff values (module docstring).

    ``cuff_values``: one number (one reading, all beats) or one per beat (n,); ``readings``
    (n,) says which beats belong to one reading (default: one reading for a single cuff
    value, else one reading per beat). A reading's cuff value is the mean of its beats';
    only valid beats count.

    Raises:
        InputError: sizes disagree, a non-finite cuff value, a reading with no valid beat,
            too few readings for the mode, or predictions that do not vary (offset_scale).
        ParameterError: unknown mode.
    """
    if mode not in ('offset', 'offset_scale'):
        raise ParameterError(f"mode must be 'offset' or 'offset_scale', got {mode!r}")
    pred = model.predict(features, columns)
    n = pred.value.size
    if n == 0:
        raise InputError('calibration needs at least one beat')
    cuff = np.asarray(cuff_values, dtype=float)
    single = cuff.ndim == 0
    cuff = np.full(n, float(cuff)) if single else cuff.ravel()
    if cuff.size != n:
        raise InputError(f'{cuff.size} cuff values for {n} beats: need one, or one per beat')
    if not np.isfinite(cuff).all():
        raise InputError('cuff values must be finite')
    if readings is None:
        readings = np.zeros(n, dtype=int) if single else np.arange(n)
    ids = np.asarray(readings).ravel()
    if ids.size != n:
        raise InputError(f'{ids.size} reading ids for {n} beats: need one per beat')
    labels = np.unique(ids)
    pred_r, cuff_r = [], []
    for label in labels:
        sel = (ids == label) & pred.valid
        if not sel.any():
            reasons = sorted({pred.reason[i] for i in np.flatnonzero(ids == label)})
            raise InputError(f'reading {label!r} has no valid beat ({"; ".join(reasons)})')
        pred_r.append(float(pred.value[sel].mean()))
        cuff_r.append(float(cuff[sel].mean()))
    p_r, c_r = np.array(pred_r), np.array(cuff_r)
    if mode == 'offset':
        offset, scale = float((c_r - p_r).mean()), 1.0
    else:
        if labels.size < 2:
            raise InputError(
                f'offset_scale calibration needs 2 or more readings, got {labels.size}'
            )
        spread = p_r - p_r.mean()
        if not float(spread @ spread) > 0:
            raise InputError('offset_scale calibration: the readings predict the same value')
        scale = float(spread @ (c_r - c_r.mean())) / float(spread @ spread)
        offset = float(c_r.mean() - scale * p_r.mean())
    return CalibratedModel(
        model=model,
        mode=mode,
        offset=offset,
        scale=scale,
        n_readings=int(labels.size),
        residuals=c_r - (offset + scale * p_r),
    )


def save(model: RidgeModel, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``model`` as JSON to ``path``; an existing file only with ``overwrite``.

    Raises:
        InputError: the file exists and ``overwrite`` is False.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise InputError(f'{path} exists: pass overwrite to replace it')
    path.write_text(json.dumps(model.as_dict(), indent=1, allow_nan=False) + '\n')
    return path


def load(path: str | Path) -> RidgeModel:
    """The model saved at ``path`` (:func:`save`).

    Raises:
        InputError: not a regular file, not JSON, or not a saved model.
    """
    text = read_bounded(path, _MAX_JSON_BYTES, 'BP model')
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(f'BP model {path} is not JSON: {err}') from None
    return RidgeModel.from_dict(data)
