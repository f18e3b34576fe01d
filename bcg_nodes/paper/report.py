"""The markdown report of the paper's analyses: every result beside the paper's.

:func:`report` turns the results of :func:`bcg_nodes.paper.reproduce.run` (a dict of the
:mod:`bcg_nodes.paper.analyses` results, JSON-ready) into ``report.md``: a summary of the
headline figures with what each depends on, then one section per analysis in the paper's
order, differences from the paper named with numbers, the figures linked by file name.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bcg_nodes.paper.reference import FEATURES, feature_label

__all__ = ['report']


def report(r: dict[str, Any]) -> str:
    """The markdown report of :func:`bcg_nodes.paper.reproduce.run`'s results."""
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
            f'| {feature_label(n)} | {cell(e)} | {cell(m)} | '
            f'{_f(b["mean"], 2)} ± {_f(b["se"], 2)} | '
            f'{_f(a["mean"], 2)} ± {_f(a["se"], 2)} |'
        )
    lines += [
        '',
        "Differences from the paper's model row (ours calibrated − paper): "
        + ', '.join(
            f'{feature_label(n)} '
            f'{t2["after_calibration"][n]["mean"] - t2["paper_model"][n][0]:+.2f}'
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


def _f(v: Any, digits: int = 1) -> str:
    """``v`` with ``digits`` decimals, or a dash for None / NaN."""
    return (
        '—' if v is None or (isinstance(v, float) and not math.isfinite(v)) else f'{v:.{digits}f}'
    )


def _p(v: Any) -> str:
    """A p value to 3 decimals ('< 0.001' below), or a dash for None / NaN."""
    if v is None or not math.isfinite(v):
        return '—'
    return '< 0.001' if v < 0.001 else f'{v:.3f}'
