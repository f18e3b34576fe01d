"""The shipped sample bags: ``bcg demo`` (the main job on one of them) and ``bcg sample-bags``
(rebuild them)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bcg_nodes.cli.common import EXIT_OK, Subparsers, command, overwrite_option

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
        'bag, the representative beat and the whole-recording figures, per-beat wave summary',
    )
    p.add_argument('--bag', type=Path, help="BP bag (default: the project's bags/representative)")
    p.add_argument('--out', default='out/demo', help='output directory (default: %(default)s)')
    overwrite_option(p, 'demo output (its bag and figures)')

    p = command(sub, 'sample-bags', _sample_bags, 'rebuild the shipped sample BP bags (seeded)')
    p.add_argument('--out', default='bags', help='directory (default: %(default)s)')
    overwrite_option(p)


def _demo(args: argparse.Namespace) -> int:
    from bcg_nodes.cli import run  # the package imports this module to build its parser

    out = Path(args.out)
    bag = args.bag or _SHIPPED_BAGS / 'representative'
    print(f'== the sample BP bag {bag} through the model ==')
    code = run(
        [
            'simulate',
            '--bp',
            str(bag),
            '--out',
            str(out / 'simulated'),
            *(['--overwrite'] if args.overwrite else []),
            '--png',
            str(out / 'beat.png'),
        ]
    )
    if code:
        return code
    print('\n== per-beat waves ==')
    figure = ['--recording-png', str(out / 'recording.png')]
    return run(
        ['features', str(out / 'simulated'), *figure, *(['--overwrite'] if args.overwrite else [])]
    )


def _sample_bags(args: argparse.Namespace) -> int:
    import bcg_msgs_py as bm
    from bcg_nodes.samples import write_cohort_bag, write_representative_bag

    out = Path(args.out)
    bags = {out / 'representative': write_representative_bag, out / 'cohort': write_cohort_bag}
    for path in bags:  # both refused before either is written
        bm.check_output(path, overwrite=args.overwrite)
    for path, write in bags.items():
        write(path, overwrite=args.overwrite)
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'wrote {path} ({size / 1e6:.2f} MB)')
    return EXIT_OK
