"""scipy's private filter loops (bcg_nodes.core.kernels) and their public fallbacks agree."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from bcg_nodes.core import kernels

pytestmark = pytest.mark.unit


@pytest.fixture(params=['private', 'public'])
def path(request, monkeypatch) -> str:
    """Run a test with the private kernels (where this scipy has them) and without them,
    as when their import fails."""
    if request.param == 'public':
        monkeypatch.setattr(kernels, '_linear_filter', None)
        monkeypatch.setattr(kernels, '_sosfilt', None)
    elif not kernels.PRIVATE_KERNELS:
        pytest.skip('this scipy has no private filter kernels')
    return request.param


def test_lfilter_matches_scipy_in_chunks(path):
    """A complex one-pole recursion, as the streaming filter's group scan runs it, filtered
    in two chunks with the state carried, equals scipy.signal.lfilter of the whole."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal(300) + 1j * rng.standard_normal(300)
    b = np.array([1.0 + 0.0j])
    a = np.array([1.0 + 0.0j, -0.9 * np.exp(0.3j)])
    zi = np.array([0.5 - 0.2j])
    want, want_zf = signal.lfilter(b, a, x, zi=zi)
    head, z = kernels.lfilter(b, a, x[:120], zi)
    tail, zf = kernels.lfilter(b, a, x[120:], z)
    np.testing.assert_allclose(np.concatenate([head, tail]), want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(zf, want_zf, rtol=1e-13, atol=1e-13)


def test_sosfilt_matches_scipy_in_chunks(path):
    """The onset detector's low-pass (4th-order Butterworth sections) in chunks equals
    scipy.signal.sosfilt of the whole; the inputs are left unchanged."""
    sos = signal.butter(4, 16.0, fs=250.0, output='sos')
    x = np.random.default_rng(1).standard_normal(500)
    zi = signal.sosfilt_zi(sos) * x[0]
    want, want_zf = signal.sosfilt(sos, x, zi=zi)
    x0, zi0 = x.copy(), zi.copy()
    head, z = kernels.sosfilt(sos, x[:77], zi)
    tail, zf = kernels.sosfilt(sos, x[77:], z)
    np.testing.assert_allclose(np.concatenate([head, tail]), want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(zf, want_zf, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(x, x0)
    np.testing.assert_array_equal(zi, zi0)


def test_private_and_public_paths_agree(monkeypatch):
    """Bit for bit: the private loops are what the public functions call."""
    rng = np.random.default_rng(2)
    x = rng.standard_normal(200) + 1j * rng.standard_normal(200)
    b, a, zi = np.array([1.0 + 0.0j]), np.array([1.0 + 0.0j, -0.8 + 0.1j]), np.array([0.3j])
    sos = signal.butter(2, 0.1, output='sos')
    u = rng.standard_normal(200)
    fast = kernels.lfilter(b, a, x, zi), kernels.sosfilt(sos, u, np.zeros((1, 2)))
    monkeypatch.setattr(kernels, '_linear_filter', None)
    monkeypatch.setattr(kernels, '_sosfilt', None)
    slow = kernels.lfilter(b, a, x, zi), kernels.sosfilt(sos, u, np.zeros((1, 2)))
    for f, s in zip(fast, slow):
        for a_, b_ in zip(f, s):
            np.testing.assert_allclose(a_, b_, rtol=1e-15, atol=0.0)
