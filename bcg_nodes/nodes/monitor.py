"""The ``monitor`` node: a live view of the graph's topics, beats and node statuses.

Run it::

    python -m bcg_nodes.nodes.monitor                      # table, refreshed in place
    python -m bcg_nodes.nodes.monitor --json               # one JSON line per refresh
    bcg monitor --runs                                     # the runs with a domain of their own
    bcg monitor --run latest                               # watch one of them (or --run 117)
    bcg monitor --json --timeout 10                        # stop after 10 s: exit 4
    python -m bcg_nodes.nodes.monitor --ros-args -p json:=true -p window_s:=10.0 \\
        -p topics:="['/bp/aortic', '/bcg/limb', '/diagnostics']"

Per topic it shows the message and sample rates and the latency over a sliding window
(p50 / p99), its age and whether it is STALE, the gaps, missing samples, duplicates and
reordered chunks found from ``first_sample_index``, the restarts of each stream (its
statistics then start over); per ``BeatFeatures`` topic the heart rate, the valid / invalid
counts and the last beats' waves; the last ``/diagnostics`` status of every node (STALE
once they stop). The statistics live in :mod:`bcg_nodes.monitoring`; this module only
subscribes, decodes and prints, in at most 80 columns.

Parameters (besides the common ``qos_*``, see :mod:`bcg_nodes.nodes.common`):

``topics`` (string array, read-only, default ``['*']``)
    The topics to watch. ``'*'`` stands for every topic of a ``bcg_msgs`` type found in the
    graph (looked up every 0.5 s), ``/diagnostics`` and ``/clock``. Other entries name
    topics, of any type the project's typestore and rclpy both know; the bag-convention names
    (:mod:`bcg_nodes.bags`, also under a namespace) are subscribed at once, others when they
    appear in the graph.
``window_s`` (5.0 s)
    Sliding window of rates and latencies.
``refresh_s`` (1.0 s, steady time)
    Display period.
``json`` (false)
    One JSON line per refresh on stdout instead of the table.

Which graph: the monitor joins ``$ROS_DOMAIN_ID`` (a multi-process graph of ``bcg node``
processes), ``--domain N``, or with ``--run ID`` the DDS domain a run of the in-process graph
(``bcg replay``, a harness ``Graph``) took for itself (:mod:`bcg_nodes.domains`; the replay
names it on stderr), and ends when that run ends.

``--timeout S``: after S s of wall time the monitor prints one last refresh (the final state:
the table, or one JSON line with ``--json``), one line on stderr (``monitor: stopped by
--timeout S s``) and exits 4, as the other commands that wait on a live graph do.

Latency is *publication to receipt*: the middleware's source and receive timestamps of each
message (rclpy's message info, both on the system clock), so it is right whatever time base
the header stamps are on and whether or not ``use_sim_time`` is set (a simulated ``/clock``
ticks at 10 Hz: stamps against it read 0 or 100 ms in steps). Header stamp to receipt is
shown besides only while the stamps are live (within 10 s of the receive clock); stamps on a
bag's time base get one warning line saying how far behind the clock they are (the bag's
when ``/clock`` runs on the same time base). Rates, ages and STALE are on the receive clock
too. The node clock is not used for any statistic.

Decoding: subscriptions are ``raw=True`` and the CDR bytes are decoded with the rosbags
typestore of :mod:`bcg_msgs_py`. That gives the serialized size for the byte rate, one decode
path for every type (the same dataclasses the bag tools read), and is cheaper than rclpy's
own conversion: a 500-sample PressureChunk decodes in about 6 µs (rosbags, numpy views)
against 35 µs (``rclpy.serialization.deserialize_message``), measured here. The rclpy message
class is still imported: it provides the type support of the subscription.

QoS: ``self.qos()`` (depth ``qos_depth``). With ``qos_reliability`` ``reliable`` (the
default) a topic is subscribed reliable -- so that gaps and drops reported are the stream's,
not the monitor's -- unless one of its publishers is best effort (a reliable subscriber would
get nothing from it); then, as with ``qos_reliability`` ``best_effort``, it is subscribed best
effort, which connects to publishers of either kind. A topic switches to best effort when such
a publisher appears.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args

import bcg_msgs_py as bm
from bcg_nodes.domains import RunInfo, holder, runs
from bcg_nodes.monitoring import GraphMonitor, format_table, to_json_line
from bcg_nodes.nodes.common import OK, BcgNode, Param, finite_positive
from bcg_nodes.runtime import ensure_local_discovery, shutdown, to_json
from bcg_nodes.topics import CLOCK, DIAGNOSTICS, TOPIC_TYPES, message_class

__all__ = ['MonitorNode', 'main', 'monitor_main']

DIAGNOSTIC_ARRAY = TOPIC_TYPES[DIAGNOSTICS]
CLOCK_TYPE = TOPIC_TYPES[CLOCK]
_AUTO = {DIAGNOSTICS: DIAGNOSTIC_ARRAY, CLOCK: CLOCK_TYPE}
"""Topics of other types that ``'*'`` watches too."""
DISCOVERY_PERIOD_S = 0.5
"""How often the graph is searched for new topics and publishers (s, steady time)."""
RUN_CHECK_S = 0.5
"""With ``--run``: how often (s) the monitor checks that the run still lives."""
EXIT_INCOMPLETE = 4
"""``--timeout`` ended the monitor (the value of :data:`bcg_nodes.cli.common.EXIT_INCOMPLETE`,
which a node module does not import)."""

_CLEAR, _HOME, _EOL, _EOS = '\x1b[2J', '\x1b[H', '\x1b[K', '\x1b[J'


def _topic_list(value: Any) -> str | None:
    if isinstance(value, list) and value and all(isinstance(v, str) and v.strip() for v in value):
        return None
    return f"must be a non-empty list of topic names or '*', got {value!r}"


def _convention_type(topic: str) -> str | None:
    """The type a topic has by the bag convention (``/ns/bp/aortic`` too), else None."""
    for name, msgtype in TOPIC_TYPES.items():
        if topic == name or (name not in (DIAGNOSTICS, CLOCK) and topic.endswith(name)):
            return msgtype
    return None


class MonitorNode(BcgNode):
    """Watches topics and keeps their statistics; prints them every ``refresh_s``.

    Parameters
    ----------
    output : text stream, optional
        Where each refresh is written (``sys.stdout`` from :func:`monitor_main`): the table,
        refreshed in place with ANSI codes when the stream is a terminal, as plain text
        otherwise, or one JSON line when ``json`` is true. None (the default) prints nothing;
        :meth:`snapshot` still works.
    publish_status : bool
        Publish the monitor's own status on ``/diagnostics`` like every node (default). False
        when it watches a run's own domain (``--run``): it then only listens, so nothing of it
        reaches that run's recording.
    **kwargs
        Passed to :class:`~bcg_nodes.nodes.common.BcgNode` / :class:`rclpy.node.Node`.
    """

    def __init__(
        self, *, output: TextIO | None = None, publish_status: bool = True, **kwargs: Any
    ) -> None:
        self._publish_status = publish_status
        super().__init__(
            'monitor',
            (
                Param(
                    'topics',
                    ['*'],
                    "topics to watch; '*' = every topic of a bcg_msgs type "
                    'in the graph, and /diagnostics',
                    _topic_list,
                    read_only=True,
                ),
                Param(
                    'window_s', 5.0, 'sliding window of rates and latencies (s)', finite_positive
                ),
                Param('refresh_s', 1.0, 'display period (s, steady time)', finite_positive),
                Param('json', False, 'print one JSON line per refresh instead of the table'),
            ),
            **kwargs,
        )
        self._output = output
        self._tty = bool(output is not None and getattr(output, 'isatty', lambda: False)())
        self._first_frame = True
        self._store = bm.typestore()
        self.monitor = GraphMonitor(self.param('window_s'))
        """The statistics (:class:`bcg_nodes.monitoring.GraphMonitor`)."""
        self._subs: dict[str, tuple[Subscription, str]] = {}  # topic -> (subscription, qos)
        self._skipped: set[tuple[str, str]] = set()  # (topic, type) that cannot be watched
        entries = self.param('topics')
        self._auto = '*' in entries
        self._explicit = {self.resolve_topic_name(t) for t in entries if t != '*'}
        upfront = {DIAGNOSTICS} if self._auto else set()
        for topic in sorted(self._explicit | upfront):
            msgtype = _convention_type(topic)
            if msgtype:
                self._watch(topic, msgtype)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self._refresh_timer = self.create_timer(self.param('refresh_s'), self.refresh, clock=steady)
        self.discover()

    # -- subscriptions ---------------------------------------------------------------------

    def discover(self) -> None:
        """Subscribe to new matching topics; move topics with best-effort publishers to BE;
        tell the statistics each watched topic's publishers (a replaced one restarts it)."""
        for topic, types in self.get_topic_names_and_types():
            if self._auto and topic not in self._explicit:
                wanted = [t for t in types if t in bm.MSG_TYPES or _AUTO.get(topic) == t]
            elif topic in self._explicit:
                wanted = [t for t in types if t in self._store.types]
            else:
                continue
            if wanted:
                self._watch(topic, wanted[0])
        now = time.time_ns()
        for topic in self._subs:
            gids = [bytes(i.endpoint_gid) for i in self.get_publishers_info_by_topic(topic)]
            self.monitor.publishers(topic, now, gids)

    def _reliability(self, topic: str) -> str:
        if self.param('qos_reliability') == 'best_effort':
            return 'best_effort'
        for info in self.get_publishers_info_by_topic(topic):
            if info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT:
                return 'best_effort'
        return 'reliable'

    def _watch(self, topic: str, msgtype: str) -> None:
        """Subscribe to a topic (again, best effort, when a best-effort publisher appeared)."""
        current = self._subs.get(topic)
        if (topic, msgtype) in self._skipped or (current and current[1] == 'best_effort'):
            return
        qos_name = self._reliability(topic)
        if current and current[1] == qos_name:
            return
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self._skipped.add((topic, msgtype))
            self.get_logger().warning(f'not watching {topic}: no rclpy type {msgtype} ({exc})')
            return
        stats = self.monitor.topics.get(topic)
        if stats is not None and stats.msgtype != msgtype:
            self._skipped.add((topic, msgtype))
            self.get_logger().warning(
                f'not watching {topic} as {msgtype}: already watched as {stats.msgtype}'
            )
            return
        profile: QoSProfile = self.qos()
        if qos_name == 'best_effort':
            profile.reliability = ReliabilityPolicy.BEST_EFFORT
        if current:
            self.destroy_subscription(current[0])
        sub = self.create_subscription(  # a callback of 2 arguments: (message, message info)
            cls, topic, functools.partial(self._on_message, topic, msgtype), profile, raw=True
        )
        self._subs[topic] = (sub, qos_name)
        self.monitor.watch(topic, msgtype, chunks=msgtype in bm.CHUNK_TYPES, qos=qos_name)
        self.counters['subscriptions'] += 1
        self.set_health(OK, f'watching {len(self._subs)} topics')

    def _on_message(
        self, topic: str, msgtype: str, data: bytes, info: Mapping[str, int | None]
    ) -> None:
        """Account one message: ``info`` is rclpy's message info, its ``source_timestamp``
        (publication) and ``received_timestamp`` in ns of the system clock (0: not known)."""
        now = info.get('received_timestamp') or time.time_ns()
        sent = info.get('source_timestamp') or None
        self.counters['messages'] += 1
        try:
            msg = self._store.deserialize_cdr(data, msgtype)
        except Exception as exc:  # noqa: BLE001 - a bad message must not stop the monitor
            self.counters['messages_undecodable'] += 1
            self.get_logger().warning(
                f'{topic}: cannot decode {msgtype}: {exc}', throttle_duration_sec=5.0
            )
            return
        header = getattr(msg, 'header', None)
        stamp = bm.stamp_to_ns(header.stamp) if hasattr(header, 'stamp') else None
        if msgtype in bm.CHUNK_TYPES:
            self.monitor.add(
                topic,
                now,
                publish_ns=sent,
                stamp_ns=stamp,
                nbytes=len(data),
                first_sample_index=msg.first_sample_index,
                samples=len(getattr(msg, bm.chunk_signal_names(msgtype)[0])),
                sample_rate=msg.sample_rate,
            )
            return
        if msgtype == bm.BEAT_FEATURES:
            self.monitor.add_beat(topic, now, msg)  # first: it may restart the topic
        elif msgtype == bm.BP_ESTIMATE:
            self.monitor.add_estimate(topic, now, msg)
        self.monitor.add(topic, now, publish_ns=sent, stamp_ns=stamp, nbytes=len(data))
        if msgtype == DIAGNOSTIC_ARRAY:
            self.monitor.add_diagnostics(now, msg)
        elif msgtype == CLOCK_TYPE:
            self.monitor.add_clock(now, bm.stamp_to_ns(msg.clock))

    # -- output ----------------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The current statistics as plain data (see :meth:`GraphMonitor.snapshot`), now on
        the receive clock (the system clock); ``node`` names this node."""
        return {
            'node': self.get_fully_qualified_name(),
            **self.monitor.snapshot(time.time_ns()),
        }

    def refresh(self) -> None:
        """Write one refresh to ``output`` (nothing when it is None)."""
        if self._output is None:
            return
        snap = self.snapshot()
        if self.param('json'):
            text = to_json_line(snap) + '\n'
        elif self._tty:
            text = (
                (_CLEAR if self._first_frame else '')
                + _HOME
                + ''.join(line + _EOL + '\n' for line in format_table(snap).split('\n'))
                + _EOS
            )
            self._first_frame = False
        else:
            text = format_table(snap) + '\n\n'
        self._output.write(text)
        self._output.flush()

    # -- parameters and diagnostics ----------------------------------------------------------

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        """Apply a new ``window_s`` or ``refresh_s`` at once."""
        if 'window_s' in changed:
            self.monitor.window_s = float(changed['window_s'])
        if 'refresh_s' in changed:
            self.destroy_timer(self._refresh_timer)
            self._refresh_timer = self.create_timer(
                float(changed['refresh_s']),
                self.refresh,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )

    def publish_diagnostics(self) -> None:
        """Publish the monitor's status on /diagnostics, unless it only listens."""
        if self._publish_status:
            super().publish_diagnostics()

    def diagnostic_values(self) -> dict[str, str]:
        """The counters and the number of watched topics."""
        return {**super().diagnostic_values(), 'topics': str(len(self._subs))}


def monitor_main(
    argv: Sequence[str] | None = None, prog: str = 'python -m bcg_nodes.nodes.monitor'
) -> int:
    """Run the monitor until Ctrl-C (or ``--timeout``), printing to stdout; returns the exit
    code.

    ``argv`` are the arguments after the program name (``sys.argv[1:]`` when None): the
    monitor's own (``--json``, ``--timeout S`` ...) and ROS arguments after ``--ros-args``;
    ``prog`` names the program in usage and errors (``bcg monitor`` from the bcg CLI). Exit
    codes: 0 after Ctrl-C (or SIGTERM, a closed stdout, the end of the ``--run``); 1 no such
    run; 2 for wrong usage or a bad parameter value; 4 stopped by ``--timeout`` (after one
    last refresh and one line on stderr).
    """
    ensure_local_discovery()
    args = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=prog,
        description='Live view of the limb-bcg topics: rates, latency, gaps, last beat, '
        'node statuses.',
        epilog='ROS arguments follow --ros-args, e.g. -p window_s:=10.0 '
        '-p topics:="[\'/bp/aortic\']" -p qos_reliability:=best_effort',
    )
    parser.add_argument(
        '--json', action='store_true', help='one JSON line per refresh (same as -p json:=true)'
    )
    parser.add_argument(
        '--timeout',
        type=_positive_seconds,
        metavar='S',
        help='stop after S s of wall time: print the last refresh, one line on stderr, '
        'exit 4 (default: until Ctrl-C or the end of the --run)',
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        '--run',
        metavar='ID',
        help="watch the run ID (its DDS domain, as bcg replay names it) or 'latest'; "
        'the monitor ends with the run',
    )
    where.add_argument(
        '--runs', action='store_true', help='list the runs with a domain of their own, and exit'
    )
    where.add_argument(
        '--domain', type=int, metavar='N', help='watch DDS domain N (default: $ROS_DOMAIN_ID)'
    )
    opts = parser.parse_args(remove_ros_args(args))
    if opts.runs:
        return _list_runs(opts.json)
    watched = None
    if opts.run is not None:
        watched = _find_run(opts.run)
        if watched is None:
            print(
                f'monitor: error: no live run {opts.run!r} (bcg monitor --runs lists them)',
                file=sys.stderr,
            )
            return 1
        print(
            f'monitor: watching run {watched.domain_id} (pid {watched.pid}: {watched.command}) '
            f'on DDS domain {watched.domain_id}',
            file=sys.stderr,
            flush=True,
        )
    domain_id = watched.domain_id if watched is not None else opts.domain
    rclpy.init(args=args, domain_id=domain_id)
    node = None
    executor = SingleThreadedExecutor()
    deadline = None if opts.timeout is None else time.monotonic() + opts.timeout
    try:
        node = MonitorNode(
            output=sys.stdout,
            publish_status=watched is None,
            parameter_overrides=[Parameter('json', value=True)] if opts.json else None,
        )
        executor.add_node(node)
        while rclpy.ok() and (watched is None or _still_running(watched)):
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                node.refresh()  # the final state
                print(f'monitor: stopped by --timeout {opts.timeout:g} s', file=sys.stderr)
                return EXIT_INCOMPLETE
            executor.spin_once(timeout_sec=RUN_CHECK_S if left is None else min(RUN_CHECK_S, left))
        if watched is not None:
            print(f'monitor: run {watched.domain_id} ended', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BrokenPipeError:  # `... --json | head`
        sys.stderr.close()
    except (ValueError, ParameterException) as exc:  # a bad parameter value or type
        print(f'monitor: error: {str(exc).removeprefix("monitor: ")}', file=sys.stderr)
        return 2
    finally:
        shutdown(rclpy.utilities.get_default_context(), [node], executor)
    return 0


def _positive_seconds(text: str) -> float:
    """``--timeout S``: a finite number of seconds > 0 (else a usage error, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not 0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'must be a number of seconds > 0, got {text!r}')
    return value


def _list_runs(as_json: bool) -> int:
    """``--runs``: the live runs, one line each (or one JSON line), oldest first."""
    found = runs()
    if as_json:
        print(to_json([r.to_dict() for r in found]))
    elif not found:
        print('no runs with a DDS domain of their own')
    for r in [] if as_json else found:
        started = time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(r.started))
        print(f'run {r.domain_id:3d}  pid {r.pid:<7d} since {started}  {r.command}')
    return 0


def _find_run(run: str) -> RunInfo | None:
    """The live run ``run`` names: its domain number, or ``latest`` (started last)."""
    if run == 'latest':
        found = runs()
        return found[-1] if found else None
    return holder(int(run)) if run.isdigit() else None


def _still_running(run: RunInfo) -> bool:
    """The run still holds its domain (the same process: a later run may reuse the id)."""
    now = holder(run.domain_id)
    return now is not None and (now.pid, now.started) == (run.pid, run.started)


main = monitor_main
"""The console-script entry (``monitor`` in ros_ws/src/limb_bcg/setup.py), like the other nodes'."""

if __name__ == '__main__':
    sys.exit(monitor_main())
