"""The monitor: its statistics without ROS, then the node over DDS, in-process and as a process."""

from __future__ import annotations

import json
import math
import queue
import signal
import subprocess
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import spin_to, spin_until, start_python, stop_processes
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

import bcg_msgs_py as bm
from bcg_nodes.monitoring import (
    GraphMonitor,
    TopicStats,
    beat_summary,
    format_table,
    percentile,
    to_json_line,
)
from bcg_nodes.topics import BEATS, LIMB, PRESSURE

ROOT = Path(__file__).resolve().parents[1]
MS = 1_000_000
T0 = 1_000 * 1_000_000_000  # an arbitrary clock origin (ns)


def chunk_stream(
    stats: TopicStats,
    indices,
    *,
    period_ms: int = 50,
    n: int = 50,
    latency_ms: float = 2.0,
    t0: int = T0,
) -> int:
    """Feed chunks with the given first indices, one per period; return the last receive time."""
    t = t0
    for k, first in enumerate(indices):
        t = t0 + k * period_ms * MS
        stats.add(
            t,
            publish_ns=t - round(latency_ms * MS),
            stamp_ns=t - round(latency_ms * MS),
            nbytes=1000,
            first_sample_index=first,
            samples=n,
            sample_rate=1000.0,
        )
    return t


# --- TopicStats, pure ------------------------------------------------------------------


@pytest.mark.unit
def test_percentile_matches_numpy():
    rng = np.random.default_rng(3)
    values = list(rng.normal(size=101))
    for q in (0, 1, 50, 99, 100, 37.5):
        assert percentile(values, q) == pytest.approx(np.percentile(values, q), abs=1e-12)
    assert math.isnan(percentile([], 50))
    assert percentile([4.0], 99) == 4.0
    with pytest.raises(ValueError):
        percentile(values, 101)


@pytest.mark.unit
def test_rate_is_exact_for_a_periodic_stream_and_decays_once_it_stops():
    stats = TopicStats('/bp/aortic', bm.PRESSURE_CHUNK, chunks=True, window_s=2.0)
    assert stats.snapshot(T0)['rate_hz'] == 0.0
    last = chunk_stream(stats, range(0, 50 * 100, 50))  # 100 chunks of 50 samples at 20 Hz
    for lag_ms in (0, 10, 49):  # until the next chunk is due, the rate holds
        s = stats.snapshot(last + lag_ms * MS)
        assert s['rate_hz'] == pytest.approx(20.0, rel=1e-9)
        assert s['samples_per_s'] == pytest.approx(1000.0, rel=1e-9)
        assert s['bytes_per_s'] == pytest.approx(20_000.0, rel=1e-9)
    assert stats.snapshot(last)['messages'] == 100
    assert stats.snapshot(last)['sample_rate_hz'] == 1000.0
    decaying = [stats.snapshot(last + lag_ms * MS)['rate_hz'] for lag_ms in (200, 500, 1000)]
    assert 20.0 > decaying[0] > decaying[1] > decaying[2] > 0
    gone = stats.snapshot(last + 2_100 * MS)  # every message out of the window
    assert gone['rate_hz'] == 0.0 and gone['age_s'] == pytest.approx(2.1)
    assert math.isnan(gone['latency_ms_p50'])


@pytest.mark.unit
def test_latency_percentiles_over_the_window():
    stats = TopicStats('/bcg/beats', bm.BEAT_FEATURES, chunks=False, window_s=10.0)
    for k in range(100):  # latencies 1..100 ms (stamps: 2..200 ms), at 10 Hz
        t = T0 + k * 100 * MS
        stats.add(t, publish_ns=t - (k + 1) * MS, stamp_ns=t - 2 * (k + 1) * MS)
    s = stats.snapshot(T0 + 99 * 100 * MS)
    assert s['latency_ms_p50'] == pytest.approx(50.5)
    assert s['stamps_live'] is True and s['stamp_latency_ms_p50'] == pytest.approx(101.0)
    assert s['stamp_latency_ms_p99'] == pytest.approx(2 * np.percentile(np.arange(1, 101), 99))
    assert s['latency_ms_p99'] == pytest.approx(np.percentile(np.arange(1, 101), 99))
    assert s['latency_ms_max'] == pytest.approx(100.0)
    assert s['rate_hz'] == pytest.approx(10.0)
    assert s['gaps'] is None and s['samples_per_s'] is None  # not a chunk stream
    # an older window sees only the newer (larger) latencies
    stats.window_s = 1.0
    assert stats.snapshot(T0 + 99 * 100 * MS)['latency_ms_p50'] == pytest.approx(95.5)


@pytest.mark.unit
def test_continuity_counts_gaps_duplicates_reordering_and_restarts():
    stats = TopicStats('/bp/aortic', bm.PRESSURE_CHUNK, chunks=True)
    # 0 50 | skip 100 | 150 200 200(dup) 250 | 100 arrives late | 300 | skip 350,400 | 450
    chunk_stream(stats, [0, 50, 150, 200, 200, 250, 100, 300, 450])
    s = stats.snapshot(T0 + 10 * 50 * MS)
    assert (s['gaps'], s['missing_samples'], s['duplicates'], s['reordered'], s['restarts']) == (
        2,
        100,
        1,
        1,
        0,
    )
    # a chunk straddling the end of what was seen: a duplicate that also extends the stream
    stats.add(T0 + 11 * 50 * MS, stamp_ns=T0, first_sample_index=475, samples=50)
    stats.add(T0 + 12 * 50 * MS, stamp_ns=T0, first_sample_index=525, samples=50)
    s = stats.snapshot(T0 + 12 * 50 * MS)
    assert (s['gaps'], s['missing_samples'], s['duplicates']) == (2, 100, 2)
    # the source starts over at index 0 with new stamps: a restart, not 1000s of duplicates;
    # the new stream's statistics start over (its counters, its window, its message count)
    chunk_stream(stats, range(0, 500, 50), t0=T0 + 10**9)
    s = stats.snapshot(T0 + 2 * 10**9)
    assert (s['gaps'], s['missing_samples'], s['duplicates'], s['restarts']) == (0, 0, 0, 1)
    assert (s['messages'], s['restart_reason']) == (10, 'stream restarted')
    assert s['restarted_s_ago'] == pytest.approx(1.0)
    # ... but chunk 0 again with its own stamp is a duplicate
    stats.add(T0 + 3 * 10**9, stamp_ns=T0 + 10**9 - 2 * MS, first_sample_index=0, samples=50)
    assert stats.snapshot(T0 + 3 * 10**9)['duplicates'] == 1
    assert stats.snapshot(T0 + 3 * 10**9)['restarts'] == 1


@pytest.mark.unit
def test_memory_stays_bounded_over_100k_updates():
    stats = TopicStats(
        '/bcg/limb', bm.LIMB_BCG_CHUNK, chunks=True, window_s=5.0, max_messages=1_000, max_holes=16
    )
    index = 0

    def feed(start: int, count: int) -> None:
        nonlocal index
        for k in range(start, start + count):
            t = T0 + k * 10_000  # 100 kHz: 100k updates stay inside one 5 s window
            stats.add(
                t,
                publish_ns=t - MS,
                stamp_ns=t - MS,
                nbytes=100,
                first_sample_index=index,
                samples=10,
            )
            index += 10 + (10 if k % 10 == 9 else 0)  # every 10th chunk followed by a gap

    tracemalloc.start()
    try:
        feed(0, 10_000)
        before, _ = tracemalloc.get_traced_memory()
        feed(10_000, 90_000)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - before < 64_000, f'grew by {after - before} bytes over 90k updates'
    s = stats.snapshot(T0 + 99_999 * 10_000)
    assert s['messages'] == 100_000
    assert (s['gaps'], s['missing_samples']) == (9_999, 99_990)
    assert s['rate_hz'] == pytest.approx(100_000.0, rel=1e-6)  # over the 1000 kept
    assert s['latency_ms_p99'] == pytest.approx(1.0)
    assert s['stamp_latency_ms_p99'] == pytest.approx(1.0)


# --- beats, diagnostics, rendering -------------------------------------------------------


@pytest.mark.unit
def test_beat_summary_converts_to_display_units(samples):
    beat = samples[bm.BEAT_FEATURES]
    b = beat_summary(beat)
    scale = {f'{p.from_label}{p.to_label}': p for p in beat.scale.pairs}
    wrist = {f'{p.from_label}{p.to_label}': p for p in beat.wrist.pairs}
    assert b['beat_index'] == 42 and b['onset_time_s'] == 124.0 and b['valid'] is True
    assert b['scale_ij_ms'] == pytest.approx(scale['IJ'].interval * 1e3)
    assert b['scale_jk_um'] == pytest.approx(scale['JK'].amplitude * 1e6)
    assert b['wrist_jk_ms'] == pytest.approx(wrist['JK'].interval * 1e3)
    assert b['wrist_jk_mm_s2'] == pytest.approx(wrist['JK'].amplitude * 1e3)
    assert math.isnan(b['wrist_kl_ms']) and math.isnan(b['wrist_kl_mm_s2'])  # L not found
    assert b['missing_waves'] == ['wrist L']
    rclpy_b = beat_summary(bm.to_rclpy(beat))
    assert to_json_line(rclpy_b) == to_json_line(b)  # both message flavours read the same


def _snapshot_with_everything(samples) -> dict:
    monitor = GraphMonitor(2.0)
    monitor.watch(PRESSURE, bm.PRESSURE_CHUNK, chunks=True, qos='reliable')
    monitor.watch(BEATS, bm.BEAT_FEATURES, chunks=False, qos='best_effort')
    chunk_stream(monitor.topics[PRESSURE], [0, 50, 150])
    monitor.add(BEATS, T0, stamp_ns=T0 - 800 * MS, nbytes=600)
    monitor.add_beat(BEATS, T0, samples[bm.BEAT_FEATURES])
    store = bm.typestore().types
    status = store['diagnostic_msgs/msg/DiagnosticStatus'](
        level=1, name='limb_bcg: /body', message='late input', hardware_id='/body', values=[]
    )
    monitor.add_diagnostics(
        T0, store['diagnostic_msgs/msg/DiagnosticArray'](header=bm.make_header(0), status=[status])
    )
    return monitor.snapshot(T0 + 120 * MS)  # 20 ms after the last chunk


@pytest.mark.unit
def test_json_line_is_valid_json_with_null_for_nan(samples):
    snap = _snapshot_with_everything(samples)
    line = to_json_line(snap)
    assert '\n' not in line
    back = json.loads(line, parse_constant=lambda c: pytest.fail(f'{c} in JSON'))
    topic = back['topics'][PRESSURE]
    assert topic['rate_hz'] == pytest.approx(20.0) and topic['latency_ms_p50'] == pytest.approx(2)
    assert (topic['gaps'], topic['missing_samples']) == (1, 50)
    assert back['topics'][BEATS]['rate_hz'] is None  # one message: no rate yet
    assert back['beats'][BEATS]['wrist_kl_ms'] is None
    assert back['diagnostics'][0]['level'] == 'WARN'
    assert back['window_s'] == 2.0


@pytest.mark.unit
def test_table_shows_topics_beat_and_statuses(samples):
    text = format_table(_snapshot_with_everything(samples))
    assert '\x1b' not in text
    lines = text.splitlines()
    header = next(line for line in lines if line.startswith('topic'))
    assert header.split('  ')[0] == 'topic' and 'msg/s' in header
    assert [c.strip() for c in header.split('  ') if c.strip()][1:] == [
        'msg/s',
        'p50 ms',
        'p99 ms',
        'stamp ms',
        'age s',
    ]
    row = next(line for line in lines if line.startswith(PRESSURE)).split()
    # topic msg/s latency-p50 p99 stamp-latency age (the first table), then the stream's
    assert row == [PRESSURE, '20.0', '2.0', '2.0', '2.0', '0.0']
    stream = [line.split() for line in lines if line.startswith(PRESSURE)][1]
    # topic samples/s fs gaps missing dup reord restarts
    assert stream == [PRESSURE, '1000', '1000', '1', '50', '0', '0', '0']
    assert 'latency: publication to receipt' in lines[0]
    assert '/bcg/beats (BE)' in text
    assert 'beats on /bcg/beats: 72.3 bpm over 1 beat ' in text and 'missing: wrist L' in text
    assert any('µm' in line and line.strip().startswith('scale') for line in lines)
    assert any(line.split()[:2] == ['WARN', 'limb_bcg:'] and 'late input' in line for line in lines)


# --- the node over DDS ------------------------------------------------------------------


def _chunk(msgtype: str, node: Node, first: int, n: int = 50):
    stamp = node.get_clock().now().nanoseconds
    names = bm.chunk_signal_names(msgtype)
    return bm.to_rclpy(
        bm.make_chunk(
            msgtype,
            stamp_ns=stamp,
            sample_rate=1000.0,
            first_sample_index=first,
            **{k: np.zeros(n) for k in names},
        )
    )


def _diagnostics(node: Node):
    msg = DiagnosticArray(
        status=[
            DiagnosticStatus(
                level=DiagnosticStatus.WARN,
                name='limb_bcg: /fake_body',
                message='testing',
                hardware_id='/fake_body',
            )
        ]
    )
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


@pytest.mark.ros
def test_monitor_node_reports_rates_gaps_duplicates_beats_and_statuses(context, samples):
    from bcg_nodes.nodes.monitor import MonitorNode

    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    talker = Node('monitor_test_talker', context=context)
    pubs = {
        PRESSURE: talker.create_publisher(
            type(_chunk(bm.PRESSURE_CHUNK, talker, 0)), PRESSURE, reliable
        ),
        LIMB: talker.create_publisher(
            type(_chunk(bm.LIMB_BCG_CHUNK, talker, 0)), LIMB, best_effort
        ),
        BEATS: talker.create_publisher(
            type(bm.to_rclpy(samples[bm.BEAT_FEATURES])), BEATS, reliable
        ),
        '/diagnostics': talker.create_publisher(DiagnosticArray, '/diagnostics', 10),
    }
    monitor = MonitorNode(context=context, parameter_overrides=[Parameter('window_s', value=10.0)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(talker)
    executor.add_node(monitor)
    try:
        assert spin_until(
            executor,
            lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()),
            timeout=10.0,
        ), {t: p.get_subscription_count() for t, p in pubs.items()}
        beat = bm.to_rclpy(samples[bm.BEAT_FEATURES])
        ticks, period = 50, 0.05  # 20 Hz for 2.5 s
        start = time.monotonic()
        for k in range(ticks):
            if k != 10:  # chunk 10 never sent: a gap of 50 samples
                msg = _chunk(bm.PRESSURE_CHUNK, talker, 50 * k)
                pubs[PRESSURE].publish(msg)
                if k == 20:
                    pubs[PRESSURE].publish(msg)  # sent twice: a duplicate
            pubs[LIMB].publish(_chunk(bm.LIMB_BCG_CHUNK, talker, 50 * k))
            if k % 10 == 0:
                beat.beat_index = k // 10
                beat.header.stamp = talker.get_clock().now().to_msg()
                pubs[BEATS].publish(beat)
                pubs['/diagnostics'].publish(_diagnostics(talker))
            spin_to(executor, start + (k + 1) * period)
        assert spin_until(
            executor,
            lambda: (
                monitor.snapshot()['topics'][PRESSURE]['messages'] >= ticks
                and monitor.snapshot()['beats'].get(BEATS, {}).get('beat_index') == 4
            ),
            timeout=3.0,
        )
        snap = monitor.snapshot()
    finally:
        executor.shutdown()
        monitor.destroy_node()
        talker.destroy_node()

    bp = snap['topics'][PRESSURE]
    assert bp['type'] == bm.PRESSURE_CHUNK and bp['qos'] == 'reliable'
    assert bp['messages'] == ticks  # 49 distinct chunks + the duplicate
    assert bp['rate_hz'] == pytest.approx(20.0, rel=0.2)
    assert bp['samples_per_s'] == pytest.approx(1000.0, rel=0.2)
    assert bp['sample_rate_hz'] == 1000.0
    assert (
        bp['gaps'],
        bp['missing_samples'],
        bp['duplicates'],
        bp['reordered'],
        bp['restarts'],
    ) == (1, 50, 1, 0, 0)
    assert 0 <= bp['latency_ms_p50'] <= bp['latency_ms_p99'] < 250.0

    limb = snap['topics'][LIMB]  # a best-effort publisher is seen: subscribed best effort
    assert limb['qos'] == 'best_effort' and limb['type'] == bm.LIMB_BCG_CHUNK
    assert limb['rate_hz'] == pytest.approx(20.0, rel=0.2)
    assert limb['messages'] >= 0.9 * ticks
    assert math.isfinite(limb['latency_ms_p50'])

    b = snap['beats'][BEATS]
    want = beat_summary(samples[bm.BEAT_FEATURES])
    assert b['beat_index'] == 4
    for key in (
        'scale_ij_ms',
        'scale_jk_ms',
        'scale_ij_um',
        'scale_jk_um',
        'wrist_jk_ms',
        'wrist_jk_mm_s2',
        'onset_time_s',
        'valid',
        'invalid_reason',
    ):
        assert b[key] == pytest.approx(want[key]), key
    assert snap['topics'][BEATS]['rate_hz'] == pytest.approx(2.0, rel=0.2)

    statuses = {d['name']: d for d in snap['diagnostics']}
    assert statuses['limb_bcg: /fake_body']['level'] == 'WARN'
    assert statuses['limb_bcg: /fake_body']['message'] == 'testing'
    assert statuses['limb_bcg: /monitor']['level'] == 'OK'  # its own BcgNode diagnostics
    json.loads(to_json_line(snap), parse_constant=lambda c: pytest.fail(c))


@pytest.mark.ros
def test_monitor_parameters_file_explicit_topics_and_updates(context):
    from bcg_nodes.nodes.monitor import MonitorNode

    config = ROOT / 'ros_ws/src/limb_bcg/config/monitor.yaml'
    node = MonitorNode(context=context, cli_args=['--ros-args', '--params-file', str(config)])
    try:
        assert [node.param(p) for p in ('topics', 'window_s', 'refresh_s', 'json')] == [
            ['*'],
            5.0,
            1.0,
            False,
        ]
        assert node.snapshot()['topics'].keys() == {'/diagnostics'}
        assert not node.set_parameters([Parameter('window_s', value=-1.0)])[0].successful
        assert node.set_parameters([Parameter('window_s', value=3.0)])[0].successful
        assert node.monitor.window_s == 3.0 and node.snapshot()['window_s'] == 3.0
    finally:
        node.destroy_node()
    # named topics: the bag-convention ones are watched at once, under a namespace too
    node = MonitorNode(
        context=context,
        parameter_overrides=[Parameter('topics', value=['/subject_01/bp/aortic', BEATS])],
    )
    try:
        topics = node.snapshot()['topics']
        assert {t: s['type'] for t, s in topics.items()} == {
            '/subject_01/bp/aortic': bm.PRESSURE_CHUNK,
            BEATS: bm.BEAT_FEATURES,
        }
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match='topics'):
        MonitorNode(context=context, parameter_overrides=[Parameter('topics', value=[''])])


@pytest.mark.ros
@pytest.mark.cli
def test_monitor_process_prints_json_lines_while_the_graph_publishes(context):
    proc = start_python(
        '-m',
        'bcg_nodes.nodes.monitor',
        '--ros-args',
        '-p',
        'json:=true',
        '-p',
        'refresh_s:=0.5',
        cwd=ROOT,
        stdout=subprocess.PIPE,
    )
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)
    reader.start()
    talker = Node('monitor_test_process_talker', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(talker)
    pub = talker.create_publisher(
        type(_chunk(bm.PRESSURE_CHUNK, talker, 0)),
        PRESSURE,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    seen: list[dict] = []
    try:
        deadline, k = time.monotonic() + 25.0, 0
        while time.monotonic() < deadline and proc.poll() is None:
            pub.publish(_chunk(bm.PRESSURE_CHUNK, talker, 50 * k))
            k += 1
            executor.spin_once(timeout_sec=0.05)
            while not lines.empty():
                seen.append(json.loads(lines.get(), parse_constant=lambda c: pytest.fail(c)))
            last = seen[-1]['topics'].get(PRESSURE) if seen else None
            if last and last['messages'] >= 20 and last['rate_hz'] is not None:
                break
        else:
            pytest.fail(
                f'no JSON line with {PRESSURE} traffic; rc={proc.poll()}, '
                f'{len(seen)} lines, stderr: {proc.stderr.read() if proc.poll() else ""}'
            )
    finally:
        executor.shutdown()
        talker.destroy_node()
        (rc,) = stop_processes([proc], signal.SIGINT)  # Ctrl-C
    assert rc == 0, proc.stderr.read()
    assert len(seen) >= 2
    bp = seen[-1]['topics'][PRESSURE]
    assert bp['type'] == bm.PRESSURE_CHUNK and bp['gaps'] == 0 and bp['duplicates'] == 0
    assert 5.0 < bp['rate_hz'] < 40.0  # published about every 50 ms
    assert bp['latency_ms_p50'] is not None and bp['latency_ms_p50'] < 250.0
    assert {'time_s', 'window_s', 'topics', 'beats', 'diagnostics', 'node'} <= seen[-1].keys()
    times = [s['time_s'] for s in seen]
    assert all(0.2 < b - a < 1.5 for a, b in zip(times, times[1:]))  # refresh_s 0.5
