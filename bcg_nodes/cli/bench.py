"""``bcg bench``: the benchmarks (speed and memory against floors measured in the run)."""

from __future__ import annotations

import argparse

from bcg_nodes.cli.common import Subparsers, command

__all__ = ['bench', 'register']


def register(sub: Subparsers) -> None:
    """Add ``bench``."""
    p = command(
        sub,
        'bench',
        bench,
        'benchmarks: speed and memory, each as a ratio '
        'to its floor measured in the same run (--json, --quick)',
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='[--json] [--quick]')


def bench(argv: list[str]) -> int:
    """``bcg bench [--json] [--quick]`` (its own options)."""
    from bcg_nodes.bench import main

    return main(argv)
