"""What ``ros2 topic list / echo / hz`` do, against a live graph: ``bcg topic``.

A :class:`TopicProbe` is an rclpy node that only listens (no parameter services, no rosout,
no ``/diagnostics``), so a probe joining a run's domain adds nothing to its recording. It
joins the graph ``bcg monitor`` would (``$ROS_DOMAIN_ID``, ``--domain N``, ``--run
ID|latest``: :func:`join`, with the monitor's own run lookup).

* :meth:`TopicProbe.topics`: the graph's topics and their types, once discovery settled.
* :meth:`TopicProbe.subscribe`: a raw subscription whose CDR bytes are decoded with the
  :mod:`bcg_msgs_py` typestore (as the monitor does), so ``bcg topic echo`` prints a message
  exactly as ``bcg echo`` prints it from a bag (:mod:`bcg_nodes.echo`). QoS follows the
  publishers: best effort if one of them is, transient local if all of them are (a latched
  topic such as ``/bp/flagged_spans``), else reliable and volatile.
* :class:`PeriodStats`: the rate over the last ``window`` messages (steady-clock receive
  times) with the min / max / std of the period, as ``ros2 topic hz`` reports it, and for
  chunk topics the sample rate.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

import bcg_msgs_py as bm
from bcg_nodes.core.errors import InputError
from bcg_nodes.domains import RunInfo
from bcg_nodes.nodes.monitor import _find_run, _still_running
from bcg_nodes.topics import message_class

__all__ = ['PeriodStats', 'TopicProbe', 'join', 'still_running']

SETTLE_S = 2.0
"""Discovery is taken as settled once the topic list stayed the same this long (s)."""


def join(domain: int | None, run: str | None) -> tuple[int | None, RunInfo | None]:
    """The DDS domain to join (None: ``$ROS_DOMAIN_ID``) and the run it belongs to.

    Raises
    ------
    InputError
        ``run`` names no live run.
    """
    if run is None:
        return domain, None
    found = _find_run(run)
    if found is None:
        raise InputError(f'no live run {run!r} (bcg monitor --runs lists them)')
    return found.domain_id, found


def still_running(run: RunInfo | None) -> bool:
    """The joined run still holds its domain (always true without ``--run``)."""
    return run is None or _still_running(run)


class PeriodStats:
    """Rate and period statistics over the last ``window`` messages (``ros2 topic hz``).

    Parameters
    ----------
    window : int
        Messages kept (>= 2); the statistics are over their ``window - 1`` periods.
    """

    def __init__(self, window: int = 10_000) -> None:
        if window < 2:
            raise InputError(f'--window must be at least 2 messages, got {window}')
        self._times: deque[int] = deque(maxlen=window)
        self._samples: deque[int] = deque(maxlen=window)
        self.messages = 0
        """Messages received in all."""

    def add(self, receive_ns: int, samples: int = 0) -> None:
        """One message received at ``receive_ns`` (steady clock, ns) carrying ``samples``."""
        self.messages += 1
        self._times.append(receive_ns)
        self._samples.append(samples)

    def summary(self, chunks: bool) -> dict[str, Any]:
        """``rate_hz`` (messages/s), ``samples_per_s`` (chunk topics, else None),
        ``period_min_s``, ``period_max_s``, ``period_std_s``, ``window`` (messages the
        figures are over), ``messages``; NaN until two messages came."""
        t = list(self._times)
        periods = [(b - a) / 1e9 for a, b in zip(t, t[1:])]
        nan = math.nan
        span = sum(periods)
        mean = span / len(periods) if periods else nan
        std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods)) if periods else nan
        samples = sum(list(self._samples)[1:])
        return {
            'messages': self.messages,
            'window': len(t),
            'rate_hz': len(periods) / span if span > 0 else nan,
            'samples_per_s': (samples / span if span > 0 else nan) if chunks else None,
            'period_min_s': min(periods) if periods else nan,
            'period_max_s': max(periods) if periods else nan,
            'period_std_s': std,
        }


class TopicProbe(Node):
    """A node that only looks: lists topics, subscribes raw, decodes with the typestore."""

    def __init__(self, context: Any = None) -> None:
        super().__init__(
            'bcg_topic',
            context=context,
            start_parameter_services=False,
            enable_rosout=False,
        )
        self.store = bm.typestore()

    def topics(
        self, settle_s: float = SETTLE_S, timeout: float = 5.0
    ) -> list[tuple[str, list[str]]]:
        """``(topic, types)`` of the graph, sorted, once the list holds a topic beyond the
        probe's own (``/parameter_events``) and stayed the same ``settle_s``; at most
        ``timeout`` s of discovery (a graph with nothing else is only believed at the
        deadline: on a loaded machine finding the other participants can take longer)."""
        deadline = time.monotonic() + timeout
        own = {t for t, _ in self.get_topic_names_and_types()}  # the probe's own endpoints
        last, since = None, time.monotonic()
        while True:
            now_list = sorted((t, list(types)) for t, types in self.get_topic_names_and_types())
            now = time.monotonic()
            if now_list != last:
                last, since = now_list, now
            others = any(t not in own for t, _ in last)
            if (others and now - since >= settle_s) or now >= deadline:
                return last
            rclpy.spin_once(self, timeout_sec=0.05)

    def wait_for_type(self, topic: str, timeout: float | None) -> str | None:
        """The type of ``topic`` once it is in the graph (None: not within ``timeout`` s)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while deadline is None or time.monotonic() < deadline:
            types = dict(self.get_topic_names_and_types()).get(topic)
            if types:
                return types[0]
            rclpy.spin_once(self, timeout_sec=0.05)
        return None

    def qos_for(self, topic: str, depth: int = 1000) -> QoSProfile:
        """A profile that connects to every publisher of ``topic`` (see the module doc)."""
        infos = self.get_publishers_info_by_topic(topic)
        profile = QoSProfile(depth=depth)
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            profile.reliability = ReliabilityPolicy.BEST_EFFORT
        if infos and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
        ):
            profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
        return profile

    def subscribe(self, topic: str, msgtype: str, on_message: Callable[[Any, int], None]) -> None:
        """Call ``on_message(msg, nbytes)`` for every message of ``topic``, decoded from its
        CDR bytes into a rosbags dataclass.

        Raises
        ------
        InputError
            ``msgtype`` is not a type both the typestore and rclpy know.
        """
        if msgtype not in self.store.types:
            raise InputError(f'{topic}: type {msgtype} is not known to the project typestore')
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            raise InputError(f'{topic}: no rclpy type {msgtype} here ({exc})') from exc

        def received(data: bytes) -> None:
            on_message(self.store.deserialize_cdr(data, msgtype), len(data))

        self.create_subscription(cls, topic, received, self.qos_for(topic), raw=True)
