"""The shipped sample bags: ``bcg demo`` (the main job on one of them) and ``bcg sample-bags``
(rebuild them)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bcg_nodes.cli.common import EXIT_OK, Subparsers, command

__all__ = ['register']

_SHIPPED_BAGS = Path(__file__).resolve().parents[2] / 'bags'
"""The repository's ``bags/`` directory."""


def register(sub: Subparsers) -> None:
    """Add ``demo`` and ``sample-bags``."""
    p = command(
        sub,
        'demo',
        _demo,
        'main job: the shipped sample BP bag through the model, '
        'bag + figure + per-beat wave summary',
    )
    p.add_argument(
        '--bag',
        default=str(_SHIPPED_BAGS / 'representative'),
        help='BP bag (default: %(default)s)',
    )
    p.add_argument('--out', default='out/demo', help='output directory (default: %(default)s)')

    p = command(sub, 'sample-bags', _sample_bags, 'rebuild the shipped sample BP bags (seeded)')
    p.add_argument('--out', default='bags', help='directory (default: %(default)s)')


def _demo(args: argparse.Namespace) -> int:
    from bcg_nodes.cli import run  # the package imports this module to build its parser

    out = Path(args.out)
    print(f'== the sample BP bag {args.bag} through the model ==')
    code = run(
        [
            'simulate',
            '--bp',
            str(args.bag),
            '--out',
            str(out / 'simulated'),
            '--overwrite',
            '--png',
            str(out / 'beat.png'),
        ]
    )
    if code:
        return code
    print('\n== per-beat waves ==')
    return run(['features', str(out / 'simulated')])


def _sample_bags(args: argparse.Namespace) -> int:
    from bcg_nodes.samples import write_cohort_bag, write_representative_bag

    out = Path(args.out)
    for path in (
        write_representative_bag(out / 'representative'),
        write_cohort_bag(out / 'cohort'),
    ):
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'wrote {path} ({size / 1e6:.2f} MB)')
    return EXIT_OK
