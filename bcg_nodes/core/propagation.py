"""Pressure waves along the arteries in time: root flow -> P0, P0 -> P1, P2 (or any site).

The arterial tree (`bcg_nodes.core.arteries`) is linear, so every path is a filter:

* `PressurePropagator` -- P0 (aortic root) -> pressure at given sites, e.g. P1 (arch) and
  P2 (iliac bifurcation): a causal FIR, the impulse response of ``H(f) = P_site / P0``
  computed on a 16 s frequency grid. It streams: `process` takes chunks of any size and keeps
  the last ``n_taps - 1`` inputs, so a signal cut into chunks gives the output of the whole
  signal in one call (to rounding), with memory fixed by the filter length. Pressures are
  filtered about the beds' outflow pressure ``P_out`` (the model is linear in ``P - P_out``).
* `root_pressure` -- ejection flow Q0 -> P0 by the root input impedance (P0 = P_out + z * Q0):
  the reflected-wave augmentation, the dicrotic notch (valve closure, reverse flow) and the
  Windkessel-like diastolic decay all come from the tree.
* `propagate_periodic` -- the same P0 -> site transfer for one period of a periodic wave
  (a representative beat), exact on its harmonics.
* `central_from_peripheral` -- a peripheral pressure (brachial, radial, femoral, finger) ->
  the aortic-root estimate: the tree's own transfer function inverted, band-limited like a
  generalized transfer function (Chen et al., Circulation 95:1827, 1997: 0-10 Hz). Offline;
  `CentralEstimator` does it chunk by chunk in bounded memory (blocks with 16 s margins).
* `EjectionFlow`, `ejection_flow` -- the left-ventricular outflow of a beat schedule.

Units SI: Pa, m^3/s, s, Hz.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft
from scipy import signal

from bcg_nodes.core.arteries import OUTFLOW_PRESSURE, ArterialParams, ArterialTree
from bcg_nodes.core.checks import in_ranges
from bcg_nodes.core.errors import InputError, ParameterError

__all__ = [
    'DESIGN_SECONDS',
    'CentralEstimator',
    'EjectionFlow',
    'PressurePropagator',
    'central_from_peripheral',
    'ejection_flow',
    'frequency_grid',
    'propagate',
    'periodic_root_pressure',
    'propagate_periodic',
    'root_pressure',
]

DESIGN_SECONDS = 16.0
"""Length of the frequency grid's period (s): impulse responses shorter than this (the
Windkessel tail, time constant ~1-2 s, is < 1e-5 of its start after 16 s)."""

BAND_CAP_HZ = 500.0
"""Highest frequency the tree is solved at (Hz). Above it P_site / P0 is taken as 0 (the
wall and the viscous friction have removed the wave) and the root input impedance as the
root segment's characteristic impedance (its reflections have died out)."""

_TAPER = 0.1  # raised-cosine taper over the top 10 % of the computed band


def frequency_grid(
    fs: float, seconds: float = DESIGN_SECONDS
) -> tuple[np.ndarray, int, np.ndarray]:
    """The design grid: (frequencies Hz of the computed band, FFT length, band taper).

    The grid is ``rfftfreq(n, 1 / fs)`` with ``n = next_fast_len(seconds * fs)``, cut at
    ``min(fs / 2, BAND_CAP_HZ)``; the taper (1 below 90 % of that, raised cosine to 0 at it)
    keeps the band edge from ringing.
    """
    if not (math.isfinite(fs) and fs > 0):
        raise ParameterError(f'sample rate must be a finite number > 0 Hz, got {fs!r}')
    n = sfft.next_fast_len(int(math.ceil(seconds * fs)), real=True)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    top = min(fs / 2.0, BAND_CAP_HZ)
    f = f[f <= top]
    edge = (1.0 - _TAPER) * top
    taper = np.ones(f.size)
    hi = f > edge
    taper[hi] = 0.5 * (1.0 + np.cos(np.pi * (f[hi] - edge) / (top - edge)))
    return f, n, taper


def _impulse(
    values: np.ndarray, n: int, taper: np.ndarray, beyond: np.ndarray | None = None
) -> np.ndarray:
    """Impulse response (length n, circular) of a response computed on the band, tapered
    to 0 at its top -- or continued by `beyond` above the band, untapered."""
    spectrum = np.zeros(n // 2 + 1, dtype=complex)
    if beyond is None:
        spectrum[: values.size] = values * taper
    else:
        spectrum[: values.size] = values
        spectrum[values.size :] = beyond
    return np.fft.irfft(spectrum, n)


def _tree(arteries: ArterialTree | ArterialParams | None) -> ArterialTree:
    if isinstance(arteries, ArterialTree):
        return arteries
    return ArterialTree(arteries)


class PressurePropagator:
    """Streaming P0 -> site pressures through an arterial tree (causal FIR per site).

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    arteries : ArterialTree or ArterialParams or None
        The subject's tree (None: the baseline).
    sites : sequence of str
        Site names (`bcg_nodes.core.arteries.SITES`), default ``('arch',
        'iliac_bifurcation')``: P1 and P2.
    p_out : float
        Outflow pressure of the beds, Pa.
    tolerance : float
        The filters are cut where the rest of their impulse response holds less than this
        fraction of its energy (default 1e-9).

    Attributes
    ----------
    taps : ndarray, shape (n_sites, n_taps)
        The FIR filters.
    acausal_fraction : ndarray, shape (n_sites,)
        Energy fraction of each band-limited impulse response at negative time, dropped
        (the wave-front delay must exceed a few samples for it to be small: ~1e-4 at 500 Hz
        for the arch).
    dc_gain : ndarray, shape (n_sites,)
        ``P_site / P0`` at 0 Hz (mean-pressure ratio above ``p_out``; < 1 by the viscous
        losses).

    Notes
    -----
    Before the first sample the input is taken as constant at its first value (a tree at
    rest at that pressure), so a stream starts without a transient from zero.
    """

    def __init__(
        self,
        fs: float,
        arteries: ArterialTree | ArterialParams | None = None,
        sites: Sequence[str] = ('arch', 'iliac_bifurcation'),
        *,
        p_out: float = OUTFLOW_PRESSURE,
        tolerance: float = 1e-9,
    ) -> None:
        tree = _tree(arteries)
        self.fs = float(fs)
        self.sites = tuple(sites)
        if not self.sites:
            raise ParameterError('give at least one site')
        self.p_out = float(p_out)
        self.tree = tree
        f, n, taper = frequency_grid(self.fs)
        taps, acausal, dc = [], [], []
        for site in self.sites:
            h_f = tree.pressure_transfer(f, site)
            h = _impulse(h_f, n, taper)
            half = n // 2
            energy = float(h @ h)
            acausal.append(float(h[half:] @ h[half:]) / energy)
            causal = h[:half]
            tail = np.cumsum((causal**2)[::-1])[::-1]  # energy from k on
            keep = int(np.searchsorted(-tail, -tolerance * energy))
            causal = causal[: max(keep, 2)].copy()
            causal *= float(h_f[0].real) / causal.sum()  # exact mean transfer
            taps.append(causal)
            dc.append(float(h_f[0].real))
        width = max(t.size for t in taps)
        self.taps = np.zeros((len(taps), width))
        for i, t in enumerate(taps):
            self.taps[i, : t.size] = t
        self.taps.setflags(write=False)
        self.acausal_fraction = np.array(acausal)
        self.dc_gain = np.array(dc)
        self._history: np.ndarray | None = None

    @property
    def n_taps(self) -> int:
        return self.taps.shape[1]

    @property
    def history_samples(self) -> int:
        """Root-pressure samples held from earlier chunks (``n_taps - 1`` once started)."""
        return 0 if self._history is None else int(self._history.size)

    def settling_samples(self, tolerance: float = 0.01) -> int:
        """Samples after which every site's step response stays within `tolerance` of its
        final value: how long a start (or restart) from rest shows."""
        steps = np.cumsum(self.taps, axis=1) / self.dc_gain[:, None]
        off = np.abs(steps - 1.0) > tolerance
        last = [int(np.flatnonzero(row)[-1]) + 1 if row.any() else 0 for row in off]
        return max(last)

    def reset(self) -> None:
        """Forget the stream (the next chunk starts a new one)."""
        self._history = None

    def process(self, p0: np.ndarray) -> np.ndarray:
        """Site pressures for the next chunk of root pressure.

        Parameters
        ----------
        p0 : ndarray, shape (n,)
            Aortic-root pressure, Pa, finite.

        Returns
        -------
        ndarray, shape (n_sites, n)
            Pa, one row per site in `sites` order.
        """
        x = np.asarray(p0, dtype=float)
        if x.ndim != 1:
            raise InputError(f'p0 must be 1-D, got shape {x.shape}')
        if x.size == 0:
            return np.empty((len(self.sites), 0))
        bad = ~np.isfinite(x)
        if bad.any():
            raise InputError(
                f'p0 sample {int(np.argmax(bad))} of the chunk is '
                f'{float(x[bad][0])}: pressures must be finite (Pa); fill or '
                'split the stream at gaps first'
            )
        x = x - self.p_out
        if self._history is None:
            self._history = np.full(self.n_taps - 1, x[0])
        full = np.concatenate([self._history, x])
        out = np.empty((len(self.sites), x.size))
        long = x.size > 4 * self.n_taps
        for i, h in enumerate(self.taps):
            if long:
                out[i] = signal.oaconvolve(full, h, mode='valid')
            else:
                out[i] = np.convolve(full, h, mode='valid')
        self._history = full[full.size - (self.n_taps - 1) :].copy()
        return out + self.p_out


def propagate(
    p0: np.ndarray,
    fs: float,
    arteries: ArterialTree | ArterialParams | None = None,
    sites: Sequence[str] = ('arch', 'iliac_bifurcation'),
    *,
    p_out: float = OUTFLOW_PRESSURE,
) -> np.ndarray:
    """Site pressures of a whole root-pressure record (one `PressurePropagator` call).

    Returns
    -------
    ndarray, shape (n_sites, n)
        Pa. The first samples (up to the wave-front delay) assume the tree was at rest at
        ``p0[0]`` before the record.
    """
    return PressurePropagator(fs, arteries, sites, p_out=p_out).process(p0)


def propagate_periodic(
    p0: np.ndarray,
    fs: float,
    arteries: ArterialTree | ArterialParams | None = None,
    sites: Sequence[str] = ('arch', 'iliac_bifurcation'),
    *,
    p_out: float = OUTFLOW_PRESSURE,
) -> np.ndarray:
    """Site pressures of one period of a periodic root pressure, exact on its harmonics.

    Parameters
    ----------
    p0 : ndarray, shape (n,)
        Exactly one period, Pa.

    Returns
    -------
    ndarray, shape (n_sites, n)
    """
    tree = _tree(arteries)
    x = np.asarray(p0, dtype=float) - p_out
    n = x.size
    f = np.fft.rfftfreq(n, 1.0 / fs)
    spec = np.fft.rfft(x)
    return np.stack([np.fft.irfft(spec * tree.pressure_transfer(f, s), n) for s in sites]) + p_out


def root_pressure(
    q0: np.ndarray,
    fs: float,
    arteries: ArterialTree | ArterialParams | None = None,
    *,
    p_out: float = OUTFLOW_PRESSURE,
) -> np.ndarray:
    """Aortic-root pressure from the ejection flow, ``P0 = p_out + z * Q0`` (offline).

    Parameters
    ----------
    q0 : ndarray, shape (n,)
        Flow into the aorta, m^3/s, sampled at `fs`; the record should start with a lead-in
        of a few diastolic time constants (the tree starts empty, at ``p_out``).
    fs : float
        Hz.

    Returns
    -------
    ndarray, shape (n,)
        Pa.
    """
    tree = _tree(arteries)
    f, n, taper = frequency_grid(fs)
    f_all = np.fft.rfftfreq(n, 1.0 / fs)
    z_in = tree.input_impedance(f)
    z = _impulse(z_in, n, taper, beyond=tree.root_characteristic_impedance(f_all[f.size :]))
    z = z[: n - n // 20]  # the last 5 % is negative time: ~0 (causal z)
    z *= float(z_in[0].real) / z.sum()  # exact mean: P0 - p_out = R_total Q at DC
    q = np.asarray(q0, dtype=float)
    if not np.all(np.isfinite(q)):
        raise InputError('the flow must be finite (m^3/s)')
    return p_out + signal.oaconvolve(q, z)[: q.size]


def periodic_root_pressure(
    q0: np.ndarray,
    fs: float,
    arteries: ArterialTree | ArterialParams | None = None,
    *,
    p_out: float = OUTFLOW_PRESSURE,
) -> np.ndarray:
    """Steady-state P0 of one period of a periodic flow (exact on its harmonics), Pa."""
    tree = _tree(arteries)
    q = np.asarray(q0, dtype=float)
    f = np.fft.rfftfreq(q.size, 1.0 / fs)
    return p_out + np.fft.irfft(np.fft.rfft(q) * tree.input_impedance(f), q.size)


def central_from_peripheral(
    p: np.ndarray,
    fs: float,
    site: str,
    arteries: ArterialTree | ArterialParams | None = None,
    *,
    band_hz: tuple[float, float] = (10.0, 15.0),
    p_out: float = OUTFLOW_PRESSURE,
) -> np.ndarray:
    """Aortic-root pressure estimated from a peripheral one: the tree's transfer inverted.

    ``P0 = p_out + F^-1[ W(f) (P - p_out)(f) / H_site(f) ]`` on the whole record, with ``W``
    1 up to ``band_hz[0]`` and a raised cosine to 0 at ``band_hz[1]`` (generalized transfer
    functions are estimated and used up to ~10 Hz: Chen et al. 1997; Karamanoglu et al.,
    Eur Heart J 14:160, 1993). The inverse advances the wave by the site's delay, so it is
    offline: the record is mirrored at both ends before the FFT, and the first and last
    ``max(1 s, 3 x transit)`` are less reliable (the caller flags them).

    Parameters
    ----------
    p : ndarray, shape (n,)
        Peripheral pressure, Pa, finite (fill gaps first).
    fs : float
        Hz.
    site : str
        'brachial', 'radial', 'femoral' or 'finger' (or any site name).

    Returns
    -------
    ndarray, shape (n,)
        Pa.
    """
    tree = _tree(arteries)
    x = np.asarray(p, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise InputError(f'p must be 1-D with >= 4 samples, got shape {x.shape}')
    if not np.all(np.isfinite(x)):
        raise InputError('p must be finite (Pa): fill the gaps first')
    lo, hi = band_hz
    if not 0 < lo < hi:
        raise ParameterError(f'band_hz must satisfy 0 < low < high, got {band_hz}')
    x = x - p_out
    padded = np.concatenate([x[::-1], x, x[::-1]])
    n = sfft.next_fast_len(padded.size, real=True)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    w = np.where(
        f <= lo, 1.0, np.where(f >= hi, 0.0, 0.5 * (1 + np.cos(np.pi * (f - lo) / (hi - lo))))
    )
    keep = w > 0
    inv = np.zeros(f.size, dtype=complex)
    inv[keep] = w[keep] / tree.pressure_transfer(f[keep], site)
    y = np.fft.irfft(np.fft.rfft(padded, n) * inv, n)
    return y[x.size : 2 * x.size] + p_out


class CentralEstimator:
    """`central_from_peripheral` chunk by chunk, in bounded memory (blocks with margins).

    The whole-record estimate is a convolution with the impulse response of ``W / H_site``,
    which decays as ``1/t^3`` (the 10-15 Hz raised cosine): below 1e-7 of its peak beyond
    16 s. Each block of `block_s` seconds of output is computed from its input with `margin_s`
    seconds either side (mirrored at the record's ends, as the whole-record estimate does),
    so the estimate equals the whole-record one to 0.01 Pa (measured: 0.002 Pa on a radial
    record, whose estimate is itself 1000 Pa from the true root pressure) while holding only
    ``block_s + 2 margin_s`` seconds of samples. A record no longer than one block plus its
    margins is estimated in one call of `central_from_peripheral` (identical output).

    Output lags input by up to ``block_s + margin_s`` seconds: `push` returns what is
    complete, `finish` the rest.

    Parameters
    ----------
    fs : float
        Hz.
    site : str
        The peripheral site.
    arteries : ArterialTree or ArterialParams or None
    band_hz : tuple of float
        As in `central_from_peripheral`.
    p_out : float
        Pa.
    block_s, margin_s : float
        Block and margin lengths, s.
    """

    def __init__(
        self,
        fs: float,
        site: str,
        arteries: ArterialTree | ArterialParams | None = None,
        *,
        band_hz: tuple[float, float] = (10.0, 15.0),
        p_out: float = OUTFLOW_PRESSURE,
        block_s: float = 64.0,
        margin_s: float = 16.0,
    ) -> None:
        lo, hi = band_hz
        if not 0 < lo < hi:
            raise ParameterError(f'band_hz must satisfy 0 < low < high, got {band_hz}')
        self.fs, self.site, self.tree = float(fs), site, _tree(arteries)
        self.band_hz, self.p_out = band_hz, float(p_out)
        self.block = max(1, int(round(block_s * fs)))
        self.margin = max(1, int(round(margin_s * fs)))
        self._buf = np.empty(0)  # input from sample self._b0 on (Pa, p_out not removed)
        self._b0 = 0
        self._done = 0  # samples estimated so far
        self._head: np.ndarray | None = None  # the record's first `margin` samples
        self._filters: dict[int, np.ndarray] = {}

    def _inverse(self, n: int) -> np.ndarray:
        """``W / H_site`` on the rfft grid of length n (cached)."""
        inv = self._filters.get(n)
        if inv is None:
            lo, hi = self.band_hz
            f = np.fft.rfftfreq(n, 1.0 / self.fs)
            w = np.where(
                f <= lo,
                1.0,
                np.where(f >= hi, 0.0, 0.5 * (1 + np.cos(np.pi * (f - lo) / (hi - lo)))),
            )
            keep = w > 0
            inv = np.zeros(f.size, dtype=complex)
            inv[keep] = w[keep] / self.tree.pressure_transfer(f[keep], self.site)
            self._filters[n] = inv
        return inv

    def _estimate(self, segment: np.ndarray, skip: int, count: int) -> np.ndarray:
        """`count` output samples from `skip` on of an (extended) input segment, Pa."""
        x = segment - self.p_out
        n = sfft.next_fast_len(x.size, real=True)
        y = np.fft.irfft(np.fft.rfft(x, n) * self._inverse(n), n)
        return y[skip : skip + count] + self.p_out

    def _blocks(self, final: bool) -> list[np.ndarray]:
        m, out = self.margin, []
        while True:
            a = self._done
            end = self._b0 + self._buf.size
            b = min(a + self.block, end) if final else a + self.block
            if b <= a or (not final and b + m > end):
                return out
            lo = a - m
            seg = self._buf[max(lo, self._b0) - self._b0 : min(b + m, end) - self._b0]
            if lo < 0:  # mirror at the start: sample -k is sample k - 1
                seg = np.concatenate([self._head[:-lo][::-1], seg])
            if b + m > end:  # mirror at the end: sample end - 1 + k is end - k
                tail = self._buf[self._buf.size - (b + m - end) :][::-1]
                seg = np.concatenate([seg, tail])
            out.append(self._estimate(seg, m, b - a))
            self._done = b
            keep = max(0, self._done - m - self._b0)
            self._buf, self._b0 = self._buf[keep:], self._b0 + keep

    def push(self, p: np.ndarray) -> np.ndarray:
        """Feed the next peripheral samples (Pa, finite); returns the estimates now complete."""
        x = np.asarray(p, dtype=float)
        if not np.all(np.isfinite(x)):
            raise InputError('p must be finite (Pa): fill the gaps first')
        self._buf = np.concatenate([self._buf, x])
        if self._head is None or self._head.size < self.margin:
            first = self._buf[: self.margin] if self._b0 == 0 else self._head
            self._head = first.copy()
        if self._b0 + self._buf.size <= self.block + 2 * self.margin:
            return np.empty(0)  # may still be a one-call record
        out = self._blocks(final=False)
        return np.concatenate(out) if out else np.empty(0)

    def finish(self) -> np.ndarray:
        """The remaining estimates, the record's end mirrored."""
        n = self._b0 + self._buf.size
        if self._done == 0 and n <= self.block + 2 * self.margin:
            self._done = n
            if n == 0:
                return np.empty(0)
            return central_from_peripheral(
                self._buf, self.fs, self.site, self.tree, band_hz=self.band_hz, p_out=self.p_out
            )
        if n < self.margin:
            raise InputError(f'record too short for a block estimate: {n} samples')
        out = self._blocks(final=True)
        return np.concatenate(out) if out else np.empty(0)


# --------------------------------------------------------------------------------------------
# Ejection flow
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EjectionFlow:
    """Left-ventricular outflow of one beat, in time from its onset.

    ``Q(t) = Qp sin(pi t / (2 tp))`` rising to the peak at ``tp``, ``Qp (1 - u^m)`` falling
    to 0 at the end of ejection ``te`` (``u = (t - tp) / (te - tp)``, ``m =
    decline_exponent``), then a reverse-flow half sine of ``reverse_duration`` holding
    ``reverse_volume`` (valve closure), then 0. ``Qp`` is set so that the net volume is the
    stroke volume. Defaults: the Pulse Wave Database baseline (peak-flow time 79 ms, reverse
    flow 0.73 ml; Charlton et al. 2019), stroke volume 70 ml.

    Parameters
    ----------
    stroke_volume : float
        Net ejected volume, m^3 (1 ml = 1e-6 m^3), 10-200 ml.
    peak_flow_time : float
        Onset to peak flow, s, 0.04-0.15.
    ejection_duration : float or None
        Onset to the end of forward flow, s; None: Weissler's ``0.413 - 0.0017 HR`` of each
        beat's heart rate (Circulation 37:149, 1968).
    decline_exponent : float
        ``m``, 1-4 (default 1.6).
    reverse_volume, reverse_duration : float
        m^3 (default 0.73 ml) and s (default 0.03).
    """

    stroke_volume: float = 70e-6
    peak_flow_time: float = 0.079
    ejection_duration: float | None = None
    decline_exponent: float = 1.6
    reverse_volume: float = 0.73e-6
    reverse_duration: float = 0.03

    def __post_init__(self) -> None:
        checks = {
            'stroke_volume': (10e-6, 200e-6),
            'peak_flow_time': (0.04, 0.15),
            'decline_exponent': (1.0, 4.0),
            'reverse_volume': (0.0, 10e-6),
            'reverse_duration': (0.005, 0.08),
        }
        if self.ejection_duration is not None:
            checks['ejection_duration'] = (0.12, 0.5)
        in_ranges(
            self,
            checks,
            {'stroke_volume': 'm^3', 'reverse_volume': 'm^3', 'decline_exponent': ''}
            | {k: 's' for k in ('peak_flow_time', 'reverse_duration', 'ejection_duration')},
        )


def ejection_flow(
    t: np.ndarray,
    onsets: np.ndarray,
    flow: EjectionFlow = EjectionFlow(),
    volume_scale: np.ndarray | None = None,
) -> np.ndarray:
    """Aortic inflow at times `t` for beats starting at `onsets`.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times, s.
    onsets : ndarray, shape (K + 1,)
        Beat onsets (the last closes the last beat), s, increasing.
    flow : EjectionFlow
    volume_scale : ndarray, shape (K,), optional
        Per-beat factor on the stroke volume.

    Returns
    -------
    ndarray, shape (n,)
        m^3/s (0 before the first onset and after the last).
    """
    t = np.asarray(t, dtype=float)
    on = np.asarray(onsets, dtype=float)
    periods = np.diff(on)
    k = np.searchsorted(on, t, side='right') - 1
    inside = (k >= 0) & (k < periods.size)
    q = np.zeros(t.shape)
    kk = k[inside]
    tau = t[inside] - on[kk]
    hr = 60.0 / periods
    te = (
        np.full(periods.shape, flow.ejection_duration)
        if flow.ejection_duration
        else 0.413 - 0.0017 * hr
    )
    tp, m, tr = flow.peak_flow_time, flow.decline_exponent, flow.reverse_duration
    if np.any(te <= tp + 0.02) or np.any(te + tr >= periods):
        raise ParameterError(
            'a beat cannot hold the ejection: need peak_flow_time + 0.02 s < '
            'ejection duration and ejection + reverse flow < the beat period'
        )
    # unit-peak forward volume: tp 2/pi + (te - tp) m/(m+1)
    forward = tp * 2 / np.pi + (te - tp) * m / (m + 1)
    scale = np.ones(periods.shape) if volume_scale is None else np.asarray(volume_scale)
    qp = (flow.stroke_volume * scale + flow.reverse_volume) / forward
    qr = flow.reverse_volume * np.pi / (2 * tr)
    te_k, qp_k = te[kk], qp[kk]
    rise = tau < tp
    fall = ~rise & (tau < te_k)
    back = ~rise & ~fall & (tau < te_k + tr)
    out = np.zeros(tau.shape)
    out[rise] = qp_k[rise] * np.sin(0.5 * np.pi * tau[rise] / tp)
    u = (tau[fall] - tp) / (te_k[fall] - tp)
    out[fall] = qp_k[fall] * (1 - u**m)
    out[back] = -qr * np.sin(np.pi * (tau[back] - te_k[back]) / tr)
    q[inside] = out
    return q
