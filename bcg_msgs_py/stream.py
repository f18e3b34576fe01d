"""Sampled signals ⇄ chunk streams in bags: cut arrays into chunk messages, and join them back.

A *stream* is the sequence of chunk messages of one type on one topic. Each chunk says where
its first sample sits (``first_sample_index``) and at what rate it was sampled, so a reader
can put samples back in place whatever the arrival order, and see what is missing.
:func:`join_chunks` sorts the chunks by index and follows them with the continuity rules of
:mod:`bcg_nodes.core.continuity`:

* a jump forward in the index is a **gap**: the stream is split into contiguous
  :class:`Segment` s there (never filled, never interpolated);
* a chunk whose samples were all seen already is a **duplicate** (a repeat) and is dropped
  (counted);
* a chunk that starts inside samples already seen but runs past them is **overlapping**: the
  new samples are kept, the repeated ones dropped (counted);
* a **change of sample rate** starts a new segment;
* a **restart** of the source cannot be seen once the chunks are in index order (the new
  run's indices meet the old run's and count as duplicates): split such a stream by time
  first.

The index counts samples since the stream began, across rate changes too.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bcg_msgs_py.bag import BagError, BagWriter, bag_info, read_messages
from bcg_msgs_py.convert import chunk_arrays, chunk_signal_names, make_chunk, stamp_to_ns
from bcg_nodes.core.continuity import Event, StreamTracker
from bcg_nodes.core.errors import ParameterError

__all__ = ['Segment', 'StreamReport', 'join_chunks', 'read_stream', 'write_stream']


@dataclass(frozen=True)
class Segment:
    """A contiguous run of samples of one stream.

    Attributes
    ----------
    sample_rate : float
        Hz.
    first_sample_index : int
        Stream index of ``signals[name][0]``.
    start_ns : int
        Stamp of the first sample, integer nanoseconds.
    signals : mapping of str to ndarray, shape (n,)
        The sample arrays, by field name (e.g. ``p0_inlet``), float64.
    frame_id : str
    """

    sample_rate: float
    first_sample_index: int
    start_ns: int
    signals: Mapping[str, np.ndarray]
    frame_id: str = ''

    @property
    def n_samples(self) -> int:
        return next(iter(self.signals.values())).size

    @property
    def end_sample_index(self) -> int:
        """One past the last sample's index."""
        return self.first_sample_index + self.n_samples


@dataclass(frozen=True)
class StreamReport:
    """A stream read back from a bag, with what was wrong with it.

    Attributes
    ----------
    topic, msgtype : str
    segments : list of Segment
        In index order; more than one when the stream has gaps or rate changes.
    gaps : list of (int, int)
        ``(first missing index, number of missing samples)`` per gap.
    duplicate_chunks, overlapping_samples : int
        Chunks dropped because every sample was seen already; repeated samples dropped from
        partly new chunks.
    rate_changes : list of (int, float, float)
        ``(index, old rate, new rate)`` where the sample rate changed.
    """

    topic: str
    msgtype: str
    segments: list[Segment]
    gaps: list[tuple[int, int]] = field(default_factory=list)
    duplicate_chunks: int = 0
    overlapping_samples: int = 0
    rate_changes: list[tuple[int, float, float]] = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        return sum(s.n_samples for s in self.segments)


def write_stream(
    writer: BagWriter,
    topic: str,
    msgtype: str,
    *,
    sample_rate: float,
    signals: Mapping[str, np.ndarray],
    chunk_size: int,
    start_ns: int = 0,
    first_sample_index: int = 0,
    frame_id: str = '',
) -> int:
    """Cut equal-length arrays into chunk messages of ``chunk_size`` samples and write them.

    Each chunk is stamped (and logged) at the time of its first sample,
    ``start_ns + (index - first_sample_index) / sample_rate``. Returns the number of messages
    written. ``signals`` holds one 1-D array per sample field of ``msgtype``.
    """
    if chunk_size < 1:
        raise ParameterError(f'chunk_size must be >= 1 sample, got {chunk_size}')
    names = chunk_signal_names(msgtype)
    arrays = {n: np.asarray(signals[n], dtype=np.float64) for n in names if n in signals}
    n = len(next(iter(arrays.values()))) if arrays else 0
    count = 0
    for offset in range(0, n, chunk_size):
        stamp = start_ns + round(offset / sample_rate * 1e9)
        msg = make_chunk(
            msgtype,
            stamp_ns=stamp,
            sample_rate=sample_rate,
            first_sample_index=first_sample_index + offset,
            frame_id=frame_id,
            **{k: v[offset : offset + chunk_size] for k, v in arrays.items()},
        )
        writer.write(topic, msg, stamp)
        count += 1
    return count


def read_stream(path: str | Path, msgtype: str, topic: str | None = None) -> StreamReport:
    """Read the chunk stream of one type (and topic) from a bag and join it into segments.

    ``topic`` may be omitted when the bag holds exactly one topic of ``msgtype``.

    Raises
    ------
    BagError
        The bag is unreadable, has no such stream, holds several and no topic was chosen,
        or the stream is empty.
    """
    if topic is None:
        topics = [t.topic for t in bag_info(path).topics if t.msgtype == msgtype]
        if len(topics) > 1:
            raise BagError(
                f'{path} holds several {msgtype} topics ({", ".join(topics)}); '
                'choose one with --topic'
            )
        messages: Iterable[Any] = read_messages(path, msgtypes=[msgtype])
    else:
        messages = read_messages(path, topics=[topic])
    chunks = []
    for item in messages:
        if item.msgtype != msgtype:
            raise BagError(f'{path}: topic {item.topic} holds {item.msgtype}, not {msgtype}')
        topic = item.topic
        chunks.append(item.msg)
    if not chunks:
        raise BagError(f'{path}: the {msgtype} stream on {topic} is empty')
    return join_chunks(chunks, topic=topic or '', msgtype=msgtype)


def join_chunks(chunks: Iterable[Any], *, topic: str = '', msgtype: str = '') -> StreamReport:
    """Join chunk messages (either flavour, any order) into contiguous segments.

    See the module docstring for how gaps, duplicates, overlaps and rate changes are treated.
    """
    segments: list[Segment] = []
    gaps: list[tuple[int, int]] = []
    rate_changes: list[tuple[int, float, float]] = []
    overlapping = 0
    stream = StreamTracker(detect_restarts=False)
    seg: _OpenSegment | None = None
    for msg in sorted(chunks, key=lambda m: int(m.first_sample_index)):
        rate, stamp = float(msg.sample_rate), stamp_to_ns(msg.header.stamp)
        arrays = chunk_arrays(msg)
        verdict = stream.accept(
            int(msg.first_sample_index), len(next(iter(arrays.values()))), rate, stamp
        )
        event = verdict.event
        if event in (Event.END, Event.REPEAT):
            continue
        if event is Event.OVERLAP:
            overlapping += verdict.skip
        if seg is not None and event in (Event.CONTINUE, Event.OVERLAP):
            seg.append(verdict.part(arrays))
            continue
        if event is Event.GAP:
            gaps.append((verdict.first - verdict.missing, verdict.missing))
        elif event is Event.RATE_CHANGE and seg is not None:
            rate_changes.append((verdict.first, seg.rate, rate))
        if seg is not None:
            segments.append(seg.close())
        seg = _OpenSegment(rate, verdict.first, stamp, msg.header.frame_id)
        seg.append(verdict.part(arrays))
    if seg is not None:
        segments.append(seg.close())
    return StreamReport(
        topic, msgtype, segments, gaps, stream.count('repeats'), overlapping, rate_changes
    )


class _OpenSegment:
    """A segment being assembled from chunks."""

    def __init__(self, rate: float, first: int, start_ns: int, frame_id: str) -> None:
        self.rate, self.first, self.start_ns, self.frame_id = rate, first, start_ns, frame_id
        self.end = first
        self.parts: list[dict[str, np.ndarray]] = []

    def append(self, arrays: dict[str, np.ndarray]) -> None:
        self.parts.append(arrays)
        self.end += len(next(iter(arrays.values())))

    def close(self) -> Segment:
        joined = {k: np.concatenate([p[k] for p in self.parts]) for k in self.parts[0]}
        return Segment(self.rate, self.first, self.start_ns, joined, self.frame_id)
