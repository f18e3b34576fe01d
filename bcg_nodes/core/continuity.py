"""Sample-index continuity of a chunk stream: one set of rules for every consumer.

A *chunk stream* is the sequence of chunks of one sampled signal (or of several aligned
ones). Each chunk carries ``n`` samples taken at ``rate`` Hz, the stream index of its first
sample (``first``: samples since the stream began, across rate changes too) and the header
stamp of that sample (``stamp_ns``, integer nanoseconds). A :class:`StreamTracker` follows one
stream in arrival order. It keeps

* the **position**: one past the furthest sample taken (the next index expected);
* the **time base** (:class:`TimeBase`): the stamp of index 0 and the rate, anchored at the
  stream's first chunk (and again at a restart or a rate change), so that any sample index
  has a stamp;
* the newest stamp seen, and, if asked for (``max_holes``), the most recent gaps not yet
  filled (*holes*).

and judges each chunk with one :class:`Event` (a :class:`Verdict` also says which of the
chunk's samples are new). The rules, tried in this order:

``END``
    A chunk without samples is the end-of-stream marker. Nothing else changes: a stream
    may go on after it.
``START``
    The stream's first chunk: position and time base are set from it.
``RESTART``
    The chunk starts at index 0 while the position is past it, and its stamp is later than
    every stamp seen so far: the source began again (its count started over while its clock
    went on, e.g. a player restarted from the start). Tracking starts over from this chunk
    (position, time base, newest stamp, holes); the counts keep their totals. A chunk at
    index 0 whose stamp is not later is a copy of the first chunk (a repeat), and a chunk
    back behind the position at any other index is late or repeated, whatever its stamp
    (a source stamping chunks when it sends them gives a late chunk a later stamp). Needs
    stamps. After the stream's end-of-stream marker, a chunk behind the position at any
    index and with any stamp is a RESTART too: a new stream (a second bag played into
    running nodes, whose stamps may be earlier than the first's), not a repeat of the old
    one. ``detect_restarts=False`` turns both off (index-sorted input, as in
    :func:`bcg_msgs_py.join_chunks`, where a restarted stream cannot be told apart).
``RATE_CHANGE``
    The chunk's sample rate differs from the stream's: the time base is re-anchored at the
    chunk (its stamp, its first index, the new rate) and its samples are taken whole; the
    position moves to its end. Continuity is not judged across a rate change.
``GAP``
    The chunk starts after the position: the samples in between are *missing* (never filled
    in here); the chunk is taken and the position moves to its end. With ``max_holes`` the
    missing range is remembered as a hole.
``LATE``
    The chunk starts before the position and some of its samples fall in a remembered hole:
    those fill it (they are no longer missing); its other samples before the position are
    repeated. Only with ``max_holes`` > 0: without holes a late chunk is a repeat (its
    samples stay missing).
``OVERLAP``
    The chunk starts before the position and ends after it: the samples up to the position
    are repeated (dropped), the rest taken.
``REPEAT``
    Every sample of the chunk lies before the position (none in a hole): it is dropped.
``CONTINUE``
    The chunk starts at the position.

Counts, since tracking began (restarts included), under ``prefix + name`` in ``counts``; a
name is added only once it is counted (so a stream without gaps has no ``gaps`` key):

* ``chunks``: chunks with samples;
* ``samples``: samples taken (the new ones, and those that filled a hole);
* ``end_markers``, ``gaps``, ``late_chunks``, ``overlaps``, ``repeats``, ``restarts``,
  ``rate_changes``: chunks judged END, GAP, LATE, OVERLAP, REPEAT, RESTART, RATE_CHANGE;
* ``missing_samples``: samples jumped over by gaps and not filled since;
* ``repeated_samples``: samples dropped because they lie before the position and fill no
  hole (the whole of a repeat, the head of an overlap, the rest of a late chunk).

What each consumer does with the events:

* the **nodes** (:mod:`bcg_nodes.core.stages` for aorta and body,
  :class:`bcg_nodes.core.analysis.StreamAnalysis` for the wave analysis) track in arrival
  order without holes: they cannot go back, so a late chunk is a repeat and its samples
  stay a gap downstream. They process the new samples of START, CONTINUE and OVERLAP; at a
  GAP they finish what they hold and start again after it (the body filter at rest, the
  beat detector anew); at a RESTART they start a new stream; at a RATE_CHANGE they go on
  at the new rate (the body filter re-discretised carrying its state, a new analysis);
  REPEATs are dropped; END makes them finish and forward the marker. Their counts are the
  node's diagnostics (prefix: the stream, e.g. ``force_gaps``).
* the **monitor** (:class:`bcg_nodes.monitoring.TopicStats`) only counts, with holes: a
  late chunk is *reordered* and its samples no longer missing; its ``duplicates`` are the
  chunks carrying samples already received whole or in part (repeats + overlaps).
* **bags offline** (:func:`bcg_msgs_py.join_chunks`) sort the chunks by index first, so
  nothing arrives late; they drop repeats (``duplicate_chunks``) and the repeated heads of
  overlaps (``overlapping_samples``) and split the stream into segments at gaps and rate
  changes. Restarts are not detected.
* the **wave analyzer's buffers** (:class:`bcg_nodes.core.analysis.WaveAnalyzer`) track
  indices only (no stamps, no rates): a gap is remembered to flag the beats over it, the
  repeated samples are dropped.

What the core hands on is a :class:`SampleChunk`; :func:`rechunk` re-cuts a stream of them
(``bp_playback``'s ``chunk_size``) joining only chunks that CONTINUE one another.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from bcg_nodes.core.errors import ParameterError

__all__ = ['COUNTS', 'Event', 'SampleChunk', 'StreamTracker', 'TimeBase', 'Verdict', 'rechunk']

COUNTS = (
    'chunks',
    'samples',
    'end_markers',
    'gaps',
    'missing_samples',
    'late_chunks',
    'overlaps',
    'repeats',
    'repeated_samples',
    'restarts',
    'rate_changes',
)
"""The names a :class:`StreamTracker` counts under (module docstring)."""


class Event(Enum):
    """What a chunk is to its stream (rules in the module docstring)."""

    START = 'start'
    CONTINUE = 'continue'
    GAP = 'gap'
    LATE = 'late'
    OVERLAP = 'overlap'
    REPEAT = 'repeat'
    RESTART = 'restart'
    RATE_CHANGE = 'rate_change'
    END = 'end'


@dataclass(frozen=True)
class TimeBase:
    """The stamps of a stream's samples: index ``i`` is stamped ``origin_ns + i / rate``.

    Attributes
    ----------
    origin_ns : int
        Stamp of stream index 0 (ns; extrapolated when the stream was joined later).
    rate : float
        Sample rate (Hz).
    """

    origin_ns: int
    rate: float

    @classmethod
    def anchored(cls, stamp_ns: int, index: int, rate: float) -> TimeBase:
        """The time base in which sample ``index`` is stamped ``stamp_ns`` (ns) at ``rate`` Hz."""
        return cls(stamp_ns - round(index / rate * 1e9), rate)

    def stamp_ns(self, index: int) -> int:
        """The stamp (ns) of stream sample ``index``."""
        return self.origin_ns + round(index / self.rate * 1e9)


_EVENT_COUNTS = {
    Event.END: 'end_markers',
    Event.GAP: 'gaps',
    Event.LATE: 'late_chunks',
    Event.OVERLAP: 'overlaps',
    Event.REPEAT: 'repeats',
    Event.RESTART: 'restarts',
    Event.RATE_CHANGE: 'rate_changes',
}


@dataclass(frozen=True)
class Verdict:
    """A tracker's judgement of one chunk.

    Attributes
    ----------
    event : Event
    first : int
        Stream index of the first sample taken (of the chunk's first sample when none is).
    skip, take : int
        The chunk's samples ``[skip, skip + take)`` are new: they are the ones to process.
    missing : int
        GAP: samples jumped over before ``first``; else 0.
    filled : int
        LATE: samples that filled a hole (counted, not handed out: the position has moved on).
    before : TimeBase or None
        The stream's time base before this chunk (it differs from the tracker's after a
        RESTART or a RATE_CHANGE: samples held from before are stamped with it).
    """

    event: Event
    first: int
    skip: int = 0
    take: int = 0
    missing: int = 0
    filled: int = 0
    before: TimeBase | None = None

    @property
    def new(self) -> slice:
        """The chunk's new samples, ``[skip, skip + take)``, as a slice of its arrays."""
        return slice(self.skip, self.skip + self.take)

    def part(self, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The new samples of a chunk's arrays (each of shape (n,)), by name: views."""
        new = self.new
        return {k: v[new] for k, v in arrays.items()}


class StreamTracker:
    """Follows one chunk stream's sample indices (rules in the module docstring).

    Parameters
    ----------
    max_holes : int
        Remember this many of the most recent unfilled gaps, so that a late chunk filling
        one is LATE (its samples no longer missing) rather than a REPEAT; 0: none (the
        consumer cannot go back).
    detect_restarts : bool
        Whether a chunk may be a RESTART (it needs stamps as well).
    counts : Counter, optional
        Where to count (default: a new one, :attr:`counts`).
    prefix : str
        Prepended to the count names (e.g. ``'force_'``).
    """

    def __init__(
        self,
        *,
        max_holes: int = 0,
        detect_restarts: bool = True,
        counts: Counter[str] | None = None,
        prefix: str = '',
    ) -> None:
        if max_holes < 0:
            raise ParameterError(f'max_holes must be >= 0, got {max_holes}')
        self.counts: Counter[str] = Counter() if counts is None else counts
        self.prefix = prefix
        self.detect_restarts = detect_restarts
        self.position: int | None = None
        """One past the furthest sample taken; None before the first chunk."""
        self.rate: float | None = None
        """The stream's sample rate (Hz); None until a chunk gives one."""
        self.time_base: TimeBase | None = None
        """None until a chunk with a stamp and a rate has been taken."""
        self._newest_ns: int | None = None
        self._holes: deque[tuple[int, int]] = deque(maxlen=max_holes)
        self._ended = False  # the end-of-stream marker came, and no samples since

    def count(self, name: str) -> int:
        """A count by name (:data:`COUNTS`), without the prefix."""
        return self.counts[self.prefix + name]

    def _add(self, name: str, k: int = 1) -> None:
        if k:
            self.counts[self.prefix + name] += k

    def accept(
        self, first: int, n: int, rate: float | None = None, stamp_ns: int | None = None
    ) -> Verdict:
        """Judge a chunk of ``n`` samples whose first sample is stream index ``first``.

        ``rate`` (Hz) None keeps the stream's rate; ``stamp_ns`` (the first sample's stamp,
        ns) None: no time base, no restart detection.
        """
        verdict = self._judge(first, n, rate, stamp_ns)
        event = verdict.event
        if event in _EVENT_COUNTS:
            self._add(_EVENT_COUNTS[event])
        if event is not Event.END:
            self._add('chunks')
            self._add('samples', verdict.take + verdict.filled)
            self._add('missing_samples', verdict.missing - verdict.filled)
            self._add('repeated_samples', verdict.skip - verdict.filled)
        return verdict

    def _judge(self, first: int, n: int, rate: float | None, stamp_ns: int | None) -> Verdict:
        before, position = self.time_base, self.position
        if n == 0:
            self._ended = position is not None
            return Verdict(Event.END, first, before=before)
        restart = position is not None and self._restarts(first, stamp_ns)
        self._ended = False
        if position is None or restart:
            self._holes.clear()
            self._newest_ns = None
            event = Event.START if position is None else Event.RESTART
            return self._anchor(event, first, n, rate, stamp_ns, before)
        if rate is not None and self.rate is not None and rate != self.rate:
            return self._anchor(Event.RATE_CHANGE, first, n, rate, stamp_ns, before)
        if self.time_base is None:
            self._set_time_base(first, rate, stamp_ns)  # a rate or stamp not known before
        self._see(stamp_ns)
        end = first + n
        self.position = max(position, end)
        if first == position:
            return Verdict(Event.CONTINUE, first, take=n, before=before)
        if first > position:
            if self._holes.maxlen:
                self._holes.append((position, first))
            return Verdict(Event.GAP, first, take=n, missing=first - position, before=before)
        behind = min(end, position)  # [first, behind) lies before the position
        filled = self._fill(first, behind)
        new = end - behind
        event = Event.LATE if filled else Event.OVERLAP if new else Event.REPEAT
        return Verdict(event, behind if new else first, n - new, new, filled=filled, before=before)

    def _restarts(self, first: int, stamp_ns: int | None) -> bool:
        if not self.detect_restarts:
            return False
        if self._ended and self.position is not None and first < self.position:
            return True  # behind an ended stream: a new one
        return (
            first == 0
            and stamp_ns is not None
            and self._newest_ns is not None
            and stamp_ns > self._newest_ns
        )

    def _see(self, stamp_ns: int | None) -> None:
        if stamp_ns is not None and (self._newest_ns is None or stamp_ns > self._newest_ns):
            self._newest_ns = stamp_ns

    def _anchor(
        self,
        event: Event,
        first: int,
        n: int,
        rate: float | None,
        stamp_ns: int | None,
        before: TimeBase | None,
    ) -> Verdict:
        """Take a chunk whole and (re)anchor the stream at it (START, RESTART, RATE_CHANGE)."""
        self.time_base = None
        self._set_time_base(first, rate, stamp_ns)
        self._see(stamp_ns)
        self.position = first + n
        return Verdict(event, first, take=n, before=before)

    def _set_time_base(self, first: int, rate: float | None, stamp_ns: int | None) -> None:
        """Take the rate (if given) and anchor the time base at this chunk (if stamped)."""
        if rate is not None:
            self.rate = rate
        if stamp_ns is not None and self.rate is not None:
            self.time_base = TimeBase.anchored(stamp_ns, first, self.rate)

    def _fill(self, start: int, end: int) -> int:
        """Remove [start, end) from the holes; return how many samples it filled."""
        if not self._holes:
            return 0
        filled = 0
        kept: list[tuple[int, int]] = []
        for lo, hi in self._holes:
            a, b = max(lo, start), min(hi, end)
            if a >= b:
                kept.append((lo, hi))
                continue
            filled += b - a
            kept += [h for h in ((lo, a), (b, hi)) if h[0] < h[1]]
        self._holes = deque(kept[-self._holes.maxlen :], maxlen=self._holes.maxlen)
        return filled


@dataclass(frozen=True)
class SampleChunk:
    """A chunk of a stream as the core hands it on (to be published, played, re-cut).

    Attributes
    ----------
    first : int
        Stream index of the first sample.
    stamp_ns : int
        Stamp of the first sample (ns).
    rate : float
        Sample rate (Hz).
    arrays : mapping of str to ndarray
        The samples by signal name, each of shape (n,); n = 0: the end-of-stream marker.
    frame : str
        The header's frame id.
    """

    first: int
    stamp_ns: int
    rate: float
    arrays: Mapping[str, np.ndarray]
    frame: str = ''

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(next(iter(self.arrays.values())))


def rechunk(chunks: Iterable[SampleChunk], size: int) -> Iterator[SampleChunk]:
    """Re-cut a chunk stream into chunks of ``size`` samples (0: unchanged).

    Only chunks that continue one another (the next starts where the last ends, at the same
    rate) are joined, so gaps, repeats and rate changes stay as they were: the run before
    one is handed on as it is (shorter). Each new chunk is stamped at its first sample.
    """
    if size <= 0:
        yield from chunks
        return
    pending: SampleChunk | None = None
    for c in chunks:
        if pending is not None and (c.first != pending.first + pending.n or c.rate != pending.rate):
            if pending.n:  # (an empty one would be an end-of-stream marker)
                yield pending
            pending = None
        if pending is None:
            pending = c
        else:
            joined = {k: np.concatenate([v, c.arrays[k]]) for k, v in pending.arrays.items()}
            pending = replace(pending, arrays=joined)
        while pending.n >= size:
            yield replace(pending, arrays={k: v[:size] for k, v in pending.arrays.items()})
            pending = replace(
                pending,
                first=pending.first + size,
                stamp_ns=pending.stamp_ns + round(size / pending.rate * 1e9),
                arrays={k: v[size:] for k, v in pending.arrays.items()},
            )
    if pending is not None and pending.n:
        yield pending
