"""Reliability: bad bags, bad samples and stream faults, each tried and checked.

Every case states what it expects. Bad bags give one line on stderr and exit code 1 (never a
traceback, never a hang) or are read with the bad part skipped and counted.
"""

from __future__ import annotations

import functools
import random
import shutil
import subprocess
from pathlib import Path

import helpers
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import analyse
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.core.units import PA_PER_MMHG as MMHG
from bcg_nodes.harness import Graph

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / 'bags' / 'representative'
COMMANDS = (('info',), ('features',), ('replay',))


# bad input must fail in seconds: a command still running after 120 s hangs
bcg = functools.partial(helpers.bcg, timeout=120)


def one_line_error(done: subprocess.CompletedProcess, *needles: str) -> None:
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])
    assert 'Traceback' not in done.stderr, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]


def copy_with(tmp: Path, name: str, payload: bytes) -> Path:
    mcap = next(SAMPLE.glob('*.mcap'))
    bag = tmp / name
    bag.mkdir()
    shutil.copy(SAMPLE / 'metadata.yaml', bag / 'metadata.yaml')
    (bag / mcap.name).write_bytes(payload)
    return bag


# --- bad bags ------------------------------------------------------------------------------


@pytest.mark.cli
@pytest.mark.parametrize('command', COMMANDS)
def test_empty_file_and_empty_bag(tmp_path, command):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    one_line_error(bcg(*command, empty), 'not an MCAP file')
    with bm.BagWriter(tmp_path / 'nothing'):
        pass
    done = bcg(*command, tmp_path / 'nothing')
    if command == ('info',):
        assert done.returncode == 0 and 'messages:  0' in done.stdout
    else:
        one_line_error(done, 'nothing' if command == ('replay',) else 'no topics')


@pytest.mark.cli
@pytest.mark.slow
def test_truncated_at_random_bytes_then_repaired(tmp_path):
    """Refused with a hint; repair recovers exactly the messages of the complete chunks."""
    from mcap.reader import make_reader

    mcap = next(SAMPLE.glob('*.mcap'))
    data = mcap.read_bytes()
    with mcap.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    rng = random.Random(8)
    cuts = [rng.randrange(2000, len(data) - 100) for _ in range(4)]
    cuts.append(chunks[0].chunk_start_offset + chunks[0].chunk_length + 50)  # after chunk 1
    for i, cut in enumerate(cuts):
        bag = copy_with(tmp_path, f't{i}', data[:cut])
        for command in COMMANDS:
            one_line_error(bcg(*command, bag), 'cannot be read as a bag', 'bcg bag repair')
        fixed = bcg('bag', 'repair', bag)
        assert fixed.returncode == 0, fixed.stderr
        complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        info = bm.bag_info(bag)
        with (bag / mcap.name).open('rb') as f:
            counts = make_reader(f).get_summary().statistics.message_count
        assert info.message_count == counts
        if complete:
            assert info.message_count > 0
            seg = bm.read_stream(bag, bm.PRESSURE_CHUNK)
            assert seg.gaps == [] and seg.segments[0].first_sample_index == 0
        else:
            assert info.message_count == 0


@pytest.mark.cli
def test_corrupt_chunk(tmp_path):
    data = bytearray(next(SAMPLE.glob('*.mcap')).read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)
    bag = copy_with(tmp_path, 'corrupt', bytes(data))
    for command in (('features',), ('replay',)):
        one_line_error(bcg(*command, bag), 'damaged', 'bcg bag repair')


@pytest.mark.cli
@pytest.mark.parametrize('command', (('features',), ('replay',)))
def test_foreign_types_and_missing_topics(tmp_path, command):
    with bm.BagWriter(tmp_path / 'foreign') as writer:
        writer.write('/chatter', bm.typestore().types['std_msgs/msg/String'](data='hi'), 1)
    one_line_error(bcg(*command, tmp_path / 'foreign'), '/chatter')
    one_line_error(bcg('echo', SAMPLE, '--topic', '/nope'), 'has no topic /nope', '/bp/aortic')


@pytest.mark.cli
def test_wrong_schema_under_our_type_name(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(
        get_types_from_msg('float32[] p0_inlet\nstring note', 'bcg_msgs/msg/PressureChunk')
    )
    writer = Writer(tmp_path / 'wrong', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/bp/aortic', 'bcg_msgs/msg/PressureChunk', typestore=store)
    cls = store.types['bcg_msgs/msg/PressureChunk']
    for k in range(5):
        writer.write(
            conn,
            k,
            bytes(
                store.serialize_cdr(
                    cls(p0_inlet=np.zeros(10, np.float32), note='x'), 'bcg_msgs/msg/PressureChunk'
                )
            ),
        )
    writer.close()
    for command in COMMANDS:
        one_line_error(bcg(*command, tmp_path / 'wrong'), 'another definition', 'p0_inlet, note')


@pytest.mark.cli
def test_duplicates_and_out_of_order_stamps_offline(tmp_path):
    """Offline tools join by sample index: duplicates dropped and counted, order restored."""
    msgs = list(bm.read_messages(SAMPLE))
    with bm.BagWriter(tmp_path / 'dups') as writer:
        for k, m in enumerate(msgs[:600]):
            writer.write('/bp/aortic', m.msg, 10**12 - m.log_time_ns)  # stamps run backwards
            if k % 50 == 0:
                writer.write('/bp/aortic', m.msg, 10**12 - m.log_time_ns + 1)
    report = bm.read_stream(tmp_path / 'dups', bm.PRESSURE_CHUNK)
    assert report.duplicate_chunks == 12 and report.gaps == []
    assert report.segments[0].n_samples == 600 * 50
    done = bcg('features', tmp_path / 'dups', '--json')
    assert done.returncode == 0, done.stderr
    import json

    last = json.loads(done.stdout.splitlines()[-1])
    assert last['stream']['duplicate_chunks'] == 12
    assert last['summary']['valid_beats'] >= 60
    # live replay plays them in log-time order: late and repeated chunks are dropped by the
    # nodes (counted), and playback does not wait for samples that will never come
    done = bcg('replay', tmp_path / 'dups', timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert 'beats:' in done.stdout


# --- bad samples ---------------------------------------------------------------------------

FS = 500.0


@pytest.fixture(scope='module')
def clean_waves():
    return simulate(Subject(), FS, 60.0, first_onset=0.3, variability=Variability.typical(), rng=3)


def _corrupt(waves, kind: str):
    p = [waves.p0.copy(), waves.p1.copy(), waves.p2.copy()]
    a, b = int(20 * FS), int(22 * FS)
    for x in p:
        if kind == 'nan':
            x[a:b] = np.nan
        elif kind == 'inf':
            x[a:b:7] = np.inf
        elif kind == 'flat':
            x[a:b] = x[a]
        elif kind == 'clipping':
            x[a:b] = np.minimum(x[a:b], 90 * MMHG)
        elif kind == 'spike':
            x[a + 100 : a + 103] += 200 * MMHG
        elif kind == 'negative':
            x[a:b] = -5 * MMHG
        elif kind == 'implausible':
            x[a:b] = 320 * MMHG
        elif kind == 'unit_mistake':  # mmHg numbers stored as Pa
            x[a:b] = x[a:b] / MMHG
    return p, ((a + 100, a + 103) if kind == 'spike' else (a, b))


@pytest.mark.unit
@pytest.mark.parametrize(
    'kind', ['nan', 'inf', 'flat', 'clipping', 'spike', 'negative', 'implausible', 'unit_mistake']
)
def test_bad_samples_flagged_and_recovered(clean_waves, kind):
    """The span is flagged or its beats invalid, nothing counts inside it, and beats after it
    are analysed normally (no NaN propagating)."""
    (p0, p1, p2), (a, b) = _corrupt(clean_waves, kind)
    good = np.isfinite(p0) & np.isfinite(p1) & np.isfinite(p2)
    # the aorta node's policy: non-finite samples are skipped, so the filter never sees them
    force_parts, records, spans = [], [], []
    from bcg_nodes.core.analysis import WaveAnalyzer

    analyzer = WaveAnalyzer(FS)
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    for lo, hi in zip(edges[::2], edges[1::2]):
        sim = run_model(p0[lo:hi], p1[lo:hi], p2[lo:hi], FS)
        assert np.isfinite(sim.scale_displacement).all()
        records += analyzer.add_limb(int(lo), sim.scale_displacement, sim.wrist_acceleration)
        records += analyzer.add_force(int(lo), sim.force)
        records += analyzer.add_pressure(int(lo), p0[lo:hi])
        force_parts.append(sim.force)
    records += analyzer.flush()
    spans = analyzer.spans
    counted = [r for r in records if r.valid]
    inside = [
        r
        for r in counted  # beats that overlap the bad span
        if r.onset_sample_index < b and r.onset_sample_index + r.duration * FS > a
    ]
    assert not inside, [(r.onset_time, r.invalid_reason) for r in inside]
    flagged = spans or [r for r in records if not r.valid]
    assert flagged, f'{kind}: nothing flagged'
    after = [r for r in counted if r.onset_sample_index > b + 4 * FS]
    assert len(after) >= 25
    for r in after:
        assert all(w.found for w in r.scale.waves) and np.isfinite(r.scale.pairs[0].interval)


@pytest.mark.unit
def test_clean_reference_counts(clean_waves):
    """The reference for the cases above: the clean signal's beats are all counted."""
    sim = run_model(clean_waves.p0, clean_waves.p1, clean_waves.p2, FS)
    records, spans = analyse(FS, sim.p0, sim.scale_displacement, sim.wrist_acceleration, sim.force)
    assert spans == [] and all(r.valid for r in records) and len(records) >= 68


# --- stream faults on the live graph -------------------------------------------------------


def _waves(seconds: float = 24.0, fs: float = FS):
    return simulate(
        Subject(), fs, seconds, first_onset=0.3, variability=Variability.typical(), rng=21
    )


def _chunk(
    waves,
    lo: int,
    hi: int,
    *,
    fs: float = FS,
    index: int | None = None,
    stamp_ns: int | None = None,
):
    from bcg_nodes.nodes.common import chunk_message

    return chunk_message(
        bm.PRESSURE_CHUNK,
        stamp_ns=round(lo / fs * 1e9) if stamp_ns is None else stamp_ns,
        sample_rate=fs,
        first_sample_index=lo if index is None else index,
        p0_inlet=waves.p0[lo:hi],
        p1_arch=waves.p1[lo:hi],
        p2_outlet=waves.p2[lo:hi],
    )


def _end(index: int, fs: float = FS):
    from bcg_nodes.nodes.common import chunk_message

    return chunk_message(
        bm.PRESSURE_CHUNK,
        stamp_ns=round(index / fs * 1e9),
        sample_rate=fs,
        first_sample_index=index,
        p0_inlet=np.empty(0),
        p1_arch=np.empty(0),
        p2_outlet=np.empty(0),
    )


def _publish_all(graph, msgs, per_step: int = 1) -> None:
    from bcg_nodes.topics import PRESSURE

    graph.wait_for_connections()
    graph.spin_until(lambda: graph.collector.count_subscribers(PRESSURE) > 1, 10.0)
    for m in msgs:
        graph.feeder.publish(m)
        for _ in range(per_step):
            graph.executor.spin_once(timeout_sec=0.001)


@pytest.mark.ros
def test_duplicated_and_reordered_chunks_are_dropped_and_counted():
    """Live nodes keep the stream position: a repeated chunk is dropped (counted); a chunk
    that arrives after a later one is late, dropped and counted, and its samples are a
    counted gap downstream. Nothing is processed twice; no NaN."""
    waves = _waves()
    n = 50
    order = list(range(0, waves.n_samples, n))
    msgs = [_chunk(waves, i, i + n) for i in order]
    msgs.insert(100, _chunk(waves, order[99], order[99] + n))  # a duplicate
    msgs[200], msgs[201] = msgs[201], msgs[200]  # a swapped pair
    msgs.append(_end(waves.n_samples))
    from bcg_nodes.topics import LIMB

    with Graph(nodes=('aorta', 'body', 'wave_analysis')) as g:
        _publish_all(g, msgs)
        result = g.run(timeout=60)
        aorta = g.nodes['aorta'].counters
    assert aorta['pressure_repeated_samples'] == 2 * n  # the duplicate + the late
    assert aorta['pressure_gaps'] == 1 and aorta['pressure_missing_samples'] == n
    limb = result.chunks(LIMB)
    assert [g_[1] for g_ in limb.gaps] == [n] and limb.duplicate_chunks == 0
    for seg in limb.segments:
        assert np.isfinite(seg.signals['scale_displacement']).all()


@pytest.mark.ros
def test_sample_rate_change_mid_stream():
    """At a new rate the body filter is re-discretised carrying its state and the analysis
    restarts; beats go on being found at the new rate."""
    slow, fast = _waves(20.0, 500.0), _waves(20.0, 1000.0)
    msgs = [_chunk(slow, i, i + 50) for i in range(0, slow.n_samples, 50)]
    base = slow.n_samples
    msgs += [
        _chunk(
            fast, i, i + 100, fs=1000.0, index=base + i, stamp_ns=round((20.0 + i / 1000.0) * 1e9)
        )
        for i in range(0, fast.n_samples, 100)
    ]
    msgs.append(_end(base + fast.n_samples, 1000.0))
    from bcg_nodes.topics import BEATS, LIMB

    with Graph(nodes=('aorta', 'body', 'wave_analysis')) as g:
        _publish_all(g, msgs)
        result = g.run(timeout=60)
        assert g.nodes['body'].counters['force_rate_changes'] == 1
    rates = {float(m.sample_rate) for m in result.messages[LIMB] if len(m.scale_displacement)}
    assert rates == {500.0, 1000.0}
    limb = result.chunks(LIMB)
    assert limb.n_samples == base + fast.n_samples and limb.gaps == []
    for seg in limb.segments:
        assert np.isfinite(seg.signals['wrist_acceleration']).all()
    late = [b for b in result.messages[BEATS] if b.onset_sample_index > base + 3000 and b.valid]
    assert len(late) >= 12
    # times stay true across the change: stamp and onset_time of a beat at the new rate
    beat = late[5]
    t = 20.0 + (beat.onset_sample_index - base) / 1000.0
    assert bm.stamp_to_ns(beat.header.stamp) / 1e9 == pytest.approx(t, abs=0.002)
    assert beat.onset_time == pytest.approx(t, abs=0.002)


@pytest.mark.ros
def test_clock_jump_in_sim_time_does_not_change_processing():
    """Processing is driven by sample indices: a /clock jump changes clocks, not outputs."""
    from rosgraph_msgs.msg import Clock

    from bcg_nodes.topics import LIMB

    waves = _waves(12.0)
    msgs = [_chunk(waves, i, i + 50) for i in range(0, waves.n_samples, 50)]
    msgs.append(_end(waves.n_samples))
    params = {name: {'use_sim_time': True} for name in ('aorta', 'body', 'wave_analysis')}
    with Graph(nodes=('aorta', 'body', 'wave_analysis'), params=params) as g:
        clock_pub = g.collector.create_publisher(Clock, '/clock', 10)
        g.wait_for_connections()
        half = len(msgs) // 2
        _publish_all(g, msgs[:half])
        jump = Clock()
        jump.clock.sec = 10_000  # a jump of hours
        clock_pub.publish(jump)
        g.spin_until(lambda: g.nodes['body'].get_clock().now().nanoseconds > 9e12, 5.0)
        _publish_all(g, msgs[half:])
        result = g.run(timeout=60)
        assert g.nodes['body'].get_clock().now().nanoseconds >= 10_000 * 10**9
    seg = result.chunks(LIMB).segments[0]
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    np.testing.assert_allclose(
        seg.signals['scale_displacement'],
        sim.scale_displacement,
        rtol=0,
        atol=1e-12 * np.max(np.abs(sim.scale_displacement)),
    )


@pytest.mark.ros
def test_publisher_restart_starts_a_new_stream():
    """A player restarted from the start (indices back to 0, stamps later than anything seen)
    is a new stream: nodes restart their state (counted), nothing of it is dropped."""
    from bcg_nodes.topics import BEATS, LIMB

    waves = _waves(12.0)
    first = [_chunk(waves, i, i + 50) for i in range(0, 4000, 50)]
    later = 30 * 10**9
    again = [
        _chunk(waves, i, i + 50, stamp_ns=later + round(i / FS * 1e9))
        for i in range(0, waves.n_samples, 50)
    ]
    with Graph(nodes=('aorta', 'body', 'wave_analysis')) as g:
        _publish_all(g, first + again + [_end(waves.n_samples)])
        result = g.run(timeout=60)
        for name in ('aorta', 'body', 'wave_analysis'):
            assert (
                sum(v for k, v in g.nodes[name].counters.items() if k.endswith('restarts')) >= 1
            ), name
    limb = [m for m in result.messages[LIMB] if len(m.scale_displacement)]
    restarted = [m for m in limb if bm.stamp_to_ns(m.header.stamp) >= later]
    assert sum(len(m.scale_displacement) for m in restarted) == waves.n_samples
    beats = [b for b in result.messages[BEATS] if bm.stamp_to_ns(b.header.stamp) >= later]
    assert sum(b.valid for b in beats) >= 10
