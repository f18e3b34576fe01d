"""Reproduce the paper's analyses: ``bcg paper --out DIR`` writes report.md, results.json, PNGs.

Each analysis is a function of a :class:`Study` (the BP cohort and the model parameters)
returning a JSON-ready dict; :func:`run` calls them in the paper's order, shows progress,
and writes the report with every result beside the paper's (``PAPER``), differences named
with numbers. The BP is generated (the paper's patients are not public), so figures are
expected to match in kind and order of magnitude, not to the digit.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcg_nodes.core.analysis import BeatRecord, analyse  # noqa: E402
from bcg_nodes.core.aortic_waves import AorticWaves  # noqa: E402
from bcg_nodes.core.averaging import Standardisation, fit_standardisation, representative_waves  # noqa: E402
from bcg_nodes.core.body import BodyParams  # noqa: E402
from bcg_nodes.core.cohort import generate_cohort  # noqa: E402
from bcg_nodes.core.onsets import detect_onsets  # noqa: E402
from bcg_nodes.core.perturbation import perturb, ppa_reach  # noqa: E402
from bcg_nodes.core.pipeline import ModelParams, Simulation, run_model  # noqa: E402
from bcg_nodes.core.schedule import Variability  # noqa: E402
from bcg_nodes.core.stats import mean_se, summarise_beats, summarise_subjects  # noqa: E402
from bcg_nodes.core.streaming import simulate as body_response  # noqa: E402
from bcg_nodes.core.subject import FittedSubject, simulate  # noqa: E402
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg  # noqa: E402
from bcg_nodes.plots import plot_limb_bcg, plot_pressures_and_force, plot_table2  # noqa: E402

__all__ = ['PAPER', 'SteadyBeat', 'Study', 'make_study', 'run', 'steady_beat']

PAPER = {
    'presence_pct': 95.0,
    'sensitivity': {'scale': ('m2', 'c14', 'k5'), 'wrist': ('m2', 'c14', 'k12')},
    'table2': {  # mean, SE: intervals ms, scale amplitudes µm, wrist amplitudes mm/s^2
        'experiment': {
            'scale I-J ms': (88, 2),
            'scale J-K ms': (88, 3),
            'scale I-J um': (1.72, 0.18),
            'scale J-K um': (1.65, 0.20),
            'wrist J-K ms': (62, 3),
            'wrist K-L ms': (80, 3),
            'wrist J-K mm/s2': (73, 7),
            'wrist K-L mm/s2': (52, 4),
        },
        'model': {
            'scale I-J ms': (70, 3),
            'scale J-K ms': (92, 6),
            'scale I-J um': (1.63, 0.20),
            'scale J-K um': (1.97, 0.15),
            'wrist J-K ms': (62, 2),
            'wrist K-L ms': (70, 3),
            'wrist J-K mm/s2': (75, 11),
            'wrist K-L mm/s2': (64, 8),
            'force I-J ms': (66, 3),
            'force J-K ms': (96, 6),
        },
    },
    # Fig. 5: sign of d(feature)/d(PWV or PPA) the paper states (+1 up, -1 down)
    'pwv': {
        'scale I-J ms': -1,
        'scale I-K ms': -1,
        'wrist J-K ms': -1,
        'wrist J-L ms': -1,
        'scale I amplitude': -1,
        'scale J amplitude': -1,
        'wrist J amplitude': -1,
    },
    'ppa': {'scale J-K um': +1, 'wrist K-L mm/s2': +1},
    # Fig. 4: which aortic gradient makes which wave
    'decomposition': {
        'scale I (fall)': 'ascending',
        'scale J-K (down-stroke)': 'descending',
        'wrist J': 'ascending',
        'wrist L': 'descending',
        'wrist K': 'both',
    },
    'table3': {
        'P1 onset': ('scale I', 'wrist J'),
        'P2 onset': ('scale J', 'wrist K'),
        'P2 systole': ('scale K', 'wrist L'),
    },
}

# feature name -> (signal field, pair or wave, quantity, scale to the reported unit)
FEATURES = {
    'scale I-J ms': ('scale', ('I', 'J'), 'interval', 1e3),
    'scale J-K ms': ('scale', ('J', 'K'), 'interval', 1e3),
    'scale I-J um': ('scale', ('I', 'J'), 'amplitude', 1e6),
    'scale J-K um': ('scale', ('J', 'K'), 'amplitude', 1e6),
    'wrist J-K ms': ('wrist', ('J', 'K'), 'interval', 1e3),
    'wrist K-L ms': ('wrist', ('K', 'L'), 'interval', 1e3),
    'wrist J-K mm/s2': ('wrist', ('J', 'K'), 'amplitude', 1e3),
    'wrist K-L mm/s2': ('wrist', ('K', 'L'), 'amplitude', 1e3),
    'force I-J ms': ('force', ('I', 'J'), 'interval', 1e3),
    'force J-K ms': ('force', ('J', 'K'), 'interval', 1e3),
}


def feature(record: BeatRecord, name: str, baseline: dict[str, float] | None = None) -> float:
    """A named feature of one beat in its reported unit (magnitudes for amplitudes).

    Single-wave amplitudes ('scale I amplitude') are measured from ``baseline[signal]``,
    the signal's value at the beat onset (0 when not given), in µm (scale), mm/s^2 (wrist)
    or N (force).
    """
    if name in FEATURES:
        sig, (a, b), what, scale = FEATURES[name]
        pair = getattr(record, sig).pair(a, b)
        value = getattr(pair, what) * scale
        return abs(value) if what == 'amplitude' else value
    sig, rest = name.split(' ', 1)
    if rest.endswith('amplitude'):  # 'scale I amplitude': |wave - value at onset|
        wave = getattr(record, sig).wave(rest.split()[0])
        base = (baseline or {}).get(sig, 0.0)
        scale = {'scale': 1e6, 'wrist': 1e3, 'force': 1.0}[sig]  # µm, mm/s^2, N
        return abs(wave.amplitude - base) * scale if wave.found else math.nan
    a, b = rest.split()[0].split('-')  # 'scale I-K ms'
    s = getattr(record, sig)
    wa, wb = s.wave(a), s.wave(b)
    return (wb.time_after_onset - wa.time_after_onset) * 1e3 if wa.found and wb.found else math.nan


# --- the study: cohort and parameters ------------------------------------------------------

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
        'brachial BP by ccNexfin); see paper.make_study',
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


def _table2(per_subject: dict[str, list[BeatRecord]]) -> dict[str, dict[str, float]]:
    rows = {}
    for name in FEATURES:
        means = []
        for recs in per_subject.values():  # a subject without the wave adds no mean
            values = [v for v in (feature(r, name) for r in recs if r.valid) if math.isfinite(v)]
            means.append(float(np.mean(values)) if values else math.nan)
        m = mean_se(means)
        rows[name] = {'mean': m.mean, 'se': m.se, 'subjects': m.n}
    return rows


# --- the analyses ----------------------------------------------------------------------------


def physiology(study: Study, out: Path) -> dict[str, Any]:
    """0. The pressure waves checked against arterial physiology, per subject and overall.

    Mean and diastolic pressure must not rise from the root (P0) to the outlet (P2); the
    pulse is amplified (PP(P2)/PP(P0) about 1.05-1.8, more in the young: McEniery et al.
    2005); the foot-to-foot delay is path / PWV; late diastole decays like an exponential
    (Windkessel), not a line. Measured on the analysed (standardised) waves; the tree of each
    subject gives its path lengths, PWV, resistance and compliance.
    """
    from bcg_nodes.core.arteries import ArterialTree
    from bcg_nodes.core.pulse_metrics import beat_levels, diastolic_decay, foot_delay

    rows = []
    for i, (fitted, w) in enumerate(zip(study.subjects, study.waves), 1):
        tree = ArterialTree(w.arteries)
        lv = {k: beat_levels(getattr(w, k), w.onset_indices) for k in ('p0', 'p1', 'p2')}
        on = w.onset_indices
        mid = len(on) // 2
        decay = diastolic_decay(w.p0[on[mid] : on[mid + 1]], w.fs)
        d1, d2 = foot_delay(w.p0, w.p1, w.fs), foot_delay(w.p0, w.p2, w.fs)
        pwv = tree.aortic_pwv
        rows.append(
            {
                'subject': i,
                'aortic_pwv_m_s': pwv,
                'arch_distance_m': tree.site_distance('arch'),
                'outlet_distance_m': tree.site_distance('iliac_bifurcation'),
                'stroke_volume_ml': fitted.subject.flow.stroke_volume * 1e6,
                'resistance_mmhg_s_ml': tree.total_resistance * 1e-6 / 133.322,
                'compliance_ml_mmhg': tree.total_compliance * 133.322e6,
                'map_mmhg': [pa_to_mmhg(lv[k].mean) for k in ('p0', 'p1', 'p2')],
                'dbp_mmhg': [pa_to_mmhg(lv[k].diastolic) for k in ('p0', 'p1', 'p2')],
                'sbp_mmhg': [pa_to_mmhg(lv[k].systolic) for k in ('p0', 'p1', 'p2')],
                'map_change_mmhg': pa_to_mmhg(lv['p2'].mean - lv['p0'].mean),
                'dbp_change_mmhg': pa_to_mmhg(lv['p2'].diastolic - lv['p0'].diastolic),
                'ppa': lv['p2'].pulse / lv['p0'].pulse,
                'foot_delay_ms': [d1 * 1e3, d2 * 1e3],
                'path_over_pwv_ms': [
                    tree.site_transit('arch') * 1e3,
                    tree.site_distance('iliac_bifurcation') / pwv * 1e3,
                ],
                'diastolic_tau_s': decay.tau,
                'diastole_rms_exp_vs_line_mmhg': [
                    pa_to_mmhg(decay.rms_exponential),
                    pa_to_mmhg(decay.rms_line),
                ],
            }
        )

    def col(key: str, j: int | None = None) -> np.ndarray:
        return np.array([r[key] if j is None else r[key][j] for r in rows], dtype=float)

    err = 100 * (col('foot_delay_ms', 1) / col('path_over_pwv_ms', 1) - 1)
    err1 = 100 * (col('foot_delay_ms', 0) / col('path_over_pwv_ms', 0) - 1)
    ppa = col('ppa')

    def stat(x: np.ndarray) -> dict[str, float]:
        return {
            'mean': float(np.nanmean(x)),
            'sd': float(np.nanstd(x, ddof=1)),
            'min': float(np.nanmin(x)),
            'max': float(np.nanmax(x)),
        }

    summary = {
        'map_change_mmhg': stat(col('map_change_mmhg')),
        'map_p1_change_mmhg': stat(col('map_mmhg', 1) - col('map_mmhg', 0)),
        'dbp_change_mmhg': stat(col('dbp_change_mmhg')),
        'ppa': stat(ppa),
        'foot_delay_error_pct': {'arch': stat(err1), 'iliac_bifurcation': stat(err)},
        'foot_delay_error_ms': {
            'arch': stat(col('foot_delay_ms', 0) - col('path_over_pwv_ms', 0)),
            'iliac_bifurcation': stat(col('foot_delay_ms', 1) - col('path_over_pwv_ms', 1)),
        },
        'diastolic_tau_s': stat(col('diastolic_tau_s')),
        'line_over_exponential_rms': stat(
            col('diastole_rms_exp_vs_line_mmhg', 1) / col('diastole_rms_exp_vs_line_mmhg', 0)
        ),
        'aortic_pwv_m_s': stat(col('aortic_pwv_m_s')),
        'outlet_distance_m': stat(col('outlet_distance_m')),
        'stroke_volume_ml': stat(col('stroke_volume_ml')),
        'resistance_mmhg_s_ml': stat(col('resistance_mmhg_s_ml')),
        'compliance_ml_mmhg': stat(col('compliance_ml_mmhg')),
    }
    checks = {
        'mean pressure never rises root -> outlet': int(np.sum(col('map_change_mmhg') <= 1e-6)),
        'diastolic pressure does not rise (<= +0.1 mmHg)': int(
            np.sum(col('dbp_change_mmhg') <= 0.1)
        ),
        'PPA within 1.05-1.8': int(np.sum((ppa >= 1.05) & (ppa <= 1.8))),
        'foot delay to the outlet within 6 % of path / PWV': int(np.sum(np.abs(err) <= 6)),
        'late diastole fits an exponential >= 3x better than a line': int(
            np.sum(
                col('diastole_rms_exp_vs_line_mmhg', 1)
                >= 3 * col('diastole_rms_exp_vs_line_mmhg', 0)
            )
        ),
    }
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    pwv = col('aortic_pwv_m_s')
    ax[0].plot(pwv, ppa, 'o')
    ax[0].set(xlabel='aortic PWV (m/s)', ylabel='PP(P2) / PP(P0)', title='pulse amplification')
    for j, (lab, mk) in enumerate((('arch (P1)', 's'), ('iliac bifurcation (P2)', 'o'))):
        ax[1].plot(col('path_over_pwv_ms', j), col('foot_delay_ms', j), mk, label=lab)
    lim = [0, float(np.nanmax(col('foot_delay_ms', 1))) * 1.1]
    ax[1].plot(lim, lim, 'k--', lw=0.8, label='identity')
    ax[1].set(
        xlabel='path / PWV (ms)',
        ylabel='foot-to-foot delay, measured (ms)',
        title='delays from the root',
    )
    ax[1].legend(fontsize=8)
    x = np.arange(len(rows)) + 1
    ax[2].bar(x - 0.2, col('map_change_mmhg'), 0.4, label='mean P2 − P0')
    ax[2].bar(x + 0.2, col('dbp_change_mmhg'), 0.4, label='diastolic P2 − P0')
    ax[2].axhline(0, color='k', lw=0.8)
    ax[2].set(xlabel='subject', ylabel='change root → outlet (mmHg)', title='levels')
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / 'physiology.png', dpi=100)
    plt.close(fig)
    return {
        'subjects': rows,
        'summary': summary,
        'checks': checks,
        'n': len(rows),
        'figure': 'physiology.png',
    }


def presence(study: Study, out: Path) -> dict[str, Any]:
    """1. Pre-calibration presence of the primary waves over the cohort (paper: 95 %)."""
    per = cohort_records(study, study.params)
    subjects = {k: summarise_beats(v) for k, v in per.items()}
    cohort = summarise_subjects(subjects)
    waves = {
        sig: {label: w['present_in'] for label, w in d['waves'].items()}
        for sig, d in cohort['signals'].items()
    }
    complete = sum(
        all(
            subjects[s]['signals'][sig]['waves'][w]['presence'] >= 0.5
            for sig in ('scale_displacement', 'wrist_acceleration')
            for w in subjects[s]['signals'][sig]['waves']
        )
        for s in subjects
    )
    beats = sum(s['valid_beats'] for s in subjects.values())
    found = {
        sig: {
            label: sum(subjects[s]['signals'][sig]['waves'][label]['found'] for s in subjects)
            for label in d
        }
        for sig, d in waves.items()
    }
    return {
        'subjects': len(subjects),
        'subjects_with_all_primary_waves': complete,
        'presence_pct': 100.0 * complete / len(subjects),
        'present_in_subjects': waves,
        'valid_beats': beats,
        'found_in_beats': found,
        'paper_presence_pct': PAPER['presence_pct'],
        'parameters': 'Table 1 values (the paper does not print its pre-calibration ones)',
    }


def sensitivity(study: Study, out: Path) -> dict[str, Any]:
    """2. Sensitivity functions (eq. 3), ranking against the paper's."""
    from bcg_nodes.core import sensitivity as sens

    result = sens.compare_with_paper(study.params.body)
    sens.plot_sensitivities(study.params.body, out / 'sensitivity.png')
    result['figure'] = 'sensitivity.png'
    result['headline'] = sensitivity_headline(result)
    return result


#: The two rankings of :func:`bcg_nodes.core.sensitivity.compare_with_paper`, named.
SENSITIVITY_METRICS = {
    'bcg': 'BCG-spectrum-weighted: relative RMS change of the typical BCG per relative '
    'parameter change over the band (|S| weighted by the BCG energy spectrum |H F|²)',
    'flat': 'flat band average: unweighted RMS of |S| over the band (log-frequency), the '
    'mean height of the Bode plot',
}


def sensitivity_headline(result: dict[str, Any]) -> dict[str, Any]:
    """How many of the paper's six most-critical picks (scale and wrist x mass, damping,
    stiffness) each metric reproduces, with the metric named: the agreement depends on it."""
    lo, hi = result['band_hz']
    out: dict[str, Any] = {'band_hz': [lo, hi]}
    parts = []
    for metric, desc in SENSITIVITY_METRICS.items():
        agree = [(o, g) for o in ('x5', 'a2') for g, ok in result[o][metric]['agree'].items() if ok]
        total = sum(len(result[o][metric]['agree']) for o in ('x5', 'a2'))
        missed = {
            f'{o} {g}': {'paper': result[o]['paper'][g], 'ours': result[o][metric]['ours'][g]}
            for o in ('x5', 'a2')
            for g in result[o][metric]['agree']
            if (o, g) not in agree
        }
        out[metric] = {'agree': len(agree), 'of': total, 'metric': desc, 'missed': missed}
        miss = '; '.join(f'{k}: ours {v["ours"]}, paper {v["paper"]}' for k, v in missed.items())
        parts.append(
            f'{len(agree)}/{total} with the {desc.split(":")[0]} metric'
            + (f' ({miss})' if miss else '')
        )
    out['text'] = (
        f"Most critical parameters vs the paper's ({lo:g}-{hi:g} Hz): "
        + '; '.join(parts)
        + '. The agreement depends on the metric.'
    )
    return out


def time_domain(study: Study, out: Path, change: float = 0.2) -> dict[str, Any]:
    """3. Every body parameter ±20 %: changes of the steady-beat intervals and amplitudes."""
    names = [n for n in FEATURES if not n.startswith('force')]
    base = steady_beat(study.representative, study.params)
    base_values = {n: base.feature(n) for n in names}
    rows = {}
    for p in BodyParams.names():
        row = {}
        for sign in (-1, +1):
            body = study.params.body.replace(
                **{p: getattr(study.params.body, p) * (1 + sign * change)}
            )
            beat = steady_beat(study.representative, ModelParams(body, study.params.aorta))
            row[f'{sign * change:+.0%}'] = {
                n: 100.0 * (beat.feature(n) - base_values[n]) / base_values[n] for n in names
            }
        rows[p] = row
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), sharey=True)
    for ax, key in zip(axes, (f'{-change:+.0%}', f'{change:+.0%}')):
        grid = np.array([[rows[p][key][n] for n in names] for p in rows])
        lim = np.nanmax(np.abs(grid)) or 1.0
        im = ax.imshow(grid, cmap='RdBu_r', vmin=-lim, vmax=lim, aspect='auto')
        ax.set_xticks(range(len(names)), names, rotation=60, ha='right', fontsize=8)
        ax.set_yticks(range(len(rows)), list(rows))
        ax.set_title(f'parameter {key}: change of feature (%)')
        fig.colorbar(im, ax=ax, label='change (%)')
    fig.tight_layout()
    fig.savefig(out / 'time_domain.png', dpi=100)
    plt.close(fig)
    largest = {n: max(rows, key=lambda p: max(abs(rows[p][k][n]) for k in rows[p])) for n in names}
    return {
        'change': change,
        'nominal': base_values,
        'percent_change': rows,
        'most_influential': largest,
        'figure': 'time_domain.png',
    }


def calibration(study: Study, out: Path) -> dict[str, Any]:
    """4. Calibrate c14, c5, k5 against the Table 2 experimental amplitudes (eq. 4)."""
    from bcg_nodes.core import calibration as cal

    result = cal.calibrate(study.representative, study.representative.fs, params=study.params.body)
    cal.plot_convergence(result, out / 'calibration.png')
    summary = {
        'method': result.method,
        'free': list(result.free),
        'j_before': result.j_before,
        'j_after': result.j_after,
        'success': bool(result.success),
        'message': str(result.message),
        'iterations': result.n_iterations,
        'evaluations': result.n_evaluations,
        'at_bound': list(result.at_bound),
        'bounds': {k: list(v) for k, v in result.bounds.items()},
        'params_before': {k: getattr(result.initial, k) for k in result.free},
        'params_after': {k: getattr(result.params, k) for k in result.free},
        'targets': result.targets.terms(),
        'amplitudes_before': {k: result.amplitudes_before[k] for k in result.targets.terms()},
        'amplitudes_after': {k: result.amplitudes_after[k] for k in result.targets.terms()},
        'history_j': [
            h['j'] if isinstance(h, dict) else getattr(h, 'j', None) for h in result.history
        ],
        'text': result.summary(),
        'figure': 'calibration.png',
        '_params': result.params,
    }
    return summary


def table2(study: Study, out: Path, calibrated: BodyParams) -> dict[str, Any]:
    """5. Table 2 after calibration (and before), mean ± SE over the cohort."""
    before = _table2(cohort_records(study, study.params))
    after = _table2(cohort_records(study, ModelParams(calibrated, study.params.aorta)))

    def ours(rows: dict[str, dict[str, float]]) -> dict[str, tuple[float, float]]:
        return {n: (v['mean'], v['se']) for n, v in rows.items()}

    plot_table2(
        {
            'ours, calibrated': ours(after),
            'ours, Table 1': ours(before),
            'paper model (N=20)': dict(PAPER['table2']['model']),
            'paper experiment (N=10)': dict(PAPER['table2']['experiment']),
        },
        out / 'table2.png',
        title="Table 2: mean ± SE over subjects, ours beside the paper's rows",
    )
    return {
        'before_calibration': before,
        'after_calibration': after,
        'paper_experiment': PAPER['table2']['experiment'],
        'paper_model': PAPER['table2']['model'],
        'figure': 'table2.png',
    }


def beat_figures(study: Study, out: Path, params: ModelParams) -> dict[str, Any]:
    """Fig. 2- and Fig. 3-like figures of the standardised representative beat (calibrated
    model): pressures and force with I/J/K, scale and wrist BCG with I/J/K and J/K/L."""
    beat = steady_beat(study.representative, params)
    rec, sim = beat.record, beat.sim
    end = beat.onset + rec.duration * sim.sample_rate
    plot_pressures_and_force(
        sim,
        beat.onset,
        end,
        out / 'fig2_pressures_force.png',
        record=rec,
        title='representative beat: P0, P1, P2 and the force BCG (cf. Fig. 2)',
    )
    plot_limb_bcg(
        sim,
        beat.onset,
        end,
        out / 'fig3_limb_bcg.png',
        record=rec,
        title='representative beat: scale and wrist BCG (cf. Fig. 3)',
    )

    def waves(sig: Any, scale: float) -> dict[str, dict[str, float] | None]:
        return {
            w.label: {'time_ms': w.time_after_onset * 1e3, 'value': w.amplitude * scale}
            if w.found
            else None
            for w in sig.waves
        }

    return {
        'fig2': 'fig2_pressures_force.png',
        'fig3': 'fig3_limb_bcg.png',
        'beat_period_s': rec.duration,
        'force_waves_N': waves(rec.force, 1.0),
        'scale_waves_um': waves(rec.scale, 1e6),
        'wrist_waves_mm_s2': waves(rec.wrist, 1e3),
    }


def decomposition(study: Study, out: Path, params: ModelParams) -> dict[str, Any]:
    """6. Ascending and descending components of every signal (Fig. 4), superposition."""
    beat = steady_beat(study.representative, params)
    rec, sim, onset = beat.record, beat.sim, beat.onset
    fs = sim.sample_rate
    asc = body_response(sim.force_ascending, fs, params.body)
    desc = body_response(sim.force_descending, fs, params.body)
    parts = {
        'force': (sim.force, sim.force_ascending, sim.force_descending),
        'scale_displacement': (sim.scale_displacement, asc.x5, desc.x5),
        'wrist_displacement': (sim.wrist_displacement, asc.x2, desc.x2),
        'wrist_acceleration': (sim.wrist_acceleration, asc.a2, desc.a2),
    }
    errors = {
        k: float(np.max(np.abs(t - a - d)) / np.max(np.abs(t))) for k, (t, a, d) in parts.items()
    }
    k0 = int(round(onset))

    def share(sig: str, t_from: float | None, t_to: float) -> float:
        """Fraction of a deflection (from onset or a wave to a wave) made by the ascending part."""
        total, a, _ = parts[sig]
        i0 = k0 if t_from is None else int(round(onset + t_from * fs))
        i1 = int(round(onset + t_to * fs))
        d_total = total[i1] - total[i0]
        return float((a[i1] - a[i0]) / d_total) if d_total else math.nan

    s, w = rec.scale, rec.wrist
    shares = {
        'scale I (fall)': share('scale_displacement', None, s.wave('I').time_after_onset),
        'scale J-K (down-stroke)': share(
            'scale_displacement', s.wave('J').time_after_onset, s.wave('K').time_after_onset
        ),
        'wrist J': share('wrist_acceleration', None, w.wave('J').time_after_onset),
        'wrist K': share('wrist_acceleration', None, w.wave('K').time_after_onset),
        'wrist L': share('wrist_acceleration', None, w.wave('L').time_after_onset),
    }

    def verdict(key: str, asc_share: float) -> tuple[str, bool]:
        ours = 'ascending' if asc_share > 0.65 else 'descending' if asc_share < 0.35 else 'both'
        return ours, ours == PAPER['decomposition'][key]

    table = {
        k: {
            'ascending_share': v,
            'ours': verdict(k, v)[0],
            'paper': PAPER['decomposition'][k],
            'agrees': verdict(k, v)[1],
        }
        for k, v in shares.items()
    }
    lo, hi = int(onset - 0.05 * fs), int(onset + rec.duration * fs)
    t = (np.arange(lo, hi) - onset) / fs * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
    units = {
        'force': ('N', 1),
        'scale_displacement': ('µm', 1e6),
        'wrist_displacement': ('µm', 1e6),
        'wrist_acceleration': ('mm/s²', 1e3),
    }
    for ax, (name, (tot, a, d)) in zip(axes, parts.items()):
        unit, k = units[name]
        ax.plot(t, tot[lo:hi] * k, 'k', label='total')
        ax.plot(t, a[lo:hi] * k, 'tab:blue', label='ascending (−A_A(P0−P1))')
        ax.plot(t, d[lo:hi] * k, 'tab:orange', label='descending (A_D(P1−P2))')
        ax.set_ylabel(f'{name.replace("_", " ")} ({unit})', fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel('time after beat onset (ms)')
    fig.suptitle('decomposition of the representative beat (Fig. 4)')
    fig.tight_layout()
    fig.savefig(out / 'decomposition.png', dpi=100)
    plt.close(fig)
    return {
        'superposition_max_relative_error': errors,
        'waves': table,
        'figure': 'decomposition.png',
    }


def pwv_ppa(
    study: Study,
    out: Path,
    params: ModelParams,
    steps: tuple[float, ...] = (-0.2, -0.1, 0.0, 0.1, 0.2),
) -> dict[str, Any]:
    """7. PWV and PPA perturbations (Fig. 5): feature trends and slope signs vs the paper.

    Both are changes of the representative beat's arterial tree (`perturbation.perturb`): PWV x (1 +
    c) scales every aortic wave speed; PPA x (1 + c) scales the lower body's impedance until
    PP(P2) / PP(P0) is (1 + c) times the nominal. The PWV steps are the paper's (+-20 %).
    A stiff aorta cannot amplify P2 by +-20 % (`perturbation.ppa_reach`), so the PPA steps are the
    paper's scaled into 90 % of the reach and the slopes are per unit of the PPA change
    actually made; the reach is reported.
    """
    names = sorted(
        set(PAPER['pwv']) | set(PAPER['ppa']) | set(FEATURES) - {'force I-J ms', 'force J-K ms'}
    )
    out_rows: dict[str, Any] = {}
    reach = ppa_reach(study.representative)
    top = max(abs(c) for c in steps) or 1.0
    scale = min(1.0, 0.9 * min(-reach[0], reach[1]) / top) if reach[0] < 0 < reach[1] else 0.0
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for col, which in enumerate(('pwv', 'ppa')):
        values = {n: [] for n in names}
        used = tuple(steps) if which == 'pwv' else tuple(c * scale for c in steps)
        if which == 'ppa' and scale == 0.0:
            out_rows[which] = {
                'steps': [],
                'values': {},
                'slopes': {},
                'reach': list(reach),
                'note': 'no PPA change within reach',
            }
            continue
        for c in used:
            waves = perturb(study.representative, **{f'{which}_change': c})
            beat = steady_beat(waves, params)
            for n in names:
                values[n].append(beat.feature(n))
        steps_used = used
        slopes = {
            n: float(np.polyfit(steps_used, v, 1)[0]) if np.all(np.isfinite(v)) else math.nan
            for n, v in values.items()
        }
        table = {
            n: {
                'slope_per_unit': slopes[n],
                'ours': int(np.sign(slopes[n])) if math.isfinite(slopes[n]) else 0,
                'paper': PAPER[which].get(n),
                'agrees': (
                    None if n not in PAPER[which] else bool(np.sign(slopes[n]) == PAPER[which][n])
                ),
            }
            for n in names
        }
        out_rows[which] = {'steps': list(used), 'values': values, 'slopes': table}
        if which == 'ppa':
            out_rows[which]['reach'] = list(reach)
        for row, kind in enumerate(('ms', 'amp')):
            ax = axes[row, col]
            for n in names:
                if (kind == 'ms') == n.endswith('ms'):
                    v = np.asarray(values[n])
                    ax.plot(
                        np.asarray(used) * 100, 100 * (v / v[len(v) // 2] - 1), 'o-', label=n, ms=3
                    )
            ax.set_xlabel(f'{which.upper()} change (%)')
            ax.set_ylabel('feature change (%)')
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    fig.suptitle('PWV and PPA perturbations (Fig. 5)')
    fig.tight_layout()
    fig.savefig(out / 'pwv_ppa.png', dpi=100)
    plt.close(fig)
    out_rows['figure'] = 'pwv_ppa.png'
    return out_rows


#: BP events of the extended Table 3 (times after the P0 foot): the paper's three and P0's
#: systolic peak.
T3_EVENTS = ('P1 onset', 'P2 onset', 'P2 systole', 'P0 systole')
#: The primary waves, (signal field, label).
T3_WAVES = (
    ('scale', 'I'),
    ('scale', 'J'),
    ('scale', 'K'),
    ('wrist', 'J'),
    ('wrist', 'K'),
    ('wrist', 'L'),
)
#: |r| across subjects above which two BP events count as collinear (indistinguishable).
COLLINEAR_R = 0.98


def _corr(x: Sequence[float], y: Sequence[float]) -> float:
    """Pearson r of the finite pairs (NaN for fewer than 3 or a constant series)."""
    a, b = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    return float(np.corrcoef(a, b)[0, 1])


def williams_t(r_jk: float, r_jh: float, r_kh: float, n: int) -> tuple[float, float]:
    """Williams' t for two dependent correlations sharing variable j (r_jk vs r_jh, with
    r_kh between the other two; Steiger, Psychol Bull 87:245, 1980, eq. 7): (t, two-sided
    p), df = n - 3. NaN when undefined (n <= 3, or k and h collinear)."""
    from scipy import stats as sps

    if n <= 3 or not all(math.isfinite(v) for v in (r_jk, r_jh, r_kh)):
        return math.nan, math.nan
    det = 1 - r_jk**2 - r_jh**2 - r_kh**2 + 2 * r_jk * r_jh * r_kh
    rbar = (r_jk + r_jh) / 2
    den = 2 * (n - 1) / (n - 3) * det + rbar**2 * (1 - r_kh) ** 3
    if not den > 1e-12:
        return math.nan, math.nan
    t = (r_jk - r_jh) * math.sqrt((n - 1) * (1 + r_kh) / den)
    return float(t), float(2 * sps.t.sf(abs(t), n - 3))


def _beat_events(sim: Simulation, feet: dict[str, np.ndarray], t0: float) -> dict[str, float]:
    """One beat's BP events, s after its P0 foot ``t0`` (NaN when not found)."""
    fs = sim.sample_rate
    ev = {}
    for site, name in (('p1', 'P1 onset'), ('p2', 'P2 onset')):
        after = feet[site][(feet[site] > t0 - 0.02) & (feet[site] < t0 + 0.2)]
        ev[name] = float(after[0] - t0) if after.size else math.nan

    def peak(p: np.ndarray, start: float) -> float:
        i = int(start * fs)
        seg = p[i : i + int(0.35 * fs)]
        return start + int(np.argmax(seg)) / fs - t0 if seg.size else math.nan

    ev['P2 systole'] = (
        peak(sim.p2, t0 + ev['P2 onset']) if math.isfinite(ev['P2 onset']) else math.nan
    )
    ev['P0 systole'] = peak(sim.p0, t0)
    return ev


def table3(study: Study, out: Path, params: ModelParams) -> dict[str, Any]:
    """8. Timing of BP events vs BCG waves over the cohort (Table 3), every event x wave.

    Per subject, the mean over its valid beats (those with both the event and the wave) of
    the event time and of the wave time after the P0 foot, and of their difference; across
    subjects, for each wave and each event, Pearson r (event vs wave time) and the mean / SD
    of wave - event. ``pairs`` keeps the paper's six pairings; ``matrix`` has all of them,
    ``best`` per wave the event with the largest r, the runner-up, the margin (with
    Williams' t for the two dependent correlations) and the paper's pairing; ``events``
    the correlations between the events themselves: when two events are collinear across
    subjects (|r| > ``COLLINEAR_R``, e.g. P1 and P2 onset when every delay is distance / PWV
    with one set of distances) no table of this kind can tell them apart, and it says so.
    """
    waves_ = [f'{s} {w}' for s, w in T3_WAVES]
    # per subject, per (event, wave): lists of (event, wave) times in s
    subj_pairs: list[dict[tuple[str, str], list[tuple[float, float]]]] = []
    subj_events: list[dict[str, list[float]]] = []
    for waves in study.waves:
        sim = run_model(waves.p0, waves.p1, waves.p2, waves.fs, params)
        records, _ = sim.features()
        feet = {
            k: np.array([o.time for o in detect_onsets(getattr(sim, k), waves.fs)[0]])
            for k in ('p1', 'p2')
        }
        pairs: dict[tuple[str, str], list[tuple[float, float]]] = {
            (e, w): [] for e in T3_EVENTS for w in waves_
        }
        events: dict[str, list[float]] = {e: [] for e in T3_EVENTS}
        for r in records:
            if not r.valid:
                continue
            ev = _beat_events(sim, feet, r.onset_time)
            for e, v in ev.items():
                if math.isfinite(v):
                    events[e].append(v)
            for (sig, label), w in zip(T3_WAVES, waves_):
                wave = getattr(r, sig).wave(label)
                if not wave.found:
                    continue
                for e in T3_EVENTS:
                    if math.isfinite(ev[e]):
                        pairs[(e, w)].append((ev[e], wave.time_after_onset))
        subj_pairs.append(pairs)
        subj_events.append(events)
    n_subj = len(study.waves)

    def subject_means(e: str, w: str) -> tuple[np.ndarray, np.ndarray]:
        ev_m, wv_m = [], []
        for pairs in subj_pairs:
            v = np.asarray(pairs[(e, w)], float).reshape(-1, 2)
            ev_m.append(v[:, 0].mean() * 1e3 if v.size else math.nan)
            wv_m.append(v[:, 1].mean() * 1e3 if v.size else math.nan)
        return np.asarray(ev_m), np.asarray(wv_m)

    matrix: dict[str, dict[str, dict[str, Any]]] = {w: {} for w in waves_}
    means: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    for w in waves_:
        for e in T3_EVENTS:
            ev_m, wv_m = means[(e, w)] = subject_means(e, w)
            ok = np.isfinite(ev_m) & np.isfinite(wv_m)
            d = wv_m[ok] - ev_m[ok]
            matrix[w][e] = {
                'r_event_vs_wave_time': _corr(ev_m, wv_m),
                'wave_minus_event_ms_mean': float(d.mean()) if d.size else math.nan,
                'sd_ms': float(d.std(ddof=1)) if d.size > 1 else math.nan,
                'subjects': int(ok.sum()),
            }
    # the events against each other, across subjects (per-subject means over valid beats)
    ev_means = {
        e: np.array([np.mean(s[e]) * 1e3 if s[e] else math.nan for s in subj_events])
        for e in T3_EVENTS
    }
    ev_sd = {
        e: float(np.nanstd(v, ddof=1)) if np.isfinite(v).sum() > 1 else math.nan
        for e, v in ev_means.items()
    }
    ev_r = {a: {b: _corr(ev_means[a], ev_means[b]) for b in T3_EVENTS} for a in T3_EVENTS}
    collinear = [
        [a, b, ev_r[a][b]]
        for i, a in enumerate(T3_EVENTS)
        for b in T3_EVENTS[i + 1 :]
        if abs(ev_r[a][b]) > COLLINEAR_R
    ]
    paper_event = {
        f'{s} {w}': e for e, ws in PAPER['table3'].items() for s, w in (x.split() for x in ws)
    }
    best: dict[str, dict[str, Any]] = {}
    for w in waves_:
        rs = {e: matrix[w][e]['r_event_vs_wave_time'] for e in T3_EVENTS}
        ranked = sorted((e for e in T3_EVENTS if math.isfinite(rs[e])), key=lambda e: -rs[e])
        sds = {e: matrix[w][e]['sd_ms'] for e in T3_EVENTS}
        by_sd = min(
            (e for e in T3_EVENTS if math.isfinite(sds[e])), key=lambda e: sds[e], default=None
        )
        pe = paper_event[w]
        row: dict[str, Any] = {
            'paper_event': pe,
            'r_paper': rs[pe],
            'sd_ms_paper': sds[pe],
            'by_sd': by_sd,
            'sd_ms_best': sds[by_sd] if by_sd else math.nan,
            'ranking_by_r': [[e, rs[e]] for e in ranked],
        }
        if not ranked:
            row.update(best=None, second=None, verdict='undetermined (no r)')
            best[w] = row
            continue
        b = ranked[0]
        # events collinear with the best share its r by construction: the runner-up is the
        # best event that is not (the raw order is in ranking_by_r)
        tied = [e for e in ranked[1:] if abs(ev_r[b][e]) > COLLINEAR_R]
        distinct = [e for e in ranked[1:] if e not in tied]
        second = distinct[0] if distinct else None
        row.update(
            best=b,
            r_best=rs[b],
            collinear_with_best=tied,
            second=second,
            r_second=rs[second] if second else math.nan,
            r_margin=rs[b] - rs[second] if second else math.nan,
        )
        # Williams' t: best vs the runner-up, and best vs the paper's event
        for key, other in (
            ('vs_second', second),
            ('vs_paper', pe if pe != b and pe not in tied else None),
        ):
            if other is None:
                continue
            ev_b, wv_b = means[(b, w)]
            ev_o, _ = means[(other, w)]
            ok = np.isfinite(ev_b) & np.isfinite(wv_b) & np.isfinite(ev_o)
            t, p = williams_t(rs[b], rs[other], _corr(ev_b[ok], ev_o[ok]), int(ok.sum()))
            row[f'williams_t_{key}'], row[f'p_{key}'] = t, p
        if b == pe and not tied:
            row['verdict'], row['paper_is_best'] = 'paper pairing is the best', True
        elif b == pe or pe in tied:
            others = ', '.join(e for e in [b, *tied] if e != pe)
            row['verdict'] = f'cannot tell: {pe} is collinear with {others} across subjects'
            row['paper_is_best'] = None
        else:
            row['verdict'] = f"{b} predicts better than the paper's {pe}"
            row['paper_is_best'] = False
        best[w] = row
    r_onsets = ev_r['P1 onset']['P2 onset']
    pairs_out = {}
    for e, ws in PAPER['table3'].items():  # the paper's six pairings, as before
        for x in ws:
            pairs_out[f'{e} - {x}'] = dict(matrix[x][e])
    return {
        'pairs': pairs_out,
        'paper': {k: list(v) for k, v in PAPER['table3'].items()},
        'events': list(T3_EVENTS),
        'waves': waves_,
        'matrix': matrix,
        'best': best,
        'subjects': n_subj,
        'event_times_ms': {
            e: {'mean': float(np.nanmean(v)) if np.isfinite(v).any() else math.nan, 'sd': ev_sd[e]}
            for e, v in ev_means.items()
        },
        'per_subject_event_ms': {e: list(v) for e, v in ev_means.items()},
        'event_correlation': ev_r,
        'collinearity': {
            'threshold': COLLINEAR_R,
            'r_p1_onset_p2_onset': r_onsets,
            'p1_p2_onsets_collinear': bool(abs(r_onsets) > COLLINEAR_R)
            if math.isfinite(r_onsets)
            else None,
            'collinear_pairs': collinear,
        },
        'paper_pairing_best_in': sum(1 for v in best.values() if v.get('paper_is_best')),
        'paper_pairing_not_best_in': sum(
            1 for v in best.values() if v.get('paper_is_best') is False
        ),
        'paper_pairing_undecidable_in': sum(
            1 for v in best.values() if v.get('paper_is_best') is None
        ),
        'paper_pairing_beaten_at_p05_in': sum(
            1
            for v in best.values()
            if v.get('paper_is_best') is False
            and math.isfinite(v.get('p_vs_paper', math.nan))
            and v['p_vs_paper'] < 0.05
        ),
    }


#: Analyses run by :func:`run` (progress shows ``[i/N_STEPS]``).
N_STEPS = 10


# --- report ----------------------------------------------------------------------------------


def run(
    out: str | Path,
    *,
    n_subjects: int = 20,
    duration: float = 30.0,
    fs: float = 500.0,
    seed: int = 2019,
    target_mean_mmhg: float | None = TARGET_MEAN_MMHG,
    target_diastolic_mmhg: float | None = TARGET_DIASTOLIC_MMHG,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every analysis and write ``report.md``, ``results.json`` and the PNGs into ``out``.

    The BP is standardised to ``target_mean_mmhg`` / ``target_diastolic_mmhg`` (group
    representative P0; defaults and their source in :func:`make_study`) before any analysis.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda m: print(m, file=sys.stderr, flush=True))
    t0 = time.monotonic()
    say(
        f'[0/{N_STEPS}] generating and standardising the BP cohort: {n_subjects} subjects, '
        f'{duration:g} s at {fs:g} Hz'
    )
    study = make_study(
        n_subjects,
        fs=fs,
        duration=duration,
        seed=seed,
        target_mean_mmhg=target_mean_mmhg,
        target_diastolic_mmhg=target_diastolic_mmhg,
    )
    results: dict[str, Any] = {
        'bp_source': {
            'kind': 'generated',
            'cohort': 'bcg_nodes.core.cohort.OLDER_CARDIAC_SURGERY',
            'model': (
                'ejection flow into a linear 1-D arterial tree (Pulse Wave Database '
                'baseline geometry, Womersley friction, viscoelastic walls, Windkessel '
                'beds; bcg_nodes.core.arteries): P0 from its input impedance, P1 (end of '
                'the arch) and P2 (iliac bifurcation) propagated from P0'
            ),
            'subjects': n_subjects,
            'duration_s': duration,
            'sample_rate_hz': fs,
            'seed': seed,
            'representative_period_s': study.representative.duration,
            'representative_delays_ms': (
                None
                if study.representative.delays is None
                else [d * 1e3 for d in study.representative.delays]
            ),
        },
        'standardisation': study.standardisation_info,
    }
    steps: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ('physiology', lambda: physiology(study, out)),
        ('presence', lambda: presence(study, out)),
        ('sensitivity', lambda: sensitivity(study, out)),
        ('time_domain', lambda: time_domain(study, out)),
        ('calibration', lambda: calibration(study, out)),
    ]
    for i, (name, step) in enumerate(steps, 1):
        say(f'[{i}/{N_STEPS}] {name} ({time.monotonic() - t0:.0f} s)')
        results[name] = step()
    calibrated = results['calibration'].pop('_params')
    cal_params = ModelParams(calibrated, study.params.aorta)
    for i, (name, step) in enumerate(
        [
            ('table2', lambda: table2(study, out, calibrated)),
            ('beat_figures', lambda: beat_figures(study, out, cal_params)),
            ('decomposition', lambda: decomposition(study, out, cal_params)),
            ('pwv_ppa', lambda: pwv_ppa(study, out, cal_params)),
            ('table3', lambda: table3(study, out, cal_params)),
        ],
        len(steps) + 1,
    ):
        say(f'[{i}/{N_STEPS}] {name} ({time.monotonic() - t0:.0f} s)')
        results[name] = step()
    results['figures'] = {
        'physiology': results['physiology']['figure'],
        'sensitivity': results['sensitivity']['figure'],
        'time_domain': results['time_domain']['figure'],
        'calibration': results['calibration']['figure'],
        'table2': results['table2']['figure'],
        'fig2_pressures_force': results['beat_figures']['fig2'],
        'fig3_limb_bcg': results['beat_figures']['fig3'],
        'decomposition': results['decomposition']['figure'],
        'pwv_ppa': results['pwv_ppa']['figure'],
    }
    results['parameters'] = {
        'body_table1': study.params.body.as_dict(),
        'body_calibrated': calibrated.as_dict(),
        'aorta': {
            'area_ascending_m2': study.params.aorta.area_ascending,
            'area_descending_m2': study.params.aorta.area_descending,
        },
    }
    results['runtime_s'] = time.monotonic() - t0
    (out / 'results.json').write_text(json.dumps(_clean(results), indent=1))
    (out / 'report.md').write_text(report(results))
    say(f'done in {results["runtime_s"]:.0f} s: {out / "report.md"}')
    return results


def _clean(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _f(v: Any, digits: int = 1) -> str:
    return (
        '—' if v is None or (isinstance(v, float) and not math.isfinite(v)) else f'{v:.{digits}f}'
    )


def report(r: dict[str, Any]) -> str:
    """The markdown report of :func:`run`'s results."""
    src = r['bp_source']
    p = r['presence']
    lines = [
        "# limb-bcg: the paper's analyses reproduced",
        '',
        'Yousefian et al., *Physiological Association between Limb Ballistocardiogram and '
        'Arterial Blood Pressure Waveforms*, Sci Rep 2019.',
        '',
        *_summary(r),
        *_physiology_lines(r['physiology']),
        '## BP source and parameters',
        '',
        f"- BP: **generated**, not the paper's 20 cardiac-surgery patients (not public): "
        f'{src["subjects"]} subjects from `{src["cohort"]}` (seed {src["seed"]}), '
        f'{src["duration_s"]:g} s each at {src["sample_rate_hz"]:g} Hz, beat-to-beat '
        'variability and breathing; '
        + src.get('model', '')
        + " (`bcg_nodes.core.subject.simulate`, each subject's own tree)"
        + (
            f', representative P0→P1 / P0→P2 delays {src["representative_delays_ms"][0]:.1f} / '
            f'{src["representative_delays_ms"][1]:.1f} ms'
            if src.get('representative_delays_ms')
            else ''
        )
        + '. Representative waves: the onset-aligned ensemble average (period '
        f'{src["representative_period_s"]:.3f} s).',
        *_standardisation_lines(r['standardisation']),
        f'- Aorta (eq. 1): A_A = {r["parameters"]["aorta"]["area_ascending_m2"]:.2e} m², '
        f'A_D = {r["parameters"]["aorta"]["area_descending_m2"]:.2e} m² (Davis et al. 2014; '
        "the paper's ref. 40 does not print them).",
        "- Body: Table 1 values (the paper's pre-calibration nominal values are not printed, "
        'so "pre-calibration" here means Table 1); topology (the pairs of Table 1, the scale '
        'the only link to ground), force on m1, outputs x5, x2, ẍ2 (`bcg_nodes/core/body.py`). '
        'Discretised with the cubic-spline-hold modal method (0.22 % / 0.07° up to '
        '0.25·fs).',
        '- Waves: detector windows as in `bcg_nodes/core/waves.py`; amplitudes of pairs are '
        "wave-to-wave magnitudes; a single wave's amplitude is |value − value at the onset|.",
        '',
        *_beat_figure_lines(r['beat_figures']),
        '## 1. Pre-calibration presence',
        '',
        f'All primary waves (scale I, J, K; wrist J, K, L) present in '
        f'**{p["subjects_with_all_primary_waves"]}/{p["subjects"]} subjects '
        f'({p["presence_pct"]:.0f} %)**; paper: {p["paper_presence_pct"]:.0f} % (one subject '
        'missed K / K, L). Present per wave (subjects):',
        '',
        '| signal | ' + ' | '.join(['wave', 'subjects', 'beats found']) + ' |',
        '|---|---|---|---|',
    ]
    for sig, waves in p['present_in_subjects'].items():
        for w, n in waves.items():
            lines.append(
                f'| {sig} | {w} | {n}/{p["subjects"]} | '
                f'{p["found_in_beats"][sig][w]}/{p["valid_beats"]} |'
            )
    s = r['sensitivity']
    lines += [
        '',
        '## 2. Sensitivity functions (eq. 3)',
        '',
        f'**{s["headline"]["text"]}**',
        '',
        f'![sensitivity]({s["figure"]})',
        '',
        'Analytic derivatives of H_s (x5/F) and H_w (ẍ2/F) for all 17 parameters '
        '(checked against finite differences in `tests/test_sensitivity.py`). Metric '
        '(`bcg` weighting): the relative RMS change of the typical BCG waveform per unit '
        "relative change of the parameter over 0.5-25 Hz, i.e. |S| weighted by the BCG's "
        'energy spectrum |H F|²; `flat`: the unweighted band average of |S|. ' + s['note'],
        '',
        '| output | group | paper | ours (bcg) | top 3 (bcg metric) | agrees | '
        'ours (flat) | agrees |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for out_name, label in (('x5', 'scale x5'), ('a2', 'wrist ẍ2')):
        o = s[out_name]
        for g in ('mass', 'damping', 'stiffness'):
            top = ', '.join(f'{n} {v:.2f}' for n, v in o['bcg']['top3'][g])
            flat = o.get('flat', {})
            lines.append(
                f'| {label} | {g} | {o["paper"][g]} | {o["bcg"]["ours"][g]} | {top} | '
                f'{"yes" if o["bcg"]["agree"][g] else "**no**"} | '
                f'{flat.get("ours", {}).get(g, "")} | '
                f'{"yes" if flat.get("agree", {}).get(g) else "**no**"} |'
            )
    lines += [
        '',
        'Scan over c14, c5, k5 at '
        + ', '.join(f'{f:g}x' for f in s['scan_factors'])
        + ' (stand-in for the unprinted nominal values), share of combinations where the '
        "paper's pick is ours: "
        + '; '.join(
            f'{o}: '
            + ', '.join(f'{g} {v:.0%}' for g, v in s[o]['bcg']['scan_paper_pick_is_top'].items())
            for o in ('x5', 'a2')
        )
        + '.',
    ]
    td = r['time_domain']
    lines += [
        '',
        '## 3. Time-domain confirmation (every parameter ±20 %)',
        '',
        f'![time domain]({td["figure"]})',
        '',
        '| parameter | ' + ' | '.join(td['nominal']) + ' |',
        '|---|' + '---|' * len(td['nominal']),
    ]
    for prm, row in td['percent_change'].items():
        cells = [f'{_f(row["-20%"][n])} / {_f(row["+20%"][n])}' for n in td['nominal']]
        lines.append(f'| {prm} | ' + ' | '.join(cells) + ' |')
    lines += [
        '',
        '(change in % for −20 % / +20 % of the parameter; nominal values: '
        + ', '.join(f'{n} {_f(v, 2)}' for n, v in td['nominal'].items())
        + ')',
        '',
        'Largest effect per feature: '
        + ', '.join(f'{n}: {p_}' for n, p_ in td['most_influential'].items())
        + '.',
    ]
    c = r['calibration']
    lines += [
        '',
        '## 4. Calibration (eq. 4)',
        '',
        f'![calibration]({c["figure"]})',
        '',
        f'Free parameters {", ".join(c["free"])} (log-space bounds '
        + ', '.join(f'{k} {v[0]:.4g}-{v[1]:.4g}' for k, v in c['bounds'].items())
        + f'), {c["method"]}: J {c["j_before"]:.4g} → **{c["j_after"]:.4g}** in '
        f'{c["iterations"]} iterations ({c["evaluations"]} evaluations), '
        f'success = {c["success"]}. Targets: Table 2 experimental wave-to-wave '
        'amplitudes (scale µm, wrist mm/s²), on the representative beat.',
        '',
        '| parameter | before | after | ratio |',
        '|---|---|---|---|',
    ]
    for k in c['free']:
        a, b = c['params_before'][k], c['params_after'][k]
        flag = ' (at bound)' if k in c['at_bound'] else ''
        lines.append(f'| {k} | {a:.5g} | {b:.5g} | {b / a:.3f}{flag} |')
    lines += ['', '| amplitude | target | before | after |', '|---|---|---|---|']
    for k, t in c['targets'].items():
        lines.append(
            f'| {k} | {t:.4g} | {c["amplitudes_before"][k]:.4g} | {c["amplitudes_after"][k]:.4g} |'
        )
    if c['at_bound']:
        lines += [
            '',
            f'**Difference**: {", ".join(c["at_bound"])} ended at its bound: J keeps '
            'falling beyond it, so that value is set by the bound, not by the data (the '
            'paper reports calibrated values without bounds; its Table 1 has c5 = '
            '722 N·s/m).',
        ]
    t2 = r['table2']
    lines += [
        '',
        '## 5. Table 2 after calibration (mean ± SE over subjects)',
        '',
        f'![table 2]({t2["figure"]})',
        '',
        '| feature | paper experiment | paper model | ours, Table 1 | ours, calibrated |',
        '|---|---|---|---|---|',
    ]
    for n in FEATURES:
        e = t2['paper_experiment'].get(n)
        m = t2['paper_model'].get(n)
        b, a = t2['before_calibration'][n], t2['after_calibration'][n]
        cell = lambda x: f'{x[0]} ± {x[1]}' if x else ''  # noqa: E731
        lines.append(
            f'| {n} | {cell(e)} | {cell(m)} | {_f(b["mean"], 2)} ± {_f(b["se"], 2)} | '
            f'{_f(a["mean"], 2)} ± {_f(a["se"], 2)} |'
        )
    lines += [
        '',
        "Differences from the paper's model row (ours calibrated − paper): "
        + ', '.join(
            f'{n} {t2["after_calibration"][n]["mean"] - t2["paper_model"][n][0]:+.2f}'
            for n in FEATURES
            if n in t2['paper_model'] and t2['after_calibration'][n]['mean'] is not None
        )
        + '.',
    ]
    d = r['decomposition']
    lines += [
        '',
        '## 6. Decomposition (Fig. 4)',
        '',
        f'![decomposition]({d["figure"]})',
        '',
        'Superposition (total − ascending − descending, max relative): '
        + ', '.join(f'{k} {v:.1e}' for k, v in d['superposition_max_relative_error'].items())
        + '.',
        '',
        '| wave | ascending share | ours | paper | agrees |',
        '|---|---|---|---|---|',
    ]
    for k, v in d['waves'].items():
        lines.append(
            f'| {k} | {_f(v["ascending_share"], 2)} | {v["ours"]} | {v["paper"]} | '
            f'{"yes" if v["agrees"] else "**no**"} |'
        )
    pp = r['pwv_ppa']
    reach = pp['ppa'].get('reach', [math.nan, math.nan])
    ppa_steps = pp['ppa'].get('steps') or [math.nan]
    lines += [
        '',
        '## 7. PWV and PPA (Fig. 5)',
        '',
        f'![pwv ppa]({pp["figure"]})',
        '',
        'PWV: every aortic wave speed x (1 + c), c = ±10, ±20 % as in the paper. PPA: the '
        "lower body's impedance scaled until PP(P2)/PP(P0) changes by c. The tree can "
        f"move this beat's PPA only by {reach[0]:+.1%} to {reach[1]:+.1%} (a stiff "
        "aorta's amplification is bounded by its wavelength), not the paper's ±20 %, "
        f'so the PPA steps are ±{max(abs(c) for c in ppa_steps):.1%} and the slopes are '
        'per unit of the change made.',
        '',
        '| perturbation | feature | slope (unit per +100 %) | ours | paper | agrees |',
        '|---|---|---|---|---|---|',
    ]
    for which in ('pwv', 'ppa'):
        for n, v in pp[which]['slopes'].items():
            if v['paper'] is None:
                continue
            lines.append(
                f'| {which.upper()} | {n} | {_f(v["slope_per_unit"], 2)} | '
                f'{"+" if v["ours"] > 0 else "−"} | {"+" if v["paper"] > 0 else "−"} | '
                f'{"agrees" if v["agrees"] else "**disagrees**"} |'
            )
    lines += _table3_lines(r['table3'])
    lines += ['', f'Runtime {r["runtime_s"]:.0f} s.', '']
    return '\n'.join(lines)


def _physiology_lines(ph: dict[str, Any]) -> list[str]:
    sm, n = ph['summary'], ph['n']
    f = lambda d, k=2: f'{d["mean"]:.{k}f} ± {d["sd"]:.{k}f} ({d["min"]:.{k}f} to {d["max"]:.{k}f})'  # noqa: E731,E501
    lines = [
        '## 0. Pressure physiology',
        '',
        f'![physiology]({ph["figure"]})',
        '',
        "Each subject's P0, P1, P2 (the analysed, standardised waves) checked against "
        'arterial physiology; mean ± SD (min to max) over the cohort:',
        '',
        '| quantity | cohort | physiology |',
        '|---|---|---|',
        f'| mean pressure P2 − P0 (mmHg) | {f(sm["map_change_mmhg"])} | falls slightly, '
        'never rises |',
        f'| mean pressure P1 − P0 (mmHg) | {f(sm["map_p1_change_mmhg"], 3)} | ≤ 0 |',
        f'| diastolic pressure P2 − P0 (mmHg) | {f(sm["dbp_change_mmhg"])} | ≤ 0 |',
        f'| PP(P2) / PP(P0) | {f(sm["ppa"])} | 1.05-1.8, lower with age (McEniery 2005) |',
        f'| foot-to-foot delay to P1 − path / PWV (ms; %) | '
        f'{f(sm["foot_delay_error_ms"]["arch"], 1)}; '
        f'{f(sm["foot_delay_error_pct"]["arch"], 1)} % | 0 |',
        f'| foot-to-foot delay to P2 − path / PWV (ms; %) | '
        f'{f(sm["foot_delay_error_ms"]["iliac_bifurcation"], 1)}; '
        f'{f(sm["foot_delay_error_pct"]["iliac_bifurcation"], 1)} % | 0 |',
        f'| late-diastolic time constant (s) | {f(sm["diastolic_tau_s"])} | 1-2 s |',
        f'| line / exponential residual, late diastole | '
        f'{f(sm["line_over_exponential_rms"], 1)} | ≫ 1 (exponential decay) |',
        f'| aortic PWV (m/s) | {f(sm["aortic_pwv_m_s"], 1)} | 8-11 at 60-69 y |',
        f'| root to bifurcation (m) | {f(sm["outlet_distance_m"], 3)} | |',
        f'| stroke volume (ml) | {f(sm["stroke_volume_ml"], 0)} | |',
        f'| peripheral resistance (mmHg·s/ml) | {f(sm["resistance_mmhg_s_ml"])} | ~1 |',
        f'| total arterial compliance (ml/mmHg) | {f(sm["compliance_ml_mmhg"])} | ~0.7-2 |',
        '',
        'Checks (subjects passing of '
        + str(n)
        + '): '
        + '; '.join(f'{k}: {v}/{n}' for k, v in ph['checks'].items())
        + '.',
        '',
    ]
    arch = sm['foot_delay_error_ms']['arch']
    to_arch = float(np.mean([r['path_over_pwv_ms'][0] for r in ph['subjects']]))
    lines += [
        "Foot delays are measured with the project's onset detector (intersecting "
        f'tangent) at each site. The arch delay is {arch["mean"]:+.1f} ms off on '
        f"~{to_arch:.0f} ms: the root pressure's upstroke bends where the first "
        "reflections from the arch branches return, which moves the root's tangent "
        'foot later by about that much; the arch and outlet feet are not moved.',
        '',
    ]
    return lines


def _p(v: Any) -> str:
    if v is None or not math.isfinite(v):
        return '—'
    return '< 0.001' if v < 0.001 else f'{v:.3f}'


def _summary(r: dict[str, Any]) -> list[str]:
    """The headline figures, each with what it depends on."""
    st, p, t3 = r['standardisation'], r['presence'], r['table3']
    hl = r['sensitivity']['headline']
    lines = ['## Summary', '']
    if st.get('applied'):
        b, a = st['before']['p0'], st['after']['p0']
        lines.append(
            f'- BP standardised before every analysis (group representative P0): gain '
            f'{st["gain"]:.3f}, offset {st["offset_mmhg"]:+.1f} mmHg; mean / diastolic '
            f'{b["mean_mmhg"]:.1f} / {b["diastolic_mmhg"]:.1f} → {a["mean_mmhg"]:.1f} / '
            f'{a["diastolic_mmhg"]:.1f} mmHg (targets {st["target_mean_mmhg"]:g} / '
            f'{st["target_diastolic_mmhg"]:g}); systolic {b["systolic_mmhg"]:.1f} → '
            f'{a["systolic_mmhg"]:.1f} mmHg.'
        )
    else:
        lines.append('- BP **not** standardised (no targets given).')
    lines += [
        f'- Pre-calibration presence of all primary waves: {p["subjects_with_all_primary_waves"]}'
        f'/{p["subjects"]} subjects ({p["presence_pct"]:.0f} %; paper 95 %).',
        f'- Sensitivity, most critical parameters vs the paper: **{hl["bcg"]["agree"]}/'
        f'{hl["bcg"]["of"]} with the BCG-spectrum-weighted metric**, **{hl["flat"]["agree"]}/'
        f'{hl["flat"]["of"]} with the flat band average of |S|** ({hl["band_hz"][0]:g}-'
        f'{hl["band_hz"][1]:g} Hz; section 2 defines both).',
        f"- Table 3, every BP event against every wave: the paper's pairing has the highest r "
        f'for {t3["paper_pairing_best_in"]} of 6 waves, another event is better for '
        f'{t3["paper_pairing_not_best_in"]} ({t3["paper_pairing_beaten_at_p05_in"]} of them at '
        f'p < 0.05), and {t3["paper_pairing_undecidable_in"]} cannot be decided (collinear '
        'events)'
        + (
            f'; P1 and P2 onsets are collinear across subjects (r = '
            f'{t3["collinearity"]["r_p1_onset_p2_onset"]:.4f} > '
            f'{t3["collinearity"]["threshold"]:g}), so this cohort cannot tell them apart'
            if t3['collinearity']['p1_p2_onsets_collinear']
            else ''
        )
        + '.',
        '- Figures: ' + ', '.join(f'`{v}`' for v in r['figures'].values()) + '.',
        '',
    ]
    return lines


def _standardisation_lines(st: dict[str, Any]) -> list[str]:
    if not st.get('applied'):
        return [
            '- BP standardisation: **not applied** (no targets given); the analyses run on '
            'the generated levels.'
        ]
    lines = [
        f'- BP standardisation (the paper scaled its Data 1 BP so that the group-average '
        f"mean and diastolic levels match its Data 2's, printing no numbers): "
        f'`averaging.fit_standardisation` on the group representative beat, site '
        f'{st["site"].upper()}, to mean {st["target_mean_mmhg"]:g} mmHg and diastolic '
        f'{st["target_diastolic_mmhg"]:g} mmHg ({st["targets_source"]}; mean and '
        'diastolic pressure change little from the aorta to the brachial artery, which '
        'is why those two levels are matched), then `P → gain·P + offset` on every '
        f"subject's P0, P1, P2: **gain {st['gain']:.4f}, offset "
        f'{st["offset_mmhg"]:+.2f} mmHg**. Group representative levels (mmHg):',
        '',
        '| site | mean before | mean after | diastolic before | diastolic after | '
        'systolic before | systolic after |',
        '|---|---|---|---|---|---|---|',
    ]
    for site in ('p0', 'p1', 'p2'):
        b, a = st['before'][site], st['after'][site]
        lines.append(
            f'| {site.upper()} | {b["mean_mmhg"]:.2f} | {a["mean_mmhg"]:.2f} | '
            f'{b["diastolic_mmhg"]:.2f} | {a["diastolic_mmhg"]:.2f} | '
            f'{b["systolic_mmhg"]:.2f} | {a["systolic_mmhg"]:.2f} |'
        )
    return lines + [
        '',
        'The model (eq. 1, the body filter) is linear in pressure and the offset only '
        'shifts the static force, so every BCG amplitude before calibration scales by '
        'the gain and no timing changes; the calibration (section 4) has to make up '
        'the amplitude difference to the Table 2 targets.',
        '',
    ]


def _beat_figure_lines(bf: dict[str, Any]) -> list[str]:
    def marks(d: dict[str, Any], unit: str) -> str:
        return ', '.join(
            f'{k} {v["time_ms"]:.0f} ms ({v["value"]:.3g} {unit})' if v else f'{k} not found'
            for k, v in d.items()
        )

    return [
        '## Figures 2 and 3: the representative beat',
        '',
        'The standardised group representative beat through the calibrated model '
        f'(steady state, period {bf["beat_period_s"] * 1e3:.0f} ms); time from the P0 foot.',
        '',
        f'![pressures and force]({bf["fig2"]})',
        '',
        f'Force waves: {marks(bf["force_waves_N"], "N")}.',
        '',
        f'![scale and wrist BCG]({bf["fig3"]})',
        '',
        f'Scale: {marks(bf["scale_waves_um"], "µm")}. Wrist: '
        f'{marks(bf["wrist_waves_mm_s2"], "mm/s²")}.',
        '',
    ]


def _table3_lines(t3: dict[str, Any]) -> list[str]:
    col = t3['collinearity']
    lines = [
        '',
        '## 8. Table 3: BP events and BCG waves',
        '',
        "The paper's pairings (per subject the mean over its valid beats, then across "
        f'{t3["subjects"]} subjects):',
        '',
        '| BP event → wave | wave − event (ms), mean ± SD over subjects | r (event vs '
        'wave time, across subjects) |',
        '|---|---|---|',
    ]
    for k, v in t3['pairs'].items():
        lines.append(
            f'| {k} | {_f(v["wave_minus_event_ms_mean"])} ± {_f(v["sd_ms"])} | '
            f'{_f(v["r_event_vs_wave_time"], 2)} |'
        )
    ev = t3['events']
    lines += [
        '',
        'Every event against every wave: r across subjects (event time vs wave time '
        'after the P0 foot) / SD of wave − event (ms); **bold** = highest r; '
        "(paper) marks the paper's pairing. Runner-up: the best event not collinear "
        "with the best one; margin = r best − r runner-up; p: Williams' test of the two "
        'dependent correlations (they share the wave), two-sided.',
        '',
        '| wave | ' + ' | '.join(ev) + ' | best (r) | runner-up | margin | '
        "p, best vs runner-up | p, best vs paper's | best (SD) | paper's pairing best? |",
        '|---|' + '---|' * (len(ev) + 7),
    ]
    for w, b in t3['best'].items():
        cells = []
        for e in ev:
            m = t3['matrix'][w][e]
            c = f'{_f(m["r_event_vs_wave_time"], 3)} / {_f(m["sd_ms"])}'
            c = f'**{c}**' if e == b.get('best') else c
            cells.append(c + (' (paper)' if e == b['paper_event'] else ''))
        verdict = {True: 'yes', False: '**no**', None: 'cannot tell'}[b.get('paper_is_best')]
        best = b.get('best') or '—'
        if b.get('collinear_with_best'):
            best += ' = ' + ' = '.join(b['collinear_with_best']) + ' (collinear)'
        lines.append(
            f'| {w} | ' + ' | '.join(cells) + f' | {best} | {b.get("second") or "—"} | '
            f'{_f(b.get("r_margin"), 3)} | {_p(b.get("p_vs_second"))} | '
            f'{_p(b.get("p_vs_paper"))} | {b.get("by_sd") or "—"} | {verdict} |'
        )
    lines += [
        '',
        'Event times after the P0 foot (ms, mean ± SD over subjects): '
        + ', '.join(f'{e} {_f(v["mean"])} ± {_f(v["sd"])}' for e, v in t3['event_times_ms'].items())
        + '.',
        '',
        'Correlation between the events across subjects: '
        + '; '.join(
            f'{a}–{b} {_f(t3["event_correlation"][a][b], 3)}'
            for i, a in enumerate(ev)
            for b in ev[i + 1 :]
        )
        + '.',
        '',
    ]
    if col['p1_p2_onsets_collinear']:
        lines.append(
            f'**Collinear events**: the P1 and P2 onsets correlate at r = '
            f'{col["r_p1_onset_p2_onset"]:.4f} (> {col["threshold"]:g}) across subjects, so '
            'every wave correlates with both equally and the r columns cannot say which of the '
            "two drives it (this happens when every subject's P1 and P2 delays are its path "
            'lengths / one PWV, with the same path lengths for all). The SD of wave − event '
            'still differs (it is smallest for the event whose delay the wave follows one to '
            'one), but that does not separate cause from correlate either.'
        )
    elif col['collinear_pairs']:
        lines.append(
            '**Collinear events** (|r| > '
            f'{col["threshold"]:g}): '
            + '; '.join(f'{a}–{b} r = {rv:.4f}' for a, b, rv in col['collinear_pairs'])
            + ': the table cannot tell these apart.'
        )
    else:
        lines.append(
            f'No two events are collinear across subjects (all |r| ≤ '
            f'{col["threshold"]:g}), so the ranking can tell them apart.'
        )
    n_best = t3['paper_pairing_best_in']
    lines += [
        '',
        f"**Is the paper's pairing the best one?** It has the highest r for {n_best} "
        f'of 6 waves; another event has a higher r for {t3["paper_pairing_not_best_in"]} '
        f'({t3["paper_pairing_beaten_at_p05_in"]} of them at p < 0.05, '
        f'{t3["subjects"]} subjects); undecidable (collinear events) for '
        f'{t3["paper_pairing_undecidable_in"]}. Per wave:',
        '',
    ]
    for w, b in t3['best'].items():
        lines.append(
            f'- {w}: {b["verdict"]} (r {_f(b.get("r_best"), 3)} for {b.get("best")}'
            f", paper's {b['paper_event']} {_f(b.get('r_paper'), 3)})."
        )
    return lines
