r"""A chunk-invariant streaming filter of the body model, carrying the physical state.

:class:`StreamingBodyFilter` runs the body model discretised by
:func:`bcg_nodes.core.discretisation.discretise` (cubic-spline hold, exact modal
integration; method and accuracy there) on a stream of force samples (N on m1), any chunk
sizes, and emits x5, x2, a2 (and, on request, every mass displacement); :func:`simulate` is
the one-shot response to a whole record.

The recursion and the output map are linear, so they run as matrix products (``_Modal``):
a chunk of up to 64 outputs is one matrix applied to the modal state and the inputs; longer
runs go in blocks of 16 outputs (products over the blocks), with the state carried across
blocks by a matrix of powers of ``lambda^16`` (up to 32 blocks) or in groups of 16 blocks,
sequentially from group to group (:func:`bcg_nodes.core.kernels.lfilter`). The physical
state ``z(t_n) = [x1..x5, v1..v5]`` (m, m/s) of the continuous model at the last emitted
sample is :attr:`StreamingBodyFilter.state`.

Latency
-------
Output ``n`` needs input up to ``n + 4`` (3 samples for the symmetric equaliser, 1 for
the spline): :meth:`StreamingBodyFilter.process` emits output ``n`` once input ``n + 4``
has arrived (:data:`~bcg_nodes.core.discretisation.LATENCY` = 4 samples: 40 ms at 100 Hz,
4 ms at 1 kHz, 0.4 ms at 10 kHz). The values are not delayed: output ``n`` is the model at
the time of input ``n``. :meth:`StreamingBodyFilter.flush` emits the last 4, taking the
force to hold its last value.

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
import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bcg_nodes.core.body import DISPLACEMENTS, OUTPUTS, BodyParams
from bcg_nodes.core.discretisation import LATENCY, WINDOW, Discretisation, check_fs, discretise
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.kernels import lfilter

__all__ = ['StreamOutput', 'StreamingBodyFilter', 'simulate']

_HISTORY = WINDOW - LATENCY - 1  # inputs at or before the anchor kept (5)
_RESAMPLE_SPAN_S = 0.05  # input kept for rebuilding history at a new sample rate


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


_DIRECT = 64  # runs up to this many outputs: one matrix from (state, inputs) to outputs
_BLOCK = 16  # longer runs: blocks of 16 outputs, all blocks in one matrix product ...
_SCAN_BLOCKS = 32  # ... the state across up to 32 blocks by a matrix; beyond, in groups
_GROUP = 16  # of 16 blocks (a matrix within, the sequential recursion across groups)
_RUN_BLOCK = 16384  # long inputs are processed in runs of this many outputs (cache)


class _Modal:
    """Streaming representation of a :class:`Discretisation` (one mode per conjugate pair).

    The modal recursion ``q[n] = lambda q[n-1] + r[n]`` (``r[n]`` = the 10 inputs around
    ``n`` times ``drive``) and the output map ``y[n] = Re(C q[n]) + D u(t_n)`` are linear,
    so the outputs ``0 .. j`` after a known state (the *anchor*) are one real matrix applied
    to ``[q, u[-5] .. u[j+4]]``, and so is the state after them. These matrices are built
    once, exactly (powers ``lambda^k = exp(k p T)``), for up to 64 outputs:

    * a run of up to 64 outputs (the usual streaming chunk) is two matrix-vector products,
      and the anchor moves to its end;
    * a longer run is cut into blocks of 16 outputs from the anchor: every block's end
      drive from its 25 inputs is one matrix product over all blocks; the state across
      blocks (``q <- lambda^16 q + e``) is a matrix of powers for up to 32 blocks, else it
      goes in groups of 16 blocks (a matrix within a group, the sequential recursion --
      lfilter's kernel, one value per group and mode -- from group to group); then every
      block's outputs come from its inputs and starting state (one product per output).
      The anchor moves to the last block (or group) boundary and the outputs after it are
      recomputed by the next run, so successive long runs follow one grid of blocks: they
      compute the same blocks as one long run.

    All of it is BLAS work over the stable modal recursion; any cut of a signal into runs
    gives the one-shot outputs to rounding (~1e-15 relative). Runs of more than 32 blocks
    work group by group: every product is one BLAS call per group (the same shapes for
    any run length: a BLAS row can round differently with the number of rows, e.g. the
    last of an odd count) and a group's first block starts from the sequential recursion,
    so the outputs of a group are the same bit for bit in any run that holds it from the
    same anchor grid. States are complex, one per mode; the matrices take them as
    interleaved (Re, Im) pairs.
    """

    def __init__(self, disc: Discretisation) -> None:
        # LAPACK returns exact conjugate pairs and exactly real eigenvalues: keep one per
        # pair (weight 2) and the real ones (weight 1); the rest are conjugates.
        rep = np.flatnonzero(disc.poles.imag >= 0.0)
        weight = np.where(disc.poles[rep].imag > 0.0, 2.0, 1.0)
        self.disc = disc
        a = disc.poles[rep] * (1.0 / disc.fs)  # p T
        self.lam = np.exp(a)
        nm = self.nm = self.lam.size
        drive = disc.drive[:, rep]  # (10, nm) complex
        out = disc.output_matrix[:, rep] * weight  # (p, nm)
        p = self.n_out = out.shape[0]
        basis = disc.modal_basis[:, rep] * weight
        self.basis_re = np.ascontiguousarray(basis.real)
        self.basis_im = np.ascontiguousarray(basis.imag)
        self.inverse = np.ascontiguousarray(disc.modal_inverse[rep])
        feed = disc.feedthrough if np.any(disc.feedthrough) else None

        big = _DIRECT
        width = big + WINDOW - 1  # inputs seen by `big` outputs
        # g[j, t]: drive of input t into q after output j, from q = 0 (complex, per mode)
        g = np.zeros((big, width, nm), dtype=complex)
        for j in range(big):
            if j:
                g[j] = self.lam * g[j - 1]
            g[j, j : j + WINDOW] += drive
        powers = np.exp(np.arange(1, big + 1)[:, None] * a)  # lambda^(j+1), (big, nm)
        h = np.einsum('ci,jti->jct', out, g).real  # output j from the inputs
        if feed is not None:
            for j in range(big):
                h[j, :, j : j + WINDOW] += np.outer(feed, disc.feed_kernel)
        s = out[None] * powers[:, None, :]  # (big, p, nm): from the anchor q
        k = 2 * nm + width
        # direct[j] @ [q (interleaved), inputs]: the p outputs at j
        self.direct = np.zeros((big, p, k))
        self.direct[:, :, 0 : 2 * nm : 2] = s.real
        self.direct[:, :, 1 : 2 * nm : 2] = -s.imag
        self.direct[:, :, 2 * nm :] = h
        self.direct2 = self.direct.reshape(big * p, k)  # rows: (output j, channel)
        # advance[j] @ [q, inputs]: q (interleaved) after output j
        self.advance = np.zeros((big, 2 * nm, k))
        i = np.arange(nm)
        self.advance[:, 2 * i, 2 * i] = powers.real
        self.advance[:, 2 * i, 2 * i + 1] = -powers.imag
        self.advance[:, 2 * i + 1, 2 * i] = powers.imag
        self.advance[:, 2 * i + 1, 2 * i + 1] = powers.real
        self.advance[:, 0 : 2 * nm : 2, 2 * nm :] = g.real.transpose(0, 2, 1)
        self.advance[:, 1 : 2 * nm : 2, 2 * nm :] = g.imag.transpose(0, 2, 1)
        # blocks of B outputs from the block's B + 9 inputs (window w) and its starting
        # state: the end drive of the block (2 nm) from w, then the outputs (p x B) from
        # [w, starting state]
        b = _BLOCK
        span = b + WINDOW - 1
        self.block_drive = np.ascontiguousarray(
            self.advance[b - 1, :, 2 * nm : 2 * nm + span].T
        )  # (B + 9, 2 nm)
        from_inputs = h[:b, :, :span].transpose(2, 1, 0).reshape(span, p * b)
        from_state = self.direct[:b, :, : 2 * nm].transpose(2, 1, 0).reshape(2 * nm, p * b)
        both = np.concatenate([from_inputs, from_state])  # (B + 9 + 2 nm, p B)
        self.block_out = np.ascontiguousarray(both.reshape(-1, p, b).transpose(1, 0, 2))
        lag = np.arange(_SCAN_BLOCKS)[:, None] - np.arange(_SCAN_BLOCKS)[None, :]
        mu_pow = np.exp(np.maximum(lag, 0)[None] * b * a[:, None, None])
        self.scan = np.where(lag[None] >= 0, mu_pow, 0.0)  # (nm, K, K)
        self.scan_first = np.exp(np.arange(1, _SCAN_BLOCKS + 1)[None, :] * b * a[:, None])
        g_ = _GROUP
        self.group_first = np.ascontiguousarray(self.scan_first[:, :g_])  # mu^(r+1), (nm, G)
        # local (Re, Im interleaved, blocks of a group) @ group_scan_real = the states after
        # each block of the group from a zero start: T[r, j] = mu^(r - j), r >= j
        t = self.scan[:, :g_, :g_]  # (nm, r, j)
        real = np.zeros((nm, 2 * g_, 2 * g_))
        real[:, 0::2, 0::2] = t.real.transpose(0, 2, 1)  # [j re, r re]
        real[:, 0::2, 1::2] = t.imag.transpose(0, 2, 1)  # [j re, r im]
        real[:, 1::2, 0::2] = -t.imag.transpose(0, 2, 1)
        real[:, 1::2, 1::2] = t.real.transpose(0, 2, 1)
        self.group_scan_real = real
        self.group_step = np.exp(g_ * b * a)  # lambda^(B G)
        self._stacked: dict[int, NDArray[np.float64]] = {}
        self._lf_b = np.array([1.0 + 0.0j])
        self._lf_a = [np.array([1.0 + 0.0j, -m]) for m in self.group_step]
        self._lf_zi = np.zeros(1, dtype=complex)

    def stacked(self, n: int) -> NDArray[np.float64] | None:
        """``[direct2[:n p]; advance[n - 1]]``: outputs 0 .. n-1 after the anchor and the state
        after them in one product. Built on first use for up to 4 run lengths (a stream of
        fixed-size chunks uses one); None for others (memory stays bounded)."""
        m = self._stacked.get(n)
        if m is None and len(self._stacked) < 4:
            m = np.concatenate([self.direct2[: n * self.n_out], self.advance[n - 1]])
            m.setflags(write=False)
            self._stacked[n] = m
        return m

    def to_state(self, q: NDArray[np.complex128]) -> NDArray[np.float64]:
        return self.basis_re @ q.real - self.basis_im @ q.imag

    def to_modes(self, z: NDArray[np.float64]) -> NDArray[np.complex128]:
        return self.inverse @ z

    def _vector(self, q: NDArray[np.complex128], buf: NDArray[np.float64]) -> NDArray[np.float64]:
        v = np.zeros(self.direct.shape[2])
        v[: 2 * self.nm] = np.ascontiguousarray(q).view(np.float64)
        v[2 * self.nm : 2 * self.nm + buf.size] = buf
        return v

    def advanced(
        self, q: NDArray[np.complex128], buf: NDArray[np.float64], m: int
    ) -> NDArray[np.complex128]:
        """The state ``m`` (>= 1) outputs after the anchor state ``q``; ``buf`` = inputs
        from the anchor on (at least m + 9)."""
        while m > _DIRECT:
            q = (self.advance[_DIRECT - 1] @ self._vector(q, buf[: _DIRECT + WINDOW - 1])).view(
                complex
            )
            buf, m = buf[_DIRECT:], m - _DIRECT
        return (self.advance[m - 1] @ self._vector(q, buf[: m + WINDOW - 1])).view(complex)

    def run(
        self,
        buf: NDArray[np.float64],
        q: NDArray[np.complex128],
        since: int,
        out: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.complex128], int]:
        """Outputs ``since .. n-1`` after the anchor state ``q`` for the inputs ``buf``
        (``n + 9`` samples: output ``j`` uses ``buf[j:j + 10]``), as (p, n - since); the new
        anchor state and how many outputs after the old anchor it lies. ``out`` (p, n), when
        given with ``since`` 0 and ``n`` a multiple of 16, receives the outputs."""
        n = buf.size - WINDOW + 1
        if n <= _DIRECT:
            v = self._vector(q, buf)
            y = self.direct2[since * self.n_out : n * self.n_out] @ v  # (n - since) x p
            return y.reshape(n - since, self.n_out).T, (self.advance[n - 1] @ v).view(complex), n
        b, nm, p = _BLOCK, self.nm, self.n_out
        span = b + WINDOW - 1
        nb = -(-n // b)  # blocks, the last maybe partial
        full = n // b
        g_ = _GROUP
        grouped = full > _SCAN_BLOCKS
        # Grouped, every product runs per group of G blocks (rows padded to whole groups),
        # so each BLAS call has one shape and a block's numbers depend on its group alone,
        # not on the run's length: a BLAS product's row can round differently with the
        # row count (OpenBLAS on an AMD EPYC: the last row of an odd count).
        nr = -(-nb // g_) * g_ if grouped else nb
        # per block: [its B + 9 inputs, its starting state (filled in below)]; the blocks
        # whose inputs are all there straight from buf, the last ones zero-padded
        rows = np.empty((nr, span + 2 * nm))
        whole_rows = min(nb, (buf.size - span) // b + 1)
        rows[:whole_rows, :span] = np.lib.stride_tricks.as_strided(
            buf, (whole_rows, span), (b * buf.strides[0], buf.strides[0]), writeable=False
        )
        if whole_rows < nr:
            rest = np.zeros((nr - whole_rows) * b + WINDOW - 1)
            tail_in = buf[whole_rows * b :]
            rest[: tail_in.size] = tail_in
            rows[whole_rows:, :span] = np.lib.stride_tricks.as_strided(
                rest,
                (nr - whole_rows, span),
                (b * rest.strides[0], rest.strides[0]),
                writeable=False,
            )
        starts = rows[:, span:].view(complex)  # q before each block
        starts[0] = q
        if not grouped:  # q after blocks 0 .. full-1
            e = (rows[:, :span] @ self.block_drive).view(complex)  # (nb, nm) end drives
            ends = (self.scan[:, :full, :full] @ e[:full].T[:, :, None])[:, :, 0]
            ends = (ends + self.scan_first[:, :full] * q[:, None]).T
            starts[1:] = ends[: nb - 1]
            anchor, shift = ends[full - 1].copy(), full * b
        else:
            # groups of G blocks on the grid from the anchor: a matrix within a group from
            # a zero start, the sequential recursion from group to group (exact on the
            # grid), then each block's state = within-group part + lambda^(B (r+1)) start
            ng = nr // g_
            whole = full // g_  # complete groups
            tiles = rows.reshape(ng, g_, span + 2 * nm)
            e = (tiles[:, :, :span] @ self.block_drive).view(complex)  # (ng, G, nm)
            # (the drives of the partial and padded blocks reach only the padded blocks'
            # states and the end of the last, partial group: neither is used)
            drives = np.ascontiguousarray(e.transpose(0, 2, 1)).view(np.float64)
            # the within-group states: one (1 x 2G) @ (2G x 2G) real product per group
            # and mode
            local = (drives[:, :, None, :] @ self.group_scan_real)[:, :, 0]
            local = local.view(complex)  # (ng, nm, G)
            # from group to group: the sequential recursion (lfilter's loop) on
            # [q, group 0's end drive, group 1's, ...], so that a run starting from a saved
            # anchor repeats the very steps of a run going through it
            chain = np.empty((nm, ng + 1), dtype=complex)
            chain[:, 0] = q
            chain[:, 1:] = local[:, :, g_ - 1].T
            for i in range(nm):
                chain[i], _ = lfilter(self._lf_b, self._lf_a[i], chain[i], self._lf_zi)
            group_start = chain[:, :ng].T  # (ng, nm)
            block_end = local + self.group_first[None] * group_start[:, :, None]
            starts[1:] = block_end.transpose(0, 2, 1).reshape(nr, nm)[: nr - 1]
            # a group's first block starts from the recursion's value, as it does when the
            # run starts there (the anchor)
            starts.reshape(ng, g_, nm)[:, 0] = group_start
            anchor, shift = chain[:, whole].copy(), whole * g_ * b
        if out is not None and since == 0 and n == nr * b:
            y = out.reshape(p, nr, b)  # written in place
        else:
            y = np.empty((p, nr, b))  # each output: (blocks, B)
        for c in range(p):
            if grouped:  # one product per group
                np.matmul(tiles, self.block_out[c], out=y[c].reshape(ng, g_, b))
            else:
                np.matmul(rows, self.block_out[c], out=y[c])
        return y.reshape(p, nr * b)[:, since:n], anchor, shift


@functools.lru_cache(maxsize=32)
def _modal_cached(params: BodyParams, fs: float, outputs: tuple[str, ...]) -> _Modal:
    return _Modal(discretise(params, fs, outputs))


def _modal(params: BodyParams | None, fs: float, outputs: Sequence[str]) -> _Modal:
    """The streaming form of the model at ``fs`` (built once per parameters, rate, outputs:
    its matrices are read-only)."""
    params = BodyParams() if params is None else params
    if not isinstance(params, BodyParams):
        raise TypeError(f'params must be a BodyParams, got {type(params).__name__}')
    return _modal_cached(params, check_fs(fs), tuple(outputs))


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
    Method and accuracy are in :mod:`bcg_nodes.core.discretisation`; latency (4 samples)
    and the policies for parameter and sample-rate changes in the module docstring.
    Splitting a signal into chunks of any sizes (including 0 and 1) gives the same output
    as one call, to rounding (~1e-15 relative).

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
            raise ParameterError(
                f'transition = {transition!r} s is not allowed: give a crossfade time >= 0 '
                f'(0 switches parameters at once)'
            )
        self._transition = transition
        self._displacements = bool(displacements)
        self._outputs = OUTPUTS + (DISPLACEMENTS if self._displacements else ())
        self._tracks = [_Track(_modal(params, fs, self._outputs), np.zeros(0))]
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
        return self._tail.size - _HISTORY - self._since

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
        q = track.q if not self._since else track.modal.advanced(track.q, self._tail, self._since)
        return track.modal.to_state(q)

    # -- stream control -------------------------------------------------------------------
    def reset(self, state: ArrayLike | None = None) -> None:
        """Start a new stream: at rest (or ``state``, shape (10,)), zero force before it.

        Keeps the current parameters and sample rate; ends any crossfade.
        """
        z = np.zeros(10) if state is None else np.asarray(state, dtype=float)
        if z.shape != (10,) or not np.all(np.isfinite(z)):
            raise InputError(
                f'state must be 10 finite numbers [x1..x5 (m), v1..v5 (m/s)], got shape '
                f'{z.shape}' + ('' if z.shape != (10,) else ' with non-finite values')
            )
        modal = self._tracks[-1].modal
        self._tracks = [_Track(modal, modal.to_modes(z))]
        self._keep = max(_HISTORY, math.ceil(_RESAMPLE_SPAN_S * self.fs) + 1)
        self._tail = np.zeros(_HISTORY)  # inputs from 5 before the anchor on
        self._since = 0  # outputs emitted after the anchor
        self._recent_parts: list[NDArray[np.float64]] = []  # the last inputs (>= _keep)
        self._recent_n = 0
        self._n_in = 0
        self._n_out = 0

    def _reanchor(self) -> None:
        """Move every track's anchor to the last emitted output."""
        if self._since:
            for track in self._tracks:
                track.q = track.modal.advanced(track.q, self._tail, self._since)
            self._tail = self._tail[self._since :].copy()
            self._since = 0

    def set_params(self, params: BodyParams) -> None:
        """Switch parameters mid-stream, for every output not yet emitted.

        The new model starts from the physical state at the last emitted sample; over
        ``transition`` seconds the emitted outputs crossfade (raised cosine) from the
        running model(s) to the new one, then only the new one runs.
        """
        if not isinstance(params, BodyParams):
            raise TypeError(f'params must be a BodyParams, got {type(params).__name__}')
        self._reanchor()
        z = self.state
        modal = _modal(params, self.fs, self._outputs)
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
        fs = check_fs(fs)
        tail = self.flush()
        old_fs = self.fs
        for track in self._tracks:
            z = track.modal.to_state(track.q)
            track.modal = _modal(track.modal.disc.params, fs, self._outputs)
            track.q = track.modal.to_modes(z)
        t_new = -np.arange(_HISTORY - 1, -1, -1) / fs
        recent = self._recent()
        if recent.size:
            t_old = (np.arange(recent.size) - (recent.size - 1)) / old_fs
            self._tail = np.interp(t_new, t_old, recent)
        else:
            self._tail = np.zeros(_HISTORY)
        self._recent_parts, self._recent_n = [self._tail.copy()], self._tail.size
        self._keep = max(_HISTORY, math.ceil(_RESAMPLE_SPAN_S * fs) + 1)
        self._n_in = self._n_out = 0
        return tail

    def flush(self) -> StreamOutput:
        return self._flush(None)

    def _flush(self, dest: NDArray[np.float64] | None) -> StreamOutput:
        """Emit the pending outputs, assuming the force holds its last value afterwards.

        The filter stays usable: a later :meth:`process` continues from the carried state
        with the next input one sample after the last.
        """
        pending = self.pending
        if pending == 0:
            return self._pack(np.zeros((len(self._outputs), 0)))
        real = self._tail[-_HISTORY:].copy()
        y = self._emit(np.concatenate([self._tail, np.full(LATENCY, self._tail[-1])]), dest)
        self._reanchor()
        self._tail = real
        return y

    def process(self, chunk: ArrayLike) -> StreamOutput:
        return self._process(chunk, None)

    def _process(self, chunk: ArrayLike, dest: NDArray[np.float64] | None) -> StreamOutput:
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
        if u.size > 2 * _RUN_BLOCK:
            self._remember(u[-self._keep :].copy())
            return self._emit_long(u, dest)
        n = self._tail.size + u.size - WINDOW + 1  # outputs after the anchor
        if dest is None and self._since < n <= _DIRECT and len(self._tracks) == 1:
            return self._emit_short(u, n)
        buf = np.concatenate([self._tail, u])
        self._remember(buf[self._tail.size :])
        if n <= self._since:
            self._tail = buf
            return self._pack(np.zeros((len(self._outputs), 0)))
        return self._emit(buf, dest)

    # -- internals ------------------------------------------------------------------------
    def _emit_short(self, u: NDArray[np.float64], n: int) -> StreamOutput:
        """The usual streaming chunk, at most 64 outputs after the anchor and one model:
        :meth:`_Modal.run`'s direct case (the same products, so the same numbers), built
        straight into one vector ``[q, tail, u, zeros]``; the anchor moves to its end."""
        track = self._tracks[0]
        modal = track.modal
        nm2, t, p, since = 2 * modal.nm, self._tail.size, modal.n_out, self._since
        v = np.zeros(modal.direct.shape[2])
        v[:nm2] = track.q.view(np.float64)
        v[nm2 : nm2 + t] = self._tail
        end = nm2 + t + u.size
        v[nm2 + t : end] = u
        self._remember(v[nm2 + t : end])
        both = None if since else modal.stacked(n)
        if both is None:
            y = (modal.direct2[since * p : n * p] @ v).reshape(n - since, p).T
            track.q = (modal.advance[n - 1] @ v).view(complex)
        else:  # the usual case: one product for outputs and state
            w = both @ v
            y = w[: n * p].reshape(n, p).T
            track.q = w[n * p :].view(complex)
        self._tail = v[nm2 + n : end].copy()
        self._since = 0
        return self._pack(y)

    def _remember(self, x: NDArray[np.float64]) -> None:
        """Keep the last :attr:`_keep` inputs (for a sample-rate change); ``x`` is ours."""
        if x.size >= self._keep:
            self._recent_parts, self._recent_n = [x], x.size
            return
        self._recent_parts.append(x)
        self._recent_n += x.size
        while self._recent_n - self._recent_parts[0].size >= self._keep:
            self._recent_n -= self._recent_parts.pop(0).size

    def _recent(self) -> NDArray[np.float64]:
        """The last :attr:`_keep` inputs (fewer at the stream start)."""
        if not self._recent_parts:
            return np.zeros(0)
        return np.concatenate(self._recent_parts)[-self._keep :]

    def _check_chunk(self, chunk: ArrayLike) -> NDArray[np.float64]:
        if type(chunk) is np.ndarray and chunk.dtype == np.float64 and chunk.ndim == 1:
            if math.isfinite(chunk @ chunk):  # the usual case: all finite, one pass
                return chunk
            u = chunk
        elif np.iscomplexobj(chunk):
            raise InputError('force chunk is complex: give real force samples in N')
        else:
            u = np.asarray(chunk, dtype=np.float64)
        if u.ndim != 1:
            raise InputError(
                f'force chunk must be 1-D (samples in N), got shape {u.shape}; '
                f'use np.ravel() for a single channel'
            )
        bad = ~np.isfinite(u)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(
                f'force sample {self._n_in + i} of the stream (index {i} in this chunk) is '
                f'{float(u[i])!r}; the filter accepts finite values only -- fill or drop '
                f'gaps before streaming (nothing of this chunk was used)'
            )
        return u

    def _emit(
        self, buf: NDArray[np.float64], dest: NDArray[np.float64] | None = None
    ) -> StreamOutput:
        """The outputs not yet emitted for ``buf`` (the inputs from 5 before the anchor on),
        written into ``dest`` (p, n) when given; keeps what the next call needs."""
        since = self._since
        n_new = buf.size - WINDOW + 1 - since
        out = dest
        if out is None and n_new + since > _RUN_BLOCK:
            out = np.empty((len(self._outputs), n_new))
        done = 0
        while buf.size - WINDOW + 1 > since:
            piece = buf[: _RUN_BLOCK + WINDOW - 1]
            target = None
            if out is not None and len(self._tracks) == 1:
                target = out[:, done : done + piece.size - WINDOW + 1]
            y, shift = self._run(piece, since, target)
            if out is None:  # one run: its array as it is
                out = y
            elif target is None or not np.may_share_memory(y, target):
                out[:, done : done + y.shape[1]] = y
            done += y.shape[1]
            since = piece.size - WINDOW + 1 - shift
            buf = buf[shift:]
        self._tail = buf.copy()
        self._since = since
        return self._pack(out)

    def _emit_long(self, u: NDArray[np.float64], dest: NDArray[np.float64] | None) -> StreamOutput:
        """:meth:`_emit` of ``[tail, u]`` for a long ``u`` without copying it: the first
        run from a joined copy, then views of ``u`` (the anchor has moved into it)."""
        tail = self._tail
        p = len(self._outputs)
        n_new = tail.size + u.size - WINDOW + 1 - self._since
        out = np.empty((p, n_new)) if dest is None else dest
        head = np.concatenate([tail, u[: _RUN_BLOCK + WINDOW - 1 - tail.size]])
        first = self._emit(head, out[:, : head.size - WINDOW + 1 - self._since])
        done = len(first)
        # the anchor is now `consumed` samples into [tail, u]; self._tail holds the rest of
        # head, which is u[consumed - tail.size:head.size - tail.size]
        consumed = head.size - self._tail.size
        rest = u[consumed - tail.size :]
        self._tail = rest[:0]
        last = self._emit(rest, out[:, done:])
        del last
        return self._pack_range(out, n_new)

    def _pack_range(self, out: NDArray[np.float64], n: int) -> StreamOutput:
        """The StreamOutput of ``out`` (p, n) whose pieces were already counted."""
        self._n_out -= n
        return self._pack(out)

    def _run(
        self, buf: NDArray[np.float64], since: int, out: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], int]:
        """Advance every track over the inputs; blend crossfades; drop finished ones."""
        base = self._tracks[0]
        y, base.q, shift = base.modal.run(buf, base.q, since, out)
        n = y.shape[1]
        if len(self._tracks) > 1:
            y = y.copy()
        for track in self._tracks[1:]:
            y_new, track.q, _ = track.modal.run(buf, track.q, since)
            assert track.fade is not None
            t = track.fade + np.arange(1, n + 1) / self.fs
            w = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / self._transition, 0.0, 1.0))
            y += w * (y_new - y)
            track.fade += n / self.fs
        done = [i for i, tr in enumerate(self._tracks) if i and tr.fade >= self._transition]
        if done:
            self._tracks = self._tracks[done[-1] :]
            self._tracks[0].fade = None
        return y, shift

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
    force = np.asarray(force, dtype=np.float64) if not np.iscomplexobj(force) else force
    n = np.size(force)
    y = np.empty((len(filt._outputs), n))  # process() then flush(), in place
    head = filt._process(force, y[:, : max(0, n - LATENCY)])
    filt._flush(y[:, len(head) :])
    return StreamOutput(
        x5=y[0], x2=y[1], a2=y[2], x=y[3:8].T.copy() if displacements else None, fs=filt.fs, start=0
    )
