"""Tests of the parametric sensitivity analysis (bcg_nodes.core.sensitivity, paper eq. 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bcg_nodes.core.body import BodyParams, frequency_response, stiffness_matrix
from bcg_nodes.core.sensitivity import (
    GROUPS,
    PAPER_MOST_CRITICAL,
    compare_with_paper,
    criticality,
    derivative,
    most_critical,
    rank,
    sensitivity,
    typical_force_spectrum,
)
from bcg_nodes.plots import plot_sensitivities

pytestmark = pytest.mark.unit

P = BodyParams()
NAMES = BodyParams.names()
F_CHECK = np.geomspace(0.1, 60.0, 41)


@pytest.mark.parametrize('output', ['x5', 'a2'])
def test_all_17_sensitivities_match_central_finite_differences(output: str) -> None:
    h0 = frequency_response(P, F_CHECK, (output,))[0]
    analytic = sensitivity(P, F_CHECK, output)
    raw = derivative(P, F_CHECK, output)
    rel = 1e-6
    assert list(analytic) == list(NAMES)
    for name in NAMES:
        theta = getattr(P, name)
        up = frequency_response(P.replace(**{name: theta * (1 + rel)}), F_CHECK, (output,))[0]
        down = frequency_response(P.replace(**{name: theta * (1 - rel)}), F_CHECK, (output,))[0]
        fd = (up - down) / (2 * rel * h0)
        np.testing.assert_allclose(analytic[name], fd, rtol=1e-5, atol=1e-8, err_msg=name)
        np.testing.assert_allclose(
            raw[name] * theta / h0, analytic[name], rtol=1e-12, atol=1e-14, err_msg=name
        )


def test_dc_limits_scale() -> None:
    s = sensitivity(P, 0.0, 'x5')
    assert s['k5'] == pytest.approx(-1.0, abs=1e-12)  # H_s(0) = 1/k5
    for name in NAMES:
        assert np.shape(s[name]) == ()
        if name != 'k5':  # no mass or damper acts statically; k5 alone carries the force
            assert abs(s[name]) < 1e-12, name


def test_dc_limits_wrist() -> None:
    s = sensitivity(P, 0.0, 'a2')
    for name in GROUPS['mass'] + GROUPS['damping'] + ('k12',):
        assert abs(s[name]) < 1e-12, name  # k12 carries no static force: x2 = x1 at DC
    x2_static = np.linalg.solve(stiffness_matrix(P), np.eye(5)[:, 0])[1]
    assert s['k5'] == pytest.approx(-1.0 / (P.k5 * x2_static), rel=1e-10)  # -u5 x5 k5 / x2


@pytest.mark.parametrize('output', ['x5', 'x2', 'a2', 'v3'])
def test_euler_homogeneity_sum_is_minus_one(output: str) -> None:
    # H(a M, a C, a K) = H / a at every s, so the 17 sensitivities sum to -1.
    s = sensitivity(P, np.r_[0.0, F_CHECK], output)
    np.testing.assert_allclose(sum(s.values()), -1.0, atol=1e-10)


def test_acceleration_shares_the_displacement_sensitivities() -> None:
    a, x = sensitivity(P, F_CHECK, 'a2'), sensitivity(P, F_CHECK, 'x2')
    for name in NAMES:
        np.testing.assert_allclose(a[name], x[name], rtol=1e-12, atol=1e-15)
    d_a, d_x = derivative(P, F_CHECK, 'a2'), derivative(P, F_CHECK, 'x2')
    np.testing.assert_allclose(d_a['m2'], -((2 * np.pi * F_CHECK) ** 2) * d_x['m2'], rtol=1e-12)


def test_frequency_shape_is_kept_and_bad_inputs_raise() -> None:
    f = np.linspace(1.0, 6.0, 6).reshape(2, 3)
    assert all(v.shape == (2, 3) for v in sensitivity(P, f, 'a2').values())
    with pytest.raises(ValueError, match='unknown output'):
        sensitivity(P, f, 'x6')
    with pytest.raises(ValueError, match='finite'):
        sensitivity(P, [1.0, np.nan], 'x5')
    with pytest.raises(ValueError, match='band'):
        rank(P, 'x5', band=(25.0, 0.5))
    with pytest.raises(ValueError, match='weighting'):
        rank(P, 'x5', weighting='loud')  # type: ignore[arg-type]


def test_typical_force_spectrum_is_the_beat_energy_spectrum() -> None:
    from bcg_nodes.core.sensitivity import _typical_force_beat

    beat, fs, n = _typical_force_beat(), 1000.0, 8192
    f = np.arange(n // 2 + 1) * fs / n
    esd = typical_force_spectrum(f[:400])  # up to 48.7 Hz
    np.testing.assert_allclose(
        esd, np.abs(np.fft.rfft(beat, n)[:400] / fs) ** 2, rtol=1e-9, atol=1e-15
    )
    assert np.all(esd >= 0) and esd[0] < 1e-20  # the mean is removed
    assert 0.5 < f[np.argmax(esd)] < 10.0
    assert typical_force_spectrum(np.ones((2, 2))).shape == (2, 2)


@pytest.mark.parametrize('output', ['x5', 'a2'])
@pytest.mark.parametrize('weighting', ['bcg', 'flat'])
def test_rank_is_deterministic_and_complete(output: str, weighting: str) -> None:
    first = rank(P, output, weighting=weighting)  # type: ignore[arg-type]
    assert first == rank(P, output, weighting=weighting)  # type: ignore[arg-type]
    assert sorted(n for n, _ in first) == sorted(NAMES) and len(first) == 17
    values = [v for _, v in first]
    assert values == sorted(values, reverse=True) and min(values) >= 0
    picks = most_critical(P, output, weighting=weighting)  # type: ignore[arg-type]
    assert set(picks) == set(GROUPS) and all(picks[g] in GROUPS[g] for g in GROUPS)


def test_bcg_weighted_ranking_at_table_1_matches_the_paper() -> None:
    for output, paper in PAPER_MOST_CRITICAL.items():
        assert most_critical(P, output) == paper, output


def test_custom_weighting_callable() -> None:
    flat_force = criticality(P, 'x5', weighting=lambda f: np.ones_like(f))
    assert set(flat_force) == set(NAMES)
    assert flat_force != criticality(P, 'x5')
    with pytest.raises(ValueError, match='weighting spectrum'):
        criticality(P, 'x5', weighting=lambda f: -np.ones_like(f))


def test_compare_with_paper_is_json_ready() -> None:
    out = compare_with_paper(scan_factors=(0.5, 1.0))
    text = json.dumps(out)
    assert 'not printed' in out['note']
    assert json.loads(text)['x5']['paper'] == PAPER_MOST_CRITICAL['x5']
    for output in ('x5', 'a2'):
        bcg = out[output]['bcg']
        assert all(bcg['agree'].values())
        assert all(sum(w.values()) == 8 for w in bcg['scan_winners'].values())
        assert set(bcg['top3']) == set(GROUPS)


def test_plot_writes_png(tmp_path) -> None:
    path = plot_sensitivities(P, tmp_path / 'sub' / 'sens.png')
    assert path.exists() and path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
