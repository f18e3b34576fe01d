r"""Discretisation of the body model (paper eq. 2) at one sample rate.

The force samples ``u[n]`` (N, at ``fs``) are turned into a continuous force and the
continuous 5-DOF model of :mod:`bcg_nodes.core.body` is integrated *exactly* over every
sampling interval, in modal coordinates:

1. **Pre-equaliser** ``c = e * u``: a 7-tap symmetric FIR, :data:`EQUALISER_TAPS`, the
   least-squares fit (relative error, ``E(0) = 1`` exactly) of
   :math:`1/\mathrm{sinc}^4(\theta/2)` on :math:`\theta \in [0, 0.6\pi]` (0..0.3 fs).
   It depends on neither ``fs`` nor the parameters.
2. **Cubic B-spline hold**: the continuous force is
   :math:`u(t) = \sum_k c[k]\,\beta_3(t f_s - k)` (twice continuously differentiable,
   spectrum :math:`\mathrm{sinc}^4(\omega T/2)`, which the pre-equaliser undoes in band).
3. **Exact modal integration**: with :math:`A = V\Lambda V^{-1}` each mode obeys
   :math:`q[n] = \lambda q[n-1] + \sum_{m=-1}^{2} D_m c[n-m]`, :math:`\lambda = e^{pT}`,
   :math:`D_m = T\,b\,I_{m-1}(pT)`, where :math:`I_j` integrates spline piece ``j``
   against :math:`e^{p(t_n - t)}` (closed form in :math:`\varphi_1..\varphi_4`, one batched
   ``expm``). Equaliser and hold fold into one 10-tap drive kernel per mode
   (:data:`WINDOW` inputs feed each output). The output is
   :math:`y(t_n) = C z(t_n) + D u(t_n)`. The DC gain is exact.

Output ``n`` needs input up to ``n + 4`` (3 samples for the symmetric equaliser, 1 for
the spline): :data:`LATENCY` = 4 samples of look-ahead. The values are not delayed: output
``n`` is the model at the time of input ``n``. :func:`discretise` returns the
:class:`Discretisation` (modal poles, drive kernel, output map, frequency response);
:mod:`bcg_nodes.core.streaming` runs it on a stream.

Accuracy (measured, default parameters, worst over outputs x5, x2, a2)
----------------------------------------------------------------------
Discrete vs continuous frequency response, worst over fs = 100, 1000 and 10000 Hz:

===========  ===============  ===========
band         magnitude error  phase error
===========  ===============  ===========
0..0.25 fs   0.22 %           0.07 deg
0..0.30 fs   1.9 %            0.24 deg
0..0.35 fs   9.0 %            0.97 deg
0..0.40 fs   26 %             4.0 deg
===========  ===============  ===========

The phase maxima occur at fs = 100 Hz (the 113 Hz mode is above Nyquist); at 1 and
10 kHz the phase error is <= 0.03 deg up to 0.3 fs.

Why this method: alternatives, measured the same way up to 0.25 fs (worst output):
zero-order hold 11 % / 45 deg (1082 % on a2 at 100 Hz); bilinear 63 % / 29 deg; impulse
invariance fails on a2 (H_w decays only as 1/f, relative degree 1); first-order
(triangle) hold 21.5 % / 0.6 deg, the sinc^2 droop. Triangle hold + a 5- or 7-tap
equaliser still errs 2.8-3.1 % on a2 at 1 and 10 kHz: the hold's spectral images alias
through the slowly decaying a2 response (image/baseband weight (1/3)^2 at 0.25 fs,
which no periodic equaliser can change). The cubic spline's images weigh (1/3)^4, so a2
aliasing drops to 0.2 %, for one extra sample of latency. A quadratic spline (same
latency) leaves 0.6-1.3 % on a2; 5 equaliser taps 0.77 %, 9 taps no better on a2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from bcg_nodes.core.body import OUTPUTS, BodyParams, state_space
from bcg_nodes.core.errors import ParameterError

__all__ = [
    'EQUALISER_TAPS',
    'LATENCY',
    'WINDOW',
    'Discretisation',
    'check_fs',
    'discretise',
]

_N_EQ = 7  # equaliser taps (symmetric)
_EQ_BAND = 0.3  # fit band, fraction of fs
_HALF_EQ = (_N_EQ - 1) // 2
#: Samples of look-ahead: output n is emitted once input n + LATENCY has arrived.
LATENCY: int = _HALF_EQ + 1
#: Inputs that feed one output: ``u[n-5 .. n+4]`` for output n.
WINDOW: int = 2 * LATENCY + 2

# Cubic B-spline beta_3 on its four unit pieces [j, j+1], j = -2..1, as polynomials in
# tau = t - j (ascending powers).
_SPLINE_PIECES = (
    np.array(
        [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 3.0, 3.0, -3.0],
            [4.0, 0.0, -6.0, 3.0],
            [1.0, -3.0, 3.0, -1.0],
        ]
    )
    / 6.0
)


def _design_equaliser(n_taps: int = _N_EQ, band: float = _EQ_BAND) -> NDArray[np.float64]:
    """Symmetric FIR with E(0) = 1 minimising sum (E sinc^4 - 1)^2 on [0, 2 pi band]."""
    half = (n_taps - 1) // 2
    theta = np.linspace(0.0, 2.0 * np.pi * band, 4001)
    s4 = np.sinc(theta / (2.0 * np.pi)) ** 4  # np.sinc(x) = sin(pi x)/(pi x)
    k = np.arange(1, half + 1)
    basis = (2.0 * np.cos(np.outer(theta, k)) - 2.0) * s4[:, None]
    a = np.linalg.lstsq(basis, 1.0 - s4, rcond=None)[0]
    return np.concatenate([a[::-1], [1.0 - 2.0 * a.sum()], a])


#: The 7 pre-equaliser taps e[-3..3] (symmetric, sum exactly 1).
EQUALISER_TAPS: NDArray[np.float64] = _design_equaliser()
EQUALISER_TAPS.setflags(write=False)


def _phi(a: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """phi_0..phi_4 of each a: phi_k(a) = sum_j a^j/(j+k)!, shape (len(a), 5)."""
    m = np.zeros((a.size, 5, 5), dtype=complex)
    m[:, 0, 0] = a
    m[:, 0, 1] = m[:, 1, 2] = m[:, 2, 3] = m[:, 3, 4] = 1.0
    return scipy.linalg.expm(m)[:, 0, :]


def _spline_taps(a: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """I_j(a) = int_0^1 e^{a(1-tau)} beta_3 piece j (tau) dtau, j = -2..1; shape (n, 4)."""
    phi = _phi(a)  # int_0^1 e^{a(1-tau)} tau^k dtau = k! phi_{k+1}(a)
    moments = phi[:, 1:] * np.array([1.0, 1.0, 2.0, 6.0])
    return moments @ _SPLINE_PIECES.T


def check_fs(fs: float) -> float:
    """``fs`` as a float when it is a finite sample rate > 0 (Hz); else ValueError."""
    try:
        value = float(fs)
    except (TypeError, ValueError):
        raise ParameterError(f'fs = {fs!r} is not a sample rate: give a number in Hz') from None
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(
            f'fs = {fs!r} Hz is not allowed: the sample rate must be finite and > 0 '
            f'(accuracy is verified for 100 Hz .. 10 kHz)'
        )
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class Discretisation:
    """The body model discretised at one sample rate (see the module docstring).

    Build with :func:`discretise`. All arrays are read-only.

    Attributes
    ----------
    fs : float
        Sample rate in Hz.
    params : BodyParams
        Model parameters.
    outputs : tuple of str
        Output names (see :func:`bcg_nodes.core.body.state_space`).
    poles : ndarray, shape (10,)
        Continuous eigenvalues :math:`p_i` of ``A`` (1/s).
    eigenvalues : ndarray, shape (10,)
        Discrete modal poles :math:`e^{p_i T}`.
    drive : ndarray, shape (10, 10)
        ``drive[w, i]``: weight of input ``u[n - 5 + w]`` in the interval integral of mode
        ``i`` ending at sample ``n``.
    output_matrix : ndarray, shape (p, 10)
        Modal output matrix :math:`C V`.
    feedthrough : ndarray, shape (p,)
        ``D`` (nonzero only for ``a1``).
    feed_kernel : ndarray, shape (10,)
        Weights of ``u[n-5 .. n+4]`` giving the interpolated force at :math:`t_n`.
    modal_basis, modal_inverse : ndarray, shapes (10, 10)
        :math:`V` and :math:`V^{-1}` (state :math:`z = Vq`).
    """

    fs: float
    params: BodyParams
    outputs: tuple[str, ...]
    poles: NDArray[np.complex128]
    eigenvalues: NDArray[np.complex128]
    drive: NDArray[np.complex128]
    output_matrix: NDArray[np.complex128]
    feedthrough: NDArray[np.float64]
    feed_kernel: NDArray[np.float64]
    modal_basis: NDArray[np.complex128]
    modal_inverse: NDArray[np.complex128]

    @property
    def latency(self) -> int:
        """Look-ahead in samples (:data:`LATENCY`)."""
        return LATENCY

    def frequency_response(self, f_hz: ArrayLike) -> NDArray[np.complex128]:
        """Frequency response of the discrete filter at ``f_hz`` (Hz), per output.

        Returns
        -------
        ndarray of complex, shape ``(len(outputs),) + shape(f_hz)``
            :math:`H_d(e^{j 2\\pi f/f_s})`, same units as
            :func:`bcg_nodes.core.body.frequency_response`, output index aligned with
            input index (the emission latency is not a delay of the values).
        """
        f = np.asarray(f_hz, dtype=float)
        theta = 2.0 * np.pi * f.ravel() / self.fs
        shifts = LATENCY + 1 - np.arange(WINDOW)  # window w holds u[n - shift]
        zpow = np.exp(-1j * np.outer(theta, shifts))  # (n_f, 10)
        drive = zpow @ self.drive  # (n_f, n_modes)
        modal = drive / (1.0 - self.eigenvalues[None, :] * np.exp(-1j * theta)[:, None])
        h = modal @ self.output_matrix.T + np.outer(zpow @ self.feed_kernel, self.feedthrough)
        return h.T.reshape((len(self.outputs),) + f.shape)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def discretise(
    params: BodyParams | None, fs: float, outputs: Sequence[str] = OUTPUTS
) -> Discretisation:
    """Discretise the continuous body model at ``fs`` (cubic-spline hold + equaliser).

    Parameters
    ----------
    params : BodyParams or None
        Model parameters; ``None`` means the paper's Table 1 values.
    fs : float
        Sample rate in Hz (> 0; accuracy verified for 100 Hz .. 10 kHz).
    outputs : sequence of str, optional
        Output names; default ``("x5", "x2", "a2")``.

    Returns
    -------
    Discretisation

    Raises
    ------
    ValueError
        If ``fs`` is invalid, or the parameters give a (nearly) defective system matrix
        whose modal form would be inaccurate.
    """
    params = BodyParams() if params is None else params
    if not isinstance(params, BodyParams):
        raise TypeError(f'params must be a BodyParams, got {type(params).__name__}')
    fs = check_fs(fs)
    ss = state_space(params, outputs)
    lam, v = np.linalg.eig(ss.A)
    cond = np.linalg.cond(v)
    if not np.isfinite(cond) or cond > 1e10:
        raise ParameterError(
            f'the parameters give a (nearly) repeated eigenvalue (eigenvector condition '
            f'number {cond:.3g}); the modal discretisation would be inaccurate -- change a '
            f'damping or stiffness value by a small relative amount (e.g. 1e-6)'
        )
    v_inv = np.linalg.inv(v)
    b = v_inv @ ss.B[:, 0]
    period = 1.0 / fs
    a = lam * period
    spline = _spline_taps(a)  # (10, 4): I_{m-1}, m = -1..2 (weights of c[n-m])
    # drive over the input: r[n] = sum_s g_s u[n - s], s = -4..5, g = (T b I) * e.
    g = np.stack([np.convolve(period * b[i] * spline[i], EQUALISER_TAPS) for i in range(lam.size)])
    drive = g[:, ::-1].T  # window index w holds u[n - 5 + w], i.e. s = 5 - w
    feed = np.convolve(np.array([1.0, 4.0, 1.0, 0.0]) / 6.0, EQUALISER_TAPS)[::-1]
    return Discretisation(
        fs=fs,
        params=params,
        outputs=ss.outputs,
        poles=_readonly(lam),
        eigenvalues=_readonly(np.exp(a)),
        drive=_readonly(drive),
        output_matrix=_readonly(ss.C @ v),
        feedthrough=_readonly(ss.D[:, 0].copy()),
        feed_kernel=_readonly(feed),
        modal_basis=_readonly(v),
        modal_inverse=_readonly(v_inv),
    )
