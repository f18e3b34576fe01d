"""``bcg estimate``: a shipped sample bag's per-beat BP features through the estimator core
(JSON, CSV, a calibration reading), the forms and their usage errors, and ``bcg estimate
evaluate`` on a held-out split and with ``--quick`` (report files, JSON)."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

from tests.helpers import ROOT, bcg

SAMPLE = ROOT / 'bags' / 'representative'
TINY = ROOT / 'tests' / 'data' / 'bp' / 'tiny.npz'


def _one_line(res: subprocess.CompletedProcess, code: int, *says: str) -> str:
    """The one stderr line of a refused command."""
    assert 'Traceback' not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert res.returncode == code, (res.returncode, res.stderr)
    for s in says:
        assert s in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope='module')
def model(tmp_path_factory) -> Path:
    """Ridge bundles trained by ``bcg estimate train`` on the small cohort of tests/data."""
    out = tmp_path_factory.mktemp('model') / 'model.json'
    done = bcg('estimate', 'train', TINY, '--out', out, timeout=300)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.cli
def test_estimate_bag_json_one_line_per_beat_then_the_summary(model, tmp_path):
    feats = bcg('features', SAMPLE, '--json', timeout=300)
    n_beats = sum(1 for line in feats.stdout.splitlines() if line.startswith('{"beat"'))
    done = bcg(
        'estimate', SAMPLE, '--model', model, '--reading', 't=30,sbp=118,dbp=64,unit=mmHg',
        '--json', '--csv', tmp_path / 'est.csv', timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    beats = [x['estimate'] for x in lines[:-1]]
    summary = lines[-1]['summary']
    assert len(beats) == n_beats == summary['beats'] > 100  # the beats bcg features gives
    assert summary['source'] == 'limb BCG simulated from BP'
    # the reading is applied once the beats pass t + window/2 = 40 s: uncalibrated before
    before = [b for b in beats if b['onset_time'] < 40.0]
    after = [b for b in beats if b['onset_time'] > 41.0]
    assert before and after
    assert all(not b['dbp']['valid'] for b in before)
    assert {b['dbp']['reason'] for b in before} == {'not in the waves: needs a cuff reading'}
    dbp = [b['dbp']['value'] for b in after if b['dbp']['valid']]
    assert dbp and all(v == pytest.approx(64 * 133.322, rel=1e-3) for v in dbp)
    for b in after:
        if b['sbp']['valid']:
            assert b['sbp']['value'] == pytest.approx(b['dbp']['value'] + b['pp']['value'])
            assert b['pp']['calibrated']
    pwv = [b['pwv']['value'] for b in beats if b['pwv']['valid']]
    assert len(pwv) == summary['estimates']['pwv']['valid'] > 0
    assert 3.0 < sum(pwv) / len(pwv) < 20.0  # m/s
    assert 'calibration' in summary and 'pp' in summary['calibration']
    rows = list(csv.DictReader(open(tmp_path / 'est.csv')))
    assert len(rows) == n_beats
    assert float(rows[0]['pwv_m_s']) == pytest.approx(beats[0]['pwv']['value'], rel=1e-5)
    assert {'ptt_ms', 'pp_mmhg', 'sbp_mmhg', 'pwv_sd_m_s', 'dbp_calibrated'} <= set(rows[0])
    assert 'wrote' in done.stderr  # stdout is JSON only


@pytest.mark.cli
def test_estimate_bag_table_and_figure(model, tmp_path):
    png = tmp_path / 'est.png'
    done = bcg('estimate', SAMPLE, '--model', model, '--sensor', 'both', '--png', png)
    assert done.returncode == 0, done.stderr
    assert 'ridge estimator, both sensor' in done.stdout
    assert 'PWV (m/s)' in done.stdout and 'PP (mmHg)' in done.stdout
    assert png.stat().st_size > 10_000
    again = bcg('estimate', SAMPLE, '--model', model, '--png', png)
    _one_line(again, 1, 'already exists', '--overwrite')


@pytest.mark.cli
def test_estimate_measured_beats_as_features_measured_gives_them(model):
    bag = ROOT / 'tests' / 'data' / 'compare' / 'measured_like'
    feats = bcg('features', bag, '--measured', '--json', timeout=300)
    beats = [json.loads(x)['beat'] for x in feats.stdout.splitlines() if x.startswith('{"beat"')]
    done = bcg('estimate', bag, '--measured', '--model', model, '--sensor', 'scale', '--json')
    assert done.returncode == 0, done.stderr
    lines = [json.loads(x) for x in done.stdout.splitlines()]
    est, summary = [x['estimate'] for x in lines[:-1]], lines[-1]['summary']
    assert summary['source'].startswith('measured BCG, beats on ')
    assert [e['beat_index'] for e in est] == [b['beat_index'] for b in beats]
    for e, b in zip(est, beats):
        assert e['valid'] <= b['valid']  # an invalid beat gives no estimate
        if not b['valid']:
            assert e['invalid_reason'] == f'beat invalid: {b["invalid_reason"]}'


@pytest.mark.cli
@pytest.mark.parametrize(
    'args, code, says',
    [
        ((), 2, 'required'),
        (('evaluate',), 2, '--test'),
        (('evaluate', '--quick', '--train', TINY), 2, '--quick'),
        (('evaluate', '--estimators', 'ridge,cuff'), 2, '--estimators ridge,cuff'),
        ((SAMPLE, '--csv', '-', '--json'), 2, '--csv -'),
        ((SAMPLE, '--estimator', 'model', '--model', 'x.json'), 2, '--model'),
        (('no_such_bag',), 1, 'no_such_bag'),
        ((SAMPLE, '--reading', 't=30,sbp=120'), 1, 'unit'),
        ((SAMPLE, '--model', ROOT / 'tests' / 'data' / 'README.md'), 1, 'not JSON'),
        ((SAMPLE, '--model', TINY), 1, 'not UTF-8 text'),
        (('evaluate', '--test', f'x={SAMPLE}'), 1, 'BP dataset'),
        ((SAMPLE, '--param', 'k5=900e3'), 2, '--param'),
        ((SAMPLE, '--estimator', 'model', '--param', 'k5=-1'), 1, 'k5'),
    ],
    ids=[
        'no-form',
        'evaluate-nothing',
        'quick-and-train',
        'unknown-estimator',
        'two-stdouts',
        'model-file-for-model',
        'missing-bag',
        'reading-without-unit',
        'text-not-a-model',
        'binary-not-a-model',
        'not-a-dataset',
        'body-for-ridge',
        'negative-body-parameter',
    ],
)
def test_errors(args, code, says):
    res = bcg('estimate', *args, timeout=120)
    if code == 2 and not args:  # argparse: usage, then the error line
        assert res.returncode == 2 and says in res.stderr, res.stderr
        return
    _one_line(res, code, says)


@pytest.mark.cli
@pytest.mark.slow
def test_evaluate_a_held_out_split_json(tmp_path):
    """--train alone: a quarter of its subjects held out; ridge only; the MIMIC beats."""
    done = bcg(
        'estimate', 'evaluate', '--train', TINY, '--estimators', 'ridge', '--mimic',
        '--out', tmp_path, '--json', timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report['setup']['split'].endswith('6 subjects to train, 2 held out')
    entry = report['evaluation']['tests']['held-out split']
    assert entry['subjects'] == 2
    assert set(entry['ridge']) == {'scale', 'wrist', 'both'}
    mimic = report['mimic']['tests']['MIMIC real BP (moderate-SNR white noise)']
    assert mimic['subjects'] == 6 and mimic['valid_beats'] > 1000  # 6 bodies x 300 s
    pwv = mimic['ridge']['wrist']['modes']['population']['pwv']
    assert pwv['n'] > 100 and pwv['n_subjects'] >= 4
    names = {f.name for f in tmp_path.iterdir()}
    assert {'eval-bp.json', 'eval-bp.txt', 'eval-bp-mimic-trace.png'} <= names
    assert 'eval-bp-mimic-ba-ridge-population.png' in names
    assert json.loads((tmp_path / 'eval-bp.json').read_text())['targets'] == report['targets']
    assert 'SIMULATED' in (tmp_path / 'eval-bp.txt').read_text()


@pytest.mark.cli
@pytest.mark.slow
def test_evaluate_quick_json(tmp_path):
    done = bcg('estimate', 'evaluate', '--quick', '--out', tmp_path, '--json', timeout=900)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    ev = report['evaluation']
    assert set(ev['tests']) == {'moderate', 'noisy'}
    moderate = ev['tests']['moderate']
    assert moderate['subjects'] == 3  # the held-out cohort, not the 8 trained on
    for est in ('ridge', 'model'):
        assert set(moderate[est]) == {'scale', 'wrist', 'both'}
        for res in moderate[est].values():
            assert set(res['modes']) == {'population', 'one_reading', 'two_readings'}
            assert res['modes']['population']['dbp']['reason'].startswith('not in the waves')
    speed = ev['model_speed']['moderate']['wrist']
    assert speed['ensembles'] > 0 and speed['ensembles_per_s'] > 0
    assert {t['target'] for t in report['targets']} == {
        'PWV r >= 0.9',
        'PWV MAE <= 0.5 m/s',
        'PP MAE <= 5 mmHg',
        'within-person PWV trend r >= 0.9',
    }
    assert {r['data'] for r in report['literature']} == {'real people'}
    assert set(report['identifiability']['numbers']) == {'scale', 'wrist', 'both'}
    names = {f.name for f in tmp_path.iterdir()}
    assert {'eval-bp.json', 'eval-bp.txt', 'eval-bp-ba-ridge-one_reading.png'} <= names
    again = bcg('estimate', 'evaluate', '--quick', '--out', tmp_path, timeout=120)
    _one_line(again, 1, 'already exists', '--overwrite')
