"""Missing samples and artefact flags of a pressure stream, chunk by chunk.

`ChannelScan` does what `bcg_nodes.core.bp_import.fill_missing` and `detect_artefacts` do on
a whole array, on chunks of any size, with the same filled samples (bit for bit) and the
same flags: memory is bounded by the pulse window and the merge gap, not the record. The
texts of the flags are here (`missing_flag`, `artefact_detail`), used by both.

Units: pressures Pa (mmHg in the texts, as labelled), sample rate Hz, indices in samples.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from bcg_nodes.core.errors import InputError
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

if TYPE_CHECKING:
    from bcg_nodes.core.bp_import import ArtefactRules

__all__ = ['ARTEFACTS', 'ChannelScan', 'SpanTracker', 'artefact_detail', 'missing_flag']

ARTEFACTS = ('implausible_low', 'implausible_high', 'no_pulsatility', 'slew')
"""The artefact reasons, in the order their flags are listed."""

_PIECE = 1 << 16
"""Longest piece of a filled missing run handed on at once, samples."""


def missing_flag(a: int, b: int, fs: float, max_fill: float, channel: str) -> FlaggedSpan:
    """The flag of missing samples ``a <= n < b``: ``nan_interpolated`` up to `max_fill` s,
    else ``nan_gap``."""
    what = f'{b - a} missing samples ({(b - a) / fs:.3f} s) from sample {a}'
    if (b - a) / fs > max_fill:
        detail = f'{what}: longer than {max_fill:g} s, bridged linearly, not usable'
        return FlaggedSpan(a, b, 'nan_gap', channel, detail)
    return FlaggedSpan(a, b, 'nan_interpolated', channel, f'{what}: filled by linear interpolation')


def artefact_detail(
    reason: str, rules: ArtefactRules, fs: float, low: float, high: float, step: float
) -> str:
    """What an artefact span holds: its lowest and highest pressure and largest sample step
    (Pa; the step is read for ``'slew'`` only), as mmHg text."""
    if reason == 'implausible_low':
        return f'below {rules.plausible_mmhg[0]:g} mmHg (min {pa_to_mmhg(low):.1f} mmHg)'
    if reason == 'implausible_high':
        return f'above {rules.plausible_mmhg[1]:g} mmHg (max {pa_to_mmhg(high):.1f} mmHg)'
    if reason == 'no_pulsatility':
        return (
            f'peak-to-peak below {rules.min_pulse_mmhg:g} '
            f'mmHg over {rules.pulse_window:g} s windows (range {pa_to_mmhg(low):.1f} to '
            f'{pa_to_mmhg(high):.1f} mmHg)'
        )
    return (
        f'changes faster than {rules.max_slew_mmhg_per_s:g} mmHg/s '
        f'(up to {pa_to_mmhg(step * fs):.0f} mmHg/s)'
    )


class SpanTracker:
    """Runs of True in a mask given chunk by chunk, joined over gaps shorter than `gap`
    samples, with the lowest, highest value and largest step of the values over each span.

    ``spans`` holds the closed spans as (start, stop, low, high, step).
    """

    def __init__(self, gap: int) -> None:
        self.gap = max(int(gap), 1)  # a run cut by a chunk boundary (gap 0) always joins
        self.spans: list[tuple[int, int, float, float, float]] = []
        self._open = False
        self._start = self._stop = self._pos = 0
        self._at_stop = (0.0, 0.0, 0.0)
        self._cum = [0.0, 0.0, 0.0]  # low, high, step from _start up to _pos
        self._last = 0.0  # value at _pos - 1

    def _extend(self, seg: np.ndarray, before: float | None) -> None:
        if seg.size == 0:
            return
        c = self._cum
        c[0], c[1] = min(c[0], float(seg.min())), max(c[1], float(seg.max()))
        if before is not None:
            c[2] = max(c[2], float(abs(seg[0] - before)))
        if seg.size > 1:
            c[2] = max(c[2], float(np.abs(np.diff(seg)).max()))
        self._last = float(seg[-1])

    def _close(self) -> None:
        if self._open:
            self.spans.append((self._start, self._stop, *self._at_stop))
            self._open = False

    def push(self, mask: np.ndarray, values: np.ndarray, offset: int) -> None:
        """The mask and values of samples ``offset ...`` (contiguous with the last push)."""
        edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        end = offset + mask.size
        for a, b in zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()):
            ga, gb = offset + a, offset + b
            if self._open and ga - self._stop < self.gap:
                seg = values[self._pos - offset : b]
                self._extend(seg, self._last)
            else:
                self._close()
                self._open, self._start = True, ga
                seg = values[a:b]
                self._cum = [float(seg.min()), float(seg.max()), 0.0]
                self._extend(seg, None)
            self._stop = self._pos = gb
            self._at_stop = (self._cum[0], self._cum[1], self._cum[2])
        if self._open:
            if end - self._stop >= self.gap:
                self._close()
            else:
                self._extend(values[self._pos - offset :], self._last)
                self._pos = end

    def finish(self) -> None:
        """Close the open span (the end of the stream)."""
        self._close()


class _ArtefactScan:
    """`detect_artefacts` chunk by chunk on finite samples (Pa)."""

    def __init__(self, fs: float, rules: ArtefactRules, channel: str) -> None:
        self.fs, self.rules, self.channel = fs, rules, channel
        self.lo, self.hi = (mmhg_to_pa(v) for v in rules.plausible_mmhg)
        self.w = max(2, int(round(rules.pulse_window * fs)))
        self.min_ptp = mmhg_to_pa(rules.min_pulse_mmhg)
        self.max_step = mmhg_to_pa(rules.max_slew_mmhg_per_s)
        gap = int(round(rules.merge_gap * fs))
        self._tracks = {r: SpanTracker(gap if gap > 0 else 0) for r in ARTEFACTS}
        self._buf, self._b0 = np.empty(0), 0  # samples from _b0 on
        self._n = self._done = self._next = 0  # samples in; final; next window start
        self._starts, self._s0 = np.zeros(0, dtype=bool), 0  # flat windows from start _s0

    def push(self, x: np.ndarray) -> None:
        self._buf = np.concatenate([self._buf, x])
        self._n += x.size
        w, n = self.w, self._n
        if n >= w and n - w >= self._next:
            sub = self._buf[self._next - self._b0 :]
            ptp = ndimage.maximum_filter1d(sub, w) - ndimage.minimum_filter1d(sub, w)
            flat = ptp[w // 2 : sub.size - w + w // 2 + 1] < self.min_ptp
            self._starts = np.concatenate([self._starts, flat])
            self._next = n - w + 1
        self._scan(min(self._next, n - 1))

    def _scan(self, end: int) -> None:
        """Masks of samples ``_done <= k < end`` into the span trackers."""
        a, w = self._done, self.w
        if end <= a:
            return
        vals = self._buf[a - self._b0 : end - self._b0]
        q = a - w + 1  # first window start that can hold sample a
        st = np.zeros(end - q, dtype=bool)
        lo_s, hi_s = max(q, self._s0), min(end, self._s0 + self._starts.size)
        if hi_s > lo_s:
            st[lo_s - q : hi_s - q] = self._starts[lo_s - self._s0 : hi_s - self._s0]
        cs = np.concatenate([[0], np.cumsum(st)])
        k = np.arange(a, end)
        flat = cs[k - q + 1] - cs[k - a] > 0
        first = max(a - 1, 0)
        ext = self._buf[first - self._b0 : min(end + 1, self._n) - self._b0]
        steps = np.abs(np.diff(ext)) * self.fs > self.max_step  # step i: sample first + i
        fast = np.zeros(end - a, dtype=bool)
        left = steps[: end - a] if a > 0 else np.concatenate([[False], steps[: end - a - 1]])
        fast |= left
        right = steps[a - first :]
        fast[: right.size] |= right
        masks = {
            'implausible_low': vals < self.lo,
            'implausible_high': vals > self.hi,
            'no_pulsatility': flat,
            'slew': fast,
        }
        for reason, mask in masks.items():
            self._tracks[reason].push(mask, vals, a)
        self._done = end
        keep = max(0, min(end - 1, self._next) - self._b0)
        self._buf, self._b0 = self._buf[keep:], self._b0 + keep
        drop = max(0, end - w + 1 - self._s0)
        self._starts, self._s0 = self._starts[drop:], self._s0 + drop

    def finish(self) -> list[FlaggedSpan]:
        self._scan(self._n)
        flags = []
        for reason, track in self._tracks.items():
            track.finish()
            for a, b, low, high, step in track.spans:
                detail = artefact_detail(reason, self.rules, self.fs, low, high, step)
                flags.append(FlaggedSpan(a, b, reason, self.channel, f'{self.channel} {detail}'))
        return flags


class ChannelScan:
    """One channel's missing samples filled and flagged, and its artefacts flagged.

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    rules : ArtefactRules
        Thresholds (`rules.max_fill` for the missing runs).
    channel : str
        Channel name for the flags.

    `push` takes the next samples (Pa, NaN / inf missing) and returns the filled samples
    now known (a missing run waits for the next valid sample); `finish` returns the rest
    and the flags: the missing runs, then the artefacts in `ARTEFACTS` order, as
    `fill_missing` + `detect_artefacts` list them.
    """

    def __init__(self, fs: float, rules: ArtefactRules, channel: str) -> None:
        self.fs, self.rules, self.channel = fs, rules, channel
        self.n = 0
        self._left: float | None = None  # last valid sample
        self._run = 0  # missing samples waiting, ending at n
        self._missing: list[FlaggedSpan] = []
        self._artefacts = _ArtefactScan(fs, rules, channel)

    def _fill(self, right: float | None) -> list[np.ndarray]:
        """The waiting run, interpolated (as np.interp on the whole array would)."""
        a, b = self.n - self._run, self.n
        self._missing.append(missing_flag(a, b, self.fs, self.rules.max_fill, self.channel))
        out = []
        for c in range(a, b, _PIECE):
            idx = np.arange(c, min(b, c + _PIECE), dtype=float)
            if self._left is None or right is None:
                out.append(np.full(idx.size, right if self._left is None else self._left))
            else:
                out.append(np.interp(idx, [a - 1.0, float(b)], [self._left, right]))
        self._run = 0
        return out

    def _hand_on(self, pieces: list[np.ndarray]) -> list[np.ndarray]:
        for p in pieces:
            self._artefacts.push(p)
        return pieces

    def push(self, x: np.ndarray) -> list[np.ndarray]:
        """Filled samples now known (a list of pieces), for the next samples `x` (Pa)."""
        x = np.array(x, dtype=float)
        bad = ~np.isfinite(x)
        out: list[np.ndarray] = []
        if not bad.any():
            if self._run:
                out += self._fill(float(x[0]))
            self.n += x.size
            self._left = float(x[-1]) if x.size else self._left
            return self._hand_on(out + [x])
        edges = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
        pos = 0
        for a, b in zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()):
            if a > pos:
                if self._run:
                    out += self._fill(float(x[pos]))
                out.append(x[pos:a])
                self.n += a - pos
                self._left = float(x[a - 1])
            self._run += b - a
            self.n += b - a
            pos = b
        if pos < x.size:
            if self._run:
                out += self._fill(float(x[pos]))
            out.append(x[pos:])
            self.n += x.size - pos
            self._left = float(x[-1])
        return self._hand_on(out)

    def finish(self) -> tuple[list[np.ndarray], list[FlaggedSpan]]:
        """(the last filled samples, every flag of the channel).

        Raises
        ------
        InputError
            If no sample of the channel is valid.
        """
        if self._left is None:
            raise InputError(f'channel {self.channel} has no valid sample (all {self.n} missing)')
        out = self._hand_on(self._fill(None)) if self._run else []
        return out, self._missing + self._artefacts.finish()
