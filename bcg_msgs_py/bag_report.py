"""What ``bcg info`` reports of a bag: ``ros2 bag info``'s fields, its chunk streams, its spans.

:func:`bag_report` adds to :func:`~bcg_msgs_py.bag.bag_info` (files and sizes, storage id,
time span, message counts, per topic type and serialization format, complete or not):

* per chunk topic (a topic of one of :data:`~bcg_msgs_py.typestore.CHUNK_TYPES`), a
  :class:`StreamSummary`: sample rate (Hz), number of samples, the samples' time span from
  the stamps (s) and the stream's continuity (gaps, missing and repeated samples, by the
  rules of :mod:`bcg_nodes.core.continuity`). Read from each chunk's header and lengths
  (:func:`~bcg_msgs_py.convert.chunk_from_cdr` views, no copy), one chunk at a time.
* the flagged spans the bag holds (:mod:`bcg_msgs_py.spans`): those the import stored in
  its ``custom_data``, else the last message of a ``/bp/flagged_spans`` topic (a recording
  of a replay); their number and the seconds they cover (their union, at the rate of the
  bag's first pressure stream, whose sample indices they count, or of its first measured
  stream when it has none: a measured import's grid).

:meth:`BagReport.to_dict` is the JSON form: SI units (s, Hz, bytes), times as integer ns,
seconds and ISO 8601 date-times (UTC).
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bcg_msgs_py.bag import BagInfo, bag_info, read_messages, read_raw
from bcg_msgs_py.convert import chunk_from_cdr
from bcg_msgs_py.spans import FLAGGED_SPANS_KEY, spans_from_json
from bcg_msgs_py.typestore import CHUNK_TYPES, PRESSURE_CHUNK, SIGNAL_CHUNK
from bcg_nodes.core.continuity import StreamTracker
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['BagReport', 'SpansSummary', 'StreamSummary', 'bag_report', 'iso_time']

_NS = 1_000_000_000
_STRING = 'std_msgs/msg/String'
_SPANS_TOPIC = '/bp/flagged_spans'


def iso_time(ns: int) -> str:
    """Integer nanoseconds since the epoch as an ISO 8601 date-time in UTC (µs precision)."""
    moment = datetime.datetime.fromtimestamp(ns // 1000 / 1e6, tz=datetime.UTC)
    return moment.isoformat(timespec='microseconds')


@dataclass(frozen=True)
class StreamSummary:
    """The samples a chunk topic holds.

    Attributes
    ----------
    topic, msgtype : str
    sample_rates_hz : tuple of float
        The distinct sample rates of its chunks, in order of appearance (one, unless the
        rate changed).
    chunks, samples : int
        Chunks with samples (end-of-stream markers not counted) and their samples.
    start_ns, end_ns : int
        Stamp of the first sample, and one sample period past the stamp of the last
        (integer ns; 0 when there are no samples).
    gaps, missing_samples, repeated_samples : int
        Continuity, in log-time order (:class:`~bcg_nodes.core.continuity.StreamTracker`).
    """

    topic: str
    msgtype: str
    sample_rates_hz: tuple[float, ...]
    chunks: int
    samples: int
    start_ns: int
    end_ns: int
    gaps: int
    missing_samples: int
    repeated_samples: int

    @property
    def span_s(self) -> float:
        """Seconds the samples cover (``samples / rate`` for a stream without gaps)."""
        return (self.end_ns - self.start_ns) / _NS

    def to_dict(self) -> dict[str, Any]:
        """JSON form (s, Hz)."""
        return {
            'sample_rate_hz': self.sample_rates_hz[0] if self.sample_rates_hz else None,
            'sample_rates_hz': list(self.sample_rates_hz),
            'chunks': self.chunks,
            'samples': self.samples,
            'samples_start_s': self.start_ns / _NS,
            'samples_end_s': self.end_ns / _NS,
            'samples_span_s': self.span_s,
            'gaps': self.gaps,
            'missing_samples': self.missing_samples,
            'repeated_samples': self.repeated_samples,
        }


@dataclass(frozen=True)
class SpansSummary:
    """The flagged spans of a bag: how many, what they cover, where they were found."""

    spans: tuple[FlaggedSpan, ...]
    sample_rate_hz: float | None
    """Rate of the pressure stream whose sample indices the spans count (None: no stream)."""
    source: str
    """``'custom_data'``, the topic they were read from, or ``''`` (none held)."""

    @property
    def seconds(self) -> float | None:
        """Seconds covered by the union of the spans (None without a pressure rate)."""
        if self.sample_rate_hz is None:
            return None if self.spans else 0.0
        covered, end = 0, None
        for start, stop in sorted((s.start, s.stop) for s in self.spans):
            if end is None or start > end:
                covered += stop - start
                end = stop
            elif stop > end:
                covered += stop - end
                end = stop
        return covered / self.sample_rate_hz

    def to_dict(self) -> dict[str, Any]:
        """JSON form: count, seconds, source and each span (sample indices and s)."""
        rate = self.sample_rate_hz
        return {
            'count': len(self.spans),
            'total_s': self.seconds,
            'source': self.source,
            'spans': [
                {
                    'start': s.start,
                    'stop': s.stop,
                    'start_s': None if rate is None else s.start / rate,
                    'stop_s': None if rate is None else s.stop / rate,
                    'reason': s.reason,
                    'channel': s.channel,
                }
                for s in self.spans
            ],
        }


@dataclass(frozen=True)
class BagReport:
    """:class:`~bcg_msgs_py.bag.BagInfo`, the chunk streams (by topic) and the spans."""

    info: BagInfo
    streams: dict[str, StreamSummary]
    spans: SpansSummary

    def to_dict(self) -> dict[str, Any]:
        """One JSON object: what ``ros2 bag info`` shows, and the streams and spans."""
        info = self.info
        empty = info.message_count == 0
        return {
            'path': str(info.path),
            'storage_id': info.storage_id,
            'files': [{'path': str(f), 'size_bytes': n} for f, n in info.files],
            'size_bytes': info.size_bytes,
            'complete': not info.incomplete,
            'incomplete_reason': info.incomplete,
            'message_count': info.message_count,
            'duration_s': info.duration_s,
            'start_ns': info.start_ns,
            'end_ns': info.end_ns,
            'start_s': info.start_ns / _NS,
            'end_s': info.end_ns / _NS,
            'start_iso': None if empty else iso_time(info.start_ns),
            'end_iso': None if empty else iso_time(info.end_ns),
            'topics': [
                {
                    'topic': t.topic,
                    'type': t.msgtype,
                    'count': t.count,
                    'serialization_format': t.serialization_format,
                    **(
                        {'stream': self.streams[t.topic].to_dict()}
                        if t.topic in self.streams
                        else {}
                    ),
                }
                for t in info.topics
            ],
            'flagged_spans': self.spans.to_dict(),
        }


def bag_report(path: str | Path) -> BagReport:
    """Read what ``bcg info`` shows of the bag at ``path`` (a directory or a bare ``.mcap``).

    Raises
    ------
    BagError
        The path is not a readable bag (see :func:`~bcg_msgs_py.bag.bag_info`).
    """
    info = bag_info(path)
    streams = {
        t.topic: _stream(path, t.topic, t.msgtype)
        for t in info.topics
        if t.msgtype in CHUNK_TYPES and t.count
    }
    pressure = next((s for s in streams.values() if s.msgtype == PRESSURE_CHUNK), None)
    pressure = pressure or next((s for s in streams.values() if s.msgtype == SIGNAL_CHUNK), None)
    rate = pressure.sample_rates_hz[0] if pressure and pressure.sample_rates_hz else None
    return BagReport(info, streams, _spans(path, info, rate))


def _stream(path: str | Path, topic: str, msgtype: str) -> StreamSummary:
    tracker = StreamTracker()
    rates: list[float] = []
    chunks = samples = 0
    start = end = None
    for _log_time, data in read_raw(path, topic):
        chunk = chunk_from_cdr(msgtype, data)
        n = len(chunk)
        tracker.accept(chunk.first_sample_index, n, chunk.sample_rate, chunk.stamp_ns)
        if not n:
            continue
        chunks += 1
        samples += n
        if chunk.sample_rate not in rates:
            rates.append(chunk.sample_rate)
        last = chunk.stamp_ns + round(n * _NS / chunk.sample_rate)
        start = chunk.stamp_ns if start is None else min(start, chunk.stamp_ns)
        end = last if end is None else max(end, last)
    return StreamSummary(
        topic,
        msgtype,
        tuple(rates),
        chunks,
        samples,
        start or 0,
        end or 0,
        tracker.count('gaps'),
        tracker.count('missing_samples'),
        tracker.count('repeated_samples'),
    )


def _spans(path: str | Path, info: BagInfo, rate: float | None) -> SpansSummary:
    text = info.custom_data.get(FLAGGED_SPANS_KEY)
    if text:
        where = f'{info.path}: custom_data {FLAGGED_SPANS_KEY}'
        return SpansSummary(tuple(spans_from_json(text, where)), rate, 'custom_data')
    topics = [
        t.topic
        for t in info.topics
        if t.msgtype == _STRING and t.topic.endswith(_SPANS_TOPIC) and t.count
    ]
    last = None
    for item in read_messages(path, topics) if topics else ():
        last = item
    if last is None:
        return SpansSummary((), rate, '')
    spans = spans_from_json(last.msg.data, f'{info.path}: {last.topic}')
    return SpansSummary(tuple(spans), rate, last.topic)
