"""The ``bcg`` command: what ``ros2 bag`` / ``ros2 topic`` would do here, and the project's jobs.

Subcommands::

    bcg info BAG [--json]                   topics, types, counts and time span of a bag
    bcg echo BAG [--topic T ...] [--json]   print the messages of a bag (arrays summarised)
    bcg demo [--out DIR]                    write a sample bag of every message type, show it

Exit codes: 0 success; 1 the input could not be used (bad bag, bad data: one line on stderr
says why); 2 wrong command-line usage.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import bcg_msgs_py as bm

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE = 0, 1, 2


def ensure_local_discovery() -> None:
    """Keep DDS discovery on this machine unless the user chose otherwise (DESIGN.md)."""
    if 'ROS_STATIC_PEERS' not in os.environ:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


# --- bcg info ------------------------------------------------------------------------------

def _info(args: argparse.Namespace) -> int:
    info = bm.bag_info(args.bag)
    if args.json:
        print(json.dumps({
            'path': str(info.path), 'message_count': info.message_count,
            'start_ns': info.start_ns, 'end_ns': info.end_ns, 'duration_s': info.duration_s,
            'topics': [{'topic': t.topic, 'type': t.msgtype, 'count': t.count}
                       for t in info.topics]}))
        return EXIT_OK
    print(f'bag:       {info.path}')
    print(f'messages:  {info.message_count}')
    print(f'duration:  {info.duration_s:.3f} s')
    print(f'start:     {info.start_ns / 1e9:.9f} s')
    print('topics:')
    width = max((len(t.topic) for t in info.topics), default=0)
    for t in info.topics:
        print(f'  {t.topic:<{width}}  {t.count:>8} msgs  {t.msgtype}')
    return EXIT_OK


# --- bcg echo ------------------------------------------------------------------------------

def _summarise(value: Any, full: bool) -> Any:
    """Long arrays become {n, min, max, first}; NaN becomes null (valid JSON)."""
    if isinstance(value, dict):
        return {k: _summarise(v, full) for k, v in value.items()}
    if isinstance(value, list):
        if not full and len(value) > 8 and all(isinstance(v, float) for v in value):
            a = np.asarray(value)
            finite = a[np.isfinite(a)]
            return {'n': a.size, 'min': float(finite.min()) if finite.size else None,
                    'max': float(finite.max()) if finite.size else None,
                    'first': [_summarise(v, full) for v in value[:3]]}
        return [_summarise(v, full) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _echo(args: argparse.Namespace) -> int:
    for item in bm.read_messages(args.bag, topics=args.topic or None):
        body = _summarise(bm.as_mapping(item.msg), args.full)
        if args.json:
            print(json.dumps({'topic': item.topic, 'type': item.msgtype,
                              'log_time_ns': item.log_time_ns, 'msg': body}))
        else:
            print(f'--- {item.topic} [{item.msgtype}] at {item.log_time_ns / 1e9:.6f} s')
            print(json.dumps(body, indent=2))
    return EXIT_OK


# --- bcg demo ------------------------------------------------------------------------------

def _demo(args: argparse.Namespace) -> int:
    from bcg_nodes.demo import write_demo_bag

    path = write_demo_bag(Path(args.out))
    print(f'wrote {path}\n')
    return _info(argparse.Namespace(bag=path, json=False))


# --- entry point ---------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='bcg', description='limb-bcg: aortic blood pressure -> limb ballistocardiogram '
        '(ROS 2 Jazzy). Units are SI throughout (Pa, N, m, m/s^2, s).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def command(name: str, run: Callable[[argparse.Namespace], int], help_: str):
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(run=run)
        return p

    p = command('info', _info, 'show the topics, types, message counts and time span of a bag')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='one JSON object instead of a table')

    p = command('echo', _echo, 'print the messages of a bag, in log-time order')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--topic', action='append', help='only this topic (repeatable)')
    p.add_argument('--json', action='store_true', help='one JSON line per message')
    p.add_argument('--full', action='store_true', help='print whole arrays, not summaries')

    p = command('demo', _demo, 'write a sample bag holding every bcg_msgs type, and show it')
    p.add_argument('--out', default='out/demo', help='bag directory to write (default: %(default)s)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``bcg`` command line; returns the exit code."""
    ensure_local_discovery()
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except (bm.BagError, ValueError, FileNotFoundError) as exc:
        print(f'bcg {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `bcg echo ... | head`
        sys.stderr.close()
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
