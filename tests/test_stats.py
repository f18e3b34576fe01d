"""Beat and subject statistics: mean ± SE, SD, median and quartiles, counts, presence, the
tally of invalid-beat reasons, one signal order; missing waves are not filled."""

from __future__ import annotations

import dataclasses
import math
import statistics

import numpy as np
import pytest

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.stats import (
    describe,
    mean_se,
    reason_kind,
    reason_tally,
    summarise_beats,
    summarise_subjects,
)
from bcg_nodes.core.waves import FORCE, SCALE, WRIST, detect_waves

pytestmark = pytest.mark.unit

FS = 1000.0


def _beat(i: int, scale_times, valid=True) -> BeatRecord:
    t = (np.arange(800) - 50) / FS

    def sig(times, amps):
        return sum(a * np.exp(-0.5 * ((t - c) / 0.012) ** 2) for c, a in zip(times, amps))

    scale = detect_waves(sig(scale_times, [-1e-6, 2e-6, -1e-6][: len(scale_times)]), FS, 50, SCALE)
    wrist = detect_waves(sig([0.07, 0.13, 0.19], [0.05, -0.06, 0.03]), FS, 50, WRIST)
    force = detect_waves(sig([0.02, 0.09, 0.19], [-1.0, 1.5, -1.0]), FS, 50, FORCE)
    return BeatRecord(i, 1000 * i, float(i), 0.75, valid, '' if valid else 'x', scale, wrist, force)


def test_mean_se():
    m = mean_se([1.0, 2.0, 3.0, 4.0, math.nan])
    assert (m.mean, m.n) == (2.5, 4)
    assert m.sd == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert m.se == pytest.approx(m.sd / 2)
    assert mean_se([]).n == 0 and math.isnan(mean_se([]).mean)
    assert math.isnan(mean_se([5.0]).se)
    assert mean_se([]).as_dict() == {'mean': None, 'se': None, 'sd': None, 'n': 0}


def test_summarise_beats_counts_presence_and_intervals():
    beats = [_beat(i, [0.04, 0.11 + 0.001 * i, 0.20]) for i in range(8)]
    beats += [_beat(8, [0.04, 0.11])]  # K missing
    beats += [_beat(9, [0.04, 0.11, 0.2], valid=False)]
    s = summarise_beats(beats)
    assert (s['beats'], s['valid_beats']) == (10, 9)
    assert s['heart_rate_bpm']['mean'] == pytest.approx(80.0)
    scale = s['signals']['scale_displacement']
    assert scale['unit'] == 'm'
    assert scale['waves']['K']['presence'] == pytest.approx(8 / 9)
    assert scale['waves']['K']['found'] == 8
    assert scale['waves']['I']['presence'] == 1.0
    ij = scale['pairs']['I-J']['interval_s']
    want = [0.07 + 0.001 * i for i in range(8)] + [0.07]
    assert ij['n'] == 9 and ij['mean'] == pytest.approx(np.mean(want), abs=5e-5)
    assert ij['se'] == pytest.approx(np.std(want, ddof=1) / 3, rel=0.05)
    assert scale['pairs']['J-K']['interval_s']['n'] == 8
    assert s['signals']['wrist_acceleration']['pairs']['K-L']['amplitude']['mean'] == pytest.approx(
        0.09, rel=0.01
    )


def test_summarise_subjects_means_of_means():
    a = summarise_beats([_beat(i, [0.04, 0.11, 0.20]) for i in range(5)])
    b = summarise_beats([_beat(i, [0.04, 0.13, 0.20]) for i in range(5)])
    c = summarise_beats([_beat(i, [0.04, 0.12]) for i in range(5)])  # no K at all
    s = summarise_subjects({'a': a, 'b': b, 'c': c})
    scale = s['signals']['scale_displacement']
    assert s['subjects'] == 3
    assert scale['waves']['K']['present_in'] == 2
    assert scale['pairs']['I-J']['interval_s']['mean'] == pytest.approx(0.08, abs=1e-4)
    assert scale['pairs']['I-J']['interval_s']['n'] == 3
    assert scale['pairs']['J-K']['interval_s']['n'] == 2


def test_describe_gives_sd_se_median_and_quartiles():
    values = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0, math.nan]
    finite = [v for v in values if math.isfinite(v)]
    d = describe(values)
    q1, median, q3 = statistics.quantiles(finite, n=4, method='inclusive')
    assert (d.median, d.q1, d.q3) == pytest.approx((median, q1, q3))
    assert d.median == statistics.median(finite)
    assert d.sd == pytest.approx(statistics.stdev(finite))
    assert d.se == pytest.approx(statistics.stdev(finite) / math.sqrt(len(finite)))
    assert (d.mean, d.n) == (pytest.approx(statistics.fmean(finite)), len(finite))
    assert list(d.as_dict()) == ['mean', 'sd', 'se', 'median', 'q1', 'q3', 'n']
    one = describe([2.5]).as_dict()
    assert (one['median'], one['q1'], one['q3'], one['sd'], one['se']) == (
        2.5,
        2.5,
        2.5,
        None,
        None,
    )
    assert describe([]).as_dict()['median'] is None and describe([]).n == 0


def test_invalid_beats_are_tallied_by_the_kind_of_their_reason():
    def invalid(i: int, reason: str) -> BeatRecord:
        return dataclasses.replace(_beat(i, [0.04, 0.11, 0.20], valid=False), invalid_reason=reason)

    beats = [_beat(0, [0.04, 0.11, 0.20])]
    beats += [invalid(1, 'gap in the limb stream at samples 6000-6500')]
    beats += [invalid(2, 'gap in the limb stream at samples 9000-9120; non-finite force samples')]
    beats += [invalid(3, 'beat duration 0.21 s outside 0.3-2 s')]
    settling = (
        'limb BCG settling after its restart at sample 500 (the body filter restarts at rest; 3 s)'
    )
    beats += [invalid(4, f'{settling}; non-finite force samples')]
    assert reason_kind('beat duration 2.45 s outside 0.3-2 s') == 'beat duration # s outside #-# s'
    assert reason_kind(settling).endswith('(the body filter restarts at rest; # s)')
    s = summarise_beats(beats)
    assert s['invalid_reasons'] == {
        'gap in the limb stream at samples #-#': 2,
        'non-finite force samples': 2,
        'beat duration # s outside #-# s': 1,
        reason_kind(settling): 1,
    }
    assert list(s['invalid_reasons'])[0] == 'gap in the limb stream at samples #-#'
    assert reason_tally(beats[:1]) == {}
    cohort = summarise_subjects({'a': s, 'b': summarise_beats(beats[2:])})
    assert cohort['invalid_reasons']['gap in the limb stream at samples #-#'] == 3
    assert cohort['invalid_reasons']['non-finite force samples'] == 4


def test_summaries_keep_one_signal_order_and_describe_each_wave():
    beats = [_beat(i, [0.04, 0.11 + 0.002 * i, 0.20]) for i in range(6)]
    s = summarise_beats(beats)
    order = ['scale_displacement', 'wrist_acceleration', 'force']
    assert list(s['signals']) == order
    cohort = summarise_subjects({'a': s, 'b': summarise_beats(beats[:3])})
    assert list(cohort['signals']) == order
    j = s['signals']['scale_displacement']['waves']['J']['time_s']
    want = [b.scale.waves[1].time_after_onset for b in beats]
    assert j['median'] == pytest.approx(statistics.median(want))
    assert (j['q1'], j['q3']) == pytest.approx(
        statistics.quantiles(want, n=4, method='inclusive')[::2]
    )
    assert j['sd'] == pytest.approx(statistics.stdev(want)) and j['n'] == 6
    hr = cohort['heart_rate_bpm']
    assert hr['n'] == 2 and hr['mean'] == pytest.approx(80.0)
