"""Section 2, **graph**: the node graph replaying BP as fast as it consumes, against a
pass-through floor.

BP is replayed from a bag at playback rate 0, paced on ``/bcg/limb``, through playback ->
aorta -> body -> wave_analysis plus the recorder, all nodes in one process on rclpy's
``EventsExecutor``: wall time, real-time factor, messages lost (published minus received,
every subscriber of every data topic). The floor is the pass-through graph of
:mod:`bcg_nodes.bench.passthrough` (same topics, message sizes, QoS, executor and recorder;
nodes that only forward the real run's recorded bytes), run after the real graph in the same
child process. Swept over chunk sizes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.parameter import Parameter

from bcg_nodes.bench.common import (
    DATA_TOPICS,
    FS,
    Run,
    cpu_seconds,
    events_context,
    peak_rss_mb,
    progress,
    run_child,
    spin,
)
from bcg_nodes.bench.passthrough import (
    PassAnalysis,
    PassAorta,
    PassBody,
    PassSource,
    recorded_messages,
)
from bcg_nodes.bench.probe import Probe
from bcg_nodes.harness import PIPELINE, Graph
from bcg_nodes.nodes.recorder import RecorderNode
from bcg_nodes.runtime import shutdown
from bcg_nodes.topics import BEATS, FORCE, FORCE_ASCENDING, FORCE_DESCENDING, LIMB, PRESSURE

__all__ = ['pipeline', 'recorder_params', 'replay', 'replay_with_floor', 'section']


def recorder_params(out: Path) -> dict[str, Any]:
    """The recorder's parameters: every data topic into ``out`` (overwritten)."""
    return {'output': str(out), 'overwrite': True, 'topics': list(DATA_TOPICS)}


def pipeline(
    bag: str, *, rate: float, chunk: int, record: bool, out: Path, **playback: Any
) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """Node names and parameters of the real graph replaying ``bag`` in ``chunk``-sample
    chunks at ``rate`` (0: as fast as it consumes), with the recorder into ``out`` if
    ``record``; ``playback`` adds playback parameters."""
    params: dict[str, dict[str, Any]] = {
        'bp_playback': {
            'bag': bag,
            'rate': rate,
            'chunk_size': chunk,
            'wait_for_subscribers': 2 + record,
            **playback,
        }
    }
    names = list(PIPELINE)
    if record:
        names.append('recorder')
        params['recorder'] = recorder_params(out)
    return names, params


@dataclass
class _Built:
    """A graph ready to run: its executor, its nodes by name, when it is done, how it ends."""

    executor: Any
    nodes: dict[str, Any]
    done: Callable[[], bool]
    close: Callable[[], None]


def _real(chunk: int, bag: str, out: Path, record: bool) -> _Built:
    names, params = pipeline(bag, rate=0.0, chunk=chunk, record=record, out=out, publish_clock=True)
    graph = Graph(nodes=names, params=params, collect=(), executor='events')
    nodes = graph.nodes

    def done() -> bool:
        return (
            nodes['bp_playback'].finished and nodes['wave_analysis'].counters['ends_of_stream'] > 0
        )

    return _Built(graph.executor, nodes, done, graph.close)


def _passthrough(chunk: int, workdir: str, out: Path) -> _Built:
    context, executor = events_context()
    # the real run's own messages, recorded by its recorder: same bytes, same sizes
    recorded = recorded_messages(Path(workdir) / f'rec_real_{chunk}')
    nodes = {
        'bp_playback': PassSource(context, recorded[PRESSURE], wait_for=3),
        'aorta': PassAorta(context, recorded),
        'body': PassBody(context, recorded),
        'wave_analysis': PassAnalysis(context, recorded),
    }
    del recorded
    nodes['recorder'] = RecorderNode(
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in recorder_params(out).items()],
    )
    for node in nodes.values():
        executor.add_node(node)

    def done() -> bool:
        return nodes['bp_playback'].finished and nodes['wave_analysis'].ends >= 3

    return _Built(executor, nodes, done, lambda: shutdown(context, nodes.values(), executor))


def _drain(executor: Any, probe: Probe, recorder: Any) -> None:
    """After a run: let every subscriber take what is still queued for it (what then never
    came is lost) and the recorder write everything published, then close its bag."""
    spin(executor, lambda: not any(probe.lost().values()), 10.0)
    if recorder is None:
        return

    def recorded_all() -> bool:
        counts = recorder.counts
        return all(
            counts.get(t, 0) >= probe.published[t] for t in DATA_TOPICS if probe.published[t]
        )

    spin(executor, recorded_all, 10.0)
    recorder.finish()


def replay(
    kind: str, chunk: int, seconds: float, bag: str, workdir: str, record: bool = True
) -> dict[str, Any]:
    """One replay of ``seconds`` of data in this process: the real graph (``kind`` 'real',
    recording into ``workdir`` if ``record``) or the pass-through graph ('passthrough',
    replaying the real run's recording of the same chunk size: run the real one first)."""
    probe = Probe.fresh()
    out = Path(workdir) / f'rec_{kind}_{chunk}'
    t_build = time.monotonic()
    built = _real(chunk, bag, out, record) if kind == 'real' else _passthrough(chunk, workdir, out)
    executor, nodes = built.executor, built.nodes
    recorder = nodes.get('recorder')
    # every data subscription matched before the clock starts
    subs = {
        PRESSURE: 2 + record,
        FORCE: 2 + record,
        LIMB: 2 + record,
        BEATS: int(record),
        FORCE_ASCENDING: int(record),
        FORCE_DESCENDING: int(record),
    }
    any_node = nodes['aorta']
    spin(executor, lambda: all(any_node.count_subscribers(t) >= k for t, k in subs.items()), 20.0)
    build_s = time.monotonic() - t_build
    cpu0 = cpu_seconds()
    t0 = time.monotonic()
    ok = spin(executor, built.done, max(120.0, seconds))  # the bag holds `seconds` of data
    wall = time.monotonic() - t0
    cpu = cpu_seconds() - cpu0
    _drain(executor, probe, recorder)
    samples = nodes['body'].counters['limb_samples'] if kind == 'real' else round(seconds * FS)
    lost = probe.lost()
    result = {
        'kind': kind,
        'chunk': chunk,
        'seconds_of_data': samples / FS,
        'finished': ok,
        'wall_s': wall,
        'rtf': samples / FS / wall if wall else None,
        'messages_lost': int(sum(lost.values())),
        'lost_by_subscriber': lost,
        'messages_published': {t: probe.published[t] for t in DATA_TOPICS},
        'recorded': dict(recorder.counts) if recorder is not None else None,
        'cpu_s': cpu,
        'busy_s_by_node': {k: round(v, 3) for k, v in probe.busy.items()},
        'peak_rss_mb': peak_rss_mb(),
        'setup_s': build_s,
    }
    if kind == 'real':
        result['beats'] = nodes['wave_analysis'].counters['beats']
    built.close()
    return result


def replay_with_floor(chunk: int, seconds: float, bag: str, workdir: str) -> dict[str, Any]:
    """The real replay, then its pass-through floor, in this process."""
    return {kind: replay(kind, chunk, seconds, bag, workdir) for kind in ('real', 'passthrough')}


def section(run: Run) -> dict[str, Any]:
    """A child process per chunk size of the sweep, each the real graph then its floor."""
    rows = []
    for chunk in run.chunks:
        seconds = min(run.plan['graph_s'].get(chunk, 300.0), run.plan['bag_s'])
        progress(f'graph: chunk {chunk}, {seconds:g} s of data, real then pass-through')
        pair = run_child(
            replay_with_floor,
            chunk=chunk,
            seconds=seconds,
            bag=run.bag(seconds),
            workdir=str(run.workdir),
        )
        for kind in ('real', 'passthrough'):
            progress(
                f'graph: {kind} chunk {chunk}: RTF {pair[kind]["rtf"]:.0f}, '
                f'lost {pair[kind]["messages_lost"]}'
            )
        real, floor = pair['real'], pair['passthrough']
        rows.append(
            {
                'chunk': chunk,
                'seconds_of_data': real['seconds_of_data'],
                'wall_s': real['wall_s'],
                'rtf': real['rtf'],
                'passthrough_rtf': floor['rtf'],
                'ratio': real['rtf'] / floor['rtf'],
                'messages_lost': real['messages_lost'],
                'passthrough_messages_lost': floor['messages_lost'],
                'cpu_share': real['cpu_s'] / real['wall_s'],
                'busy_share_by_node': {
                    k: v / real['wall_s'] for k, v in real['busy_s_by_node'].items()
                },
                'peak_rss_mb': real['peak_rss_mb'],
                'beats': real.get('beats'),
                'real': real,
                'passthrough': floor,
            }
        )
    return {
        'graph': {
            'executor': 'EventsExecutor',
            'fs_hz': FS,
            'nodes': 'bp_playback, aorta, body, wave_analysis, recorder',
            'rows': rows,
        }
    }
