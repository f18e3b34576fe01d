"""The messaging floor of the graph section: a pass-through graph whose nodes only forward
bytes.

Same node names, topics, message types and sizes, QoS and executor as the real graph: each
node publishes the real run's own messages, as its recorder recorded them, when the message
that would have caused them arrives. No bag decoding, no model, no encoding; what is left is
the cost of moving the messages.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import bcg_msgs_py as bm
from bcg_msgs_py.bag import read_raw
from bcg_nodes.bench.common import DATA_TOPICS, FS
from bcg_nodes.topics import (
    BEATS,
    CLOCK,
    FORCE,
    FORCE_ASCENDING,
    FORCE_DESCENDING,
    LIMB,
    PRESSURE,
    TOPIC_TYPES,
    message_class,
)

__all__ = ['PassAnalysis', 'PassAorta', 'PassBody', 'PassSource', 'recorded_messages']

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The data topics' QoS, as the real nodes set it."""


def recorded_messages(bag: str | Path) -> dict[str, list[bytes]]:
    """The CDR bytes of every data topic of a recorded bag, in order, per topic."""
    return {topic: [data for _, data in read_raw(bag, topic)] for topic in DATA_TOPICS}


class _Forwarder(Node):
    """A pass-through node: raw publishers and subscriptions of the graph's types and QoS,
    and a count of the end-of-stream markers (empty chunks) received."""

    def __init__(self, name: str, context: Any) -> None:
        super().__init__(name, context=context)
        self.ends = 0

    def publisher(self, topic: str) -> Any:
        """A raw publisher of ``topic``'s type."""
        return self.create_publisher(message_class(TOPIC_TYPES[topic]), topic, QOS)

    def subscribe(self, topic: str, callback: Callable[[bytes], object]) -> None:
        """``callback`` gets the CDR bytes of every message on ``topic``."""
        self.create_subscription(message_class(TOPIC_TYPES[topic]), topic, callback, QOS, raw=True)

    def is_end(self, data: bytes) -> bool:
        """Whether chunk ``data`` is an end-of-stream marker (counted)."""
        end = bm.chunk_header(data)[2] == 0
        self.ends += end
        return end


class PassSource(_Forwarder):
    """Publishes the real run's pressure chunks (their recorded bytes) and /clock, paced like
    the playback at rate 0: at most ``max_ahead_s`` ahead of /bcg/limb, once ``wait_for``
    subscribers of the pressure are matched."""

    def __init__(
        self,
        context: Any,
        pressure: Sequence[bytes],
        fs: float = FS,
        max_ahead_s: float = 5.0,
        wait_for: int = 0,
    ) -> None:
        super().__init__('bp_playback', context)
        self.finished = False
        self._pressure = pressure
        self._heads = [bm.chunk_header(data) for data in pressure]  # (stamp, first, n)
        self._next = 0
        self._pace = self._heads[0][1] if self._heads else 0  # end of the limb stream so far
        self._ahead = int(max_ahead_s * fs)
        self._wait_for = wait_for
        self._pub = self.publisher(PRESSURE)
        self._clock_pub = self.create_publisher(message_class(TOPIC_TYPES[CLOCK]), CLOCK, 10)
        self.subscribe(LIMB, self._on_limb)
        self.create_timer(0.001, self._tick)

    def _on_limb(self, data: bytes) -> None:
        _, first, n = bm.chunk_header(data)
        self._pace = max(self._pace, first + n)

    def _tick(self) -> None:
        if self.finished or self._pub.get_subscription_count() < self._wait_for:
            return
        budget = 1000
        while (
            self._next < len(self._pressure)
            and budget
            and self._heads[self._next][1] - self._pace <= self._ahead
        ):
            k = self._next
            self._clock_pub.publish(bm.clock_to_cdr(self._heads[k][0]))
            self._pub.publish(self._pressure[k])
            self._next = k + 1
            budget -= 1
        if self._next >= len(self._pressure):
            self.finished = True


class PassAorta(_Forwarder):
    """For each pressure chunk, publishes the real run's next force chunks (recorded bytes)
    on the three force topics."""

    def __init__(self, context: Any, recorded: dict[str, list[bytes]]) -> None:
        super().__init__('aorta', context)
        self._outs = [
            (self.publisher(t), iter(recorded.get(t, [])))
            for t in (FORCE, FORCE_ASCENDING, FORCE_DESCENDING)
        ]
        self.subscribe(PRESSURE, self._on_pressure)

    def _on_pressure(self, data: bytes) -> None:
        for pub, items in self._outs:
            msg = next(items, None)
            if msg is not None:
                pub.publish(msg)
        self.is_end(data)


class PassBody(_Forwarder):
    """For each force chunk, publishes the real run's next limb chunk; at the end of the
    stream, the rest (the filter's flush and the end marker)."""

    def __init__(self, context: Any, recorded: dict[str, list[bytes]]) -> None:
        super().__init__('body', context)
        self._pub = self.publisher(LIMB)
        self._items = iter(recorded.get(LIMB, []))
        self.subscribe(FORCE, self._on_force)

    def _on_force(self, data: bytes) -> None:
        if self.is_end(data):
            for msg in self._items:
                self._pub.publish(msg)
            return
        msg = next(self._items, None)
        if msg is not None:
            self._pub.publish(msg)


class PassAnalysis(_Forwarder):
    """Takes the three streams; publishes the real run's beats (recorded bytes), spread
    evenly over the pressure chunks (the rest at the end)."""

    def __init__(self, context: Any, recorded: dict[str, list[bytes]]) -> None:
        super().__init__('wave_analysis', context)
        self._pub = self.publisher(BEATS)
        self._beats = list(recorded.get(BEATS, []))
        self._chunks = max(1, len(recorded.get(PRESSURE, [])) - 1)
        self._seen = self._sent = 0
        self.subscribe(PRESSURE, self._on_pressure)
        self.subscribe(LIMB, self.is_end)
        self.subscribe(FORCE, self.is_end)

    def _send(self, upto: int) -> None:
        while self._sent < min(upto, len(self._beats)):
            self._pub.publish(self._beats[self._sent])
            self._sent += 1

    def _on_pressure(self, data: bytes) -> None:
        if self.is_end(data):
            self._send(len(self._beats))
            return
        self._seen += 1
        self._send(self._seen * len(self._beats) // self._chunks)
