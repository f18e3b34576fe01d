"""What ``ros2 bag`` would do here: ``bcg info``, ``bcg echo`` and ``bcg bag repair``."""

from __future__ import annotations

import argparse
from pathlib import Path

import bcg_msgs_py as bm
from bcg_msgs_py.bag_report import BagReport, bag_report
from bcg_nodes.cli.common import EXIT_OK, Subparsers, command
from bcg_nodes.core.errors import InputError
from bcg_nodes.echo import echo_record, echo_text
from bcg_nodes.runtime import to_json
from bcg_nodes.text_table import text_table as table
from bcg_nodes.topics import namespaced

__all__ = ['register', 'repair']


def register(sub: Subparsers) -> None:
    """Add ``info``, ``echo`` and ``bag repair``."""
    p = command(
        sub,
        'info',
        _info,
        'show what a bag holds: files, size, time span, topics (type, count, format), '
        'chunk streams (rate, samples, span) and flagged spans',
    )
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='one JSON object instead of a table')

    p = command(sub, 'echo', _echo, 'print the messages of a bag, in log-time order')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--topic', action='append', help='only this topic, in full (repeatable)')
    p.add_argument(
        '--namespace',
        metavar='NS',
        help="only the topics of subject NS (e.g. subject_03: '/NS/...')",
    )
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
    report = bag_report(args.bag)
    if args.json:
        print(to_json(report.to_dict()))
        return EXIT_OK
    print('\n'.join(_info_lines(report)))
    return EXIT_OK


def _info_lines(report: BagReport) -> list[str]:
    """The human form of ``bcg info``: ``ros2 bag info``'s fields, then the chunk streams."""
    info, d = report.info, report.to_dict()
    files = ', '.join(f'{f.name} ({n} bytes)' for f, n in info.files) or 'none'
    lines = [
        f'bag:       {info.path}',
        f'files:     {files}',
        f'size:      {info.size_bytes} bytes ({info.size_bytes / 2**20:.2f} MiB)',
        f'storage:   {info.storage_id}',
        f'messages:  {info.message_count}',
        f'duration:  {info.duration_s:.3f} s',
    ]
    if info.message_count:
        lines += [
            f'start:     {_seconds(info.start_ns)} s ({d["start_iso"]})',
            f'end:       {_seconds(info.end_ns)} s ({d["end_iso"]})',
        ]
    if info.incomplete:
        lines.append(f'complete:  no, part of its record only: {info.incomplete}')
    else:
        lines.append('complete:  yes')
    spans = report.spans
    if spans.spans:
        seconds = (
            'unknown s (no pressure stream)' if spans.seconds is None else f'{spans.seconds:.3f} s'
        )
        lines.append(f'flagged:   {len(spans.spans)} spans, {seconds} (from {spans.source})')
    else:
        lines.append('flagged:   no spans')
    lines.append('topics:')
    rows = [(t.topic, t.msgtype, str(t.count), t.serialization_format) for t in info.topics]
    lines += ['  ' + r for r in table(('topic', 'type', 'count', 'format'), rows, align='llrl')]
    if report.streams:
        lines.append('streams:')
        rows = [
            (
                s.topic,
                '/'.join(f'{r:g}' for r in s.sample_rates_hz),
                str(s.samples),
                f'{s.start_ns / 1e9:.3f}',
                f'{s.span_s:.3f}',
                str(s.gaps),
                str(s.missing_samples),
                str(s.repeated_samples),
            )
            for s in report.streams.values()
        ]
        header = ('topic', 'rate Hz', 'samples', 'first s', 'span s', 'gaps', 'missing', 'repeated')
        lines += ['  ' + r for r in table(header, rows)]
    return lines


def _seconds(ns: int) -> str:
    """Integer nanoseconds as seconds with all 9 decimals (no float rounding)."""
    return f'{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}'


def _echo(args: argparse.Namespace) -> int:
    topics = args.topic or None
    if args.namespace:
        prefix = namespaced(args.namespace, '/')
        held = [t.topic for t in bm.bag_info(args.bag).topics]
        topics = [t for t in topics or held if t.startswith(prefix)]
        if not topics:
            raise InputError(
                f'{args.bag} has no topic under {prefix}'
                + (f' among {", ".join(args.topic)}' if args.topic else '')
                + f'; it holds: {", ".join(held) or "no topics"}'
            )
    for item in bm.read_messages(args.bag, topics=topics):
        record = echo_record(item.topic, item.msgtype, item.log_time_ns, item.msg, full=args.full)
        print(echo_text(record, as_json=args.json))
    return EXIT_OK
