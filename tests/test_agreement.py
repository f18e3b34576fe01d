"""Agreement statistics: r with its Fisher-z CI, MAE, RMSE, bias ± SD, Bland-Altman limits
(with the repeated-measures SD of Bland & Altman 2007), within-subject trend r; errors."""

from __future__ import annotations

import json
import math
import statistics

import numpy as np
import pytest

from bcg_nodes.core.agreement import Z95, agreement, fisher_ci, repeated_measures_sd
from bcg_nodes.core.errors import InputError, ParameterError

pytestmark = pytest.mark.unit


def test_a_constructed_case_equals_the_hand_computed_numbers():
    est = [1.0, 2.0, 3.0, 4.0, 6.0]
    ref = [1.0, 1.0, 3.0, 5.0, 5.0]
    a = agreement(est, ref, unit='Pa')
    # d = [0, 1, 0, -1, 1]
    assert a.n == 5 and a.n_subjects == 0 and a.unit == 'Pa'
    assert a.bias == pytest.approx(0.2)
    assert a.mae == pytest.approx(0.6)
    assert a.rmse == pytest.approx(math.sqrt(3 / 5))
    assert a.sd == pytest.approx(math.sqrt(2.8 / 4)) and a.sd == a.sd_naive
    assert a.loa_low == pytest.approx(0.2 - 1.96 * math.sqrt(0.7), abs=1e-4)
    assert a.loa_high == pytest.approx(0.2 + 1.96 * math.sqrt(0.7), abs=1e-4)
    # r by hand: cov = sum (e - 3.2)(r - 3) / sqrt(...)
    e, r = np.array(est) - 3.2, np.array(ref) - 3.0
    r_hand = (e @ r) / math.sqrt((e @ e) * (r @ r))
    assert a.r == pytest.approx(r_hand) and a.r == pytest.approx(statistics.correlation(est, ref))
    half = 1.96 / math.sqrt(5 - 3)
    assert a.r_ci_low == pytest.approx(math.tanh(math.atanh(r_hand) - half), abs=1e-4)
    assert a.r_ci_high == pytest.approx(math.tanh(math.atanh(r_hand) + half), abs=1e-4)
    assert math.isnan(a.trend_r) and a.n_trend == 0


def test_repeated_measures_sd_of_a_balanced_case_by_hand():
    # subjects A, B, C with differences (1, 3), (5, 7), (-2, 0): MS_within = 6 / 3 = 2,
    # subject means 2, 6, -1, grand mean 7/3, MS_between = 2 * 222/9 / 2 = 222/9,
    # divisor (N^2 - sum m^2) / ((n - 1) N) = (36 - 12) / 12 = 2.
    d = np.array([1.0, 3.0, 5.0, 7.0, -2.0, 0.0])
    s = np.array(['A', 'A', 'B', 'B', 'C', 'C'])
    var_between = (222 / 9 - 2) / 2
    sd, sd_b, sd_w = repeated_measures_sd(d, s)
    assert sd_w == pytest.approx(math.sqrt(2))
    assert sd_b == pytest.approx(math.sqrt(var_between))
    assert sd == pytest.approx(math.sqrt(var_between + 2))
    a = agreement(d, np.zeros(6), subjects=s)
    assert a.sd == pytest.approx(sd) and a.n_subjects == 3
    assert a.bias == pytest.approx(7 / 3)
    assert a.sd_naive == pytest.approx(float(np.std(d, ddof=1)))
    assert a.sd > a.sd_naive
    assert a.loa_high - a.loa_low == pytest.approx(2 * Z95 * sd)


def test_repeated_measures_sd_is_larger_than_the_naive_and_unbiased_when_subjects_differ():
    rng = np.random.default_rng(7)
    n_sub, m, sb, sw = 6, 50, 3.0, 1.0
    s = np.repeat(np.arange(n_sub), m)
    var_rm, var_naive = [], []
    for _ in range(400):
        d = rng.normal(0, sb, n_sub)[s] + rng.normal(0, sw, s.size)
        a = agreement(d, np.zeros(s.size), subjects=s)
        assert a.sd > a.sd_naive
        var_rm.append(a.sd**2)
        var_naive.append(a.sd_naive**2)
    truth = sb**2 + sw**2  # 10
    assert abs(np.mean(var_rm) - truth) < 1.0
    # the naive variance misses about 1/n of the between-subject part: ~8.5
    assert np.mean(var_naive) < truth - 0.9


def test_unbalanced_subjects_and_one_pair_each():
    rng = np.random.default_rng(3)
    counts = [2, 5, 9, 3]
    s = np.repeat(np.arange(4), counts)
    d = rng.normal(0, 2, 4)[s] + rng.normal(0, 0.5, s.size)
    m, N = np.array(counts), s.size
    means = np.array([d[s == i].mean() for i in range(4)])
    msw = sum(((d[s == i] - means[i]) ** 2).sum() for i in range(4)) / (N - 4)
    msb = (m * (means - d.mean()) ** 2).sum() / 3
    div = (N**2 - (m**2).sum()) / (3 * N)
    expected = math.sqrt(max(0.0, (msb - msw) / div) + msw)
    assert repeated_measures_sd(d, s)[0] == pytest.approx(expected)
    # one pair per subject: no within-subject part, the naive SD
    one = agreement([1.0, 2.0, 4.0], [0.0, 0.0, 0.0], subjects=['a', 'b', 'c'])
    assert one.sd == pytest.approx(one.sd_naive) and math.isnan(one.sd_within)


def test_trend_r_sees_within_subject_tracking_that_offsets_hide():
    rng = np.random.default_rng(11)
    s = np.repeat(np.arange(20), 15)
    ref = rng.normal(0, 1, s.size) + rng.normal(0, 1, 20)[s]
    est = ref + rng.normal(0, 8, 20)[s] + rng.normal(0, 0.2, s.size)
    a = agreement(est, ref, subjects=s)
    assert a.r < 0.5 < 0.95 < a.trend_r and a.n_trend == s.size
    dev_e = np.concatenate([est[s == i] - est[s == i].mean() for i in range(20)])
    dev_r = np.concatenate([ref[s == i] - ref[s == i].mean() for i in range(20)])
    assert a.trend_r == pytest.approx(statistics.correlation(dev_e, dev_r))


def test_fisher_ci():
    assert all(math.isnan(v) for v in fisher_ci(0.5, 3))
    assert fisher_ci(1.0, 10) == (1.0, 1.0)
    low, high = fisher_ci(0.8, 103)
    assert low == pytest.approx(math.tanh(math.atanh(0.8) - Z95 / 10))
    assert high == pytest.approx(math.tanh(math.atanh(0.8) + Z95 / 10))
    assert low < 0.8 < high


def test_as_dict_is_plain_json_with_none_for_undefined():
    a = agreement([1.0, 2.0, 3.5], [1.1, 2.0, 3.0])  # n = 3: no CI
    d = a.as_dict()
    assert d['r_ci_low'] is None and d['trend_r'] is None
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)['n'] == 3
    assert all(isinstance(v, (int, float, str, type(None))) for v in d.values())
    assert d['mae'] == pytest.approx(0.2)


def test_nonfinite_and_empty_inputs_are_clear_errors():
    with pytest.raises(InputError, match='at least 2 finite pairs, got 0'):
        agreement([], [])
    with pytest.raises(InputError, match='3 estimates with 2 reference'):
        agreement([1, 2, 3], [1, 2])
    with pytest.raises(InputError, match="1 of 4 pairs have a non-finite.*nonfinite='drop'"):
        agreement([1, 2, math.nan, 4], [1, 2, 3, 4])
    with pytest.raises(InputError, match='2 subject ids for 3 pairs'):
        agreement([1, 2, 3], [1, 2, 3], subjects=[0, 1])
    with pytest.raises(ParameterError, match='nonfinite'):
        agreement([1, 2, 3], [1, 2, 3], nonfinite='ignore')  # type: ignore[arg-type]
    dropped = agreement([1, 2, math.nan, 4, 5], [1, 2, 3, math.inf, 6], nonfinite='drop')
    assert dropped.n == 3 and dropped.n_dropped == 2
    assert dropped.bias == pytest.approx(-1 / 3)
    with pytest.raises(InputError, match='got 1'):
        agreement([1, math.nan], [1, 2], nonfinite='drop')
