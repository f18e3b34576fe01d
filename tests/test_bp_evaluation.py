"""The BP-estimator evaluation core (bcg_nodes.core.bp_evaluation): calibration modes and
scores on rows built so that the answer is known, held-out checks, the dataset round trip,
and a real evaluation of the ridge estimator on a small simulated cohort split by subject."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcg_nodes.core import bp_estimator as be
from bcg_nodes.core import bp_evaluation as ev
from bcg_nodes.core.bp_dataset import BpDataset, beat_features
from bcg_nodes.core.errors import InputError
from bcg_nodes.core.units import mmhg_to_pa
from tests.helpers import ROOT

TINY = ROOT / 'tests' / 'data' / 'bp' / 'tiny.npz'


def _rows(n_subjects=5, per_segment=30, offset_sd=1.0, gain_sd=0.2, noise=0.05, rng=0):
    """Rows whose raw PWV is the truth plus a per-subject offset (and noise), raw PP the
    truth times a per-subject gain: one reading removes what the body adds, by construction."""
    gen = np.random.default_rng(rng)
    subject, segment, truth, raw = [], [], {k: [] for k in ev.EVALUATED}, {k: [] for k in ev.RAW}
    for s in range(n_subjects):
        offset, gain = gen.normal(0, offset_sd), math.exp(gen.normal(0, gain_sd))
        for g, level in enumerate((1.0, 1.25)):
            pwv = gen.uniform(6, 9) * level + gen.normal(0, 0.3, per_segment)
            pp = mmhg_to_pa(40.0 * level) + gen.normal(0, 300, per_segment)
            dbp = np.full(per_segment, mmhg_to_pa(70.0 + 5 * s))
            subject += [s] * per_segment
            segment += [g] * per_segment
            truth['pwv'] += list(pwv)
            truth['ptt'] += list(0.45 / pwv)
            truth['pp'] += list(pp)
            truth['ppa'] += [1.2] * per_segment
            truth['dbp'] += list(dbp)
            truth['sbp'] += list(dbp + pp)
            truth['mbp'] += list(dbp + pp / 3)
            raw['pwv'] += list(pwv + offset + gen.normal(0, noise, per_segment))
            raw['ptt'] += list(0.45 / pwv + offset * 1e-3)
            raw['pp'] += list(pp * gain)
            raw['ppa'] += [1.2] * per_segment
    n = len(subject)
    return ev.Rows(
        np.array(subject),
        np.array(segment),
        np.tile(np.arange(per_segment), n // per_segment),
        {k: np.array(v) for k, v in truth.items()},
        {k: np.array(v) for k, v in raw.items()},
        {k: np.ones(n, dtype=bool) for k in ev.RAW},
        ('',) * n,
        np.ones(n, dtype=np.int64),
    )


@pytest.mark.unit
def test_one_reading_removes_a_per_person_offset_and_gain():
    rows = _rows()
    res = ev.evaluate_rows(rows, ev.READING_BEATS)
    pop, one = res['modes']['population'], res['modes']['one_reading']
    assert pop['pwv']['mae'] > 0.3  # the offsets (SD 1 m/s)
    assert one['pwv']['mae'] < 0.1 < pop['pwv']['mae'] / 3  # the noise only (0.05)
    # an offset moves no one's trend: the within-subject r is the same in both modes
    assert one['pwv']['trend_r'] == pytest.approx(pop['pwv']['trend_r'], abs=1e-12)
    assert one['pp']['mae'] < 0.05 * pop['pp']['mae'] + 1.0  # a gain, removed by the ratio
    # DBP, MBP, SBP only after calibration; then DBP is the reading's, SBP = DBP + PP
    assert pop['dbp'] == {'n': 0, 'reason': 'not in the waves: needs a cuff reading'}
    assert one['dbp']['mae'] == pytest.approx(0.0, abs=1e-9)  # constant DBP per person here
    assert one['sbp']['mae'] == pytest.approx(one['pp']['mae'], rel=1e-9)
    assert res['counts']['scored_rows'] == rows.n - res['counts']['readings_rows']


@pytest.mark.unit
def test_two_readings_fit_offset_and_scale_exactly_when_linear():
    rows = _rows(noise=0.0)
    raw, truth = dict(rows.raw), dict(rows.truth)
    subj = rows.subject
    # the second segment 3 m/s faster: the readings span more than MIN_SPAN (2 m/s)
    truth['pwv'] = rows.truth['pwv'] + 3.0 * rows.segment
    raw['pwv'] = 2.0 + (1.0 + 0.1 * subj) * truth['pwv']  # per-person line, no noise
    lin = ev.Rows(**{**rows.__dict__, 'raw': raw, 'truth': truth})
    res = ev.evaluate_rows(lin, ev.READING_BEATS)
    assert res['modes']['two_readings']['pwv']['mae'] < 1e-9
    assert res['modes']['one_reading']['pwv']['mae'] > 0.1  # an offset cannot fit a slope
    # readings closer than MIN_SPAN: the mean offset of both, not a scale fitted to noise
    close = ev.Rows(**{**rows.__dict__, 'raw': {**raw, 'pwv': rows.truth['pwv'] + 1.0}})
    res = ev.evaluate_rows(close, ev.READING_BEATS)
    assert res['modes']['two_readings']['pwv']['mae'] < 1e-9


@pytest.mark.unit
def test_readings_are_the_first_valid_rows_of_the_first_two_segments():
    rows = _rows(n_subjects=2)
    rows.valid['pwv'][:3] = False  # subject 0's first three rows invalid
    first, second = ev.reading_masks(rows, 10)
    s0 = np.flatnonzero(first & (rows.subject == 0))
    assert s0.tolist() == list(range(3, 13))
    assert (first & (rows.segment != 0)).sum() == 0
    assert (second & (rows.segment != 1)).sum() == 0
    assert first.sum() == 20 and second.sum() == 20


@pytest.mark.unit
def test_a_subject_without_a_second_segment_is_left_out_of_two_readings():
    rows = _rows(n_subjects=3)
    keep = ~((rows.subject == 2) & (rows.segment == 1))
    cut = ev.Rows(
        rows.subject[keep],
        rows.segment[keep],
        rows.order[keep],
        {k: v[keep] for k, v in rows.truth.items()},
        {k: v[keep] for k, v in rows.raw.items()},
        {k: v[keep] for k, v in rows.valid.items()},
        tuple(np.array(rows.reason)[keep]),
        rows.n_beats[keep],
    )
    res = ev.evaluate_rows(cut, 10)
    assert res['modes']['one_reading']['pwv']['n_subjects'] == 3
    assert res['modes']['two_readings']['pwv']['n_subjects'] == 2


@pytest.mark.unit
def test_dataset_rows_round_trip_to_beat_records():
    beats = ev.Beats.from_dataset(BpDataset.load(TINY))
    idx = np.arange(0, beats.n, 7)
    for i, record in zip(idx, beats.records(idx)):
        np.testing.assert_array_equal(beat_features(record), beats.features[i])


@pytest.mark.unit
def test_held_out_refuses_the_training_subjects():
    ds = BpDataset.load(TINY)
    train, test = ds.split(0.25, rng=0)
    held = ev.Beats.from_dataset(test)
    ev.check_held_out(train, held)  # other subjects: fine
    with pytest.raises(InputError, match='2 of its 2 subjects are in the training set'):
        ev.check_held_out(ds, held)
    seed = ds.spec['run']['seed']
    with pytest.raises(InputError, match=f'seed {seed}'):
        ev.check_held_out(None, held, training={'cohort': {'seed': seed}})
    ev.check_held_out(None, held, training={'cohort': {'seed': seed + 1}})


@pytest.mark.unit
def test_ridge_evaluation_on_a_held_out_split():
    """Trained on 6 subjects of the small cohort, scored on the other 2 only."""
    ds = BpDataset.load(TINY)
    train, test = ds.split(0.25, rng=1)
    held = ev.Beats.from_dataset(test)
    assert set(held.subjects) & set(train.subjects.tolist()) == set()
    bundles = {s: be.train_ridge(train, s) for s in be.SENSORS}
    pairs: dict = {}
    res = ev.evaluate({'tiny': held}, bundles=bundles, estimators=('ridge',), pairs=pairs)
    entry = res['tests']['tiny']
    assert entry['subjects'] == 2 == len(test.draws) and entry['beats'] == test.n_beats
    for sensor in be.SENSORS:
        r = entry['ridge'][sensor]
        assert r['counts']['rows'] == test.n_beats and r['counts']['subjects'] == 2
        assert r['counts']['scored_rows'] > 0
        for mode in ev.MODES:
            pwv = r['modes'][mode]['pwv']
            if 'reason' in pwv:
                continue
            assert pwv['n_subjects'] <= 2 and pwv['mae'] >= 0
            assert pwv['loa_low'] <= pwv['bias'] <= pwv['loa_high']
            assert pwv['r'] is None or -1 <= pwv['r'] <= 1
            est, truth = pairs['tiny']['ridge'][sensor][mode]['pwv']
            assert est.size == pwv['n']
            assert np.mean(np.abs(est - truth)) == pytest.approx(pwv['mae'])
        pop = r['modes']['population']
        assert 0.5 < pop['pwv']['bias'] + np.mean(truth) < 30  # a PWV in m/s, not nonsense


@pytest.mark.unit
def test_targets_read_the_one_reading_scores():
    results = {
        'tests': {
            'moderate': {
                'ridge': {
                    'wrist': {
                        'modes': {
                            'one_reading': {
                                'pwv': {'r': 0.95, 'mae': 0.6, 'trend_r': None},
                                'pp': {'mae': mmhg_to_pa(4.0)},
                            }
                        }
                    }
                }
            }
        }
    }
    got = {t['target']: t['met'] for t in ev.check_targets(results, 'moderate')}
    assert got == {
        'PWV r >= 0.9': True,
        'PWV MAE <= 0.5 m/s': False,
        'PP MAE <= 5 mmHg': True,
        'within-person PWV trend r >= 0.9': None,
    }
    assert all(row['data'] == 'real people' for row in ev.LITERATURE)


@pytest.mark.unit
def test_mimic_beats_carry_the_real_pressure_and_the_tree_pwv():
    from bcg_nodes.core.arteries import ArterialParams
    from bcg_nodes.core.bp_import import read_wfdb

    record = ROOT / 'tests' / 'data' / 'physionet' / '3975656_0015'
    by = {}
    for pwv in (6.0, 9.0):
        rec = read_wfdb(
            record,
            channels='ABP',
            site='radial',
            sampto=125 * 60,
            arteries=ArterialParams(aortic_pwv=pwv),
        )
        by[pwv] = (rec.p0, rec.p1, rec.p2, rec.flagged_mask())
    beats = ev.mimic_beats(rec.fs, by, persons=2, rng=0)
    assert sorted(beats.subjects.tolist()) == [0, 1]
    for s, pwv in ((0, 6.0), (1, 9.0)):
        assert np.all(beats.truth['pwv'][beats.subject == s] == pwv)
    assert 0.6 * beats.n < beats.valid.sum() < beats.n  # the record's flush is flagged
    assert 'in a flagged span of the pressure record' in set(beats.reason.tolist())
    pp = beats.truth['pp'][beats.valid]
    assert mmhg_to_pa(20) < np.median(pp) < mmhg_to_pa(120)
    assert np.std(pp) > mmhg_to_pa(0.5)  # real beat-to-beat variation


@pytest.mark.unit
def test_ensemble_rows_average_the_models_ensembles():
    rows = _rows(n_subjects=2, per_segment=25)
    rows.valid['pwv'][3] = False
    ens = ev.ensemble_rows(rows, 10)
    groups = ev.ensembles(rows.subject, rows.segment, rows.valid['pwv'], 10)
    assert ens.n == len(groups) and ens.n_beats.tolist() == [g[2].size for g in groups]
    assert 3 not in groups[0][2] and groups[0][2].size == 10  # the invalid beat skipped
    for i, (_, _, idx) in enumerate(groups):
        assert math.isclose(ens.truth['pwv'][i], rows.truth['pwv'][idx].mean())
        assert math.isclose(ens.raw['pwv'][i], rows.raw['pwv'][idx].mean())
    # per-beat noise averages out: the ensembles' within-subject trend is the closer one
    beat = ev.evaluate_rows(rows, ev.READING_BEATS)['modes']['population']['pwv']
    mean = ev.evaluate_rows(ens, 1)['modes']['population']['pwv']
    assert mean['trend_r'] >= beat['trend_r']
