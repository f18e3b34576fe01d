"""scipy's compiled IIR filter loops, called without their argument handling.

``scipy.signal.lfilter`` and ``scipy.signal.sosfilt`` check and convert their arguments on
every call, which costs tens of microseconds: more than the filtering itself for the short
chunks of a stream. :func:`lfilter` and :func:`sosfilt` call the compiled loops those
functions end in -- ``scipy.signal._sigtools._linear_filter`` and
``scipy.signal._sosfilt._sosfilt``, private names of scipy (1.17) -- the way the public
functions call them, so the results are the same bit for bit. Where a scipy release does
not have them (the import fails), the public functions are used instead: same results,
only slower per call. ``tests/test_kernels.py`` runs both paths.

Both take and return the filter state, so a signal filtered in chunks equals the signal
filtered at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import signal

try:  # lfilter's loop for a denominator of more than one coefficient
    from scipy.signal._sigtools import _linear_filter
except ImportError:  # another scipy layout: the public function
    _linear_filter = None
try:  # sosfilt's loop over second-order sections
    from scipy.signal._sosfilt import _sosfilt
except ImportError:  # another scipy layout: the public function
    _sosfilt = None

__all__ = ['PRIVATE_KERNELS', 'lfilter', 'sosfilt']

PRIVATE_KERNELS = _linear_filter is not None and _sosfilt is not None
"""Whether this scipy has both private loops (else the public functions run)."""


def lfilter(
    b: NDArray[np.complexfloating], a: NDArray[np.complexfloating], x: np.ndarray, zi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.lfilter(b, a, x, zi=zi)`` for a 1-D ``x``: (output, final state).

    ``b``, ``a``, ``x`` and ``zi`` must already share one floating dtype (real or complex),
    ``len(a) > 1`` and ``zi`` have shape ``(max(len(a), len(b)) - 1,)``: the checks and
    conversions of the public function are skipped.
    """
    if _linear_filter is None:
        return signal.lfilter(b, a, x, zi=zi)
    return _linear_filter(b, a, x, -1, zi)


def sosfilt(
    sos: NDArray[np.float64], x: np.ndarray, zi: np.ndarray
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``scipy.signal.sosfilt(sos, x, zi=zi)`` for a float64 1-D ``x``: (output, final state).

    ``sos`` has shape (sections, 6), ``zi`` (sections, 2); the inputs are not changed.
    """
    if _sosfilt is None:
        return signal.sosfilt(sos, x, zi=zi)
    y = np.array(x, np.float64, order='C').reshape(1, -1)
    z = np.array(zi, np.float64, order='C').reshape(1, -1, 2)
    _sosfilt(sos, y, z)
    return y[0], z[0]
