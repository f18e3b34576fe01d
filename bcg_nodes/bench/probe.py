"""Instrumentation of a bench child's graph: time inside every subscription and timer
callback per node, messages received per (node, topic) and published per topic, and (on
request) each data publication's wall time and bytes.

:meth:`Probe.fresh` wraps ``Node.create_subscription``, ``Node.create_timer`` and
``Publisher.publish`` once per process, before the nodes are made; only a bench child does
this.
"""

from __future__ import annotations

import time
from collections import Counter, defaultdict
from collections.abc import Callable
from typing import Any

from bcg_nodes.bench.common import DATA_TOPICS

__all__ = ['Probe']


class Probe:
    """Counts and times every subscription / timer callback per node and every publish per
    topic; with ``record_publish``, keeps ``(time.monotonic(), CDR bytes)`` of every data
    publication (raw publishers only: the nodes publish bytes)."""

    _installed: Probe | None = None

    def __init__(self, record_publish: bool = False) -> None:
        self.busy: Counter[str] = Counter()  # s inside callbacks, per node
        self.longest: dict[str, float] = defaultdict(float)  # longest callback (s)
        self.slow: Counter[str] = Counter()  # callbacks over 1 ms, per 'node topic|timer'
        self.received: Counter[tuple[str, str]] = Counter()
        self.published: Counter[str] = Counter()
        self.publish_times: dict[str, list[tuple[float, bytes]]] = defaultdict(list)
        self.record_publish = record_publish

    @classmethod
    def fresh(cls, record_publish: bool = False) -> Probe:
        """The process's probe (installed on first use), its counts cleared."""
        if cls._installed is None:
            cls._installed = cls(record_publish)
            cls._install()
        probe = cls._installed
        probe.__init__(record_publish)
        return probe

    def took(self, node: str, what: str, started: float) -> None:
        """Account a callback of ``node`` on ``what`` that started at ``started``
        (``time.perf_counter()``)."""
        dt = time.perf_counter() - started
        self.busy[node] += dt
        if dt > self.longest[node]:
            self.longest[node] = dt
        if dt > 1e-3:
            self.slow[f'{node} {what}'] += 1

    @classmethod
    def _install(cls) -> None:
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        create_subscription, create_timer = Node.create_subscription, Node.create_timer
        publish = Publisher.publish

        def timed_subscription(
            node: Any, msg_type: Any, topic: str, callback: Callable, *args: Any, **kwargs: Any
        ) -> Any:
            name = node.get_name()

            def timed(msg: Any) -> Any:
                t0 = time.perf_counter()
                try:
                    return callback(msg)
                finally:
                    probe = cls._installed
                    probe.took(name, topic, t0)
                    probe.received[(name, topic)] += 1

            return create_subscription(node, msg_type, topic, timed, *args, **kwargs)

        def timed_timer(
            node: Any, period: float, callback: Callable, *args: Any, **kwargs: Any
        ) -> Any:
            name = node.get_name()

            def timed() -> Any:
                t0 = time.perf_counter()
                try:
                    return callback()
                finally:
                    cls._installed.took(name, 'timer', t0)

            return create_timer(node, period, timed, *args, **kwargs)

        def counted_publish(pub: Any, msg: Any) -> None:
            topic = pub.topic_name
            probe = cls._installed
            probe.published[topic] += 1
            if probe.record_publish and topic in DATA_TOPICS and isinstance(msg, bytes):
                probe.publish_times[topic].append((time.monotonic(), msg))
            return publish(pub, msg)

        Node.create_subscription = timed_subscription
        Node.create_timer = timed_timer
        Publisher.publish = counted_publish

    def lost(self) -> dict[str, int]:
        """Published minus received, per (node, data topic) subscribed."""
        return {
            f'{node} {topic}': self.published[topic] - got
            for (node, topic), got in sorted(self.received.items())
            if topic in DATA_TOPICS
        }
