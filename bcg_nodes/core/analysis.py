"""Per-beat wave analysis of aligned streams: pressure (beats) + limb BCG + force BCG.

:class:`WaveAnalyzer` takes the three streams in chunks, each chunk tagged with the stream
index of its first sample, and emits one :class:`BeatRecord` per beat as soon as the beat is
final (its next onset found) and every signal covers it. Streams are aligned by sample
index, never by arrival order, so they may arrive interleaved in any way.
:class:`StreamAnalysis` is what live consumers and :func:`analyse` feed: it follows each
chunk stream's continuity (:mod:`bcg_nodes.core.continuity`), batches chunks, starts a new
analysis at a restart or rate change of the pressure stream and stamps the beats.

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

Flagged spans of the record: spans found before the streams (the import's, stored in the
bag, :func:`bcg_msgs_py.spans.read_flagged_spans`; published by the playback on
``/bp/flagged_spans``) are given with :meth:`StreamAnalysis.add_spans`; a beat that touches
one is emitted with ``valid = False``, the span's reason named.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from bcg_nodes.core.beats import Beat, BeatConfig, BeatSegmenter
from bcg_nodes.core.continuity import Event, StreamTracker, TimeBase
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.onsets import OnsetConfig
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.waves import SIGNALS, SignalResult, SignalSpec, detect_waves

__all__ = [
    'HOLD_S',
    'STREAMS',
    'BeatRecord',
    'StampedBeat',
    'StreamAnalysis',
    'WaveAnalyzer',
    'analyse',
]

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
    """Samples of one signal by stream index, with the gaps seen (never filled).

    The stream's continuity (gaps, repeated samples) is its :class:`StreamTracker`'s (on
    indices only); the samples held may start later than the stream (:meth:`trim`) and end
    earlier than its position (trimmed past it), so that trimming never hides a gap.
    """

    def __init__(self, keep_gaps_n: int = 0, restarted: bool = False) -> None:
        self.stream = StreamTracker()
        self.base = 0  # index of data[0]
        self.data = np.empty(0)
        self.gaps: list[tuple[int, int]] = []  # [start, end) of missing samples
        self.keep_gaps_n = keep_gaps_n  # gaps are kept this long after their end
        self.restarted = restarted  # a publisher restart began this buffer
        self.first = 0  # stream index of the first sample

    @property
    def started(self) -> bool:
        return self.stream.position is not None

    def add(self, first: int, x: np.ndarray) -> None:
        verdict = self.stream.accept(first, x.size)
        if verdict.event is Event.START:
            self.base = self.first = first
        elif verdict.event is Event.GAP:
            self.gaps.append((verdict.first - verdict.missing, verdict.first))
        if not verdict.take:
            return
        new = x[verdict.new]
        held_end = self.base + self.data.size
        start = max(verdict.first, self.base)  # before base: trimmed, no longer needed
        fill = np.full(start - held_end, np.nan)  # the missing samples of a gap
        self.data = np.concatenate((self.data, fill, new[start - verdict.first :]))

    def covers(self, hi: int) -> bool:
        return self.started and self.stream.position >= hi

    def window(self, lo: int, hi: int) -> np.ndarray:
        if lo < self.base or hi > self.base + self.data.size:
            raise AssertionError(
                f'samples {lo}-{hi} requested, {self.base}-{self.base + self.data.size} held'
            )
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
            raise ParameterError(f'settle_s = {settle_s!r} s: give a time >= 0 (0: no settling)')
        missing = sorted(set(_SOURCES) - set(specs))
        if missing:
            raise ParameterError(f'specs needs a SignalSpec for {", ".join(missing)}')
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
        self._pressure = StreamTracker()  # its continuity, on indices
        self._buffers = {name: _IndexedBuffer(self._settle_n) for name in _SOURCES.values()}
        self._queue: list[Beat] = []
        self._beats_seen = 0  # beats numbered so far (over gaps too)
        self._number_offset = 0  # added to the segmenter's numbers
        self.spans: list[FlaggedSpan] = []  # flagged spans so far (stream indices)
        self._flags: list[FlaggedSpan] = []  # the record's spans (add_spans), by start

    @property
    def latency_s(self) -> float:
        """Delay from a beat's end (next onset) to its emission, when BCG is on time (s)."""
        return self._segmenter.latency_s

    @property
    def buffered_samples(self) -> dict[str, int]:
        """Samples held now per BCG / force signal (bounded: trimmed behind the beats)."""
        return {name: int(buf.data.size) for name, buf in self._buffers.items()}

    # -- inputs ---------------------------------------------------------------------------

    def add_pressure(self, first_sample_index: int, p0: np.ndarray) -> list[BeatRecord]:
        """Aortic-root pressure samples (Pa) starting at ``first_sample_index``."""
        p0 = np.asarray(p0, dtype=np.float64)
        verdict = self._pressure.accept(first_sample_index, p0.size)
        if verdict.event is Event.START:
            self._p_origin = first_sample_index
        elif verdict.event is Event.GAP:  # finish what can be, restart
            self._take(*self._segmenter.flush())
            self.spans.append(
                FlaggedSpan(
                    verdict.first - verdict.missing, verdict.first, 'gap in the pressure stream'
                )
            )
            self._segmenter.reset()  # its numbers start at 0 again: continue
            self._number_offset = self._beats_seen  # ours after the ones before the gap
            self._p_origin = verdict.first
        self._take(*self._segmenter.process(p0[verdict.new]))  # repeated samples dropped
        return self._emit()

    def add_spans(self, spans: list[FlaggedSpan]) -> None:
        """Flagged spans of the record (stream indices): the beats touching one are invalid,
        its reason named. Beats already emitted are not changed."""
        self._flags = sorted({*self._flags, *spans}, key=lambda f: (f.start, f.stop, f.reason))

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
        if self._flags and self._flags[0].stop <= keep:
            self._flags = [f for f in self._flags if f.stop > keep]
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
        reasons += [
            f'{f.reason} at samples {f.start}-{f.stop} (flagged in the record)'
            for f in self._flags
            if f.start < hi and f.stop > lo
        ]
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


HOLD_S = 2.0
""":class:`StreamAnalysis`: a stream holding this much unanalysed data (s) is analysed even
while another stream brings nothing, so a silent stream cannot stall the others."""

STREAMS = {
    'pressure': ('p0_inlet',),
    'limb': ('scale_displacement', 'wrist_acceleration'),
    'force': ('force',),
}
"""The streams of :class:`StreamAnalysis` and the signals it reads from each (the chunk
message field names: ``p0_inlet`` Pa, ``scale_displacement`` m, ``wrist_acceleration``
m/s^2, ``force`` N)."""


@dataclass(frozen=True)
class StampedBeat:
    """A beat and its stamp: the time of its onset on the pressure stream's clock (ns)."""

    stamp_ns: int
    record: BeatRecord


class StreamAnalysis:
    """The wave analysis of the three chunk streams (pressure, limb BCG, force BCG) as they
    arrive: what the ``wave_analysis`` node runs per chunk and :func:`analyse` on whole
    arrays, so the two give the same beats by construction.

    Parameters
    ----------
    batch_s : float
        Chunks are held per stream and analysed together once every stream has brought this
        much new data (s), or one stream :data:`HOLD_S`; 0: as soon as each has some.
    counts : Counter, optional
        Where to count (default a new one, :attr:`counts`): each stream's continuity under
        ``'<stream>_'`` (:mod:`bcg_nodes.core.continuity`), and ``beats``,
        ``invalid_beats``, ``flagged_spans``, ``ends_of_stream``.
    keep_spans : bool
        Keep the flagged spans in :attr:`spans` (offline); otherwise they are only counted,
        so memory stays flat on an endless stream.
    **options
        For :class:`WaveAnalyzer` (``specs``, ``beat_config``, ``onset_config``,
        ``settle_s``).

    Per chunk (:meth:`add`), by its stream's continuity event: repeated samples are dropped;
    before a gap, rate change, restart or end what is held is analysed (held chunks are
    contiguous); a rate change or restart of the pressure stream finishes the analysis and
    starts a new one at the new rate (beat numbers from 0 again); a restart of a BCG stream
    forgets that stream's samples (:meth:`WaveAnalyzer.restart_signal`); once all three
    streams have ended, the last beats are finished (``ends_of_stream``). The analyzer
    aligns the streams by sample index, so batching changes when beats come, not what they
    are: a beat comes at most ``batch_s`` later, and the per-call cost of the analysis is
    paid once per batch instead of once per chunk.

    Stamps: a beat is stamped at its onset on the time base
    (:class:`~bcg_nodes.core.continuity.TimeBase`) the pressure stream had when the beat's
    samples came; its ``onset_time`` counts from the pressure stream's index 0 at the
    stream's start or restart (after a rate change it is recomputed from the stamp, since
    the analyzer's clock restarted).
    """

    def __init__(
        self,
        batch_s: float = 0.1,
        *,
        counts: Counter[str] | None = None,
        keep_spans: bool = False,
        **options: object,
    ) -> None:
        self.counts: Counter[str] = Counter() if counts is None else counts
        self.spans: list[FlaggedSpan] = []
        """Flagged spans (stream indices), with ``keep_spans``."""
        self._keep_spans = keep_spans
        self._options = options
        self._inputs = {
            name: StreamTracker(counts=self.counts, prefix=f'{name}_') for name in STREAMS
        }
        self._analyzer: WaveAnalyzer | None = None
        self._start_ns: int | None = None  # stamp of pressure index 0 at its start/restart
        self._pending: dict[str, list[tuple[int, dict[str, np.ndarray]]]] = {
            name: [] for name in STREAMS
        }  # held chunks per stream: contiguous (an event analyses them first)
        self._pending_n = dict.fromkeys(STREAMS, 0)
        self._ended: set[str] = set()
        self._batch_s = batch_s
        self._batch_n = self._hold_n = 1  # samples, at the analyzer's rate
        self._flags: list[FlaggedSpan] = []  # the record's spans (add_spans)

    @property
    def batch_s(self) -> float:
        """The batch length (s); may be changed at any time."""
        return self._batch_s

    @batch_s.setter
    def batch_s(self, value: float) -> None:
        self._batch_s = value
        if self._analyzer is not None:
            self._set_batch(self._analyzer.sample_rate)

    def add_spans(self, spans: list[FlaggedSpan]) -> None:
        """Flagged spans of the record (pressure-stream sample indices; e.g. the import's):
        every beat touching one is invalid with its reason (:meth:`WaveAnalyzer.add_spans`).
        Give them before the beats they touch are complete (before the stream, for a bag);
        counted as ``record_spans``."""
        spans = list(spans)
        self.counts['record_spans'] += len(spans)
        self._flags += spans
        if self._analyzer is not None:
            self._analyzer.add_spans(spans)

    def _set_batch(self, fs: float) -> None:
        self._batch_n = max(1, round(self._batch_s * fs))
        self._hold_n = max(self._batch_n, round(HOLD_S * fs))

    def add(
        self,
        stream: str,
        first_sample_index: int,
        sample_rate: float,
        stamp_ns: int | None,
        arrays: Mapping[str, np.ndarray],
    ) -> list[StampedBeat]:
        """One chunk of ``stream`` (a :data:`STREAMS` name): its first sample's index, the
        rate (Hz), the first sample's stamp (ns) and its sample arrays by signal name
        (shape (n,); n = 0 is the end-of-stream marker). Returns the beats now complete."""
        n = len(next(iter(arrays.values())))
        verdict = self._inputs[stream].accept(first_sample_index, n, sample_rate, stamp_ns)
        event = verdict.event
        if event is Event.REPEAT:
            return []
        base = verdict.before if stream == 'pressure' else self._inputs['pressure'].time_base
        out = [] if event in (Event.START, Event.CONTINUE, Event.OVERLAP) else self._drain(base)
        if event is Event.END:
            self._ended.add(stream)
            if self._ended == set(STREAMS):
                out += self.finish()
                self._ended.clear()
                self.counts['ends_of_stream'] += 1
            return out
        self._ended.discard(stream)
        renewed = stream == 'pressure' and event in (Event.RATE_CHANGE, Event.RESTART)
        if self._analyzer is None or renewed:
            if self._analyzer is not None:
                out += self._stamp(self._analyzer.flush(), base)
            self._analyzer = WaveAnalyzer(sample_rate, **self._options)  # type: ignore[arg-type]
            self._analyzer.add_spans(self._flags)
            self._set_batch(sample_rate)
        if stream == 'pressure' and event in (Event.START, Event.RESTART):
            tb = self._inputs['pressure'].time_base
            self._start_ns = None if tb is None else tb.origin_ns
        if event is Event.RESTART and stream != 'pressure':
            self._analyzer.restart_signal(stream)  # its old samples belong to the old stream
        self._pending[stream].append(
            (verdict.first, {k: arrays[k][verdict.new] for k in STREAMS[stream]})
        )
        self._pending_n[stream] += verdict.take
        held = self._pending_n.values()
        if min(held) >= self._batch_n or max(held) >= self._hold_n:
            out += self._drain(self._inputs['pressure'].time_base)
        return out

    def finish(self) -> list[StampedBeat]:
        """Analyse what is held and finish every beat the signals cover (the streams end)."""
        base = self._inputs['pressure'].time_base
        out = self._drain(base)
        if self._analyzer is not None:
            out += self._stamp(self._analyzer.flush(), base)
        return out

    def _drain(self, base: TimeBase | None) -> list[StampedBeat]:
        """Feed the held chunks to the analyzer, one call per stream; the beats done."""
        a = self._analyzer
        records: list[BeatRecord] = []
        for stream, held in self._pending.items():
            if not held:
                continue
            first = held[0][0]
            joined = {
                k: held[0][1][k] if len(held) == 1 else np.concatenate([h[1][k] for h in held])
                for k in STREAMS[stream]
            }
            if stream == 'pressure':
                records += a.add_pressure(first, joined['p0_inlet'])
            elif stream == 'limb':
                records += a.add_limb(
                    first, joined['scale_displacement'], joined['wrist_acceleration']
                )
            else:
                records += a.add_force(first, joined['force'])
            held.clear()
            self._pending_n[stream] = 0
        return self._stamp(records, base)

    def _stamp(self, records: list[BeatRecord], base: TimeBase | None) -> list[StampedBeat]:
        """Count the analyzer's spans and the beats; stamp the beats on ``base``."""
        a = self._analyzer
        if a is not None and a.spans:
            self.counts['flagged_spans'] += len(a.spans)
            if self._keep_spans:
                self.spans += a.spans
            a.spans.clear()
        origin = 0 if base is None else base.origin_ns
        start = origin if self._start_ns is None else self._start_ns
        out = []
        for record in records:
            self.counts['beats'] += 1
            self.counts['invalid_beats'] += not record.valid
            stamp = max(0, origin + round(record.onset_time * 1e9))
            if origin != start:  # after a rate change the analyzer's clock restarted
                record = replace(record, onset_time=(stamp - start) / 1e9)
            out.append(StampedBeat(stamp, record))
        return out


def analyse(
    sample_rate: float,
    p0: np.ndarray,
    scale_displacement: np.ndarray,
    wrist_acceleration: np.ndarray,
    force: np.ndarray,
    **options: object,
) -> tuple[list[BeatRecord], list[FlaggedSpan]]:
    """Whole-signal analysis (arrays of equal length, sample 0 = index 0) in one call: the
    streams through :class:`StreamAnalysis` (stamped from 0), as the node runs them."""
    analysis = StreamAnalysis(keep_spans=True, **options)
    beats = analysis.add(
        'limb',
        0,
        sample_rate,
        0,
        {'scale_displacement': scale_displacement, 'wrist_acceleration': wrist_acceleration},
    )
    beats += analysis.add('force', 0, sample_rate, 0, {'force': force})
    beats += analysis.add('pressure', 0, sample_rate, 0, {'p0_inlet': p0})
    beats += analysis.finish()
    return [b.record for b in beats], analysis.spans
