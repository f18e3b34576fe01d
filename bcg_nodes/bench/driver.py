"""A ``bcg bench`` run: the sections in order (each measures in child processes of its own),
and the report with the machine, the targets and the verdict."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from bcg_nodes.bench import core, graph, latency, memory, processes
from bcg_nodes.bench.common import CHUNKS, PLANS, Run
from bcg_nodes.bench.report import TARGETS, verdict

__all__ = ['SECTIONS', 'machine', 'run_all']

SECTIONS: dict[str, Callable[[Run], dict[str, Any]]] = {
    'core': core.section,
    'graph': graph.section,
    'latency': latency.section,
    'memory': memory.section,
    'processes': processes.section,
}
"""Section name -> its parent side (which returns its report entries), in run order: memory
reads the graph's rows, processes the latency's hops."""


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    mem = ''
    try:
        mem = Path('/proc/meminfo').read_text().splitlines()[0].split(':')[1].strip()
    except (OSError, IndexError):
        pass
    return {
        'cpu': model,
        'cores': os.cpu_count(),
        'memory': mem,
        'python': platform.python_version(),
        'numpy': np.__version__,
        'scipy': scipy.__version__,
        'rclpy': version('ros-rclpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'kernel': platform.release(),
        'date': time.strftime('%Y-%m-%d %H:%M:%S'),
    }


def run_all(
    mode: str, sections: Sequence[str], workdir: Path, chunks: Sequence[int] = CHUNKS
) -> dict[str, Any]:
    """Run ``sections`` (in :data:`SECTIONS` order) in ``mode`` ('full' or 'quick'), keeping
    bags and recordings in ``workdir``; the report."""
    run = Run(
        PLANS[mode],
        workdir,
        chunks,
        report={'mode': mode, 'machine': machine(), 'targets': dict(TARGETS)},
    )
    t_start = time.monotonic()
    for name, section in SECTIONS.items():
        if name in sections:
            run.report.update(section(run))
    run.report['elapsed_s'] = time.monotonic() - t_start
    run.report['verdict'] = verdict(run.report)
    return run.report
