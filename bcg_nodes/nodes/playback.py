"""bp_playback: publish a recorded BP bag's pressure chunks, keeping their timing.

Reads ``bag`` (a rosbag2 directory or an ``.mcap`` file) lazily, message by message, so
memory stays flat whatever the bag's length, and publishes its PressureChunk stream on
``output_topic`` (``/bp/aortic``; the bag topic is chosen with ``topic``).

* ``rate``: 1.0 = real time, any factor > 0 scales it; **0 = as fast as the graph
  consumes**: playback runs at most ``max_ahead_s`` of data ahead of the sample indices it
  sees on ``pace_topics`` (e.g. ``/bcg/limb``, the last chunk stream of the graph), so with
  subscriber queues of ``qos_depth`` messages nothing is dropped. With no pace topics, rate 0
  publishes one chunk per executor turn.
* ``chunk_size``: re-chunk to this many samples (0 = as recorded); a gap in the recorded
  indices is kept (the partial chunk before it is published as is).
* ``start_offset_s``: skip this much of the bag's start (s of data).
* ``duration_s``: play only this much data (s) from the start offset (0: to the end), like
  ``ros2 bag play --playback-duration``; with ``loop`` each pass plays that part.
* ``loop``: play again from the start; sample indices and stamps keep increasing across
  passes so downstream sees one continuous stream.
* ``wait_for_subscribers``: start only once this many subscribers are connected (and, when one
  is in another process, ``start_settle_s`` (3 s) later, so that the graph between processes
  is connected too). The default, -1, waits for the pipeline's subscribers of the output
  (:data:`PIPELINE_SUBSCRIBERS`: aorta and wave_analysis), so that ``bcg node bp_playback``
  into running nodes loses nothing; 0 starts at once. After ``wait_timeout_s`` (10 s) without
  them it starts anyway, with a warning saying how many it has; the start is logged.
* the bag's flagged spans (the import's, :func:`bcg_msgs_py.spans.read_flagged_spans`) are
  published once on ``/bp/flagged_spans`` (std_msgs/String JSON, transient local, so a late
  subscriber gets them too), before the first chunk; with ``wait_for_subscribers`` the
  start also waits (at most ``start_settle_s``) for a subscriber of it. Spans are in the
  bag's indices (``loop`` and ``start_offset_s`` keep indices, the spans apply as given).
* ``extra_topics``: chunk streams of the bag on the pressure stream's sample grid (a measured
  recording's ``/measured/*`` SignalChunk streams) played beside it, on their own topic names:
  each of their chunks goes out once the pressure has been published past its first sample,
  so they keep the pressure's pace, offset, duration and loop; each gets its end marker. A
  topic under the pressure topic's namespace is published without it, as the pressure is
  (``/subject_03/measured/ecg`` -> ``/measured/ecg``).
* ``publish_clock``: publish ``/clock`` (rosgraph_msgs/Clock) at the data time, for nodes
  running with ``use_sim_time``: with ``clock_rate_hz`` 0 (the default) once per chunk, at
  its stamp; with ``clock_rate_hz`` > 0 at that rate (Hz of wall time) from the first chunk
  to the end of the stream, like ``ros2 bag play --clock HZ`` (the playback time: at rate > 0
  the data time the rate has reached, at rate 0 the end of the data published so far).

At the end (without ``loop``) an empty chunk marks the end of the stream (downstream
flushes) and the node reports ``finished`` in diagnostics.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.core.continuity import SampleChunk, rechunk
from bcg_nodes.nodes.common import BcgNode, Param, chunk_bytes, non_negative, sample_chunk_bytes
from bcg_nodes.topics import CLOCK, FLAGGED_SPANS, PRESSURE, message_class

__all__ = ['PlaybackNode', 'main']

SPANS_GRACE_S = 0.5
"""Time (s) the subscriber of the flagged spans gets, once matched, to take them before the
first chunk goes out."""
START_SETTLE_S = 3.0
"""Default ``start_settle_s``: with ``wait_for_subscribers`` and a subscriber in another
process, start this long (wall s) after they are connected, so that the rest of the graph
(node to node, across processes) is connected too before data flows: DDS discovery between
processes took up to 1-3 s here, and volatile topics lose what is published before."""

PIPELINE_SUBSCRIBERS = 2
"""Subscribers of ``/bp/aortic`` in the pipeline (aorta, wave_analysis): what
``wait_for_subscribers`` -1 (the default) waits for."""

PACE_STALL_S = 1.0
"""Rate 0: when the pace topics have not moved for this long (wall s) while playback waits,
the samples they are missing are taken as dropped downstream (late or repeated chunks) and
playback goes on."""

_SIGNALS = bm.chunk_signal_names(bm.PRESSURE_CHUNK)


def _read_chunks(path: str, topic: str, msgtype: str = bm.PRESSURE_CHUNK) -> Iterator[bm.Chunk]:
    """The chunk messages (``msgtype``) of ``topic`` in a bag, in log-time order, decoded
    straight from their CDR bytes (lazily: one message at a time)."""
    from bcg_msgs_py.bag import BagError, read_raw

    for log_time, data in read_raw(path, topic):
        try:
            yield bm.chunk_from_cdr(msgtype, data)
        except Exception as exc:  # a corrupt message: say which
            raise BagError(
                f'{path}: message on {topic} at {log_time} ns does not decode as {msgtype}: {exc}'
            ) from exc


class PlaybackNode(BcgNode):
    """Plays a BP bag: re-chunked, timed PressureChunk messages (+ /clock, flagged spans).

    Thin adapter: bag -> re-chunked, timed PressureChunk messages (+ /clock).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(
            'bp_playback',
            [
                Param(
                    'bag',
                    '',
                    'BP bag to play: rosbag2 directory or .mcap file',
                    lambda v: None if v else 'must name a bag (rosbag2 directory or .mcap)',
                    read_only=True,
                ),
                Param(
                    'topic',
                    '',
                    'PressureChunk topic in the bag (default: the only one)',
                    read_only=True,
                ),
                Param('output_topic', PRESSURE, 'topic to publish on', read_only=True),
                Param(
                    'rate',
                    1.0,
                    'playback rate: 1.0 real time, 0 = as fast as the graph consumes',
                    non_negative,
                ),
                Param('loop', False, 'play again from the start at the end'),
                Param(
                    'start_offset_s',
                    0.0,
                    'skip this much of the bag start (s)',
                    non_negative,
                    read_only=True,
                ),
                Param(
                    'duration_s',
                    0.0,
                    'play only this much data (s) from the start offset (0: to the end)',
                    non_negative,
                    read_only=True,
                ),
                Param(
                    'chunk_size',
                    0,
                    'samples per published chunk (0 = as recorded)',
                    lambda v: None if v >= 0 else f'must be >= 0, got {v}',
                    read_only=True,
                ),
                Param('publish_clock', True, 'publish /clock at the data time'),
                Param(
                    'clock_rate_hz',
                    0.0,
                    '/clock rate, Hz of wall time (0: once per chunk, at its stamp)',
                    non_negative,
                    read_only=True,
                ),
                Param(
                    'extra_topics',
                    [''],
                    "chunk topics of the bag on the pressure stream's sample grid (e.g. "
                    '/measured/ecg) played beside it: each chunk once the pressure has been '
                    'published past its first sample, on the same topic name',
                    read_only=True,
                ),
                Param(
                    'pace_topics',
                    [''],
                    'rate 0: chunk topics whose sample indices pace playback',
                    read_only=True,
                ),
                Param(
                    'wait_for_subscribers',
                    -1,
                    'do not start before the output topic has this many subscribers (volatile '
                    "topics lose what is sent before they connect); -1: the pipeline's "
                    f'({PIPELINE_SUBSCRIBERS}); 0: start at once',
                    lambda v: None if v >= -1 else f'must be >= -1, got {v}',
                ),
                Param(
                    'wait_timeout_s',
                    10.0,
                    'start after this long (s) without the subscribers waited for, with a warning',
                    non_negative,
                ),
                Param(
                    'start_settle_s',
                    START_SETTLE_S,
                    'with wait_for_subscribers and a '
                    'subscriber in another process: start this long (s) after they are '
                    'connected, so the graph between processes is connected too',
                    non_negative,
                ),
                Param(
                    'max_ahead_s',
                    5.0,
                    'rate 0: most data (s) published ahead of the pace topics',
                    lambda v: None if v > 0 else f'must be > 0, got {v}',
                ),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import PressureChunk
        from rosgraph_msgs.msg import Clock

        self._path = self.param('bag')
        self._topic = self.param('topic') or None
        info = bm.bag_info(self._path)  # fails here, clearly, for a bad bag
        wanted = [
            t
            for t in info.topics
            if t.msgtype == bm.PRESSURE_CHUNK and (self._topic is None or t.topic == self._topic)
        ]
        if not wanted:
            raise bm.BagError(
                f'{self._path} has no PressureChunk topic'
                f'{" " + self._topic if self._topic else ""}; it holds: '
                f'{", ".join(t.topic for t in info.topics) or "nothing"}'
            )
        if self._topic is None and len(wanted) > 1:
            raise bm.BagError(
                f'{self._path} holds several PressureChunk topics '
                f'({", ".join(t.topic for t in wanted)}); set the topic parameter'
            )
        self._topic = wanted[0].topic
        self._pub = self.create_publisher(PressureChunk, self.param('output_topic'), self.qos())
        self._extra = self._extra_streams(info)  # topic -> (msgtype, publisher)
        self._extra_last: dict[str, SampleChunk] = {}
        self._clock_pub = self.create_publisher(Clock, CLOCK, 10)
        self._publish_spans()
        self._Clock = Clock
        self._pace: dict[str, int] = {}  # samples seen on each pace topic
        self._forgiven = 0  # samples the graph dropped (see _may_publish)
        self._pace_subs: dict[str, Any] = {}
        self._index_offset = 0
        self._stamp_offset = 0
        self._passes = 0
        self._source = self._open()
        self._next: SampleChunk | None = next(self._source, None)
        self._extra_sources = self._open_extras()
        self._t0: tuple[float, int] | None = None  # (wall s, data ns) at the start
        self.finished = False
        self.done = False
        self._settings()
        self._settle_until: float | None = None  # start time once subscribers are there
        self._wait_since: float | None = None  # when the wait for subscribers began
        self._timer = self.create_timer(0.001, self._tick)
        clock_hz = self.param('clock_rate_hz')
        self._clock_each_chunk = clock_hz == 0
        if clock_hz > 0:
            self._clock_timer = self.create_timer(1.0 / clock_hz, self._publish_clock_tick)

    def _publish_spans(self) -> None:
        """The bag's flagged spans, once, latched (the wave analysis applies them)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from bcg_msgs_py.spans import read_flagged_spans, spans_to_json

        spans = read_flagged_spans(self._path)
        qos = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self._spans_pub = self.create_publisher(String, FLAGGED_SPANS, qos)
        self._spans_n = len(spans)
        self._spans_wait_until: float | None = None
        self._spans_matched_at: float | None = None
        if spans:
            self._spans_pub.publish(String(data=spans_to_json(spans)))
        self.counters['flagged_spans'] = len(spans)

    def _spans_subscribed(self) -> bool:
        """With spans to deliver and ``wait_for_subscribers``: whether their topic has a
        subscriber (or ``start_settle_s`` has passed waiting for one)."""
        if not self._spans_n or not self._wait_for:
            return True
        now = time.monotonic()
        if self._spans_pub.get_subscription_count():
            # matched on this side; give the subscriber SPANS_GRACE_S to take the
            # transient-local sample before the first chunk (there is no handshake)
            if self._spans_matched_at is None:
                self._spans_matched_at = now
            return now >= self._spans_matched_at + SPANS_GRACE_S
        if self._spans_wait_until is None:
            self._spans_wait_until = now + self.param('start_settle_s')
        return now >= self._spans_wait_until

    @property
    def started(self) -> tuple[float, int] | None:
        """``(time.monotonic() s, data stamp ns)`` when the first chunk went out, else None."""
        return self._t0

    def _settings(self) -> None:
        """Parameter values read per chunk, cached (get_parameter costs microseconds)."""
        self._rate = self.param('rate')
        self._loop = self.param('loop')
        self._publish_clock = self.param('publish_clock')
        self._pace_list = [t for t in self.param('pace_topics') if t]
        self._max_ahead_s = self.param('max_ahead_s')
        wait = self.param('wait_for_subscribers')
        self._wait_for = PIPELINE_SUBSCRIBERS if wait < 0 else wait

    def on_parameters(self, changed: Any) -> None:
        self._settings()

    # -- source ---------------------------------------------------------------------------

    def _extra_streams(self, info: Any) -> dict[str, tuple[str, Any]]:
        """The ``extra_topics`` with their chunk type and a publisher each; a topic the bag
        lacks or that is no chunk stream stops the node, saying what the bag holds."""
        held = {t.topic: t.msgtype for t in info.topics}
        output = self.param('output_topic')
        prefix = self._topic[: -len(output)] if self._topic.endswith(output) else ''
        out = {}
        for topic in (t for t in self.param('extra_topics') if t):
            msgtype = held.get(topic)
            if msgtype not in bm.CHUNK_TYPES:
                listing = ', '.join(t for t, k in held.items() if k in bm.CHUNK_TYPES)
                raise bm.BagError(
                    f'{self._path}: extra topic {topic} is not a chunk stream of the bag '
                    f'({"a " + msgtype if msgtype else "absent"}); its chunk streams: {listing}'
                )
            name = topic[len(prefix) :] if prefix and topic.startswith(prefix) else topic
            out[topic] = (msgtype, self.create_publisher(message_class(msgtype), name, self.qos()))
        return out

    def _open(self) -> Iterator[SampleChunk]:
        return rechunk(self._cut(self._topic, bm.PRESSURE_CHUNK), self.param('chunk_size'))

    def _open_extras(self) -> dict[str, Iterator[SampleChunk]]:
        """An iterator per extra topic, cut as the pressure is (as recorded: not re-chunked),
        with one chunk looked ahead (``self._extra_next``)."""
        sources = {t: self._cut(t, k) for t, (k, _) in self._extra.items()}
        self._extra_next = {t: next(src, None) for t, src in sources.items()}
        return sources

    def _cut(self, topic: str, msgtype: str) -> Iterator[SampleChunk]:
        """The chunks of ``topic`` from ``start_offset_s`` for ``duration_s``, with the loop's
        index and stamp offsets."""
        offset_ns = round(self.param('start_offset_s') * 1e9)
        duration_ns = round(self.param('duration_s') * 1e9) or None
        start = None
        for m in _read_chunks(self._path, topic, msgtype):
            rate = float(m.sample_rate)
            arrays = m.arrays
            stamp = m.stamp_ns
            first = int(m.first_sample_index)
            start = stamp if start is None else start
            n = len(next(iter(arrays.values())))
            skip = max(0, math.ceil((start + offset_ns - stamp) * rate / 1e9))
            keep = n
            if duration_ns is not None:  # samples stamped before the end of the part
                end = start + offset_ns + duration_ns
                keep = min(n, math.ceil((end - stamp) * rate / 1e9))
                if keep <= 0:
                    return
            if skip >= keep:
                continue
            if skip or keep < n:
                arrays = {k: v[skip:keep] for k, v in arrays.items()}
                stamp += round(skip / rate * 1e9)
                first += skip
            yield SampleChunk(
                first + self._index_offset,
                stamp + self._stamp_offset,
                rate,
                arrays,
                m.header.frame_id,
            )

    def _publish_extras(self, upto: int | None) -> None:
        """The extra topics' chunks that start before stream index ``upto`` (None: all)."""
        for topic, (msgtype, pub) in self._extra.items():
            c = self._extra_next[topic]
            while c is not None and (upto is None or c.first < upto):
                pub.publish(sample_chunk_bytes(msgtype, c))
                self._extra_last[topic] = c
                self.counters['extra_chunks'] += 1
                c = next(self._extra_sources[topic], None)
            self._extra_next[topic] = c

    # -- pacing ---------------------------------------------------------------------------

    def _watch_pace_topics(self) -> None:
        types = dict(self.get_topic_names_and_types())
        for topic in self.param('pace_topics'):
            if not topic or topic in self._pace_subs or topic not in types:
                continue
            name = types[topic][0]
            msg_class = message_class(name)
            self._pace.setdefault(topic, -1)
            self._pace_subs[topic] = self.create_subscription(
                msg_class,
                topic,
                lambda m, t=topic, k=name: self._on_pace(t, k, m),
                self.qos(),
                raw=True,
            )

    def _on_pace(self, topic: str, msgtype: str, data: bytes) -> None:
        msg = bm.chunk_from_cdr(msgtype, data)
        self._pace[topic] = self._pace.get(topic, 0) + len(msg)  # samples come out
        self._pace_moved = time.monotonic()

    def _remote_subscribers(self) -> bool:
        """Whether a subscriber of the output is in another process (another DDS
        participant: the first 12 bytes of an endpoint GID name its participant)."""
        topic = self._pub.topic_name
        own = {
            bytes(i.endpoint_gid)[:12]
            for i in self.get_publishers_info_by_topic(topic)
            if i.node_name == self.get_name()
        }
        return any(
            bytes(i.endpoint_gid)[:12] not in own
            for i in self.get_subscriptions_info_by_topic(topic)
        )

    def _may_publish(self, chunk: SampleChunk) -> bool:
        rate = self._rate
        if rate > 0:
            wall, data = self._t0
            return (chunk.stamp_ns - data) / 1e9 / rate <= time.monotonic() - wall
        pace = self._pace_list
        if not pace:
            return True
        if len(self._pace) < len(pace):
            self._watch_pace_topics()
        # pace by sample counts, not indices, so gaps and jumps in the bag's indices do not
        # stall it; samples the graph drops (late or repeated chunks) would, so when the pace
        # topics have not moved for PACE_STALL_S the shortfall is forgiven (counted)
        done = min(self._pace.get(t, 0) for t in pace) + self._forgiven
        ahead = self.counters['samples'] - done
        if ahead <= self._max_ahead_s * chunk.rate:
            return True
        if time.monotonic() - getattr(self, '_pace_moved', time.monotonic()) > PACE_STALL_S:
            self._forgiven += ahead
            self._pace_moved = time.monotonic()
            self.counters['pace_stalls_forgiven'] += 1
            return True
        return False

    # -- publishing -----------------------------------------------------------------------

    def _tick(self) -> None:
        if self.finished:
            return
        if self._t0 is None and not self._subscribers_ready():
            return
        if self._t0 is None and self._wait_for:
            if self._settle_until is None:
                self._settle_until = time.monotonic() + (
                    self.param('start_settle_s') if self._remote_subscribers() else 0.0
                )
            if time.monotonic() < self._settle_until:
                return
        if self._t0 is None and not self._spans_subscribed():
            return
        if self._t0 is None and self._next is not None:
            self._t0 = (time.monotonic(), self._next.stamp_ns)
            self._first_index = self._next.first
            self._pace_moved = self._t0[0]  # a pacing stall counts from the start too
        budget = 1 if self._rate == 0 and not self._pace_list else 1000
        while self._next is not None and budget and self._may_publish(self._next):
            self._publish(self._next)
            budget -= 1
            self._next = next(self._source, None)
            if self._next is None and self._loop:
                self._passes += 1
                self._index_offset = (self._last.first + self._last.n) - self._bag_first
                self._stamp_offset = (
                    self._last.stamp_ns
                    + round(self._last.n / self._last.rate * 1e9)
                    - self._bag_stamp
                )
                self._publish_extras(None)
                self._source = self._open()
                self._next = next(self._source, None)
                self._extra_sources = self._open_extras()
        if self._next is None and not self._loop:
            self._end_stream()
            self.set_health(self.health[0], 'finished')

    def _end_stream(self) -> None:
        """Publish the end-of-stream marker after the last chunk sent (once), on the extra
        topics too (after what is left of them, when the pressure ended first)."""
        if not self.finished:
            self._publish_extras(None)
            for topic, (msgtype, pub) in self._extra.items():
                c = self._extra_last.get(topic)
                if c is not None:
                    pub.publish(
                        chunk_bytes(
                            msgtype,
                            stamp_ns=c.stamp_ns + round(c.n / c.rate * 1e9),
                            sample_rate=c.rate,
                            first_sample_index=c.first + c.n,
                            frame_id=c.frame,
                            **{k: np.empty(0) for k in bm.chunk_signal_names(msgtype)},
                        )
                    )
        last = getattr(self, '_last', None)
        if last is not None:
            self._pub.publish(
                chunk_bytes(
                    bm.PRESSURE_CHUNK,
                    stamp_ns=last.stamp_ns + round(last.n / last.rate * 1e9),
                    sample_rate=last.rate,
                    first_sample_index=last.first + last.n,
                    frame_id=last.frame,
                    **{k: np.empty(0) for k in _SIGNALS},
                )
            )
        self.finished = self.done = True

    def finish(self) -> None:
        """Stopped (SIGINT/SIGTERM) before the end of the bag: end the stream there, so the
        nodes downstream finish it and take a next playback for a new stream."""
        if not self.finished:
            self._end_stream()
            self.get_logger().info(
                f'stopped: stream ended after {self.counters["samples"]} samples'
            )

    def _subscribers_ready(self) -> bool:
        """Whether the wait for ``wait_for_subscribers`` is over (logged once): they are
        connected, or ``wait_timeout_s`` passed (a warning)."""
        if self._settle_until is not None or not self._wait_for:
            return True
        have, now = self._pub.get_subscription_count(), time.monotonic()
        if self._wait_since is None:
            self._wait_since = now
            self.get_logger().info(
                f'waiting for {self._wait_for} subscribers of {self._pub.topic_name} '
                f'(at most {self.param("wait_timeout_s"):g} s)'
            )
        if have >= self._wait_for:
            self.get_logger().info(f'{have} subscribers of {self._pub.topic_name}: starting')
            return True
        if now - self._wait_since >= self.param('wait_timeout_s'):
            self.get_logger().warning(
                f'starting with {have} of the {self._wait_for} subscribers of '
                f'{self._pub.topic_name} waited for (wait_timeout_s); those missing lose '
                'what is published before they connect'
            )
            self._settle_until = now  # no settling wait either: it waited long enough
            return True
        return False

    def _publish(self, c: SampleChunk) -> None:
        if not hasattr(self, '_bag_first'):
            self._bag_first, self._bag_stamp = c.first, c.stamp_ns
        if self._publish_clock and self._clock_each_chunk:
            self._clock_pub.publish(bm.clock_to_cdr(c.stamp_ns))
        self._pub.publish(sample_chunk_bytes(bm.PRESSURE_CHUNK, c))
        if self._extra:
            self._publish_extras(c.first + c.n)
        self._last = c
        self.counters['chunks'] += 1
        self.counters['samples'] += c.n

    def _publish_clock_tick(self) -> None:
        """``clock_rate_hz`` > 0: /clock at the playback time, from the first chunk sent to
        the end of the stream: at rate > 0 the data time the rate has reached (at most the end
        of the data sent), at rate 0 the end of the data sent (ns; never going back)."""
        last = getattr(self, '_last', None)
        if not self._publish_clock or self.finished or self._t0 is None or last is None:
            return
        end = last.stamp_ns + round(last.n / last.rate * 1e9)
        if self._rate > 0:
            wall, data = self._t0
            end = min(end, data + round((time.monotonic() - wall) * self._rate * 1e9))
        self._clock_ns = max(end, getattr(self, '_clock_ns', end))
        self._clock_pub.publish(bm.clock_to_cdr(self._clock_ns))

    def destroy_node(self) -> None:
        self._source.close()  # closes the bag reader
        for src in self._extra_sources.values():
            src.close()
        super().destroy_node()

    def diagnostic_values(self) -> dict[str, str]:
        values = super().diagnostic_values()
        values.update(
            bag=str(self._path),
            topic=str(self._topic),
            passes=str(self._passes),
            finished=str(self.finished).lower(),
        )
        return values


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(PlaybackNode, argv)


if __name__ == '__main__':
    sys.exit(main())
