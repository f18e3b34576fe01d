r"""Discretisation of the body model (paper eq. 2) and a chunk-invariant streaming filter.

Method
------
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
   ``expm``). Equaliser and hold fold into one 10-tap drive kernel per mode. The
   output is :math:`y(t_n) = C z(t_n) + D u(t_n)`. The DC gain is exact.

The recursion runs in ``scipy.signal.lfilter`` (``zi = lambda q[n-1]``) for long runs and
as a blocked matrix scan for runs up to 512 samples (see ``_Modal``); the state carried
between chunks is the **physical** state ``z(t_n) = [x1..x5, v1..v5]`` (m, m/s) of the
continuous model at the last emitted sample, :attr:`StreamingBodyFilter.state`.

Latency
-------
Output ``n`` needs input up to ``n + 4`` (3 samples for the symmetric equaliser, 1 for
the spline): :meth:`StreamingBodyFilter.process` emits output ``n`` once input ``n + 4``
has arrived (:data:`LATENCY` = 4 samples: 40 ms at 100 Hz, 4 ms at 1 kHz, 0.4 ms at
10 kHz). The values are not delayed: output ``n`` is the model at the time of input
``n``. :meth:`StreamingBodyFilter.flush` emits the last 4, taking the force to hold its
last value.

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

Policies
--------
* Start / :meth:`~StreamingBodyFilter.reset`: at rest (or in a given state) one sample
  before the first input, with zero force before the first sample.
* :meth:`~StreamingBodyFilter.set_params`: applies to every output not yet emitted. The
  new model starts from the physical state at the last emitted sample, and the outputs
  crossfade (raised cosine, ``transition`` = 50 ms by default) from the old model to
  the new one. Without it (``transition=0``) positions and velocities are still
  continuous, but the acceleration steps by the change of spring and damper forces: at
  10 kHz, -20 % k12 gives an a2 second difference 27-48x the largest elsewhere, against
  <= 0.8x with the crossfade.
* :meth:`~StreamingBodyFilter.set_sample_rate`: ends the old-rate segment like
  :meth:`~StreamingBodyFilter.flush` and returns those outputs. The last old-rate sample
  becomes sample 0 of the new rate and its physical state is carried. The input history
  is rebuilt at the new rate by linear interpolation of the last 50 ms of old-rate input.
  Against a 10 kHz reference the outputs stay within 0.2 % of full scale across the
  switch (1 kHz to 250 Hz or 10 kHz, 100 Hz to 1 kHz, 10 kHz to 100 Hz).
* :meth:`~StreamingBodyFilter.flush`: the stream may go on afterwards; the next input
  follows the last one, from the carried state.

Non-finite force samples raise ``ValueError`` naming the sample index, and the filter
state is then unchanged. Memory is constant in the stream length.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from .body import DISPLACEMENTS, OUTPUTS, BodyParams, state_space

__all__ = [
    "EQUALISER_TAPS",
    "LATENCY",
    "Discretisation",
    "discretise",
    "StreamOutput",
    "StreamingBodyFilter",
    "simulate",
]

_N_EQ = 7  # equaliser taps (symmetric)
_EQ_BAND = 0.3  # fit band, fraction of fs
_HALF_EQ = (_N_EQ - 1) // 2
#: Samples of look-ahead: output n is emitted once input n + LATENCY has arrived.
LATENCY: int = _HALF_EQ + 1
_WINDOW = 2 * LATENCY + 2  # inputs u[n-5 .. n+4] feed output n
_HISTORY = _WINDOW - LATENCY - 1  # inputs at or before the anchor kept (5)
_RESAMPLE_SPAN_S = 0.05  # input kept for rebuilding history at a new sample rate

# Cubic B-spline beta_3 on its four unit pieces [j, j+1], j = -2..1, as polynomials in
# tau = t - j (ascending powers).
_SPLINE_PIECES = np.array(
    [
        [0.0, 0.0, 0.0, 1.0],
        [1.0, 3.0, 3.0, -3.0],
        [4.0, 0.0, -6.0, 3.0],
        [1.0, -3.0, 3.0, -1.0],
    ]
) / 6.0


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


def _check_fs(fs: float) -> float:
    try:
        value = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"fs = {fs!r} is not a sample rate: give a number in Hz") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(
            f"fs = {fs!r} Hz is not allowed: the sample rate must be finite and > 0 "
            f"(accuracy is verified for 100 Hz .. 10 kHz)"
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
        shifts = LATENCY + 1 - np.arange(_WINDOW)  # window w holds u[n - shift]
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
        raise TypeError(f"params must be a BodyParams, got {type(params).__name__}")
    fs = _check_fs(fs)
    ss = state_space(params, outputs)
    lam, v = np.linalg.eig(ss.A)
    cond = np.linalg.cond(v)
    if not np.isfinite(cond) or cond > 1e10:
        raise ValueError(
            f"the parameters give a (nearly) repeated eigenvalue (eigenvector condition "
            f"number {cond:.3g}); the modal discretisation would be inaccurate -- change a "
            f"damping or stiffness value by a small relative amount (e.g. 1e-6)"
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


@dataclasses.dataclass(frozen=True)
class StreamOutput:
    """Output samples of :class:`StreamingBodyFilter`, all arrays of length ``N``.

    Attributes
    ----------
    x5 : ndarray
        Scale displacement (m).
    x2 : ndarray
        Wrist displacement (m).
    a2 : ndarray
        Wrist acceleration :math:`\\ddot x_2` (m/s^2).
    x : ndarray or None
        All mass displacements x1..x5, shape ``(N, 5)`` (m), when the filter was made with
        ``displacements=True``.
    fs : float
        Sample rate of these samples (Hz).
    start : int
        Index of the first sample, counted from the stream start or the last sample-rate
        change (whose sample 0 is the last old-rate sample).
    """

    x5: NDArray[np.float64]
    x2: NDArray[np.float64]
    a2: NDArray[np.float64]
    x: NDArray[np.float64] | None
    fs: float
    start: int

    def __len__(self) -> int:
        return int(self.x5.size)


_SCAN_BLOCK = 16  # short runs: blocks of 16 samples ...
_SCAN_BLOCKS = 32  # ... up to 32 blocks (512 samples) in two batched matmuls
_RUN_BLOCK = 8192  # long inputs are processed in blocks of this many outputs (cache)


class _Modal:
    """Streaming representation of a :class:`Discretisation` (one mode per conjugate pair).

    The modal recursion ``q[n] = lambda q[n-1] + r[n]`` runs in ``scipy.signal.lfilter``
    (``zi = lambda q[n-1]``) for runs longer than 512 samples. Shorter runs (the usual
    streaming chunk) use a two-level blocked scan for all modes at once: lower-triangular
    Toeplitz matrices of powers of ``lambda`` within blocks of 16 samples and across up to
    32 blocks (two batched matmuls instead of one ~17 us scipy call per mode). Both
    evaluate the same stable recursion and agree to rounding (~1e-15 relative).
    """

    def __init__(self, disc: Discretisation) -> None:
        # LAPACK returns exact conjugate pairs and exactly real eigenvalues: keep one per
        # pair (weight 2) and the real ones (weight 1); the rest are conjugates.
        rep = np.flatnonzero(disc.poles.imag >= 0.0)
        weight = np.where(disc.poles[rep].imag > 0.0, 2.0, 1.0)
        self.disc = disc
        self.lam = disc.eigenvalues[rep]
        nm = self.lam.size
        d = disc.drive[:, rep]
        # interleaved (Re, Im) columns so that (windows @ drive).view(complex) is r
        self.drive = np.empty((_WINDOW, 2 * nm))
        self.drive[:, 0::2] = d.real
        self.drive[:, 1::2] = d.imag
        out = disc.output_matrix[:, rep] * weight
        self.out_re = np.ascontiguousarray(out.real)
        self.out_im = np.ascontiguousarray(out.imag)
        basis = disc.modal_basis[:, rep] * weight
        self.basis_re = np.ascontiguousarray(basis.real)
        self.basis_im = np.ascontiguousarray(basis.imag)
        self.inverse = np.ascontiguousarray(disc.modal_inverse[rep])
        self.feedthrough = disc.feedthrough if np.any(disc.feedthrough) else None
        b, nb = _SCAN_BLOCK, _SCAN_BLOCKS
        lag = np.arange(b)[:, None] - np.arange(b)[None, :]
        powers = self.lam[:, None] ** np.arange(b + 1)  # lambda^0..lambda^b
        inner = np.where(lag >= 0, powers[:, np.maximum(lag, 0)], 0.0)  # (nm, b, b)
        self.scan_inner = np.ascontiguousarray(inner.transpose(0, 2, 1))
        self.scan_step = np.ascontiguousarray(powers[:, 1:])  # lambda^(a+1), a < b
        lag = np.arange(nb)[:, None] - np.arange(nb)[None, :]
        outer_pow = powers[:, b, None] ** np.arange(nb + 1)  # lambda^(b k)
        self.scan_outer = np.where(lag >= 0, outer_pow[:, np.maximum(lag, 0)], 0.0)
        self.scan_outer_step = np.ascontiguousarray(outer_pow[:, 1:])

    def to_state(self, q: NDArray[np.complex128]) -> NDArray[np.float64]:
        return self.basis_re @ q.real - self.basis_im @ q.imag

    def to_modes(self, z: NDArray[np.float64]) -> NDArray[np.complex128]:
        return self.inverse @ z

    def run(
        self, windows: NDArray[np.float64], q_last: NDArray[np.complex128]
    ) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
        """Outputs (p, n) for input windows (n, 10) (n <= _RUN_BLOCK), and the last q."""
        n = windows.shape[0]
        r = (np.ascontiguousarray(windows) @ self.drive).view(complex).T  # (nm, n)
        if n <= _SCAN_BLOCK * _SCAN_BLOCKS:
            q = self._scan(r, q_last)
        else:
            q = np.empty(r.shape, dtype=complex)
            for i in range(self.lam.size):
                q[i], _ = scipy.signal.lfilter(
                    [1.0], [1.0, -self.lam[i]], r[i], zi=[self.lam[i] * q_last[i]]
                )
        y = self.out_re @ q.real - self.out_im @ q.imag
        if self.feedthrough is not None:
            y += np.outer(self.feedthrough, windows @ self.disc.feed_kernel)
        return y, q[:, -1].copy()

    def _scan(
        self, r: NDArray[np.complex128], q_last: NDArray[np.complex128]
    ) -> NDArray[np.complex128]:
        """q[:, n] = lambda q[:, n-1] + r[:, n] for n < 512, blocked (see class docstring)."""
        nm, n = r.shape
        b = _SCAN_BLOCK
        nb = -(-n // b)
        padded = np.zeros((nm, nb * b), dtype=complex)
        padded[:, :n] = r
        local = np.matmul(padded.reshape(nm, nb, b), self.scan_inner)  # zero-start blocks
        ends = np.matmul(self.scan_outer[:, :nb, :nb], local[:, :, -1, None])[..., 0]
        ends += self.scan_outer_step[:, :nb] * q_last[:, None]  # q at each block's end
        before = np.concatenate([q_last[:, None], ends[:, :-1]], axis=1)
        q = local + self.scan_step[:, None, :] * before[:, :, None]
        return q.reshape(nm, nb * b)[:, :n]


def _windows(buf: NDArray[np.float64]) -> NDArray[np.float64]:
    """Read-only view (len(buf) - 9, 10) of consecutive input windows."""
    n = buf.size - _WINDOW + 1
    stride = buf.strides[0]
    return np.lib.stride_tricks.as_strided(
        buf, shape=(n, _WINDOW), strides=(stride, stride), writeable=False
    )


@dataclasses.dataclass
class _Track:
    """One model instance running on the stream; ``fade`` = seconds since its fade-in."""

    modal: _Modal
    q: NDArray[np.complex128]
    fade: float | None = None


class StreamingBodyFilter:
    """Streaming 5-DOF body filter: force on m1 (N) in, x5, x2, a2 out, state carried.

    Parameters
    ----------
    fs : float
        Sample rate in Hz (> 0; accuracy verified for 100 Hz .. 10 kHz).
    params : BodyParams, optional
        Model parameters; default the paper's Table 1 values.
    displacements : bool, optional
        Also return all mass displacements (``StreamOutput.x``, shape ``(N, 5)``).
    state : array_like, shape (10,), optional
        Physical state ``[x1..x5 (m), v1..v5 (m/s)]`` one sample before the first input;
        default at rest.
    transition : float, optional
        Crossfade time (s) of :meth:`set_params`, default 0.05; 0 switches at once.

    Notes
    -----
    Method, accuracy, latency (4 samples) and the policies for parameter and sample-rate
    changes are in the module docstring. Splitting a signal into chunks of any sizes
    (including 0 and 1) gives the same output as one call, to rounding (~1e-15 relative).

    Examples
    --------
    >>> import numpy as np
    >>> filt = StreamingBodyFilter(fs=1000.0)
    >>> out = filt.process(np.ones(1000))      # 1 N step, first 996 samples
    >>> tail = filt.flush()                    # the last 4
    >>> len(out) + len(tail)
    1000
    """

    def __init__(
        self,
        fs: float,
        params: BodyParams | None = None,
        *,
        displacements: bool = False,
        state: ArrayLike | None = None,
        transition: float = 0.05,
    ) -> None:
        transition = float(transition)
        if not math.isfinite(transition) or transition < 0.0:
            raise ValueError(
                f"transition = {transition!r} s is not allowed: give a crossfade time >= 0 "
                f"(0 switches parameters at once)"
            )
        self._transition = transition
        self._displacements = bool(displacements)
        self._outputs = OUTPUTS + (DISPLACEMENTS if self._displacements else ())
        self._tracks = [_Track(_Modal(discretise(params, fs, self._outputs)), np.zeros(0))]
        self.reset(state)

    # -- properties ---------------------------------------------------------------------
    @property
    def fs(self) -> float:
        """Current sample rate (Hz)."""
        return self._tracks[-1].modal.disc.fs

    @property
    def params(self) -> BodyParams:
        """Current model parameters (the latest :meth:`set_params`)."""
        return self._tracks[-1].modal.disc.params

    @property
    def discretisation(self) -> Discretisation:
        """The current :class:`Discretisation` (for its frequency response)."""
        return self._tracks[-1].modal.disc

    @property
    def latency(self) -> int:
        """Samples of look-ahead before an output is emitted (:data:`LATENCY`)."""
        return LATENCY

    @property
    def pending(self) -> int:
        """Input samples received whose outputs are not yet emitted (0..4)."""
        return self._tail.size - _HISTORY

    @property
    def in_transition(self) -> bool:
        """True while a :meth:`set_params` crossfade is still running."""
        return len(self._tracks) > 1

    @property
    def state(self) -> NDArray[np.float64]:
        """Physical state ``[x1..x5 (m), v1..v5 (m/s)]`` at the last emitted sample, (10,).

        During a crossfade this is the state of the newest model.
        """
        track = self._tracks[-1]
        return track.modal.to_state(track.q)

    # -- stream control -------------------------------------------------------------------
    def reset(self, state: ArrayLike | None = None) -> None:
        """Start a new stream: at rest (or ``state``, shape (10,)), zero force before it.

        Keeps the current parameters and sample rate; ends any crossfade.
        """
        z = np.zeros(10) if state is None else np.asarray(state, dtype=float)
        if z.shape != (10,) or not np.all(np.isfinite(z)):
            raise ValueError(
                f"state must be 10 finite numbers [x1..x5 (m), v1..v5 (m/s)], got shape "
                f"{z.shape}" + ("" if z.shape != (10,) else " with non-finite values")
            )
        modal = self._tracks[-1].modal
        self._tracks = [_Track(modal, modal.to_modes(z))]
        self._tail = np.zeros(_HISTORY)
        self._recent = np.zeros(0)
        self._n_in = 0
        self._n_out = 0

    def set_params(self, params: BodyParams) -> None:
        """Switch parameters mid-stream, for every output not yet emitted.

        The new model starts from the physical state at the last emitted sample; over
        ``transition`` seconds the emitted outputs crossfade (raised cosine) from the
        running model(s) to the new one, then only the new one runs.
        """
        if not isinstance(params, BodyParams):
            raise TypeError(f"params must be a BodyParams, got {type(params).__name__}")
        z = self.state
        modal = _Modal(discretise(params, self.fs, self._outputs))
        track = _Track(modal, modal.to_modes(z), fade=0.0)
        if self._transition == 0.0:
            self._tracks = [dataclasses.replace(track, fade=None)]
        else:
            self._tracks.append(track)

    def set_sample_rate(self, fs: float) -> StreamOutput:
        """Switch the sample rate mid-stream; returns the old-rate outputs still pending.

        The pending outputs are emitted as by :meth:`flush`; the last old-rate sample
        becomes sample 0 of the new rate (the next input is ``1/fs`` after it); the
        physical state there is carried and the input history is resampled linearly.
        A running crossfade continues in time.
        """
        fs = _check_fs(fs)
        tail = self.flush()
        old_fs = self.fs
        for track in self._tracks:
            z = track.modal.to_state(track.q)
            track.modal = _Modal(discretise(track.modal.disc.params, fs, self._outputs))
            track.q = track.modal.to_modes(z)
        t_new = -np.arange(_HISTORY - 1, -1, -1) / fs
        if self._recent.size:
            t_old = (np.arange(self._recent.size) - (self._recent.size - 1)) / old_fs
            self._tail = np.interp(t_new, t_old, self._recent)
        else:
            self._tail = np.zeros(_HISTORY)
        self._recent = self._tail.copy()
        self._n_in = self._n_out = 0
        return tail

    def flush(self) -> StreamOutput:
        """Emit the pending outputs, assuming the force holds its last value afterwards.

        The filter stays usable: a later :meth:`process` continues from the carried state
        with the next input one sample after the last.
        """
        pending = self.pending
        if pending == 0:
            return self._pack(np.zeros((len(self._outputs), 0)))
        padded = np.concatenate([self._tail, np.full(LATENCY, self._tail[-1])])
        y = self._emit(_windows(padded))
        self._tail = self._tail[-_HISTORY:].copy()
        return y

    def process(self, chunk: ArrayLike) -> StreamOutput:
        """Filter the next chunk of force samples (N on m1, 1-D, any length).

        Returns the outputs that became complete (input index minus :data:`LATENCY`).

        Raises
        ------
        ValueError
            If ``chunk`` is not 1-D real, or holds NaN/inf (the message gives the sample
            index in the stream and in the chunk; the state is left unchanged).
        """
        u = self._check_chunk(chunk)
        self._n_in += u.size
        keep = max(_HISTORY, math.ceil(_RESAMPLE_SPAN_S * self.fs) + 1)
        if u.size >= keep:
            self._recent = u[-keep:].copy()
        elif u.size:
            self._recent = np.concatenate([self._recent, u])[-keep:]
        buf = np.concatenate([self._tail, u])
        n_ready = buf.size - _WINDOW + 1
        if n_ready <= 0:
            self._tail = buf
            return self._pack(np.zeros((len(self._outputs), 0)))
        y = self._emit(_windows(buf))
        self._tail = buf[n_ready:].copy()
        return y

    # -- internals ------------------------------------------------------------------------
    def _check_chunk(self, chunk: ArrayLike) -> NDArray[np.float64]:
        if np.iscomplexobj(chunk):
            raise ValueError("force chunk is complex: give real force samples in N")
        u = np.asarray(chunk, dtype=np.float64)
        if u.ndim != 1:
            raise ValueError(
                f"force chunk must be 1-D (samples in N), got shape {u.shape}; "
                f"use np.ravel() for a single channel"
            )
        bad = ~np.isfinite(u)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"force sample {self._n_in + i} of the stream (index {i} in this chunk) is "
                f"{float(u[i])!r}; the filter accepts finite values only -- fill or drop "
                f"gaps before streaming (nothing of this chunk was used)"
            )
        return u

    def _emit(self, windows: NDArray[np.float64]) -> StreamOutput:
        n = windows.shape[0]
        y = np.empty((len(self._outputs), n))
        for s in range(0, n, _RUN_BLOCK):
            y[:, s : s + _RUN_BLOCK] = self._run(windows[s : s + _RUN_BLOCK])
        return self._pack(y)

    def _run(self, windows: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance every track over the windows; blend crossfades; drop finished ones."""
        base = self._tracks[0]
        y, base.q = base.modal.run(windows, base.q)
        n = windows.shape[0]
        for track in self._tracks[1:]:
            y_new, track.q = track.modal.run(windows, track.q)
            assert track.fade is not None
            t = track.fade + np.arange(1, n + 1) / self.fs
            w = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / self._transition, 0.0, 1.0))
            y += w * (y_new - y)
            track.fade += n / self.fs
        done = [i for i, tr in enumerate(self._tracks) if i and tr.fade >= self._transition]
        if done:
            self._tracks = self._tracks[done[-1] :]
            self._tracks[0].fade = None
        return y

    def _pack(self, y: NDArray[np.float64]) -> StreamOutput:
        start = self._n_out
        self._n_out += y.shape[1]
        return StreamOutput(
            x5=y[0],
            x2=y[1],
            a2=y[2],
            x=y[3:8].T.copy() if self._displacements else None,
            fs=self.fs,
            start=start,
        )


def simulate(
    force: ArrayLike,
    fs: float,
    params: BodyParams | None = None,
    *,
    displacements: bool = False,
    state: ArrayLike | None = None,
) -> StreamOutput:
    """One-shot response to a whole force record: ``process(force)`` then ``flush()``.

    Parameters
    ----------
    force : array_like, 1-D
        Force BCG on m1 (N) sampled at ``fs``.
    fs : float
        Sample rate (Hz).
    params, displacements, state
        As for :class:`StreamingBodyFilter`.

    Returns
    -------
    StreamOutput
        ``len(force)`` samples of each output, aligned with the input.
    """
    filt = StreamingBodyFilter(fs, params, displacements=displacements, state=state)
    head = filt.process(force)
    tail = filt.flush()
    x = None if head.x is None else np.concatenate([head.x, tail.x])
    return StreamOutput(
        x5=np.concatenate([head.x5, tail.x5]),
        x2=np.concatenate([head.x2, tail.x2]),
        a2=np.concatenate([head.a2, tail.a2]),
        x=x,
        fs=filt.fs,
        start=0,
    )
