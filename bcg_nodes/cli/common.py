"""What the subcommands share: exit codes, the subcommand and option builders, ``--param``."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from bcg_nodes.core.pipeline import ModelParams

__all__ = [
    'EXIT_BAD_INPUT',
    'EXIT_INCOMPLETE',
    'EXIT_INTERNAL',
    'EXIT_INTERRUPTED',
    'EXIT_OK',
    'EXIT_USAGE',
    'Subparsers',
    'command',
    'model_params',
    'out_options',
    'overwrite_option',
    'param_option',
]

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
"""Success; the input could not be used; wrong usage; a bug (a traceback is printed)."""
EXIT_INCOMPLETE = 4
"""The job stopped before the end of its input (``bcg replay --timeout``): what it wrote is
marked incomplete (or, replacing an old output, discarded), and one line on stderr says so."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (SIGINT), as a shell reports it: one line, nothing partial left that looks whole."""

Subparsers = argparse._SubParsersAction
"""What ``ArgumentParser.add_subparsers`` returns, to which each module adds its commands."""


def command(
    sub: Subparsers,
    name: str,
    run: Callable[[Any], int],
    help_: str,
    *,
    passthrough: bool = False,
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` to ``sub``, run by ``run(args)``.

    A ``passthrough`` command parses its own options: ``run`` gets the rest of the command
    line as a list, and its parser here only shows it in ``bcg --help``.
    """
    p = sub.add_parser(name, help=help_, description=help_, add_help=not passthrough)
    p.set_defaults(run=run)
    return p


def param_option(p: argparse.ArgumentParser) -> None:
    """``--param NAME=VALUE`` (repeatable): read by :func:`model_params`."""
    p.add_argument(
        '--param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='model parameter in SI units, e.g. k5=900e3 or area_ascending=6e-4 (repeatable)',
    )


def node_param_option(p: argparse.ArgumentParser) -> None:
    """``--param NODE.NAME=VALUE`` (repeatable): a graph node's parameter, read by
    :func:`bcg_nodes.cli.graph.node_params` (``bcg replay``, ``bcg up``)."""
    p.add_argument(
        '--param',
        action='append',
        default=[],
        metavar='NODE.NAME=VALUE',
        help='a node parameter, e.g. body.m1=12.5 (repeatable; the value as YAML, as -p takes '
        'it; an unknown node or parameter is refused, naming the closest)',
    )


def run_domain_options(p: argparse.ArgumentParser) -> None:
    """``--domain N | --shared-domain``: where a command that starts a graph runs it
    (default: a DDS domain of the run's own, :mod:`bcg_nodes.domains`)."""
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


def join_options(p: argparse.ArgumentParser) -> None:
    """``--run ID|latest | --domain N``: which live graph a tool joins (``args.run_id``,
    ``args.domain``; resolved by :func:`bcg_nodes.topic_tools.join`), as ``bcg monitor``."""
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        '--run',
        dest='run_id',
        metavar='ID',
        help="join the run ID's own DDS domain (or 'latest'; bcg monitor --runs lists them)",
    )
    where.add_argument(
        '--domain', type=int, metavar='N', help='join DDS domain N (default: $ROS_DOMAIN_ID)'
    )


def out_options(p: argparse.ArgumentParser, default: str | None) -> None:
    """``--out BAG`` (required when there is no ``default``), ``--overwrite``, ``--chunk N``."""
    p.add_argument(
        '--out',
        default=default,
        required=default is None,
        help='bag directory to write' + (' (default: %(default)s)' if default else ''),
    )
    overwrite_option(p)
    p.add_argument(
        '--chunk', type=int, default=50, help='samples per message (default: %(default)s)'
    )


def bag_options(p: argparse.ArgumentParser) -> None:
    """The bag an offline command reads (``BAG``) and ``--namespace NS``, its subject."""
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument(
        '--namespace',
        default='',
        metavar='NS',
        help='subject namespace: its topics under /NS, e.g. subject_03',
    )


def overwrite_option(p: argparse.ArgumentParser, what: str = 'bag') -> None:
    """``--overwrite``: replace an existing output, by the rule of :mod:`bcg_msgs_py.output`."""
    p.add_argument(
        '--overwrite',
        action='store_true',
        help=f'replace an existing {what}: only what this command writes (a directory '
        'holding anything else is refused), once the new one is complete',
    )


def model_params(pairs: Sequence[str]) -> ModelParams:
    """``NAME=VALUE`` strings -> ModelParams (body parameters and the aortic areas).

    Raises:
        ParameterError: a string is not ``NAME=VALUE``, a value is not a number, or the
            model refuses a name or value.
    """
    from bcg_nodes.core.aorta import AortaParams
    from bcg_nodes.core.body import BodyParams
    from bcg_nodes.core.checks import assignments
    from bcg_nodes.core.pipeline import ModelParams

    body, aorta = {}, {}
    for name, number in assignments(pairs, '--param').items():
        (aorta if name in ('area_ascending', 'area_descending') else body)[name] = number
    return ModelParams(BodyParams.from_mapping(body), AortaParams(**aorta))
