"""What the subcommands share: exit codes, the subcommand and option builders, ``--param``."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from bcg_nodes.core.errors import ParameterError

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
    from bcg_nodes.core.pipeline import ModelParams

    body, aorta = {}, {}
    for pair in pairs:
        name, sep, value = pair.partition('=')
        if not sep:
            raise ParameterError(f'--param takes NAME=VALUE, got {pair!r}')
        try:
            number = float(value)
        except ValueError:
            raise ParameterError(f'--param {name}: {value!r} is not a number') from None
        (aorta if name in ('area_ascending', 'area_descending') else body)[name] = number
    return ModelParams(BodyParams.from_mapping(body), AortaParams(**aorta))
