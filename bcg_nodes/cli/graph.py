"""The ROS graph: ``bcg replay`` (the whole graph in one process), ``bcg node NAME`` (one
node as this process), ``bcg monitor`` (a live view) and ``bcg record`` (topics -> bag)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.cli.common import (
    EXIT_INCOMPLETE,
    EXIT_OK,
    EXIT_USAGE,
    Subparsers,
    command,
    node_param_option,
    overwrite_option,
    run_domain_options,
)
from bcg_nodes.cli.features import print_summary
from bcg_nodes.harness import NODES
from bcg_nodes.runtime import to_json
from bcg_nodes.topics import (
    BEATS,
    BP_ESTIMATE,
    CHUNK_TOPICS,
    FORCE,
    LIMB,
    MEASURED_BEATS,
    MEASURED_BP_ESTIMATE,
    MEASURED_ECG,
    MEASURED_ENSEMBLE,
    MEASURED_SCALE,
    MEASURED_WRIST,
    PRESSURE,
    namespaced,
)

__all__ = ['DEFAULT_CLOCK_HZ', 'monitor', 'record', 'register', 'run_domain']

DEFAULT_CLOCK_HZ = 40.0
"""``bcg replay --clock`` without a rate: /clock at 40 Hz, as ``ros2 bag play --clock``."""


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
    overwrite_option(p, 'recording or figure')
    p.add_argument(
        '--rate',
        type=float,
        default=0.0,
        help='playback rate: 1.0 real time, any factor, 0 = as fast as the graph consumes '
        '(default 0, unlike ros2 bag play, whose default is 1.0; nothing is dropped)',
    )
    p.add_argument(
        '--start-offset',
        type=float,
        default=0.0,
        metavar='S',
        help="skip the first S s of the bag's data (as ros2 bag play --start-offset)",
    )
    p.add_argument(
        '--duration',
        type=float,
        default=0.0,
        metavar='S',
        help='play only S s of data from the start offset (default: to the end)',
    )
    p.add_argument(
        '--loop',
        action='store_true',
        help='play the bag again and again (sample indices and stamps going on) until '
        'Ctrl-C or --timeout, then print the summary of what was played, marked partial',
    )
    p.add_argument(
        '--clock',
        type=float,
        nargs='?',
        const=DEFAULT_CLOCK_HZ,
        metavar='HZ',
        help=f'publish /clock at HZ (Hz of wall time; {DEFAULT_CLOCK_HZ:g} when HZ is not '
        'given, as ros2 bag play --clock; without --clock: once per chunk, at its stamp)',
    )
    p.add_argument(
        '--chunk', type=int, default=0, help='re-chunk to this many samples (default: as recorded)'
    )
    subject = p.add_mutually_exclusive_group()
    subject.add_argument(
        '--namespace',
        default='',
        metavar='NS',
        help='subject namespace: plays NS/bp/aortic, e.g. subject_03',
    )
    subject.add_argument(
        '--topic', help='pressure topic in the bag, in full (default: the only one)'
    )
    p.add_argument(
        '--measured',
        action='store_true',
        help="a measured recording's /measured/* streams too, played beside its BP into the "
        'measured_analysis node (/measured/beats, /measured/ensemble), the model beside it',
    )
    estimate = p.add_argument_group('BP-feature estimates (issue 17; docs/bp_estimation.md)')
    estimate.add_argument(
        '--estimate',
        action='store_true',
        help=f'the bp_estimator node on the beats too ({BP_ESTIMATE}; with --measured a second '
        f'on the measured beats, {MEASURED_BP_ESTIMATE}): recorded, summarised, plotted',
    )
    estimate.add_argument(
        '--estimator',
        choices=('ridge', 'model'),
        help='ridge (data-driven, the default) or model (model-based inversion)',
    )
    estimate.add_argument(
        '--sensor', choices=('scale', 'wrist', 'both'), help='the BCG read (default: wrist)'
    )
    estimate.add_argument(
        '--reading',
        action='append',
        default=[],
        metavar='TEXT',
        help="a calibration reading, e.g. 't=30,sbp=120,dbp=80,unit=mmHg' or 't=30,pwv=7.5' "
        '(t: s on the beats clock); repeatable',
    )
    p.add_argument(
        '--json',
        action='store_true',
        help='one JSON object on stdout: summary, what was played and recorded, complete',
    )
    p.add_argument(
        '--png',
        help='figure of one beat (default with --record: OUT_DIR/beat.png; with --estimate '
        'the estimates beside it, OUT_DIR/bp_estimate.png)',
    )
    node_param_option(p)
    p.add_argument(
        '--timeout',
        type=float,
        default=3600.0,
        metavar='S',
        help='stop after S s of wall time: exit 4, the summary of what was played (partial), '
        'the recording marked incomplete (default: %(default)g)',
    )
    run_domain_options(p)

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
        help='[--json] [--timeout S] [--run ID|latest | --runs | --domain N] '
        '[--ros-args -p window_s:=5.0 ...]',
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

    p = command(
        sub,
        'node',
        node,
        'run one node of the graph as this process (Ctrl-C stops it); bcg node NAME --help: '
        'its parameters; bcg node: the nodes',
        passthrough=True,
    )
    p.add_argument(
        'args',
        nargs=argparse.REMAINDER,
        help=f'NAME ({", ".join(NODES)}) [--help] [--ros-args -p name:=value -r from:=to ...]',
    )


def monitor(argv: list[str]) -> int:
    """``bcg monitor [--json] [--timeout S] [--run ID|latest | --runs | --domain N]
    [--ros-args ...]``."""
    from bcg_nodes.nodes.monitor import monitor_main

    return monitor_main(argv, prog='bcg monitor')


def record(argv: list[str]) -> int:
    """``bcg record --out DIR [--topics ...]`` (its own options)."""
    from bcg_nodes.nodes.recorder import record_main

    return record_main(argv)


def node(argv: list[str]) -> int:
    """``bcg node NAME [--help] [--ros-args ...]``; ``bcg node`` (or ``--help``) lists the
    nodes. An unknown NAME is a usage error (exit 2) naming the closest node."""
    import difflib

    from bcg_nodes.harness import node_class
    from bcg_nodes.nodes.runner import node_help, node_summary, run_node

    helps = ('-h', '--help')
    if not argv or argv[0] in helps:
        print('usage: bcg node NAME [--help] [--ros-args -p NAME:=VALUE ...]\n\nnodes:')
        for name in NODES:
            print(f'  {name:14s} {node_summary(node_class(name))}')
        print('\nbcg node NAME --help: its parameters (defaults, units, descriptions)')
        return EXIT_OK
    name, rest = argv[0], argv[1:]
    if name not in NODES:
        close = difflib.get_close_matches(name, list(NODES), n=1)
        hint = f' (did you mean {close[0]}?)' if close else ''
        print(
            f'bcg node: error: unknown node {name!r}{hint}; nodes: {", ".join(NODES)}',
            file=sys.stderr,
        )
        return EXIT_USAGE
    own = rest[: rest.index('--ros-args')] if '--ros-args' in rest else rest
    if any(a in helps for a in own):
        print(node_help(name, node_class(name)))
        return EXIT_OK
    if own:
        print(
            f'bcg node {name}: error: unrecognized arguments {" ".join(own)} (ROS arguments '
            'follow --ros-args; --help lists the parameters)',
            file=sys.stderr,
        )
        return EXIT_USAGE
    return run_node(node_class(name), rest)


def _replay(args: argparse.Namespace) -> int:
    from bcg_nodes.harness import PIPELINE

    info = bm.bag_info(args.bag)
    if info.incomplete:
        print(
            f'bcg replay: warning: {args.bag} is incomplete ({info.incomplete}); '
            'the replay is of the part it holds',
            file=sys.stderr,
        )
    topic = args.topic or (namespaced(args.namespace, PRESSURE) if args.namespace else None)
    pressure = [
        t for t in info.topics if t.msgtype == bm.PRESSURE_CHUNK and topic in (None, t.topic)
    ]
    total = _chunks_to_play(sum(t.count for t in pressure), info.duration_s, args)
    params: dict[str, dict[str, Any]] = {
        'bp_playback': {
            'bag': str(args.bag),
            'rate': args.rate,
            'chunk_size': args.chunk,
            'start_offset_s': args.start_offset,
            'duration_s': args.duration,
            'loop': args.loop,
            **({'clock_rate_hz': args.clock} if args.clock is not None else {}),
            **({'topic': topic} if topic else {}),
        }
    }
    for node, values in node_params(args.param).items():
        params.setdefault(node, {}).update(values)
    nodes = list(PIPELINE)
    if args.measured:
        nodes.append('measured_analysis')
        _measured_params(args, info, topic or PRESSURE, params)
    if not args.estimate and (args.reading or args.estimator or args.sensor):
        given = '--reading' if args.reading else '--estimator' if args.estimator else '--sensor'
        print(f'bcg replay: error: {given} needs --estimate', file=sys.stderr)
        return EXIT_USAGE
    if args.estimate:
        nodes += _estimate_params(args, params)
    recording = None
    if args.record:
        recording = Path(args.record) / 'bag'
        bm.check_output(recording, overwrite=args.overwrite, inputs=[args.bag])
        nodes.append('recorder')
        params['recorder'] = {'output': str(recording), 'overwrite': args.overwrite}
    lease, domain_id, announcement = run_domain(args, 'replay')
    try:
        return _replay_on(args, nodes, params, recording, total, domain_id, announcement)
    finally:
        if lease is not None:
            lease.release()


_MEASURED_STREAMS = {
    MEASURED_ECG: ('ecg', 'ecg_topic'),
    MEASURED_SCALE: ('scale', 'scale_topic'),
    MEASURED_WRIST: ('wrist', 'wrist_topic'),
}


def _measured_params(
    args: argparse.Namespace, info: Any, pressure_topic: str, params: dict[str, dict[str, Any]]
) -> None:
    """``--measured``: the bag's measured streams (under the pressure topic's namespace)
    played beside the pressure, and the measured_analysis node's parameters for them."""
    from bcg_nodes.core.errors import InputError

    prefix = pressure_topic[: -len(PRESSURE)] if pressure_topic.endswith(PRESSURE) else ''
    held = {t.topic for t in info.topics if t.msgtype == bm.SIGNAL_CHUNK}
    found = {t: _MEASURED_STREAMS[t] for t in _MEASURED_STREAMS if prefix + t in held}
    if not any(s in ('scale', 'wrist') for s, _ in found.values()):
        listing = ', '.join(sorted(held)) or 'none'
        raise InputError(
            f'--measured: {args.bag} has no measured scale displacement or wrist acceleration '
            f'under {prefix or "/"} (its SignalChunk topics: {listing}); a scale force is '
            'analysed offline (bcg features BAG --measured)'
        )
    params['bp_playback']['extra_topics'] = [prefix + t for t in found]
    params['measured_analysis'] = {
        'streams': [s for s, _ in found.values()] + ['bp'],
        **{param: t for t, (_, param) in found.items()},
    }


def _estimate_params(args: argparse.Namespace, params: dict[str, dict[str, Any]]) -> list[str]:
    """``--estimate``: the estimator nodes (bp_estimator; with ``--measured``
    measured_bp_estimator too) and their parameters from ``--estimator``, ``--sensor`` and
    ``--reading`` (each checked now: a bad one is one line naming it); ``--param`` wins."""
    from bcg_nodes.core.bp_estimator import parse_reading
    from bcg_nodes.core.errors import ParameterError

    for text in args.reading:
        try:
            parse_reading(text)
        except ParameterError as exc:
            raise ParameterError(f'--reading: {exc}') from None
    given = {'estimator': args.estimator, 'sensor': args.sensor}
    values = {k: v for k, v in given.items() if v is not None}
    if args.reading:
        values['readings'] = list(args.reading)
    names = ['bp_estimator'] + (['measured_bp_estimator'] if args.measured else [])
    for name in names:
        params[name] = {**values, **params.get(name, {})}
    return names


def _chunks_to_play(count: int, span_s: float, args: argparse.Namespace) -> int:
    """About how many of the bag's ``count`` pressure chunks (over ``span_s`` s of data) one
    pass plays, with ``--start-offset`` and ``--duration`` (at least 1)."""
    if span_s <= 0:
        return max(count, 1)
    part = max(0.0, span_s - args.start_offset)
    if args.duration > 0:
        part = min(part, args.duration)
    return max(1, round(count * part / span_s))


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


def run_domain(args: argparse.Namespace, name: str) -> tuple[Any, int, str]:
    """The DDS domain of command ``name``'s run (``replay``, ``up``), its lease (None with
    ``--shared-domain``) and the line that names it (``NAME: DDS domain ...``): ``--domain
    N``, else ``$ROS_DOMAIN_ID`` with ``--shared-domain``, else a free one of its own (its
    lease holds ``args.bag`` and ``args.record``). The line goes to stderr once the graph is
    built (an unusable bag stays one line of error)."""
    from bcg_nodes import domains
    from bcg_nodes.core.errors import ParameterError

    if args.shared_domain:
        value = os.environ.get('ROS_DOMAIN_ID', '').strip() or '0'
        if not value.isdigit():
            raise ParameterError(f'ROS_DOMAIN_ID must be a domain number, got {value!r}')
        return (
            None,
            int(value),
            f'{name}: DDS domain {value} (--shared-domain), shared with every process on it; '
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
        f"{name}: DDS domain {lease.domain_id}, this run's own; watch this run: "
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
    """Run the graph, then print what it did and the beat summary (partial, marked so, when
    ``--timeout`` or Ctrl-C stopped it). Stdout holds only the report: with ``--json`` one
    JSON object, the human lines going to stderr (``replay: ...``)."""
    from bcg_nodes.harness import Graph, Result

    png = Path(args.png) if args.png else recording.parent / 'beat.png' if recording else None
    if png is not None:
        bm.check_file_output(png, [args.bag], overwrite=args.overwrite)
    t0 = time.monotonic()
    stopped = ''  # why the replay ended before its input ('' when it played it all)
    interrupted = False
    collect = (
        (PRESSURE, FORCE, LIMB, BEATS)
        + ((MEASURED_BEATS, MEASURED_ENSEMBLE) if 'measured_analysis' in nodes else ())
        + tuple(_ESTIMATE_TOPICS[n] for n in nodes if n in _ESTIMATE_TOPICS)
    )
    estimates_png = png.with_name('bp_estimate.png') if png is not None and args.estimate else None
    if estimates_png is not None:
        bm.check_file_output(estimates_png, [args.bag], overwrite=args.overwrite)
    with Graph(nodes, params, collect=collect, domain_id=domain_id) as graph:
        print(announcement, file=sys.stderr, flush=True)
        playback = graph.nodes['bp_playback']
        progress = _progress_line(graph, playback, total, args.loop, t0)
        try:
            result = graph.run(until=lambda: progress() or graph.ended(), timeout=args.timeout)
        except (TimeoutError, KeyboardInterrupt) as exc:
            interrupted = isinstance(exc, KeyboardInterrupt)
            stopped = (
                'interrupted (Ctrl-C)'
                if interrupted
                else f'stopped by --timeout {args.timeout:g} s'
            ) + f' after {_played(playback.counters["chunks"], total, args.loop)}'
            result = Result(dict(graph.messages), dict(graph.nodes), time.monotonic() - t0)
        kept = ''
        if recording is not None:
            recorder = graph.nodes['recorder']
            # DDS delivers to each reader on its own: the last beats may have reached the
            # collector (which ended the run) a moment before the recorder; let it catch up
            graph.spin_until(
                lambda: all(recorder.counts.get(t, 0) >= graph.received[t] for t in collect),
                2.0,
            )
            if stopped:
                recorder.mark_incomplete(f'bcg replay {stopped}')
            recorder.finish()
            if stopped and recorder.replaces_old:
                kept = f'; the new recording was discarded and the old {recording} kept'
                recording = None
            elif stopped:
                kept = f'; the recording {recording} is marked incomplete'
        played = {k: int(playback.counters[k]) for k in ('samples', 'chunks')}
        estimators = {
            _ESTIMATE_TOPICS[n]: graph.nodes[n].estimator for n in nodes if n in _ESTIMATE_TOPICS
        }
    if sys.stderr.isatty():
        print(file=sys.stderr)  # ends the progress line
    if stopped and not interrupted:
        print(f'bcg replay: {stopped}{kept}', file=sys.stderr)
    _report(
        args,
        result,
        played,
        recording,
        png,
        stopped,
        _estimates_report(result, estimators, estimates_png, args),
    )
    if interrupted:
        raise KeyboardInterrupt  # after the partial report: one line and exit 130
    return EXIT_INCOMPLETE if stopped else EXIT_OK


def _progress_line(graph: Any, playback: Any, total: int, loop: bool, t0: float) -> Any:
    """A callable that rewrites the progress line on stderr once a second (returns False);
    in a pipe or a log, where carriage returns would run into one line with the nodes' log
    lines, one whole line a second instead, the first after a second."""
    tty = sys.stderr.isatty()
    last = [0.0 if tty else t0]

    def progress() -> bool:
        now = time.monotonic()
        if now - last[0] >= 1.0:
            last[0] = now
            line = (
                f'replay: {_played(playback.counters["chunks"], total, loop)} played, '
                f'{len(graph.messages.get(BEATS, []))} beats, {now - t0:.0f} s'
            )
            if tty:
                print(f'\r{line}', end='', file=sys.stderr, flush=True)
            else:
                print(line, file=sys.stderr, flush=True)
        return False

    return progress


def _played(chunks: int, total: int, loop: bool) -> str:
    """``12 of 48 pressure chunks`` (or, with ``--loop``, how many passes they make)."""
    if loop:
        return f'{chunks} pressure chunks ({chunks / total:.1f} passes)'
    return f'{chunks} of {total} pressure chunks'


def _report(
    args: argparse.Namespace,
    result: Any,
    played: dict[str, int],
    recording: Path | None,
    png: Path | None,
    stopped: str,
    estimates: dict[str, Any] | None = None,
) -> None:
    """What the replay played and recorded, and the summary of the beats the graph
    published: a table (``partial:`` first when ``stopped`` says why it ended early), or
    with ``--json`` one JSON object on stdout (``complete``, ``incomplete_reason``,
    ``played``, ``recording``, ``figure``, ``summary``; times in s)."""
    from bcg_nodes.core.stats import summarise_beats

    say = sys.stderr if args.json else sys.stdout
    prefix = 'replay: ' if args.json else ''
    figure = png if png is not None and _replay_figure(result, png, args.bag) else None
    if figure is not None:
        print(f'{prefix}wrote {figure}', file=say)
    beats = result.messages.get(BEATS, [])
    summary = summarise_beats(beats)
    print(
        f'{prefix}replayed {args.bag}: {played["samples"]} samples in {played["chunks"]} '
        f'chunks, {result.wall_s:.1f} s wall',
        file=say,
    )
    recorded = None
    if recording is not None:
        rec = bm.bag_info(recording)
        recorded = {
            'path': str(recording),
            'message_count': rec.message_count,
            'topics': len(rec.topics),
            'complete': not rec.incomplete,
        }
        print(
            f'{prefix}recorded {recording}: {rec.message_count} messages on '
            f'{len(rec.topics)} topics',
            file=say,
        )
    if args.json:
        facts = {
            'bag': str(args.bag),
            'complete': not stopped,
            'incomplete_reason': stopped,
            'played': {**played, 'wall_s': result.wall_s},
            'recording': recorded,
            'figure': str(figure) if figure is not None else None,
            'summary': summary,
        }
        if args.measured:
            facts['measured'] = _measured_summary(result)
        if estimates is not None:
            facts['estimates'] = estimates
        print(to_json(facts), flush=True)
        return
    if stopped:
        print(f'partial: the replay was {stopped}; the summary is of the {len(beats)} beats so far')
    pressure = result.messages.get(PRESSURE, [])
    feats = argparse.Namespace(
        simulated=False,
        sample_rate=float(pressure[0].sample_rate) if pressure else float('nan'),
        spans=[],
    )
    print_summary(Path(args.bag), feats, summary, 'limb BCG from the ROS graph')
    if args.measured:
        m = _measured_summary(result)
        print(
            f'\nmeasured BCG (measured_analysis, {MEASURED_BEATS}): {m["summary"]["beats"]} '
            f'beats ({m["summary"]["valid_beats"]} valid), {m["ensembles"]} ensembles on '
            f'{MEASURED_ENSEMBLE}'
        )
        print_summary(Path(args.bag), feats, m['summary'], 'measured BCG from the ROS graph')
    if estimates is not None:
        from bcg_nodes.bp_summary import summary_lines

        for topic, e in estimates['topics'].items():
            title = f'BP features ({e["estimator"]} estimator, {e["sensor"]} sensor; {topic})'
            print('\n' + '\n'.join(summary_lines(e['summary'], title)))
            for line in e['reading_errors']:
                print(f'  reading not used: {line}')
    sys.stdout.flush()


_ESTIMATE_TOPICS = {'bp_estimator': BP_ESTIMATE, 'measured_bp_estimator': MEASURED_BP_ESTIMATE}
"""The estimator nodes of ``--estimate`` and the topic each publishes."""


def _estimates_report(
    result: Any, estimators: dict[str, Any], png: Path | None, args: argparse.Namespace
) -> dict[str, Any] | None:
    """``--estimate``: per estimate topic its summary (:func:`bp_summary.estimates_summary`,
    SI), the estimator, sensor and calibration in force and the readings not used; the
    figure of the model's estimates over time (``bp_plots.plot_estimates``) at ``png``.
    None without ``--estimate``."""
    if not estimators:
        return None
    from bcg_nodes.bp_summary import estimates_summary
    from bcg_nodes.core.bp_estimator import as_arrays, parse_reading
    from bcg_nodes.core.errors import InputError

    topics = {}
    for topic, est in estimators.items():
        records = [bm.bp_estimate(m) for m in result.messages.get(topic, [])]
        topics[topic] = {
            'estimator': est.estimator,
            'sensor': est.sensor,
            'summary': estimates_summary(records),
            'calibration': {
                k: {'offset': o, 'scale': s, 'readings': n}
                for k, (o, s, n) in est.calibration.items()
            },
            'reading_errors': list(est.reading_errors),
        }
    figure = None
    records = [bm.bp_estimate(m) for m in result.messages.get(BP_ESTIMATE, [])]
    if png is not None and records:
        from bcg_nodes.bp_plots import plot_estimates

        try:
            figure = plot_estimates(
                as_arrays(records),
                png,
                readings=[parse_reading(r).time_s for r in args.reading],
                title=f'{args.bag}: BP features from the ROS graph ({BP_ESTIMATE})',
            )
        except InputError as exc:  # no valid estimate
            print(f'bcg replay: no BP-estimate figure: {exc}', file=sys.stderr)
    if figure is not None:
        print(
            f'{"replay: " if args.json else ""}wrote {figure}',
            file=sys.stderr if args.json else sys.stdout,
        )
    return {'topics': topics, 'figure': str(figure) if figure is not None else None}


def _measured_summary(result: Any) -> dict[str, Any]:
    """The measured beats' summary (the signals measured), and the ensembles published."""
    from bcg_nodes.core.stats import summarise_beats

    beats = result.messages.get(MEASURED_BEATS, [])
    summary = summarise_beats(beats)
    summary['signals'] = {
        k: v for k, v in summary['signals'].items() if any(w['found'] for w in v['waves'].values())
    }
    return {'summary': summary, 'ensembles': len(result.messages.get(MEASURED_ENSEMBLE, []))}


def _replay_figure(result: Any, path: Path, bag: Path | None = None) -> Path | None:
    """The representative beat (ensemble average ± SD of the valid beats, waves marked) from
    the streams and beats the graph published; None when no valid beat lies in them."""
    from bcg_nodes.core.errors import InputError
    from bcg_nodes.plots import plot_beat, segments_from_streams

    segments = segments_from_streams(*(result.chunks(t) for t in CHUNK_TOPICS))
    beats = result.messages.get(BEATS, [])
    if not segments or not any(b.valid for b in beats):
        return None
    try:
        return plot_beat(segments, beats, path, bag=bag, source='limb BCG from the ROS graph')
    except InputError:  # no valid beat lies whole inside the published streams
        return None
