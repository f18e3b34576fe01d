"""The ROS graph: ``bcg replay`` (the whole graph in one process), ``bcg node NAME`` (one
node as this process), ``bcg monitor`` (a live view) and ``bcg record`` (topics -> bag)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.cli.common import EXIT_INCOMPLETE, EXIT_OK, Subparsers, command, overwrite_option
from bcg_nodes.cli.features import print_summary
from bcg_nodes.harness import NODES
from bcg_nodes.runtime import to_json
from bcg_nodes.topics import BEATS, CHUNK_TOPICS, PRESSURE

__all__ = ['monitor', 'record', 'register']


def register(sub: Subparsers) -> None:
    """Add ``replay``, ``monitor``, ``record`` and ``node``."""
    p = command(
        sub,
        'replay',
        _replay,
        'run the whole graph in one process on a BP bag, record '
        'every topic, print the beat-feature summary',
    )
    p.add_argument('bag', type=Path, help='BP bag (rosbag2 directory or .mcap)')
    p.add_argument('--record', help='directory to record every topic into (OUT/bag)')
    overwrite_option(p)
    p.add_argument(
        '--rate',
        type=float,
        default=0.0,
        help='playback rate: 1.0 real time, 0 = as fast as the graph consumes (default)',
    )
    p.add_argument(
        '--chunk', type=int, default=0, help='re-chunk to this many samples (default: as recorded)'
    )
    p.add_argument('--topic', help='pressure topic in the bag (default: the only one)')
    p.add_argument('--json', action='store_true', help='the summary as JSON')
    p.add_argument('--png', help='figure of one beat (default with --record: OUT_DIR/beat.png)')
    p.add_argument(
        '--param',
        action='append',
        default=[],
        metavar='NODE.NAME=VALUE',
        help='a node parameter, e.g. body.m1=12.5 (repeatable; the value as YAML, as -p takes '
        'it; an unknown node or parameter is refused, naming the closest)',
    )
    p.add_argument(
        '--timeout',
        type=float,
        default=3600.0,
        help='give up after this many s: exit 4, the recording marked incomplete',
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        '--domain',
        type=int,
        metavar='N',
        help='run on DDS domain N, refused if another run holds it (default: a free domain '
        "of the run's own, 101-232; stderr names it: bcg monitor --run ID watches it)",
    )
    where.add_argument(
        '--shared-domain',
        action='store_true',
        help='run on $ROS_DOMAIN_ID (0 if unset) unchecked, beside whatever else is on it: '
        "another graph there mixes its messages into this run's",
    )

    p = command(
        sub,
        'monitor',
        monitor,
        'live view of the graph: rates, latency, gaps and '
        'drops, the last beat, node health (Ctrl-C stops)',
        passthrough=True,
    )
    p.add_argument(
        'args',
        nargs=argparse.REMAINDER,
        help='[--json] [--run ID|latest | --runs | --domain N] [--ros-args -p window_s:=5.0 ...]',
    )

    p = command(
        sub,
        'record',
        record,
        'record topics into an MCAP bag (crash-safe; Ctrl-C closes '
        'it): bcg record --out DIR [--topics T ...] [--regex R]',
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='recorder options (--help for them)')

    p = command(sub, 'node', _node, 'run one node of the graph as this process (Ctrl-C stops it)')
    p.add_argument('name', choices=list(NODES), help='node')
    p.add_argument(
        'ros_args',
        nargs=argparse.REMAINDER,
        help='--ros-args -p name:=value -r from:=to ... (ROS 2 syntax)',
    )


def monitor(argv: list[str]) -> int:
    """``bcg monitor [--json] [--run ID|latest | --runs | --domain N] [--ros-args ...]``."""
    from bcg_nodes.nodes.monitor import monitor_main

    return monitor_main(argv)


def record(argv: list[str]) -> int:
    """``bcg record --out DIR [--topics ...]`` (its own options)."""
    from bcg_nodes.nodes.recorder import record_main

    return record_main(argv)


def _node(args: argparse.Namespace) -> int:
    from bcg_nodes.harness import node_class
    from bcg_nodes.nodes.runner import run_node

    return run_node(node_class(args.name), args.ros_args)


def _replay(args: argparse.Namespace) -> int:
    from bcg_nodes.harness import PIPELINE

    info = bm.bag_info(args.bag)
    if info.incomplete:
        print(
            f'bcg replay: warning: {args.bag} is incomplete ({info.incomplete}); '
            'the replay is of the part it holds',
            file=sys.stderr,
        )
    pressure = [t for t in info.topics if t.msgtype == bm.PRESSURE_CHUNK]
    total = sum(t.count for t in pressure) or 1
    params: dict[str, dict[str, Any]] = {
        'bp_playback': {
            'bag': str(args.bag),
            'rate': args.rate,
            'chunk_size': args.chunk,
            **({'topic': args.topic} if args.topic else {}),
        }
    }
    for node, values in node_params(args.param).items():
        params.setdefault(node, {}).update(values)
    nodes = list(PIPELINE)
    recording = None
    if args.record:
        recording = Path(args.record) / 'bag'
        bm.check_output(recording, overwrite=args.overwrite, inputs=[args.bag])
        nodes.append('recorder')
        params['recorder'] = {'output': str(recording), 'overwrite': args.overwrite}
    lease, domain_id, announcement = _run_domain(args)
    try:
        return _replay_on(args, nodes, params, recording, total, domain_id, announcement)
    finally:
        if lease is not None:
            lease.release()


def node_params(pairs: list[str]) -> dict[str, dict[str, Any]]:
    """``NODE.NAME=VALUE`` strings -> {node: {name: value}}, each value read as YAML.

    Raises:
        ParameterError: a string is not ``NODE.NAME=VALUE``.
    """
    import yaml

    from bcg_nodes.core.errors import ParameterError

    out: dict[str, dict[str, Any]] = {}
    for pair in pairs:
        key, sep, text = pair.partition('=')
        node, dot, name = key.partition('.')
        if not (sep and dot and node and name):
            raise ParameterError(f'--param takes NODE.NAME=VALUE (e.g. body.m1=12.5), got {pair!r}')
        try:
            value = yaml.safe_load(text) if text.strip() else ''
        except yaml.YAMLError:
            value = text
        out.setdefault(node, {})[name] = value
    return out


def _run_domain(args: argparse.Namespace) -> tuple[Any, int, str]:
    """The replay's DDS domain, its lease (None with ``--shared-domain``) and the line that
    names it: ``--domain N``, else ``$ROS_DOMAIN_ID`` with ``--shared-domain``, else a free one
    of its own. The line goes to stderr once the graph is built (an unusable bag stays one
    line of error)."""
    from bcg_nodes import domains
    from bcg_nodes.core.errors import ParameterError

    if args.shared_domain:
        value = os.environ.get('ROS_DOMAIN_ID', '').strip() or '0'
        if not value.isdigit():
            raise ParameterError(f'ROS_DOMAIN_ID must be a domain number, got {value!r}')
        return (
            None,
            int(value),
            f'replay: DDS domain {value} (--shared-domain), shared with every process on it; '
            'another graph there mixes its messages into this run',
        )
    details = {'bag': str(args.bag), **({'record': str(args.record)} if args.record else {})}
    if args.domain is not None:
        lease = domains.claim(args.domain, details)
    else:
        lease = domains.allocate(details)
    return (
        lease,
        lease.domain_id,
        f"replay: DDS domain {lease.domain_id}, this run's own; watch this run: "
        f'bcg monitor --run {lease.domain_id}',
    )


def _replay_on(
    args: argparse.Namespace,
    nodes: list[str],
    params: dict[str, dict[str, Any]],
    recording: Path | None,
    total: int,
    domain_id: int,
    announcement: str,
) -> int:
    from bcg_nodes.core.stats import summarise_beats
    from bcg_nodes.harness import Graph

    png = Path(args.png) if args.png else recording.parent / 'beat.png' if recording else None
    if png is not None:
        bm.check_file_output(png, [args.bag])
    t0 = time.monotonic()
    with Graph(nodes, params, domain_id=domain_id) as graph:
        print(announcement, file=sys.stderr, flush=True)
        playback = graph.nodes['bp_playback']
        last = [0.0]

        def progress() -> bool:
            now = time.monotonic()
            if now - last[0] >= 1.0:
                last[0] = now
                done = playback.counters['chunks']
                print(
                    f'\rreplay: {done} chunks played ({done / total:.0%} of the bag), '
                    f'{len(graph.messages.get(BEATS, []))} beats, {now - t0:.0f} s',
                    end='',
                    file=sys.stderr,
                    flush=True,
                )
            return False

        try:
            result = graph.run(until=lambda: progress() or graph.ended(), timeout=args.timeout)
        except (TimeoutError, KeyboardInterrupt) as exc:
            print(file=sys.stderr)
            why = (
                f'stopped by --timeout {args.timeout:g} s'
                if isinstance(exc, TimeoutError)
                else 'interrupted (Ctrl-C)'
            )
            why += f' after {playback.counters["chunks"]} of {total} pressure chunks'
            kept = ''
            if recording is not None:
                recorder = graph.nodes['recorder']
                recorder.mark_incomplete(f'bcg replay {why}')
                recorder.finish()
                kept = (
                    f'; the new recording was discarded and the old {recording} kept'
                    if recorder.replaces_old
                    else f'; the recording {recording} is marked incomplete'
                )
            if isinstance(exc, KeyboardInterrupt):
                raise
            print(f'bcg replay: {why}{kept}', file=sys.stderr)
            return EXIT_INCOMPLETE
        if recording is not None:
            graph.nodes['recorder'].finish()
    print(file=sys.stderr)
    if png is not None and _replay_figure(result, png):
        print(f'wrote {png}')
    beats = result.messages.get(BEATS, [])
    summary = summarise_beats(beats)
    print(
        f'replayed {args.bag}: {playback.counters["samples"]} samples in '
        f'{playback.counters["chunks"]} chunks, {result.wall_s:.1f} s wall'
    )
    if recording is not None:
        rec = bm.bag_info(recording)
        print(f'recorded {recording}: {rec.message_count} messages on {len(rec.topics)} topics')
    if args.json:
        print(to_json({'summary': summary}))
    else:
        feats = argparse.Namespace(
            simulated=False,
            sample_rate=float(result.messages[PRESSURE][0].sample_rate),
            spans=[],
        )
        print_summary(Path(args.bag), feats, summary, 'limb BCG from the ROS graph')
    return EXIT_OK


def _replay_figure(result: Any, path: Path) -> Path | None:
    """Fig. 3-like PNG of the first valid beat, from the streams the graph published."""
    from bcg_nodes.core.pipeline import Simulation
    from bcg_nodes.plots import plot_beat

    streams = [result.chunks(t) for t in CHUNK_TOPICS]
    if any(len(s.segments) != 1 for s in streams):
        return None  # gaps: no single time base to draw on
    p, f, limb = (s.segments[0] for s in streams)
    n = min(p.n_samples, f.n_samples, limb.n_samples)
    beat = next((b for b in result.messages.get(BEATS, []) if b.valid), None)
    if beat is None or not (
        p.first_sample_index == f.first_sample_index == limb.first_sample_index
    ):
        return None
    nan = np.full(n, np.nan)
    sim = Simulation(
        p.sample_rate,
        *(p.signals[k][:n] for k in ('p0_inlet', 'p1_arch', 'p2_outlet')),
        f.signals['force'][:n],
        nan,
        nan,
        limb.signals['scale_displacement'][:n],
        limb.signals['wrist_displacement'][:n],
        limb.signals['wrist_acceleration'][:n],
    )
    onset = beat.onset_time * p.sample_rate - p.first_sample_index
    return plot_beat(
        sim,
        onset,
        onset + beat.duration * p.sample_rate,
        path,
        record=beat,
        title=f'beat {beat.beat_index}, from the ROS graph',
    )
