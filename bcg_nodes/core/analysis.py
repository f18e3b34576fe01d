"""Per-beat wave analysis of aligned streams: pressure (beats) + limb BCG + force BCG.

:class:`WaveAnalyzer` takes the three streams in chunks, each chunk tagged with the stream
index of its first sample, and emits one :class:`BeatRecord` per beat as soon as the beat is
final (its next onset found) and every signal covers it. Streams are aligned by sample
index, never by arrival order, so they may arrive interleaved in any way.

Gaps: a jump forward in a stream's index is a gap. In the pressure stream it ends the beat
in progress (the beat detector restarts after the gap; the gap is returned as a flagged
span). In a BCG stream, a beat that overlaps the gap is emitted with ``valid = False`` and
the gap named as the reason. Samples are never filled in.

Settling: after a gap in the limb BCG stream (or a restart of its publisher) the body filter
that produces it starts again at rest, so for a while its output is the true response plus
a decaying free response (the slowest mode, 2.35 Hz with damping 0.12, decays as e^-1.77t:
3.6 % on amplitudes in the first second, 0.03 % after 3 s). Beats that start within
``settle_s`` (3 s) after such a point are emitted with ``valid = False``, the reason naming
it. (A stream's very start is the same, but the beat detector learns for its first 3 s.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from bcg_nodes.core.beats import Beat, BeatConfig, BeatSegmenter
from bcg_nodes.core.onsets import OnsetConfig
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.waves import SIGNALS, SignalResult, SignalSpec, detect_waves

__all__ = ['BeatRecord', 'WaveAnalyzer', 'analyse']

#: BCG streams the analyzer reads, by result field: (stream name, signal name in that stream)
_SOURCES = {'scale': 'scale_displacement', 'wrist': 'wrist_acceleration', 'force': 'force'}


@dataclass(frozen=True)
class BeatRecord:
    """The features of one beat; fields as in ``bcg_msgs/BeatFeatures`` (without header).

    Attributes
    ----------
    beat_index : int
    onset_sample_index : int
    onset_time : float
        s since the stream's first sample (index 0).
    duration : float
        s, onset to next onset.
    valid : bool
    invalid_reason : str
    scale, wrist, force : SignalResult
    """

    beat_index: int
    onset_sample_index: int
    onset_time: float
    duration: float
    valid: bool
    invalid_reason: str
    scale: SignalResult
    wrist: SignalResult
    force: SignalResult


_TRIM_AT = 512


class _IndexedBuffer:
    """Samples of one signal by stream index, with the gaps seen (never filled)."""

    def __init__(self, keep_gaps_n: int = 0, restarted: bool = False) -> None:
        self.base = 0  # index of data[0]
        self.data = np.empty(0)
        self.started = False
        self.gaps: list[tuple[int, int]] = []  # [start, end) of missing samples
        self.keep_gaps_n = keep_gaps_n  # gaps are kept this long after their end
        self.restarted = restarted  # a publisher restart began this buffer
        self.first = 0  # stream index of the first sample

    @property
    def end(self) -> int:
        return self.base + self.data.size

    def add(self, first: int, x: np.ndarray) -> None:
        if not self.started:
            self.base, self.started, self.first = first, True, first
        if first < self.end:  # repeated samples: keep the first copy
            x = x[self.end - first :]
            first = self.end
        if first > self.end:
            self.gaps.append((self.end, first))
            self.data = np.concatenate((self.data, np.full(first - self.end, np.nan)))
        self.data = np.concatenate((self.data, x))

    def covers(self, hi: int) -> bool:
        return self.started and self.end >= hi

    def window(self, lo: int, hi: int) -> np.ndarray:
        if lo < self.base or hi > self.end:
            raise AssertionError(f'samples {lo}-{hi} requested, {self.base}-{self.end} held')
        return self.data[lo - self.base : hi - self.base]

    def gap_in(self, lo: int, hi: int) -> tuple[int, int] | None:
        return next(((a, b) for a, b in self.gaps if a < hi and b > lo), None)

    def resumed_before(self, lo: int, n: int) -> tuple[int, int] | None:
        """The gap (or restart: ``(first, first)``) whose end lies in ``(lo - n, lo]``."""
        if self.restarted and self.first <= lo < self.first + n:
            return self.first, self.first
        return next(((a, b) for a, b in self.gaps if b <= lo < b + n), None)

    def trim(self, keep_from: int) -> None:
        drop = keep_from - self.base
        if drop >= _TRIM_AT:  # drop in steps (each is a copy); what is kept is never used
            # before keep_from, so keeping up to _TRIM_AT more samples changes nothing
            self.data = self.data[drop:]
            self.base = keep_from
            self.gaps = [(a, b) for a, b in self.gaps if b + self.keep_gaps_n > keep_from]


class WaveAnalyzer:
    """Streaming per-beat analysis.

    Parameters
    ----------
    sample_rate : float
        Hz, shared by the three streams.
    specs : mapping, optional
        ``{'scale': SignalSpec, 'wrist': SignalSpec, 'force': SignalSpec}``; default
        :data:`bcg_nodes.core.waves.SIGNALS`.
    beat_config, onset_config : optional
        Beat segmentation settings.
    settle_s : float, optional
        Beats starting less than this (s, default 3) after a gap in the limb BCG stream or
        a restart of it are invalid: the body filter restarts at rest (module docstring).

    Feed :meth:`add_pressure`, :meth:`add_limb` and :meth:`add_force` in any order; each
    returns the beats that became complete. :meth:`flush` at the end of the streams.
    """

    def __init__(
        self,
        sample_rate: float,
        specs: Mapping[str, SignalSpec] = SIGNALS,
        beat_config: BeatConfig = BeatConfig(),
        onset_config: OnsetConfig = OnsetConfig(),
        settle_s: float = 3.0,
    ) -> None:
        if not (math.isfinite(settle_s) and settle_s >= 0):
            raise ValueError(f'settle_s = {settle_s!r} s: give a time >= 0 (0: no settling)')
        missing = sorted(set(_SOURCES) - set(specs))
        if missing:
            raise ValueError(f'specs needs a SignalSpec for {", ".join(missing)}')
        self.sample_rate = float(sample_rate)
        self.specs = dict(specs)
        self._segmenter = BeatSegmenter(sample_rate, beat_config, onset_config)
        self._margin = 2  # samples around a beat for the parabola
        self._settle_n = round(settle_s * self.sample_rate)
        self.reset()

    def reset(self) -> None:
        """Forget all streams."""
        self._segmenter.reset()
        self._p_origin: int | None = None  # stream index of the segmenter's sample 0
        self._p_end = 0
        self._buffers = {name: _IndexedBuffer(self._settle_n) for name in _SOURCES.values()}
        self._queue: list[Beat] = []
        self._beats_seen = 0  # beats numbered so far (over gaps too)
        self._number_offset = 0  # added to the segmenter's numbers
        self.spans: list[FlaggedSpan] = []  # flagged spans so far (stream indices)

    @property
    def latency_s(self) -> float:
        """Delay from a beat's end (next onset) to its emission, when BCG is on time (s)."""
        return self._segmenter.latency_s

    # -- inputs ---------------------------------------------------------------------------

    def add_pressure(self, first_sample_index: int, p0: np.ndarray) -> list[BeatRecord]:
        """Aortic-root pressure samples (Pa) starting at ``first_sample_index``."""
        p0 = np.asarray(p0, dtype=np.float64)
        if self._p_origin is None:
            self._p_origin = self._p_end = first_sample_index
        if first_sample_index < self._p_end:  # repeated samples
            p0 = p0[self._p_end - first_sample_index :]
            first_sample_index = self._p_end
        if first_sample_index > self._p_end:  # a gap: finish what can be, restart
            self._take(*self._segmenter.flush())
            self.spans.append(
                FlaggedSpan(self._p_end, first_sample_index, 'gap in the pressure stream')
            )
            self._segmenter.reset()  # its numbers start at 0 again: continue
            self._number_offset = self._beats_seen  # ours after the ones before the gap
            self._p_origin = first_sample_index
        self._p_end = first_sample_index + p0.size
        self._take(*self._segmenter.process(p0))
        return self._emit()

    def restart_signal(self, stream: str) -> None:
        """Forget the buffered samples of one BCG stream ('limb' or 'force') whose publisher
        restarted: its next samples start a new index range."""
        names = {'limb': ('scale_displacement', 'wrist_acceleration'), 'force': ('force',)}
        for name in names[stream]:
            # a limb BCG that had started comes from a body filter restarted at rest
            restarted = stream == 'limb' and self._buffers[name].started
            self._buffers[name] = _IndexedBuffer(self._settle_n, restarted=restarted)

    def add_limb(
        self,
        first_sample_index: int,
        scale_displacement: np.ndarray,
        wrist_acceleration: np.ndarray,
    ) -> list[BeatRecord]:
        """Limb BCG samples: scale displacement (m) and wrist acceleration (m/s^2)."""
        self._buffers['scale_displacement'].add(
            first_sample_index, np.asarray(scale_displacement, np.float64)
        )
        self._buffers['wrist_acceleration'].add(
            first_sample_index, np.asarray(wrist_acceleration, np.float64)
        )
        return self._emit()

    def add_force(self, first_sample_index: int, force: np.ndarray) -> list[BeatRecord]:
        """Force BCG samples (N)."""
        self._buffers['force'].add(first_sample_index, np.asarray(force, np.float64))
        return self._emit()

    def flush(self) -> list[BeatRecord]:
        """End of the streams: finish every beat the signals cover; drop the rest."""
        self._take(*self._segmenter.flush())
        out = self._emit()
        self._queue.clear()
        return out

    # -- beats ----------------------------------------------------------------------------

    def _take(self, beats: list[Beat], spans: list[FlaggedSpan]) -> None:
        o = self._p_origin or 0
        if self._number_offset:
            beats = [replace(b, number=b.number + self._number_offset) for b in beats]
        self._beats_seen += len(beats)
        self._queue += [_shift(b, o, self.sample_rate) for b in beats]
        self.spans += [replace(s, start=s.start + o, stop=s.stop + o) for s in spans]

    def _emit(self) -> list[BeatRecord]:
        out: list[BeatRecord] = []
        while self._queue:
            beat = self._queue[0]
            lo = int(math.floor(beat.onset.index)) - self._margin
            hi = int(math.ceil(beat.end_index)) + self._margin + 1
            if not all(buf.covers(hi) for buf in self._buffers.values()):
                break
            out.append(self._analyse(beat, max(lo, 0), hi))
            self._queue.pop(0)
        if self._queue:
            keep = int(math.floor(self._queue[0].onset.index))
        else:
            keep = (self._p_origin or 0) + self._segmenter.pending_from
        keep -= self._margin
        for buf in self._buffers.values():
            buf.trim(keep)
        return out

    def _analyse(self, beat: Beat, lo: int, hi: int) -> BeatRecord:
        reasons = [] if beat.valid else [beat.reason]
        start = beat.onset.sample_index
        resumed = self._buffers['scale_displacement'].resumed_before(start, self._settle_n)
        if resumed is not None and resumed[0] == resumed[1] and resumed[0] <= (self._p_origin or 0):
            resumed = None  # restarted with (or before) the pressure: a stream's start
        if resumed is not None:
            where = (
                f'the gap at samples {resumed[0]}-{resumed[1]}'
                if resumed[1] > resumed[0]
                else f'its restart at sample {resumed[0]}'
            )
            reasons.append(
                f'limb BCG settling after {where} (the body filter restarts at '
                f'rest; {self._settle_n / self.sample_rate:g} s)'
            )
        results = {}
        for field, stream in _SOURCES.items():
            buf = self._buffers[stream]
            gap = buf.gap_in(lo, hi)
            if gap is not None:
                reasons.append(f'gap in the {stream} stream at samples {gap[0]}-{gap[1]}')
            if lo < buf.base:
                reasons.append(f'the {stream} stream starts after this beat begins')
                x = np.concatenate((np.full(buf.base - lo, np.nan), buf.window(buf.base, hi)))
                gap = (lo, buf.base)
            else:
                x = buf.window(lo, hi)
            if not math.isfinite(x @ x):  # the usual beat: all finite, one pass
                if gap is None and not np.isfinite(x).all():
                    reasons.append(f'non-finite {stream} samples')
                x = np.nan_to_num(x)
            results[field] = detect_waves(
                x,
                self.sample_rate,
                beat.onset.index - lo,
                self.specs[field],
                end=beat.end_index - lo,
            )
        return BeatRecord(
            beat.number,
            beat.onset.sample_index,
            beat.onset.time,
            beat.duration_s,
            not reasons,
            '; '.join(reasons),
            results['scale'],
            results['wrist'],
            results['force'],
        )


def _shift(beat: Beat, origin: int, sample_rate: float) -> Beat:
    """A beat from a segmenter whose sample 0 is stream index ``origin``, in stream indices."""
    if origin == 0:
        return beat
    index = beat.onset.index + origin
    onset = replace(
        beat.onset,
        index=index,
        sample_index=beat.onset.sample_index + origin,
        time=index / sample_rate,
        upstroke_index=beat.onset.upstroke_index + origin,
    )
    return replace(beat, onset=onset, end_index=beat.end_index + origin)


def analyse(
    sample_rate: float,
    p0: np.ndarray,
    scale_displacement: np.ndarray,
    wrist_acceleration: np.ndarray,
    force: np.ndarray,
    **options: object,
) -> tuple[list[BeatRecord], list[FlaggedSpan]]:
    """Whole-signal analysis (arrays of equal length, sample 0 = index 0) in one call."""
    analyzer = WaveAnalyzer(sample_rate, **options)  # type: ignore[arg-type]
    analyzer.add_limb(0, scale_displacement, wrist_acceleration)
    analyzer.add_force(0, force)
    records = analyzer.add_pressure(0, p0) + analyzer.flush()
    return records, analyzer.spans
