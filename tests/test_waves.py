"""Wave detection on signals with exactly known waves, and the streaming per-beat analyzer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcg_nodes.core.analysis import WaveAnalyzer, analyse
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.streaming import simulate
from bcg_nodes.core.subject import Subject
from bcg_nodes.core.subject import simulate as simulate_subject
from bcg_nodes.core.waves import (
    FORCE,
    PEAK,
    SCALE,
    VALLEY,
    WRIST,
    SignalSpec,
    WaveSpec,
    detect_waves,
    prominences,
)

pytestmark = pytest.mark.unit

FS = 1000.0


def bumps(times_s, amps, width_s=0.012, n=700, fs=FS, onset=50.0):
    """Sum of Gaussians: each bump's extremum sits exactly at onset + time (isolated bumps)."""
    t = (np.arange(n) - onset) / fs
    return sum(a * np.exp(-0.5 * ((t - c) / width_s) ** 2) for c, a in zip(times_s, amps))


def test_exact_positions_and_amplitudes():
    times, amps = [0.045, 0.112, 0.197], [-1.0e-6, 1.5e-6, -0.8e-6]
    x = bumps(times, amps)
    res = detect_waves(x, FS, 50.0, SCALE)
    assert [w.label for w in res.waves] == ['I', 'J', 'K']
    for w, t, a in zip(res.waves, times, amps):
        assert w.found and w.missing_reason == ''
        assert w.time_after_onset == pytest.approx(t, abs=2e-5)  # parabola: sub-sample
        assert w.amplitude == pytest.approx(a, rel=2e-3)
    ij, jk = res.pair('I', 'J'), res.pair('J', 'K')
    assert ij.valid and ij.interval == pytest.approx(0.067, abs=3e-5)
    assert ij.amplitude == pytest.approx(2.5e-6, rel=3e-3)
    assert jk.amplitude == pytest.approx(-2.3e-6, rel=3e-3)


def test_fractional_onset_and_low_rate():
    fs = 125.0
    times, amps = [0.07, 0.13, 0.19], [0.05, -0.06, 0.03]
    x = bumps(times, amps, width_s=0.02, n=100, fs=fs, onset=10.3)
    res = detect_waves(x, fs, 10.3, WRIST)
    for w, t in zip(res.waves, times):
        assert w.found and w.time_after_onset == pytest.approx(t, abs=1.5e-3)


def test_noise_does_not_move_waves_much():
    rng = np.random.default_rng(0)
    times, amps = [0.045, 0.112, 0.197], [-1.0e-6, 1.5e-6, -0.8e-6]
    for _ in range(20):
        x = bumps(times, amps) + rng.normal(0, 0.02e-6, 700)
        res = detect_waves(x, FS, 50.0, SCALE)
        for w, t in zip(res.waves, times):
            assert w.found and abs(w.time_after_onset - t) < 0.004


def test_missing_wave_reported_never_invented():
    x = bumps([0.07, 0.13], [0.05, -0.06])  # no L after K
    res = detect_waves(x, FS, 50.0, WRIST)
    j, k, l_ = res.waves
    assert j.found and k.found and not l_.found
    assert l_.missing_reason.startswith('no local maximum 0.020-0.150 s after K')
    assert math.isnan(l_.time_after_onset) and math.isnan(l_.amplitude)
    assert res.pair('J', 'K').valid and not res.pair('K', 'L').valid
    # a missing first wave: the rest are not searched
    res = detect_waves(-np.abs(bumps([0.3], [1.0])), FS, 50.0, WRIST)
    assert [w.found for w in res.waves] == [False, False, False]
    assert res.waves[1].missing_reason == 'not searched: wave J is missing'


def test_windows_stop_at_the_beat_end():
    x = bumps([0.045, 0.112, 0.197], [-1.0e-6, 1.5e-6, -0.8e-6])
    res = detect_waves(x, FS, 50.0, SCALE, end=50.0 + 0.15 * FS)
    assert res.wave('I').found and res.wave('J').found and not res.wave('K').found
    assert (
        'past the end of the beat' in res.wave('K').missing_reason
        or 'no local minimum' in res.wave('K').missing_reason
    )


def test_spec_validation_and_windows():
    with pytest.raises(ValueError, match='polarity must be PEAK'):
        WaveSpec('J', 2, 0.0, 0.1)
    with pytest.raises(ValueError, match='0 <= start_s < end_s'):
        WaveSpec('J', PEAK, 0.2, 0.1)
    wider = SCALE.with_windows(K=(0.0, 0.3))
    assert wider.waves[2] == WaveSpec('K', VALLEY, 0.0, 0.3)
    with pytest.raises(ValueError, match='not'):
        SCALE.with_windows(L=(0.0, 0.1))
    assert isinstance(FORCE, SignalSpec)
    with pytest.raises(ValueError, match='pick must be one of'):
        WaveSpec('K', VALLEY, 0.02, 0.2, pick='deepest')
    for bad in (-0.01, 1.0, math.nan):
        with pytest.raises(ValueError, match='min_prominence'):
            WaveSpec('K', VALLEY, 0.02, 0.2, min_prominence=bad)
    # each copy keeps what it does not change
    assert FORCE.with_windows(K=(0.0, 0.3)).waves[2] == WaveSpec(
        'K', VALLEY, 0.0, 0.3, pick='first', min_prominence=0.05
    )
    assert SCALE.with_picks(K=('first', 0.1)).waves[2] == WaveSpec(
        'K', VALLEY, 0.02, 0.15, pick='first', min_prominence=0.1
    )
    with pytest.raises(ValueError, match='not'):
        SCALE.with_picks(L=('first', 0.1))


# -- force K: the first prominent valley after J -------------------------------------------

# a force beat (N): I valley 20 ms, J peak 86 ms after the onset (as the model's force)
FORCE_IJ = ([0.020, 0.086], [-1.0, 1.5])


def test_force_k_is_the_first_prominent_valley_not_the_deepest():
    # two valleys after J, both in the 0.02-0.25 s K window; the second is deeper
    times, amps = [*FORCE_IJ[0], 0.170, 0.300], [*FORCE_IJ[1], -0.6, -1.0]
    x = bumps(times, amps)
    res = detect_waves(x, FS, 50.0, FORCE)
    i, j, k = res.waves
    assert i.found and j.found and k.found
    assert k.time_after_onset == pytest.approx(0.170, abs=2e-5)
    assert k.amplitude == pytest.approx(-0.6, rel=2e-3)
    assert res.pair('J', 'K').interval == pytest.approx(0.084, abs=3e-5)
    # the same window with the deepest-minimum rule takes the later valley
    deepest = detect_waves(x, FS, 50.0, FORCE.with_picks(K=('extreme', 0.0)))
    assert deepest.wave('K').time_after_onset == pytest.approx(0.300, abs=2e-5)
    # I and J are unchanged by K's rule
    assert deepest.waves[:2] == res.waves[:2]


def test_force_k_skips_a_ripple_below_the_prominence_threshold():
    # J, then a 20 mN dip (< 1 % of the 2.5 N peak-to-peak) at 130 ms, then K at 190 ms
    x = bumps([*FORCE_IJ[0], 0.190], [*FORCE_IJ[1], -0.6])
    x = x + bumps([0.130], [-0.02], width_s=0.004)
    ripple_first = detect_waves(x, FS, 50.0, FORCE.with_picks(K=('first', 0.0)))
    assert ripple_first.wave('K').time_after_onset == pytest.approx(0.130, abs=1e-3)
    k = detect_waves(x, FS, 50.0, FORCE).wave('K')
    assert k.found and k.time_after_onset == pytest.approx(0.190, abs=2e-5)
    # the threshold is relative to the beat (onset to end): just above the ripple's
    # prominence skips it, just below keeps it
    beat, dip = x[50:], 130  # the beat from its onset; the dip's sample in it
    assert beat[dip] < min(beat[dip - 1], beat[dip + 1])
    rel = float(prominences(-beat, np.array([dip]))[0] / np.ptp(beat))
    assert 0.005 < rel < 0.01  # under 0.02 / 2.5: J's tail lifts the dip a little
    for threshold, t in ((0.99 * rel, 0.130), (1.01 * rel, 0.190)):
        got = detect_waves(x, FS, 50.0, FORCE.with_picks(K=('first', threshold))).wave('K')
        assert got.time_after_onset == pytest.approx(t, abs=1e-3)
    # a notch on the falling edge after J (a local minimum of prominence 1.8 %, the largest
    # ripple seen before K on the model cohort) is skipped as well
    x = bumps([*FORCE_IJ[0], 0.190], [*FORCE_IJ[1], -0.6]) + bumps([0.115], [-0.1], width_s=0.002)
    beat = x[50:]
    assert float(prominences(-beat, np.array([116]))[0] / np.ptp(beat)) == pytest.approx(
        0.018, abs=1e-3
    )
    assert detect_waves(x, FS, 50.0, FORCE.with_picks(K=('first', 0.0))).wave(
        'K'
    ).time_after_onset == pytest.approx(0.116, abs=1e-3)
    assert detect_waves(x, FS, 50.0, FORCE).wave('K').time_after_onset == pytest.approx(
        0.190, abs=2e-5
    )


def test_force_k_missing_when_no_valley_is_prominent_enough():
    x = bumps(*FORCE_IJ) + bumps([0.150, 0.200], [-0.02, -0.03], width_s=0.004)
    res = detect_waves(x, FS, 50.0, FORCE)
    assert res.wave('J').found and not res.wave('K').found
    assert res.wave('K').missing_reason == (
        "no local minimum 0.020-0.250 s after J with prominence >= 5 % of the beat's "
        'peak-to-peak range (2 local minima below it)'
    )
    assert math.isnan(res.wave('K').time_after_onset) and not res.pair('J', 'K').valid
    one = detect_waves(
        bumps(*FORCE_IJ) + bumps([0.150], [-0.02], width_s=0.004), FS, 50.0, FORCE
    ).wave('K')
    assert one.missing_reason.endswith('(1 local minimum below it)')
    # no local minimum at all: the plain reason, as for the other waves
    ramp = bumps(*FORCE_IJ) - np.clip((np.arange(700) - 50.0) / FS - 0.12, 0, None)
    none = detect_waves(ramp, FS, 50.0, FORCE, end=50.0 + 0.33 * FS).wave('K')
    assert none.missing_reason == 'no local minimum 0.020-0.250 s after J'


def test_extreme_pick_with_a_prominence_threshold():
    # deepest local minimum in the window: a tiny ripple on a descent that goes on past it
    t = (np.arange(700) - 50.0) / FS
    x = bumps([*FORCE_IJ[0], 0.170], [*FORCE_IJ[1], -0.5]) - 6.0 * np.clip(t - 0.22, 0, None)
    x = x + bumps([0.320], [-0.04], width_s=0.002)
    beat = x[50:]
    assert float(prominences(-beat, np.array([320]))[0] / np.ptp(beat)) < 0.01
    spec = FORCE.with_picks(K=('extreme', 0.0))
    assert detect_waves(x, FS, 50.0, spec).wave('K').time_after_onset == pytest.approx(
        0.320, abs=1e-3
    )
    spec = FORCE.with_picks(K=('extreme', 0.05))
    assert detect_waves(x, FS, 50.0, spec).wave('K').time_after_onset == pytest.approx(
        0.170, abs=2e-5
    )


def test_prominences_match_scipy():
    scipy_signal = pytest.importorskip('scipy.signal')
    rng = np.random.default_rng(3)
    signals = [
        rng.normal(size=400),
        np.round(np.cumsum(rng.normal(size=400)) * 2) / 2,  # plateaus and ties
        bumps([0.02, 0.086, 0.17, 0.3], [-1.0, 1.5, -0.6, -1.0]),
    ]
    for x in signals:
        for s in (x, -x):
            peaks, _ = scipy_signal.find_peaks(s)
            assert peaks.size > 0
            ref = scipy_signal.peak_prominences(s, peaks)[0]
            np.testing.assert_allclose(prominences(s, peaks), ref, rtol=0, atol=1e-12)


def test_the_scale_and_wrist_rules_are_unchanged():
    for spec in (SCALE, WRIST):
        assert all(w.pick == 'extreme' and w.min_prominence == 0 for w in spec.waves)
    k = FORCE.waves[2]
    assert (k.label, k.polarity, k.start_s, k.end_s, k.pick, k.min_prominence) == (
        'K',
        VALLEY,
        0.02,
        0.25,
        'first',
        0.05,
    )
    assert [(w.pick, w.min_prominence) for w in FORCE.waves[:2]] == [('extreme', 0.0)] * 2


def model_run(duration=40.0, fs=FS, seed=1):
    waves = simulate_subject(
        Subject(), fs, duration, first_onset=0.5, variability=Variability.typical(), rng=seed
    )
    force = 3.3e-4 * (waves.p1 - waves.p2) - 5.6e-4 * (waves.p0 - waves.p1)
    out = simulate(force, fs)
    return waves, force, out


def test_model_beats_have_every_wave_in_order():
    waves, force, out = model_run()
    records, spans = analyse(FS, waves.p0, out.x5, out.a2, force)
    assert spans == []
    valid = [r for r in records if r.valid]
    assert len(valid) >= 40
    for r in valid:
        for sig in (r.scale, r.wrist, r.force):
            times = [w.time_after_onset for w in sig.waves]
            assert all(w.found for w in sig.waves), (r.beat_index, sig)
            assert times == sorted(times) and times[-1] < r.duration
    # onsets are the generator's feet (intersecting tangent: a few ms after the exact foot)
    ref = waves.onset_times
    for r in valid:
        assert np.min(np.abs(ref - r.onset_time)) < 0.015


def test_chunking_and_interleaving_do_not_change_results():
    waves, force, out = model_run(duration=30.0)
    whole, _ = analyse(FS, waves.p0, out.x5, out.a2, force)
    rng = np.random.default_rng(5)
    an = WaveAnalyzer(FS)
    got, pos, n = [], {'p': 0, 'l': 0, 'f': 0}, force.size
    while min(pos.values()) < n:
        which = str(rng.choice(['p', 'l', 'f']))
        a = pos[which]
        k = int(rng.choice([0, 1, 3, 50, 333, 2000]))
        if which == 'p':
            got += an.add_pressure(a, waves.p0[a : a + k])
        elif which == 'l':
            got += an.add_limb(a, out.x5[a : a + k], out.a2[a : a + k])
        else:
            got += an.add_force(a, force[a : a + k])
        pos[which] = min(n, a + k)
    got += an.flush()
    assert got == whole and len(whole) > 25
    assert max(an.buffered_samples.values()) < 10 * FS


def test_gaps_mark_beats_invalid_or_restart():
    waves, force, out = model_run(duration=30.0)
    an = WaveAnalyzer(FS)
    an.add_force(0, force)
    an.add_limb(0, out.x5[:12000], out.a2[:12000])  # 12000-12400 lost
    an.add_limb(12400, out.x5[12400:], out.a2[12400:])
    records = an.add_pressure(0, waves.p0) + an.flush()
    bad = [r for r in records if not r.valid]
    over = [
        r
        for r in bad
        if 'gap in the scale_displacement stream at samples 12000-12400' in r.invalid_reason
    ]
    for r in over:
        assert r.onset_sample_index < 12400 + 3 and r.onset_sample_index + r.duration * FS > 11990
    # the beats starting in the 3 s after the gap: settling (the analyzer cannot tell lost
    # messages from a restarted body filter, so it assumes the restart)
    settling = [r for r in bad if r not in over]
    assert (
        over
        and settling
        and all(
            'limb BCG settling after the gap at samples 12000-12400' in r.invalid_reason
            and 12400 <= r.onset_sample_index < 12400 + 3 * FS
            for r in settling
        )
    )
    assert all(r.valid for r in records if r.onset_sample_index >= 12400 + 3 * FS)
    an0 = WaveAnalyzer(FS, settle_s=0.0)  # settle_s 0: gap beats only
    an0.add_force(0, force)
    an0.add_limb(0, out.x5[:12000], out.a2[:12000])
    an0.add_limb(12400, out.x5[12400:], out.a2[12400:])
    assert [r for r in an0.add_pressure(0, waves.p0) + an0.flush() if not r.valid] == over
    with pytest.raises(ValueError, match='settle_s'):
        WaveAnalyzer(FS, settle_s=-1.0)
    # a gap in the pressure stream: flagged span, beats resume after it
    an = WaveAnalyzer(FS)
    an.add_force(0, force)
    an.add_limb(0, out.x5, out.a2)
    recs = an.add_pressure(0, waves.p0[:10000]) + an.add_pressure(10500, waves.p0[10500:])
    recs += an.flush()
    assert any(
        s.reason == 'gap in the pressure stream' and (s.start, s.stop) == (10000, 10500)
        for s in an.spans
    )
    assert not any(
        r.onset_sample_index < 10500 < r.onset_sample_index + r.duration * FS for r in recs
    )
    assert max(r.onset_time for r in recs) > 25
    # beat numbers go on over the gap: one number per beat, in order
    assert [r.beat_index for r in recs] == list(range(len(recs)))
