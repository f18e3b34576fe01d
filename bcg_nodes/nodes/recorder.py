"""The ``recorder`` node: records live topics into a crash-safe rosbag2 MCAP bag.

A thin adapter: parameters -> :class:`bcg_nodes.recording.RecordingWriter` -> raw
subscriptions. Every ``discovery_period_s`` (wall time) it looks at the graph
(``get_topic_names_and_types``) and subscribes, with ``raw=True`` so messages are written as
the CDR bytes that arrived, to every selected topic that has a publisher and whose type is
in :func:`bcg_msgs_py.typestore` (ROS 2 Jazzy + bcg_msgs) with its Python interface
installed. A topic of any other type is counted and warned about once, never subscribed.

Selection: a topic is recorded when it is listed in ``topics``, or matches ``regex``
(``re.search``), or both are empty (record everything); a topic that is not listed is
skipped when it matches ``exclude`` or is hidden (a name part starting with ``_``).

QoS follows what the publishers offer (``get_publishers_info_by_topic``), as ``ros2 bag
record`` does: best effort only if every publisher is best effort (else reliable), transient
local only if every publisher is, history depth ``qos_depth``. The publishers' profiles go
into the bag as ``offered_qos_profiles``. A topic's QoS is chosen when it is first subscribed.

Each message is written at its receive time on the node clock (``use_sim_time`` gives bag
times on the simulated clock). Durability: see :mod:`bcg_nodes.recording` — a killed
recorder loses at most the last ``flush_interval_s`` + ``flush_interval_s / 2`` of messages,
and ``bcg bag repair`` recovers the rest.

Run it::

    python -m bcg_nodes.nodes.recorder --ros-args -p output:=/tmp/run1
    bcg record --out /tmp/run1 --topic /bp/aortic --topic /bcg/limb  # or --topics A B

SIGINT and SIGTERM both end it with a complete bag (exit code 0); so does ``bcg record
--timeout S`` after S s, with exit code 4 and one line saying so. Before closing, it takes
what is still coming on the chunk streams in progress: it waits (at most ``end_wait_s``, 5 s;
a second signal stops the wait) until each chunk topic it recorded samples on has brought
its end-of-stream marker (or nothing came on them for 1 s), so that stopping the recorder
right after the playback ends loses neither the last chunks nor the markers; a stream still
open then is logged. It subscribes to no new topic once stopping.

The bag is closed marked incomplete (``bcg info`` says ``complete: false`` and why) when
``incomplete_reason`` is not empty then (``bcg up`` sets it through the parameter service
when its run stopped before its end: the end markers cannot tell, a playback stopped early
ends its stream too), and when ``bcg record`` was started by a ``bcg up`` that is gone
(:func:`bcg_nodes.nodes.runner.parent_gone`, checked as it records): it stops as on
SIGINT, the reason ``its parent bcg up (pid N) ended``.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from bcg_msgs_py import CHUNK_TYPES, chunk_header
from bcg_msgs_py.bag import BagError
from bcg_msgs_py.typestore import typestore
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.nodes.common import ERROR, OK, BcgNode, Param, finite_positive
from bcg_nodes.nodes.runner import parent_gone
from bcg_nodes.recording import RecordingWriter
from bcg_nodes.runtime import ensure_local_discovery, shutdown
from bcg_nodes.topics import message_class

__all__ = ['RecorderNode', 'main', 'record_main']

NAME = 'recorder'
DEFAULT_EXCLUDE = '/rosout|/parameter_events'
_SHUTDOWN_GRACE_S = 0.5  # at most this long (s) to take messages already delivered on stop
_QUIET_S = 0.1  # ... and stop early once nothing arrived for this long
END_QUIET_S = 1.0
"""Stopping: the wait for the end markers ends early once nothing has arrived on the open
streams for this long (s): their source stopped without one."""


def _regex(value: Any) -> str | None:
    try:
        re.compile(value)
    except re.error as exc:
        return f'is not a valid regular expression ({exc}): {value!r}'
    return None


def _topic_names(value: Any) -> str | None:
    bad = [v for v in value if not isinstance(v, str) or not v.startswith('/')]
    return f'must list absolute topic names (starting with /), got {bad!r}' if bad else None


def _non_empty(value: Any) -> str | None:
    return (
        None
        if value.strip()
        else 'must name the bag directory to write (e.g. -p output:=/tmp/run1)'
    )


PARAMS = (
    Param(
        'output',
        '',
        'bag directory to write (required; must not exist unless overwrite)',
        _non_empty,
        read_only=True,
    ),
    Param(
        'topics',
        [],
        'topics to record (absolute names); with an empty regex too, empty records every topic',
        _topic_names,
    ),
    Param(
        'regex',
        '',
        'also record topics whose name matches this regular expression (re.search)',
        _regex,
    ),
    Param(
        'exclude',
        DEFAULT_EXCLUDE,
        'skip topics matching this regular expression, unless listed in topics',
        _regex,
    ),
    Param(
        'discovery_period_s',
        1.0,
        'how often the graph is searched for new topics (s, wall time)',
        finite_positive,
    ),
    Param(
        'flush_interval_s',
        0.5,
        'longest time a received message waits in memory before '
        'it is on disk (s, wall time); a killed recorder loses at most ~1.5x this',
        finite_positive,
    ),
    Param('overwrite', False, 'replace an existing bag directory at output', read_only=True),
    Param(
        'end_wait_s',
        5.0,
        'on SIGINT/SIGTERM, wait at most this long (s) for the end-of-stream markers of the '
        'chunk streams in progress before closing',
        lambda v: None if v >= 0 else f'must be >= 0, got {v}',
    ),
    Param(
        'incomplete_reason',
        '',
        'if not empty when the bag closes, it is marked incomplete with this reason (bcg up '
        'sets it when its run stops before its end; a bag replacing an old one is dropped)',
    ),
)


def _qos_time(duration: Any) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 10**9)
    return QosTime(sec, nsec)


def _enum(cls: Any, value: Any) -> Any:
    try:
        return cls(int(value))
    except ValueError:
        return cls.UNKNOWN


def _offered_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as the rosbags ``Qos`` written into the bag."""
    return Qos(
        _enum(QosHistory, profile.history),
        int(profile.depth),
        _enum(QosReliability, profile.reliability),
        _enum(QosDurability, profile.durability),
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        _enum(QosLiveliness, profile.liveliness),
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def _subscription_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The QoS that hears every publisher: best effort, transient local only if all are."""

    def every(attr: str, value: Any) -> bool:
        return bool(offered) and all(getattr(p, attr) == value for p in offered)

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT
        if every('reliability', ReliabilityPolicy.BEST_EFFORT)
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if every('durability', DurabilityPolicy.TRANSIENT_LOCAL)
        else DurabilityPolicy.VOLATILE,
    )


class RecorderNode(BcgNode):
    """Record selected topics into a crash-safe bag; :meth:`close` completes the bag.

    Parameters are those of :data:`PARAMS` plus BcgNode's ``qos_depth`` (subscription
    history depth; ``qos_reliability`` is not used: QoS follows the publishers). ``output``
    and ``overwrite`` are read-only; a change of ``topics`` / ``regex`` / ``exclude`` applies
    at once (topics no longer selected are unsubscribed; the bag keeps what they recorded).
    ``kwargs`` go to :class:`rclpy.node.Node` (``context``, ``parameter_overrides`` ...).

    Diagnostics add ``messages``, ``bytes`` (CDR payload), ``topics`` (subscribed),
    ``chunks`` (on disk), ``messages <topic>`` per topic and ``topics_skipped``.

    Raises
    ------
    ValueError
        A start-up parameter is invalid (e.g. ``output`` empty), or the output bag cannot be
        created (exists without ``overwrite``, is not a bag ...); the message says which.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, **kwargs)
        try:
            self._writer = RecordingWriter(
                self.param('output'),
                flush_interval_s=self.param('flush_interval_s'),
                overwrite=self.param('overwrite'),
            )
        except BagError as exc:  # a start-up problem, reported like a bad parameter
            super().destroy_node()
            raise ParameterError(f'{NAME}: {exc}') from exc
        self._subs: dict[str, Subscription] = {}
        self._open: set[str] = set()  # chunk topics whose last message had samples
        self.last_chunk_at = time.monotonic()  # when a chunk last arrived (s)
        self._skipped: dict[str, str] = {}  # topic -> why it is not recorded (warned once)
        self._error: str | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(
            self.param('discovery_period_s'), self.discover, clock=self._steady
        )
        self._flush_timer = self.create_timer(
            self.param('flush_interval_s') / 2, self._writer.maybe_flush, clock=self._steady
        )
        self.set_health(OK, f'recording to {self._writer.path}')
        self.get_logger().info(f'recording to {self._writer.path}')
        self.discover()

    # -- public ---------------------------------------------------------------------------

    @property
    def bag_path(self) -> Path:
        """The bag directory being written."""
        return self._writer.path

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return self._writer.counts

    @property
    def recorded_topics(self) -> dict[str, str]:
        """Topic -> type of every topic subscribed so far."""
        return self._writer.topics

    @property
    def skipped_topics(self) -> dict[str, str]:
        """Selected topics that are not recorded, with the reason (e.g. unknown type)."""
        return dict(self._skipped)

    @property
    def open_streams(self) -> list[str]:
        """Chunk topics whose last message recorded had samples: streams in progress, their
        end-of-stream marker not yet recorded."""
        return sorted(self._open)

    def selected(self, topic: str) -> bool:
        """Whether the selection parameters pick ``topic``."""
        listed, regex = self.param('topics'), self.param('regex')
        if topic in listed:
            return True
        if listed or regex:
            if not (regex and re.search(regex, topic)):
                return False
        exclude = self.param('exclude')
        if exclude and re.search(exclude, topic):
            return False
        return not any(part.startswith('_') for part in topic.split('/'))

    def discover(self) -> None:
        """Subscribe to every selected topic that has a publisher and a known type."""
        if self._writer.closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or not self.selected(topic):
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # no publisher yet: its QoS is not known
            msgtype = types[0]
            reason = None
            if len(types) > 1:
                reason = f'it has several types ({", ".join(types)})'
            elif msgtype not in typestore().types:
                reason = f'its type {msgtype} is not in the type store'
            else:
                try:
                    cls = message_class(msgtype)
                except (ImportError, AttributeError, ValueError):
                    reason = f'the Python interface of {msgtype} is not installed'
            if reason:
                self._skipped[topic] = reason
                self.counters['topics_skipped'] += 1
                self.get_logger().warning(f'not recording {topic}: {reason}')
                continue
            self._writer.add_topic(topic, msgtype, [_offered_qos(q) for q in offered])
            qos = _subscription_qos(offered, self.param('qos_depth'))
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True
            )
            self.get_logger().info(
                f'recording {topic} ({msgtype}, {qos.reliability.name.lower()}, '
                f'{qos.durability.name.lower()})'
            )

    def close(self) -> None:
        """Stop recording and complete the bag (summary, footer, metadata.yaml). Idempotent."""
        if self._writer.closed:
            return
        if self.param('incomplete_reason').strip():
            self._writer.mark_incomplete(self.param('incomplete_reason'))
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        self._writer.close()
        self.set_health(OK, f'closed {self._writer.path}')
        self.get_logger().info(f'closed {self._writer.path}: {self._writer.message_count} messages')

    def mark_incomplete(self, reason: str) -> None:
        """Say in the bag that it holds part of its record only (e.g. its run was stopped
        early): :meth:`RecordingWriter.mark_incomplete`, applied on close."""
        self._writer.mark_incomplete(reason)

    @property
    def replaces_old(self) -> bool:
        """Whether the bag is to replace an old one (kept if this one ends incomplete)."""
        return self._writer.replaces_old

    def stop_discovery(self) -> None:
        """Subscribe to no new topic from now on (the recorder is stopping)."""
        self._discovery_timer.cancel()

    def finish(self) -> None:
        """The project's end-of-run hook (``bcg node``, the harness): same as :meth:`close`."""
        self.close()

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()

    # -- BcgNode hooks --------------------------------------------------------------------

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        if 'flush_interval_s' in changed:
            self._writer.flush_interval_s = changed['flush_interval_s']
            self._flush_timer.cancel()
            self.destroy_timer(self._flush_timer)
            self._flush_timer = self.create_timer(
                changed['flush_interval_s'] / 2, self._writer.maybe_flush, clock=self._steady
            )
        if 'discovery_period_s' in changed:
            self._discovery_timer.cancel()
            self.destroy_timer(self._discovery_timer)
            self._discovery_timer = self.create_timer(
                changed['discovery_period_s'], self.discover, clock=self._steady
            )
        if {'topics', 'regex', 'exclude'} & set(changed):
            for topic in [t for t in self._subs if not self.selected(t)]:
                self.destroy_subscription(self._subs.pop(topic))
                self.get_logger().info(f'no longer recording {topic}')
            self._skipped = {t: r for t, r in self._skipped.items() if self.selected(t)}
            self.discover()

    def diagnostic_values(self) -> dict[str, str]:
        values = super().diagnostic_values()
        values['bytes'] = str(self._writer.bytes_written)
        values['messages'] = str(self._writer.message_count)
        values['topics'] = str(len(self._subs))
        values['chunks'] = str(self._writer.chunks_written)
        values.update({f'messages {t}': str(n) for t, n in sorted(self._writer.counts.items())})
        return values

    # -- internals ------------------------------------------------------------------------

    def _on_message(self, topic: str, data: bytes) -> None:
        if self._writer.closed:
            return
        if self._writer.topics.get(topic) in CHUNK_TYPES:
            self.last_chunk_at = time.monotonic()
            if chunk_header(data)[2]:
                self._open.add(topic)
            else:  # the end-of-stream marker
                self._open.discard(topic)
        try:
            self._writer.write(topic, data, self.get_clock().now().nanoseconds)
        except OSError as exc:  # disk full, bag removed ...: report, keep the node alive
            self.counters['write_errors'] += 1
            if self._error is None:
                self._error = f'cannot write to {self._writer.path}: {exc}'
                self.set_health(ERROR, self._error)
                self.get_logger().error(self._error)


# -- running it -----------------------------------------------------------------------------


def _drain(executor: SingleThreadedExecutor, node: RecorderNode) -> None:
    """Take the messages DDS already delivered before stopping (at most the grace time)."""
    now = time.monotonic
    deadline, quiet_until = now() + _SHUTDOWN_GRACE_S, now() + _QUIET_S
    seen = sum(node.counts.values())
    while now() < deadline and now() < quiet_until:
        executor.spin_once(timeout_sec=0.02)
        count = sum(node.counts.values())
        if count != seen:
            seen, quiet_until = count, now() + _QUIET_S


def _wait_for_ends(executor: SingleThreadedExecutor, node: RecorderNode, stop: list[int]) -> None:
    """Stopping: record on (no new topics) until every chunk stream in progress has brought
    its end marker, at most ``end_wait_s``, or until nothing came on them for
    :data:`END_QUIET_S` (their source stopped) or a further signal; say what was not ended."""
    node.stop_discovery()
    streams = node.open_streams
    if not streams:
        return
    wait_s, signals = node.param('end_wait_s'), len(stop)
    log = node.get_logger()
    log.info(f'stopping: waiting up to {wait_s:g} s for the end of {", ".join(streams)}')
    now = time.monotonic
    deadline = now() + wait_s
    while (
        node.open_streams
        and now() < deadline
        and now() - node.last_chunk_at < END_QUIET_S
        and len(stop) == signals
    ):
        executor.spin_once(timeout_sec=0.02)
    if node.open_streams:
        log.warning(f'closing before the end of {", ".join(node.open_streams)}')
    else:
        log.info(f'{", ".join(streams)}: ended')


def _run(
    args: Sequence[str], overrides: Sequence[Parameter] = (), timeout_s: float | None = None
) -> int:
    """Init a context with ``args``, run a recorder until SIGINT/SIGTERM (or ``timeout_s``
    of wall time: then one line on stderr, what was recorded on stdout and exit 4), close the
    bag."""
    ensure_local_discovery()
    context = Context()
    # our own handlers, not rclpy's: rclpy's SIGINT handler shuts the context down under the
    # executor; both signals must instead end the spin loop and close the bag
    rclpy.init(args=list(args), context=context, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    handlers = {
        sig: signal.signal(sig, lambda signum, _frame: stop.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    node: RecorderNode | None = None
    executor = SingleThreadedExecutor(context=context)
    try:
        try:
            node = RecorderNode(context=context, parameter_overrides=list(overrides))
        except ValueError as exc:
            print(exc, file=sys.stderr)
            return 1
        executor.add_node(node)
        deadline = float('inf') if timeout_s is None else time.monotonic() + timeout_s
        parent = ''
        while not (stop or parent) and context.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            parent = parent_gone()
        if parent:
            node.get_logger().warning(f'its parent bcg up (pid {parent}) ended; stopping')
            node.mark_incomplete(f'its parent bcg up (pid {parent}) ended')
        _wait_for_ends(executor, node, stop)
        _drain(executor, node)
        if stop or parent or time.monotonic() < deadline:
            return 0
        node.close()
        n = sum(node.counts.values())
        print(
            f'bcg record: stopped by --timeout {timeout_s:g} s after {n} messages on '
            f'{len(node.counts)} topics; the bag is closed, complete',
            file=sys.stderr,
        )
        print(f'recorded {node.param("output")}: {n} messages on {len(node.counts)} topics')
        return 4
    finally:
        if node is not None:
            node.close()
        shutdown(context, [node], executor)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the recorder node; ``argv`` (default ``sys.argv``) may carry ``--ros-args``.

    Exit codes: 0 stopped by SIGINT/SIGTERM with a complete bag; 1 bad parameters or an
    output that cannot be created (one line on stderr says why).
    """
    return _run(sys.argv if argv is None else argv)


def record_main(argv: Sequence[str] | None = None) -> int:
    """``bcg record --out DIR [--topics T ...] [--regex R] ...``: record until Ctrl-C."""
    parser = argparse.ArgumentParser(
        prog='bcg record',
        description='Record live topics into a crash-safe rosbag2 MCAP '
        'bag until Ctrl-C / SIGTERM (a killed recording is recovered by bcg bag repair).',
    )
    parser.add_argument('--out', required=True, help='bag directory to create')
    parser.add_argument(
        '--topic',
        action='append',
        default=[],
        metavar='TOPIC',
        help='record this topic (repeatable; default: every topic)',
    )
    parser.add_argument(
        '--topics',
        nargs='+',
        default=[],
        metavar='TOPIC',
        help='several topics at once, as ros2 bag record takes them (the same as --topic)',
    )
    parser.add_argument(
        '--timeout',
        type=float,
        metavar='S',
        help='stop after S s of wall time as Ctrl-C does (the bag closed, complete), then '
        'exit 4 with what was recorded (default: until Ctrl-C)',
    )
    parser.add_argument('--regex', default='', help='also record topics matching this regex')
    parser.add_argument(
        '--exclude',
        default=DEFAULT_EXCLUDE,
        help=f'skip topics matching this regex (default {DEFAULT_EXCLUDE!r})',
    )
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    parser.add_argument(
        '--flush-interval',
        type=float,
        default=0.5,
        metavar='S',
        help='longest time (s) a message waits in memory (default 0.5)',
    )
    parser.add_argument(
        '--discovery-period',
        type=float,
        default=1.0,
        metavar='S',
        help='how often (s) to look for new topics (default 1.0)',
    )
    parser.add_argument(
        '--use-sim-time', action='store_true', help='stamp messages with the /clock time'
    )
    parser.add_argument(
        '--end-wait',
        type=float,
        default=5.0,
        metavar='S',
        help='on Ctrl-C, wait at most this long (s) for the end markers of the chunk streams '
        'in progress (default 5; a second Ctrl-C stops at once)',
    )
    args = parser.parse_args(argv)
    overrides = [
        Parameter('output', value=args.out),
        Parameter('regex', value=args.regex),
        Parameter('exclude', value=args.exclude),
        Parameter('overwrite', value=args.overwrite),
        Parameter('flush_interval_s', value=args.flush_interval),
        Parameter('discovery_period_s', value=args.discovery_period),
        Parameter('use_sim_time', value=args.use_sim_time),
        Parameter('end_wait_s', value=args.end_wait),
    ]
    if args.topic or args.topics:
        overrides.append(Parameter('topics', value=[*args.topic, *args.topics]))
    return _run(['bcg'], overrides, args.timeout)


if __name__ == '__main__':
    sys.exit(main())
