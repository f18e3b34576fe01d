"""Beat and subject statistics: mean ± SE, counts, presence; missing waves are not filled."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.stats import mean_se, summarise_beats, summarise_subjects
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
