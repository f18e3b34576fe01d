"""Blood-pressure core: units, P0 generator, subjects, perturbations, cohorts, averaging."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import signal

from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.averaging import fit_standardisation, mean_arteries, representative_waves
from bcg_nodes.core.beat_shape import (
    BeatShape,
    GeneratedP0,
    ejection_duration_weissler,
    evaluate_p0,
    generate_p0,
)
from bcg_nodes.core.cohort import OLDER_CARDIAC_SURGERY, YOUNG_HEALTHY, generate_cohort
from bcg_nodes.core.delay import estimate_delay, fractional_delay
from bcg_nodes.core.perturbation import perturb
from bcg_nodes.core.propagation import PressurePropagator
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, fit_subject, simulate
from bcg_nodes.core.units import (
    UnknownUnitError,
    from_pa,
    mmhg_to_pa,
    pa_to_mmhg,
    pressure_unit,
    to_pa,
)

pytestmark = pytest.mark.unit


def beat_windows(g: GeneratedP0) -> list[tuple[int, int]]:
    """(first, last) sample of each whole beat, from the exact onsets."""
    idx = g.onset_indices
    return list(zip(idx[:-1], idx[1:]))


def upstroke_times(p: np.ndarray, fs: float) -> np.ndarray:
    """Time (s) each beat's upstroke crosses half its own pulse (foot + PP/2), linearly
    interpolated between samples: a measurement independent of estimate_delay."""
    peaks, _ = signal.find_peaks(p, prominence=0.5 * np.ptp(p), distance=int(0.3 * fs))
    out = []
    for k in peaks:
        lo = max(0, k - int(0.3 * fs))
        if lo == 0:
            continue
        foot = lo + int(np.argmin(p[lo:k]))
        level = 0.5 * (p[foot] + p[k])
        i = foot + int(np.flatnonzero(p[foot : k + 1] >= level)[0])
        out.append((i - 1 + (level - p[i - 1]) / (p[i] - p[i - 1])) / fs)
    return np.array(out)


def measure_delay_ms(ref: np.ndarray, x: np.ndarray, fs: float) -> float:
    """Mean half-pulse upstroke delay of `x` behind `ref` (same beats), ms."""
    a, b = upstroke_times(ref, fs), upstroke_times(x, fs)
    b = b[np.searchsorted(b, a[0]) :][: a.size]
    n = min(a.size, b.size)
    return float(np.mean(b[:n] - a[:n]) * 1e3)


# --- units ------------------------------------------------------------------------------------


def test_units_conversions_and_aliases() -> None:
    assert mmhg_to_pa(1.0) == 133.322387415
    assert to_pa(1.0, 'kPa') == 1000.0
    assert pa_to_mmhg(mmhg_to_pa(120.0)) == pytest.approx(120.0, rel=1e-15)
    arr = np.array([80.0, 120.0])
    np.testing.assert_allclose(from_pa(to_pa(arr, 'mm Hg'), 'MMHG'), arr, rtol=1e-15)
    assert pressure_unit('mm_Hg') == 'mmHg' and pressure_unit('KPA') == 'kPa'
    with pytest.raises(UnknownUnitError, match=r"'psi'.*allowed units are Pa, kPa, mmHg"):
        pressure_unit('psi')


# --- P0 generator -----------------------------------------------------------------------------

TARGETS = [
    (hr, s, d)
    for hr, s, d in itertools.product((50, 67, 88, 120), (100, 127, 160), (60, 77, 95))
    if s - d >= 20
]


@pytest.mark.parametrize('fs', [125.0, 1000.0])
def test_p0_hits_sbp_dbp_hr_targets(fs: float) -> None:
    for hr, sbp, dbp in TARGETS:
        g = generate_p0(
            fs, 12.0, heart_rate_bpm=hr, sbp=mmhg_to_pa(sbp), dbp=mmhg_to_pa(dbp), first_onset=0.3
        )
        p = pa_to_mmhg(g.p0)
        wins = beat_windows(g)
        assert len(wins) >= 8
        maxima = np.array([p[a:b].max() for a, b in wins])
        minima = np.array([p[a : b + 1].min() for a, b in wins])
        assert np.abs(maxima - sbp).max() < 1.0, (hr, sbp, dbp)
        assert np.abs(minima - dbp).max() < 1.0, (hr, sbp, dbp)
        peaks, _ = signal.find_peaks(p, prominence=0.5 * (sbp - dbp))
        hr_measured = 60.0 * fs / np.mean(np.diff(peaks))
        assert abs(hr_measured - hr) < 1.0, (hr, sbp, dbp)


def test_p0_targets_not_met_by_a_wrong_generator() -> None:
    """The accuracy check above can fail: 2 mmHg off is detected."""
    g = generate_p0(1000.0, 5.0, heart_rate_bpm=70, sbp=mmhg_to_pa(122), dbp=mmhg_to_pa(80))
    maxima = np.array([pa_to_mmhg(g.p0[a:b]).max() for a, b in beat_windows(g)])
    assert np.abs(maxima - 120).max() > 1.0


@pytest.mark.parametrize('foot_to_peak', [0.06, 0.1, 0.15])
def test_foot_to_peak_time(foot_to_peak: float) -> None:
    fs = 1000.0
    g = generate_p0(
        fs,
        8.0,
        heart_rate_bpm=72,
        sbp=mmhg_to_pa(130),
        dbp=mmhg_to_pa(75),
        shape=BeatShape(foot_to_peak=foot_to_peak),
        first_onset=0.2,
    )
    measured = np.array(
        [
            (a + np.argmax(g.p0[a:b])) / fs - g.onset_times[k]
            for k, (a, b) in enumerate(beat_windows(g))
        ]
    )
    assert np.all((measured >= 0.06 - 1e-3) & (measured <= 0.15 + 1e-3))
    np.testing.assert_allclose(measured, foot_to_peak, atol=1.0 / fs)


def test_beat_shape_rejects_out_of_range_parameters() -> None:
    with pytest.raises(ValueError, match=r'foot_to_peak = 0.05 s is outside .*\[0.06, 0.15\]'):
        BeatShape(foot_to_peak=0.05)
    with pytest.raises(ValueError, match='notch_level \\+ notch_depth'):
        BeatShape(notch_level=0.8, notch_depth=0.2)
    with pytest.raises(ValueError, match=r'fs = 50 Hz is outside .*\[100, 10000\]'):
        generate_p0(50.0, 2.0, heart_rate_bpm=60, sbp=mmhg_to_pa(120), dbp=mmhg_to_pa(80))
    with pytest.raises(ValueError, match='cannot hold the shape.*lower the heart rate'):
        generate_p0(
            500.0,
            3.0,
            heart_rate_bpm=190,
            sbp=mmhg_to_pa(120),
            dbp=mmhg_to_pa(80),
            shape=BeatShape(ejection_duration=0.3),
        )
    with pytest.raises(ValueError, match='must exceed dbp'):
        generate_p0(500.0, 3.0, heart_rate_bpm=60, sbp=mmhg_to_pa(85), dbp=mmhg_to_pa(80))


def test_dicrotic_notch_is_visible_at_end_of_ejection() -> None:
    fs, hr, sbp, dbp = 1000.0, 75.0, 125.0, 80.0
    shape = BeatShape()
    g = generate_p0(
        fs,
        8.0,
        heart_rate_bpm=hr,
        sbp=mmhg_to_pa(sbp),
        dbp=mmhg_to_pa(dbp),
        shape=shape,
        first_onset=0.1,
    )
    for k, (a, b) in enumerate(beat_windows(g)):
        beat = pa_to_mmhg(g.p0[a:b])
        peak = int(np.argmax(beat))
        troughs, _ = signal.find_peaks(-beat[peak:])
        assert troughs.size == 1, 'one local minimum (the notch) after the systolic peak'
        notch = peak + troughs[0]
        rebound = beat[notch:].max()
        assert rebound - beat[notch] > 0.9 * shape.notch_depth * (sbp - dbp)  # >= 3 mmHg
        t_notch = (a + notch) / fs - g.onset_times[k]
        assert t_notch == pytest.approx(ejection_duration_weissler(hr), abs=2e-3)


def test_onsets_are_exact_feet_and_beats_join_continuously() -> None:
    fs = 1000.0
    var = Variability.typical()
    g = generate_p0(
        fs,
        30.0,
        heart_rate_bpm=70,
        sbp=mmhg_to_pa(125),
        dbp=mmhg_to_pa(75),
        variability=var,
        rng=7,
        first_onset=0.4567,
    )
    on, sched, shape = g.onset_times, g.schedule, g.shape
    assert on[0] == 0.4567
    np.testing.assert_array_equal(g.onset_indices, np.round(on * fs).astype(int))
    # foot: the pressure equals the beat's DBP, and is lower than just before and after
    np.testing.assert_allclose(evaluate_p0(on, sched, shape), g.beat_dbp, rtol=0, atol=1e-9)
    for eps in (1e-4, 1e-3):
        assert np.all(evaluate_p0(on - eps, sched, shape) > g.beat_dbp)
        assert np.all(evaluate_p0(on + eps, sched, shape) > g.beat_dbp)
    # continuity at the joins: left and right limits agree (the beats' DBP differ)
    assert np.std(g.beat_dbp) > mmhg_to_pa(0.5)
    left = evaluate_p0(on[1:] - 1e-9, sched, shape)
    np.testing.assert_allclose(left, g.beat_dbp[1:], rtol=0, atol=1e-3)
    # sampled: each beat's lowest sample is within one sample of the true foot
    p = g.p0
    for k in range(1, on.size - 1):
        lo = int(round((on[k] - 0.2) * fs))
        assert abs(lo + np.argmin(p[lo : lo + 400]) - g.onset_indices[k]) <= 1
    # and no jumps anywhere: successive samples differ by less than the steepest upstroke
    assert pa_to_mmhg(np.abs(np.diff(p))).max() * fs < 1500


def test_variability_is_seedable_and_has_the_requested_spread() -> None:
    kw = dict(heart_rate_bpm=70, sbp=mmhg_to_pa(120), dbp=mmhg_to_pa(75))
    var = Variability(hr_sd_bpm=3.0, sbp_sd=mmhg_to_pa(4.0), dbp_sd=mmhg_to_pa(2.0))
    a = generate_p0(250.0, 200.0, variability=var, rng=np.random.default_rng(3), **kw)
    b = generate_p0(250.0, 200.0, variability=var, rng=np.random.default_rng(3), **kw)
    c = generate_p0(250.0, 200.0, variability=var, rng=np.random.default_rng(4), **kw)
    np.testing.assert_array_equal(a.p0, b.p0)
    assert np.abs(a.p0 - c.p0).max() > mmhg_to_pa(1.0)
    assert np.std(a.beat_heart_rate_bpm) == pytest.approx(3.0, rel=0.2)
    assert np.std(pa_to_mmhg(a.beat_sbp)) == pytest.approx(4.0, rel=0.2)
    assert np.std(pa_to_mmhg(a.beat_dbp)) == pytest.approx(2.0, rel=0.2)


def test_respiratory_modulation_follows_the_breathing_sinusoid() -> None:
    var = Variability(resp_rate=0.2, resp_sbp=mmhg_to_pa(5.0), resp_hr_bpm=4.0)
    g = generate_p0(
        250.0, 60.0, heart_rate_bpm=70, sbp=mmhg_to_pa(120), dbp=mmhg_to_pa(75), variability=var
    )
    resp = np.sin(2 * np.pi * 0.2 * g.onset_times)
    np.testing.assert_allclose(pa_to_mmhg(g.beat_sbp), 120 + 5 * resp, atol=1e-9)
    np.testing.assert_allclose(g.beat_heart_rate_bpm, 70 + 4 * resp, atol=1e-9)


# --- delays ----------------------------------------------------------------------------------


def test_fractional_delay_is_band_limited_not_rounded() -> None:
    fs, f, n = 125.0, 7.3, 1000
    t = np.arange(n) / fs
    x = np.sin(2 * np.pi * f * t)
    for delay in (0.0123, 0.0571):
        y = fractional_delay(x, delay * fs)
        np.testing.assert_allclose(
            y[20:-20], np.sin(2 * np.pi * f * (t - delay))[20:-20], atol=1e-6
        )
    y = fractional_delay(x, 3.0)
    np.testing.assert_allclose(y[3:], x[:-3], atol=1e-12)
    np.testing.assert_allclose(y[:3], x[0], atol=1e-12)
    periodic = np.sin(2 * np.pi * 4 * np.arange(200) / 200)  # 4 whole cycles
    y = fractional_delay(periodic, 2.5, periodic=True)
    np.testing.assert_allclose(y, np.sin(2 * np.pi * 4 * (np.arange(200) - 2.5) / 200), atol=1e-6)


def test_estimate_delay_against_an_analytic_shift() -> None:
    fs = 125.0
    g = generate_p0(
        1000.0, 8.0, heart_rate_bpm=64, sbp=mmhg_to_pa(130), dbp=mmhg_to_pa(70), start_time=0.5
    )
    t = 0.5 + np.arange(int(7 * fs)) / fs
    ref = evaluate_p0(t, g.schedule)
    for true in (0.0171, 0.0657):
        est = estimate_delay(ref, 1.3 * evaluate_p0(t - true, g.schedule) + 500.0, fs)
        assert est == pytest.approx(true, abs=1e-4)


# --- subjects through the arterial tree --------------------------------------------------------


def test_simulated_subject_hits_its_targets_with_exact_feet() -> None:
    fs = 500.0
    subject = Subject(
        heart_rate_bpm=66.0,
        sbp=mmhg_to_pa(128.0),
        dbp=mmhg_to_pa(72.0),
        arteries=ArterialParams(aortic_pwv=9.0),
    )
    w = simulate(subject, fs, 20.0, first_onset=0.3)
    assert np.diff(w.onset_times) == pytest.approx(60.0 / 66.0)
    beats = [w.p0[a:b] for a, b in zip(w.onset_indices[:-1], w.onset_indices[1:])]
    assert pa_to_mmhg(np.mean([b.max() for b in beats])) == pytest.approx(128.0, abs=0.5)
    assert pa_to_mmhg(np.mean([b.min() for b in beats])) == pytest.approx(72.0, abs=0.5)
    for k in w.onset_indices[1:-1]:  # the foot is the end-diastolic minimum
        assert abs(int(np.argmin(w.p0[k - 10 : k + 10])) - 10) <= 1
    tree = ArterialTree(w.arteries)
    assert w.delays == pytest.approx(
        (tree.site_transit('arch'), tree.site_transit('iliac_bifurcation'))
    )
    assert tree.aortic_pwv == pytest.approx(9.0)


def test_simulate_is_seeded_and_the_tree_does_not_change_the_beats() -> None:
    kw = dict(first_onset=0.3, variability=Variability.typical())
    s = Subject(arteries=ArterialParams(aortic_pwv=8.0))
    a = simulate(s, 250.0, 15.0, rng=4, **kw)
    b = simulate(s, 250.0, 15.0, rng=4, **kw)
    c = simulate(s, 250.0, 15.0, rng=5, **kw)
    np.testing.assert_array_equal(a.p2, b.p2)
    assert not np.array_equal(a.p0, c.p0)
    stiff = simulate(Subject(arteries=ArterialParams(aortic_pwv=12.0)), 250.0, 15.0, rng=4, **kw)
    np.testing.assert_array_equal(stiff.onset_times, a.onset_times)


def test_pwv_perturbation_maps_to_the_aortic_wave_speeds() -> None:
    fs = 500.0
    w = simulate(Subject(arteries=ArterialParams(aortic_pwv=7.0)), fs, 10.0)
    for c in (-0.2, 0.1, 0.2):
        got = perturb(w, pwv_change=c)
        np.testing.assert_array_equal(got.p0, w.p0)
        assert ArterialTree(got.arteries).aortic_pwv == pytest.approx(7.0 * (1 + c))
        assert got.delays == pytest.approx((w.delays[0] / (1 + c), w.delays[1] / (1 + c)))
    same = perturb(w)  # no change: the same propagation, after its warm-up
    warm = PressurePropagator(fs, w.arteries).n_taps  # (simulate had 12 s of lead-in,
    #                                                        perturb starts at rest)
    np.testing.assert_allclose(same.p2[warm:], w.p2[warm:], atol=1e-6)
    with pytest.raises(ValueError, match='must be in'):
        perturb(w, pwv_change=-0.7)


# --- cohort, averaging, standardisation --------------------------------------------------------


@pytest.mark.slow
def test_cohort_is_seedable_and_spread_as_documented() -> None:
    a = generate_cohort(4, rng=11)
    assert len(a) == 4
    assert [x.subject for x in a] == [x.subject for x in generate_cohort(4, rng=11)]
    assert [x.subject for x in a] != [x.subject for x in generate_cohort(4, rng=12)]
    spec = OLDER_CARDIAC_SURGERY
    big = generate_cohort(50, spec, rng=5)
    values = {
        'heart_rate_bpm': [s.subject.heart_rate_bpm for s in big],
        'sbp': [s.subject.sbp for s in big],
        'dbp': [s.subject.dbp for s in big],
        'aortic_pwv': [s.subject.arteries.aortic_pwv for s in big],
        'length_scale': [s.subject.arteries.length_scale for s in big],
    }
    for name, v in values.items():
        v = np.array(v)
        sp = getattr(spec, name)
        assert v.min() >= sp.low and v.max() <= sp.high, name
        if name == 'aortic_pwv':  # redraws of unreachable subjects favour stiffer aortas
            assert sp.mean - 0.35 * sp.sd < v.mean() < sp.mean + 0.6 * sp.sd
            continue
        assert v.mean() == pytest.approx(sp.mean, abs=0.35 * sp.sd), name
        assert 0.5 * sp.sd < v.std() <= 1.15 * sp.sd, name
    volume = np.array([s.subject.flow.stroke_volume for s in big])  # drawn, or refitted
    assert volume.min() >= 40e-6 - 1e-12 and volume.max() <= 120e-6 + 1e-12
    drawn = (volume >= spec.stroke_volume.low) & (volume <= spec.stroke_volume.high)
    assert drawn.mean() >= 0.6  # 70 % keep their drawn volume (README: Stroke volume)
    pulse = np.array(values['sbp']) - np.array(values['dbp'])
    assert pulse.min() >= spec.min_pulse_pressure
    for s in big:  # every subject reaches its targets
        assert pa_to_mmhg(abs(s.steady_p0.max() - s.subject.sbp)) < 0.5
        assert pa_to_mmhg(abs(s.steady_p0.min() - s.subject.dbp)) < 0.5
    ppa = np.array([s.ppa for s in big])
    young = generate_cohort(20, YOUNG_HEALTHY, rng=5)
    assert np.mean([s.ppa for s in young]) > ppa.mean() + 0.05  # more amplification
    assert (
        np.mean([s.subject.arteries.aortic_pwv for s in young])
        < np.mean(values['aortic_pwv']) - 2.0
    )


def test_representative_wave_of_identical_beats_is_the_steady_beat() -> None:
    fs = 500.0
    fitted = fit_subject(Subject(heart_rate_bpm=75.0, arteries=ArterialParams(aortic_pwv=8.0)))
    w = simulate(fitted, fs, 10.0, first_onset=0.3)
    rep = representative_waves(w, n_samples=512)
    assert rep.periodic and rep.n_samples == 512
    assert rep.duration == pytest.approx(0.8)
    np.testing.assert_allclose(rep.p0, fitted.steady_p0, atol=mmhg_to_pa(1.0))
    # (the spline resampling of a 500 Hz wave's upstroke corner and notch: ~0.3 mmHg rms)
    assert pa_to_mmhg(np.sqrt(np.mean((rep.p0 - fitted.steady_p0) ** 2))) < 0.5
    assert rep.arteries == fitted.subject.arteries
    period_fraction = rep.delays[1] / rep.duration
    assert period_fraction == pytest.approx(w.delays[1] / 0.8)
    faster = perturb(rep, pwv_change=0.25)
    assert faster.delays[1] == pytest.approx(rep.delays[1] / 1.25)


def test_group_average_and_standardisation_hit_the_targets() -> None:
    fs = 250.0
    cohort = generate_cohort(6, rng=2)
    rng = np.random.default_rng(9)
    recs = [simulate(s, fs, 15.0, variability=Variability.typical(), rng=rng) for s in cohort]
    group = representative_waves(recs)
    periods = [np.diff(r.onset_times).mean() for r in recs]
    assert group.duration == pytest.approx(np.mean(periods), rel=1e-3)
    mean_sbp = np.mean([s.subject.sbp for s in cohort])
    assert pa_to_mmhg(group.p0.max()) == pytest.approx(pa_to_mmhg(mean_sbp), abs=6.0)
    assert group.arteries == mean_arteries([r.arteries for r in recs])
    target_mean, target_dia = mmhg_to_pa(88.0), mmhg_to_pa(70.0)
    std = fit_standardisation(group, target_mean=target_mean, target_diastolic=target_dia)
    scaled = [std.apply(r) for r in recs]
    again = representative_waves(scaled)
    assert pa_to_mmhg(again.p0.mean()) == pytest.approx(88.0, abs=1e-6)
    assert pa_to_mmhg(again.p0.min()) == pytest.approx(70.0, abs=1e-6)
    ratio = lambda w: np.ptp(w.p2) / np.ptp(w.p0)  # noqa: E731
    assert ratio(again) == pytest.approx(ratio(group), rel=1e-9)
    with pytest.raises(ValueError, match='group-average representative beat'):
        fit_standardisation(recs[0], target_mean=target_mean, target_diastolic=target_dia)


def test_representative_waves_needs_onsets() -> None:
    w = simulate(Subject(), 250.0, 5.0).replace(onset_times=None)
    with pytest.raises(ValueError, match='no onset_times: detect the beat onsets first'):
        representative_waves(w)
