"""Calibration (paper eq. 4): targets, the penalty J, the typical beat, parameter recovery."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from bcg_nodes.core.aorta import force_bcg
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import representative_waves
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.calibration import (
    MISSING_FACTOR,
    TERMS,
    CalibrationResult,
    Targets,
    calibrate,
    model_amplitudes,
    objective,
    penalty,
)
from bcg_nodes.core.cohort import generate_cohort
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.subject import simulate
from bcg_nodes.core.waves import SCALE, WRIST, detect_waves
from bcg_nodes.plots import plot_convergence

pytestmark = pytest.mark.unit

NOMINAL = BodyParams()
TRUE = NOMINAL.replace(c14=1.3 * NOMINAL.c14, c5=0.8 * NOMINAL.c5, k5=1.2 * NOMINAL.k5)
PAIRS = ('scale_ij', 'scale_jk', 'wrist_jk', 'wrist_kl')


@pytest.fixture(scope='module')
def rep() -> AorticWaves:
    """The representative beat of the task's cohort (20 subjects, 20 s at 500 Hz)."""
    subjects = generate_cohort(20, rng=2019)
    return representative_waves([simulate(s, 500.0, 20.0, first_onset=0.3) for s in subjects])


@pytest.fixture(scope='module')
def synthetic(rep) -> Targets:
    """Targets made by the model itself at TRUE (the four Table 2 pair terms)."""
    return Targets.from_amplitudes(model_amplitudes(TRUE, rep))


# -- targets and J ----------------------------------------------------------------------------


def test_default_targets_are_table2_experiment():
    assert Targets().terms() == {
        'scale_ij': 1.72,
        'scale_jk': 1.65,
        'wrist_jk': 73.0,
        'wrist_kl': 52.0,
    }


@pytest.mark.parametrize(
    'name, value',
    [
        ('scale_ij', -1.0),
        ('wrist_kl', 0.0),
        ('scale_jk', math.nan),
        ('wrist_j', math.inf),
        ('scale_i', True),
        ('wrist_jk', '73'),
    ],
)
def test_invalid_targets_are_refused_with_the_field_named(name, value):
    with pytest.raises(ValueError, match=rf'Targets\.{name} = .* must be finite and > 0'):
        Targets(**{name: value})


def test_targets_need_one_term_and_known_terms():
    with pytest.raises(ValueError, match='set at least one'):
        Targets(scale_ij=None, scale_jk=None, wrist_jk=None, wrist_kl=None)
    with pytest.raises(ValueError, match='unknown term'):
        Targets.from_amplitudes({'scale_ij': 1.0}, terms=['scale_xy'])


def test_penalty_hand_example():
    targets = Targets(scale_ij=2.0, scale_jk=1.0, wrist_jk=50.0, wrist_kl=None, wrist_k=10.0)
    model = {'scale_ij': 1.0, 'scale_jk': 1.5, 'wrist_jk': 60.0, 'wrist_kl': 1e9, 'wrist_k': 10.0}
    # (1-2)^2/2 + (1.5-1)^2/1 + (60-50)^2/50 + 0 ; wrist_kl is not a target
    assert penalty(model, targets) == pytest.approx(0.5 + 0.25 + 2.0)
    assert penalty({n: Targets().terms()[n] for n in PAIRS}) == 0.0


def test_missing_amplitudes_give_a_large_finite_penalty():
    targets = Targets()
    model = {'scale_ij': 1.72, 'scale_jk': math.nan, 'wrist_jk': 73.0}  # wrist_kl absent
    assert penalty(model, targets) == pytest.approx(MISSING_FACTOR * (1.65 + 52.0))


# -- the typical beat -------------------------------------------------------------------------


@pytest.mark.slow
def test_amplitude_definitions_are_consistent(rep):
    a = model_amplitudes(NOMINAL, rep)
    assert set(a) == set(TERMS)
    # pair = sum of the two single-wave amplitudes about the onset baseline
    assert a['scale_ij'] == pytest.approx(a['scale_i'] + a['scale_j'], rel=1e-12)
    assert a['scale_jk'] == pytest.approx(a['scale_j'] + a['scale_k'], rel=1e-12)
    assert a['wrist_jk'] == pytest.approx(a['wrist_j'] + a['wrist_k'], rel=1e-12)
    assert a['wrist_kl'] == pytest.approx(a['wrist_l'] + a['wrist_k'], rel=1e-12)
    # the orders of magnitude of Table 2 (um, mm/s^2)
    assert 0.5 < a['scale_ij'] < 5 and 0.5 < a['scale_jk'] < 5
    assert 20 < a['wrist_jk'] < 200 and 10 < a['wrist_kl'] < 200


@pytest.mark.slow
def test_steady_state_equals_repeated_beats_through_run_model(rep):
    """The exact periodic response vs the pipeline's filter on the beat repeated 8 times,
    last beat, waves by the project's detector (parabola): agree to 0.1 %."""
    n = rep.n_samples
    sim = run_model(np.tile(rep.p0, 8), np.tile(rep.p1, 8), np.tile(rep.p2, 8), rep.fs)
    m = 3
    x5 = sim.scale_displacement[-n - m :] * 1e6
    a2 = sim.wrist_acceleration[-n - m :] * 1e3
    x5, a2 = np.r_[x5, x5[m : 2 * m]], np.r_[a2, a2[m : 2 * m]]
    s = detect_waves(x5, rep.fs, m, SCALE, end=m + n)
    w = detect_waves(a2, rep.fs, m, WRIST, end=m + n)
    ref = {
        'scale_ij': s.pair('I', 'J').amplitude,
        'scale_jk': -s.pair('J', 'K').amplitude,
        'wrist_jk': -w.pair('J', 'K').amplitude,
        'wrist_kl': w.pair('K', 'L').amplitude,
    }
    a = model_amplitudes(NOMINAL, rep)
    for name in PAIRS:
        assert a[name] == pytest.approx(ref[name], rel=1e-3), name


@pytest.mark.slow
def test_inputs_force_array_recordings_shift_and_rate_agree(rep):
    a = model_amplitudes(NOMINAL, rep)
    force = force_bcg(rep.p0, rep.p1, rep.p2)
    from_force = model_amplitudes(NOMINAL, force, rep.fs)
    k = 37  # the beat rolled, its onset said so
    rolled = rep.replace(
        p0=np.roll(rep.p0, k),
        p1=np.roll(rep.p1, k),
        p2=np.roll(rep.p2, k),
        onset_times=np.array([k / rep.fs]),
    )
    shifted = model_amplitudes(NOMINAL, rolled)
    upsampled = model_amplitudes(NOMINAL, rep, 2000.0)
    for name in TERMS:
        assert from_force[name] == pytest.approx(a[name], rel=1e-12)
        assert shifted[name] == pytest.approx(a[name], rel=1e-9)
        assert upsampled[name] == pytest.approx(a[name], rel=2e-3)
    with pytest.raises(ValueError, match='fs'):
        model_amplitudes(NOMINAL, force)


@pytest.mark.slow
def test_one_evaluation_is_fast(rep):
    objective(NOMINAL, rep)
    t0 = time.perf_counter()
    for _ in range(50):
        j = objective(NOMINAL, rep)
    per_call = (time.perf_counter() - t0) / 50
    assert math.isfinite(j) and j > 0
    assert per_call < 0.02  # ~1-3 ms here, including the beat preparation


def test_flat_force_misses_every_wave_and_j_stays_finite():
    targets = Targets(scale_i=0.5, wrist_l=10.0)
    j = objective(NOMINAL, np.zeros(400), 500.0, targets=targets)
    assert j == pytest.approx(MISSING_FACTOR * sum(targets.terms().values()))


# -- calibration ------------------------------------------------------------------------------


def _check_recovered(result: CalibrationResult) -> None:
    for name in ('c14', 'c5', 'k5'):
        assert getattr(result.params, name) == pytest.approx(getattr(TRUE, name), rel=0.02), name
    assert result.j_after < 1e-6 * result.j_before
    for name in PAIRS:
        assert result.amplitudes_after[name] == pytest.approx(
            result.targets.terms()[name], rel=1e-4
        )


@pytest.mark.slow
def test_recovers_known_parameters_global(rep, synthetic):
    result = calibrate(rep, targets=synthetic)  # default: differential evolution
    _check_recovered(result)
    assert result.initial == NOMINAL and result.free == ('c14', 'c5', 'k5')
    assert result.j_before == pytest.approx(objective(NOMINAL, rep, targets=synthetic))
    assert result.j_after == pytest.approx(objective(result.params, rep, targets=synthetic))
    # untouched parameters stay at the start
    for name in set(BodyParams.names()) - set(result.free):
        assert getattr(result.params, name) == getattr(NOMINAL, name)
    # history: starts at the start, best-so-far never rises, then a polish
    h = result.history
    assert h[0].iteration == 0 and h[0].stage == 'start' and h[0].j == result.j_before
    assert h[0].values == {n: getattr(NOMINAL, n) for n in result.free}
    js = np.array([e.j for e in h])
    assert np.all(np.diff(js) <= 1e-12 * js[0])
    assert js[-1] == pytest.approx(result.j_after)
    assert {e.stage for e in h} == {'start', 'global', 'polish'}
    assert result.n_iterations == len(h) - 1 and result.n_evaluations >= h[-1].n_evaluations


@pytest.mark.slow
@pytest.mark.parametrize('method', ['Nelder-Mead', 'L-BFGS-B'])
def test_recovers_known_parameters_local(rep, synthetic, method):
    result = calibrate(rep, targets=synthetic, method=method)
    _check_recovered(result)
    assert result.success and result.method == method


@pytest.mark.slow
def test_bounds_are_respected(rep, synthetic):
    bounds = {'c14': (0.9 * NOMINAL.c14, 1.1 * NOMINAL.c14)}  # excludes the true 1.3x
    result = calibrate(rep, targets=synthetic, bounds=bounds, method='Nelder-Mead')
    assert result.bounds['c14'] == bounds['c14']
    assert result.bounds['k5'] == (NOMINAL.k5 / 4, NOMINAL.k5 * 4)  # default 0.25-4x
    for entry in result.history:
        for name, value in entry.values.items():
            lo, hi = result.bounds[name]
            assert lo <= value <= hi
    assert result.params.c14 == pytest.approx(1.1 * NOMINAL.c14, rel=1e-6)
    assert 'c14' in result.at_bound
    assert result.j_after < result.j_before


@pytest.mark.slow
def test_more_free_parameters(rep, synthetic):
    result = calibrate(
        rep,
        targets=synthetic,
        free=('c14', 'c5', 'k5', 'c12'),
        method='Nelder-Mead',
        options={'maxiter': 40},
    )
    assert result.free == ('c14', 'c5', 'k5', 'c12')
    assert set(result.history[-1].values) == set(result.free)
    assert result.j_after < result.j_before


@pytest.mark.slow
@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'free': ()}, 'free is empty'),
        ({'free': ('c14', 'x9')}, 'unknown free parameter'),
        ({'free': ('c5', 'c5')}, 'twice'),
        ({'method': 'BFGS'}, 'not supported'),
        ({'bounds': {'c14': (2000.0, 1000.0)}}, 'low < high'),
        ({'bounds': {'c14': (0.0, 1000.0)}}, 'low < high'),
        ({'bounds': {'c14': (2000.0, 3000.0)}}, 'outside its bounds'),
        ({'bounds': {'k12': (1.0, 1e6)}}, 'not free parameters'),
    ],
)
def test_invalid_arguments(rep, kwargs, match):
    with pytest.raises(ValueError, match=match):
        calibrate(rep, **kwargs)


@pytest.mark.slow
def test_plot_convergence_writes_png(rep, synthetic, tmp_path):
    result = calibrate(rep, targets=synthetic, method='Nelder-Mead')
    path = plot_convergence(result, tmp_path / 'convergence.png')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'c14' in result.summary() and 'J ' in result.summary()
