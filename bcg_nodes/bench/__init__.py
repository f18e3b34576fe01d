"""``bcg bench``: speed and memory of the model core and the node graph, each figure against
a floor measured in the same run (issue 7).

Sections, a module each (each measures in a subprocess of its own, so one section's memory
and DDS state never touch another's):

1. :mod:`~bcg_nodes.bench.core` — samples/s of the aorta + body filter, the body filter alone
   and the whole core with the wave analysis, on one long generated BP array (1 kHz), against
   ``scipy.signal.lfilter`` of a filter of the same order on the same data in the same chunks.
2. :mod:`~bcg_nodes.bench.graph` — BP replayed from a bag as fast as the graph consumes
   through playback -> aorta -> body -> wave_analysis plus the recorder, all in one process
   on rclpy's ``EventsExecutor``: real-time factor and messages lost, against a pass-through
   graph (:mod:`~bcg_nodes.bench.passthrough`) that only forwards bytes. Swept over chunk
   sizes.
3. :mod:`~bcg_nodes.bench.latency` — the graph live at rate 1.0: per-hop and end-to-end
   p50 / p99 from publication times, CPU share per node; without and with the recorder.
4. :mod:`~bcg_nodes.bench.memory` — peak RSS of a process streaming a short vs a long stretch
   of data through the core, and of the graph replaying a short vs a long stretch.
5. :mod:`~bcg_nodes.bench.processes` — the pipeline as one process per node over DDS
   (loopback) vs all in one process: replay throughput and live per-hop latency.

:mod:`~bcg_nodes.bench.driver` runs them, :mod:`~bcg_nodes.bench.report` judges and prints
the report, :mod:`~bcg_nodes.bench.common` and :mod:`~bcg_nodes.bench.probe` hold what the
sections share. Apart from ``bcg bench``: :mod:`~bcg_nodes.bench.soak` (hours of data through
the graph) and :mod:`~bcg_nodes.bench.eval_onsets` (the onset detector's Se / PPV).

``--quick`` shrinks every duration (about a minute in all); ``--json`` prints the report as
JSON. Progress goes to stderr. DDS discovery stays on loopback and the run takes a domain of
its own (from the pid) unless the environment says otherwise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from bcg_nodes.bench.common import CHUNKS, child_main, ensure_environment
from bcg_nodes.runtime import to_json

__all__ = ['main']


def main(argv: Sequence[str] | None = None) -> int:
    """``bcg bench [--quick] [--json] [--sections ...] [--chunks ...] [--workdir DIR]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ensure_environment()
    if argv[:1] == ['--_child']:  # a section's measurement, in a process of its own
        return child_main(argv[1], argv[2])
    # the sections' modules, here and not at the top: a child loads only what it measures
    from bcg_nodes.bench.driver import SECTIONS, run_all
    from bcg_nodes.bench.report import format_report

    parser = argparse.ArgumentParser(
        prog='bcg bench',
        description='speed and memory of the model core and the node graph, each figure '
        'against a floor measured in the same run',
    )
    parser.add_argument('--quick', action='store_true', help='short durations (< 60 s)')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    parser.add_argument(
        '--sections',
        nargs='+',
        choices=list(SECTIONS),
        default=list(SECTIONS),
        metavar='SECTION',
        help=f'run only these sections ({", ".join(SECTIONS)}; default: all)',
    )
    parser.add_argument(
        '--chunks',
        nargs='+',
        type=int,
        default=list(CHUNKS),
        help='chunk sizes of the graph sweep (samples)',
    )
    parser.add_argument(
        '--workdir',
        type=Path,
        default=None,
        help='keep the bag and recordings here (default: a temporary dir)',
    )
    args = parser.parse_args(argv)
    mode = 'quick' if args.quick else 'full'
    if args.workdir is not None:
        args.workdir.mkdir(parents=True, exist_ok=True)
        report = run_all(mode, args.sections, args.workdir, args.chunks)
    else:
        with tempfile.TemporaryDirectory(prefix='bcg-bench-') as tmp:
            report = run_all(mode, args.sections, Path(tmp), args.chunks)
    print(to_json(report, indent=2) if args.json else format_report(report))
    return 0
