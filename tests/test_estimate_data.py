"""``bcg estimate simulate`` / ``bcg estimate train`` (bcg_nodes.cli.estimate_data) and the
shipped BP model (bcg_nodes/models/bp_ridge.json).

Tiny cohorts (2-3 subjects, one segment of 8-10 s) through the real command: the .npz reads
back with what the summary says, the data depend on the seed and not on the worker count, an
existing output is refused without --overwrite, bad values are refused in one line; the
trained JSON loads as one bundle per sensor; the shipped model names its cohort and a model
retrained with the same code has its structure.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import bcg, one_error_line

from bcg_nodes.core import bp_estimator
from bcg_nodes.core.bp_dataset import BpDataset

pytestmark = pytest.mark.cli

TINY = ('--segments', 1, '--segment-s', 10)


def _simulate(out, *extra) -> dict:
    done = bcg('estimate', 'simulate', *TINY, '--out', out, '--json', *extra)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)  # --json: stdout is the JSON and nothing else


@pytest.fixture(scope='module')
def cohort(tmp_path_factory) -> tuple:
    """3 subjects, moderate noise, seed 7, two workers: (path, --json summary, stderr)."""
    out = tmp_path_factory.mktemp('cohort') / 'tiny.npz'
    done = bcg(
        'estimate',
        'simulate',
        *TINY,
        '--subjects',
        3,
        '--seed',
        7,
        '--workers',
        2,
        '--out',
        out,
        '--json',
    )
    assert done.returncode == 0, done.stderr
    return out, json.loads(done.stdout), done.stderr


def test_simulate_writes_a_dataset_that_reads_back(cohort) -> None:
    out, summary, stderr = cohort
    ds = BpDataset.load(out)
    assert summary['subjects'] == len(ds.draws) == 3
    assert summary['beats'] == ds.n_beats > 3 * 5  # >= 5 beats in 10 s at >= 45 bpm
    assert summary['valid_beats'] == int(ds.valid.sum()) > 0
    assert set(ds.subject_id.tolist()) == {0, 1, 2}
    assert ds.spec['segment_s'] == 10.0 and ds.spec['interventions']['n_segments'] == 1
    assert ds.spec['run'] == {'subjects': 3, 'noise': 'moderate', 'seed': 7}
    assert 'heart_rate_bpm' in ds.spec['cohort']  # the population, not overwritten
    assert summary['speed']['workers'] == 2 and summary['speed']['subjects_per_s'] > 0
    assert '3/3 subjects' in stderr and 'subjects/s' in stderr and 'ETA' in stderr
    assert f'wrote {out}' in stderr
    assert not list(out.parent.glob('.*')), 'a temporary sibling was left behind'


def test_the_seed_alone_makes_the_data(cohort, tmp_path) -> None:
    """Workers 1 against the fixture's 2, same seed: the same beats; another seed: others."""
    _, summary, _ = cohort
    one = tmp_path / 'one.npz'
    again = _simulate(one, '--subjects', 3, '--seed', 7, '--workers', 1)
    assert again['speed']['workers'] == 1
    a, b = BpDataset.load(cohort[0]), BpDataset.load(one)
    assert a.n_beats == b.n_beats
    np.testing.assert_array_equal(a.features, b.features)
    for k in a.targets:
        np.testing.assert_array_equal(a.targets[k], b.targets[k])
    np.testing.assert_array_equal(a.valid, b.valid)
    assert [d.as_dict() for d in a.draws] == [d.as_dict() for d in b.draws]
    other = tmp_path / 'other.npz'
    _simulate(other, '--subjects', 2, '--seed', 8, '--workers', 1)
    c = BpDataset.load(other)
    assert c.draws[0].as_dict() != a.draws[0].as_dict()


def test_noise_by_name_or_snr(tmp_path) -> None:
    out = tmp_path / 'snr.npz'
    summary = _simulate(out, '--subjects', 2, '--noise', '25', '--segment-s', 8, '--fs', 200)
    ds = BpDataset.load(out)
    assert summary['cohort']['noise'] == 'snr 25 dB' == ds.spec['run']['noise']
    assert ds.spec['fs_hz'] == 200.0 and ds.spec['segment_s'] == 8.0
    assert {n['snr_db'] for n in ds.spec['noise'].values()} == {25.0}


def test_an_existing_output_is_refused_without_overwrite(cohort, tmp_path) -> None:
    out = tmp_path / 'taken.npz'
    out.write_bytes(b'not mine to replace')
    res = bcg('estimate', 'simulate', *TINY, '--subjects', 2, '--out', out)
    one_error_line(res, 1, str(out), '--overwrite')
    assert out.read_bytes() == b'not mine to replace'
    _simulate(out, '--subjects', 2, '--overwrite')
    assert BpDataset.load(out).n_beats > 0
    model = tmp_path / 'model.json'
    model.write_text('{}')
    res = bcg('estimate', 'train', cohort[0], '--out', model)
    one_error_line(res, 1, str(model), '--overwrite')
    assert model.read_text() == '{}'


@pytest.mark.parametrize(
    ('args', 'code', 'says'),
    [
        (('--subjects', 0), 2, '--subjects'),
        (('--subjects', 'two'), 2, '--subjects'),
        (('--subjects', 2, '--noise', 'loud'), 1, '--noise'),
        (('--subjects', 2, '--segment-s', 2), 1, '--segment-s'),
        (('--subjects', 2, '--fs', 50), 1, '--fs'),
        (('--subjects', 2, '--segments', 0), 2, '--segments'),
        (('--subjects', 2, '--workers', 0), 2, '--workers'),
    ],
)
def test_simulate_refuses_bad_values_in_one_line(tmp_path, args, code, says) -> None:
    out = tmp_path / 'never.npz'
    res = bcg('estimate', 'simulate', '--out', out, *args)
    if code == 1:  # a bad value: one line
        one_error_line(res, 1, says)
    else:  # a usage error: argparse's usage, then one error line naming the flag
        assert res.returncode == 2 and 'Traceback' not in res.stderr, res.stderr
        assert 'error: argument ' + says in res.stderr.splitlines()[-1]
    assert not out.exists()


def test_train_refuses_bad_input_in_one_line(cohort, tmp_path) -> None:
    res = bcg('estimate', 'train', cohort[0], '--estimates', 'pwv,dbp', '--out', tmp_path / 'm')
    one_error_line(res, 1, '--estimates', 'dbp')
    junk = tmp_path / 'junk.npz'
    junk.write_bytes(b'no zip')
    res = bcg('estimate', 'train', junk, '--out', tmp_path / 'm.json')
    one_error_line(res, 1, str(junk))
    assert not (tmp_path / 'm.json').exists()


def test_train_writes_one_bundle_per_sensor(cohort, tmp_path) -> None:
    out = tmp_path / 'model.json'
    done = bcg('estimate', 'train', cohort[0], '--sensor', 'all', '--out', out, '--json')
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    bundles = bp_estimator.load_bundles(out)
    assert set(bundles) == set(bp_estimator.SENSORS) == set(summary['models'])
    for sensor, bundle in bundles.items():
        assert set(bundle.models) == set(bp_estimator.RIDGE_ESTIMATES)
        assert bundle.training['cohort'] == {'subjects': 3, 'noise': 'moderate', 'seed': 7}
        for name, model in bundle.models.items():
            row = summary['models'][sensor][name]
            assert row['alpha'] == model.alpha and np.isfinite(row['cv_rmse'])
            assert row['cv_rmse'] > 0 and row['unit'] == bp_estimator.ESTIMATES[name]
    one = tmp_path / 'wrist.json'
    done = bcg(
        'estimate', 'train', cohort[0], '--sensor', 'wrist', '--estimates', 'pwv,pp', '--out', one
    )
    assert done.returncode == 0, done.stderr
    assert 'CV RMSE' in done.stdout and 'mmHg' in done.stdout
    (wrist,) = bp_estimator.load_bundles(one).values()
    assert wrist.sensor == 'wrist' and set(wrist.models) == {'pwv', 'pp'}


def test_the_shipped_model_names_its_cohort_and_retrains_to_its_structure(cohort, tmp_path) -> None:
    """The shipped file loads (the default path: package data), says what cohort made it,
    is small, and a model trained on a tiny cohort by the same command has the same
    structure: sensors, estimates, the feature columns of each model (not its numbers)."""
    assert bp_estimator.SHIPPED_MODEL.stat().st_size < 1_000_000
    shipped = bp_estimator.load_bundles()
    assert set(shipped) == set(bp_estimator.SENSORS)
    for bundle in shipped.values():
        cohort_meta = bundle.training['cohort']
        assert cohort_meta['noise'] == 'moderate' and cohort_meta['seed'] == 1
        assert cohort_meta['subjects'] == bundle.training['n_subjects'] >= 500
        assert bundle.training['spec']['run'] == cohort_meta
    out = tmp_path / 'retrained.json'
    done = bcg('estimate', 'train', cohort[0], '--sensor', 'all', '--out', out)
    assert done.returncode == 0, done.stderr
    retrained = bp_estimator.load_bundles(out)
    assert set(retrained) == set(shipped)
    for sensor, bundle in shipped.items():
        again = retrained[sensor]
        assert set(again.models) == set(bundle.models)
        for name, model in bundle.models.items():
            assert again.models[name].columns == model.columns, (sensor, name)
            assert again.models[name].target == model.target
            assert again.models[name].unit == model.unit


def test_a_cohort_grown_in_parts_trains_as_the_whole(cohort, tmp_path) -> None:
    """Subjects 0-1 and 2 of seed 7 simulated apart (--first-subject) are the fixture's three,
    and train takes the parts together: the same models, named as the whole cohort."""
    head, tail = tmp_path / 'head.npz', tmp_path / 'tail.npz'
    _simulate(head, '--subjects', 2, '--seed', 7, '--workers', 1)
    part = _simulate(tail, '--subjects', 1, '--first-subject', 2, '--seed', 7, '--workers', 1)
    assert part['cohort'] == {'subjects': 1, 'noise': 'moderate', 'seed': 7, 'first_subject': 2}
    whole = BpDataset.load(cohort[0])
    alone = BpDataset.load(tail)
    np.testing.assert_array_equal(alone.features, whole.subset([2]).features)
    models = {}
    for name, sources in (('whole', [cohort[0]]), ('parts', [tail, head])):
        out = tmp_path / f'{name}.json'
        done = bcg('estimate', 'train', *sources, '--sensor', 'wrist', '--out', out)
        assert done.returncode == 0, done.stderr
        (models[name],) = bp_estimator.load_bundles(out).values()
    assert models['parts'].training['cohort'] == {'subjects': 3, 'noise': 'moderate', 'seed': 7}
    for name, m in models['whole'].models.items():
        np.testing.assert_array_equal(models['parts'].models[name].coef, m.coef)
    other = tmp_path / 'other.npz'
    _simulate(other, '--subjects', 1, '--first-subject', 3, '--seed', 8, '--workers', 1)
    res = bcg('estimate', 'train', head, other, '--out', tmp_path / 'mixed.json')
    one_error_line(res, 1, 'not parts of one cohort')
