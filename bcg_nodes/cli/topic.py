"""What ``ros2 topic`` would do here, on a live graph: ``bcg topic list / echo / hz``.

Which graph: ``$ROS_DOMAIN_ID``, ``--domain N``, or ``--run ID|latest`` (the domain of a run
of its own, as ``bcg monitor --run`` joins it; the command ends when the run ends). The
probe only listens (:mod:`bcg_nodes.topic_tools`). ``echo`` prints a message as ``bcg echo``
prints it from a bag; ``hz`` reports messages/s (and samples/s of chunk topics) with the
min / max / std of the period over the last ``--window`` messages, once a second.
``--json``: JSON only on stdout. ``--timeout S``: the command stops after S s with exit 4
and one line on stderr (what was printed stays the partial result). Ctrl-C: exit 0.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from typing import Any

from bcg_nodes.cli.common import EXIT_INCOMPLETE, EXIT_OK, Subparsers, command, join_options
from bcg_nodes.runtime import to_json

__all__ = ['register']

REPORT_S = 1.0
"""``hz``: seconds between reports (steady time)."""


def register(sub: Subparsers) -> None:
    """Add ``topic list``, ``topic echo`` and ``topic hz``."""
    topic = sub.add_parser(
        'topic', help='live topics: list, echo, hz', description='live topics: list, echo, hz'
    )
    tools = topic.add_subparsers(dest='tool', required=True, metavar='TOOL')
    p = command(tools, 'list', _list, 'list the topics of the live graph')
    p.add_argument('-t', '--show-types', action='store_true', help='show each topic type')
    p.add_argument('--json', action='store_true', help='one JSON object instead of lines')
    join_options(p)

    p = command(tools, 'echo', _echo, 'print the messages of a live topic (as bcg echo does)')
    p.add_argument('topic', help='full topic name, e.g. /bp/aortic')
    p.add_argument('--json', action='store_true', help='one JSON line per message')
    p.add_argument('--full', action='store_true', help='print whole arrays, not summaries')
    p.add_argument('--count', type=_positive_int, metavar='N', help='stop after N messages')
    _timeout(p)
    join_options(p)

    p = command(tools, 'hz', _hz, 'report the rate of a live topic (messages/s, samples/s)')
    p.add_argument('topic', help='full topic name, e.g. /bp/aortic')
    p.add_argument(
        '--window',
        type=_positive_int,
        default=10_000,
        metavar='N',
        help='messages the rate is over (default: %(default)s)',
    )
    p.add_argument('--json', action='store_true', help='one JSON line per report')
    _timeout(p)
    join_options(p)


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be at least 1, got {value}')
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'must be a number of seconds > 0, got {text}')
    return value


def _timeout(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        '--timeout',
        type=_positive_float,
        metavar='S',
        help='stop after S seconds (exit 4, one line on stderr)',
    )


def _on_graph(args: argparse.Namespace, job: Callable[[Any, Any], int]) -> int:
    """Join the graph ``args`` name, run ``job(probe, run)``; Ctrl-C ends it with exit 0."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from bcg_nodes.runtime import shutdown
    from bcg_nodes.topic_tools import TopicProbe, join

    domain_id, run = join(args.domain, args.run_id)
    if run is not None:
        print(
            f'topic: joining run {run.domain_id} (pid {run.pid}: {run.command}) '
            f'on DDS domain {run.domain_id}',
            file=sys.stderr,
            flush=True,
        )
    rclpy.init(domain_id=domain_id)
    probe = None
    try:
        probe = TopicProbe()
        return job(probe, run)
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C, SIGTERM: the normal stop
        return EXIT_OK
    finally:
        shutdown(rclpy.utilities.get_default_context(), [probe])


def _list(args: argparse.Namespace) -> int:
    def job(probe: Any, run: Any) -> int:
        found = probe.topics()
        if args.json:
            print(to_json({'topics': [{'topic': t, 'types': types} for t, types in found]}))
        for topic, types in [] if args.json else found:
            print(f'{topic} [{", ".join(types)}]' if args.show_types else topic)
        return EXIT_OK

    return _on_graph(args, job)


def _until(
    probe: Any, run: Any, timeout: float | None, done: Callable[[], bool], tick: Callable | None
) -> str:
    """Spin ``probe`` until ``done()`` (``'done'``), the run ends (``'ended'``) or
    ``timeout`` s pass (``'timeout'``); ``tick()`` every :data:`REPORT_S`."""
    import rclpy

    from bcg_nodes.topic_tools import still_running

    start = time.monotonic()
    next_tick = start + REPORT_S
    while not done():
        now = time.monotonic()
        if timeout is not None and now - start >= timeout:
            return 'timeout'
        if not still_running(run):
            return 'ended'
        if tick is not None and now >= next_tick:
            tick()
            next_tick = now + REPORT_S
        rclpy.spin_once(probe, timeout_sec=0.05)
    return 'done'


def _topic_type(probe: Any, args: argparse.Namespace, what: str) -> str | None:
    msgtype = probe.wait_for_type(args.topic, args.timeout)
    if msgtype is None:
        print(
            f'bcg topic {what}: no topic {args.topic} in the graph within {args.timeout:g} s',
            file=sys.stderr,
        )
    return msgtype


def _echo(args: argparse.Namespace) -> int:
    from bcg_nodes.echo import echo_record, echo_text

    def job(probe: Any, run: Any) -> int:
        started = time.monotonic()
        msgtype = _topic_type(probe, args, 'echo')
        if msgtype is None:
            return EXIT_INCOMPLETE
        printed = [0]

        def on_message(msg: Any, nbytes: int) -> None:
            if args.count is not None and printed[0] >= args.count:
                return
            now = probe.get_clock().now().nanoseconds
            record = echo_record(args.topic, msgtype, now, msg, full=args.full)
            print(echo_text(record, as_json=args.json), flush=True)
            printed[0] += 1

        probe.subscribe(args.topic, msgtype, on_message)
        left = None if args.timeout is None else args.timeout - (time.monotonic() - started)
        end = _until(
            probe, run, left, lambda: args.count is not None and printed[0] >= args.count, None
        )
        return _ending('echo', args, end, printed[0], 'messages')

    return _on_graph(args, job)


def _ending(what: str, args: argparse.Namespace, end: str, received: int, unit: str) -> int:
    """The exit code, and one line on stderr unless the job finished."""
    if end == 'ended':
        print(f'bcg topic {what}: the run ended', file=sys.stderr)
        return EXIT_OK
    if end == 'timeout':
        got = f'no message on {args.topic}' if not received else f'{received} {unit}'
        print(
            f'bcg topic {what}: stopped by --timeout {args.timeout:g} s after {got}',
            file=sys.stderr,
        )
        return EXIT_INCOMPLETE
    return EXIT_OK


def _hz(args: argparse.Namespace) -> int:
    import bcg_msgs_py as bm
    from bcg_nodes.topic_tools import PeriodStats

    def job(probe: Any, run: Any) -> int:
        started = time.monotonic()
        stats = PeriodStats(args.window)
        msgtype = _topic_type(probe, args, 'hz')
        if msgtype is None:
            return EXIT_INCOMPLETE
        chunks = msgtype in bm.CHUNK_TYPES
        field = bm.chunk_signal_names(msgtype)[0] if chunks else ''

        def on_message(msg: Any, nbytes: int) -> None:
            stats.add(time.monotonic_ns(), len(getattr(msg, field)) if chunks else 0)

        def report(final: bool = False) -> None:
            summary = stats.summary(chunks)
            if summary['window'] < 2 and not final:
                return
            if args.json:
                print(to_json({'topic': args.topic, 'type': msgtype, **summary}), flush=True)
            else:
                print(_hz_text(args.topic, summary), flush=True)

        probe.subscribe(args.topic, msgtype, on_message)
        left = None if args.timeout is None else args.timeout - (time.monotonic() - started)
        end = _until(probe, run, left, lambda: False, report)
        if stats.messages:
            report(final=True)
        return _ending('hz', args, end, stats.messages, 'messages')

    return _on_graph(args, job)


def _hz_text(topic: str, s: dict[str, Any]) -> str:
    """``ros2 topic hz``'s two lines, periods in ms."""
    samples = '' if s['samples_per_s'] is None else f', {s["samples_per_s"]:.1f} samples/s'
    return (
        f'{topic}: average rate {s["rate_hz"]:.3f} msg/s{samples}\n'
        f'  period min {s["period_min_s"] * 1e3:.3f} ms  max {s["period_max_s"] * 1e3:.3f} ms'
        f'  std {s["period_std_s"] * 1e3:.3f} ms  window {s["window"]}'
    )
