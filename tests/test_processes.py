"""The graph over processes (``bcg node ...``, ``bcg record``, ``bcg monitor`` as their own OS
processes, real DDS): nothing lost by default, each new stream started clean, stopped nodes
reported. The test's own side is a harness :class:`Graph` without nodes (its collector
subscribes, its feeder publishes pressure chunks)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import pytest
from helpers import start_bcg, stop_processes, wait_until

import bcg_msgs_py as bm
from bcg_msgs_py.bag import read_raw
from bcg_nodes.bags import write_pressure
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.harness import Graph
from bcg_nodes.nodes.common import INPUT_STALE_S, chunk_message
from bcg_nodes.topics import DIAGNOSTICS, FORCE, PRESSURE

pytestmark = pytest.mark.ros

FS = 500.0
TIMEOUT = 40.0


def _bag(path: Path, seconds: float, start_ns: int, rng: int) -> tuple[Path, int]:
    """A generated BP bag (50-sample chunks); returns it and its number of samples."""
    waves = simulate(Subject(), FS, seconds, first_onset=0.3, rng=rng)
    with bm.BagWriter(path) as writer:
        write_pressure(writer, waves.p0, waves.p1, waves.p2, FS, start_ns=start_ns)
    return path, waves.p0.size


def _ended(g: Graph, topic: str, count: int = 1) -> bool:
    """``count`` end-of-stream markers have reached the collector on ``topic``."""
    return sum(len(bm.chunk_arrays(m)['force']) == 0 for m in g.messages.get(topic, [])) >= count


def _streams(messages: list) -> list[list]:
    """The chunk messages split at each end-of-stream marker (markers left out)."""
    out: list[list] = [[]]
    for m in messages:
        if len(next(iter(bm.chunk_arrays(m).values()))):
            out[-1].append(m)
        else:
            out.append([])
    return out


def _log(tmp_path: Path, name: str):
    return (tmp_path / f'{name}.log').open('w')


def test_playback_into_running_nodes_loses_nothing_by_default(tmp_path):
    """``bcg node bp_playback`` started into a running aorta process (defaults only): it
    waits for the pipeline's subscribers of /bp/aortic (logged), so every sample of the bag
    comes out of the aorta. (It started at once and the first chunks were lost while DDS
    connected the processes.)"""
    bag, n = _bag(tmp_path / 'bp', 10.0, 10**9, rng=1)
    with Graph(nodes=(), collect=(PRESSURE, FORCE)) as g:
        procs = [start_bcg('node', 'aorta', stderr=_log(tmp_path, 'aorta'))]
        try:
            # the aorta's subscription and publisher are there (ours is the 2nd subscriber)
            assert g.spin_until(
                lambda: (
                    g.collector.count_subscribers(PRESSURE) == 2
                    and g.collector.count_publishers(FORCE) == 1
                ),
                TIMEOUT,
            )
            log = tmp_path / 'playback.log'
            procs.append(
                start_bcg(
                    'node', 'bp_playback', '--ros-args', '-p', f'bag:={bag}', '-p', 'rate:=0.0',
                    stderr=log.open('w'),
                )
            )  # fmt: skip
            assert g.spin_until(lambda: _ended(g, FORCE), TIMEOUT), log.read_text()
        finally:
            stop_processes(procs)
    for topic, msgtype in ((PRESSURE, bm.PRESSURE_CHUNK), (FORCE, bm.FORCE_CHUNK)):
        [msgs, _] = _streams(g.messages[topic])  # one stream, then its end marker
        report = bm.join_chunks(msgs, topic=topic, msgtype=msgtype)
        assert report.gaps == [] and len(report.segments) == 1, (topic, report.gaps)
        seg = report.segments[0]
        assert seg.first_sample_index == 0 and seg.n_samples == n, (topic, seg.first_sample_index)
    text = log.read_text()
    assert 'waiting for 2 subscribers of /bp/aortic' in text and 'starting' in text, text


@pytest.mark.slow  # two playback processes: ~12 s idle, 25 s on a loaded machine
def test_a_second_bag_into_running_nodes_is_a_new_stream(tmp_path):
    """Two bags played one after the other into a running aorta process, the second stamped
    EARLIER than the first: after the first one's end marker the second is a new stream,
    processed whole from its index 0, and the aorta logs it. (It was dropped as repeats,
    without a word.)"""
    first, n1 = _bag(tmp_path / 'first', 6.0, 100 * 10**9, rng=2)
    second, n2 = _bag(tmp_path / 'second', 4.0, 10**9, rng=3)
    aorta_log = tmp_path / 'aorta.log'
    with Graph(nodes=(), collect=(PRESSURE, FORCE)) as g:
        procs = [start_bcg('node', 'aorta', stderr=aorta_log.open('w'))]
        try:
            assert g.spin_until(
                lambda: (
                    g.collector.count_subscribers(PRESSURE) == 2
                    and g.collector.count_publishers(FORCE) == 1
                ),
                TIMEOUT,
            )
            for k, bag in enumerate((first, second), 1):
                play = start_bcg(
                    'node',
                    'bp_playback',
                    '--ros-args',
                    '-p',
                    f'bag:={bag}',
                    '-p',
                    'rate:=0.0',
                    '-p',
                    'start_settle_s:=0.5',
                    stderr=_log(tmp_path, f'playback{k}'),
                )  # fmt: skip (the settling wait shortened: both ends are matched)
                procs.append(play)
                assert g.spin_until(lambda k=k: _ended(g, FORCE, k), TIMEOUT), aorta_log.read_text()
                play.wait(timeout=TIMEOUT)  # finished: the next one is a new publisher
        finally:
            stop_processes(procs)
    streams = _streams(g.messages[FORCE])
    for msgs, n in zip(streams[:2], (n1, n2)):
        report = bm.join_chunks(msgs, topic=FORCE, msgtype=bm.FORCE_CHUNK)
        assert report.gaps == [] and len(report.segments) == 1
        seg = report.segments[0]
        assert (seg.first_sample_index, seg.n_samples) == (0, n)
    assert streams[1][0].header.stamp.sec == 1  # the second bag's own stamps
    text = aorta_log.read_text()
    assert 'new pressure stream' in text and text.count('new pressure stream') == 1, text


def test_recorder_stopped_at_the_end_of_a_stream_keeps_its_last_chunks_and_marker(tmp_path):
    """``bcg record`` gets SIGINT while a stream is still coming (its last chunks and its
    end marker 0.6 s later): it records on until the end marker (at most ``--end-wait``),
    then closes; the bag holds every chunk and the marker. (It closed within 0.1-0.5 s and
    lost them.)"""
    out = tmp_path / 'rec'
    log = tmp_path / 'record.log'
    n_chunks, size = 120, 50
    with Graph(nodes=(), collect=(PRESSURE,)) as g:
        rec = start_bcg('record', '--out', out, '--topics', PRESSURE, stderr=log.open('w'))
        try:
            assert g.spin_until(lambda: g.feeder.get_subscription_count() == 2, TIMEOUT), (
                log.read_text()
            )

            def publish(i: int) -> None:
                zeros = np.zeros(0 if i == n_chunks else size)
                g.feeder.publish(
                    chunk_message(
                        bm.PRESSURE_CHUNK,
                        stamp_ns=10**9 + round(i * size / FS * 1e9),
                        sample_rate=FS,
                        first_sample_index=i * size,
                        p0_inlet=zeros,
                        p1_arch=zeros,
                        p2_outlet=zeros,
                    )
                )

            for i in range(n_chunks + 1):  # 100 Hz, the marker last
                if i == n_chunks - 60:
                    rec.send_signal(signal.SIGINT)
                publish(i)
                g.spin_until(lambda: False, 0.01)
            assert g.spin_until(lambda: rec.poll() is not None, 10.0)
        finally:
            stop_processes([rec])
    assert rec.returncode == 0, log.read_text()
    stream = bm.read_stream(out, bm.PRESSURE_CHUNK)
    assert stream.gaps == [] and stream.segments[0].n_samples == n_chunks * size
    sizes = [bm.chunk_header(data)[2] for _, data in read_raw(out, PRESSURE)]
    assert sizes[-1] == 0 and sizes.count(0) == 1, log.read_text()  # the end marker
    assert 'waiting up to 5 s for the end of /bp/aortic' in log.read_text()


def test_a_stopped_node_goes_stale_in_the_monitor_and_a_starved_one_says_so(tmp_path):
    """A node process whose input stopped mid-stream reports STALE, 'no input for X s', in
    its own /diagnostics; once it is killed its statuses stop and ``bcg monitor`` shows it
    STALE ('no diagnostics for X s'). (Both stayed OK for ever.)"""
    monitor_out = tmp_path / 'monitor.jsonl'
    with Graph(nodes=(), collect=(PRESSURE, FORCE)) as g:
        statuses: list = []
        from diagnostic_msgs.msg import DiagnosticArray

        g.collector.create_subscription(DiagnosticArray, DIAGNOSTICS, statuses.append, 100)
        aorta = start_bcg('node', 'aorta', stderr=_log(tmp_path, 'aorta'))
        monitor = start_bcg(
            'monitor', '--json', stdout=monitor_out.open('w'), stderr=_log(tmp_path, 'monitor')
        )
        procs = [aorta, monitor]
        try:
            assert g.spin_until(lambda: g.collector.count_publishers(FORCE) == 1, TIMEOUT)
            zeros = np.zeros(50)
            for i in range(1000):  # chunks until the aorta's come back, then no end marker
                g.feeder.publish(
                    chunk_message(
                        bm.PRESSURE_CHUNK, stamp_ns=10**9 + i * 10**8, sample_rate=FS,
                        first_sample_index=50 * i, p0_inlet=zeros, p1_arch=zeros,
                        p2_outlet=zeros,
                    )
                )  # fmt: skip
                g.spin_until(lambda: False, 0.01)
                if g.received[FORCE] >= 5:
                    break
            assert g.received[FORCE] >= 5

            def aorta_status() -> tuple[int, str] | None:
                for m in reversed(statuses):
                    for s in m.status:
                        if s.name.endswith('/aorta'):
                            return s.level[0], s.message
                return None

            assert g.spin_until(lambda: (aorta_status() or (0, ''))[0] == 3, INPUT_STALE_S + 5), (
                aorta_status()
            )
            assert 'no input for' in aorta_status()[1]

            def monitor_says() -> dict | None:
                # complete lines only: the monitor process may be writing the last one
                lines = monitor_out.read_text().split('\n')[:-1]
                for line in reversed(lines):
                    snap = json.loads(line)
                    found = [d for d in snap['diagnostics'] if d['name'].endswith('/aorta')]
                    return found[0] if found else None
                return None

            wait_until(
                lambda: 'no input for' in (monitor_says() or {}).get('message', ''),
                TIMEOUT,
                alive=[monitor],
            )
            aorta.send_signal(signal.SIGKILL)
            aorta.wait(timeout=10)
            said = monitor_says()  # the aorta's last status, as the monitor shows it
            assert said['level'] == 'STALE' and 'no input for' in said['message'], said

            def gone() -> bool:
                said = monitor_says() or {}
                return said.get('level') == 'STALE' and 'no diagnostics for' in said['message']

            wait_until(gone, 10.0, message=str(monitor_says()), alive=[monitor])
        finally:
            stop_processes(procs)


def test_monitor_marks_statuses_stale_after_three_periods():
    """The rule alone: a status is STALE once older than STALE_PERIODS of its period_s."""
    from bcg_nodes.monitoring import STALE_PERIODS, GraphMonitor

    class Status:
        def __init__(self, name: str, period: str) -> None:
            from diagnostic_msgs.msg import KeyValue

            self.name, self.level, self.message, self.hardware_id = name, b'\x00', 'ok', ''
            self.values = [KeyValue(key='period_s', value=period)]

    class Array:
        status = [Status('a', '1'), Status('b', '10')]

    mon = GraphMonitor()
    mon.add_diagnostics(0, Array())
    at = (STALE_PERIODS + 0.5) * 10**9
    levels = {d['name']: (d['level'], d['message']) for d in mon.snapshot(int(at))['diagnostics']}
    assert levels['a'][0] == 'STALE' and 'no diagnostics for 4 s (last OK: ok)' in levels['a'][1]
    assert levels['b'] == ('OK', 'ok')
