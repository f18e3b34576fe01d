"""Tests of the continuous 5-DOF body model (bcg_nodes.core.body)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from bcg_nodes.core.body import (
    DISPLACEMENTS,
    OUTPUTS,
    BodyParams,
    damping_matrix,
    dc_gain,
    frequency_response,
    mass_matrix,
    modes,
    state_space,
    stiffness_matrix,
    transfer_function,
)

pytestmark = pytest.mark.unit

P = BodyParams()
NAMES = BodyParams.names()


def test_defaults_are_table_1_in_si_units() -> None:
    expected = dict(
        m1=9.0, m2=8.0, m3=23.0, m4=25.0, m5=2.5,
        c12=271.0, c13=53.0, c14=1056.0, c34=32.0, c45=1141.0, c5=722.0,
        k12=40.7e3, k13=3.15e3, k14=31.3e3, k34=2.28e3, k45=425.3e3, k5=833.0e3,
    )  # fmt: skip
    assert P.as_dict() == expected
    assert len(NAMES) == 17


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('bad', [-1.0, 0.0, math.nan, math.inf, -math.inf])
def test_invalid_value_is_rejected_naming_the_parameter(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=rf'BodyParams\.{name} = ') as info:
        BodyParams(**{name: bad})
    assert '> 0' in str(info.value)


@pytest.mark.parametrize('bad', [True, '9', None, 1 + 2j])
def test_non_numbers_are_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match=r'BodyParams\.m1'):
        BodyParams(m1=bad)  # type: ignore[arg-type]


def test_replace_and_from_mapping_validate_and_list_valid_names() -> None:
    assert P.replace(c14=1200).c14 == 1200.0
    assert BodyParams.from_mapping({'k5': 1e6}).k5 == 1e6
    assert BodyParams.from_mapping({}, base=P.replace(m2=7.0)).m2 == 7.0
    with pytest.raises(ValueError, match="unknown body model parameter.*'k6'.*valid names.*k5"):
        P.replace(k6=1.0)
    with pytest.raises(ValueError, match="'mass'"):
        BodyParams.from_mapping({'mass': 3.0})
    with pytest.raises(ValueError, match=r'BodyParams\.c5 = -2\.0'):
        P.replace(c5=-2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.m1 = 3.0  # type: ignore[misc]


def test_matrices_topology() -> None:
    m, c, k = mass_matrix(P), damping_matrix(P), stiffness_matrix(P)
    assert np.array_equal(np.diag(np.diag(m)), m)
    for mat, prefix in ((c, 'c'), (k, 'k')):
        assert np.array_equal(mat, mat.T)
        # only m5 is tied to ground: row sums vanish except the scale's
        np.testing.assert_allclose(mat.sum(axis=1), [0, 0, 0, 0, getattr(P, prefix + '5')])
        assert mat[0, 1] == -getattr(P, prefix + '12')
        assert mat[3, 4] == -getattr(P, prefix + '45')
        assert mat[1, 2] == mat[1, 3] == mat[1, 4] == mat[0, 4] == mat[2, 4] == 0.0
    assert np.all(np.linalg.eigvalsh(k) > 0)


def test_dc_gain_of_scale_is_one_over_k5_and_static_deflection_is_headward() -> None:
    g = dc_gain(P, DISPLACEMENTS)
    assert g[4] == pytest.approx(1.0 / P.k5, rel=1e-12)
    assert np.all(g > 0)  # positive (headward) force lifts every mass
    assert g[1] == pytest.approx(g[0], rel=1e-12)  # the arms hang on m1 only
    x5, x2, a2 = dc_gain(P)
    assert (x5, x2) == (g[4], g[1]) and a2 == 0.0
    for p in (P.replace(k5=1e6), P.replace(k45=1e5, c14=10.0)):
        assert dc_gain(p, ['x5'])[0] == pytest.approx(1.0 / p.k5, rel=1e-12)
    np.testing.assert_allclose(frequency_response(P, 0.0).real, dc_gain(P), rtol=1e-12)


def test_state_space_matches_frequency_response_including_feedthrough() -> None:
    outs = ('x5', 'x2', 'a2', 'v3', 'a1')
    ss = state_space(P, outs)
    assert ss.A.shape == (10, 10) and ss.B.shape == (10, 1) and ss.C.shape == (5, 10)
    np.testing.assert_array_equal(ss.D[:, 0], [0, 0, 0, 0, 1.0 / P.m1])
    f = np.array([0.3, 2.35, 11.0, 113.0, 900.0])
    direct = frequency_response(P, f, outs)
    for j, fj in enumerate(f):
        s = 2j * np.pi * fj
        h = ss.C @ np.linalg.solve(s * np.eye(10) - ss.A, ss.B)[:, 0] + ss.D[:, 0]
        np.testing.assert_allclose(h, direct[:, j], rtol=1e-9)
    w = 2 * np.pi * f
    np.testing.assert_allclose(direct[2], -(w**2) * direct[1], rtol=1e-12)


def test_transfer_functions_eq2_match_direct_evaluation() -> None:
    f = np.geomspace(0.05, 2000.0, 60)
    s = 2j * np.pi * f
    a = state_space(P).A
    for out in (*OUTPUTS, 'x1', 'x3', 'x4', 'v2', 'a5'):
        num, den = transfer_function(P, out)
        assert den.size == 11 and den[0] == 1.0
        h = np.polyval(num, s) / np.polyval(den, s)
        np.testing.assert_allclose(h, frequency_response(P, f, [out])[0], rtol=1e-9)
    num_x2, den = transfer_function(P, 'x2')
    num_a2, _ = transfer_function(P, 'a2')
    np.testing.assert_allclose(num_a2, np.polymul(num_x2, [1, 0, 0]), rtol=1e-15)
    np.testing.assert_allclose(
        np.sort_complex(np.roots(den)), np.sort_complex(np.linalg.eigvals(a)), rtol=1e-9
    )
    # H_s has relative degree 4 (F -> m1 -> m4 -> m5 through dampers), H_w degree 1
    assert den.size - transfer_function(P, 'x5')[0].size == 4
    assert den.size - num_a2.size == 1


def test_modes_at_defaults() -> None:
    md = modes(P)
    np.testing.assert_allclose(
        md.frequency_hz, [2.35151, 7.59974, 15.16202, 16.57533, 112.95161], rtol=1e-5
    )
    np.testing.assert_allclose(
        md.damping_ratio, [0.120252, 0.438913, 0.911910, 0.183190, 0.540999], rtol=1e-5
    )
    assert np.all(np.diff(md.frequency_hz) > 0)
    lam = np.linalg.eigvals(state_space(P).A)
    assert np.all(lam.real < 0)
    np.testing.assert_allclose(
        np.sort(np.abs(lam)), np.sort(np.repeat(2 * np.pi * md.frequency_hz, 2)), rtol=1e-12
    )


def test_overdamped_mode_reports_damping_ratio_one() -> None:
    md = modes(P.replace(c5=2e5))  # a very stiff damper on the scale makes a real pole
    assert np.any(md.eigenvalues.imag == 0.0)
    np.testing.assert_allclose(md.damping_ratio[md.eigenvalues.imag == 0.0], 1.0)


def test_undriven_system_decays_from_a_nonzero_state() -> None:
    a = state_space(P).A
    z0 = np.r_[1e-3 * np.arange(1, 6), 1e-2 * np.ones(5)]
    norms = [np.linalg.norm(scipy.linalg.expm(a * t) @ z0) for t in (0.0, 1.0, 5.0, 15.0)]
    assert norms[-1] < 1e-8 * norms[0]
    assert norms[3] < norms[2] < norms[0]


def test_invalid_output_names() -> None:
    with pytest.raises(ValueError, match="unknown output 'x6'"):
        state_space(P, ['x6'])
    with pytest.raises(ValueError, match="unknown output 'acc2'"):
        frequency_response(P, 1.0, ['acc2'])
    with pytest.raises(ValueError, match='empty'):
        dc_gain(P, [])


@pytest.mark.unit
def test_describe_param_names_every_field_with_its_si_unit() -> None:
    from bcg_nodes.core.body import describe_param

    units = {'m': '(kg;', 'c': '(N·s/m;', 'k': '(N/m;'}
    lines = {name: describe_param(name) for name in BodyParams().as_dict()}
    assert len(lines) == 17 and len(set(lines.values())) == 17
    for name, line in lines.items():
        assert units[name[0]] in line, line
    assert describe_param('m1') == 'mass of head + upper torso (kg; paper Table 1)'
    assert describe_param('k5') == 'stiffness of scale platform-ground (N/m; paper Table 1)'
    with pytest.raises(KeyError):
        describe_param('q1')
