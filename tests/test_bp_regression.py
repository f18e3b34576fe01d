"""The ridge BP estimator: recovery of a known relation, grouped-CV alpha, held-out subjects,
honest uncertainty, missing waves, training range, sensor subsets, per-person calibration,
JSON round trip, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bcg_nodes.core import bp_regression as br
from bcg_nodes.core.agreement import agreement
from bcg_nodes.core.errors import InputError, ParameterError

pytestmark = pytest.mark.unit

COLUMNS = (
    'scale_J_time_s',
    'scale_JK_amplitude_m',
    'wrist_K_time_s',
    'wrist_KL_amplitude_m_s2',
    'force_J_amplitude_N',
    'heart_rate_hz',
)
BETA = np.array([2.0, -1.0, 0.5, 0.0, 1.5, 0.3])


def _cohort(
    n_subjects: int = 60,
    beats: int = 30,
    offset_sd: float = 0.0,
    noise: float = 0.05,
    seed: int = 0,
    relation=None,
):
    """Features (n, 6) with per-subject means, a known target, subject ids, true offsets."""
    rng = np.random.default_rng(seed)
    g = np.repeat(np.arange(n_subjects), beats)
    x = rng.normal(0, 1, (n_subjects, 6))[g] * 0.7 + rng.normal(0, 0.7, (g.size, 6))
    x = x * np.array([0.02, 3e-6, 0.03, 0.05, 0.4, 0.2]) + np.array([0.2, 1e-5, 0.25, 0, 1, 1.2])
    z = (x - np.array([0.2, 1e-5, 0.25, 0, 1, 1.2])) / np.array([0.02, 3e-6, 0.03, 0.05, 0.4, 0.2])
    clean = z @ BETA if relation is None else relation(z)
    offsets = rng.normal(0, offset_sd, n_subjects)
    y = 8.0 + clean + offsets[g] + rng.normal(0, noise, g.size)
    return x, y, g, offsets


def test_ridge_recovers_a_linear_relation_on_held_out_subjects():
    x, y, g, _ = _cohort()
    train, test = g < 40, g >= 40
    model = br.fit(x[train], COLUMNS, y[train], 'pwv', g[train])
    assert model.unit == 'm/s' and model.n_subjects == 40 and model.folds == 5
    raw = model.coef / model.scale  # per raw unit of each feature
    truth = BETA / np.array([0.02, 3e-6, 0.03, 0.05, 0.4, 0.2])
    assert raw == pytest.approx(truth, rel=0.02, abs=0.02 * np.abs(truth).max())
    pred = model.predict(x[test], COLUMNS)
    a = agreement(pred.value, y[test], g[test], unit='m/s')
    assert a.r > 0.999 and a.mae < 0.06 and abs(a.bias) < 0.02
    assert model.residual_sd == pytest.approx(0.05, rel=0.2)


def test_cv_picks_a_small_alpha_for_signal_and_the_largest_for_noise():
    x, y, g, _ = _cohort(n_subjects=30, beats=20)
    signal = br.fit(x, COLUMNS, y, 'pwv', g)
    assert signal.alpha <= 1e-3
    assert signal.cv_rmse[signal.alphas.index(signal.alpha)] == min(signal.cv_rmse)
    noise = np.random.default_rng(5).normal(10, 1, y.size)
    null = br.fit(x, COLUMNS, noise, 'pwv', g)
    assert null.alpha >= 1.0
    unshrunk = br.fit(x, COLUMNS, noise, 'pwv', g, alphas=[1e-6])
    assert np.linalg.norm(null.coef) < 0.5 * np.linalg.norm(unshrunk.coef)
    assert null.residual_sd == pytest.approx(1.0, rel=0.1)


def test_the_cv_residual_sd_predicts_the_held_out_error_of_a_nonlinear_relation():
    def relation(z):
        return 0.6 * z[:, 0] ** 3 + 2.0 * np.tanh(z[:, 4])

    x, y, g, _ = _cohort(n_subjects=80, beats=20, relation=relation, seed=2)
    train, test = g < 50, g >= 50
    model = br.fit(x[train], COLUMNS, y[train], 'ptt', g[train], unit='s')
    pred = model.predict(x[test], COLUMNS)
    a = agreement(pred.value, y[test], g[test])
    assert 0.5 < a.r < 0.99  # a linear fit of a nonlinear relation: good, not exact
    assert model.residual_sd == pytest.approx(a.rmse, rel=0.25)
    assert np.all(pred.sd == model.residual_sd)


def test_offset_calibration_removes_a_per_subject_offset():
    x, y, g, offsets = _cohort(n_subjects=140, beats=30, offset_sd=2.0, seed=4)
    train = g < 120
    model = br.fit(x[train], COLUMNS, y[train], 'pwv', g[train])
    # population error: the offsets (SD 2); after an offset: what the features do not explain
    assert model.residual_sd > 1.5 > 0.3 > model.within_sd
    pop_err, cal_err, fitted, true = [], [], [], []
    for s in range(120, 140):
        rows = np.flatnonzero(g == s)
        cal, rest = rows[:5], rows[5:]
        calibrated = br.calibrate(model, x[cal], COLUMNS, float(y[cal].mean()))
        assert calibrated.n_readings == 1 and calibrated.scale == 1.0
        fitted.append(calibrated.offset)
        true.append(offsets[s])
        pop_err.append(np.abs(model.predict(x[rest], COLUMNS).value - y[rest]))
        out = calibrated.predict(x[rest], COLUMNS)
        cal_err.append(np.abs(out.value - y[rest]))
        assert np.all(out.sd == model.within_sd)
    mae_pop, mae_cal = np.concatenate(pop_err).mean(), np.concatenate(cal_err).mean()
    mean_abs_offset = np.abs(np.array(true) - np.mean(offsets[:120])).mean()
    assert mae_cal < 0.15 < 1.0 < mae_pop
    assert mae_pop - mae_cal == pytest.approx(mean_abs_offset, rel=0.2)
    assert np.array(fitted) == pytest.approx(np.array(true) - np.mean(offsets[:120]), abs=0.25)


def test_offset_scale_calibration_fixes_a_per_person_gain():
    x, y, g, _ = _cohort(n_subjects=40, beats=30, seed=6)
    model = br.fit(x[g < 30], COLUMNS, y[g < 30], 'pp', g[g < 30])
    assert model.unit == 'Pa'
    rows = np.flatnonzero(g == 35)
    person = 100.0 + 1.6 * y[rows]  # this person's cuff: another offset and gain
    readings = np.repeat(np.arange(6), 5)  # six readings of five beats
    cal = br.calibrate(model, x[rows], COLUMNS, person, 'offset_scale', readings)
    assert cal.n_readings == 6
    assert cal.scale == pytest.approx(1.6, rel=0.03) and cal.offset == pytest.approx(100, rel=0.1)
    out = cal.predict(x[rows], COLUMNS)
    only_offset = br.calibrate(model, x[rows], COLUMNS, person, 'offset', readings)
    err_both = np.abs(out.value - person).mean()
    err_offset = np.abs(only_offset.predict(x[rows], COLUMNS).value - person).mean()
    assert err_both < 0.2 < err_offset
    a = agreement(out.value, person, np.zeros(rows.size))
    assert a.trend_r > 0.99


def test_missing_waves_are_imputed_with_an_indicator_and_flagged_beyond_the_limit():
    x, y, g, _ = _cohort(n_subjects=30, beats=20, seed=8)
    rng = np.random.default_rng(9)
    x = x.copy()
    x[rng.random(x.shape) < 0.1 * (np.arange(6) == 2)] = np.nan  # wrist K missing in ~10 %
    model = br.fit(x, COLUMNS, y, 'pwv', g, max_missing=0.2)
    assert model.indicator_columns == ('wrist_K_time_s',)
    assert model.coef.size == 7 and model.medians[2] == pytest.approx(np.nanmedian(x[:, 2]))
    pred = model.predict(x, COLUMNS)
    assert np.isfinite(pred.value).all()
    assert pred.valid.mean() > 0.99
    beat = x[np.isfinite(x).all(axis=1)][:3].copy()
    beat[1, :2] = np.nan  # 2 of 6 missing: 33 % > 20 %
    beat[2, 0] = 10.0  # far outside the training features
    out = model.predict(beat, COLUMNS)
    assert out.valid.tolist() == [True, False, False]
    assert out.reason[0] == '' and out.reason[1] == '33% of the features missing (limit 20%)'
    assert out.reason[2].startswith('out of the training range: Mahalanobis distance')
    assert out.mahalanobis[2] > model.mahalanobis_limit > out.mahalanobis[0]
    assert out.missing_fraction[1] == pytest.approx(1 / 3)


def test_sensor_subsets_by_column_prefix():
    assert br.sensor_columns(COLUMNS, 'scale') == (
        'scale_J_time_s',
        'scale_JK_amplitude_m',
        'heart_rate_hz',
    )
    assert br.sensor_columns(COLUMNS, 'wrist') == (
        'wrist_K_time_s',
        'wrist_KL_amplitude_m_s2',
        'heart_rate_hz',
    )
    assert len(br.sensor_columns(COLUMNS, 'both')) == 5
    assert br.sensor_columns(COLUMNS, None) == COLUMNS
    x, y, g, _ = _cohort(n_subjects=20, beats=10)
    model = br.fit(x, COLUMNS, y, 'pwv', g, sensor='scale')
    assert model.columns == br.sensor_columns(COLUMNS, 'scale') and model.sensor == 'scale'
    # predicting needs only the model's columns, in any order
    keep = [5, 0, 1]
    pred = model.predict(x[:, keep], [COLUMNS[i] for i in keep])
    assert pred.value == pytest.approx(model.predict(x, COLUMNS).value)
    with pytest.raises(InputError, match='needs columns missing here: scale_J_time_s'):
        model.predict(x[:, [1, 5]], [COLUMNS[1], COLUMNS[5]])
    with pytest.raises(ParameterError, match='sensor must be one of'):
        br.sensor_columns(COLUMNS, 'ecg')


def test_grouped_folds_keep_each_subject_in_one_fold():
    g = np.repeat(np.arange(13), 7)
    fold = br.grouped_folds(g, 5, rng=1)
    assert set(fold.tolist()) == set(range(5))
    for s in range(13):
        assert len(set(fold[g == s].tolist())) == 1
    assert br.grouped_folds(np.repeat([0, 1], 3), 5).max() == 1  # k = min(folds, subjects)
    assert br.grouped_folds(g, 5, rng=1).tolist() == fold.tolist()


def test_json_round_trip(tmp_path):
    x, y, g, _ = _cohort(n_subjects=20, beats=10)
    x = x.copy()
    x[::17, 3] = np.nan
    model = br.fit(x, COLUMNS, y, 'sbp', g)
    path = br.save(model, tmp_path / 'sbp.json')
    data = json.loads(path.read_text())
    assert data['format'] == br.FORMAT and data['unit'] == 'Pa'
    back = br.load(path)
    a, b = model.predict(x, COLUMNS), back.predict(x, COLUMNS)
    assert b.value.tolist() == a.value.tolist() and b.valid.tolist() == a.valid.tolist()
    assert back.indicator_columns == model.indicator_columns == ('wrist_KL_amplitude_m_s2',)
    assert back.alpha == model.alpha and back.within_sd == model.within_sd
    with pytest.raises(InputError, match='exists: pass overwrite'):
        br.save(model, path)
    br.save(model, path, overwrite=True)
    bad = tmp_path / 'bad.json'
    bad.write_text('{"format": "something else"}')
    with pytest.raises(InputError, match='not a saved BP model'):
        br.load(bad)
    bad.write_text('{not json')
    with pytest.raises(InputError, match='is not JSON'):
        br.load(bad)
    broken = dict(data)
    del broken['coef']
    bad.write_text(json.dumps(broken))
    with pytest.raises(InputError, match='incomplete or malformed'):
        br.load(bad)
    broken = dict(data, coef=data['coef'][:-1])
    bad.write_text(json.dumps(broken))
    with pytest.raises(InputError, match='inconsistent sizes'):
        br.load(bad)


def test_errors_are_clear():
    x, y, g, _ = _cohort(n_subjects=10, beats=5)
    with pytest.raises(ParameterError, match="target 'hr' has no known unit"):
        br.fit(x, COLUMNS, y, 'hr', g)
    assert br.target_unit('aortic_pwv_m_s') == 'm/s' and br.target_unit('sbp_pa') == 'Pa'
    assert br.target_unit('ptt_outlet_s') == 's' and br.target_unit('ppa') == ''
    with pytest.raises(InputError, match='1 of 50 target values are not finite'):
        br.fit(x, COLUMNS, np.where(np.arange(50) == 3, math.nan, y), 'pwv', g)
    with pytest.raises(InputError, match='at least 2 subjects, got 1'):
        br.fit(x, COLUMNS, y, 'pwv', np.zeros(50))
    empty = x.copy()
    empty[:, 4] = np.nan
    with pytest.raises(InputError, match='no finite training value of force_J_amplitude_N'):
        br.fit(empty, COLUMNS, y, 'pwv', g)
    with pytest.raises(InputError, match='6 column names'):
        br.fit(x[:, :5], COLUMNS, y, 'pwv', g)
    with pytest.raises(InputError, match='49 target values for 50 beats'):
        br.fit(x, COLUMNS, y[:-1], 'pwv', g)
    with pytest.raises(ParameterError, match='alphas'):
        br.fit(x, COLUMNS, y, 'pwv', g, alphas=[0.0])
    with pytest.raises(ParameterError, match='folds'):
        br.fit(x, COLUMNS, y, 'pwv', g, folds=1)
    model = br.fit(x, COLUMNS, y, 'pwv', g)
    with pytest.raises(ParameterError, match='mode'):
        br.calibrate(model, x[:3], COLUMNS, 9.0, mode='gain')  # type: ignore[arg-type]
    with pytest.raises(InputError, match='needs 2 or more readings, got 1'):
        br.calibrate(model, x[:3], COLUMNS, 9.0, mode='offset_scale')
    with pytest.raises(InputError, match='2 cuff values for 3 beats'):
        br.calibrate(model, x[:3], COLUMNS, [9.0, 9.5])
    far = x[:2].copy()
    far[:, 0] = 50.0
    with pytest.raises(InputError, match='has no valid beat .out of the training range'):
        br.calibrate(model, far, COLUMNS, 9.0)
