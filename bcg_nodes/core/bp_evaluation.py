"""The evaluation of the BP-feature estimators on held-out simulated subjects (issue 17 item 3).

What is compared
----------------
Estimates (:data:`EVALUATED`): aortic PWV (m/s), the root -> iliac bifurcation transit time
PTT (s), the aortic pulse pressure PP (Pa), its amplification PPA (dimensionless), and, after a
calibration only, DBP / MBP / SBP (Pa); each against the per-beat truth of the simulated
cohort (:data:`bcg_nodes.core.bp_estimator.DATASET_TARGETS`).

Estimators: ``'ridge'``, the trained data-driven bundle of each sensor
(:class:`~bcg_nodes.core.bp_estimator.RidgeBundle`, one row per beat), and ``'model'``, the
model-based inversion (:func:`bcg_nodes.core.bp_inversion.invert`, body ``'marginalise'``)
of ensembles of ``ensemble_beats`` consecutive valid beats of one segment (one row per
ensemble, its truth the mean of its beats'); the model is slower, so it runs on the first
``model_subjects`` held-out subjects only, and its speed is measured.

Modes (:data:`MODES`):

* ``population``: the estimate as it comes, no per-person information;
* ``one_reading``: the subject's first reading -- the truth of the first
  :data:`READING_BEATS` valid beats of its first segment (for the model: its first
  ensemble) -- sets an offset (PWV, PTT) or a ratio (PP) by
  :func:`~bcg_nodes.core.bp_estimator.fit_calibration`, applied to its other beats; DBP is
  the reading's, SBP = DBP + PP, MBP = DBP + form factor x PP, PPA is not calibrated (the
  estimator's rules, :mod:`bcg_nodes.core.bp_estimator`);
* ``two_readings``: a second reading, the first valid beats of its second segment (another
  PWV / PP level), and offset + scale from both (subjects with one segment are left out);
  DBP the latest reading's.

Every mode is scored on the same rows: the valid rows of held-out subjects that are in no
reading. Statistics (:func:`bcg_nodes.core.agreement.agreement`, with the subject of each
row): r (Fisher-z 95 % CI), MAE, bias +- SD (the repeated-measures SD of Bland & Altman 2007)
and the within-subject trend r. Counts: rows, valid rows, and the invalid ones by reason.

Held out: :func:`check_held_out` refuses a test set that shares a subject (same body and
haemodynamics: :attr:`Beats.fingerprints`) with the training set; a split of one dataset is
by subject (:meth:`bcg_nodes.core.bp_dataset.BpDataset.split`).

Also here: :func:`identifiability_table` (:func:`bcg_nodes.core.bp_inversion.identifiability`
at typical truths), :func:`check_targets` (the issue's targets, met / not met),
:data:`LITERATURE` (what studies on real people report, to set beside ours, simulated),
:func:`mimic_beats` (a real arterial-pressure record through the model at several bodies and
PWVs, plus sensor noise: real-BP-driven beats), :func:`quick_cohorts` (small cohorts simulated
on the fly) and :func:`render` (the report's text tables, display units m/s, ms, mmHg).

Conventions: SI in every array and in the results dict (JSON-able, None for an undefined
number); arrays per row have shape (n,).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bcg_nodes.core import bp_estimator as be
from bcg_nodes.core.agreement import agreement
from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.bp_dataset import (
    FEATURES,
    RUN_KEY,
    BpDataset,
    DatasetSpec,
    Interventions,
    beat_features,
    simulate_dataset,
)
from bcg_nodes.core.bp_inversion import SENSORS as SIGNAL_SETS
from bcg_nodes.core.bp_inversion import BeatLibrary, draw_bodies, identifiability, invert
from bcg_nodes.core.checks import RngLike, generator
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import MODERATE, NOISY, SensorNoise
from bcg_nodes.core.pipeline import ModelParams, run_model
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg
from bcg_nodes.core.waves import SIGNALS, PairResult, SignalResult, WaveResult

__all__ = [
    'CALIBRATION',
    'EVALUATED',
    'LITERATURE',
    'MODES',
    'READING_BEATS',
    'TARGETS',
    'Beats',
    'Rows',
    'Target',
    'calibrated',
    'check_held_out',
    'check_targets',
    'ensemble_rows',
    'ensembles',
    'evaluate',
    'identifiability_table',
    'invert_rows',
    'mimic_beats',
    'quick_cohorts',
    'quick_library',
    'reading_masks',
    'render',
    'ridge_rows',
    'score',
]

EVALUATED = ('pwv', 'ptt', 'pp', 'ppa', 'dbp', 'mbp', 'sbp')
"""The estimates scored, in report order (units :data:`bcg_nodes.core.bp_estimator.ESTIMATES`)."""
RAW = ('pwv', 'ptt', 'pp', 'ppa')
"""The estimates the waves carry (the rest need a cuff reading)."""
MODES = ('population', 'one_reading', 'two_readings')
REPORTED = ('ridge', 'ridge_ensemble', 'model')
"""The rows of the report: the ridge per beat, the ridge's beats averaged over the model's
ensembles (:func:`ensemble_rows`: the same 10 beats, so trends compare), the model."""
CALIBRATION = be.ONE_READING
"""One-reading calibration of the raw estimates the estimator calibrates (two readings:
`bp_estimator.calibration_for`); PPA stays as estimated."""
READING_BEATS = 10
"""Valid beats (ridge) behind one calibration reading; the model's reading is one ensemble."""
_MAX_REASONS = 8
_NUMBER = re.compile(r'(?<![\d.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?')


# --- beats of held-out subjects -----------------------------------------------------------


def _fingerprint(d: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class Beats:
    """Labelled beats of some subjects: features as :data:`bcg_nodes.core.bp_dataset.FEATURES`.

    Attributes
    ----------
    features : ndarray, shape (n, m)
    feature_names : tuple of str, (m,)
    truth : dict of estimate name -> ndarray (n,)
        SI (:data:`RAW` and dbp, mbp, sbp).
    subject, segment : ndarray of int, (n,)
    valid : ndarray of bool, (n,)
        The beat was valid and its truth complete.
    reason : ndarray of str, (n,)
        Why not ('' when valid).
    fingerprints : dict of subject id -> str
        A hash of each subject's body and haemodynamics (not its id): the same person in two
        datasets has the same fingerprint.
    cohort : dict
        How the dataset was simulated (its spec's ``cohort`` entry: subjects, noise, seed),
        empty when unknown.
    """

    features: np.ndarray
    feature_names: tuple[str, ...]
    truth: dict[str, np.ndarray]
    subject: np.ndarray
    segment: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    fingerprints: dict[int, str]
    cohort: dict[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_dataset(cls, ds: BpDataset) -> Beats:
        """The beats of a simulated dataset."""
        truth = {k: ds.targets[col] for k, col in be.DATASET_TARGETS.items()}
        prints = {}
        for d in ds.draws:
            own = d.as_dict()
            own.pop('subject_id')
            prints[d.subject_id] = _fingerprint(own)
        return cls(
            ds.features,
            tuple(ds.feature_names),
            truth,
            ds.subject_id.astype(np.int64),
            ds.segment_id.astype(np.int64),
            ds.valid.astype(bool),
            ds.reason.astype(str),
            prints,
            dict(cohort) if isinstance(cohort := ds.spec.get(RUN_KEY), Mapping) else {},
        )

    @property
    def n(self) -> int:
        return int(self.subject.size)

    @property
    def subjects(self) -> np.ndarray:
        return np.unique(self.subject)

    def subset(self, subjects: Sequence[int] | np.ndarray) -> Beats:
        """The beats of these subjects only."""
        keep = np.isin(self.subject, np.asarray(subjects))
        return Beats(
            self.features[keep],
            self.feature_names,
            {k: v[keep] for k, v in self.truth.items()},
            self.subject[keep],
            self.segment[keep],
            self.valid[keep],
            self.reason[keep],
            {s: p for s, p in self.fingerprints.items() if s in set(np.asarray(subjects).tolist())},
            self.cohort,
        )

    def records(self, index: Sequence[int] | np.ndarray) -> list[BeatRecord]:
        """These beats as :class:`~bcg_nodes.core.analysis.BeatRecord` (the inverse of
        :func:`~bcg_nodes.core.bp_dataset.beat_features`; a NaN is a wave not found)."""
        col = {c: i for i, c in enumerate(self.feature_names)}
        out = []
        for i in np.asarray(index, dtype=int):
            row = self.features[i]
            rr = float(row[col['rr_s']])
            signals = {}
            for sig, spec in SIGNALS.items():
                unit = _unit_suffix(spec.unit)
                waves = []
                for w in spec.waves:
                    t = float(row[col[f'{sig}_{w.label}_time_s']])
                    a = float(row[col[f'{sig}_{w.label}_amplitude_{unit}']])
                    found = math.isfinite(t) and math.isfinite(a)
                    waves.append(
                        WaveResult(
                            w.label,
                            w.polarity,
                            found,
                            '' if found else 'not found',
                            t if found else math.nan,
                            a if found else math.nan,
                        )
                    )
                pairs = []
                for a_, b_ in zip(spec.waves, spec.waves[1:]):
                    key = f'{sig}_{a_.label}{b_.label}'
                    iv = float(row[col[f'{key}_interval_s']])
                    am = float(row[col[f'{key}_amplitude_{unit}']])
                    ok = math.isfinite(iv) and math.isfinite(am)
                    pairs.append(
                        PairResult(
                            a_.label,
                            b_.label,
                            ok,
                            iv if ok else math.nan,
                            am if ok else math.nan,
                        )
                    )
                signals[sig] = SignalResult(spec.signal, spec.unit, tuple(waves), tuple(pairs))
            out.append(
                BeatRecord(
                    beat_index=int(i),
                    onset_sample_index=0,
                    onset_time=0.0,
                    duration=rr if math.isfinite(rr) else 0.0,
                    valid=bool(self.valid[i]),
                    invalid_reason=str(self.reason[i]),
                    **signals,
                )
            )
        return out


def _unit_suffix(unit: str) -> str:
    return {'m': 'm', 'm/s^2': 'm_s2', 'N': 'N'}[unit]


def check_held_out(
    train: Beats | BpDataset | None,
    test: Beats,
    name: str = 'test',
    training: Mapping[str, Any] | None = None,
) -> None:
    """Refuse a test set that shares a subject with the training set: the same person
    (:attr:`Beats.fingerprints`) in ``train``, or, for a trained model known by its
    ``training`` metadata only (:attr:`~bcg_nodes.core.bp_estimator.RidgeBundle.training`),
    a test cohort simulated with the training cohort's seed (subject i of a seed is the
    same person whatever the noise).

    Raises
    ------
    InputError
        Naming how many of the test subjects were also trained on, or the shared seed.
    """
    seed = ((training or {}).get('cohort') or {}).get('seed')
    if seed is not None and test.cohort.get('seed') == seed:
        raise InputError(
            f"{name}: simulated with seed {seed}, as the model's training cohort: its subjects "
            'are the training subjects; evaluate on a cohort of another seed'
        )
    if train is None:
        return
    seen = set(
        (Beats.from_dataset(train) if isinstance(train, BpDataset) else train).fingerprints.values()
    )
    shared = [s for s, p in test.fingerprints.items() if p in seen]
    if shared:
        raise InputError(
            f'{name}: {len(shared)} of its {len(test.fingerprints)} subjects are in the training '
            'set (same body and haemodynamics); evaluate on held-out subjects only'
        )


# --- rows: estimates beside truth ---------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Rows:
    """Estimates of one estimator and sensor beside their truth: one row per beat or ensemble.

    Attributes
    ----------
    subject, segment, order : ndarray of int, (n,)
        The row's subject, segment and position in its segment (time order).
    truth, raw : dict of estimate -> ndarray (n,)
        SI; ``raw`` holds the estimates the estimator gives (no calibration), NaN where none.
    valid : dict of estimate -> ndarray of bool (n,)
    reason : tuple of str, (n,)
        Why the row's PWV is not valid ('' when it is).
    n_beats : ndarray of int, (n,)
        Beats behind each row.
    form_factor : float
        (MBP - DBP) / PP of the estimator (the ridge bundle's; the model's
        `bp_estimator.default_form_factor`).
    """

    subject: np.ndarray
    segment: np.ndarray
    order: np.ndarray
    truth: dict[str, np.ndarray]
    raw: dict[str, np.ndarray]
    valid: dict[str, np.ndarray]
    reason: tuple[str, ...]
    n_beats: np.ndarray
    form_factor: float = 1.0 / 3.0

    @property
    def n(self) -> int:
        return int(self.subject.size)

    def counts(self) -> dict[str, Any]:
        """Rows, valid rows (PWV) and the invalid ones by reason (the commonest first; the
        numbers in a reason replaced by ``#``, so that e.g. every 'Mahalanobis distance #
        beyond #' counts as one reason)."""
        tally = Counter(_NUMBER.sub('#', r) for r in self.reason if r)
        return {
            'rows': self.n,
            'valid': int(self.valid['pwv'].sum()) if 'pwv' in self.valid else 0,
            'invalid_reasons': dict(tally.most_common(_MAX_REASONS)),
        }


def ridge_rows(bundle: be.RidgeBundle, beats: Beats) -> Rows:
    """The ridge bundle's per-beat estimates of ``beats`` (one row per beat)."""
    raw, valid = {}, {}
    reason = np.where(beats.valid, '', beats.reason).astype(object)
    for name in RAW:
        model = bundle.models.get(name)
        if model is None:
            raw[name] = np.full(beats.n, math.nan)
            valid[name] = np.zeros(beats.n, dtype=bool)
            continue
        pred = model.predict(beats.features, beats.feature_names)
        raw[name] = pred.value
        valid[name] = beats.valid & pred.valid
        if name == 'pwv':
            why = np.asarray(pred.reason, dtype=object)
            reason = np.where(beats.valid & ~pred.valid, why, reason)
    return Rows(
        beats.subject,
        beats.segment,
        _order(beats.subject, beats.segment),
        {k: beats.truth[k] for k in EVALUATED},
        raw,
        valid,
        tuple(str(r) for r in reason),
        np.ones(beats.n, dtype=np.int64),
        bundle.form_factor,
    )


def _order(subject: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """Position of each row within its (subject, segment), in array order."""
    out = np.zeros(subject.size, dtype=np.int64)
    seen: Counter = Counter()
    for i, key in enumerate(zip(subject.tolist(), segment.tolist())):
        out[i] = seen[key]
        seen[key] += 1
    return out


def ensembles(
    subject: np.ndarray, segment: np.ndarray, valid: np.ndarray, size: int
) -> list[tuple[int, int, np.ndarray]]:
    """``(subject, segment, indices)`` of each ensemble: ``size`` consecutive valid rows of
    one segment (a last part of at least half that many too), in subject, segment order."""
    groups = []
    for s in np.unique(subject):
        for g in np.unique(segment[subject == s]):
            idx = np.flatnonzero((subject == s) & (segment == g) & valid)
            for a in range(0, idx.size, size):
                part = idx[a : a + size]
                if part.size * 2 >= size:
                    groups.append((int(s), int(g), part))
    return groups


def ensemble_rows(rows: Rows, size: int) -> Rows:
    """Per-beat rows averaged over :func:`ensembles` of ``size`` valid-PWV beats: each
    estimate and truth the mean of its valid beats (an estimate valid where at least half
    of them are), so a per-beat estimator is scored on the model's footing (its trend over
    ensembles, not beats)."""
    groups = ensembles(rows.subject, rows.segment, rows.valid['pwv'], size)
    n = len(groups)
    truth = {k: np.array([float(np.mean(v[g[2]])) for g in groups]) for k, v in rows.truth.items()}
    raw, valid = {}, {}
    for k, v in rows.raw.items():
        ok = rows.valid[k]
        raw[k] = np.array(
            [float(np.mean(v[g[2]][ok[g[2]]])) if ok[g[2]].any() else math.nan for g in groups]
        )
        valid[k] = np.array([2 * int(ok[g[2]].sum()) >= g[2].size for g in groups], dtype=bool)
    subject = np.array([g[0] for g in groups], dtype=np.int64)
    segment = np.array([g[1] for g in groups], dtype=np.int64)
    return Rows(
        subject,
        segment,
        _order(subject, segment),
        truth,
        raw,
        valid,
        tuple('' for _ in range(n)),
        np.array([g[2].size for g in groups], dtype=np.int64),
        rows.form_factor,
    )


def invert_rows(
    library: BeatLibrary,
    beats: Beats,
    sensor: str,
    *,
    ensemble_beats: int = 10,
    n_draws: int = 24,
    body_prior: str = 'marginalise',
    rng: RngLike = 0,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Rows, dict[str, float]]:
    """The model-based estimates of ``beats``: one row per ensemble of ``ensemble_beats``
    consecutive valid beats of one segment (a last part of at least half that many too).

    Returns
    -------
    (Rows, speed)
        ``speed``: ``ensembles``, ``seconds``, ``ensembles_per_s``, ``beats_per_s``.
    """
    if sensor not in SIGNAL_SETS:
        raise ParameterError(f'sensor {sensor!r}: choose from {sorted(SIGNAL_SETS)}')
    groups = ensembles(beats.subject, beats.segment, beats.valid, ensemble_beats)
    n = len(groups)
    truth = {k: np.full(n, math.nan) for k in EVALUATED}
    raw = {k: np.full(n, math.nan) for k in RAW}
    valid = {k: np.zeros(n, dtype=bool) for k in RAW}
    reason = []
    seed = int(generator(rng).integers(0, 2**31))
    t0 = time.perf_counter()
    for i, (_, _, part) in enumerate(groups):
        for k in EVALUATED:
            truth[k][i] = float(np.mean(beats.truth[k][part]))
        inv = invert(
            beats.records(part),
            library,
            body_prior=body_prior,
            signals=SIGNAL_SETS[sensor],
            n_draws=n_draws,
            max_reduced_chi2=be.MAX_REDUCED_CHI2,
            rng=seed,
        )
        for k in ('pwv', 'pp', 'ptt'):
            raw[k][i] = inv.estimate[k]
            valid[k][i] = inv.valid
        reason.append(inv.reason)
        if progress is not None:
            progress(i + 1, n)
    seconds = time.perf_counter() - t0
    n_b = np.array([g[2].size for g in groups], dtype=np.int64)
    rows = Rows(
        np.array([g[0] for g in groups], dtype=np.int64),
        np.array([g[1] for g in groups], dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        truth,
        raw,
        valid,
        tuple(reason),
        n_b,
        be.default_form_factor(),
    )
    rows = dataclasses.replace(rows, order=_order(rows.subject, rows.segment))
    speed = {
        'ensembles': n,
        'seconds': seconds,
        'ensembles_per_s': n / seconds if seconds > 0 else math.nan,
        'beats_per_s': float(n_b.sum()) / seconds if seconds > 0 else math.nan,
        'body_draws': n_draws,
    }
    return rows, speed


# --- calibration and scores ---------------------------------------------------------------


def reading_masks(rows: Rows, per_reading: int) -> tuple[np.ndarray, np.ndarray]:
    """(first, second) reading of each subject, boolean masks (n,): the first
    ``per_reading`` rows with a valid PWV of its first segment, and of its second segment
    (none when it has one)."""
    first = np.zeros(rows.n, dtype=bool)
    second = np.zeros(rows.n, dtype=bool)
    ok = rows.valid['pwv']
    for s in np.unique(rows.subject):
        segs = np.unique(rows.segment[rows.subject == s])
        for mask, g in zip((first, second), segs[:2]):
            idx = np.flatnonzero((rows.subject == s) & (rows.segment == g) & ok)
            mask[idx[:per_reading]] = True
    return first, second


def calibrated(
    rows: Rows, mode: str, first: np.ndarray, second: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The estimates of ``mode`` (:data:`MODES`) and their validity, per estimate (n,).

    Population: the raw estimates; DBP, MBP, SBP not valid (not in the waves). Calibrated
    (as :class:`~bcg_nodes.core.bp_estimator.BpEstimator` does): per subject, each raw
    estimate's reading value (the mean over the reading's valid rows) against the reading's
    truth (:func:`~bcg_nodes.core.bp_estimator.calibration_for`: :data:`CALIBRATION` for one
    reading, offset and scale for two whose truths span its ``MIN_SPAN``), applied to all its
    rows; PPA as estimated; DBP the latest reading's, SBP = DBP + PP, MBP = DBP + form factor
    x PP. A subject without the reading(s) the mode needs has no valid calibrated row.
    """
    if mode not in MODES:
        raise ParameterError(f'mode {mode!r}: choose from {MODES}')
    value = {k: np.full(rows.n, math.nan) for k in EVALUATED}
    valid = {k: np.zeros(rows.n, dtype=bool) for k in EVALUATED}
    if mode == 'population':
        for k in RAW:
            value[k], valid[k] = rows.raw[k].copy(), rows.valid[k].copy()
        return value, valid
    for s in np.unique(rows.subject):
        own = rows.subject == s
        readings = [first & own] if mode == 'one_reading' else [first & own, second & own]
        if not all(r.any() for r in readings):
            continue
        for k in RAW:
            if k not in CALIBRATION:
                value[k][own], valid[k][own] = rows.raw[k][own], rows.valid[k][own]
        for k in CALIBRATION:
            raw_r, ref_r = [], []
            for r in readings:
                use = r & rows.valid[k]
                if use.any():
                    raw_r.append(float(rows.raw[k][use].mean()))
                    ref_r.append(float(rows.truth[k][r].mean()))
            if len(raw_r) < len(readings):
                continue
            try:
                offset, scale, _ = be.calibration_for(k, np.array(raw_r), np.array(ref_r))
            except (InputError, ParameterError):
                continue
            value[k][own] = offset + scale * rows.raw[k][own]
            valid[k][own] = rows.valid[k][own]
        dbp = float(rows.truth['dbp'][readings[-1]].mean())
        value['dbp'][own] = dbp
        valid['dbp'][own] = rows.valid['pwv'][own]
        value['sbp'][own] = dbp + value['pp'][own]
        value['mbp'][own] = dbp + rows.form_factor * value['pp'][own]
        for k in ('sbp', 'mbp'):
            valid[k][own] = valid['pp'][own]
    return value, valid


def score(
    rows: Rows, value: np.ndarray, valid: np.ndarray, use: np.ndarray, name: str
) -> dict[str, Any]:
    """:func:`~bcg_nodes.core.agreement.agreement` of one estimate over the rows ``use &
    valid`` (SI; ``unit`` from :data:`~bcg_nodes.core.bp_estimator.ESTIMATES`), with ``n``
    and ``n_subjects``; ``{'n': k, 'reason': why}`` when it cannot be scored."""
    sel = use & valid & np.isfinite(value) & np.isfinite(rows.truth[name])
    if sel.sum() < 2:
        why = 'not in the waves: needs a cuff reading' if name in ('dbp', 'mbp', 'sbp') else ''
        if name in rows.raw and not np.isfinite(rows.raw[name]).any():
            why = 'not estimated by this estimator'
        return {'n': int(sel.sum()), 'reason': why or 'fewer than 2 valid rows'}
    a = agreement(value[sel], rows.truth[name][sel], rows.subject[sel], be.ESTIMATES[name])
    return a.as_dict()


def evaluate_rows(
    rows: Rows, per_reading: int, pairs: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Counts and the scores of every mode and estimate (the rows in no reading); with
    ``pairs`` (a dict) it is filled with ``{mode: {estimate: (estimates, truths)}}``, the
    scored pairs (SI, shape (k,)), for the figures."""
    first, second = reading_masks(rows, per_reading)
    use = ~(first | second)
    out: dict[str, Any] = {'counts': rows.counts(), 'modes': {}}
    out['counts']['readings_rows'] = int((first | second).sum())
    out['counts']['scored_rows'] = int((use & rows.valid['pwv']).sum())
    out['counts']['subjects'] = int(np.unique(rows.subject).size)
    for mode in MODES:
        value, valid = calibrated(rows, mode, first, second)
        out['modes'][mode] = {k: score(rows, value[k], valid[k], use, k) for k in EVALUATED}
        if pairs is not None:
            pairs[mode] = {}
            for k in EVALUATED:
                sel = use & valid[k] & np.isfinite(value[k]) & np.isfinite(rows.truth[k])
                pairs[mode][k] = (value[k][sel], rows.truth[k][sel])
    return out


# --- the whole evaluation -----------------------------------------------------------------


def evaluate(
    tests: Mapping[str, Beats],
    *,
    bundles: Mapping[str, be.RidgeBundle] | None = None,
    library: BeatLibrary | None = None,
    estimators: Sequence[str] = be.ESTIMATORS,
    sensors: Sequence[str] = be.SENSORS,
    model_subjects: int = 10,
    model_tests: Sequence[str] | None = None,
    ensemble_beats: int = 10,
    n_draws: int = 24,
    rng: RngLike = 0,
    progress: Callable[[str], None] | None = None,
    pairs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Score the estimators on each test set (held-out subjects only: check them with
    :func:`check_held_out` first).

    Parameters
    ----------
    tests : mapping name -> Beats
        E.g. one per noise level.
    bundles : mapping sensor -> RidgeBundle
        For ``'ridge'``.
    library : BeatLibrary
        For ``'model'``.
    model_subjects : int
        The model runs on the first this many subjects (by id) of each test set.
    model_tests : sequence of str, optional
        The test sets the model runs on (default all).
    pairs : dict, optional
        Filled with the scored pairs, ``{test: {estimator: {sensor: {mode: {estimate:
        (estimates, truths)}}}}}`` (:func:`evaluate_rows`).

    Returns
    -------
    dict
        ``{'tests': {name: {'subjects', 'beats', estimator: {sensor: {'counts', 'modes':
        {mode: {estimate: agreement}}}}}}, 'model_speed': {name: {sensor: speed}}}``.
    """
    say = progress or (lambda _msg: None)
    out: dict[str, Any] = {'tests': {}, 'model_speed': {}}
    for name, beats in tests.items():
        entry: dict[str, Any] = {
            'subjects': int(beats.subjects.size),
            'beats': beats.n,
            'valid_beats': int(beats.valid.sum()),
        }
        for est in estimators:
            entry[est] = {}
            for sensor in sensors:
                if est == 'ridge':
                    if bundles is None or sensor not in bundles:
                        continue
                    rows = ridge_rows(bundles[sensor], beats)
                    entry[est][sensor] = evaluate_rows(
                        rows, READING_BEATS, _slot(pairs, name, est, sensor)
                    )
                    ok = int(rows.valid['pwv'].sum())
                    say(f'{name}: ridge {sensor}: {rows.n} beats, {ok} valid')
                    entry.setdefault('ridge_ensemble', {})[sensor] = evaluate_rows(
                        ensemble_rows(rows, ensemble_beats),
                        1,
                        _slot(pairs, name, 'ridge_ensemble', sensor),
                    )
                else:
                    if library is None or (model_tests is not None and name not in model_tests):
                        continue
                    chosen = beats.subset(beats.subjects[:model_subjects])

                    def tick(done: int, total: int, where: str = f'{name}: model {sensor}') -> None:
                        if done == total or done % 20 == 0:
                            say(f'{where}: {done}/{total} ensembles')

                    rows, speed = invert_rows(
                        library,
                        chosen,
                        sensor,
                        ensemble_beats=ensemble_beats,
                        n_draws=n_draws,
                        rng=rng,
                        progress=tick,
                    )
                    speed['subjects'] = int(chosen.subjects.size)
                    out['model_speed'].setdefault(name, {})[sensor] = speed
                    entry[est][sensor] = evaluate_rows(rows, 1, _slot(pairs, name, est, sensor))
        out['tests'][name] = entry
    return out


def _slot(pairs: dict[str, Any] | None, *keys: str) -> dict[str, Any] | None:
    if pairs is None:
        return None
    for k in keys:
        pairs = pairs.setdefault(k, {})
    return pairs


# --- identifiability, targets, literature --------------------------------------------------

IDENTIFIABILITY_TRUTHS = tuple(
    (pwv, mmhg_to_pa(pp)) for pwv, pp in ((6.5, 35.0), (7.5, 38.0), (8.5, 41.0), (9.0, 44.0))
)
"""(PWV m/s, PP Pa) at which :func:`identifiability_table` inverts the waves of drawn bodies."""


IDENTIFIABLE_WITHIN = {'pwv': 0.5, 'pp': 5.0 / 40.0}
"""The MAE (PWV m/s, PP relative) within which :func:`identifiability_table` calls a feature
identifiable: the issue's targets (PP: 5 mmHg of a 40 mmHg pulse)."""


def identifiability_table(
    library: BeatLibrary,
    *,
    heart_rate_bpm: float = 70.0,
    n_draws: int = 24,
    truths: Sequence[tuple[float, float]] = IDENTIFIABILITY_TRUTHS,
    rng: RngLike = 0,
) -> dict[str, Any]:
    """:func:`~bcg_nodes.core.bp_inversion.identifiability` numbers per sensor and feature
    (PWV m/s, PP relative), with the truths and a verdict per feature and sensor against the
    issue's targets (:data:`IDENTIFIABLE_WITHIN`: PWV 0.5 m/s; PP 5 mmHg of 40, 12.5 %):
    ``identifiable with the body unknown`` when the body-unknown MAE is within it, ``after one
    calibration reading`` when the calibrated MAE is, else ``not to the target even after
    calibration``; DBP / MBP / SBP levels are never in the waves."""
    table = identifiability(
        library, truths, heart_rate_bpm=heart_rate_bpm, n_draws=n_draws, rng=rng
    )
    verdict: dict[str, dict[str, str]] = {}
    for sensor, feats in table.items():
        verdict[sensor] = {}
        for name, v in feats.items():
            limit = IDENTIFIABLE_WITHIN[name]
            if v['population_mae'] <= limit:
                verdict[sensor][name] = 'identifiable with the body unknown'
            elif v['calibrated_mae'] <= limit:
                verdict[sensor][name] = 'after one calibration reading'
            else:
                verdict[sensor][name] = 'not to the target even after calibration'
        for name in ('dbp', 'mbp', 'sbp'):
            verdict[sensor][name] = 'only from a cuff reading (a constant pressure cancels)'
    return {
        'numbers': table,
        'verdict': verdict,
        'truths': [{'pwv_m_s': p, 'pp_pa': q} for p, q in truths],
        'heart_rate_bpm': heart_rate_bpm,
        'body_draws': n_draws,
    }


@dataclass(frozen=True)
class Target:
    """One target of the issue: ``estimate``'s ``statistic`` ``op`` ``limit`` (SI)."""

    estimate: str
    statistic: str
    op: str
    limit: float
    label: str


TARGETS = (
    Target('pwv', 'r', '>=', 0.9, 'PWV r >= 0.9'),
    Target('pwv', 'mae', '<=', 0.5, 'PWV MAE <= 0.5 m/s'),
    Target('pp', 'mae', '<=', mmhg_to_pa(5.0), 'PP MAE <= 5 mmHg'),
    Target('pwv', 'trend_r', '>=', 0.9, 'within-person PWV trend r >= 0.9'),
)
"""The issue's targets: held-out subjects, body unknown, moderate noise, one reading."""


def check_targets(results: Mapping[str, Any], test: str) -> list[dict[str, Any]]:
    """Each target, for each estimator and sensor of test set ``test``, one-reading mode:
    the value and met / not met (None when it could not be computed)."""
    rows = []
    entry = results['tests'].get(test, {})
    for est in REPORTED:
        for sensor, res in entry.get(est, {}).items():
            for t in TARGETS:
                v = res['modes']['one_reading'][t.estimate].get(t.statistic)
                met = None if v is None else (v >= t.limit if t.op == '>=' else v <= t.limit)
                rows.append(
                    {
                        'target': t.label,
                        'estimate': t.estimate,
                        'statistic': t.statistic,
                        'limit': t.limit,
                        'estimator': est,
                        'sensor': sensor,
                        'test': test,
                        'value': v,
                        'met': met,
                    }
                )
    return rows


LITERATURE = (
    {
        'study': 'Kim et al., IEEE TBME 2015',
        'data': 'real people',
        'sensor': 'BCG (weighing scale), PTT',
        'feature': 'PTT vs BP',
        'r': '0.62-0.70',
        'mae_mmhg': None,
    },
    {
        'study': 'Shin et al., Sci Rep 2019',
        'data': 'real people',
        'sensor': 'wrist BCG, PTT',
        'feature': 'DBP',
        'r': '0.79',
        'mae_mmhg': 5.1,
    },
    {
        'study': 'Shin et al., Sci Rep 2019',
        'data': 'real people',
        'sensor': 'wrist BCG, PTT',
        'feature': 'SBP',
        'r': '0.81',
        'mae_mmhg': 7.6,
    },
    {
        'study': 'Carlson et al., Sensors 2021',
        'data': 'real people',
        'sensor': 'bed BCG',
        'feature': 'SBP',
        'r': '0.54',
        'mae_mmhg': None,
    },
)
"""What studies on real people report (to set beside ours, which is simulated)."""


# --- cohorts: quick ones, and real-BP-driven beats ----------------------------------------


def quick_spec(noise: SensorNoise = MODERATE) -> DatasetSpec:
    """A small-cohort spec: 3 segments of 20 s at 250 Hz (the population of
    :data:`~bcg_nodes.core.bp_dataset.BP_POPULATION`)."""
    return DatasetSpec(noise=noise, segment_s=20.0, interventions=Interventions(n_segments=3))


def quick_cohorts(
    *,
    n_train: int = 8,
    n_test: int = 3,
    rng: RngLike = 17,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[BpDataset, dict[str, BpDataset]]:
    """(train, {'moderate': test, 'noisy': test}): small cohorts simulated on the fly, the
    test subjects other draws than the training ones (other seeds)."""
    gen = generator(rng)
    seeds = gen.integers(0, 2**31, size=3).tolist()
    train = simulate_dataset(
        quick_spec(), n_train, rng=seeds[0], workers=workers, progress=progress
    )
    tests = {
        'moderate': simulate_dataset(quick_spec(MODERATE), n_test, rng=seeds[1], workers=workers),
        'noisy': simulate_dataset(quick_spec(NOISY), n_test, rng=seeds[2], workers=workers),
    }
    return train, tests


def quick_library() -> BeatLibrary:
    """A small beat library for ``--quick`` (60 nodes, those the trees reach)."""
    return BeatLibrary.build(
        pwv=(4.5, 7.0, 9.5, 12.0, 15.0),
        pp=tuple(mmhg_to_pa(v) for v in (30.0, 40.0, 50.0, 60.0)),
        heart_rate_bpm=(50.0, 75.0, 100.0),
    )


def identifiability_library() -> BeatLibrary:
    """The beat library of :func:`identifiability_table` at its truths
    (:data:`IDENTIFIABILITY_TRUTHS`, HR 70 bpm): PWV 5-11 m/s x 5, PP 30-50 mmHg x 5 (nodes
    a tree cannot reach are left out), one HR (25 nodes)."""
    return BeatLibrary.build(
        pwv=(5.0, 6.5, 8.0, 9.5, 11.0),
        pp=tuple(mmhg_to_pa(v) for v in (30.0, 35.0, 40.0, 45.0, 50.0)),
        heart_rate_bpm=(70.0,),
    )


def full_library() -> BeatLibrary:
    """The evaluation's beat library: PWV 4.5-15 m/s, PP 30-80 mmHg every 5 mmHg (nodes a
    tree cannot reach are left out: a soft tree cannot reach a high PP, a stiff one a low PP;
    a PP beyond the axis is flagged, not extrapolated), HR 50-110 bpm (440 nodes, minutes)."""
    return BeatLibrary.build(
        pwv=(4.5, 6.0, 7.5, 9.0, 10.5, 12.0, 13.5, 15.0),
        pp=tuple(mmhg_to_pa(v) for v in np.arange(30.0, 80.1, 5.0)),
        heart_rate_bpm=(50.0, 65.0, 80.0, 95.0, 110.0),
    )


def mimic_beats(
    fs: float,
    by_pwv: Mapping[float, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    *,
    persons: int = 6,
    snr_db: float = MODERATE.snr_db or 15.0,
    segments: int = 3,
    fs_model: float = 250.0,
    body_spread: float = 0.2,
    rng: RngLike = 0,
) -> Beats:
    """Real-BP-driven beats: one recorded arterial pressure made aortic (P0, P1, P2, Pa, at
    ``fs`` Hz) by trees of several aortic PWVs (``by_pwv``: PWV m/s -> (P0, P1, P2, flagged),
    ``flagged`` a bool mask (n,) of samples not to trust), through the model
    (:func:`~bcg_nodes.core.pipeline.run_model`, at ``fs_model`` Hz: resampled by an integer
    factor when ``fs`` is lower) at ``persons`` bodies drawn ±``body_spread``
    (:func:`~bcg_nodes.core.bp_inversion.draw_bodies`), person i at the i-th PWV (cycled);
    the scale and wrist BCG with white noise at ``snr_db`` dB; the beats analysed as the
    graph does (:func:`~bcg_nodes.core.analysis.analyse`). Each person's record is cut into
    ``segments`` equal segments (for the readings). Truth per beat: the tree's PWV and root ->
    outlet transit time; P0's range / min / max / mean over the beat (PP, DBP, SBP, MBP);
    PPA the range of P2 over the beat delayed by the transit time over P0's. A beat touching
    a flagged sample is invalid.
    """
    from scipy.signal import resample_poly

    gen = generator(rng)
    pwvs = sorted(by_pwv)
    if not pwvs or persons < 1:
        raise ParameterError('mimic_beats needs >= 1 PWV and >= 1 person')
    up = max(1, int(round(fs_model / fs)))
    rate = fs * up
    bodies = draw_bodies(persons, spread=body_spread, rng=gen)
    parts: list[dict[str, Any]] = []
    prints = {}
    for i, body in enumerate(bodies):
        pwv = pwvs[i % len(pwvs)]
        p0, p1, p2, flagged = by_pwv[pwv]
        if up > 1:
            p0, p1, p2 = (resample_poly(np.asarray(p, float), up, 1) for p in (p0, p1, p2))
            flagged = np.repeat(np.asarray(flagged, dtype=bool), up)
        n = p0.size
        sim = run_model(p0, p1, p2, rate, ModelParams(body=body))
        noisy = {}
        for name in ('scale_displacement', 'wrist_acceleration'):
            clean = getattr(sim, name)
            sd = float(np.std(clean)) / 10 ** (snr_db / 20)
            noisy[name] = clean + sd * gen.standard_normal(n)
        beats, _ = analyse(
            rate, p0, noisy['scale_displacement'], noisy['wrist_acceleration'], sim.force
        )
        d_out = ArterialTree(ArterialParams(aortic_pwv=pwv)).aortic_delays[1]
        shift = int(round(d_out * rate))
        for b in beats:
            a = int(b.onset_sample_index)
            e = a + int(round(b.duration * rate))
            ok = b.valid and b.duration > 0 and 0 <= a < e and e + shift <= n
            why = '' if ok else (b.invalid_reason or 'the beat runs past the record')
            if ok and flagged[a : e + shift].any():
                ok, why = False, 'in a flagged span of the pressure record'
            seg = p0[a:e] if e > a else np.full(1, math.nan)
            ptp = float(np.ptp(seg))
            parts.append(
                {
                    'features': beat_features(b),
                    'subject': i,
                    'segment': min(int(segments * max(a, 0) / n), segments - 1),
                    'valid': ok,
                    'reason': why,
                    'truth': {
                        'pwv': pwv,
                        'ptt': d_out,
                        'pp': ptp,
                        'ppa': float(np.ptp(p2[a + shift : e + shift])) / ptp
                        if ok and ptp > 0
                        else math.nan,
                        'dbp': float(np.min(seg)),
                        'mbp': float(np.mean(seg)),
                        'sbp': float(np.max(seg)),
                    },
                }
            )
        prints[i] = _fingerprint({'body': body.as_dict(), 'pwv': pwv, 'record': 'real BP'})
    if not parts:
        raise InputError('the pressure record gave no beats')
    return Beats(
        np.array([r['features'] for r in parts]).reshape(-1, len(FEATURES)),
        FEATURES,
        {k: np.array([r['truth'][k] for r in parts]) for k in EVALUATED},
        np.array([r['subject'] for r in parts], dtype=np.int64),
        np.array([r['segment'] for r in parts], dtype=np.int64),
        np.array([r['valid'] for r in parts], dtype=bool),
        np.array([r['reason'] for r in parts], dtype=str),
        prints,
    )


# --- the report's text --------------------------------------------------------------------

DISPLAY = {
    'pwv': ('PWV', 'm/s', 1.0, 2),
    'ptt': ('PTT', 'ms', 1e3, 1),
    'pp': ('PP', 'mmHg', None, 1),
    'ppa': ('PPA', '', 1.0, 3),
    'dbp': ('DBP', 'mmHg', None, 1),
    'mbp': ('MBP', 'mmHg', None, 1),
    'sbp': ('SBP', 'mmHg', None, 1),
}
"""Per estimate: label, display unit, factor from SI (None: Pa -> mmHg), decimals."""


def _shown(name: str, v: float | None) -> str:
    if v is None:
        return '-'
    _, _, factor, digits = DISPLAY[name]
    x = pa_to_mmhg(v) if factor is None else v * factor
    return f'{x:.{digits}f}'


def _r(v: float | None) -> str:
    return '-' if v is None else f'{v:.2f}'


def _agreement_line(name: str, a: Mapping[str, Any]) -> str:
    label, unit, _, _ = DISPLAY[name]
    head = f'    {label:<4} {("(" + unit + ")") if unit else "":<7}'
    if 'r' not in a:
        return f'{head} n {a["n"]:>5}  {a.get("reason", "")}'
    ci = f'[{_r(a["r_ci_low"])}, {_r(a["r_ci_high"])}]'
    bias = f'{_shown(name, a["bias"])} ± {_shown(name, a["sd"])}'
    return (
        f'{head} n {a["n"]:>5} ({a["n_subjects"]:>3} subj)  r {_r(a["r"]):>5} {ci:<14} '
        f'MAE {_shown(name, a["mae"]):>6}  bias ± SD {bias:<16} trend r {_r(a["trend_r"])}'
    )


def render(report: Mapping[str, Any]) -> str:
    """The evaluation report as text tables (display units: m/s, ms, mmHg)."""
    lines = [
        'BP-feature estimation from the limb BCG: evaluation on held-out SIMULATED subjects',
        "(the model's own BCG with sensor noise; not people). Statistics per estimate: r "
        '[95 % CI], MAE, bias ± SD (repeated-measures SD), within-subject trend r.',
    ]
    for key, value in report.get('setup', {}).items():
        if isinstance(value, Mapping):
            value = ', '.join(f'{k} {v}' for k, v in value.items() if not isinstance(v, Mapping))
        lines.append(f'  {key}: {value}')
    sections = [('simulated cohorts', report['evaluation'])]
    if report.get('mimic'):
        sections.append(('real-BP-driven beats (MIMIC record through the model)', report['mimic']))
    for title, res in sections:
        for note in (res.get('record'), res.get('note')):
            if note:
                lines += ['', f'{title}: {note}']
        for name, entry in res['tests'].items():
            lines.append('')
            lines.append(
                f'== {title}: {name} ({entry["subjects"]} held-out subjects, '
                f'{entry["beats"]} beats, {entry["valid_beats"]} valid)'
            )
            for est in REPORTED:
                for sensor, r in entry.get(est, {}).items():
                    c = r['counts']
                    unit = 'beats' if est == 'ridge' else 'ensembles'
                    lines.append(
                        f'-- {est} / {sensor}: {c["rows"]} {unit}, {c["valid"]} valid, '
                        f'{c["scored_rows"]} scored (readings excluded), {c["subjects"]} subjects'
                    )
                    for why, k in c['invalid_reasons'].items():
                        lines.append(f'     invalid {k:>5}: {why}')
                    for mode in MODES:
                        lines.append(f'  {mode}')
                        for k in EVALUATED:
                            lines.append(_agreement_line(k, r['modes'][mode][k]))
        for name, speeds in res.get('model_speed', {}).items():
            for sensor, s in speeds.items():
                lines.append(
                    f'model speed ({name}, {sensor}): {s["ensembles"]} ensembles of '
                    f'{s["subjects"]} subjects in {s["seconds"]:.1f} s = '
                    f'{s["ensembles_per_s"]:.2f} ensembles/s ({s["beats_per_s"]:.1f} beats/s, '
                    f'{s["body_draws"]} body draws each)'
                )
    ident = report.get('identifiability')
    if ident:
        lines += [
            '',
            '== identifiability (model inversion, noise-free waves of drawn bodies, '
            f'{ident["body_draws"]} bodies ±20 %, HR {ident["heart_rate_bpm"]:g} bpm)',
        ]
        lines.append(
            f'  {"sensor":<6} {"feature":<8} {"noise SD":>9} {"body-unknown SD":>16} '
            f'{"MAE":>7} {"calibrated SD":>14} {"MAE":>7}  verdict'
        )
        for sensor, feats in ident['numbers'].items():
            for k, v in feats.items():
                f, unit = (1.0, 'm/s') if k == 'pwv' else (100.0, '%')
                vals = [
                    v[x] * f
                    for x in (
                        'noise_sd',
                        'population_sd',
                        'population_mae',
                        'calibrated_sd',
                        'calibrated_mae',
                    )
                ]
                lines.append(
                    f'  {sensor:<6} {k + " (" + unit + ")":<8} {vals[0]:>9.2f} {vals[1]:>16.2f} '
                    f'{vals[2]:>7.2f} {vals[3]:>14.2f} {vals[4]:>7.2f}  '
                    f'{ident["verdict"][sensor][k]}'
                )
        lines.append(
            '  DBP, MBP, SBP levels: only from a cuff reading (a constant pressure '
            'cancels in eq. 1)'
        )
    if report.get('targets'):
        lines += ['', f'== targets (one reading, {report.get("target_test")}, body unknown)']
        for t in report['targets']:
            v = t['value']
            shown = (
                '-'
                if v is None
                else (_shown(t['estimate'], v) if t['statistic'] == 'mae' else f'{v:.3f}')
            )
            state = 'n/a' if t['met'] is None else ('met' if t['met'] else 'NOT met')
            lines.append(
                f'  {t["target"]:<34} {t["estimator"]:<6} {t["sensor"]:<6} {shown:>7}  {state}'
            )
    lines += ['', '== beside the literature (real people) -- ours above is simulated']
    for row in report.get('literature', LITERATURE):
        mae = '' if row['mae_mmhg'] is None else f', MAE {row["mae_mmhg"]} mmHg'
        lines.append(
            f'  {row["study"]:<30} {row["data"]:<12} {row["sensor"]:<26} '
            f'{row["feature"]}: r {row["r"]}{mae}'
        )
    return '\n'.join(lines) + '\n'
