"""What ``ros2 bag`` would do here: ``bcg info``, ``bcg echo`` and ``bcg bag repair``."""

from __future__ import annotations

import argparse
from pathlib import Path

import bcg_msgs_py as bm
from bcg_nodes.cli.common import EXIT_OK, Subparsers, command
from bcg_nodes.echo import echo_record, echo_text
from bcg_nodes.runtime import to_json

__all__ = ['register', 'repair']


def register(sub: Subparsers) -> None:
    """Add ``info``, ``echo`` and ``bag repair``."""
    p = command(sub, 'info', _info, 'show the topics, types, message counts and time span of a bag')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='one JSON object instead of a table')

    p = command(sub, 'echo', _echo, 'print the messages of a bag, in log-time order')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--topic', action='append', help='only this topic (repeatable)')
    p.add_argument('--json', action='store_true', help='one JSON line per message')
    p.add_argument('--full', action='store_true', help='print whole arrays, not summaries')

    bag = sub.add_parser('bag', help='bag tools', description='bag tools')
    tools = bag.add_subparsers(dest='tool', required=True, metavar='TOOL')
    p = command(
        tools,
        'repair',
        repair,
        'make a bag left by a killed recorder readable again: bcg bag repair BAG [--out OUT]',
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='BAG [--out OUT]')


def repair(argv: list[str]) -> int:
    """``bcg bag repair BAG [--out OUT]`` (its own options)."""
    from bcg_nodes.recording import repair_main

    return repair_main(argv)


def _info(args: argparse.Namespace) -> int:
    info = bm.bag_info(args.bag)
    if args.json:
        print(
            to_json(
                {
                    'path': str(info.path),
                    'message_count': info.message_count,
                    'start_ns': info.start_ns,
                    'end_ns': info.end_ns,
                    'duration_s': info.duration_s,
                    'complete': not info.incomplete,
                    'incomplete_reason': info.incomplete,
                    'topics': [
                        {'topic': t.topic, 'type': t.msgtype, 'count': t.count} for t in info.topics
                    ],
                }
            )
        )
        return EXIT_OK
    print(f'bag:       {info.path}')
    print(f'messages:  {info.message_count}')
    print(f'duration:  {info.duration_s:.3f} s')
    print(f'start:     {info.start_ns / 1e9:.9f} s')
    if info.incomplete:
        print(f'complete:  no, part of its record only: {info.incomplete}')
    print('topics:')
    width = max((len(t.topic) for t in info.topics), default=0)
    for t in info.topics:
        print(f'  {t.topic:<{width}}  {t.count:>8} msgs  {t.msgtype}')
    return EXIT_OK


def _echo(args: argparse.Namespace) -> int:
    for item in bm.read_messages(args.bag, topics=args.topic or None):
        record = echo_record(item.topic, item.msgtype, item.log_time_ns, item.msg, full=args.full)
        print(echo_text(record, as_json=args.json))
    return EXIT_OK
