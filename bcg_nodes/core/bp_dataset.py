"""Training and evaluation data for BP estimation, simulated by the model itself, at scale.

A `DatasetSpec` says what a simulated population looks like: the haemodynamics of its
subjects (a `bcg_nodes.core.cohort.CohortSpec`: heart rate, aortic SBP / DBP, aortic PWV,
abdominal gradient, body size, lower-body impedance, ejection timing, stroke volume; by
default `BP_POPULATION`, from young to old), a log-normal scatter of all 17 body parameters
(`bcg_nodes.core.body.BodyParams`, Student-t tails), the sensors' noise
(`bcg_nodes.core.measured_like.SensorNoise`: a preset such as ``MODERATE`` or an SNR), the
beat-to-beat `Variability`, the sample rate and the length of a recording, and the
within-person `Interventions`: each subject is recorded in several steady segments whose
aortic PWV, pulse pressure and diastolic pressure differ (a drug, a posture, exercise
recovery), concatenated per person as labelled beats.

`draw_subject` draws one subject (`SubjectDraw`): its body, its baseline haemodynamics
(`cohort.generate_cohort` of one subject, fitted by `subject.fit_subject`) and, per segment,
the fitted `Subject` at the segment's PWV / SBP / DBP. Only the aortic PWV, the targets and
what the fit sets for them (peripheral resistance, bed compliance, if need be the stroke
volume) change between a person's segments; body, heart rate, size, gradient, lower-body
impedance and ejection shape stay.

`simulate_dataset` simulates the subjects in a process pool. Each segment is a
measured-like recording (`measured_like.make_measured_like`: ejection -> P0, P1, P2 -> force
-> limb BCG, plus the sensor noise); its beats are analysed as the graph does
(`analysis.analyse` on P0 and the noisy scale / wrist BCG and the force) and each beat
becomes one row of features (`FEATURES`) and its truth (`TARGETS`). Every subject has its own
`numpy.random.SeedSequence` child, so a dataset depends on the seed only, never on the
worker count or the order the workers finish. `BpDataset` holds the rows, `split` s them by
subject (held-out subjects are never seen in training) and `save` / `load` s them as one
``.npz`` with its JSON metadata. `benchmark_dataset` measures the speed.

Truth of a beat: its detected onset is matched to the exact ejection onset (within 50 ms);
aortic SBP / DBP / MBP / PP are the max / min / mean / range of P0 over the exact beat, PPA
the range of P2 over the same beat delayed by the outlet transit time over that of P0, the
heart rate 60 over the exact beat's length; PWV and the transit times root -> arch and root ->
iliac bifurcation are the segment's tree's (`ArterialTree.aortic_pwv`, `aortic_delays`).

Conventions: SI (Pa, m/s, s, m, m/s^2, N), heart rates in bpm (as `cohort`); feature and
target names end in their unit. Arrays per beat have shape (n_beats,), the feature matrix
(n_beats, n_features); NaN marks a wave not found or a truth not available.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.arteries import OUTFLOW_PRESSURE, ArterialParams, ArterialTree
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.checks import RngLike, generator, in_range
from bcg_nodes.core.cohort import CohortSpec, Spread, generate_cohort
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import (
    CHANNELS,
    MODERATE,
    MeasuredLike,
    SensorNoise,
    make_measured_like,
)
from bcg_nodes.core.propagation import EjectionFlow
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import FittedSubject, Subject, fit_subject
from bcg_nodes.core.units import mmhg_to_pa
from bcg_nodes.core.waves import SIGNALS

__all__ = [
    'BP_POPULATION',
    'FEATURES',
    'RUN_KEY',
    'TARGETS',
    'BpDataset',
    'DatasetSpec',
    'Interventions',
    'SubjectDraw',
    'benchmark_dataset',
    'beat_features',
    'draw_subject',
    'simulate_dataset',
]

_FORMAT = 'limb-bcg bp dataset 1'
RUN_KEY = 'run'
"""The key of a dataset spec's entry that says how it was made (subjects, noise, seed: set by
the command that simulated it), beside `DatasetSpec.describe`'s ``cohort`` (the population)."""
_MATCH_S = 0.05  # s: a detected onset this near an exact one is that beat
_REDRAWS = 20  # draws of a segment's levels before the subject is given up

_UNIT_SUFFIX = {'m': 'm', 'm/s^2': 'm_s2', 'N': 'N'}


def _feature_names() -> tuple[str, ...]:
    names: list[str] = ['rr_s', 'heart_rate_bpm']
    for sig, spec in SIGNALS.items():
        unit = _UNIT_SUFFIX[spec.unit]
        labels = [w.label for w in spec.waves]
        for lab in labels:
            names += [f'{sig}_{lab}_time_s', f'{sig}_{lab}_amplitude_{unit}']
        for a, b in zip(labels, labels[1:]):
            names += [f'{sig}_{a}{b}_interval_s', f'{sig}_{a}{b}_amplitude_{unit}']
    return tuple(names)


FEATURES: tuple[str, ...] = _feature_names()
"""Feature columns: ``rr_s`` (detected onset to next onset), ``heart_rate_bpm`` (60 / rr),
then per signal (scale displacement m, wrist acceleration m/s^2, force N) and wave (scale
I, J, K; wrist J, K, L; force I, J, K) its time after the onset (s) and value, and per pair of
consecutive waves its interval (s) and amplitude difference (later minus earlier)."""

TARGETS: tuple[str, ...] = (
    'aortic_pwv_m_s',
    'ptt_arch_s',
    'ptt_outlet_s',
    'sbp_pa',
    'dbp_pa',
    'mbp_pa',
    'pp_pa',
    'ppa',
    'heart_rate_bpm',
)
"""Per-beat truth: aortic PWV root -> iliac bifurcation (m/s), wave-front transit times root ->
arch and root -> iliac bifurcation (s), aortic-root SBP, DBP, MBP, PP (Pa), pulse-pressure
amplification PP(P2) / PP(P0), heart rate (bpm)."""


def _mmhg(mean: float, sd: float, low: float, high: float) -> Spread:
    return Spread(mmhg_to_pa(mean), mmhg_to_pa(sd), mmhg_to_pa(low), mmhg_to_pa(high))


BP_POPULATION = CohortSpec(
    name='adults 20-80 y, normotensive to hypertensive (BP-estimation training population)',
    heart_rate_bpm=Spread(70.0, 11.0, 45.0, 110.0),
    sbp=_mmhg(118.0, 18.0, 90.0, 180.0),
    dbp=_mmhg(70.0, 9.0, 50.0, 100.0),
    aortic_pwv=Spread(8.5, 2.5, 4.5, 15.0),
    abdominal_gradient=Spread(1.08, 0.12, 0.8, 1.4),
    length_scale=Spread(1.0, 0.07, 0.85, 1.2),
    distal_reflection=Spread(1.0, 0.35, 0.4, 2.5),
    peak_flow_time=Spread(0.082, 0.012, 0.06, 0.12),
    stroke_volume=Spread(70e-6, 12e-6, 45e-6, 100e-6),
)
"""A wide population spanning `cohort.YOUNG_HEALTHY` and `cohort.OLDER_CARDIAC_SURGERY`:
aortic PWV 8.5 +- 2.5 m/s (4.5-15: about 5 m/s at 20 y to 12-15 m/s in the hypertensive old,
Reference Values for Arterial Stiffness' Collaboration 2010), central BP 118 +- 18 /
70 +- 9 mmHg (SBP 90-180, DBP 50-100), HR 70 +- 11 bpm, the age-like changes (abdominal /
thoracic PWV 0.8-1.4, lower-body impedance x0.4-2.5, peak flow 60-120 ms) and body size
0.85-1.2 as wide as both."""


@dataclass(frozen=True)
class Interventions:
    """Within-person changes: a recording is ``n_segments`` steady segments of one person.

    Segment 0 is the subject's baseline; each later one multiplies the baseline's aortic PWV,
    pulse pressure (SBP - DBP) and DBP by ratios drawn from these spreads (redrawn while the
    levels are not physiological or the tree cannot reach them).

    Parameters
    ----------
    n_segments : int
        Segments per subject, 1-20 (1: no intervention).
    pwv_ratio, pp_ratio, dbp_ratio : Spread
        Ratios over the baseline (dimensionless; truncated normal).
    """

    n_segments: int = 3
    pwv_ratio: Spread = Spread(1.0, 0.15, 0.7, 1.4)
    pp_ratio: Spread = Spread(1.0, 0.2, 0.6, 1.6)
    dbp_ratio: Spread = Spread(1.0, 0.06, 0.85, 1.15)

    def __post_init__(self) -> None:
        if (
            isinstance(self.n_segments, bool)
            or not isinstance(self.n_segments, int)
            or not 1 <= self.n_segments <= 20
        ):
            raise ParameterError(
                f'Interventions.n_segments = {self.n_segments!r} must be an integer in 1-20'
            )
        for name in ('pwv_ratio', 'pp_ratio', 'dbp_ratio'):
            s = getattr(self, name)
            if not isinstance(s, Spread) or s.low <= 0:
                raise ParameterError(f'Interventions.{name} must be a Spread of ratios > 0')


NoiseLike = SensorNoise | Mapping[str, SensorNoise] | float


@dataclass(frozen=True)
class DatasetSpec:
    """What a simulated BP dataset is made of (SI units).

    Parameters
    ----------
    cohort : CohortSpec
        Population spread of the haemodynamics (default `BP_POPULATION`).
    body : BodyParams
        Median body (default: the paper's Table 1).
    body_sd : float
        Log-normal SD of each of the 17 body parameters, 0-1 (0.2: +-20 %): each is the median
        times ``exp(body_sd * z)``.
    body_tail_df : float or None
        Degrees of freedom (> 2) of z's Student-t, scaled to unit variance, for tails wider
        than normal; None: normal.
    body_max_z : float
        z is clipped to +-this, 1-10.
    noise : SensorNoise, mapping 'scale' / 'wrist' -> SensorNoise, or float
        What the sensors add (`measured_like` presets: ``CLEAN``, ``MODERATE``, ``NOISY``,
        ``NOISELESS``), or a white-noise SNR in dB (nothing else added).
    variability : Variability
        Beat-to-beat variability within a segment (default `Variability.typical`).
    fs : float
        Sample rate, Hz, 100-10 000.
    segment_s : float
        Length of one steady segment, s, 5-3600 (a subject's recording is
        ``interventions.n_segments`` of them).
    interventions : Interventions
    """

    cohort: CohortSpec = BP_POPULATION
    body: BodyParams = field(default_factory=BodyParams)
    body_sd: float = 0.2
    body_tail_df: float | None = 5.0
    body_max_z: float = 4.0
    noise: NoiseLike = MODERATE
    variability: Variability = field(default_factory=Variability.typical)
    fs: float = 250.0
    segment_s: float = 30.0
    interventions: Interventions = field(default_factory=Interventions)

    def __post_init__(self) -> None:
        for name, kind in (
            ('cohort', CohortSpec),
            ('body', BodyParams),
            ('variability', Variability),
            ('interventions', Interventions),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(f'DatasetSpec.{name} must be a {kind.__name__}')
        in_range('DatasetSpec.body_sd', self.body_sd, 0.0, 1.0)
        if self.body_tail_df is not None:
            in_range('DatasetSpec.body_tail_df', self.body_tail_df, 2.0 + 1e-9, 1e6)
        in_range('DatasetSpec.body_max_z', self.body_max_z, 1.0, 10.0)
        in_range('DatasetSpec.fs', self.fs, 100.0, 10_000.0, 'Hz')
        in_range('DatasetSpec.segment_s', self.segment_s, 5.0, 3600.0, 's')
        object.__setattr__(self, 'noise', _noise(self.noise))

    def channel_noise(self) -> dict[str, SensorNoise]:
        """The `SensorNoise` of each channel."""
        if isinstance(self.noise, SensorNoise):
            return dict.fromkeys(CHANNELS, self.noise)
        return dict(self.noise)

    def describe(self) -> dict[str, Any]:
        """The spec, JSON-able (SI units), as `json.loads` gives it back (lists, not tuples)."""
        return json.loads(
            json.dumps(
                {
                    'cohort': dataclasses.asdict(self.cohort),
                    'body': self.body.as_dict(),
                    'body_sd': self.body_sd,
                    'body_tail_df': self.body_tail_df,
                    'body_max_z': self.body_max_z,
                    'noise': {ch: dataclasses.asdict(n) for ch, n in self.channel_noise().items()},
                    'variability': dataclasses.asdict(self.variability),
                    'fs_hz': self.fs,
                    'segment_s': self.segment_s,
                    'interventions': dataclasses.asdict(self.interventions),
                }
            )
        )


def _noise(noise: NoiseLike) -> SensorNoise | Mapping[str, SensorNoise]:
    if isinstance(noise, SensorNoise):
        return noise
    if isinstance(noise, (int, float)) and not isinstance(noise, bool):
        return SensorNoise(snr_db=float(noise))
    if isinstance(noise, Mapping) and set(noise) == set(CHANNELS):
        out = {ch: noise[ch] for ch in CHANNELS}
        if all(isinstance(n, SensorNoise) for n in out.values()):
            if out['scale'].shared() != out['wrist'].shared():
                raise ParameterError(
                    'DatasetSpec.noise: the channels must agree on what is the subject '
                    '(SensorNoise.shared(): amplitude variability, movement, respiration rate)'
                )
            return out
    raise ParameterError(
        f'DatasetSpec.noise must be a SensorNoise, a mapping {list(CHANNELS)} -> SensorNoise '
        f'or an SNR in dB, got {noise!r}'
    )


# --- subject draws ---------------------------------------------------------------------


@dataclass(frozen=True)
class SubjectDraw:
    """One drawn subject: its body and its fitted haemodynamics per segment.

    Attributes
    ----------
    subject_id : int
        Index in the dataset (0-based).
    body : BodyParams
    segments : tuple of Subject
        The fitted subject of each segment (``segments[0]``: the baseline); they differ only
        in SBP, DBP, ``arteries.aortic_pwv`` and what `fit_subject` set for them.

    Raises
    ------
    ParameterError
        If there is no segment or the segments are not one person (heart rate, ejection
        shape, size, gradient, lower-body impedance or wall differ).
    """

    subject_id: int
    body: BodyParams
    segments: tuple[Subject, ...]

    def __post_init__(self) -> None:
        if not self.segments or not all(isinstance(s, Subject) for s in self.segments):
            raise ParameterError('SubjectDraw.segments must be one or more Subject')
        if not isinstance(self.body, BodyParams):
            raise ParameterError('SubjectDraw.body must be a BodyParams')
        keys = {_person(s) for s in self.segments}
        if len(keys) != 1:
            raise ParameterError(
                f'SubjectDraw {self.subject_id}: the segments are not one person '
                '(only SBP, DBP, PWV, resistance, compliance and stroke volume may change)'
            )

    def as_dict(self) -> dict[str, Any]:
        """JSON-able (SI units; heart rate bpm)."""
        return {
            'subject_id': self.subject_id,
            'body': self.body.as_dict(),
            'segments': [dataclasses.asdict(s) for s in self.segments],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SubjectDraw:
        """Inverse of `as_dict`."""
        try:
            segments = tuple(
                Subject(
                    heart_rate_bpm=s['heart_rate_bpm'],
                    sbp=s['sbp'],
                    dbp=s['dbp'],
                    flow=EjectionFlow(**s['flow']),
                    arteries=ArterialParams(**s['arteries']),
                )
                for s in d['segments']
            )
            return cls(int(d['subject_id']), BodyParams.from_mapping(d['body']), segments)
        except (KeyError, TypeError) as exc:
            raise InputError(f'not a subject draw: {exc}') from None


def _person(s: Subject) -> tuple:
    a, f = s.arteries, s.flow
    return (
        s.heart_rate_bpm,
        tuple((k, v) for k, v in dataclasses.asdict(f).items() if k != 'stroke_volume'),
        a.abdominal_gradient,
        a.length_scale,
        a.distal_reflection,
        a.wall_tau,
    )


def _draw_body(spec: DatasetSpec, gen: np.random.Generator) -> BodyParams:
    names = BodyParams.names()
    if spec.body_tail_df is None:
        z = gen.standard_normal(len(names))
    else:
        df = spec.body_tail_df
        z = gen.standard_t(df, len(names)) * math.sqrt((df - 2.0) / df)
    z = np.clip(z, -spec.body_max_z, spec.body_max_z)
    base = spec.body.as_dict()
    return spec.body.replace(
        **{k: base[k] * math.exp(spec.body_sd * float(zk)) for k, zk in zip(names, z)}
    )


def _segment(base: FittedSubject, spec: DatasetSpec, gen: np.random.Generator) -> FittedSubject:
    """A later segment of the person: its levels drawn, the tree fitted to them."""
    iv, subj = spec.interventions, base.subject
    pwv0 = float(subj.arteries.aortic_pwv or ArterialTree(subj.arteries).aortic_pwv)
    error: Exception | None = None
    for _ in range(_REDRAWS):
        pwv = pwv0 * float(iv.pwv_ratio.sample(gen, 1)[0])
        pp = (subj.sbp - subj.dbp) * float(iv.pp_ratio.sample(gen, 1)[0])
        dbp = subj.dbp * float(iv.dbp_ratio.sample(gen, 1)[0])
        if not 3.0 <= pwv <= 25.0 or pp < spec.cohort.min_pulse_pressure:
            continue
        if dbp <= OUTFLOW_PRESSURE + mmhg_to_pa(10.0):
            continue
        try:
            seg = dataclasses.replace(
                subj, sbp=dbp + pp, dbp=dbp, arteries=subj.arteries.replace(aortic_pwv=pwv)
            )
            return fit_subject(seg)
        except ValueError as exc:  # levels out of range, or the tree cannot reach them
            error = exc
    raise ParameterError(
        f'cannot draw an intervention segment the tree reaches in {_REDRAWS} draws: {error}'
    )


def draw_subject(
    spec: DatasetSpec, subject_id: int, seed: np.random.SeedSequence
) -> tuple[SubjectDraw, tuple[FittedSubject, ...]]:
    """Draw one subject from its seed: body, baseline (`generate_cohort` of one), segments.

    Returns the draw and the fitted segments (`FittedSubject`, to simulate).
    """
    gen = np.random.default_rng(seed)
    body = _draw_body(spec, gen)
    base = generate_cohort(1, spec.cohort, rng=gen)[0]
    fitted = (base,) + tuple(
        _segment(base, spec, gen) for _ in range(spec.interventions.n_segments - 1)
    )
    return SubjectDraw(subject_id, body, tuple(f.subject for f in fitted)), fitted


# --- features and truth ----------------------------------------------------------------


def beat_features(beat: BeatRecord) -> np.ndarray:
    """The `FEATURES` of one beat, shape (n_features,), SI; NaN where a wave is missing."""
    rr = float(beat.duration)
    out = [rr, 60.0 / rr if rr > 0 else math.nan]
    for sig in SIGNALS:
        result = getattr(beat, sig)
        for w in result.waves:
            out += [w.time_after_onset, w.amplitude] if w.found else [math.nan, math.nan]
        for p in result.pairs:
            out += [p.interval, p.amplitude] if p.valid else [math.nan, math.nan]
    if len(out) != len(FEATURES):
        raise ValueError(f'beat {beat.beat_index}: {len(out)} features, expected {len(FEATURES)}')
    return np.asarray(out, dtype=float)


@dataclass(frozen=True)
class _Rows:
    """The beats of one subject (arrays per beat)."""

    features: np.ndarray
    targets: dict[str, np.ndarray]
    segment_id: np.ndarray
    onset_s: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    draw: SubjectDraw


def _recording(
    fitted: FittedSubject, body: BodyParams, spec: DatasetSpec, seed: np.random.SeedSequence
) -> MeasuredLike:
    """The segment's measured-like recording from its seed. A draw of the beat-to-beat
    variability that takes one beat's pulse pressure below the schedule's floor (10 mmHg: a
    segment near the cohort's 20 mmHg minimum, SBP / DBP sd 3 / 2 mmHg; about one subject in
    150) is redrawn from the seed's next child, up to `_REDRAWS` times, so one such beat does
    not end a whole dataset; a seed that draws none keeps its recording, as before."""
    error: ParameterError | None = None
    for _ in range(_REDRAWS):
        try:
            return make_measured_like(
                spec.segment_s,
                spec.fs,
                subject=fitted,
                body=body,
                noise=spec.noise,
                variability=spec.variability,
                rng=np.random.default_rng(seed),
            )
        except ParameterError as exc:
            error = exc
            (seed,) = seed.spawn(1)
    raise ParameterError(f'no recording of a segment in {_REDRAWS} draws: {error}')


def _segment_rows(
    fitted: FittedSubject, body: BodyParams, spec: DatasetSpec, seed: np.random.SeedSequence
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    fs = spec.fs
    rec = _recording(fitted, body, spec, seed)
    beats, _ = analyse(fs, rec.p0, rec.scale_displacement, rec.wrist_acceleration, rec.force)
    tree = ArterialTree(fitted.subject.arteries)
    d_arch, d_out = tree.aortic_delays
    exact = np.asarray(rec.onsets, dtype=float)  # fractional samples
    n = len(beats)
    feats = np.full((n, len(FEATURES)), np.nan)
    tg = {k: np.full(n, np.nan) for k in TARGETS}
    onset = np.full(n, np.nan)
    valid = np.zeros(n, dtype=bool)
    reason = np.full(n, '', dtype=object)
    for i, b in enumerate(beats):
        feats[i] = beat_features(b)
        onset[i] = b.onset_time
        tg['aortic_pwv_m_s'][i] = tree.aortic_pwv
        tg['ptt_arch_s'][i], tg['ptt_outlet_s'][i] = d_arch, d_out
        k = int(np.argmin(np.abs(exact - b.onset_time * fs))) if exact.size else -1
        if k < 0 or abs(exact[k] / fs - b.onset_time) > _MATCH_S or k + 1 >= exact.size:
            reason[i] = 'no true beat at the detected onset'
            continue
        a, e = int(math.ceil(exact[k])), int(math.ceil(exact[k + 1]))
        p0 = rec.p0[a:e]
        sh = d_out * fs
        a2, e2 = int(math.ceil(exact[k] + sh)), int(math.ceil(exact[k + 1] + sh))
        tg['sbp_pa'][i], tg['dbp_pa'][i] = p0.max(), p0.min()
        tg['mbp_pa'][i], tg['pp_pa'][i] = p0.mean(), np.ptp(p0)
        tg['heart_rate_bpm'][i] = 60.0 * fs / (exact[k + 1] - exact[k])
        if e2 <= rec.p2.size:
            tg['ppa'][i] = np.ptp(rec.p2[a2:e2]) / np.ptp(p0)
        if not b.valid:
            reason[i] = b.invalid_reason
        elif not all(np.isfinite(tg[t][i]) for t in TARGETS):
            reason[i] = 'truth incomplete: the outlet beat runs past the record'
        else:
            valid[i] = True
    return feats, tg, onset, valid, reason.astype(str)


def _simulate_subject(args: tuple[DatasetSpec, int, np.random.SeedSequence]) -> _Rows:
    """One subject's rows (the pool's task; module level so that it pickles)."""
    spec, sid, seed = args
    draw_seed, *seg_seeds = seed.spawn(1 + spec.interventions.n_segments)
    draw, fitted = draw_subject(spec, sid, draw_seed)
    parts = [_segment_rows(f, draw.body, spec, s) for f, s in zip(fitted, seg_seeds)]
    return _Rows(
        features=np.concatenate([p[0] for p in parts]).reshape(-1, len(FEATURES)),
        targets={k: np.concatenate([p[1][k] for p in parts]) for k in TARGETS},
        segment_id=np.concatenate(
            [np.full(len(p[2]), j, dtype=np.int64) for j, p in enumerate(parts)]
        ),
        onset_s=np.concatenate([p[2] for p in parts]),
        valid=np.concatenate([p[3] for p in parts]),
        reason=np.concatenate([p[4] for p in parts]).astype(str),
        draw=draw,
    )


# --- the dataset -----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BpDataset:
    """Labelled beats of simulated subjects.

    Attributes
    ----------
    features : ndarray, shape (n_beats, n_features)
        SI; NaN where a wave was not found.
    feature_names : tuple of str
        Column names (`FEATURES`).
    targets : dict of str -> ndarray, shape (n_beats,)
        The truth per beat (`TARGETS`).
    subject_id, segment_id : ndarray of int, shape (n_beats,)
        The beat's subject (index into `draws` by ``SubjectDraw.subject_id``) and segment.
    onset_s : ndarray, shape (n_beats,)
        The detected onset, s from the start of its segment.
    valid : ndarray of bool, shape (n_beats,)
        The analysis found the beat valid and its truth is complete.
    reason : ndarray of str, shape (n_beats,)
        Why a beat is not valid ('' when valid).
    draws : tuple of SubjectDraw
        The subjects, in subject-id order.
    spec : dict
        `DatasetSpec.describe` of what made it (JSON).
    """

    features: np.ndarray
    feature_names: tuple[str, ...]
    targets: dict[str, np.ndarray]
    subject_id: np.ndarray
    segment_id: np.ndarray
    onset_s: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    draws: tuple[SubjectDraw, ...]
    spec: dict[str, Any]

    def __post_init__(self) -> None:
        n = self.subject_id.shape[0]
        if self.features.shape != (n, len(self.feature_names)):
            raise InputError(
                f'features of shape {self.features.shape}, expected ({n}, '
                f'{len(self.feature_names)})'
            )
        for name, a in (
            ('segment_id', self.segment_id),
            ('onset_s', self.onset_s),
            ('valid', self.valid),
            ('reason', self.reason),
            *((f'targets[{k!r}]', v) for k, v in self.targets.items()),
        ):
            if a.shape != (n,):
                raise InputError(f'{name} has shape {a.shape}, expected ({n},)')

    @property
    def n_beats(self) -> int:
        return int(self.subject_id.shape[0])

    @property
    def subjects(self) -> np.ndarray:
        """The subject ids present, sorted."""
        return np.array(sorted(d.subject_id for d in self.draws), dtype=np.int64)

    def column(self, name: str) -> np.ndarray:
        """One feature column, shape (n_beats,)."""
        try:
            return self.features[:, self.feature_names.index(name)]
        except ValueError:
            raise ParameterError(
                f'no feature {name!r}; features: {", ".join(self.feature_names)}'
            ) from None

    def usable(self, columns: Sequence[str] | None = None) -> np.ndarray:
        """Valid beats whose features (these columns, default all) are all found."""
        idx = [self.feature_names.index(c) for c in (columns or self.feature_names)]
        return self.valid & np.all(np.isfinite(self.features[:, idx]), axis=1)

    def subset(self, subject_ids: Sequence[int] | np.ndarray) -> BpDataset:
        """The beats and draws of these subjects only."""
        keep_ids = {int(s) for s in subject_ids}
        m = np.isin(self.subject_id, list(keep_ids))
        return BpDataset(
            features=self.features[m],
            feature_names=self.feature_names,
            targets={k: v[m] for k, v in self.targets.items()},
            subject_id=self.subject_id[m],
            segment_id=self.segment_id[m],
            onset_s=self.onset_s[m],
            valid=self.valid[m],
            reason=self.reason[m],
            draws=tuple(d for d in self.draws if d.subject_id in keep_ids),
            spec=self.spec,
        )

    @classmethod
    def concat(cls, parts: Sequence[BpDataset]) -> BpDataset:
        """One dataset of several with the same features, targets and spec, and distinct
        subjects (e.g. parts of one seed made with `simulate_dataset`'s ``first_subject``).
        The specs' `RUN_KEY` entries (how each part was made) are kept as their list.

        Raises
        ------
        InputError
            No part, different columns or specs, or a subject id in two parts.
        """
        if not parts:
            raise InputError('concat needs at least one dataset')
        first = parts[0]

        def made(spec: Mapping[str, Any]) -> dict[str, Any]:  # the spec without its 'run'
            return {k: v for k, v in spec.items() if k != RUN_KEY}

        for k, p in enumerate(parts[1:], 1):
            if p.feature_names != first.feature_names or list(p.targets) != list(first.targets):
                raise InputError(f'dataset {k} has other feature or target columns')
            if made(p.spec) != made(first.spec):
                raise InputError(f'dataset {k} was simulated with another spec')
        ids = [d.subject_id for p in parts for d in p.draws]
        if len(set(ids)) != len(ids):
            raise InputError('the datasets share subject ids: simulate them with first_subject')
        order = np.argsort([p.draws[0].subject_id if p.draws else 0 for p in parts], kind='stable')
        parts = [parts[i] for i in order]
        return cls(
            features=np.concatenate([p.features for p in parts]),
            feature_names=first.feature_names,
            targets={k: np.concatenate([p.targets[k] for p in parts]) for k in first.targets},
            subject_id=np.concatenate([p.subject_id for p in parts]),
            segment_id=np.concatenate([p.segment_id for p in parts]),
            onset_s=np.concatenate([p.onset_s for p in parts]),
            valid=np.concatenate([p.valid for p in parts]),
            reason=np.concatenate([p.reason for p in parts]),
            draws=tuple(d for p in parts for d in p.draws),
            spec={
                **made(first.spec),
                **(
                    {RUN_KEY: {'parts': [p.spec[RUN_KEY] for p in parts]}}
                    if all(RUN_KEY in p.spec for p in parts)
                    else {}
                ),
            },
        )

    def split(self, test_fraction: float, rng: RngLike = None) -> tuple[BpDataset, BpDataset]:
        """(train, test) by subject: ``round(test_fraction * n_subjects)`` subjects (at least
        one, and one left to train on) drawn at random are held out with all their beats.

        Raises
        ------
        ParameterError
            If the fraction is not in (0, 1) or there are fewer than two subjects.
        """
        in_range('test_fraction', test_fraction, 1e-9, 1.0 - 1e-9)
        ids = self.subjects
        if ids.size < 2:
            raise ParameterError(f'need at least 2 subjects to split, have {ids.size}')
        n_test = min(max(int(round(test_fraction * ids.size)), 1), ids.size - 1)
        test = generator(rng).choice(ids, size=n_test, replace=False)
        train = np.setdiff1d(ids, test)
        return self.subset(train), self.subset(test)

    def metadata(self) -> dict[str, Any]:
        """What `save` stores besides the arrays (JSON-able)."""
        return {
            'format': _FORMAT,
            'spec': self.spec,
            'feature_names': list(self.feature_names),
            'targets': list(self.targets),
            'draws': [d.as_dict() for d in self.draws],
        }

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz`` (arrays + ``metadata`` JSON), atomically: a temporary sibling is
        written, then renamed over ``path``. Returns the path."""
        path = Path(path)
        tmp = path.with_name(f'.{path.name}.{os.getpid()}.{threading.get_ident()}.tmp')
        arrays = {
            'features': self.features,
            'subject_id': self.subject_id,
            'segment_id': self.segment_id,
            'onset_s': self.onset_s,
            'valid': self.valid,
            'reason': self.reason.astype(str),
            'metadata': np.array(json.dumps(self.metadata())),
            **{f'target__{k}': v for k, v in self.targets.items()},
        }
        try:
            with tmp.open('wb') as f:
                np.savez_compressed(f, **arrays)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path: str | Path) -> BpDataset:
        """Read what `save` wrote.

        Raises
        ------
        InputError
            If the file is missing or not such a dataset.
        """
        try:
            with np.load(Path(path), allow_pickle=False) as z:
                meta = json.loads(str(z['metadata']))
                if meta.get('format') != _FORMAT:
                    raise InputError(f'{path}: not a BP dataset ({meta.get("format")!r})')
                return cls(
                    features=z['features'],
                    feature_names=tuple(meta['feature_names']),
                    targets={k: z[f'target__{k}'] for k in meta['targets']},
                    subject_id=z['subject_id'],
                    segment_id=z['segment_id'],
                    onset_s=z['onset_s'],
                    valid=z['valid'],
                    reason=z['reason'],
                    draws=tuple(SubjectDraw.from_dict(d) for d in meta['draws']),
                    spec=meta['spec'],
                )
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f'{path}: cannot read a BP dataset ({exc})') from None


def _pool_context() -> multiprocessing.context.BaseContext:
    """fork when this process has no other thread (cheap, safe), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if 'fork' in methods and threading.active_count() == 1:
        return multiprocessing.get_context('fork')
    return multiprocessing.get_context('spawn')


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def simulate_dataset(
    spec: DatasetSpec,
    n_subjects: int,
    *,
    rng: RngLike,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    first_subject: int = 0,
) -> BpDataset:
    """Simulate ``n_subjects`` subjects of a `DatasetSpec` in a process pool.

    Parameters
    ----------
    spec : DatasetSpec
    n_subjects : int
        >= 1.
    rng : Generator, int or None
        The seed: the root `SeedSequence` comes from it, and subject i always gets its i-th
        child, so the dataset is the same for any ``workers``.
    workers : int or None
        Processes; None: all cores this process may use; 1: in this process (no pool).
    progress : callable(done, total), optional
        Called after each subject (in subject order).
    first_subject : int
        The id of the first subject (>= 0): subjects ``first_subject ..
        first_subject + n_subjects - 1`` of this seed, each the same as in one run of all
        of them, so a cohort grows in parts (`BpDataset.concat`).

    Returns
    -------
    BpDataset
        Beats in subject order, then segment, then time.

    Raises
    ------
    ParameterError
        For a bad count, or a subject whose segments the tree cannot reach.
    """
    if not isinstance(spec, DatasetSpec):
        raise ParameterError('spec must be a DatasetSpec')
    if isinstance(n_subjects, bool) or not isinstance(n_subjects, int) or n_subjects < 1:
        raise ParameterError(f'n_subjects = {n_subjects!r} must be an integer >= 1')
    n_workers = _cpu_count() if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ParameterError(f'workers = {workers!r} must be an integer >= 1 or None')
    if isinstance(first_subject, bool) or not isinstance(first_subject, int) or first_subject < 0:
        raise ParameterError(f'first_subject = {first_subject!r} must be an integer >= 0')
    root = np.random.SeedSequence(generator(rng).integers(0, 2**63, size=4).tolist())
    seeds = root.spawn(first_subject + n_subjects)[first_subject:]
    tasks = [(spec, first_subject + i, s) for i, s in enumerate(seeds)]
    n_workers = min(n_workers, n_subjects)
    rows: list[_Rows] = []
    if n_workers == 1:
        results: Any = map(_simulate_subject, tasks)
        pool = None
    else:
        pool = ProcessPoolExecutor(n_workers, mp_context=_pool_context())
        results = pool.map(_simulate_subject, tasks)
    try:
        for r in results:
            rows.append(r)
            if progress is not None:
                progress(len(rows), n_subjects)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return BpDataset(
        features=np.concatenate([r.features for r in rows]).reshape(-1, len(FEATURES)),
        feature_names=FEATURES,
        targets={k: np.concatenate([r.targets[k] for r in rows]) for k in TARGETS},
        subject_id=np.concatenate(
            [np.full(r.valid.size, r.draw.subject_id, dtype=np.int64) for r in rows]
        ),
        segment_id=np.concatenate([r.segment_id for r in rows]),
        onset_s=np.concatenate([r.onset_s for r in rows]),
        valid=np.concatenate([r.valid for r in rows]),
        reason=np.concatenate([r.reason for r in rows]).astype(str),
        draws=tuple(r.draw for r in rows),
        spec=spec.describe(),
    )


def benchmark_dataset(
    n_subjects: int,
    workers: int | None = None,
    spec: DatasetSpec | None = None,
    rng: RngLike = 0,
) -> dict[str, float | int]:
    """Time `simulate_dataset`: subjects per second (wall clock) with this many workers.

    Returns
    -------
    dict
        ``subjects``, ``workers`` (processes used), ``cores`` (this process may use),
        ``beats``, ``seconds``, ``subjects_per_s``, ``beats_per_s``, ``segment_s``,
        ``segments`` (per subject), ``fs_hz``.
    """
    spec = DatasetSpec() if spec is None else spec
    used = min(_cpu_count() if workers is None else workers, n_subjects)
    t0 = time.perf_counter()
    ds = simulate_dataset(spec, n_subjects, rng=rng, workers=workers)
    seconds = time.perf_counter() - t0
    return {
        'subjects': n_subjects,
        'workers': used,
        'cores': _cpu_count(),
        'beats': ds.n_beats,
        'seconds': seconds,
        'subjects_per_s': n_subjects / seconds,
        'beats_per_s': ds.n_beats / seconds,
        'segment_s': spec.segment_s,
        'segments': spec.interventions.n_segments,
        'fs_hz': spec.fs,
    }
