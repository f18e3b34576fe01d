"""The study the paper's analyses run on: a generated cohort, standardised, and its model.

The paper's 20 cardiac-surgery patients are not public, so :func:`make_study` draws a
seeded cohort like them (`bcg_nodes.core.cohort.OLDER_CARDIAC_SURGERY`), simulates each
subject's aortic waves with beat-to-beat variability and standardises their BP as the paper
did (Methods: the group-average mean and diastolic levels of its young Data 2; targets and
their sources in :func:`make_study`). :func:`steady_beat` runs the group representative beat
through the model to its steady state; :func:`cohort_records` every subject's recording.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import Standardisation, fit_standardisation, representative_waves
from bcg_nodes.core.cohort import generate_cohort
from bcg_nodes.core.pipeline import ModelParams, Simulation, run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import FittedSubject, simulate
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg
from bcg_nodes.paper.reference import feature

__all__ = [
    'TARGET_DIASTOLIC_MMHG',
    'TARGET_MEAN_MMHG',
    'SteadyBeat',
    'Study',
    'cohort_records',
    'group_levels',
    'make_study',
    'steady_beat',
]

#: Default standardisation targets (mmHg): the group-average mean and diastolic pressure of
#: young healthy adults like the paper's Data 2 (see :func:`make_study`).
TARGET_MEAN_MMHG = 88.0
TARGET_DIASTOLIC_MMHG = 70.0


@dataclass
class Study:
    """The BP cohort the analyses run on, and the model parameters.

    ``waves`` and ``representative`` are the standardised pressures when
    ``standardisation`` is set (``standardisation_info`` holds gain, offset, targets and the
    group levels before / after, JSON-ready, mmHg); ``raw_representative`` is the group
    average before it.
    """

    fs: float
    subjects: tuple[FittedSubject, ...]
    waves: list[AorticWaves]
    representative: AorticWaves
    params: ModelParams = field(default_factory=ModelParams)
    seed: int = 2019
    duration: float = 30.0
    standardisation: Standardisation | None = None
    standardisation_info: dict[str, Any] = field(default_factory=dict)
    raw_representative: AorticWaves | None = None


def group_levels(rep: AorticWaves) -> dict[str, dict[str, float]]:
    """Mean (time average), diastolic (minimum) and systolic (maximum) level of each site of
    a representative beat, mmHg."""
    return {
        site: {
            'mean_mmhg': float(pa_to_mmhg(float(np.mean(getattr(rep, site))))),
            'diastolic_mmhg': float(pa_to_mmhg(float(np.min(getattr(rep, site))))),
            'systolic_mmhg': float(pa_to_mmhg(float(np.max(getattr(rep, site))))),
        }
        for site in ('p0', 'p1', 'p2')
    }


def make_study(
    n: int = 20,
    *,
    fs: float = 500.0,
    duration: float = 30.0,
    seed: int = 2019,
    target_mean_mmhg: float | None = TARGET_MEAN_MMHG,
    target_diastolic_mmhg: float | None = TARGET_DIASTOLIC_MMHG,
) -> Study:
    """A seeded cohort (``OLDER_CARDIAC_SURGERY``) with beat-to-beat variability, its BP
    standardised as the paper's.

    Standardisation (paper, Methods): the paper scaled its Data 1 (cardiac-surgery) BP so
    that the group-average mean and diastolic levels equal those of its Data 2 (young healthy
    subjects whose BCG it recorded), without printing the numbers. Here
    :func:`bcg_nodes.core.averaging.fit_standardisation` is fitted on the group representative beat
    (:func:`~bcg_nodes.core.averaging.representative_waves`, site P0: mean = time average,
    diastolic = minimum), the affine map ``P -> gain P + offset`` is applied to every
    subject's P0, P1 and P2, and the representative is recomputed (it then has the target
    levels exactly: the averaging is linear). Timing (onsets, delays) is unchanged; the
    subjects' ``Subject.sbp`` / ``dbp`` keep the values drawn before standardisation.
    ``target_mean_mmhg=None`` (or ``target_diastolic_mmhg=None``) skips the step.

    Default targets, 88 / 70 mmHg (mean / diastolic): the paper's Data 2 are N = 10 young
    healthy adults (24 +- 2.3 y) with brachial BP reconstructed from the finger by ccNexfin
    (its brachial reconstruction: Gizdulich, Prentza & Wesseling, Cardiovasc Res 33:698,
    1997; validation against invasive pressure: Martina et al., Anesthesiology 116:1092,
    2012). Normotensive adults in their twenties have a brachial BP of about
    115-125 / 68-72 mmHg and a mean pressure (the waveform's time average, which is what
    Nexfin reports and what the fit matches) of about 85-90 mmHg (e.g. the 20-29 y decade of
    the Anglo-Cardiff Collaborative Trial, McEniery et al., J Am Coll Cardiol 46:1753, 2005).
    Matching these two brachial levels with our aortic-root P0 is sound because mean and
    diastolic pressure change little from the aortic root to the brachial artery (mean falls
    by about 1-2 mmHg, diastolic by a few), whereas systolic and pulse pressure are amplified
    on the way (Nichols, O'Rourke & Vlachopoulos, *McDonald's Blood Flow in Arteries*, 6th
    ed., 2011; simultaneous invasive aortic and radial pressures: Pauca et al., Chest
    102:1193, 1992; review: Avolio et al., Hypertension 54:375, 2009). Matching systolic
    pressure instead would carry the brachial amplification into the aorta.
    """
    subjects = generate_cohort(n, rng=seed)
    waves = [
        simulate(s, fs, duration, first_onset=0.3, variability=Variability.typical(), rng=seed + i)
        for i, s in enumerate(subjects, 1)
    ]
    raw = representative_waves(waves, n_samples=None)
    if target_mean_mmhg is None or target_diastolic_mmhg is None:
        info = {'applied': False, 'site': 'p0', 'before': group_levels(raw)}
        return Study(
            fs,
            subjects,
            waves,
            raw,
            seed=seed,
            duration=duration,
            standardisation_info=info,
            raw_representative=raw,
        )
    std = fit_standardisation(
        raw,
        target_mean=mmhg_to_pa(float(target_mean_mmhg)),
        target_diastolic=mmhg_to_pa(float(target_diastolic_mmhg)),
        site='p0',
    )
    waves = [std.apply(w) for w in waves]
    rep = representative_waves(waves, n_samples=None)
    info = {
        'applied': True,
        'site': 'p0',
        'gain': float(std.gain),
        'offset_mmhg': float(pa_to_mmhg(float(std.offset))),
        'target_mean_mmhg': float(target_mean_mmhg),
        'target_diastolic_mmhg': float(target_diastolic_mmhg),
        'before': group_levels(raw),
        'after': group_levels(rep),
        'targets_source': "young healthy adults like the paper's Data 2 (N=10, 24 y, "
        'brachial BP by ccNexfin); see bcg_nodes.paper.study.make_study',
    }
    return Study(
        fs,
        subjects,
        waves,
        rep,
        seed=seed,
        duration=duration,
        standardisation=std,
        standardisation_info=info,
        raw_representative=raw,
    )


@dataclass(frozen=True)
class SteadyBeat:
    """The steady-state beat: its features, the simulation, its onset index, and the
    signals' values at the onset (``{'scale': .., 'wrist': .., 'force': ..}``)."""

    record: BeatRecord
    sim: Simulation
    onset: float
    baseline: dict[str, float]

    def feature(self, name: str) -> float:
        return feature(self.record, name, self.baseline)


def steady_beat(
    rep: AorticWaves, params: ModelParams = ModelParams(), repeats: int = 8
) -> SteadyBeat:
    """The steady-state beat of a periodic representative wave through the model.

    The beat is repeated ``repeats`` times; the second-to-last complete beat is returned.
    """
    tile = [np.tile(getattr(rep, k), repeats) for k in ('p0', 'p1', 'p2')]
    sim = run_model(*tile, rep.fs, params)
    records, _ = analyse(rep.fs, sim.p0, sim.scale_displacement, sim.wrist_acceleration, sim.force)
    valid = [r for r in records if r.valid]
    if len(valid) < 2:
        raise RuntimeError('the representative beat gave no steady-state beat')
    r = valid[-2]
    onset = r.onset_time * rep.fs
    k = int(round(onset))
    return SteadyBeat(
        r,
        sim,
        onset,
        {
            'scale': float(sim.scale_displacement[k]),
            'wrist': float(sim.wrist_acceleration[k]),
            'force': float(sim.force[k]),
        },
    )


def cohort_records(study: Study, params: ModelParams) -> dict[str, list[BeatRecord]]:
    """Per subject, the beat records of its whole simulated recording."""
    out = {}
    for i, w in enumerate(study.waves, 1):
        records, _ = run_model(w.p0, w.p1, w.p2, w.fs, params).features()
        out[f'subject_{i:02d}'] = records
    return out
