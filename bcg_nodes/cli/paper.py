"""``bcg paper``: the paper's analyses, as report.md, results.json and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from bcg_nodes.cli.common import EXIT_OK, Subparsers, command, overwrite_option

__all__ = ['register']


def register(sub: Subparsers) -> None:
    """Add ``paper``."""
    p = command(
        sub, 'paper', _paper, "reproduce the paper's analyses: report.md, results.json, PNGs"
    )
    p.add_argument('--out', default='out/paper', help='directory (default: %(default)s)')
    overwrite_option(p, 'results directory')
    p.add_argument('--subjects', type=int, default=20, help='cohort size (default: 20)')
    p.add_argument(
        '--duration', type=float, default=30.0, help='s of BP per subject (default: %(default)g)'
    )
    p.add_argument('--fs', type=float, default=500.0, help='sample rate, Hz (default: %(default)g)')
    p.add_argument('--seed', type=int, default=2019, help='cohort seed')
    p.add_argument(
        '--target-map-mmhg',
        type=float,
        default=None,
        help='BP standardisation: group-average mean pressure, mmHg (default: 88, '
        "young healthy adults like the paper's Data 2)",
    )
    p.add_argument(
        '--target-dbp-mmhg',
        type=float,
        default=None,
        help='BP standardisation: group-average diastolic pressure, mmHg (default: 70)',
    )


def _paper_files(path: Path) -> set[str]:
    """The files of an earlier ``bcg paper`` output: report.md, results.json, the PNGs."""
    return {
        p.name
        for p in path.iterdir()
        if p.name in ('report.md', 'results.json') or p.suffix == '.png'
    }


def _paper(args: argparse.Namespace) -> int:
    import bcg_msgs_py as bm
    from bcg_nodes.paper.reproduce import run

    targets = {
        k: v
        for k, v in (
            ('target_mean_mmhg', args.target_map_mmhg),
            ('target_diastolic_mmhg', args.target_dbp_mmhg),
        )
        if v is not None
    }
    stage = bm.StagedOutput(
        args.out, overwrite=args.overwrite, own=_paper_files, what='results directory'
    )
    try:
        run(
            stage.path,
            n_subjects=args.subjects,
            duration=args.duration,
            fs=args.fs,
            seed=args.seed,
            **targets,
        )
        stage.commit()
    finally:
        stage.abort()
    print(
        f'wrote {Path(args.out) / "report.md"}, {Path(args.out) / "results.json"} and the figures'
    )
    return EXIT_OK
