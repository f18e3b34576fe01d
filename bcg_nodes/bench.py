"""``bcg bench``: speed and memory of the model core and the node graph, each figure against
a floor measured in the same run (issue 7).

Sections (each runs in its own subprocess, so one section's memory and DDS state never
touch another's):

1. **core** — samples/s on one long generated BP array (1 kHz) of the aorta + body filter,
   of the body filter alone (one call, and in 50-sample chunks), and of the whole core with
   the wave analysis; the floor is ``scipy.signal.lfilter`` of a linear filter of the same
   order (10; a 10th-order Butterworth, ``(b, a)`` form) on the same data, in the same
   chunks (``zi`` carried). Each figure is the best of ``repeat`` runs.
2. **graph** — BP replayed from a bag as fast as the graph consumes (playback rate 0, paced
   on ``/bcg/limb``) through playback -> aorta -> body -> wave_analysis plus the recorder,
   all nodes in this process on rclpy's ``EventsExecutor``: wall time, real-time factor,
   messages lost (published minus received, every subscriber of every data topic). The floor
   is a *pass-through* graph with the same topics, message sizes, QoS, executor and recorder
   whose nodes only forward bytes (:class:`PassSource` ... :class:`PassAnalysis`). Swept over
   chunk sizes.
3. **latency** — the graph live at rate 1.0 (1 kHz, 50-sample chunks): per hop and end to
   end, p50 / p99, from each publication's wall time (a hook on ``Publisher.publish``), the
   pressure chunk's stamp mapped to wall time by the playback's start; from a beat's end
   (its next onset) to its features; CPU share per node (time inside its callbacks over
   wall time). The first 2 s of data are start-up and not counted. Run for the pipeline and
   again with the recorder in the same process.
4. **memory** — peak RSS (``VmHWM``) of a process that streams 10 minutes vs one that
   streams 6 hours of data through the core (aorta, body filter, wave analysis, in 500-sample
   chunks; the graph replays at a few hundred times real time, too slow for 6 h within the
   time budget), and of the graph (with the recorder) replaying 10 minutes vs one hour.
5. **processes** — the pipeline as one process per node over DDS (loopback) vs all in one
   process: replay throughput and live per-hop latency (arrival times at a probe node).

``--quick`` shrinks every duration (about a minute in all); ``--json`` prints the report as
JSON. Progress goes to stderr. DDS discovery stays on loopback and the run takes a domain of
its own (from the pid) unless the environment says otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['main', 'PassSource', 'PassAorta', 'PassBody', 'PassAnalysis']

FS = 1000.0
CHUNKS = (10, 50, 100, 500)
PRESSURE, FORCE, LIMB, BEATS = '/bp/aortic', '/bcg/force', '/bcg/limb', '/bcg/beats'
FORCE_PARTS = ('/bcg/force/ascending', '/bcg/force/descending')
DATA_TOPICS = (PRESSURE, FORCE, *FORCE_PARTS, LIMB, BEATS)

# durations (s of data) per mode; graph replays per chunk size
PLANS = {
    'full': dict(
        core_s=3600.0,
        repeat=7,
        graph_s={10: 300.0, 50: 1200.0, 100: 3600.0, 500: 3600.0},
        latency_s=20.0,
        memory_short_s=600.0,
        memory_long_s=6 * 3600.0,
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
        proc_s=20.0,
        proc_latency_s=4.0,
        bag_s=120.0,
    ),
}
TARGETS = {
    'filter_vs_floor': 0.5,
    'graph_rtf': 300.0,
    'graph_vs_passthrough': 0.7,
    'hop_p99_ms': 2.0,
    'memory_growth_mb': 10.0,
    'messages_lost': 0,
}


def _progress(text: str) -> None:
    print(f'[bench {time.strftime("%H:%M:%S")}] {text}', file=sys.stderr, flush=True)


def ensure_environment() -> None:
    """Loopback discovery and a private DDS domain (from the pid) unless already set."""
    if 'ROS_STATIC_PEERS' not in os.environ:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(101 + os.getpid() % 100))


def peak_rss_mb() -> float:
    """Peak resident set size of this process (VmHWM, MB)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _percentiles(values: Sequence[float]) -> dict[str, float | int | None]:
    if not len(values):
        return {'p50_ms': None, 'p99_ms': None, 'max_ms': None, 'n': 0}
    a = np.asarray(values, dtype=float) * 1e3
    return {
        'p50_ms': float(np.percentile(a, 50)),
        'p99_ms': float(np.percentile(a, 99)),
        'max_ms': float(a.max()),
        'n': int(a.size),
    }


def _best(run: Callable[[], object], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def generate_bp(seconds: float, fs: float = FS, seed: int = 1):
    """Generated aortic BP (P0, P1, P2 in Pa) of one typical subject."""
    from bcg_nodes.core import bp

    return bp.simulate(
        bp.Subject(), fs, seconds, first_onset=0.3, variability=bp.Variability.typical(), rng=seed
    )


def write_bp_bag(path: Path, seconds: float, fs: float = FS) -> Path:
    """A BP bag of ``seconds`` of generated BP at ``fs`` (recorded in 500-sample chunks;
    the playback re-chunks)."""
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


# =========================================================================================
# 1. core
# =========================================================================================


def bench_core(seconds: float, repeat: int) -> dict[str, Any]:
    import scipy.signal

    from bcg_nodes.core.analysis import WaveAnalyzer, analyse
    from bcg_nodes.core.aorta import AortaParams, ascending_component, descending_component
    from bcg_nodes.core.streaming import StreamingBodyFilter, simulate

    waves = generate_bp(seconds)
    p0, p1, p2 = waves.p0, waves.p1, waves.p2
    n = p0.size
    areas = AortaParams()
    force = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
    b, a = scipy.signal.butter(10, 0.25)
    zi0 = np.zeros(len(a) - 1)

    def floor_one() -> object:
        return scipy.signal.lfilter(b, a, force, zi=zi0)

    def floor_chunks(size: int) -> Callable[[], object]:
        def run() -> object:
            zi = zi0
            for s in range(0, n, size):
                _, zi = scipy.signal.lfilter(b, a, force[s : s + size], zi=zi)
            return zi

        return run

    def filter_one() -> object:
        return simulate(force, FS)

    def filter_chunks(size: int) -> Callable[[], object]:
        def run() -> object:
            f = StreamingBodyFilter(FS)
            for s in range(0, n, size):
                f.process(force[s : s + size])
            return f.flush()

        return run

    def aorta_body() -> object:
        f = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
        return simulate(f, FS)

    def full_core() -> object:
        f = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
        limb = simulate(f, FS)
        return analyse(FS, p0, limb.x5, limb.a2, f)

    def streaming_core(size: int) -> Callable[[], object]:
        def run() -> object:
            filt, an, beats = StreamingBodyFilter(FS), WaveAnalyzer(FS), 0
            done = 0
            for s in range(0, n, size):
                q0, q1, q2 = p0[s : s + size], p1[s : s + size], p2[s : s + size]
                f = -(areas.area_ascending * (q0 - q1)) + areas.area_descending * (q1 - q2)
                out = filt.process(f)
                beats += len(an.add_pressure(s, q0)) + len(an.add_force(s, f))
                beats += len(an.add_limb(done, out.x5, out.a2))
                done += len(out)
            return beats

        return run

    rows: dict[str, Any] = {
        'samples': n,
        'seconds_of_data': seconds,
        'fs_hz': FS,
        'repeat': repeat,
        'floor': 'scipy.signal.lfilter, 10th-order Butterworth (b, a), same '
        'data (the force), same chunks, zi carried',
    }
    floors = {'one': floor_one, 50: floor_chunks(50), 500: floor_chunks(500)}
    items = [
        ('filter_one_call', filter_one, 'one'),
        ('filter_chunks_50', filter_chunks(50), 50),
        ('filter_chunks_500', filter_chunks(500), 500),
        ('aorta_body_one_call', aorta_body, 'one'),
        ('core_with_waves_one_call', full_core, 'one'),
        ('core_with_waves_chunks_50', streaming_core(50), 50),
        ('core_with_waves_chunks_500', streaming_core(500), 500),
    ]
    for name, run, floor_key in items:
        # warm up both, then alternate them (the machine's speed drifts): best of each
        floor = floors[floor_key]
        floor(), run()
        reps = repeat if 'waves' not in name else max(1, repeat // 3)
        t_floor = t = math.inf
        for _ in range(reps):
            t_floor = min(t_floor, _best(floor, 1))
            t = min(t, _best(run, 1))
        rows[name] = {
            'samples_per_s': n / t,
            'floor_samples_per_s': n / t_floor,
            'ratio': t_floor / t,
            'seconds': t,
        }
        _progress(f'core: {name} {n / t:.3g} samples/s, floor {n / t_floor:.3g}: {t_floor / t:.3f}')
    return rows


# =========================================================================================
# instrumentation: callback time and message counts per node, publication times
# =========================================================================================


class Probe:
    """Counts and times every subscription / timer callback per node and every publish per
    topic (installed before the nodes are made, in a bench child process only)."""

    def __init__(self, record_publish: bool = False) -> None:
        self.busy: Counter[str] = Counter()
        self.longest: dict[str, float] = defaultdict(float)  # longest callback (s)
        self.slow: Counter[str] = Counter()  # callbacks over 1 ms
        self.received: Counter[tuple[str, str]] = Counter()
        self.published: Counter[str] = Counter()
        self.publish_times: dict[str, list[tuple[float, bytes]]] = defaultdict(list)
        self.record_publish = record_publish

    def install(self) -> None:
        """Wrap Node.create_subscription / create_timer and Publisher.publish (once per
        process, by :meth:`fresh`)."""
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        probe = Probe  # the wrappers count into the current Probe.fresh()
        create_sub, create_timer = Node.create_subscription, Node.create_timer
        publish = Publisher.publish

        def create_subscription(node, msg_type, topic, callback, *args, **kwargs):
            name = node.get_name()

            def timed(msg):
                t0 = time.perf_counter()
                try:
                    return callback(msg)
                finally:
                    dt = time.perf_counter() - t0
                    p = probe._installed
                    p.busy[name] += dt
                    p.received[(name, topic)] += 1
                    if dt > p.longest[name]:
                        p.longest[name] = dt
                    if dt > 1e-3:
                        p.slow[f'{name} {topic}'] += 1

            return create_sub(node, msg_type, topic, timed, *args, **kwargs)

        def timer(node, period, callback, *args, **kwargs):
            name = node.get_name()

            def timed():
                t0 = time.perf_counter()
                try:
                    return callback()
                finally:
                    dt = time.perf_counter() - t0
                    p = probe._installed
                    p.busy[name] += dt
                    if dt > p.longest[name]:
                        p.longest[name] = dt
                    if dt > 1e-3:
                        p.slow[f'{name} timer'] += 1

            return create_timer(node, period, timed, *args, **kwargs)

        def counted_publish(pub, msg):
            topic = pub.topic_name
            p = probe._installed
            p.published[topic] += 1
            if p.record_publish and topic in DATA_TOPICS and isinstance(msg, bytes):
                p.publish_times[topic].append((time.monotonic(), msg))
            return publish(pub, msg)

        Node.create_subscription = create_subscription
        Node.create_timer = timer
        Publisher.publish = counted_publish

    _installed: Probe | None = None

    @classmethod
    def fresh(cls, record_publish: bool = False) -> Probe:
        """The process's probe (installed once), its counts cleared."""
        if cls._installed is None:
            cls._installed = cls(record_publish)
            cls._installed.install()
        probe = cls._installed
        probe.__init__(record_publish)
        return probe

    def lost(self, subscribers: Sequence[str] | None = None) -> dict[str, int]:
        """Published minus received, per (node, data topic) subscribed."""
        out = {}
        for (node, topic), got in sorted(self.received.items()):
            if topic not in DATA_TOPICS or (subscribers is not None and node not in subscribers):
                continue
            out[f'{node} {topic}'] = self.published[topic] - got
        return out


# =========================================================================================
# pass-through nodes: the messaging floor
# =========================================================================================


def _first_array_end(data: bytes) -> int:
    """Byte length of a chunk's CDR up to the end of its first sample array."""
    (length,) = struct.unpack_from('<I', data, 12)
    offset = 12 + length
    offset += -offset % 8 + 16
    (n,) = struct.unpack_from('<I', data, 4 + offset)
    offset += 4
    if n:
        offset += -offset % 8 + 8 * n
    return 4 + offset


class _PassBase:
    @staticmethod
    def qos() -> Any:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )


def _node_class():
    from rclpy.node import Node

    return Node


def recorded_messages(bag: str | Path) -> dict[str, list[bytes]]:
    """The CDR bytes of every data topic of a recorded bag, in order, per topic."""
    from bcg_msgs_py.bag import _open

    reader = _open(bag)
    try:
        out: dict[str, list[bytes]] = defaultdict(list)
        conns = [c for c in reader.connections if c.topic in DATA_TOPICS]
        for conn, _, data in reader.messages(connections=conns):
            out[conn.topic].append(bytes(data))
        return dict(out)
    finally:
        reader.close()


class PassSource:
    """Publishes the real run's pressure chunks (their recorded bytes) and /clock, paced
    like the playback (rate 0: at most ``max_ahead_s`` ahead of /bcg/limb). No bag
    decoding, no re-chunking, no encoding."""

    def __new__(
        cls,
        context: Any,
        pressure: Sequence[bytes],
        fs: float = FS,
        max_ahead_s: float = 5.0,
        wait_for: int = 0,
    ):
        from bcg_msgs.msg import LimbBcgChunk, PressureChunk
        from rosgraph_msgs.msg import Clock

        node = _node_class()('bp_playback', context=context)
        node.finished = False
        qos = _PassBase.qos()
        pub = node.create_publisher(PressureChunk, PRESSURE, qos)
        clock = node.create_publisher(Clock, '/clock', 10)
        heads = [_index_of(data) for data in pressure]  # (stamp, first, n)
        state = {'next': 0, 'pace': heads[0][1] if heads else 0}

        def on_limb(data: bytes) -> None:
            _, first, n = _index_of(data)
            state['pace'] = max(state['pace'], first + n)

        node.create_subscription(LimbBcgChunk, LIMB, on_limb, qos, raw=True)
        ahead = int(max_ahead_s * fs)

        def tick() -> None:
            if node.finished or pub.get_subscription_count() < wait_for:
                return
            budget = 1000
            while (
                state['next'] < len(pressure)
                and budget
                and heads[state['next']][1] - state['pace'] <= ahead
            ):
                k = state['next']
                clock.publish(
                    struct.pack('<4siI', b'\x00\x01\x00\x00', *divmod(heads[k][0], 1_000_000_000))
                )
                pub.publish(pressure[k])
                state['next'] = k + 1
                budget -= 1
            if state['next'] >= len(pressure):
                node.finished = True

        node.create_timer(0.001, tick)
        return node


def _first_len(data: bytes) -> int:
    return _index_of(data)[2]


class PassAorta:
    """For each pressure chunk, publishes the real run's next force chunks (recorded bytes)
    on the three force topics."""

    def __new__(cls, context: Any, recorded: dict[str, list[bytes]]):
        from bcg_msgs.msg import ForceChunk, PressureChunk

        node = _node_class()('aorta', context=context)
        qos = _PassBase.qos()
        outs = [
            (node.create_publisher(ForceChunk, t, qos), iter(recorded.get(t, [])))
            for t in (FORCE, *FORCE_PARTS)
        ]
        node.ends = 0

        def on_pressure(data: bytes) -> None:
            for pub, items in outs:
                msg = next(items, None)
                if msg is not None:
                    pub.publish(msg)
            node.ends += _first_len(data) == 0

        node.create_subscription(PressureChunk, PRESSURE, on_pressure, qos, raw=True)
        return node


class PassBody:
    """For each force chunk, publishes the real run's next limb chunk; at the end of the
    stream, the rest (the filter's flush and the end marker)."""

    def __new__(cls, context: Any, recorded: dict[str, list[bytes]]):
        from bcg_msgs.msg import ForceChunk, LimbBcgChunk

        node = _node_class()('body', context=context)
        qos = _PassBase.qos()
        pub = node.create_publisher(LimbBcgChunk, LIMB, qos)
        items = iter(recorded.get(LIMB, []))
        node.ends = 0

        def on_force(data: bytes) -> None:
            if _first_len(data) == 0:
                node.ends += 1
                for msg in items:
                    pub.publish(msg)
                return
            msg = next(items, None)
            if msg is not None:
                pub.publish(msg)

        node.create_subscription(ForceChunk, FORCE, on_force, qos, raw=True)
        return node


class PassAnalysis:
    """Takes the three streams; publishes the real run's beats (recorded bytes), spread
    evenly over the pressure chunks (the rest at the end)."""

    def __new__(cls, context: Any, recorded: dict[str, list[bytes]]):
        from bcg_msgs.msg import BeatFeatures, ForceChunk, LimbBcgChunk, PressureChunk

        node = _node_class()('wave_analysis', context=context)
        qos = _PassBase.qos()
        pub = node.create_publisher(BeatFeatures, BEATS, qos)
        beats = list(recorded.get(BEATS, []))
        chunks = max(1, len(recorded.get(PRESSURE, [])) - 1)
        node.ends = 0
        state = {'chunks': 0, 'sent': 0}

        def send(upto: int) -> None:
            while state['sent'] < min(upto, len(beats)):
                pub.publish(beats[state['sent']])
                state['sent'] += 1

        def on_pressure(data: bytes) -> None:
            if _first_len(data) == 0:
                node.ends += 1
                send(len(beats))
                return
            state['chunks'] += 1
            send(state['chunks'] * len(beats) // chunks)

        def on_other(data: bytes) -> None:
            node.ends += _first_len(data) == 0

        node.create_subscription(PressureChunk, PRESSURE, on_pressure, qos, raw=True)
        node.create_subscription(LimbBcgChunk, LIMB, on_other, qos, raw=True)
        node.create_subscription(ForceChunk, FORCE, on_other, qos, raw=True)
        return node


# =========================================================================================
# 2. graph replay (real and pass-through), one child process each
# =========================================================================================


def _recorder(context: Any, out: Path) -> Any:
    from rclpy.parameter import Parameter

    from bcg_nodes.nodes.recorder import RecorderNode

    return RecorderNode(
        context=context,
        parameter_overrides=[
            Parameter('output', value=str(out)),
            Parameter('overwrite', value=True),
            Parameter('topics', value=list(DATA_TOPICS)),
        ],
    )


def _spin(executor: Any, done: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if done():
            return True
        executor.spin_once(timeout_sec=0.005)
    return done()


def _wait_recorder(executor: Any, probe: Probe, recorder: Any, timeout: float = 10.0) -> None:
    def complete() -> bool:
        counts = recorder.counts
        return all(
            counts.get(t, 0) >= probe.published[t] for t in DATA_TOPICS if probe.published[t]
        )

    _spin(executor, complete, timeout)


def child_graph(
    kind: str, chunk: int, seconds: float, bag: str, workdir: str, record: bool = True
) -> dict:
    """One replay of ``seconds`` of data in this process: the real graph (``kind`` 'real',
    recording into ``workdir``) or the pass-through graph ('passthrough', replaying the real
    run's recording of the same chunk size: run the real one first)."""
    ensure_environment()
    probe = Probe.fresh()
    import rclpy
    from rclpy.experimental import EventsExecutor

    from bcg_nodes.harness import Graph

    total = int(round(seconds * FS))
    out = Path(workdir) / f'rec_{kind}_{chunk}'
    t_build = time.monotonic()
    if kind == 'real':
        params = {
            'bp_playback': {
                'bag': bag,
                'rate': 0.0,
                'chunk_size': chunk,
                'wait_for_subscribers': 2 + record,
                'publish_clock': True,
            }
        }
        names = ['bp_playback', 'aorta', 'body', 'wave_analysis']
        if record:
            names.append('recorder')
            params['recorder'] = {
                'output': str(out),
                'overwrite': True,
                'topics': list(DATA_TOPICS),
            }
        graph = Graph(nodes=names, params=params, collect=(), executor='events')
        executor, nodes = graph.executor, graph.nodes
        recorder = nodes.get('recorder')

        def done() -> bool:
            w = nodes['wave_analysis']
            return nodes['bp_playback'].finished and w.counters['ends_of_stream'] > 0

        context = graph.context
    else:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
        executor = EventsExecutor(context=context)
        # the real run's own messages, recorded by its recorder: same bytes, same sizes
        recorded = recorded_messages(Path(workdir) / f'rec_real_{chunk}')
        nodes = {
            'bp_playback': PassSource(context, recorded[PRESSURE], wait_for=3),
            'aorta': PassAorta(context, recorded),
            'body': PassBody(context, recorded),
            'wave_analysis': PassAnalysis(context, recorded),
        }
        del recorded
        recorder = nodes['recorder'] = _recorder(context, out)
        for node in nodes.values():
            executor.add_node(node)

        def done() -> bool:
            return nodes['bp_playback'].finished and nodes['wave_analysis'].ends >= 3

        graph = None
    # every data subscription matched before the clock starts
    subs = {
        PRESSURE: 2 + record,
        FORCE: 2 + record,
        LIMB: 2 + record,
        BEATS: int(record),
        FORCE_PARTS[0]: int(record),
        FORCE_PARTS[1]: int(record),
    }
    any_node = nodes['aorta']
    _spin(executor, lambda: all(any_node.count_subscribers(t) >= k for t, k in subs.items()), 20.0)
    build_s = time.monotonic() - t_build
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.monotonic()
    ok = _spin(executor, done, max(120.0, seconds))  # the bag holds `seconds` of data
    wall = time.monotonic() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    # let every subscriber take what is still queued for it, then count what never came
    _spin(executor, lambda: not any(probe.lost().values()), 10.0)
    if recorder is not None:
        _wait_recorder(executor, probe, recorder)
        recorder.finish()
    samples = nodes['body'].counters['limb_samples'] if kind == 'real' else total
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
        'cpu_s': (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime),
        'busy_s_by_node': {k: round(v, 3) for k, v in probe.busy.items()},
        'peak_rss_mb': peak_rss_mb(),
        'setup_s': build_s,
    }
    if kind == 'real':
        result['beats'] = nodes['wave_analysis'].counters['beats']
        graph.close()
    else:
        executor.shutdown()
        for node in nodes.values():
            node.destroy_node()
        context.try_shutdown()
    return result


# =========================================================================================
# 3. live latency at rate 1.0
# =========================================================================================


def _index_of(data: bytes) -> tuple[int, int, int]:
    """(stamp_ns, first_sample_index, n) of a chunk's CDR bytes."""
    sec, nanosec, length = struct.unpack_from('<iII', data, 4)
    offset = 12 + length
    offset += -offset % 8
    (first,) = struct.unpack_from('<Q', data, 4 + offset + 8)
    (n,) = struct.unpack_from('<I', data, 4 + offset + 16)
    return sec * 1_000_000_000 + nanosec, first, n


def _publications(
    records: dict[str, list[tuple[float, bytes]]],
) -> tuple[dict[str, dict[int, float]], dict[int, int], list[tuple[float, int]]]:
    """From (wall time, CDR bytes) per topic: first publication time of each chunk by its
    first sample index, the pressure stamps, and (time, beat end stamp) per beat."""
    import bcg_msgs_py as bm

    pub: dict[str, dict[int, float]] = {t: {} for t in (PRESSURE, FORCE, LIMB)}
    stamps: dict[int, int] = {}
    for topic in pub:
        for when, data in records.get(topic, []):
            stamp, first, n = _index_of(data)
            if n:
                pub[topic].setdefault(first, when)
                if topic == PRESSURE:
                    stamps.setdefault(first, stamp)
    beats = []
    for when, data in records.get(BEATS, []):
        msg = bm.typestore().deserialize_cdr(data, bm.BEAT_FEATURES)
        beats.append((when, bm.stamp_to_ns(msg.header.stamp) + round(msg.duration * 1e9)))
    return pub, stamps, beats


WARMUP_S = 2.0  # live latency: the first 2 s of data are start-up (first calls), not counted


def _hops(
    pub: dict[str, dict[int, float]],
    stamps: dict[int, int],
    beats: list[tuple[float, int]],
    wall_of: Callable[[int], float],
) -> dict[str, Any]:
    """Per-hop and end-to-end latencies (p50 / p99) from publication times, after the first
    :data:`WARMUP_S` of data."""
    from bcg_nodes.core.streaming import LATENCY

    if stamps:
        start = min(stamps.values()) + round(WARMUP_S * 1e9)
        keep = {k for k, v in stamps.items() if v >= start}
        first_kept = min(keep, default=0)
        pub = {
            PRESSURE: {k: t for k, t in pub[PRESSURE].items() if k in keep},
            FORCE: {k: t for k, t in pub[FORCE].items() if k >= first_kept},
            LIMB: {k: t for k, t in pub[LIMB].items() if k + LATENCY >= first_kept},
        }
        beats = [(t, e) for t, e in beats if e >= start]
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
            'playback (stamp -> pressure published)': _percentiles(playback),
            'aorta (pressure -> force published)': _percentiles(aorta),
            'body (force -> limb published)': _percentiles(body),
        },
        'end_to_end_ms': {
            'pressure stamp -> limb published': _percentiles(end),
            'beat end -> features published': _percentiles([t - wall_of(e) for t, e in beats]),
        },
        'beats': len(beats),
    }


def child_latency(seconds: float, bag: str, workdir: str, record: bool = True) -> dict:
    """The real graph live at rate 1.0, 50-sample chunks; publication-time hops."""
    ensure_environment()
    probe = Probe.fresh(record_publish=True)
    from bcg_nodes.harness import Graph

    out = Path(workdir) / 'rec_latency'
    params = {
        'bp_playback': {
            'bag': bag,
            'rate': 1.0,
            'chunk_size': 50,
            'wait_for_subscribers': 2 + record,
        }
    }
    names = ['bp_playback', 'aorta', 'body', 'wave_analysis']
    if record:
        names.append('recorder')
        params['recorder'] = {'output': str(out), 'overwrite': True, 'topics': list(DATA_TOPICS)}
    with Graph(nodes=names, params=params, collect=(), executor='events') as g:
        nodes = g.nodes
        _spin(g.executor, lambda: nodes['bp_playback']._t0 is not None, 20.0)
        busy0 = Counter(probe.busy)
        cpu0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.monotonic()
        _spin(g.executor, lambda: False, seconds)
        wall = time.monotonic() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
        busy = {k: v - busy0.get(k, 0.0) for k, v in probe.busy.items()}
        wall0, data0 = nodes['bp_playback']._t0
        if record:
            nodes['recorder'].finish()
    result = _hops(*_publications(probe.publish_times), lambda stamp: wall0 + (stamp - data0) / 1e9)
    result.update(
        {
            'seconds': wall,
            'chunk': 50,
            'fs_hz': FS,
            'recorder': record,
            'cpu_share_by_node': {k: v / wall for k, v in sorted(busy.items())},
            'longest_callback_ms_by_node': {k: v * 1e3 for k, v in sorted(probe.longest.items())},
            'callbacks_over_1ms': dict(probe.slow),
            'process_cpu_share': ((cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime))
            / wall,
        }
    )
    return result


# =========================================================================================
# 4. memory
# =========================================================================================


def child_memory_core(seconds: float, chunk: int = 500) -> dict:
    """Stream ``seconds`` of BP through aorta, body filter and wave analysis in chunks;
    the BP is one generated minute repeated (indices keep increasing), so the input is
    the same size whatever the duration."""
    from bcg_nodes.core.analysis import WaveAnalyzer
    from bcg_nodes.core.aorta import AortaParams
    from bcg_nodes.core.streaming import StreamingBodyFilter

    piece = generate_bp(60.0)  # the same minute of BP for every duration
    rss0 = peak_rss_mb()
    areas = AortaParams()
    filt, an = StreamingBodyFilter(FS), WaveAnalyzer(FS)
    total, done_in, done_out, beats = int(seconds * FS), 0, 0, 0
    n = piece.p0.size
    t0 = time.monotonic()
    while done_in < total:
        s = done_in % n
        size = min(chunk, n - s, total - done_in)
        q0, q1, q2 = piece.p0[s : s + size], piece.p1[s : s + size], piece.p2[s : s + size]
        f = -(areas.area_ascending * (q0 - q1)) + areas.area_descending * (q1 - q2)
        out = filt.process(f)
        beats += len(an.add_pressure(done_in, q0)) + len(an.add_force(done_in, f))
        beats += len(an.add_limb(done_out, out.x5, out.a2))
        an.spans.clear()
        done_in += size
        done_out += len(out)
    return {
        'seconds_of_data': seconds,
        'chunk': chunk,
        'beats': beats,
        'wall_s': time.monotonic() - t0,
        'peak_rss_mb': peak_rss_mb(),
        'rss_before_mb': rss0,
    }


# =========================================================================================
# 5. processes
# =========================================================================================


def child_node(name: str, params: dict, record: str) -> int:
    """One pipeline node as its own process on the EventsExecutor (as in one process);
    its publications (wall time on CLOCK_MONOTONIC, shared by all processes) go to
    ``record`` (JSON) when it stops."""
    ensure_environment()
    probe = Probe.fresh(record_publish=True)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from bcg_nodes.harness import node_class

    context = rclpy.Context()
    rclpy.init(
        context=context,
        domain_id=int(os.environ['ROS_DOMAIN_ID']),
        signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
    )
    stop = {'now': False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    node = node_class(name)(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    print('ready', flush=True)
    while not stop['now']:
        executor.spin_once(timeout_sec=0.05)
    Path(record).write_text(
        json.dumps({t: [(w, d.hex()) for w, d in v] for t, v in probe.publish_times.items()})
    )
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()
    return 0


def child_processes(
    throughput_s: float, latency_s: float, chunk: int, bag: str, workdir: str
) -> dict:
    """aorta, body, wave_analysis as three processes; the playback here. Live latency
    first (rate 1.0, 50-sample chunks, publication times in every process), then replay
    throughput (rate 0, paced on /bcg/limb) from where the live part stopped."""
    ensure_environment()
    probe = Probe.fresh(record_publish=True)
    import rclpy
    from bcg_msgs.msg import LimbBcgChunk
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from bcg_nodes.nodes.playback import PlaybackNode

    records = {
        name: Path(workdir) / f'pub_{name}.json' for name in ('aorta', 'body', 'wave_analysis')
    }
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                '-m',
                'bcg_nodes.bench',
                '--_node',
                name,
                '{"qos_depth": 2000}',
                str(records[name]),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        for name in records
    ]
    result: dict[str, Any] = {
        'chunk': chunk,
        'processes': 4,
        'executor': 'EventsExecutor in every process',
    }
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    executor = EventsExecutor(context=context)
    seen = {'end': 0}
    listener = _node_class()('bench_listener', context=context)
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    def on_limb(data: bytes) -> None:
        _, first, n = _index_of(data)
        seen['end'] = max(seen['end'], first + n)

    listener.create_subscription(
        LimbBcgChunk,
        LIMB,
        on_limb,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        raw=True,
    )
    executor.add_node(listener)
    try:
        for p in procs:
            p.stdout.readline()
        for _mode, rate, seconds, offset in (
            ('latency', 1.0, latency_s, 0.0),
            ('throughput', 0.0, throughput_s, latency_s + 1.0),
        ):
            play = PlaybackNode(
                context=context,
                parameter_overrides=[
                    Parameter('bag', value=bag),
                    Parameter('rate', value=rate),
                    Parameter('chunk_size', value=50 if rate else chunk),
                    Parameter('start_offset_s', value=offset),
                    Parameter('publish_clock', value=False),
                    Parameter('pace_topics', value=[LIMB]),
                    Parameter('max_ahead_s', value=2.0),
                    Parameter('wait_for_subscribers', value=2),
                    # the first pass waits for the graph between processes to connect
                    Parameter('start_settle_s', value=3.0 if rate else 0.0),
                ],
            )
            executor.add_node(play)
            _spin(
                executor,
                lambda: all(listener.count_publishers(t) >= 1 for t in (FORCE, LIMB, BEATS)),
                30.0,
            )
            _spin(executor, lambda play=play: play._t0 is not None, 30.0)
            start = int(round(offset * FS))
            t0 = time.monotonic()
            if rate:
                _spin(executor, lambda: False, seconds)
                wall0, data0 = play._t0
                result['latency_window'] = (t0, time.monotonic())
            else:
                total = start + int(seconds * FS)
                _spin(
                    executor, lambda total=total: seen['end'] >= total - chunk, max(120.0, seconds)
                )
                wall = time.monotonic() - t0
                got = (seen['end'] - start) / FS
                result['throughput'] = {'seconds_of_data': got, 'wall_s': wall, 'rtf': got / wall}
            executor.remove_node(play)
            play.destroy_node()
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        executor.shutdown()
        listener.destroy_node()
        context.try_shutdown()
    lo, hi = result.pop('latency_window')
    merged: dict[str, list[tuple[float, bytes]]] = defaultdict(list)
    for topic, items in probe.publish_times.items():
        merged[topic] += [(w, d) for w, d in items if lo - 1.0 <= w <= hi]
    for path in records.values():
        for topic, items in json.loads(path.read_text()).items():
            merged[topic] += [(w, bytes.fromhex(d)) for w, d in items if lo - 1.0 <= w <= hi]
    result.update(_hops(*_publications(merged), lambda stamp: wall0 + (stamp - data0) / 1e9))
    return result


# =========================================================================================
# driver
# =========================================================================================


def _run_child(args: list[str], timeout: float = 900.0, env: dict[str, str] | None = None) -> dict:
    """Run a bench child (``python -m bcg_nodes.bench --_child ...``); its JSON result."""
    proc = subprocess.run(
        [sys.executable, '-m', 'bcg_nodes.bench', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    if proc.returncode != 0:
        raise RuntimeError(f'bench child {args[:2]} failed:\n{proc.stderr[-3000:]}')
    for line in proc.stderr.splitlines():
        if line.startswith('[bench'):
            print(line, file=sys.stderr, flush=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def machine() -> dict[str, Any]:
    import scipy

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
    from importlib.metadata import version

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
    plan = PLANS[mode]
    report: dict[str, Any] = {'mode': mode, 'machine': machine(), 'targets': dict(TARGETS)}
    t_start = time.monotonic()
    bags: dict[float, str] = {}

    def bag_of(seconds: float) -> str:
        """A BP bag of exactly ``seconds`` of data (written once per length)."""
        if seconds not in bags:
            _progress(f'writing a {seconds:g} s BP bag at {FS:g} Hz')
            bags[seconds] = str(write_bp_bag(workdir / f'bp_{seconds:g}s', seconds))
        return bags[seconds]

    bag = bag_of(plan['bag_s']) if {'latency', 'processes'} & set(sections) else None
    if 'core' in sections:
        _progress('core')
        # one BLAS thread, as lfilter has (on 2 cores OpenBLAS's second thread costs more
        # than it brings for these matrix sizes)
        threads = os.environ.get('OPENBLAS_NUM_THREADS', '1')
        report['core'] = _run_child(
            ['--_child', 'core', json.dumps({'seconds': plan['core_s'], 'repeat': plan['repeat']})],
            env={'OPENBLAS_NUM_THREADS': threads},
        )
        report['core']['openblas_threads'] = threads
    if 'graph' in sections:
        rows = []
        for chunk in chunks:
            seconds = min(plan['graph_s'].get(chunk, 300.0), plan['bag_s'])
            # the real graph, then (same process, after it) the pass-through graph that
            # replays the real run's recorded bytes
            _progress(f'graph: chunk {chunk}, {seconds:g} s of data, real then pass-through')
            pair = _run_child(
                [
                    '--_child',
                    'graphpair',
                    json.dumps(
                        {
                            'chunk': chunk,
                            'seconds': seconds,
                            'bag': bag_of(seconds),
                            'workdir': str(workdir),
                        }
                    ),
                ]
            )
            for kind in ('real', 'passthrough'):
                _progress(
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
        report['graph'] = {
            'executor': 'EventsExecutor',
            'fs_hz': FS,
            'nodes': 'bp_playback, aorta, body, wave_analysis, recorder',
            'rows': rows,
        }
    if 'latency' in sections:
        _progress(
            f'latency: live at rate 1.0 for {plan["latency_s"]:g} s, pipeline; then '
            'with the recorder'
        )
        both = _run_child(
            [
                '--_child',
                'latency2',
                json.dumps({'seconds': plan['latency_s'], 'bag': bag, 'workdir': str(workdir)}),
            ]
        )
        report['latency'], report['latency_with_recorder'] = both['pipeline'], both['recorder']
    if 'memory' in sections:
        mem = {}
        for key in ('memory_short_s', 'memory_long_s'):
            seconds = plan[key]
            _progress(f'memory: core streaming {seconds:g} s of data')
            mem[key.split('_')[1]] = _run_child(
                ['--_child', 'memory', json.dumps({'seconds': seconds})]
            )
        growth = mem['long']['peak_rss_mb'] - mem['short']['peak_rss_mb']
        entry: dict[str, Any] = {
            'what': 'core streaming (aorta, body filter, wave analysis; 500-sample chunks) in '
            'a fresh process per duration',
            'short': mem['short'],
            'long': mem['long'],
            'growth_mb': growth,
        }
        rows = {r['chunk']: r for r in report.get('graph', {}).get('rows', [])}
        if 500 in rows:  # the graph too: a short replay vs the sweep's long one
            seconds = plan['memory_short_s']
            _progress(f'memory: graph replay of {seconds:g} s (chunk 500)')
            short = _run_child(
                [
                    '--_child',
                    'graph',
                    json.dumps(
                        {
                            'kind': 'real',
                            'chunk': 500,
                            'seconds': seconds,
                            'bag': bag_of(seconds),
                            'workdir': str(workdir),
                        }
                    ),
                ]
            )
            entry['graph'] = {
                'what': 'the graph with the recorder, chunk 500, a fresh process per run',
                'short': {
                    'seconds_of_data': short['seconds_of_data'],
                    'peak_rss_mb': short['peak_rss_mb'],
                },
                'long': {
                    'seconds_of_data': rows[500]['seconds_of_data'],
                    'peak_rss_mb': rows[500]['peak_rss_mb'],
                },
                'growth_mb': rows[500]['peak_rss_mb'] - short['peak_rss_mb'],
            }
        report['memory'] = entry
    if 'processes' in sections:
        chunk = 50
        _progress('processes: one process per node')
        multi = _run_child(
            [
                '--_child',
                'processes',
                json.dumps(
                    {
                        'throughput_s': plan['proc_s'],
                        'latency_s': plan['proc_latency_s'],
                        'chunk': chunk,
                        'bag': bag_of(plan['proc_s'] + plan['proc_latency_s'] + 1.0),
                        'workdir': str(workdir),
                    }
                ),
            ]
        )
        _progress('processes: the same replay in one process (no recorder)')
        one = _run_child(
            [
                '--_child',
                'graph',
                json.dumps(
                    {
                        'kind': 'real',
                        'chunk': chunk,
                        'seconds': plan['proc_s'],
                        'bag': bag_of(plan['proc_s']),
                        'workdir': str(workdir),
                        'recorder': False,
                    }
                ),
            ]
        )
        lat = report.get('latency', {})
        report['processes'] = {
            'chunk': chunk,
            'multi': multi,
            'rtf_multi': multi['throughput']['rtf'],
            'rtf_one': one['rtf'],
            'ratio': multi['throughput']['rtf'] / one['rtf'],
            'one_process_hops_ms': lat.get('hops_ms'),
            'note': 'playback, aorta, body, wave_analysis (no recorder), EventsExecutor in '
            'each; latency from publication times on the shared monotonic clock',
        }
    report['elapsed_s'] = time.monotonic() - t_start
    report['verdict'] = verdict(report)
    return report


def verdict(report: dict[str, Any]) -> dict[str, Any]:
    """Which targets are met."""
    out: dict[str, Any] = {}
    core = report.get('core')
    if core:
        r = core['filter_one_call']['ratio']
        out['filter_vs_floor'] = {
            'value': r,
            'target': TARGETS['filter_vs_floor'],
            'met': r >= TARGETS['filter_vs_floor'],
        }
    graph = report.get('graph')
    if graph:
        best = max(graph['rows'], key=lambda row: row['rtf'])
        out['graph_rtf'] = {
            'value': best['rtf'],
            'chunk': best['chunk'],
            'target': TARGETS['graph_rtf'],
            'met': best['rtf'] >= TARGETS['graph_rtf'],
        }
        out['graph_rtf_by_chunk'] = {row['chunk']: row['rtf'] for row in graph['rows']}
        out['graph_vs_passthrough'] = {
            'value': min(row['ratio'] for row in graph['rows']),
            'by_chunk': {row['chunk']: row['ratio'] for row in graph['rows']},
            'target': TARGETS['graph_vs_passthrough'],
            'met': all(row['ratio'] >= TARGETS['graph_vs_passthrough'] for row in graph['rows']),
        }
        lost = sum(row['messages_lost'] for row in graph['rows'])
        out['messages_lost'] = {'value': lost, 'target': 0, 'met': lost == 0}
    lat = report.get('latency')
    if lat and lat['hops_ms']:
        worst = max(
            (h['p99_ms'] or 0.0) for k, h in lat['hops_ms'].items() if not k.startswith('playback')
        )
        out['hop_p99_ms'] = {
            'value': worst,
            'target': TARGETS['hop_p99_ms'],
            'met': worst < TARGETS['hop_p99_ms'],
        }
    mem = report.get('memory')
    if mem:
        out['memory_growth_mb'] = {
            'value': mem['growth_mb'],
            'target': TARGETS['memory_growth_mb'],
            'met': mem['growth_mb'] < TARGETS['memory_growth_mb'],
        }
        if 'graph' in mem:
            g = mem['graph']['growth_mb']
            out['graph_memory_growth_mb'] = {
                'value': g,
                'target': TARGETS['memory_growth_mb'],
                'met': g < TARGETS['memory_growth_mb'],
            }
    return out


# -- human table ----------------------------------------------------------------------------


def format_report(r: dict[str, Any]) -> str:
    lines = []
    m = r['machine']
    lines.append(
        f'limb-bcg bench ({r["mode"]}), {m["date"]}: {m["cpu"]}, {m["cores"]} cores, '
        f'{m["memory"]}; Python {m["python"]}, numpy {m["numpy"]}, scipy '
        f'{m["scipy"]}, rclpy {m["rclpy"]}'
    )
    if 'core' in r:
        c = r['core']
        lines.append('')
        lines.append(
            f'1. core: {c["samples"]} samples ({c["seconds_of_data"]:g} s at '
            f'{c["fs_hz"]:g} Hz), best of {c["repeat"]}; floor: {c["floor"]}'
        )
        lines.append(f'   {"what":30} {"samples/s":>11} {"floor":>11} {"ratio":>7}')
        for key in (
            'filter_one_call',
            'filter_chunks_50',
            'filter_chunks_500',
            'aorta_body_one_call',
            'core_with_waves_one_call',
            'core_with_waves_chunks_50',
            'core_with_waves_chunks_500',
        ):
            row = c[key]
            lines.append(
                f'   {key:30} {row["samples_per_s"]:11.3g} '
                f'{row["floor_samples_per_s"]:11.3g} {row["ratio"]:7.3f}'
            )
    if 'graph' in r:
        g = r['graph']
        lines.append('')
        lines.append(
            f'2. graph replay ({g["nodes"]}; {g["executor"]}, one process), floor: '
            'pass-through graph'
        )
        lines.append(
            f'   {"chunk":>5} {"data s":>7} {"wall s":>7} {"RTF":>6} {"pass RTF":>8} '
            f'{"ratio":>6} {"lost":>5} {"CPU":>5} {"RSS MB":>7}'
        )
        for row in g['rows']:
            lines.append(
                f'   {row["chunk"]:5d} {row["seconds_of_data"]:7.0f} '
                f'{row["wall_s"]:7.2f} {row["rtf"]:6.0f} {row["passthrough_rtf"]:8.0f} '
                f'{row["ratio"]:6.2f} {row["messages_lost"]:5d} '
                f'{row["cpu_share"]:5.2f} {row["peak_rss_mb"]:7.1f}'
            )
        for row in g['rows']:
            busy = ', '.join(f'{k} {v:.2f}' for k, v in sorted(row['busy_share_by_node'].items()))
            lines.append(f'   chunk {row["chunk"]}: time in callbacks / wall: {busy}')
    for key, title in (
        ('latency', 'pipeline'),
        ('latency_with_recorder', 'pipeline + recorder, same process'),
    ):
        if key not in r:
            continue
        lat = r[key]
        lines.append('')
        lines.append(
            f'3. live latency ({title}), rate 1.0, {lat["fs_hz"]:g} Hz, {lat["chunk"]}-sample '
            f'chunks, {lat["seconds"]:.0f} s (publication times)'
        )
        for group in ('hops_ms', 'end_to_end_ms'):
            for k, h in lat[group].items():
                lines.append(
                    f'   {k:42} p50 {_ms(h["p50_ms"])} p99 {_ms(h["p99_ms"])} '
                    f'max {_ms(h["max_ms"])} (n {h["n"]})'
                )
        share = ', '.join(f'{k} {v:.3f}' for k, v in lat['cpu_share_by_node'].items())
        lines.append(
            f'   CPU share (callbacks / wall): {share}; whole process '
            f'{lat["process_cpu_share"]:.3f}'
        )
        slow = ', '.join(f'{k} {v}' for k, v in sorted(lat['callbacks_over_1ms'].items()))
        lines.append(f'   callbacks over 1 ms: {slow or "none"}')
    if 'memory' in r:
        mem = r['memory']
        lines.append('')
        lines.append(
            f'4. memory ({mem["what"]}): {mem["short"]["seconds_of_data"]:g} s -> '
            f'{mem["short"]["peak_rss_mb"]:.1f} MB, {mem["long"]["seconds_of_data"]:g}'
            f' s -> {mem["long"]["peak_rss_mb"]:.1f} MB peak RSS; growth '
            f'{mem["growth_mb"]:+.1f} MB'
        )
        if 'graph' in mem:
            g = mem['graph']
            lines.append(
                f'   {g["what"]}: {g["short"]["seconds_of_data"]:g} s -> '
                f'{g["short"]["peak_rss_mb"]:.1f} MB, {g["long"]["seconds_of_data"]:g}'
                f' s -> {g["long"]["peak_rss_mb"]:.1f} MB; growth '
                f'{g["growth_mb"]:+.1f} MB'
            )
    if 'processes' in r:
        p = r['processes']
        lines.append('')
        lines.append(
            f'5. processes (chunk {p["chunk"]}): replay RTF {p["rtf_multi"]:.0f} as '
            f'4 processes vs {p["rtf_one"]:.0f} in one ({p["ratio"]:.2f})'
        )
        lines.append('   live, rate 1.0, 50-sample chunks (publication times):')
        one = p.get('one_process_hops_ms') or {}
        for k, h in {**p['multi']['hops_ms'], **p['multi']['end_to_end_ms']}.items():
            o = one.get(k) or (r.get('latency', {}).get('end_to_end_ms', {}).get(k))
            other = f'; one process p50 {_ms(o["p50_ms"])} p99 {_ms(o["p99_ms"])}' if o else ''
            lines.append(
                f'   {k:42} 4 processes p50 {_ms(h["p50_ms"])} p99 {_ms(h["p99_ms"])}{other}'
            )
    lines.append('')
    lines.append(
        'targets: '
        + '; '.join(
            f'{k} {_fmt(v.get("value"))} ({"met" if v["met"] else "NOT met"}, target {v["target"]})'
            for k, v in r['verdict'].items()
            if isinstance(v, dict) and 'met' in v
        )
    )
    lines.append(f'elapsed {r["elapsed_s"]:.0f} s')
    return '\n'.join(lines)


def _ms(v: float | None) -> str:
    return '   -  ' if v is None else f'{v:6.2f}'


def _fmt(v: Any) -> str:
    return f'{v:.3g}' if isinstance(v, float) else str(v)


# -- entry points -----------------------------------------------------------------------------


def _child(section: str, args: dict) -> dict:
    if section == 'core':
        return bench_core(args['seconds'], args['repeat'])
    if section == 'graphpair':  # the real run, then its pass-through floor, one process
        real = child_graph('real', args['chunk'], args['seconds'], args['bag'], args['workdir'])
        floor = child_graph(
            'passthrough', args['chunk'], args['seconds'], args['bag'], args['workdir']
        )
        return {'real': real, 'passthrough': floor}
    if section == 'graph':
        return child_graph(
            args['kind'],
            args['chunk'],
            args['seconds'],
            args['bag'],
            args['workdir'],
            args.get('recorder', True),
        )
    if section == 'latency2':
        return {
            'pipeline': child_latency(args['seconds'], args['bag'], args['workdir'], False),
            'recorder': child_latency(args['seconds'], args['bag'], args['workdir'], True),
        }
    if section == 'latency':
        return child_latency(
            args['seconds'], args['bag'], args['workdir'], args.get('recorder', True)
        )
    if section == 'memory':
        return child_memory_core(args['seconds'])
    if section == 'processes':
        return child_processes(
            args['throughput_s'], args['latency_s'], args['chunk'], args['bag'], args['workdir']
        )
    raise ValueError(f'unknown bench section {section!r}')


SECTIONS = ('core', 'graph', 'latency', 'memory', 'processes')


def main(argv: Sequence[str] | None = None) -> int:
    """``bcg bench [--quick] [--json] [--sections ...] [--chunks ...] [--workdir DIR]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ensure_environment()
    if argv[:1] == ['--_child']:
        print(json.dumps(_jsonable(_child(argv[1], json.loads(argv[2])))))
        return 0
    if argv[:1] == ['--_node']:
        return child_node(argv[1], json.loads(argv[2]), argv[3])
    parser = argparse.ArgumentParser(prog='bcg bench', description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='short durations (< 60 s)')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    parser.add_argument('--sections', nargs='+', choices=SECTIONS, default=list(SECTIONS))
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
    if args.json:
        print(json.dumps(_jsonable(report), indent=2))
    else:
        print(format_report(report))
    return 0


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


if __name__ == '__main__':
    sys.exit(main())
