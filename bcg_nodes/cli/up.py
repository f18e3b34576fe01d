"""``bcg up [BAG]``: the graph as one process per node, as a launch file would start it.

The same nodes as ``bcg replay`` (``aorta``, ``body``, ``wave_analysis``, with a BAG the
``bp_playback``, with ``--record OUT_DIR`` a recorder writing ``OUT_DIR/bag``), each a
``bcg node NAME`` process (the recorder ``bcg record``), on a DDS domain of the run's own by
default (:mod:`bcg_nodes.domains`; ``--domain N``, ``--shared-domain``), discovery on
loopback. stderr gets one line per process started (pid, node) and how to watch the run
(``bcg monitor --run ID``; ``bcg param ... --run ID`` sets its parameters). The playback
starts once the other nodes' subscriptions are in the graph. With a BAG, ``bcg up`` ends when
the bag is played and its end has reached ``wave_analysis`` (not with ``--loop``); without
one it runs until stopped.

Stopping (the end, Ctrl-C, SIGTERM, ``--timeout``, a child that died) is in order: the
playback (it ends the stream), the end of the stream through the graph (at most
:data:`END_WAIT_S`), the recorder (it takes the streams' end markers and closes a complete,
readable bag), then the rest; each child gets SIGINT, a deadline, then SIGKILL. A run that
ends before its end (any exit code but 0) first sets the recorder's ``incomplete_reason``
(its parameter service): the bag closes marked incomplete, saying why (``bcg info``), or,
with ``--overwrite``, is dropped and the old one kept. A ``bcg up`` killed outright leaves
each child to stop by itself (``bcg record`` too, its bag marked so). Exit codes:
0 the bag played (or, without a BAG or with ``--loop``, stopped by Ctrl-C/SIGTERM); 1 a node
died (the line names it and its exit code) or an input is unusable; 4 ``--timeout``; 130
Ctrl-C before the bag's end.
"""

from __future__ import annotations

import argparse
import difflib
import functools
import json
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_INCOMPLETE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    Subparsers,
    command,
    node_param_option,
    overwrite_option,
    run_domain_options,
)
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.topics import BEATS, FORCE, FORCE_ASCENDING, FORCE_DESCENDING, LIMB, PRESSURE
from bcg_nodes.topics import namespaced as under

__all__ = ['register']

PROCESS_NODES = ('aorta', 'body', 'wave_analysis')
"""The pipeline nodes started before the playback, upstream first."""
STARTUP_S = 60.0
"""At most this long (s) for the nodes' subscriptions to appear in the graph."""
END_WAIT_S = 15.0
"""Stopping: at most this long (s) for the end of the stream to reach ``wave_analysis``."""
STOP_S = 20.0
"""Stopping: each child's deadline (s) after its SIGINT, before SIGKILL."""
MARK_S = 10.0
"""Stopping before the end: at most this long (s) to tell the recorder (its parameter)."""


def register(sub: Subparsers) -> None:
    """Add ``up``."""
    p = command(
        sub,
        'up',
        _up,
        'start the graph as one process per node (bcg node ...) on a DDS domain of its own; '
        'ends when BAG is played, Ctrl-C stops every node cleanly',
    )
    p.add_argument('bag', nargs='?', type=Path, help='BP bag to play (default: no playback)')
    p.add_argument('--record', metavar='OUT_DIR', help='record every topic into OUT_DIR/bag')
    overwrite_option(p)
    p.add_argument(
        '--rate',
        type=float,
        default=0.0,
        help='playback rate: 1.0 real time, 0 = as fast as the graph consumes (default)',
    )
    p.add_argument('--loop', action='store_true', help='play the bag again and again')
    p.add_argument(
        '--namespace',
        metavar='NS',
        help="a subject's graph: nodes and topics under /NS (the bag's /NS/bp/aortic if it "
        'has one)',
    )
    node_param_option(p)
    p.add_argument(
        '--timeout',
        type=float,
        metavar='S',
        help='stop every node after S s: exit 4 (default: no limit)',
    )
    run_domain_options(p)


def _ros_params(pairs: list[str], nodes: list[str]) -> dict[str, list[str]]:
    """``--param NODE.NAME=VALUE`` -> ``-p NAME:=VALUE`` arguments by node.

    Raises:
        ParameterError: not NODE.NAME=VALUE, or a node not in this graph (closest named).
    """
    from bcg_nodes.cli.graph import node_params

    node_params(pairs)  # the form checked, as bcg replay checks it
    out: dict[str, list[str]] = {}
    for pair in pairs:
        key, _, text = pair.partition('=')
        node, _, name = key.partition('.')
        if node not in nodes:
            close = difflib.get_close_matches(node, nodes, n=1)
            hint = f' (did you mean {close[0]}?)' if close else ''
            raise ParameterError(
                f'--param {pair}: no node {node} in this graph{hint}; its nodes: {", ".join(nodes)}'
            )
        out.setdefault(node, []).extend(['-p', f'{name}:={text}'])
    return out


def _up(args: argparse.Namespace) -> int:
    from bcg_nodes.cli.graph import run_domain

    recording = Path(args.record) / 'bag' if args.record else None
    nodes = [*PROCESS_NODES, *(['bp_playback'] if args.bag else [])]
    params = _ros_params(args.param, [*nodes, *(['recorder'] if recording else [])])
    if 'recorder' in params:
        raise ParameterError('--param recorder.*: the recorder takes --record and --overwrite')
    topic = None
    if args.bag is not None:
        info = bm.bag_info(args.bag)
        if info.incomplete:
            print(f'bcg up: warning: {args.bag} is incomplete ({info.incomplete})', file=sys.stderr)
        if args.namespace and any(t.name == under(args.namespace, PRESSURE) for t in info.topics):
            topic = under(args.namespace, PRESSURE)
    if recording is not None:
        bm.check_output(recording, overwrite=args.overwrite, inputs=[args.bag] if args.bag else [])
    where = argparse.Namespace(
        shared_domain=args.shared_domain,
        domain=args.domain,
        bag=args.bag or 'none (bcg up without a bag)',
        record=args.record,
    )
    lease, domain_id, announcement = run_domain(where, 'up')
    try:
        join = f'--run {domain_id}' if lease else f'--domain {domain_id}'
        body = under(args.namespace or '', '/body')
        watch_line = f'bcg monitor {join}; its parameters: bcg param list {body} {join}'
        print(announcement, file=sys.stderr, flush=True)
        return _run(args, nodes, params, recording, topic, domain_id, watch_line)
    finally:
        if lease is not None:
            lease.release()


def _terminated(signum: int, frame: Any) -> None:
    """SIGTERM stops ``bcg up`` as Ctrl-C does."""
    raise KeyboardInterrupt


def _run(
    args: argparse.Namespace,
    nodes: list[str],
    params: dict[str, list[str]],
    recording: Path | None,
    topic: str | None,
    domain_id: int,
    watch_line: str,
) -> int:
    from bcg_nodes import domains
    from bcg_nodes.launch import GraphWatch, Processes, node_command

    ns = args.namespace.strip('/') if args.namespace else ''
    rules = ['-r', f'__ns:=/{ns}'] if ns else []
    for t in (PRESSURE, FORCE, FORCE_ASCENDING, FORCE_DESCENDING, LIMB, BEATS):
        rules += ['-r', f'{t}:={under(ns, t)}'] if ns else []
    env = {'ROS_DOMAIN_ID': str(domain_id), domains.RUN_DOMAIN_ENV: str(domain_id)}
    procs = Processes(env)
    old_term = signal.signal(signal.SIGTERM, _terminated)
    watch: GraphWatch | None = None
    t0 = time.monotonic()
    rec = recording is not None
    replacing = rec and recording.exists()

    def stop(code: int, why: str = '') -> int:
        """:func:`_stop`; with ``why`` (the run ends before its end) the recording is
        marked incomplete first."""
        mark = None
        if why and recording is not None:
            mark = functools.partial(_mark_incomplete, procs, domain_id, recording, why, replacing)
        return _stop(procs, watch, ns, code, mark)

    try:
        if recording is not None:
            argv = ['record', '--out', str(recording), '--discovery-period', '0.2']
            _started(procs.start('recorder', argv + (['--overwrite'] if args.overwrite else [])))
        for name in PROCESS_NODES:
            _started(procs.start(name, node_command(name, rules + params.get(name, []))))
        watch = GraphWatch(domain_id)
        need = {FORCE: 2 + rec, LIMB: 1 + rec, PRESSURE: 2}
        need.update({t: 1 for t in (FORCE_ASCENDING, FORCE_DESCENDING, BEATS) if rec})
        ready = watch.spin(
            STARTUP_S,
            until=lambda: (
                bool(procs.exited())
                or all(watch.subscribers(under(ns, t)) >= n for t, n in need.items())
            ),
        )
        if not procs.exited() and not ready:
            print(
                f'bcg up: the nodes did not connect within {STARTUP_S:g} s; stopping',
                file=sys.stderr,
            )
            return stop(
                EXIT_BAD_INPUT, f'bcg up stopped: the nodes did not connect within {STARTUP_S:g} s'
            )
        if args.bag is not None and not procs.exited():
            play = [
                *('-p', f'bag:={args.bag}', '-p', f'rate:={float(args.rate)!r}'),
                *('-p', f'loop:={str(args.loop).lower()}'),
                *('-p', f'wait_for_subscribers:={2 + rec}'),
                *(('-p', f'pace_topics:=[{under(ns, LIMB)}]') if args.rate == 0 else ()),
                *(('-p', f'topic:={topic}') if topic else ()),
            ]
            _started(
                procs.start(
                    'bp_playback',
                    node_command('bp_playback', rules + play + params.get('bp_playback', [])),
                )
            )
        print(f'up: running; watch it: {watch_line}', file=sys.stderr, flush=True)
        while True:
            watch.spin(0.2)
            for child in procs.exited():
                if child.name == 'bp_playback' and child.proc.returncode == 0:
                    print(f'up: {args.bag} played; stopping the graph', file=sys.stderr)
                    return stop(EXIT_OK)
                died = f'node {child.name} (pid {child.pid}) exited with code '
                died += str(child.proc.returncode)
                code = stop(EXIT_BAD_INPUT, f'bcg up stopped: {died}')
                print(f'bcg up: {died}; stopped the others', file=sys.stderr)
                return code
            if args.timeout is not None and time.monotonic() - t0 >= args.timeout:
                code = stop(EXIT_INCOMPLETE, f'bcg up stopped by --timeout {args.timeout:g} s')
                print(f'bcg up: stopped by --timeout {args.timeout:g} s', file=sys.stderr)
                return code
    except KeyboardInterrupt:
        ran_to_end = args.bag is None or args.loop
        why = f'bcg up interrupted (Ctrl-C/SIGTERM) before the end of {args.bag}'
        code = stop(EXIT_OK, '') if ran_to_end else stop(EXIT_INTERRUPTED, why)
        print(
            'bcg up: stopped (Ctrl-C/SIGTERM); every node ended'
            + ('' if ran_to_end else f' before the end of {args.bag}'),
            file=sys.stderr,
        )
        return code
    finally:
        procs.stop(timeout=STOP_S)  # whatever is left (an error above)
        if watch is not None:
            watch.close()
        signal.signal(signal.SIGTERM, old_term)


def _started(child: Any) -> None:
    print(f'up: pid {child.pid:<7d} {child.name}', file=sys.stderr, flush=True)


def _stop(
    procs: Any, watch: Any, ns: str, code: int, mark: Callable[[], None] | None = None
) -> int:
    """Stop the children in order (see the module docstring), calling ``mark`` before the
    recorder is stopped; returns ``code``. A second Ctrl-C meanwhile still ends every child
    (``finally`` in :func:`_run`)."""
    running = {c.name for c in procs.running()}
    played = any(c.name == 'bp_playback' for c in procs.children)
    if 'bp_playback' in running:
        procs.stop(['bp_playback'], timeout=STOP_S)
    if played and watch is not None and 'wave_analysis' in running:
        wave = under(ns, '/wave_analysis')
        watch.spin(END_WAIT_S, until=lambda: watch.counter(wave, 'ends_of_stream') >= 1)
    if mark is not None:
        mark()
    procs.stop(['recorder'], timeout=STOP_S)
    procs.stop(timeout=STOP_S)
    return code


def _mark_incomplete(
    procs: Any, domain_id: int, recording: Path, why: str, replacing: bool
) -> None:
    """The run ends before its end: set the recorder's ``incomplete_reason`` to ``why`` (its
    parameter service; at most :data:`MARK_S`), so that it closes the bag marked incomplete
    (the end markers cannot tell: a playback stopped early ends its stream too); one line
    says so."""
    from bcg_nodes.core.errors import LimbBcgError
    from bcg_nodes.params_client import ParamClient

    if not any(c.name == 'recorder' for c in procs.running()):
        return  # it died: its bag is left unclosed (bcg bag repair)
    try:
        with ParamClient(domain_id, timeout=MARK_S) as client:
            client.set('/recorder', 'incomplete_reason', json.dumps(why))
    except (LimbBcgError, TimeoutError) as exc:
        print(
            f'bcg up: warning: could not mark {recording} incomplete ({exc}); it will read '
            'as complete',
            file=sys.stderr,
        )
        return
    if replacing:
        print(
            f'up: the new recording is incomplete ({why}): dropped, the old {recording} kept',
            file=sys.stderr,
        )
    else:
        print(f'up: the recording {recording} closes marked incomplete: {why}', file=sys.stderr)
