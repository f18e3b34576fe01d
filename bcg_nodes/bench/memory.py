"""Section 4, **memory**: peak RSS (``VmHWM``) of a fresh process per duration.

The core (aorta, body filter, wave analysis, in 500-sample chunks) streaming a short vs a
long stretch of data (10 minutes vs 6 hours in a full run; the graph replays at a few hundred
times real time, too slow for 6 h within the time budget), and the graph with the recorder
replaying a short stretch vs the graph sweep's long 500-sample replay.
"""

from __future__ import annotations

import time
from typing import Any

from bcg_nodes.bench.common import FS, Run, generate_bp, peak_rss_mb, progress, run_child
from bcg_nodes.bench.core import CoreStream

__all__ = ['section', 'stream_core']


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
