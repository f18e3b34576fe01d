"""The band-pass a measured BCG goes through before its waves are read: linear phase, streamed.

A measured BCG carries respiration (0.1-0.5 Hz, often several times the heartbeat's
amplitude), drift and an offset (a scale's static load, gravity on an accelerometer axis),
and noise above the BCG's band. On the raw signal a respiratory slope moves every peak and
valley of a beat (a slope of 0.1 peak-to-peak over a wave's width shifts it by milliseconds)
and a noise spike at a window's edge can be taken for a wave. So measured BCG is band-passed
first, as BCG is in practice (0.5-20 Hz or so: Inan et al., IEEE JBHI 19(5):1414-1427, 2015,
Sec. III; Giovangrandi et al., IEEE EMBC 2011, for the scale). The filter must not move the
waves in time, so it is a linear-phase FIR (window method, :func:`scipy.signal.firwin`, Hamming
window) and its constant delay ``(N - 1) / 2`` samples is taken off: output sample ``i`` is
the filtered signal *at* input index ``i`` (zero phase), as :func:`scipy.signal.filtfilt`
would give but with one pass and a known response.

Defaults (:class:`BandPass`): cut-offs 0.5 and 30 Hz; pass 0.75-25 Hz (heart rates from 45
bpm), stop below 0.25 Hz (respiration from 15 breaths per minute down, -53 dB) and above
35 Hz. The length is set by the low edge: ``N ~ 3.3 fs / 0.5 Hz``, 6.6 s of taps, so the delay
is 3.3 s: beats come 3.3 s later than raw. Beyond a stream's ends the filter sees the odd
reflection of the signal about its end sample (as :func:`scipy.signal.filtfilt` pads); its
error against the same signal filtered inside a longer record is, on a measured-like
MODERATE recording (breathing 2-3 x the BCG), 13 % of the BCG's peak-to-peak at the edge, 3 %
1 s in and under 1 % from 2 s in (scale and wrist alike), so the first and last
``EDGE_FRACTION`` x the delay (2.0 s) are flagged ``filter edge`` and the beats there are not
counted. Missing samples are filtered as the first finite value, and ``delay`` samples on
each side of them are flagged ``filtered across missing samples``.

Streaming: :class:`LinearPhaseFilter` computes its outputs in fixed blocks of the stream's
own indices (:func:`numpy.convolve` over the inputs around each block), so any chunking gives
the output of the whole signal in one call, bit for bit (:func:`scipy.signal.lfilter` with
carried state differs in the last bits between chunkings); memory is the taps and one block
plus the filter's length of input. Latency: the delay plus up to one block (1024 samples).
Non-finite samples are filtered as the first finite value and flagged.
:meth:`LinearPhaseFilter.gain` is the filter's (real, zero-phase) frequency response, so a
model waveform can be filtered the same way in the frequency domain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from bcg_nodes.core.checks import positive, positive_fields
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['BandPass', 'LinearPhaseFilter', 'band_pass']

_BLOCK = 1024
"""Outputs computed together: fixed blocks of the stream's indices (chunk-invariant)."""
EDGE = 'filter edge'
EDGE_FRACTION = 0.6
"""The flagged part of each end, as a fraction of the delay (module docstring)."""
ACROSS = 'filtered across missing samples'


@dataclass(frozen=True)
class BandPass:
    """A band-pass in Hz: cut-offs (-6 dB) and transition widths.

    Attributes
    ----------
    low_hz, low_width_hz : float
        Low cut-off and the width of its transition band (sets the filter's length:
        ``N ~ 3.3 fs / low_width_hz``).
    high_hz, high_width_hz : float
        High cut-off (must lie below the Nyquist frequency minus half its width) and its width.
    """

    low_hz: float = 0.5
    low_width_hz: float = 0.5
    high_hz: float = 30.0
    high_width_hz: float = 10.0

    def __post_init__(self) -> None:
        positive_fields(self)
        if self.low_hz - self.low_width_hz / 2 < 0:
            raise ParameterError(
                f'BandPass: low_hz {self.low_hz} Hz with a {self.low_width_hz} Hz transition '
                'reaches below 0 Hz; narrow the transition or raise the cut-off'
            )
        if self.low_hz + self.low_width_hz / 2 >= self.high_hz - self.high_width_hz / 2:
            raise ParameterError(
                f'BandPass: the pass band {self.low_hz}-{self.high_hz} Hz is closed by its '
                'transition bands; widen it'
            )


class LinearPhaseFilter:
    """Streaming zero-phase (delay-compensated) FIR band-pass (module docstring).

    Parameters
    ----------
    sample_rate : float
        Hz; the high cut-off plus half its transition must lie below the Nyquist frequency.
    band : BandPass

    :meth:`process` a chunk of samples; it returns the filtered samples that became final,
    and the stream index of the first (the input's index less the delay). :meth:`flush`
    returns the last ``delay`` samples.
    """

    def __init__(self, sample_rate: float, band: BandPass = BandPass()) -> None:
        fs = positive('LinearPhaseFilter', 'sample_rate', sample_rate, 'Hz')
        nyq = fs / 2
        if band.high_hz + band.high_width_hz / 2 >= nyq:
            raise ParameterError(
                f'the band-pass reaches {band.high_hz + band.high_width_hz / 2:g} Hz, past the '
                f'Nyquist frequency {nyq:g} Hz of {fs:g} Hz: lower high_hz or sample faster'
            )
        n = int(math.ceil(3.3 * fs / min(band.low_width_hz, band.high_width_hz))) | 1  # odd
        # the two edges as one low-pass minus another: pass between the cut-offs
        self.taps = signal.firwin(n, [band.low_hz, band.high_hz], pass_zero=False, fs=fs)
        self.sample_rate = fs
        self.band = band
        self.delay = (n - 1) // 2
        """Samples between an input and its filtered output (the taps' centre)."""
        self.edge = round(EDGE_FRACTION * self.delay)
        """Samples at each end of a stream flagged ``filter edge``."""
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next sample is its index 0."""
        self._buf = np.empty(0)  # inputs from stream index self._buf_first on
        self._buf_first = 0
        self._seen = 0  # input samples taken
        self._next = 0  # next output index
        self._head = np.empty(0)  # the first delay + 1 inputs (the start's reflection)
        self._offset: float | None = None  # first finite sample: subtracted (no DC step)

    @property
    def buffered_samples(self) -> int:
        """Input samples in memory now (the filter's length and a block, plus a chunk)."""
        return int(self._buf.size + self._head.size)

    def gain(self, freqs_hz: np.ndarray) -> np.ndarray:
        """The zero-phase frequency response (real) at ``freqs_hz`` (Hz), shape as given."""
        f = np.asarray(freqs_hz, dtype=float)
        _, h = signal.freqz(self.taps, worN=np.abs(f).ravel(), fs=self.sample_rate)
        w = 2 * np.pi * np.abs(f).ravel() / self.sample_rate
        return np.real(h * np.exp(1j * w * self.delay)).reshape(f.shape)

    def process(self, x: np.ndarray) -> tuple[int, np.ndarray, list[FlaggedSpan]]:
        """Filter the next samples (shape (n,)): ``(first index, filtered samples, spans)``.

        The filtered samples are those of input indices ``first ..`` (final once the input
        reaches ``delay`` + one block past them); the spans (input indices) are the stream's
        start edge and any non-finite run widened by the delay."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise InputError(f'samples must be a 1-D array, got shape {x.shape}')
        spans = []
        if self._seen == 0 and x.size:
            spans.append(FlaggedSpan(0, self.edge, EDGE, 'bcg', 'filtered on a reflection'))
        bad = ~np.isfinite(x)
        if self._offset is None and (~bad).any():
            self._offset = float(x[~bad][0])
        if bad.any():
            edges = np.flatnonzero(np.diff(np.r_[False, bad, False]))
            for a, b in zip(edges[::2], edges[1::2]):
                lo = max(0, self._seen + int(a) - self.delay)
                spans.append(
                    FlaggedSpan(lo, self._seen + int(b) + self.delay, ACROSS, 'bcg', 'as zeros')
                )
            x = np.where(bad, self._offset or 0.0, x)
        x = x - (self._offset or 0.0)
        if self._head.size <= self.delay:  # the start, for its reflection
            self._head = np.concatenate([self._head, x[: self.delay + 1 - self._head.size]])
        self._buf = np.concatenate([self._buf, x])
        self._seen += x.size
        first = self._next
        out = []
        while self._next + _BLOCK + self.delay <= self._seen:
            out.append(self._block(self._next + _BLOCK))
        return first, np.concatenate(out) if out else np.empty(0), spans

    def flush(self) -> tuple[int, np.ndarray, list[FlaggedSpan]]:
        """End of the stream: the samples not yet final (those of the last ``delay`` filtered
        against zeros past the end, flagged); the filter then starts over."""
        end, first = self._seen, self._next
        out = []
        while self._next < end:
            out.append(self._block(min(self._next + _BLOCK, end)))
        spans = []
        if end:
            spans.append(
                FlaggedSpan(max(0, end - self.edge), end, EDGE, 'bcg', 'filtered on a reflection')
            )
        self.reset()
        return first, np.concatenate(out) if out else np.empty(0), spans

    def _block(self, stop: int) -> np.ndarray:
        """Outputs ``self._next .. stop`` from the inputs around them (beyond the stream's
        ends their odd reflection about the end sample, as :func:`scipy.signal.filtfilt` pads):
        a dot product per output over the same inputs in the same order whatever the
        chunking, so the result is bit for bit that of the whole signal."""
        lo, hi = self._next - self.delay, stop + self.delay
        idx = np.arange(lo, hi)
        w = np.empty(hi - lo)
        inside = (idx >= 0) & (idx < self._seen)
        w[inside] = self._buf[idx[inside] - self._buf_first]
        before = idx < 0
        if before.any():  # 2 x[0] - x[-i]
            k = np.minimum(-idx[before], self._head.size - 1)
            w[before] = 2.0 * self._head[0] - self._head[k]
        after = idx >= self._seen
        if after.any():  # 2 x[end-1] - x[2 (end-1) - i]
            last = self._seen - 1
            k = np.maximum(2 * last - idx[after], self._buf_first)
            w[after] = 2.0 * self._buf[last - self._buf_first] - self._buf[k - self._buf_first]
        y = np.convolve(w, self.taps, mode='valid')
        self._next = stop
        keep = max(self._buf_first, self._next - self.delay)
        self._buf = self._buf[keep - self._buf_first :]
        self._buf_first = keep
        return y


def band_pass(x: np.ndarray, sample_rate: float, band: BandPass = BandPass()) -> np.ndarray:
    """The filter on a whole signal (shape (n,) -> (n,)), the streaming filter's output."""
    f = LinearPhaseFilter(sample_rate, band)
    first, y, _ = f.process(x)
    first2, y2, _ = f.flush()
    out = np.concatenate([y, y2])
    assert first == 0 and out.size == np.asarray(x).size, (first, out.size)
    return out
