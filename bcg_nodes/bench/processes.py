"""Section 5, **processes**: the pipeline as one process per node over DDS (loopback) vs all
in one process.

aorta, body and wave_analysis run as three processes (:func:`node_process`), the playback
in the section's child. Live per-hop latency first (rate 1.0, 50-sample chunks, from the
publication times every process records on the shared monotonic clock), then replay
throughput (rate 0, paced on ``/bcg/limb``, arrival at a listener node) from where the live
part stopped; the same replay in one process is :func:`bcg_nodes.bench.graph.replay`
without the recorder.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

import bcg_msgs_py as bm
from bcg_nodes.bench.common import (
    FS,
    Run,
    child_command,
    events_context,
    progress,
    run_child,
    spin,
)
from bcg_nodes.bench.graph import replay
from bcg_nodes.bench.latency import Publications, latencies
from bcg_nodes.bench.probe import Probe
from bcg_nodes.harness import node_class
from bcg_nodes.nodes.playback import PlaybackNode
from bcg_nodes.runtime import shutdown, stop_processes, to_json
from bcg_nodes.topics import BEATS, FORCE, LIMB, TOPIC_TYPES, message_class

__all__ = ['multi_process', 'node_process', 'section']

NODES = ('aorta', 'body', 'wave_analysis')
"""The pipeline nodes that run as processes of their own."""


def node_process(name: str, params: dict[str, Any], record: str) -> None:
    """One pipeline node as its own process on the EventsExecutor (as in one process). Says
    ``ready`` on stdout once built, runs until SIGINT or SIGTERM, then writes its data
    publications (wall time on CLOCK_MONOTONIC, shared by all processes; bytes as hex) to
    ``record`` (JSON)."""
    probe = Probe.fresh(record_publish=True)
    context, executor = events_context(signal_handler_options=SignalHandlerOptions.NO)
    stop = {'now': False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    node = node_class(name)(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    executor.add_node(node)
    print('ready', flush=True)
    while not stop['now']:
        executor.spin_once(timeout_sec=0.05)
    Path(record).write_text(to_json(probe.publish_times))
    shutdown(context, [node], executor)


def _playback(context: Any, bag: str, rate: float, chunk: int, offset: float) -> PlaybackNode:
    """The playback from ``offset`` s of ``bag``: live at ``rate`` 1.0 in 50-sample chunks
    (after the graph between processes has had 3 s to connect), or as fast as the graph
    consumes at rate 0 in ``chunk``-sample chunks; paced on /bcg/limb, no /clock."""
    params = {
        'bag': bag,
        'rate': rate,
        'chunk_size': 50 if rate else chunk,
        'start_offset_s': offset,
        'publish_clock': False,
        'pace_topics': [LIMB],
        'max_ahead_s': 2.0,
        'wait_for_subscribers': 2,
        'start_settle_s': 3.0 if rate else 0.0,
    }
    return PlaybackNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )


def multi_process(
    throughput_s: float, latency_s: float, chunk: int, bag: str, workdir: str
) -> dict[str, Any]:
    """The section's measurement (in a child process): live latency for ``latency_s``, then
    replay throughput over ``throughput_s`` of data in ``chunk``-sample chunks."""
    probe = Probe.fresh(record_publish=True)
    records = {name: Path(workdir) / f'pub_{name}.json' for name in NODES}
    procs = [
        subprocess.Popen(
            child_command(
                node_process, name=name, params={'qos_depth': 2000}, record=str(records[name])
            ),
            stdout=subprocess.PIPE,
            text=True,
        )
        for name in NODES
    ]
    result: dict[str, Any] = {
        'chunk': chunk,
        'processes': 4,
        'executor': 'EventsExecutor in every process',
    }
    context, executor = events_context()
    seen = {'end': 0}  # end of the limb stream so far (sample index)
    listener = Node('bench_listener', context=context)

    def on_limb(data: bytes) -> None:
        _, first, n = bm.chunk_header(data)
        seen['end'] = max(seen['end'], first + n)

    listener.create_subscription(
        message_class(TOPIC_TYPES[LIMB]),
        LIMB,
        on_limb,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        raw=True,
    )
    executor.add_node(listener)
    try:
        for p in procs:
            p.stdout.readline()  # 'ready'
        for rate, seconds, offset in ((1.0, latency_s, 0.0), (0.0, throughput_s, latency_s + 1.0)):
            play = _playback(context, bag, rate, chunk, offset)
            executor.add_node(play)
            spin(
                executor,
                lambda: all(listener.count_publishers(t) >= 1 for t in (FORCE, LIMB, BEATS)),
                30.0,
            )
            spin(executor, lambda play=play: play.started is not None, 30.0)
            start = int(round(offset * FS))
            t0 = time.monotonic()
            if rate:
                spin(executor, lambda: False, seconds)
                playback_start = play.started
                window = (t0, time.monotonic())
            else:
                total = start + int(seconds * FS)
                spin(
                    executor, lambda total=total: seen['end'] >= total - chunk, max(120.0, seconds)
                )
                wall = time.monotonic() - t0
                got = (seen['end'] - start) / FS
                result['throughput'] = {'seconds_of_data': got, 'wall_s': wall, 'rtf': got / wall}
            executor.remove_node(play)
            play.destroy_node()
    finally:
        stop_processes(procs, timeout=20)
        shutdown(context, [listener], executor)
    lo, hi = window
    merged: Publications = defaultdict(list)
    for topic, items in probe.publish_times.items():
        merged[topic] += [(w, d) for w, d in items if lo - 1.0 <= w <= hi]
    for path in records.values():
        for topic, items in json.loads(path.read_text()).items():
            merged[topic] += [(w, bytes.fromhex(d)) for w, d in items if lo - 1.0 <= w <= hi]
    result.update(latencies(merged, playback_start))
    return result


def section(run: Run) -> dict[str, Any]:
    """Four processes, then the same replay in one (a child process each)."""
    plan, chunk = run.plan, 50
    progress('processes: one process per node')
    multi = run_child(
        multi_process,
        throughput_s=plan['proc_s'],
        latency_s=plan['proc_latency_s'],
        chunk=chunk,
        bag=run.bag(plan['proc_s'] + plan['proc_latency_s'] + 1.0),
        workdir=str(run.workdir),
    )
    progress('processes: the same replay in one process (no recorder)')
    one = run_child(
        replay,
        kind='real',
        chunk=chunk,
        seconds=plan['proc_s'],
        bag=run.bag(plan['proc_s']),
        workdir=str(run.workdir),
        record=False,
    )
    return {
        'processes': {
            'chunk': chunk,
            'multi': multi,
            'rtf_multi': multi['throughput']['rtf'],
            'rtf_one': one['rtf'],
            'ratio': multi['throughput']['rtf'] / one['rtf'],
            'one_process_hops_ms': run.report.get('latency', {}).get('hops_ms'),
            'note': 'playback, aorta, body, wave_analysis (no recorder), EventsExecutor in '
            'each; latency from publication times on the shared monotonic clock',
        }
    }
