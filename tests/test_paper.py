"""bcg paper: every analysis runs and the report puts each result beside the paper's."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import bcg

from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.units import pa_to_mmhg
from bcg_nodes.paper.analyses import COLLINEAR_R, SENSITIVITY_METRICS, table3, williams_t
from bcg_nodes.paper.reference import PAPER
from bcg_nodes.paper.reproduce import N_STEPS
from bcg_nodes.paper.study import TARGET_DIASTOLIC_MMHG, TARGET_MEAN_MMHG, Study, make_study
from bcg_nodes.runtime import jsonable

TARGET_MAP, TARGET_DBP = 90.0, 72.0  # not the defaults: the CLI must pass them through
N_SUBJECTS = 5
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
FIGURES = (
    'physiology.png',
    'sensitivity.png',
    'time_domain.png',
    'calibration.png',
    'decomposition.png',
    'pwv_ppa.png',
    'table2.png',
    'fig2_pressures_force.png',
    'fig3_limb_bcg.png',
)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('paper')
    done = bcg(
        'paper',
        '--out',
        out,
        '--subjects',
        N_SUBJECTS,
        '--duration',
        '12',
        '--target-map-mmhg',
        TARGET_MAP,
        '--target-dbp-mmhg',
        TARGET_DBP,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return out, done


@pytest.fixture(scope='module')
def results(run):
    return json.loads((run[0] / 'results.json').read_text())


@pytest.fixture(scope='module')
def small_study():
    return make_study(N_SUBJECTS, duration=10.0)


@pytest.mark.cli
@pytest.mark.slow
def test_outputs_and_progress(run):
    out, done = run
    for name in ('report.md', 'results.json', *FIGURES):
        assert (out / name).stat().st_size > 1000, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG_MAGIC, name
    assert all(f'[{i}/{N_STEPS}]' in done.stderr for i in range(0, N_STEPS + 1))


@pytest.mark.cli
@pytest.mark.slow
def test_figures_are_referenced(run, results):
    out, _ = run
    text = (out / 'report.md').read_text()
    assert set(results['figures'].values()) == set(FIGURES)
    for name in FIGURES:
        assert f']({name})' in text, name
    bf = results['beat_figures']
    assert set(bf['force_waves_N']) == {'I', 'J', 'K'}
    assert set(bf['scale_waves_um']) == {'I', 'J', 'K'}
    assert set(bf['wrist_waves_mm_s2']) == {'J', 'K', 'L'}
    assert results['table2']['figure'] == 'table2.png'


@pytest.mark.cli
@pytest.mark.slow
def test_results_cover_every_analysis(results):
    r = results
    for key in (
        'presence',
        'sensitivity',
        'time_domain',
        'calibration',
        'table2',
        'decomposition',
        'pwv_ppa',
        'table3',
        'bp_source',
        'parameters',
        'standardisation',
        'beat_figures',
        'figures',
    ):
        assert key in r, key
    assert r['presence']['subjects'] == N_SUBJECTS
    assert set(r['time_domain']['percent_change']) == set(BodyParams.names())
    assert r['calibration']['j_after'] <= r['calibration']['j_before']
    assert max(r['decomposition']['superposition_max_relative_error'].values()) < 1e-12
    for which in ('pwv', 'ppa'):
        stated = {n: v for n, v in r['pwv_ppa'][which]['slopes'].items() if v['paper'] is not None}
        assert set(stated) == set(PAPER[which])
        assert all(isinstance(v['agrees'], bool) for v in stated.values())
    assert len(r['table3']['pairs']) == 6
    t2 = r['table2']['after_calibration']
    assert 0.03 < t2['scale I-J ms']['mean'] / 1e3 < 0.12


# --- standardisation --------------------------------------------------------------------------


@pytest.mark.cli
@pytest.mark.slow
def test_standardised_representative_hits_the_cli_targets(run, results):
    st = results['standardisation']
    assert st['applied'] and st['site'] == 'p0'
    assert (st['target_mean_mmhg'], st['target_diastolic_mmhg']) == (TARGET_MAP, TARGET_DBP)
    after, before = st['after']['p0'], st['before']['p0']
    assert after['mean_mmhg'] == pytest.approx(TARGET_MAP, abs=0.1)
    assert after['diastolic_mmhg'] == pytest.approx(TARGET_DBP, abs=0.1)
    # the affine map reproduces the reported levels from the ones before
    for level in ('mean_mmhg', 'diastolic_mmhg', 'systolic_mmhg'):
        assert st['gain'] * before[level] + st['offset_mmhg'] == pytest.approx(
            after[level], abs=0.05
        )
    text = (run[0] / 'report.md').read_text()
    assert f'gain {st["gain"]:.4f}, offset {st["offset_mmhg"]:+.2f} mmHg' in text
    assert f'to mean {TARGET_MAP:g} mmHg and diastolic {TARGET_DBP:g} mmHg' in text


@pytest.mark.unit
@pytest.mark.slow
def test_make_study_standardises_every_subject():
    raw = make_study(3, duration=8.0, target_mean_mmhg=None)
    std = make_study(3, duration=8.0, target_mean_mmhg=95.0, target_diastolic_mmhg=65.0)
    assert raw.standardisation is None and not raw.standardisation_info['applied']
    g, off = std.standardisation.gain, std.standardisation.offset
    assert g > 0 and not math.isclose(g, 1.0, abs_tol=1e-3)
    for w_raw, w in zip(raw.waves, std.waves):
        for site in ('p0', 'p1', 'p2'):
            np.testing.assert_allclose(
                getattr(w, site), g * getattr(w_raw, site) + off, rtol=0, atol=1e-6
            )
    p0 = std.representative.p0  # recomputed from the standardised subjects
    assert pa_to_mmhg(float(p0.mean())) == pytest.approx(95.0, abs=0.1)
    assert pa_to_mmhg(float(p0.min())) == pytest.approx(65.0, abs=0.1)
    assert std.raw_representative is not None
    assert pa_to_mmhg(float(std.raw_representative.p0.mean())) == pytest.approx(
        std.standardisation_info['before']['p0']['mean_mmhg'], abs=1e-9
    )


@pytest.mark.unit
def test_default_targets_are_young_adult_levels():
    defaults = make_study.__kwdefaults__
    assert defaults['target_mean_mmhg'] == TARGET_MEAN_MMHG
    assert defaults['target_diastolic_mmhg'] == TARGET_DIASTOLIC_MMHG
    assert 80 <= TARGET_MEAN_MMHG <= 95 and 60 <= TARGET_DIASTOLIC_MMHG <= 80
    assert 'ccNexfin' in make_study.__doc__ and 'brachial' in make_study.__doc__


# --- Table 3 -------------------------------------------------------------------------------


def _check_table3(t3: dict) -> None:
    events, waves = t3['events'], t3['waves']
    assert set(events) >= {'P1 onset', 'P2 onset', 'P2 systole'}
    assert len(waves) == 6
    for w in waves:
        for e in events:
            cell = t3['matrix'][w][e]
            for key in ('r_event_vs_wave_time', 'sd_ms', 'wave_minus_event_ms_mean'):
                assert cell[key] is not None and math.isfinite(cell[key]), (w, e, key)
            assert -1.0 <= cell['r_event_vs_wave_time'] <= 1.0
            assert cell['subjects'] >= 3
        b = t3['best'][w]
        assert b['best'] in events and b['by_sd'] in events
        rs = [t3['matrix'][w][e]['r_event_vs_wave_time'] for e in events]
        assert b['r_best'] == max(rs)
        assert math.isfinite(b['r_margin']) and b['r_margin'] >= 0
        assert b['second'] in events and b['second'] not in (b['best'], *b['collinear_with_best'])
        assert b['paper_is_best'] in (True, False, None)
    paper_event = {x: e for e, xs in PAPER['table3'].items() for x in xs}
    assert {w: t3['best'][w]['paper_event'] for w in waves} == paper_event
    for k, v in t3['pairs'].items():  # the old keys are the paper's cells
        e, w = k.split(' - ')
        assert v == t3['matrix'][w][e]
    col = t3['collinearity']
    p1, p2 = (np.asarray(t3['per_subject_event_ms'][e], float) for e in ('P1 onset', 'P2 onset'))
    r = float(np.corrcoef(p1, p2)[0, 1])
    assert col['r_p1_onset_p2_onset'] == pytest.approx(r, abs=1e-9)
    assert col['p1_p2_onsets_collinear'] == (abs(r) > COLLINEAR_R)
    assert (
        sum(
            t3[k]
            for k in (
                'paper_pairing_best_in',
                'paper_pairing_not_best_in',
                'paper_pairing_undecidable_in',
            )
        )
        == 6
    )


@pytest.mark.cli
@pytest.mark.slow
def test_table3_every_event_against_every_wave(run, results):
    t3 = results['table3']
    _check_table3(t3)
    text = (run[0] / 'report.md').read_text()
    assert "Is the paper's pairing the best one?" in text
    if t3['collinearity']['p1_p2_onsets_collinear']:
        assert '**Collinear events**: the P1 and P2 onsets' in text


@pytest.mark.unit
def test_table3_tells_decorrelated_events_apart(small_study):
    """P2 shifted by its own delay per subject (as when outlet distances / PWVs differ):
    the P1 and P2 onsets are then no longer collinear and the table says so."""
    extra_ms = [0.0, 14.0, 4.0, 18.0, 9.0]
    study = small_study
    shifted = []
    for w, d in zip(study.waves, extra_ms):
        k = int(round(d * 1e-3 * w.fs))
        p2 = np.concatenate([np.full(k, w.p2[0]), w.p2[: w.p2.size - k]])
        shifted.append(w.replace(p2=p2))
    base = table3(study, Path('.'), study.params)
    moved = table3(
        Study(study.fs, study.subjects, shifted, study.representative),
        Path('.'),
        study.params,
    )
    _check_table3(jsonable(moved))
    dp2 = np.asarray(moved['per_subject_event_ms']['P2 onset']) - np.asarray(
        base['per_subject_event_ms']['P2 onset']
    )
    np.testing.assert_allclose(dp2, extra_ms, atol=2.5)  # detected feet moved with P2
    np.testing.assert_allclose(
        moved['per_subject_event_ms']['P1 onset'],
        base['per_subject_event_ms']['P1 onset'],
        atol=1e-9,
    )
    assert abs(moved['collinearity']['r_p1_onset_p2_onset']) < COLLINEAR_R
    assert moved['collinearity']['p1_p2_onsets_collinear'] is False
    for b in moved['best'].values():  # no wave may call the two onsets tied now
        assert not {'P1 onset', 'P2 onset'} <= {b['best'], *b['collinear_with_best']}


@pytest.mark.unit
def test_williams_t():
    t, p = williams_t(0.6, 0.6, 0.3, 20)
    assert t == 0.0 and p == pytest.approx(1.0)
    t1, p1 = williams_t(0.9, 0.5, 0.4, 20)
    t2, p2 = williams_t(0.5, 0.9, 0.4, 20)
    assert t1 > 0 and t1 == pytest.approx(-t2) and p1 == pytest.approx(p2) and p1 < 0.01
    assert williams_t(0.9, 0.5, 0.4, 200)[1] < p1  # more subjects, smaller p
    assert math.isnan(williams_t(0.9, 0.5, 0.4, 3)[0])


# --- sensitivity headline and report ---------------------------------------------------------


@pytest.mark.cli
@pytest.mark.slow
def test_sensitivity_headline_names_both_metrics(run, results):
    s = results['sensitivity']
    hl = s['headline']
    for metric in ('bcg', 'flat'):
        agree = sum(
            s[o][metric]['agree'][g] for o in ('x5', 'a2') for g in ('mass', 'damping', 'stiffness')
        )
        assert hl[metric]['agree'] == agree and hl[metric]['of'] == 6
        assert hl[metric]['metric'] == SENSITIVITY_METRICS[metric]
    text = (run[0] / 'report.md').read_text()
    summary = text.split('## Summary', 1)[1].split('\n## ', 1)[0]
    assert (
        f'{hl["bcg"]["agree"]}/6 with the BCG-spectrum-weighted metric' in summary
        and f'{hl["flat"]["agree"]}/6 with the flat band average' in summary
    )
    assert hl['text'] in text


@pytest.mark.cli
@pytest.mark.slow
def test_report_names_paper_values_and_differences(run):
    out, _ = run
    text = (out / 'report.md').read_text()
    for heading in (
        '## Summary',
        '## Figures 2 and 3',
        '## 1. Pre-calibration presence',
        '## 2. Sensitivity',
        '## 3. Time-domain',
        '## 4. Calibration',
        '## 5. Table 2',
        '## 6. Decomposition',
        '## 7. PWV and PPA',
        '## 8. Table 3',
    ):
        assert heading in text
    assert 'paper: 95 %' in text and '88 ± 2' in text and '70 ± 3' in text
    assert 'Differences from the paper' in text and 'generated' in text
    assert '| scale x5 | mass | m2 |' in text
