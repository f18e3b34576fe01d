"""What the bench's sections share: the data (generated BP, its bag, the topics), the
durations of a full and a quick run, the set-up of a bench process (DDS environment, an
rclpy context), the measurements (peak RSS, CPU time, percentiles), and running a
measurement in a fresh process.

Every section measures in a child process of its own (``python -m bcg_nodes.bench --_child
MODULE:FUNCTION ARGS``, :func:`run_child`), so that one section's memory and DDS state never
touch another's. This module imports only the standard library and numpy up front: a child
(the memory section measures its own peak RSS) loads what its measurement needs and no more.
"""

from __future__ import annotations

import importlib
import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bcg_nodes.domains import claim_process_domain
from bcg_nodes.runtime import ensure_local_discovery, spin_until, to_json
from bcg_nodes.topics import BEATS, FORCE, FORCE_ASCENDING, FORCE_DESCENDING, LIMB, PRESSURE

__all__ = [
    'CHUNKS',
    'DATA_TOPICS',
    'FS',
    'PLANS',
    'Run',
    'child_command',
    'child_main',
    'cpu_seconds',
    'ensure_environment',
    'events_context',
    'generate_bp',
    'peak_rss_mb',
    'percentiles',
    'progress',
    'run_child',
    'spin',
    'write_bp_bag',
]

FS = 1000.0
"""Sample rate of the bench's BP (Hz)."""
CHUNKS = (10, 50, 100, 500)
"""Chunk sizes (samples) of the graph sweep."""
DATA_TOPICS = (PRESSURE, FORCE, FORCE_ASCENDING, FORCE_DESCENDING, LIMB, BEATS)
"""Every topic the pipeline publishes data on: what is counted, recorded and must not be lost."""

PLANS: dict[str, dict[str, Any]] = {
    'full': dict(
        core_s=3600.0,
        repeat=7,
        graph_s={10: 300.0, 50: 1200.0, 100: 3600.0, 500: 3600.0},
        latency_s=20.0,
        memory_short_s=600.0,
        memory_long_s=6 * 3600.0,
        import_short_s=3600.0,
        import_long_s=6 * 3600.0,
        proc_s=300.0,
        proc_latency_s=15.0,
        bag_s=3600.0,
    ),
    'quick': dict(
        core_s=120.0,
        repeat=3,
        graph_s={10: 10.0, 50: 30.0, 100: 60.0, 500: 120.0},
        latency_s=5.0,
        memory_short_s=60.0,
        memory_long_s=600.0,
        import_short_s=120.0,
        import_long_s=600.0,
        proc_s=20.0,
        proc_latency_s=4.0,
        bag_s=120.0,
    ),
}
"""Durations (s of data) and repeats per mode; the graph's per chunk size."""


def progress(text: str) -> None:
    """One line of progress on stderr (a child's lines are passed on by :func:`run_child`)."""
    print(f'[bench {time.strftime("%H:%M:%S")}] {text}', file=sys.stderr, flush=True)


def ensure_environment() -> None:
    """Loopback discovery (unless the environment says otherwise) and a DDS domain of this
    run's own, leased for the process (:func:`bcg_nodes.domains.claim_process_domain`): the
    child processes of a run join their parent's, two runs side by side never share one."""
    ensure_local_discovery()
    claim_process_domain({'bench': Path(sys.argv[0]).name})


def events_context(**options: Any) -> tuple[Any, Any]:
    """A fresh rclpy context on this run's domain (``options`` go to ``rclpy.init``) and an
    ``EventsExecutor`` on it."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']), **options)
    return context, EventsExecutor(context=context)


def spin(executor: Any, done: Callable[[], bool], timeout: float) -> bool:
    """:func:`bcg_nodes.runtime.spin_until` in 5 ms steps (the bench's graphs run flat out)."""
    return spin_until(executor, done, timeout, step=0.005)


def peak_rss_mb() -> float:
    """Peak resident set size of this process (VmHWM, MB)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_seconds() -> float:
    """User + system CPU time of this process so far (s)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def percentiles(values: Sequence[float]) -> dict[str, float | int | None]:
    """p50, p99 and max (ms) of durations in s, and how many there are."""
    if not len(values):
        return {'p50_ms': None, 'p99_ms': None, 'max_ms': None, 'n': 0}
    a = np.asarray(values, dtype=float) * 1e3
    return {
        'p50_ms': float(np.percentile(a, 50)),
        'p99_ms': float(np.percentile(a, 99)),
        'max_ms': float(a.max()),
        'n': int(a.size),
    }


def generate_bp(seconds: float, fs: float = FS, seed: int = 1):
    """Generated aortic BP (P0, P1, P2 in Pa) of one typical subject."""
    from bcg_nodes.core.schedule import Variability
    from bcg_nodes.core.subject import Subject, simulate

    return simulate(
        Subject(), fs, seconds, first_onset=0.3, variability=Variability.typical(), rng=seed
    )


def write_bp_bag(path: Path, seconds: float, fs: float = FS) -> Path:
    """A BP bag of ``seconds`` of generated BP at ``fs`` (recorded in 500-sample chunks;
    the playback re-chunks); kept if ``path`` already holds one."""
    import bcg_msgs_py as bm
    from bcg_nodes.bags import write_pressure

    if (path / 'metadata.yaml').is_file():
        return path
    waves = generate_bp(seconds, fs)
    with bm.BagWriter(path) as writer:
        write_pressure(
            writer, waves.p0, waves.p1, waves.p2, fs, chunk_size=500, start_ns=1_000_000_000
        )
    return path


# -- a measurement in a fresh process -------------------------------------------------------


def child_command(function: Callable[..., Any], **args: Any) -> list[str]:
    """The command that runs ``function(**args)`` (a function of a bench module, its
    arguments JSON) in a fresh Python process, which prints the result as JSON."""
    target = f'{function.__module__}:{function.__qualname__}'
    return [sys.executable, '-m', 'bcg_nodes.bench', '--_child', target, to_json(args)]


def run_child(
    function: Callable[..., Any],
    *,
    timeout: float = 900.0,
    env: dict[str, str] | None = None,
    **args: Any,
) -> Any:
    """Run ``function(**args)`` in a fresh process (:func:`child_command`; ``env`` on top of
    this environment); its result. The child's progress lines go on to stderr."""
    proc = subprocess.run(
        child_command(function, **args),
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    if proc.returncode != 0:
        raise RuntimeError(f'bench child {function.__qualname__} failed:\n{proc.stderr[-3000:]}')
    for line in proc.stderr.splitlines():
        if line.startswith('[bench'):
            print(line, file=sys.stderr, flush=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def child_main(target: str, args: str) -> int:
    """The child's side of :func:`run_child`: ``target`` (``'module:function'`` in this
    package) called with the JSON ``args``; its result printed as one line of JSON."""
    module, name = target.split(':')
    if module.split('.')[:2] != ['bcg_nodes', 'bench']:
        raise ValueError(f'not a bench function: {target!r}')
    result = getattr(importlib.import_module(module), name)(**json.loads(args))
    print(to_json(result), flush=True)
    return 0


# -- the parent's side of a run -------------------------------------------------------------


@dataclass
class Run:
    """One ``bcg bench`` run as its sections see it: the durations of its mode (``plan``),
    the work directory, the graph sweep's chunk sizes and the report so far (a later section
    reads an earlier one's figures)."""

    plan: dict[str, Any]
    workdir: Path
    chunks: Sequence[int] = CHUNKS
    report: dict[str, Any] = field(default_factory=dict)
    bags: dict[float, str] = field(default_factory=dict)

    def bag(self, seconds: float) -> str:
        """A BP bag of exactly ``seconds`` of data (written once per length)."""
        if seconds not in self.bags:
            progress(f'writing a {seconds:g} s BP bag at {FS:g} Hz')
            self.bags[seconds] = str(write_bp_bag(self.workdir / f'bp_{seconds:g}s', seconds))
        return self.bags[seconds]
