"""The measured_analysis node on real DDS: measured chunks in, /measured/beats and
/measured/ensemble out, equal to the offline analysis of the same streams."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import start_bcg, stop_processes

import bcg_msgs_py as bm
from bcg_nodes.core.measured_like import MODERATE, make_measured_like
from bcg_nodes.core.measured_pipeline import analyse_streams
from bcg_nodes.harness import Graph
from bcg_nodes.topics import (
    MEASURED_BEATS,
    MEASURED_ECG,
    MEASURED_ENSEMBLE,
    MEASURED_SCALE,
    MEASURED_WRIST,
)

pytestmark = pytest.mark.ros

FS = 500.0
TOPICS = {'ecg': MEASURED_ECG, 'scale': MEASURED_SCALE, 'wrist': MEASURED_WRIST}


def _chunk(x, first, fs=FS, stamp0=1_700_000_000 * 10**9):
    from bcg_nodes.nodes.common import chunk_message

    return chunk_message(
        bm.SIGNAL_CHUNK,
        stamp_ns=stamp0 + round(first / fs * 1e9),
        sample_rate=fs,
        first_sample_index=first,
        frame_id='subject_x',
        samples=x,
    )


def _run(streams, reference, chunk=137):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    names = list(streams)
    with Graph(
        nodes=('measured_analysis',),
        params={'measured_analysis': {'streams': names, 'reference': reference}},
        collect=(MEASURED_BEATS, MEASURED_ENSEMBLE),
    ) as g:
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        from bcg_msgs.msg import SignalChunk

        pubs = {n: g.collector.create_publisher(SignalChunk, TOPICS[n], qos) for n in names}
        assert g.spin_until(
            lambda: all(g.collector.count_subscribers(TOPICS[n]) for n in names), 10.0
        )
        n = len(next(iter(streams.values())))
        for first in range(0, n, chunk):
            for name in names:  # interleaved, in turn
                pubs[name].publish(_chunk(streams[name][first : first + chunk], first))
            g.executor.spin_once(timeout_sec=0)
        for name in names:
            pubs[name].publish(_chunk(np.empty(0), n))
        offline = analyse_streams(FS, streams, reference=reference)
        assert g.spin_until(
            lambda: (
                len(g.messages[MEASURED_BEATS]) >= len(offline.beats)
                and len(g.messages[MEASURED_ENSEMBLE]) >= len(offline.ensembles)
            ),
            60.0,
        ), (len(g.messages[MEASURED_BEATS]), len(offline.beats))
        g.spin_until(lambda: False, 0.5)  # nothing more comes
        return g.messages[MEASURED_BEATS], g.messages[MEASURED_ENSEMBLE], offline, g


@pytest.mark.parametrize('reference', ['ecg_r', 'bcg_j'])
def test_the_node_publishes_the_offline_beats_and_ensembles(reference):
    rec = make_measured_like(30.0, FS, noise=MODERATE, rng=11)
    streams = {'ecg': rec.ecg, 'scale': rec.scale_displacement, 'wrist': rec.wrist_acceleration}
    if reference == 'bcg_j':
        streams.pop('ecg')
    beats, ensembles, offline, _ = _run(streams, reference)
    assert len(beats) == len(offline.beats) >= 25
    assert len(ensembles) == len(offline.ensembles) >= 2
    for msg, rec_ in zip(beats, offline.beats):
        assert msg.onset_sample_index == rec_.onset_sample_index
        assert msg.valid == rec_.valid and msg.invalid_reason == rec_.invalid_reason
        assert msg.header.frame_id == 'subject_x'
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp == 1_700_000_000 * 10**9 + round(rec_.onset_sample_index / FS * 1e9)
        for sig in ('scale', 'wrist'):
            got = [(w.label, w.found, w.time_after_onset) for w in getattr(msg, sig).waves]
            want = [(w.label, w.found, w.time_after_onset) for w in getattr(rec_, sig).waves]
            assert [g[:2] for g in got] == [w[:2] for w in want]
            np.testing.assert_allclose(
                [g[2] for g in got], [w[2] for w in want], rtol=0, atol=1e-12, equal_nan=True
            )
        assert all(not w.found and w.missing_reason == 'not measured' for w in msg.force.waves)
    for msg, ens in zip(ensembles, offline.ensembles):
        assert msg.onset_sample_index == ens.record.onset_sample_index
        assert msg.valid == ens.record.valid


@pytest.mark.slow
def test_the_node_runs_as_its_own_process(tmp_path):
    """``bcg node measured_analysis`` as an OS process (real DDS between processes): the
    beats it publishes from the test's chunks are the offline analysis's."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rec = make_measured_like(24.0, FS, noise=MODERATE, rng=12)
    streams = {'scale': rec.scale_displacement, 'wrist': rec.wrist_acceleration}
    offline = analyse_streams(FS, streams, reference='bcg_j')
    log = tmp_path / 'node.log'
    with Graph(nodes=(), collect=(MEASURED_BEATS, MEASURED_ENSEMBLE)) as g:
        proc = start_bcg(
            'node', 'measured_analysis', '--ros-args', '-p', 'streams:=[scale, wrist]',
            '-p', 'reference:=bcg_j', stderr=log.open('w'),
        )  # fmt: skip
        try:
            from bcg_msgs.msg import SignalChunk

            qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
            pubs = {n: g.collector.create_publisher(SignalChunk, TOPICS[n], qos) for n in streams}
            assert g.spin_until(
                lambda: (
                    all(p.get_subscription_count() for p in pubs.values())
                    and g.collector.count_publishers(MEASURED_BEATS) == 1
                ),
                40.0,
            ), log.read_text()
            g.spin_until(lambda: False, 1.0)  # the node's side of the connection settles
            n = rec.n_samples
            for first in range(0, n, 250):
                for name, x in streams.items():
                    pubs[name].publish(_chunk(x[first : first + 250], first))
                g.executor.spin_once(timeout_sec=0)
            for name in streams:
                pubs[name].publish(_chunk(np.empty(0), n))
            assert g.spin_until(
                lambda: len(g.messages[MEASURED_BEATS]) >= len(offline.beats), 60.0
            ), (len(g.messages[MEASURED_BEATS]), len(offline.beats), log.read_text())
        finally:
            stop_processes([proc])
    got = [(m.onset_sample_index, m.valid) for m in g.messages[MEASURED_BEATS]]
    assert got == [(b.onset_sample_index, b.valid) for b in offline.beats]
