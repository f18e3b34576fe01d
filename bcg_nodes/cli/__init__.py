"""The ``bcg`` command: the project's jobs, and what ``ros2 bag`` / ``ros2 topic`` would do here.

Subcommands::

    bcg demo [--out DIR]                      main job: the sample bag through the model
    bcg replay BAG [--record OUT_DIR] [--rate R]
                                              the whole graph in one process on a BP bag
    bcg node NAME [--ros-args ...]            run one node as its own process (--help: its
                                              parameters; bcg node: the nodes)
    bcg up [BAG] [--record OUT_DIR] [--rate R] the graph as one process per node
    bcg param list|get|set|dump NODE ...      a live node's parameters (as ros2 param)
    bcg monitor [--json] [--ros-args ...]     live view of the graph's topics
    bcg model [--param NAME=VALUE ...] [--json]
                                              modal frequencies, damping, DC gains
    bcg simulate [--bp BAG | generator options] [--out BAG] [--png FILE]
                                              BP -> force -> limb BCG, bag + Fig. 3 PNG
    bcg features BAG [--namespace NS | --all-namespaces] [--json] [--png FILE]
                                              per-beat I/J/K and J/K/L waves, summary
    bcg features BAG --measured [--reference auto|ecg_r|bp_onset|bcg_j]
                                              a measured BCG's beats, waves, ensembles
    bcg compare BAG [--param NAME=VALUE ...] [--json] [--csv FILE] [--png FILE]
                                              the model on a bag's BP against its measured
                                              BCG: correlation, timing, amplitude ratios
    bcg fit BAG [--free c14,c5,k5] [--form waveform|paper] [--identifiability profile|
            bootstrap|none] [--json] [--png FILE]
                                              body parameters fitted to a person's measured
                                              ensemble BCG (model on the bag's BP), which
                                              the data identify, the residual
    bcg estimate BAG [--estimator ridge|model] [--sensor scale|wrist|both] [--measured]
            [--reading 't=30,sbp=120,dbp=80,unit=mmHg' ...] [--json] [--csv FILE] [--png FILE]
                                              per-beat BP features (PWV, PTT, PP, PPA; DBP,
                                              MBP, SBP once calibrated) of a bag's beats
    bcg estimate simulate|train ...           simulated BP cohorts; the ridge estimator
    bcg estimate evaluate [--train D.npz] [--test NAME=D.npz ...] [--quick] [--mimic]
                                              the estimators on held-out subjects: report,
                                              Bland-Altman figures (bench/results)
    bcg import csv FILE ... --out BAG         recorded BP (CSV) -> BP bag
    bcg import wfdb RECORD ... --out BAG      recorded BP (PhysioNet WFDB) -> BP bag
    bcg import csv|wfdb|bag SOURCE --signal KIND --unit U ... --out BAG
                                              measured scale / wrist BCG (+ ECG, BP) ->
                                              /measured/* topics
    bcg paper [--out DIR]                     the paper's analyses: report, JSON, figures
    bcg bench [--json] [--quick]              benchmarks against floors measured in the run
    bcg sample-bags [--out DIR]               rebuild the shipped sample bags
    bcg record --out DIR [--topics ...]       record topics into a crash-safe MCAP bag
    bcg bag repair BAG [--out OUT]            recover a bag left by a killed recorder
    bcg info BAG [--json]                     topics, types, counts and time span of a bag
    bcg echo BAG [--topic T ...] [--json]     print the messages of a bag (arrays summarised)

One module per group of subcommands: :mod:`~bcg_nodes.cli.demo` (demo, sample-bags),
:mod:`~bcg_nodes.cli.graph` (replay, node, monitor, record), :mod:`~bcg_nodes.cli.model`,
:mod:`~bcg_nodes.cli.simulate`, :mod:`~bcg_nodes.cli.features`, :mod:`~bcg_nodes.cli.compare`,
:mod:`~bcg_nodes.cli.fit`, :mod:`~bcg_nodes.cli.estimate` (estimate; its simulate and train
in :mod:`~bcg_nodes.cli.estimate_data`),
:mod:`~bcg_nodes.cli.records` (import csv, import wfdb), :mod:`~bcg_nodes.cli.paper`,
:mod:`~bcg_nodes.cli.bench`, :mod:`~bcg_nodes.cli.bags` (info, echo, bag repair),
:mod:`~bcg_nodes.cli.up`, :mod:`~bcg_nodes.cli.param`; what
they share is in :mod:`~bcg_nodes.cli.common`.

Units: SI in bags and JSON (Pa, N, m, m/s^2, s); tables label their units (ms, µm, mm/s²,
mmHg). Exit codes: 0 success; 1 the input could not be used (one line on stderr says why:
one of the project's errors, :mod:`bcg_nodes.core.errors`, or a file that cannot be read);
2 wrong command-line usage; 3 a bug (any other exception: its traceback, then one line);
4 the job stopped before the end of its input (``bcg replay --timeout``: the recording is
marked incomplete); 130 interrupted by Ctrl-C (one line; an unfinished output is discarded
or marked incomplete). ``bcg record``, ``bcg node`` and ``bcg monitor``, which run until
stopped, take Ctrl-C as their normal stop: exit 0 (the recorder closes a complete bag).
Outputs follow one rule (:mod:`bcg_msgs_py.output`): an existing one is replaced only with
``--overwrite``, only if it holds nothing but what the command writes, never the input, and
only once the new one is complete.
"""

# The Ctrl-C guard below is set before the imports that take time:
# ruff: noqa: E402
from __future__ import annotations

import signal
import sys


def _interrupted_while_starting(signum: int, frame: object) -> None:
    """Ctrl-C before :func:`main` runs (the subcommands' modules take ~0.3 s to import):
    one line and exit 130, as later; nothing has been written yet."""
    print('bcg: interrupted (Ctrl-C) while starting; nothing was written', file=sys.stderr)
    raise SystemExit(130)


# Only as the command (the console script, or ``python -m bcg_nodes.cli`` while it starts),
# set before the heavy imports below; main() hands Ctrl-C back to KeyboardInterrupt.
if sys.argv and sys.argv[0].rsplit('/', 1)[-1] in ('bcg', '-m'):
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupted_while_starting)

import argparse
import traceback
from collections.abc import Callable, Sequence

from bcg_nodes.cli import (
    bags,
    bench,
    compare,
    demo,
    estimate,
    features,
    fit,
    graph,
    model,
    paper,
    param,
    records,
    simulate,
    topic,
    up,
)
from bcg_nodes.cli.common import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK
from bcg_nodes.core.errors import LimbBcgError
from bcg_nodes.runtime import ensure_local_discovery

__all__ = ['main', 'parser', 'run']

_PASSTHROUGH: dict[tuple[str, ...], Callable[[list[str]], int]] = {
    ('record',): graph.record,
    ('bag', 'repair'): bags.repair,
    ('monitor',): graph.monitor,
    ('node',): graph.node,
    ('bench',): bench.bench,
}
"""Subcommands that parse their own options (and ``--ros-args``): words -> run(rest)."""


def parser() -> argparse.ArgumentParser:
    """The ``bcg`` argument parser: every subcommand, ``args.run(args)`` runs the chosen one."""
    p = argparse.ArgumentParser(
        prog='bcg',
        description='limb-bcg: aortic blood pressure -> limb ballistocardiogram '
        '(ROS 2 Jazzy). Units are SI throughout (Pa, N, m, m/s^2, s).',
    )
    sub = p.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for module in (
        demo,
        graph,
        paper,
        bags,
        bench,
        model,
        simulate,
        features,
        compare,
        fit,
        estimate,
        records,
        topic,
        param,
        up,
    ):
        module.register(sub)
    return p


def run(argv: Sequence[str]) -> int:
    """Run a (non-passthrough) subcommand as if from the command line; errors propagate."""
    args = parser().parse_args(list(argv))
    return args.run(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``bcg`` command line; returns the exit code (see the module docstring)."""
    if signal.getsignal(signal.SIGINT) is _interrupted_while_starting:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    ensure_local_discovery()
    argv = list(sys.argv[1:] if argv is None else argv)
    words = next((w for w in _PASSTHROUGH if tuple(argv[: len(w)]) == w), None)
    if words is not None:
        return _guarded(' '.join(words), lambda: _PASSTHROUGH[words](argv[len(words) :]))
    try:
        args = parser().parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted(argv[0] if argv else '')
    return _guarded(args.command, lambda: args.run(args))


def _guarded(name: str, job: Callable[[], int]) -> int:
    """``job()``'s exit code; a project error or an unreadable file is one line on stderr
    and exit 1, any other exception a bug: its traceback, one line and exit 3."""
    try:
        return job()
    except KeyboardInterrupt:
        return _interrupted(name)
    except BrokenPipeError:  # `bcg echo ... | head`
        sys.stderr.close()
        return EXIT_OK
    except (LimbBcgError, OSError) as exc:
        print(f'bcg {name}: error: {_one_line(exc)}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        traceback.print_exc()
        print(
            f'bcg {name}: internal error (a bug, not a problem with the input): '
            f'{type(exc).__name__}: {_one_line(exc)}',
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _interrupted(name: str) -> int:
    """Ctrl-C: one line, exit 130 (the writers have already discarded their unfinished
    output, or marked it incomplete)."""
    prefix = f'bcg {name}' if name else 'bcg'
    print(
        f'{prefix}: interrupted (Ctrl-C); nothing unfinished was left as complete', file=sys.stderr
    )
    return EXIT_INTERRUPTED


def _one_line(exc: BaseException) -> str:
    """What went wrong, on one line; an OSError names its file."""
    if isinstance(exc, OSError) and exc.filename is not None:
        return f'{exc.filename}: {exc.strerror or exc}'
    return str(exc).replace('\n', ' ')
