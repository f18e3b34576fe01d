"""Tests of the aortic force model, paper eq. 1 (bcg_nodes.core.aorta)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcg_nodes.core.aorta import (
    AortaParams,
    ascending_component,
    descending_component,
    force_bcg,
)
from bcg_nodes.core.streaming import simulate
from bcg_nodes.core.units import PA_PER_MMHG as MMHG

pytestmark = pytest.mark.unit


def pressures(n: int = 2000, fs: float = 1000.0) -> tuple[np.ndarray, ...]:
    """Three delayed, differently shaped pulses around 80-120 mmHg (Pa)."""
    t = np.arange(n) / fs

    def pulse(delay: float, amp: float) -> np.ndarray:
        tb = np.mod(t - delay, 0.8)
        return (80 + amp * np.exp(-0.5 * ((tb - 0.12) / 0.05) ** 2)) * MMHG

    return pulse(0.0, 40.0), pulse(0.02, 42.0), pulse(0.07, 50.0)


def test_default_areas_are_the_documented_diameters() -> None:
    p = AortaParams()
    assert p.area_ascending == 5.6e-4 and p.area_descending == 3.3e-4
    assert math.pi * 26.7e-3**2 / 4 == pytest.approx(p.area_ascending, rel=0.01)
    assert math.pi * 20.6e-3**2 / 4 == pytest.approx(p.area_descending, rel=0.01)


def test_eq1_and_its_components_sum_exactly() -> None:
    p0, p1, p2 = pressures()
    params = AortaParams(area_ascending=6.1e-4, area_descending=2.9e-4)
    f = force_bcg(p0, p1, p2, params)
    expected = 2.9e-4 * (p1 - p2) - 6.1e-4 * (p0 - p1)
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    asc = ascending_component(p0, p1, params)
    desc = descending_component(p1, p2, params)
    np.testing.assert_allclose(asc, -6.1e-4 * (p0 - p1), rtol=1e-14)
    np.testing.assert_allclose(desc, 2.9e-4 * (p1 - p2), rtol=1e-14)
    assert np.abs(asc + desc - f).max() <= 1e-12 * np.abs(f).max()


def test_signs_and_linearity() -> None:
    # a root-to-arch gradient pushes the body footward; arch-to-outlet headward
    assert force_bcg(101.0, 100.0, 100.0) < 0
    assert force_bcg(100.0, 101.0, 100.0) > 0
    assert force_bcg(100.0, 100.0, 99.0) > 0
    # a uniform pressure exerts no net force
    assert force_bcg(13000.0, 13000.0, 13000.0) == 0.0
    a, b = pressures(), pressures(fs=700.0)
    combo = force_bcg(*(2.0 * x - 0.5 * y for x, y in zip(a, b)))
    np.testing.assert_allclose(combo, 2.0 * force_bcg(*a) - 0.5 * force_bcg(*b), atol=1e-12)


def test_decomposition_through_the_body_model() -> None:
    """The chain is linear: the limb BCG of F is the sum of those of its two components
    (the basis of the paper's Fig. 4 decomposition)."""
    fs = 1000.0
    p0, p1, p2 = pressures()
    whole = simulate(force_bcg(p0, p1, p2), fs)
    asc = simulate(ascending_component(p0, p1), fs)
    desc = simulate(descending_component(p1, p2), fs)
    for name in ('x5', 'x2', 'a2'):
        y = getattr(whole, name)
        s = getattr(asc, name) + getattr(desc, name)
        assert np.abs(y - s).max() <= 1e-12 * np.abs(y).max()


def test_broadcasting() -> None:
    p0, p1, _ = pressures(10)
    f = force_bcg(p0, p1, 80 * MMHG)
    assert f.shape == (10,)
    grid = force_bcg(p0[:, None], p1[None, :], 0.0)
    assert grid.shape == (10, 10)
    with pytest.raises(ValueError, match=r'do not broadcast: p0 \(10,\), p1 \(3,\)'):
        force_bcg(p0, p1[:3], 0.0)


@pytest.mark.parametrize('name', ['area_ascending', 'area_descending'])
@pytest.mark.parametrize('bad', [0.0, -3.3e-4, math.nan, math.inf])
def test_invalid_areas_are_rejected_naming_the_parameter(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=rf'AortaParams\.{name} = .*finite and > 0'):
        AortaParams(**{name: bad})


def test_replace_and_non_numbers() -> None:
    assert AortaParams().replace(area_descending=3e-4).area_descending == 3e-4
    with pytest.raises(ValueError, match="unknown AortaParams parameter.*'A_A'.*area_ascending"):
        AortaParams().replace(A_A=1e-4)
    with pytest.raises(ValueError, match=r'AortaParams\.area_ascending'):
        AortaParams(area_ascending='5.6 cm2')  # type: ignore[arg-type]


@pytest.mark.parametrize('which', ['p0', 'p1', 'p2'])
def test_non_finite_pressure_is_rejected_with_name_and_index(which: str) -> None:
    ps = dict(zip(('p0', 'p1', 'p2'), (np.array(x) for x in pressures(50))))
    ps[which][17] = np.nan
    with pytest.raises(ValueError, match=rf'{which} at index 17 is nan'):
        force_bcg(ps['p0'], ps['p1'], ps['p2'])
    with pytest.raises(ValueError, match='inf'):
        ascending_component(np.inf, 0.0)
