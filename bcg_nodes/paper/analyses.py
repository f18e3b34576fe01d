"""The paper's analyses, each a function of a :class:`~bcg_nodes.paper.study.Study`.

In the paper's order: 0. the pressure waves against arterial physiology
(:func:`physiology`), 1. pre-calibration presence of the primary waves (:func:`presence`),
2. sensitivity functions, eq. 3 (:func:`sensitivity`), 3. every body parameter +-20 % in
the time domain (:func:`time_domain`), 4. calibration, eq. 4 (:func:`calibration`), 5.
Table 2 (:func:`table2`), Figs. 2-3 (:func:`beat_figures`), 6. the Fig. 4 decomposition
(:func:`decomposition`), 7. the Fig. 5 PWV / PPA perturbations (:func:`pwv_ppa`) and 8.
Table 3, every BP event against every BCG wave (:func:`table3`, with Williams' t for
dependent correlations, Steiger 1980). Each returns a JSON-ready dict of numbers, beside
the paper's where it states them (:data:`~bcg_nodes.paper.reference.PAPER`); the figures
are drawn by :mod:`bcg_nodes.paper.figures` into ``out``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bcg_nodes import plots
from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.onsets import detect_onsets
from bcg_nodes.core.perturbation import perturb, ppa_reach
from bcg_nodes.core.pipeline import ModelParams, Simulation, run_model
from bcg_nodes.core.stats import mean_se, summarise_beats, summarise_subjects
from bcg_nodes.core.streaming import simulate as body_response
from bcg_nodes.core.units import pa_to_mmhg
from bcg_nodes.paper import figures
from bcg_nodes.paper.reference import FEATURES, PAPER, feature
from bcg_nodes.paper.study import Study, cohort_records, steady_beat
from bcg_nodes.plots import plot_limb_bcg, plot_pressures_and_force, plot_table2

__all__ = [
    'COLLINEAR_R',
    'SENSITIVITY_METRICS',
    'T3_EVENTS',
    'T3_WAVES',
    'beat_figures',
    'calibration',
    'decomposition',
    'physiology',
    'presence',
    'pwv_ppa',
    'sensitivity',
    'sensitivity_headline',
    'table2',
    'table3',
    'time_domain',
    'williams_t',
]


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
    figures.plot_physiology(
        out / 'physiology.png',
        pwv=col('aortic_pwv_m_s'),
        ppa=ppa,
        path_over_pwv_ms=(col('path_over_pwv_ms', 0), col('path_over_pwv_ms', 1)),
        foot_delay_ms=(col('foot_delay_ms', 0), col('foot_delay_ms', 1)),
        map_change_mmhg=col('map_change_mmhg'),
        dbp_change_mmhg=col('dbp_change_mmhg'),
    )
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
    plots.plot_sensitivities(study.params.body, out / 'sensitivity.png')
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
    figures.plot_time_domain(out / 'time_domain.png', rows, names, change)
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
    plots.plot_convergence(result, out / 'calibration.png')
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
    figures.plot_decomposition(out / 'decomposition.png', parts, onset, fs, rec.duration)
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

    Both are changes of the representative beat's arterial tree
    (`bcg_nodes.core.perturbation.perturb`): PWV x (1 + c) scales every aortic wave speed;
    PPA x (1 + c) scales the lower body's impedance until PP(P2) / PP(P0) is (1 + c) times
    the nominal. The PWV steps are the paper's (+-20 %). A stiff aorta cannot amplify P2 by
    +-20 % (`bcg_nodes.core.perturbation.ppa_reach`), so the PPA steps are the paper's
    scaled into 90 % of the reach and the slopes are per unit of the PPA change actually
    made; the reach is reported.
    """
    names = sorted(
        set(PAPER['pwv']) | set(PAPER['ppa']) | set(FEATURES) - {'force I-J ms', 'force J-K ms'}
    )
    out_rows: dict[str, Any] = {}
    reach = ppa_reach(study.representative)
    top = max(abs(c) for c in steps) or 1.0
    scale = min(1.0, 0.9 * min(-reach[0], reach[1]) / top) if reach[0] < 0 < reach[1] else 0.0
    for which in ('pwv', 'ppa'):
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
        slopes = {
            n: float(np.polyfit(used, v, 1)[0]) if np.all(np.isfinite(v)) else math.nan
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
    figures.plot_pwv_ppa(out / 'pwv_ppa.png', out_rows)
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
