"""The node graph on real rclpy nodes over DDS: equivalence with the core, policies, processes."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
from helpers import start_bcg, stop_processes
from msgsamples import assert_same_beat
from rclpy.parameter import Parameter

import bcg_msgs_py as bm
from bcg_nodes.bags import write_pressure
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.harness import Graph
from bcg_nodes.nodes.common import chunk_message
from bcg_nodes.topics import BEATS, FORCE, LIMB, PRESSURE

pytestmark = pytest.mark.ros

FS = 500.0


@pytest.fixture(scope='module')
def bp_bag(tmp_path_factory) -> Path:
    """20 s of generated BP at 500 Hz in 50-sample chunks."""
    waves = simulate(
        Subject(), FS, 20.0, first_onset=0.3, variability=Variability.typical(), rng=11
    )
    path = tmp_path_factory.mktemp('bags') / 'bp'
    with bm.BagWriter(path) as writer:
        write_pressure(writer, waves.p0, waves.p1, waves.p2, FS, start_ns=1_000_000_000)
    return path


@pytest.fixture(scope='module')
def offline(bp_bag):
    seg = bm.read_stream(bp_bag, bm.PRESSURE_CHUNK).segments[0]
    sim = run_model(seg.signals['p0_inlet'], seg.signals['p1_arch'], seg.signals['p2_outlet'], FS)
    records, _ = sim.features()
    return sim, records


def assert_same_beats(received, records, tol=1e-9):
    assert len(received) == len(records)
    for msg, rec in zip(received, records):
        assert_same_beat(msg, rec, tol=tol)


@pytest.mark.parametrize(
    'chunk_size, rate, batch_s',
    [(50, 0.0, 0.1), (7, 0.0, 0.1), (333, 0.0, 0.1), (50, 8.0, 0.1), (7, 0.0, 0.0), (50, 0.0, 1.5)],
)
def test_graph_equals_offline_core(bp_bag, offline, chunk_size, rate, batch_s):
    """Any chunk size, rate and analysis batch: the offline core's samples and features."""
    sim, records = offline
    params = {
        'bp_playback': {'bag': str(bp_bag), 'rate': rate, 'chunk_size': chunk_size},
        'wave_analysis': {'batch_s': batch_s},
    }
    with Graph(params=params) as g:
        result = g.run(timeout=120)
    limb = result.chunks(LIMB)
    assert limb.gaps == [] and limb.duplicate_chunks == 0 and len(limb.segments) == 1
    seg = limb.segments[0]
    assert seg.n_samples == sim.n_samples  # every sample, once
    scale = np.max(np.abs(sim.scale_displacement))
    np.testing.assert_allclose(
        seg.signals['scale_displacement'], sim.scale_displacement, rtol=0, atol=1e-12 * scale
    )
    np.testing.assert_allclose(
        seg.signals['wrist_acceleration'],
        sim.wrist_acceleration,
        rtol=0,
        atol=1e-12 * np.max(np.abs(sim.wrist_acceleration)),
    )
    force = result.chunks(FORCE).segments[0]
    np.testing.assert_array_equal(force.signals['force'], sim.force)
    assert_same_beats(result.messages[BEATS], records)
    # stamps: each chunk at its first sample, beats at their onsets
    first = result.messages[LIMB][3]
    assert bm.stamp_to_ns(first.header.stamp) == 1_000_000_000 + round(
        first.first_sample_index / FS * 1e9
    )
    beat = result.messages[BEATS][2]
    assert bm.stamp_to_ns(beat.header.stamp) == pytest.approx(1e9 + beat.onset_time * 1e9, abs=2)
    if rate:
        assert result.wall_s == pytest.approx(20.0 / rate, rel=0.35)


def test_feed_arrays_into_a_subset(offline):
    sim, _ = offline
    with Graph(nodes=('aorta', 'body')) as g:
        g.wait_for_connections()
        g.feed(sim.p0, sim.p1, sim.p2, FS, chunk_size=64)
        result = g.run(timeout=60)
    seg = result.chunks(LIMB).segments[0]
    np.testing.assert_allclose(
        seg.signals['scale_displacement'],
        sim.scale_displacement,
        rtol=0,
        atol=1e-12 * np.max(np.abs(sim.scale_displacement)),
    )
    asc = [m for m in result.messages.get(FORCE, [])]
    assert asc


def test_gap_nan_and_parameter_policies(offline):
    sim, _ = offline
    p0 = sim.p0.copy()
    p0[3000:3010] = np.nan  # NaN run: skipped samples
    with Graph(nodes=('aorta', 'body', 'wave_analysis')) as g:
        g.wait_for_connections()
        body = g.nodes['body']
        # an invalid update is refused with a reason; the old value stays
        [res] = body.set_parameters([Parameter('m2', value=-8.0)])
        assert not res.successful and 'm2' in res.reason
        assert body.param('m2') == 8.0
        [res] = body.set_parameters([Parameter('qos_depth', value=5)])
        assert not res.successful  # read-only
        g.feed(p0[:6000], sim.p1[:6000], sim.p2[:6000], FS, end=False)
        g.feed(
            p0[6500:],
            sim.p1[6500:],
            sim.p2[6500:],
            FS,
            first_sample_index=6500,
            start_ns=round(6500 / FS * 1e9),
        )  # 500 samples lost
        result = g.run(timeout=60)
        assert g.nodes['aorta'].counters['skipped_samples'] == 10
        assert body.counters['force_gaps'] == 2 and body.counters['force_missing_samples'] == 510
    limb = result.chunks(LIMB)
    assert limb.gaps == [(3000, 10), (6000, 500)]
    for seg in limb.segments:
        assert np.isfinite(seg.signals['scale_displacement']).all()
    beats = result.messages[BEATS]
    touching = [
        b
        for b in beats
        if b.onset_sample_index < 6500 and b.onset_sample_index + b.duration * FS > 6000
    ]
    assert not any(b.valid for b in touching)
    # the body filter restarted at rest after each limb gap: the beats starting within
    # settle_s (3 s) of a gap's end are invalid, 'limb BCG settling'
    settle_n = 3.0 * FS
    settling = [
        b for b in beats if any(0 <= b.onset_sample_index - end < settle_n for end in (3010, 6500))
    ]
    assert settling
    assert all(not b.valid and 'settling' in b.invalid_reason for b in settling), [
        (b.onset_sample_index, b.valid, b.invalid_reason) for b in settling
    ]
    assert sum(b.valid for b in beats) >= 9


def test_runtime_parameter_update_takes_effect(offline):
    sim, _ = offline
    with Graph(nodes=('aorta', 'body')) as g:
        g.wait_for_connections()
        [res] = g.nodes['body'].set_parameters([Parameter('k5', value=1.6e6)])
        assert res.successful
        g.feed(sim.p0[:2000], sim.p1[:2000], sim.p2[:2000], FS)
        result = g.run(timeout=60)
    seg = result.chunks(LIMB).segments[0]
    stiffer = run_model(
        sim.p0[:2000],
        sim.p1[:2000],
        sim.p2[:2000],
        FS,
        __import__('bcg_nodes.core.pipeline', fromlist=['ModelParams']).ModelParams(
            body=__import__('bcg_nodes.core.body', fromlist=['x']).BodyParams(k5=1.6e6)
        ),
    )
    np.testing.assert_allclose(
        seg.signals['scale_displacement'],
        stiffer.scale_displacement,
        rtol=0,
        atol=1e-12 * np.max(np.abs(stiffer.scale_displacement)),
    )


def test_diagnostics_and_sim_time(bp_bag):
    from diagnostic_msgs.msg import DiagnosticArray

    params = {'bp_playback': {'bag': str(bp_bag), 'rate': 1.0}, 'aorta': {'use_sim_time': True}}
    with Graph(nodes=('bp_playback', 'aorta'), params=params, collect=(FORCE,)) as g:
        seen: list = []
        g.collector.create_subscription(DiagnosticArray, '/diagnostics', seen.append, 50)
        g.spin_until(lambda: False, timeout=2.6)
        names = [s.name for m in seen for s in m.status]
        assert names.count('limb_bcg: /aorta') >= 2 and names.count('limb_bcg: /bp_playback') >= 2
        status = next(s for m in reversed(seen) for s in m.status if s.name.endswith('/aorta'))
        assert int(dict((v.key, v.value) for v in status.values)['pressure_chunks']) > 10
        # the aorta node's clock follows /clock (data time: the bag starts at 1 s)
        now = g.nodes['aorta'].get_clock().now().nanoseconds / 1e9
        assert 1.5 < now < 4.5


def test_playback_loop_offset_and_remap(bp_bag):
    params = {
        'bp_playback': {
            'bag': str(bp_bag),
            'rate': 0.0,
            'chunk_size': 100,
            'loop': True,
            'start_offset_s': 15.0,
            'output_topic': '/bp/other',
        }
    }
    with Graph(nodes=('bp_playback',), params=params, collect=('/bp/other',)) as g:
        g.spin_until(lambda: len(g.messages['/bp/other']) >= 150, timeout=30)
    msgs = g.messages['/bp/other']
    report = bm.join_chunks(msgs, msgtype=bm.PRESSURE_CHUNK)
    assert report.gaps == [] and report.duplicate_chunks == 0
    assert msgs[0].first_sample_index == 7500  # 15 s at 500 Hz
    assert report.n_samples >= 150 * 100 - 100  # several passes, one stream
    stamps = [bm.stamp_to_ns(m.header.stamp) for m in msgs]
    assert stamps == sorted(stamps)


def test_bad_bag_is_a_clear_error(tmp_path):
    with pytest.raises(bm.BagError, match='no such bag'):
        Graph(nodes=('bp_playback',), params={'bp_playback': {'bag': str(tmp_path / 'no')}})
    with pytest.raises(ValueError, match='must name a bag'):
        Graph(nodes=('bp_playback',))


@pytest.mark.cli
@pytest.mark.slow
def test_one_process_per_node_gives_the_same_features(bp_bag, offline):
    """aorta, body and wave_analysis as separate processes; playback here; same beats."""
    _, records = offline
    procs = [
        start_bcg('node', name, '--ros-args', '-p', 'qos_depth:=2000')
        for name in ('aorta', 'body', 'wave_analysis')
    ]
    try:
        params = {
            'bp_playback': {
                'bag': str(bp_bag),
                'rate': 0.0,
                'pace_topics': [LIMB],
                'max_ahead_s': 2.0,
                'wait_for_subscribers': 3,
            }
        }
        with Graph(nodes=('bp_playback',), params=params) as g:
            assert g.spin_until(
                lambda: all(g.collector.count_publishers(t) >= 1 for t in (FORCE, LIMB, BEATS)),
                timeout=30,
            )
            g.spin_until(lambda: len(g.messages[BEATS]) >= len(records), timeout=90)
        assert_same_beats(g.messages[BEATS], records)
    finally:
        stop_processes(procs, signal.SIGINT)
    assert all(p.returncode == 0 for p in procs), [p.stderr.read() for p in procs]


@pytest.mark.parametrize('order', ['pressure first', 'limb last', 'round robin', 'limb first'])
def test_settling_flags_in_any_interleaving(offline, order):
    """The graph's streams arrive in any interleaving (the limb BCG two nodes behind the
    pressure, or not): the settling flags after a NaN-run gap and a pressure gap are the
    same in each. (Before the continuity rewrite, the analyzer's buffer trimmed past its end
    took the next limb chunk for a repeat: the first gap's flags were lost and the second
    gap placed at 6498-6500, as in the graph test above in about 1 run in 3.)"""
    from bcg_nodes.core.analysis import STREAMS, StreamAnalysis

    sim, _ = offline
    keep = np.ones(sim.p0.size, bool)
    keep[6000:6500] = False  # the pressure gap: nothing downstream either
    limb_keep = keep.copy()
    limb_keep[3000:3010] = False  # the NaN run: skipped by the aorta node
    signals = {
        'pressure': {'p0_inlet': sim.p0},
        'limb': {k: getattr(sim, k) for k in STREAMS['limb']},
        'force': {'force': sim.force},
    }
    chunks = {}
    for stream, mask in (('pressure', keep), ('limb', limb_keep), ('force', limb_keep)):
        out = []
        for first in range(0, sim.p0.size, 50):
            idx = np.flatnonzero(mask[first : first + 50]) + first
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []
            for run in runs:
                out.append((int(run[0]), {k: v[run] for k, v in signals[stream].items()}))
        empty = {k: np.empty(0) for k in STREAMS[stream]}
        chunks[stream] = [*out, (sim.p0.size, empty)]  # the end-of-stream marker
    names = {
        'pressure first': ['pressure', 'force', 'limb'],
        'limb last': ['force', 'pressure', 'limb'],
        'limb first': ['limb', 'force', 'pressure'],
    }
    if order == 'round robin':
        sequence = [
            (s, c)
            for row in zip(*(chunks[s] for s in ('pressure', 'force', 'limb')))
            for s, c in zip(('pressure', 'force', 'limb'), row)
        ]
    else:
        sequence = [(s, c) for s in names[order] for c in chunks[s]]
    analysis = StreamAnalysis(0.1)
    beats = [
        b.record
        for stream, (first, arrays) in sequence
        for b in analysis.add(stream, first, FS, round(first / FS * 1e9), arrays)
    ]
    assert analysis.counts['ends_of_stream'] == 1
    settling = [
        b for b in beats if any(0 <= b.onset_sample_index - e < 3 * FS for e in (3010, 6500))
    ]
    assert len(settling) >= 8
    assert all(not b.valid and 'settling' in b.invalid_reason for b in settling), [
        (b.onset_sample_index, b.invalid_reason) for b in settling
    ]
    reasons = ' '.join(b.invalid_reason for b in settling)
    assert 'gap at samples 3000-3010' in reasons and 'gap at samples 6000-6500' in reasons


def test_default_executor_serves_every_ready_subscription():
    """The harness's default executor runs every subscription that is ready, whichever
    topic keeps arriving and however spin_once's timeout changes. (rclpy's executor started
    a new wait at each change of timeout and ran only the first ready entity of each: the
    collector's /bcg/beats, behind a busier subscription, got 4 beats of each minute fed in
    the soak, the rest queued in DDS until the reader's limit, then nothing: the 2 h soak's
    stall at 5292 beats.)"""
    from bcg_msgs.msg import BeatFeatures

    with Graph(nodes=(), collect=(PRESSURE, BEATS)) as g:
        beats = g.collector.create_publisher(BeatFeatures, BEATS, 100)
        assert g.spin_until(lambda: beats.get_subscription_count() == 1, 10)
        assert g.spin_until(lambda: g.feeder.get_subscription_count() == 1, 10)
        for i in range(5):
            beats.publish(BeatFeatures(beat_index=i))
        chunk = chunk_message(
            bm.PRESSURE_CHUNK,
            stamp_ns=0,
            sample_rate=FS,
            first_sample_index=0,
            p0_inlet=np.zeros(5),
            p1_arch=np.zeros(5),
            p2_outlet=np.zeros(5),
        )
        for _ in range(100):  # /bp/aortic, subscribed before /bcg/beats, is always ready
            for _ in range(3):
                g.feeder.publish(chunk)
            g.executor.spin_once(timeout_sec=0)
            g.executor.spin_once(timeout_sec=0.01)
        assert g.received[BEATS] == 5, (g.received[BEATS], g.received[PRESSURE])
