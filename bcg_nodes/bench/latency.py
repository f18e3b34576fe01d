"""Section 3, **latency**: the graph live at rate 1.0 (1 kHz, 50-sample chunks).

Per hop and end to end, p50 / p99, from each publication's wall time (the probe's hook on
``Publisher.publish``), the pressure chunk's stamp mapped to wall time by the playback's
start; from a beat's end (its next onset) to its features; CPU share per node (time inside
its callbacks over wall time). The first :data:`WARMUP_S` of data are start-up and not
counted. Run for the pipeline and again with the recorder in the same process.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.bench.common import (
    FS,
    Run,
    cpu_seconds,
    percentiles,
    progress,
    run_child,
    spin,
)
from bcg_nodes.bench.graph import pipeline
from bcg_nodes.bench.probe import Probe
from bcg_nodes.core.discretisation import LATENCY
from bcg_nodes.harness import Graph
from bcg_nodes.topics import BEATS, FORCE, LIMB, PRESSURE

__all__ = ['WARMUP_S', 'latencies', 'live', 'live_pair', 'section']

WARMUP_S = 2.0
"""The first 2 s of data are start-up (first calls), not counted."""

Publications = dict[str, list[tuple[float, bytes]]]
"""``(time.monotonic(), CDR bytes)`` of every publication, per data topic."""


def _first_publications(
    records: Publications,
) -> tuple[dict[str, dict[int, float]], dict[int, int], list[tuple[float, int]]]:
    """The first publication time of each chunk by its first sample index, per chunk
    topic; the pressure chunks' stamps by first sample index; (time, beat end stamp) per
    beat."""
    pub: dict[str, dict[int, float]] = {t: {} for t in (PRESSURE, FORCE, LIMB)}
    stamps: dict[int, int] = {}
    for topic in pub:
        for when, data in records.get(topic, []):
            stamp, first, n = bm.chunk_header(data)
            if n:
                pub[topic].setdefault(first, when)
                if topic == PRESSURE:
                    stamps.setdefault(first, stamp)
    beats = []
    for when, data in records.get(BEATS, []):
        msg = bm.typestore().deserialize_cdr(data, bm.BEAT_FEATURES)
        beats.append((when, bm.stamp_to_ns(msg.header.stamp) + round(msg.duration * 1e9)))
    return pub, stamps, beats


def latencies(records: Publications, start: tuple[float, int]) -> dict[str, Any]:
    """Per-hop and end-to-end latencies (p50 / p99) from publication times, after the first
    :data:`WARMUP_S` of data; ``start`` is the playback's (wall time, stamp in ns) of its
    first chunk, which maps a stamp to the wall time it stands for."""
    pub, stamps, beats = _first_publications(records)
    wall0, data0 = start

    def wall_of(stamp: int) -> float:
        return wall0 + (stamp - data0) / 1e9

    if stamps:
        begin = min(stamps.values()) + round(WARMUP_S * 1e9)
        keep = {k for k, v in stamps.items() if v >= begin}
        first_kept = min(keep, default=0)
        pub = {
            PRESSURE: {k: t for k, t in pub[PRESSURE].items() if k in keep},
            FORCE: {k: t for k, t in pub[FORCE].items() if k >= first_kept},
            LIMB: {k: t for k, t in pub[LIMB].items() if k + LATENCY >= first_kept},
        }
        beats = [(t, e) for t, e in beats if e >= begin]
    playback = [t - wall_of(stamps[k]) for k, t in pub[PRESSURE].items()]
    aorta = [pub[FORCE][k] - t for k, t in pub[PRESSURE].items() if k in pub[FORCE]]
    body, end = [], []
    for k, t in pub[LIMB].items():
        src = k + LATENCY if k else 0  # limb chunk k is the output of force chunk k + 4
        if src in pub[FORCE]:
            body.append(t - pub[FORCE][src])
        if src in stamps:
            end.append(t - wall_of(stamps[src]))
    return {
        'hops_ms': {
            'playback (stamp -> pressure published)': percentiles(playback),
            'aorta (pressure -> force published)': percentiles(aorta),
            'body (force -> limb published)': percentiles(body),
        },
        'end_to_end_ms': {
            'pressure stamp -> limb published': percentiles(end),
            'beat end -> features published': percentiles([t - wall_of(e) for t, e in beats]),
        },
        'beats': len(beats),
    }


def live(seconds: float, bag: str, workdir: str, record: bool) -> dict[str, Any]:
    """The real graph live at rate 1.0 for ``seconds``, 50-sample chunks, with the recorder
    (into ``workdir``) if ``record``; publication-time hops (in a child process)."""
    probe = Probe.fresh(record_publish=True)
    names, params = pipeline(
        bag, rate=1.0, chunk=50, record=record, out=Path(workdir) / 'rec_latency'
    )
    with Graph(nodes=names, params=params, collect=(), executor='events') as g:
        playback = g.nodes['bp_playback']
        spin(g.executor, lambda: playback.started is not None, 20.0)
        busy0 = dict(probe.busy)
        cpu0 = cpu_seconds()
        t0 = time.monotonic()
        spin(g.executor, lambda: False, seconds)
        wall = time.monotonic() - t0
        cpu = cpu_seconds() - cpu0
        busy = {k: v - busy0.get(k, 0.0) for k, v in probe.busy.items()}
        start = playback.started
        if record:
            g.nodes['recorder'].finish()
    result = latencies(probe.publish_times, start)
    result.update(
        {
            'seconds': wall,
            'chunk': 50,
            'fs_hz': FS,
            'recorder': record,
            'cpu_share_by_node': {k: v / wall for k, v in sorted(busy.items())},
            'longest_callback_ms_by_node': {k: v * 1e3 for k, v in sorted(probe.longest.items())},
            'callbacks_over_1ms': dict(probe.slow),
            'process_cpu_share': cpu / wall,
        }
    )
    return result


def live_pair(seconds: float, bag: str, workdir: str) -> dict[str, Any]:
    """:func:`live` for the pipeline, then with the recorder, in this process."""
    return {
        'pipeline': live(seconds, bag, workdir, False),
        'recorder': live(seconds, bag, workdir, True),
    }


def section(run: Run) -> dict[str, Any]:
    """One child process: the pipeline live, then with the recorder."""
    seconds = run.plan['latency_s']
    progress(f'latency: live at rate 1.0 for {seconds:g} s, pipeline; then with the recorder')
    both = run_child(
        live_pair, seconds=seconds, bag=run.bag(run.plan['bag_s']), workdir=str(run.workdir)
    )
    return {'latency': both['pipeline'], 'latency_with_recorder': both['recorder']}
