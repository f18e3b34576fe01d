"""Delays of uniformly sampled signals, to a fraction of a sample.

`fractional_delay` shifts a signal by any number of samples (quintic B-spline interpolant,
`scipy.ndimage.shift`); `estimate_delay` measures the delay of one signal behind another
(cross-correlation peak refined by maximising the correlation coefficient over the
fractional lag). Used for pressure-wave transit times; times in s, delays in samples where
named so.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, optimize

from bcg_nodes.core.errors import InputError

__all__ = ['estimate_delay', 'fractional_delay']


def fractional_delay(x: np.ndarray, delay: float, *, periodic: bool = False) -> np.ndarray:
    """Delay a uniformly sampled signal by a (fractional) number of samples.

    ``y[n] = x(n - delay)`` with ``x(.)`` the quintic B-spline interpolant of the samples
    (`scipy.ndimage.shift`, order 5): no rounding to whole samples. An integer delay
    reproduces the samples exactly; a 7 Hz sine sampled at 125 Hz is delayed with a
    relative error below 1e-6. Unlike a Fourier (linear-phase) delay, the influence of a
    sample decays geometrically with distance, so a step in a real record (a flush, a
    saturated plateau) does not ring through the whole signal.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal.
    delay : float
        Delay in samples; negative advances the signal.
    periodic : bool
        True if `x` holds exactly one period (e.g. a representative beat): the delay wraps
        around. False: values before the start (after the end) are the first (last) sample
        held, so the first ``ceil(delay)`` outputs (last ``ceil(-delay)``) repeat it.

    Returns
    -------
    ndarray, shape (n,)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise InputError(f'x must be 1-D with >= 2 samples, got shape {x.shape}')
    return ndimage.shift(x, delay, order=5, mode='grid-wrap' if periodic else 'nearest')


def estimate_delay(
    reference: np.ndarray,
    delayed: np.ndarray,
    fs: float,
    *,
    max_delay: float = 0.3,
    periodic: bool = False,
) -> float:
    """Delay of `delayed` behind `reference`, to a small fraction of a sample.

    The integer lag of the cross-correlation peak within ``+-max_delay`` is refined by
    maximising the correlation coefficient between the reference and the delayed signal
    advanced by a fractional lag (`fractional_delay`), over the reference's inner part
    (the ends, ``max_delay`` long, left out). Normalising by both signals' energy over the
    same samples makes it unbiased: a plain cross-correlation of finite records is biased
    by ~0.5 ms for 20 s of BP. An affine change of the delayed copy (gain and offset, e.g.
    PPA) does not bias it.

    Parameters
    ----------
    reference, delayed : ndarray, shape (n,)
        Signals on the same time base.
    fs : float
        Sample rate, Hz.
    max_delay : float
        Largest |delay| searched, s.
    periodic : bool
        One-period signals: circular shifts, all samples used.

    Returns
    -------
    float
        Delay, s (positive: `delayed` lags `reference`).
    """
    a = np.asarray(reference, dtype=float)
    b = np.asarray(delayed, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f'signals must be 1-D of one length, got {a.shape} and {b.shape}')
    margin = 0 if periodic else int(math.ceil(max_delay * fs)) + 2
    if a.size < 4 * margin or a.size < 8:
        raise InputError(
            f'signals of {a.size} samples are too short to search delays up to '
            f'{max_delay:g} s: need >= {max(8, 4 * margin)} samples'
        )
    inner = slice(margin, a.size - margin)
    ref = a[inner] - a[inner].mean()

    def neg_corr(lag: float) -> float:  # -correlation coefficient at a lag (samples)
        seg = fractional_delay(b, -lag, periodic=periodic)[inner]
        seg = seg - seg.mean()
        return -float(ref @ seg / math.sqrt((ref @ ref) * (seg @ seg)))

    m = a.size if periodic else 2 * a.size
    xc = np.fft.irfft(np.fft.rfft(b - b.mean(), m) * np.conj(np.fft.rfft(a - a.mean(), m)), m)
    lags = np.fft.fftfreq(m, 1.0 / m)  # 0, 1, ..., -1 in samples
    allowed = np.abs(lags) <= max_delay * fs
    k0 = lags[allowed][np.argmax(xc[allowed])]
    best = optimize.minimize_scalar(
        neg_corr, bounds=(k0 - 1.0, k0 + 1.0), method='bounded', options={'xatol': 1e-5}
    )
    return float(best.x) / fs
