"""Section 4, **memory**: peak RSS (``VmHWM``) of a fresh process per duration.

The core (aorta, body filter, wave analysis, in 500-sample chunks) streaming a short vs a
long stretch of data (10 minutes vs 6 hours in a full run; the graph replays at a few hundred
times real time, too slow for 6 h within the time budget), and the graph with the recorder
replaying a short stretch vs the graph sweep's long 500-sample replay. And ``bcg import csv``
of a 1 kHz CSV (time column, mmHg) of 1 h vs 6 h in a full run (2 min vs 10 min quick): peak
RSS of the import against a fresh interpreter that has loaded the same modules (the
baseline, measured in the same run), so the ratio says what the import itself holds.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bcg_nodes.bench.common import FS, Run, generate_bp, peak_rss_mb, progress, run_child
from bcg_nodes.bench.core import CoreStream

__all__ = ['idle_import', 'import_csv', 'section', 'stream_core', 'write_bp_csv']


def stream_core(seconds: float, chunk: int = 500) -> dict[str, Any]:
    """Stream ``seconds`` of BP through the core in ``chunk``-sample chunks (in a child
    process); the BP is one generated minute repeated (indices keep increasing), so the
    input is the same size whatever the duration."""
    piece = generate_bp(60.0)  # the same minute of BP for every duration
    rss0 = peak_rss_mb()
    stream = CoreStream(FS)
    total, n = int(seconds * FS), piece.p0.size
    t0 = time.monotonic()
    while stream.samples_in < total:
        s = stream.samples_in % n
        size = min(chunk, n - s, total - stream.samples_in)
        stream.process(piece.p0[s : s + size], piece.p1[s : s + size], piece.p2[s : s + size])
        stream.analyzer.spans.clear()  # as the node does once it has counted them
    return {
        'seconds_of_data': seconds,
        'chunk': chunk,
        'beats': stream.beats,
        'wall_s': time.monotonic() - t0,
        'peak_rss_mb': peak_rss_mb(),
        'rss_before_mb': rss0,
    }


def write_bp_csv(path: Path, seconds: float, fs: float = FS) -> Path:
    """A CSV ``time [s],p0 [mmHg]`` of ``seconds`` at ``fs``: one generated minute of aortic
    BP repeated (times keep increasing), written minute by minute."""
    from bcg_nodes.core.units import pa_to_mmhg

    minute = pa_to_mmhg(generate_bp(60.0, fs).p0)
    n, total = minute.size, int(seconds * fs)
    with path.open('w') as f:
        f.write('time [s],p0 [mmHg]\n')
        for a in range(0, total, n):
            k = min(n, total - a)
            f.write('\n'.join(f'{(a + i) / fs:.3f},{minute[i]:.2f}' for i in range(k)) + '\n')
    return path


def _child_peak_mb(command: list[str]) -> tuple[float, float]:
    """(peak RSS in MB, wall s) of running `command` (this process's only child then)."""
    t0 = time.monotonic()
    subprocess.run(command, check=True, capture_output=True, text=True)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0, time.monotonic() - t0


def idle_import() -> dict[str, Any]:
    """The baseline: peak RSS of an interpreter that loads what the import loads, and stops."""
    code = 'import bcg_msgs_py, bcg_nodes.bags, bcg_nodes.cli, bcg_nodes.core.bp_import'
    peak, _ = _child_peak_mb([sys.executable, '-c', code])
    return {'peak_rss_mb': peak}


def import_csv(path: str, out: str) -> dict[str, Any]:
    """``bcg import csv PATH --out OUT`` as a process of its own: its peak RSS and time."""
    command = [sys.executable, '-m', 'bcg_nodes.cli', 'import', 'csv', path, '--out', out]
    peak, wall = _child_peak_mb([*command, '--overwrite'])
    return {'wall_s': wall, 'peak_rss_mb': peak}


def _import_section(run: Run) -> dict[str, Any]:
    """Peak RSS of importing a short and a long CSV, against the idle baseline."""
    idle = run_child(idle_import)['peak_rss_mb']
    rows = {}
    for key in ('short', 'long'):
        seconds = run.plan[f'import_{key}_s']
        path = run.workdir / f'bp_{seconds:g}s.csv'
        progress(f'memory: writing a {seconds:g} s CSV at {FS:g} Hz')
        t0 = time.monotonic()
        write_bp_csv(path, seconds)
        written = time.monotonic() - t0
        progress(f'memory: bcg import csv of {seconds:g} s ({path.stat().st_size / 1e6:.0f} MB)')
        got = run_child(
            import_csv, timeout=7200.0, path=str(path), out=str(run.workdir / f'imported_{key}')
        )
        rows[key] = {
            'seconds_of_data': seconds,
            'csv_mb': path.stat().st_size / 1e6,
            'csv_write_s': written,
            'import_s': got['wall_s'],
            'peak_rss_mb': got['peak_rss_mb'],
            'vs_idle': got['peak_rss_mb'] / idle,
        }
        path.unlink()
    short, long = rows['short'], rows['long']
    per_s = (long['import_s'] + long['csv_write_s']) / long['seconds_of_data']
    return {
        'what': 'bcg import csv of a 1 kHz CSV (time column, mmHg), a fresh process per file, '
        'against an idle interpreter with the same modules loaded',
        'idle_mb': idle,
        'short': short,
        'long': long,
        'long_vs_short': long['peak_rss_mb'] / short['peak_rss_mb'],
        'growth_mb': long['peak_rss_mb'] - short['peak_rss_mb'],
        'estimated_24h_s': per_s * 86400.0,
    }


def _growth(short: dict[str, Any], long: dict[str, Any]) -> dict[str, Any]:
    """The short and the long run's data and peak RSS, and the growth between them (MB)."""
    keep = ('seconds_of_data', 'peak_rss_mb')
    return {
        'short': {k: short[k] for k in keep},
        'long': {k: long[k] for k in keep},
        'growth_mb': long['peak_rss_mb'] - short['peak_rss_mb'],
    }


def section(run: Run) -> dict[str, Any]:
    """The core short and long; the graph too if the sweep ran at chunk 500."""
    mem = {}
    for key in ('short', 'long'):
        seconds = run.plan[f'memory_{key}_s']
        progress(f'memory: core streaming {seconds:g} s of data')
        mem[key] = run_child(stream_core, seconds=seconds)
    entry: dict[str, Any] = {
        'what': 'core streaming (aorta, body filter, wave analysis; 500-sample chunks) in '
        'a fresh process per duration',
        'short': mem['short'],
        'long': mem['long'],
        'growth_mb': mem['long']['peak_rss_mb'] - mem['short']['peak_rss_mb'],
    }
    entry['import'] = _import_section(run)
    rows = {r['chunk']: r for r in run.report.get('graph', {}).get('rows', [])}
    if 500 in rows:  # the graph too: a short replay vs the sweep's long one
        # here, not at the top: the child measuring the core's memory loads no rclpy
        from bcg_nodes.bench.graph import replay

        seconds = run.plan['memory_short_s']
        progress(f'memory: graph replay of {seconds:g} s (chunk 500)')
        short = run_child(
            replay,
            kind='real',
            chunk=500,
            seconds=seconds,
            bag=run.bag(seconds),
            workdir=str(run.workdir),
        )
        entry['graph'] = {
            'what': 'the graph with the recorder, chunk 500, a fresh process per run',
            **_growth(short, rows[500]),
        }
    return {'memory': entry}
