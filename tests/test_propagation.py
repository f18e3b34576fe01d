"""The arterial tree and pressure propagation, checked against published physiology.

Numbers quoted: Pulse Wave Database baseline (Charlton et al. 2019); aortic PWV by age
(Reference Values for Arterial Stiffness' Collaboration 2010); pulse-pressure amplification
(McEniery et al. 2005); total arterial compliance ~1-2 ml/mmHg in young adults (Segers et
al. / Stergiopulos); peripheral resistance ~0.7-1.2 mmHg s/ml at rest.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import optimize

from bcg_nodes.core import pulse_metrics
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import (
    BASELINE_TREE,
    SITES,
    ArterialParams,
    ArterialTree,
    Segment,
    Windkessel,
)
from bcg_nodes.core.beat_shape import generate_p0
from bcg_nodes.core.perturbation import _pulse, perturb, ppa_reach
from bcg_nodes.core.propagation import (
    EjectionFlow,
    PressurePropagator,
    central_from_peripheral,
    ejection_flow,
    propagate,
    propagate_periodic,
)
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, _steady_beat, fit_subject, simulate
from bcg_nodes.core.units import PA_PER_MMHG, mmhg_to_pa, pa_to_mmhg

pytestmark = pytest.mark.unit

ML_PER_MMHG = 1e-6 / PA_PER_MMHG  # m^3/Pa per ml/mmHg
MMHG_S_PER_ML = PA_PER_MMHG / 1e-6  # Pa s/m^3 per mmHg s/ml


def foot_delay(p0: np.ndarray, px: np.ndarray, fs: float) -> float:
    """Median foot-to-foot delay of px behind p0 over at least 5 beats found in both, s."""
    d = pulse_metrics.foot_delay(p0, px, fs, min_pairs=5)
    assert math.isfinite(d)
    return d


@pytest.fixture(scope='module')
def old_and_young() -> dict[str, AorticWaves]:
    out = {}
    for name, pwv, sv in (('young', 6.0, 75e-6), ('older', 10.0, 65e-6)):
        subject = Subject(
            heart_rate_bpm=70.0,
            sbp=mmhg_to_pa(115.0),
            dbp=mmhg_to_pa(70.0),
            flow=EjectionFlow(stroke_volume=sv),
            arteries=ArterialParams(aortic_pwv=pwv),
        )
        out[name] = simulate(subject, 1000.0, 12.0, first_onset=0.3)
    return out


# --- the tree ---------------------------------------------------------------------------------


def test_baseline_tree_matches_the_pulse_wave_database_subject() -> None:
    tree = ArterialTree()
    assert tree.site_distance('arch') == pytest.approx(0.119, abs=1e-9)
    assert tree.site_distance('iliac_bifurcation') == pytest.approx(0.464, abs=1e-9)
    assert 5.0 < tree.aortic_pwv < 6.5  # 25-year-old: ~5-6 m/s
    r = tree.total_resistance / MMHG_S_PER_ML
    c = tree.total_compliance / ML_PER_MMHG
    assert 0.6 < r < 1.0, r  # mmHg s/ml
    assert 1.2 < c < 2.5, c  # ml/mmHg
    assert 1.0 < tree.total_resistance * tree.total_compliance < 2.0  # diastolic tau, s
    assert len(tree.segments) == len(BASELINE_TREE) > 70


def test_tree_rejects_broken_structure_and_parameters() -> None:
    root = Segment('root', None, 0.1, 0.01, 0.001, 4e5)
    with pytest.raises(ValueError, match='no children and no bed'):
        ArterialTree(segments=[root])
    with pytest.raises(ValueError, match='parent'):
        ArterialTree(
            segments=[
                dataclasses.replace(root, bed=Windkessel(1e7, 1e8, 1e-9)),
                Segment('x', 'nope', 0.1, 0.01, 0.001, 4e5, Windkessel(1e7, 1e8, 1e-9)),
            ]
        )
    for bad in (
        dict(aortic_pwv=1.0),
        dict(length_scale=-1.0),
        dict(resistance_scale=0.0),
        dict(compliance_scale=float('nan')),
        dict(distal_reflection=100.0),
    ):
        with pytest.raises(ValueError, match='outside'):
            ArterialParams(**bad)
    with pytest.raises(ValueError, match='unknown site'):
        ArterialTree().site_distance('elbow')


def test_aortic_pwv_parameter_is_reached_and_lengths_scale() -> None:
    for pwv in (4.0, 9.5, 15.0):
        assert ArterialTree(ArterialParams(aortic_pwv=pwv)).aortic_pwv == pytest.approx(pwv)
    big = ArterialTree(ArterialParams(length_scale=1.1))
    assert big.site_distance('iliac_bifurcation') == pytest.approx(1.1 * 0.464)


def test_transfer_functions_have_the_known_shape() -> None:
    """DC: mean pressure passes (slightly less, the viscous drop); the aorta and the radial
    path amplify around 2-6 Hz (the radial/aortic modulus of generalized transfer functions
    peaks near 3-4 Hz at ~2-3x: Karamanoglu et al. 1993, Chen et al. 1997)."""
    tree = ArterialTree(ArterialParams(aortic_pwv=9.0))
    f = np.arange(0, 20, 0.05)
    for site in ('arch', 'iliac_bifurcation', 'radial', 'femoral'):
        h = tree.pressure_transfer(f, site)
        assert 0.9 < h[0].real <= 1.0 and abs(h[0].imag) < 1e-12, site
    radial = np.abs(tree.pressure_transfer(f, 'radial'))
    k = int(np.argmax(radial))
    assert 1.5 < f[k] < 6.0 and 1.4 < radial[k] < 3.5, (f[k], radial[k])


# --- propagation: physiology ------------------------------------------------------------------


def test_mean_and_diastolic_pressure_never_rise_along_the_aorta(old_and_young) -> None:
    for name, w in old_and_young.items():
        m0, m1, m2 = (pa_to_mmhg(getattr(w, k)[2000:].mean()) for k in ('p0', 'p1', 'p2'))
        assert m1 <= m0 + 1e-6 and m2 <= m1 + 1e-6, name  # falls ...
        assert m0 - m2 < 1.0, name  # ... slightly (< 1 mmHg)
        d0, d2 = (pa_to_mmhg(getattr(w, k)[2000:].min()) for k in ('p0', 'p2'))
        assert d2 <= d0 + 0.1, name


def test_pulse_pressure_is_amplified_more_in_the_young(old_and_young) -> None:
    ppa = {k: np.ptp(w.p2[2000:]) / np.ptp(w.p0[2000:]) for k, w in old_and_young.items()}
    assert 1.05 <= ppa['older'] < ppa['young'] <= 1.8, ppa


def test_foot_to_foot_delay_is_path_over_pwv(old_and_young) -> None:
    w = old_and_young['young']
    tree = ArterialTree(w.arteries)
    for site, p in (('arch', w.p1), ('iliac_bifurcation', w.p2)):
        got = foot_delay(w.p0, p, w.fs)
        expected = (
            tree.site_distance(site) / tree.aortic_pwv
            if site != 'arch'
            else tree.site_transit('arch')
        )
        assert got == pytest.approx(expected, rel=0.06, abs=2e-3), (site, got, expected)


def test_foot_to_foot_delay_is_path_over_pwv_in_a_stiff_aorta(old_and_young) -> None:
    w = old_and_young['older']
    tree = ArterialTree(w.arteries)
    got = foot_delay(w.p0, w.p2, w.fs)
    assert got == pytest.approx(tree.site_distance('iliac_bifurcation') / tree.aortic_pwv, rel=0.06)


def test_diastolic_decay_is_exponential_not_a_line(old_and_young) -> None:
    w = old_and_young['older']
    on = w.onset_indices
    a, b = on[3], on[4]
    t = np.arange(a, b) / w.fs
    late = slice(int(0.45 * (b - a)), b - a - int(0.02 * w.fs))  # after the notch wave
    x, y = t[late] - t[late][0], pa_to_mmhg(w.p0[a:b][late])
    line = np.polyval(np.polyfit(x, y, 1), x)
    (amp, tau, base), _ = optimize.curve_fit(
        lambda s, a_, k, c: a_ * np.exp(-s / k) + c,
        x,
        y,
        p0=(y[0] - y[-1], 1.0, y[-1]),
        maxfev=20000,
    )
    expo = amp * np.exp(-x / tau) + base
    rms = lambda r: float(np.sqrt(np.mean(r**2)))  # noqa: E731
    print('diastole rms: exponential', rms(y - expo), 'line', rms(y - line), 'tau', tau)
    assert rms(y - expo) < 0.5 and rms(y - expo) < 0.25 * rms(y - line)
    assert 0.3 < tau < 5.0


def test_root_pressure_has_the_shape_of_an_aortic_wave(old_and_young) -> None:
    """A notch at the end of ejection; late-systolic augmentation (systolic pressure above
    the pressure at peak flow, Murgo et al., Circulation 62:105, 1980) that grows with PWV
    at a fixed ejection and periphery."""
    for name, w in old_and_young.items():
        on = w.onset_indices
        p = w.p0[on[3] : on[4]]
        te = 0.413 - 0.0017 * 70.0
        notch = slice(int((te - 0.01) * w.fs), int((te + 0.06) * w.fs))
        d = np.diff(p[notch])
        assert np.any(d[:-1] < 0) and np.any(d[1:] > 0), name  # a local minimum: incisura
    fitted = fit_subject(Subject(arteries=ArterialParams(aortic_pwv=8.0))).subject
    augmentation = []
    for pwv in (6.0, 9.0, 12.0):
        s = dataclasses.replace(fitted, arteries=fitted.arteries.replace(aortic_pwv=pwv))
        p0, _, fs = _steady_beat(s, n=1024)
        at_peak_flow = p0[int(round(fitted.flow.peak_flow_time * fs))]
        augmentation.append(pa_to_mmhg(p0.max() - at_peak_flow))
    assert 0 < augmentation[0] < augmentation[1] < augmentation[2], augmentation


def test_p0_feet_are_the_ejection_onsets(old_and_young) -> None:
    for w in old_and_young.values():
        for k in w.onset_indices[1:-1]:
            seg = w.p0[k - 20 : k + 20]
            assert abs(int(np.argmin(seg)) - 20) <= 1
        got = pulse_metrics.feet(w.p0, w.fs)
        bias = [got[np.argmin(np.abs(got - t))] - t for t in w.onset_times[1:-1]]
        assert abs(np.median(bias)) < 0.004  # tangent foot within 4 ms


# --- streaming ------------------------------------------------------------------------------


def test_propagator_is_chunk_invariant_with_flat_memory() -> None:
    fs = 250.0
    g = generate_p0(
        fs,
        40.0,
        heart_rate_bpm=75,
        sbp=mmhg_to_pa(125),
        dbp=mmhg_to_pa(75),
        variability=Variability.typical(),
        rng=3,
    )
    whole = propagate(g.p0, fs, ArterialParams(aortic_pwv=8.0))
    prop = PressurePropagator(fs, ArterialParams(aortic_pwv=8.0))
    rng = np.random.default_rng(0)
    out, i = [], 0
    sizes = []
    while i < g.p0.size:
        n = int(rng.choice([1, 3, 17, 64, 500, 4000]))
        out.append(prop.process(g.p0[i : i + n]))
        sizes.append(prop.history_samples)
        i += n
    np.testing.assert_allclose(np.concatenate(out, axis=1), whole, rtol=0, atol=1e-8)
    assert set(sizes) == {prop.n_taps - 1}
    assert prop.process(np.array([])).shape == (2, 0)
    prop.reset()
    np.testing.assert_allclose(prop.process(g.p0[:100]), whole[:, :100], atol=1e-8)


def test_propagator_rejects_bad_input_clearly() -> None:
    prop = PressurePropagator(500.0)
    with pytest.raises(ValueError, match='sample 2 of the chunk is nan'):
        prop.process(np.array([1e4, 1e4, np.nan]))
    with pytest.raises(ValueError, match='1-D'):
        prop.process(np.ones((2, 3)))
    with pytest.raises(ValueError, match='sample rate'):
        PressurePropagator(-5.0)


def test_periodic_and_streaming_propagation_agree_in_steady_state() -> None:
    fs = 400.0
    fitted = fit_subject(Subject(arteries=ArterialParams(aortic_pwv=8.0)))
    w = simulate(fitted, fs, 10.0, first_onset=0.0)
    k = w.onset_indices[5]
    n = int(round(fs * 60.0 / fitted.subject.heart_rate_bpm))
    per = propagate_periodic(w.p0[k : k + n], fs, w.arteries)
    np.testing.assert_allclose(per[1], w.p2[k : k + n], atol=mmhg_to_pa(0.05))


# --- fitting, flow --------------------------------------------------------------------------


def test_fit_subject_hits_the_targets_or_says_why() -> None:
    fitted = fit_subject(
        Subject(
            heart_rate_bpm=65.0,
            sbp=mmhg_to_pa(135.0),
            dbp=mmhg_to_pa(75.0),
            arteries=ArterialParams(aortic_pwv=11.0),
        )
    )
    assert pa_to_mmhg(fitted.steady_p0.max()) == pytest.approx(135.0, abs=0.5)
    assert pa_to_mmhg(fitted.steady_p0.min()) == pytest.approx(75.0, abs=0.5)
    assert 70e-6 <= fitted.subject.flow.stroke_volume <= 120e-6  # as near 70 ml as it can
    easy = fit_subject(
        Subject(
            sbp=mmhg_to_pa(110.0), dbp=mmhg_to_pa(75.0), arteries=ArterialParams(aortic_pwv=9.0)
        )
    )
    assert easy.subject.flow.stroke_volume == 70e-6  # the beds could do it alone
    with pytest.raises(ValueError, match='cannot reach'):
        fit_subject(
            Subject(
                sbp=mmhg_to_pa(250.0), dbp=mmhg_to_pa(60.0), flow=EjectionFlow(stroke_volume=20e-6)
            )
        )
    with pytest.raises(ValueError, match='outflow pressure'):
        Subject(sbp=mmhg_to_pa(60.0), dbp=mmhg_to_pa(20.0))


def test_ejection_flow_holds_the_stroke_volume() -> None:
    fs = 2000.0
    on = np.array([0.0, 0.8, 1.6])
    t = np.arange(int(1.6 * fs)) / fs
    q = ejection_flow(t, on, EjectionFlow(stroke_volume=70e-6), volume_scale=[1.0, 1.2])
    assert q[: int(0.8 * fs)].sum() / fs == pytest.approx(70e-6, rel=2e-3)
    assert q[int(0.8 * fs) :].sum() / fs == pytest.approx(84e-6, rel=2e-3)
    assert q.min() < 0  # valve-closure backflow
    with pytest.raises(ValueError, match='stroke_volume'):
        EjectionFlow(stroke_volume=-1e-6)


# --- perturbations --------------------------------------------------------------------------


def test_pwv_perturbation_shortens_the_foot_delays_by_its_factor(old_and_young) -> None:
    w = old_and_young['young']
    fast = perturb(w, pwv_change=0.2)
    np.testing.assert_array_equal(fast.p0, w.p0)
    assert fast.delays == pytest.approx((w.delays[0] / 1.2, w.delays[1] / 1.2), rel=1e-9)
    assert ArterialTree(fast.arteries).aortic_pwv == pytest.approx(1.2 * 6.0)
    measured = foot_delay(fast.p0, fast.p2, w.fs) / foot_delay(w.p0, w.p2, w.fs)
    assert measured == pytest.approx(1 / 1.2, rel=0.05)


@pytest.mark.slow
def test_ppa_perturbation_changes_p2s_pulse_by_its_factor(old_and_young) -> None:
    w = old_and_young['older']
    lo, hi = ppa_reach(w)
    assert lo < 0 < hi
    c = 0.8 * hi
    up = perturb(w, ppa_change=c)
    np.testing.assert_array_equal(up.p0, w.p0)
    ratio = lambda x: _pulse(x.p2, x) / _pulse(x.p0, x)  # noqa: E731
    base = perturb(w)
    assert ratio(up) / ratio(base) == pytest.approx(1 + c, abs=1e-3)
    assert _pulse(up.p1, up) == pytest.approx(_pulse(base.p1, base), rel=0.03)
    assert up.delays == pytest.approx(base.delays)
    with pytest.raises(ValueError, match='out of reach'):
        perturb(w, ppa_change=0.5)
    with pytest.raises(ValueError, match='no arterial tree'):
        perturb(w.replace(arteries=None), pwv_change=0.1)


# --- central pressure from a peripheral one ---------------------------------------------------


@pytest.mark.parametrize('site', ['brachial', 'radial', 'femoral', 'finger'])
def test_central_estimate_inverts_the_peripheral_transfer(site: str, old_and_young) -> None:
    w = old_and_young['older']
    tree = ArterialTree(w.arteries)
    peripheral = propagate(w.p0, w.fs, tree, sites=(site,))[0]
    est = central_from_peripheral(peripheral, w.fs, site, tree)
    inner = slice(2 * int(w.fs), -2 * int(w.fs))
    err = pa_to_mmhg(est[inner] - w.p0[inner])
    assert np.sqrt(np.mean(err**2)) < 1.5, site  # band-limited to 10-15 Hz
    sbp_gap = pa_to_mmhg(peripheral[inner].max() - w.p0[inner].max())
    assert sbp_gap > 0, site  # peripheral SBP is higher
    assert pa_to_mmhg(abs(peripheral[inner].mean() - w.p0[inner].mean())) < 8.0


def test_sites_are_documented() -> None:
    assert {
        'aortic_root',
        'arch',
        'iliac_bifurcation',
        'brachial',
        'radial',
        'femoral',
        'finger',
    } <= set(SITES)
    assert all(s.description for s in SITES.values())
    assert math.isfinite(ArterialTree().site_transit('finger'))
