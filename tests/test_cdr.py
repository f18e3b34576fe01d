"""The CDR fast paths of bcg_msgs_py (chunks and beats to bytes, chunks from bytes, a chunk's
header without its arrays, /clock) give what rosbags' serializer and deserializer give."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT

import bcg_msgs_py as bm
from bcg_msgs_py.bag import read_raw
from bcg_nodes.bags import write_simulation
from bcg_nodes.bench.common import FS, generate_bp
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.topics import CHUNK_TOPICS, FORCE_ASCENDING, FORCE_DESCENDING, PRESSURE

pytestmark = pytest.mark.unit

FRAMES = ('', 'a', 'abcd', 'subject-12')
SIZES = (0, 1, 7, 50)


def _header_of(msg) -> tuple[int, int, int]:
    """``(stamp_ns, first_sample_index, n_samples)`` of a deserialized chunk message."""
    n = len(next(iter(bm.chunk_arrays(msg).values())))
    return bm.stamp_to_ns(msg.header.stamp), int(msg.first_sample_index), n


def test_chunk_cdr_fast_path_equals_rosbags():
    rng = np.random.default_rng(3)
    store = bm.typestore()
    for msgtype in bm.CHUNK_TYPES:
        names = bm.chunk_signal_names(msgtype)
        for frame in FRAMES:
            for n in SIZES:
                arrays = {k: rng.standard_normal(n) for k in names}
                kw = dict(
                    stamp_ns=1_234_567_890_123 + n,
                    sample_rate=500.0,
                    first_sample_index=77 + n,
                    frame_id=frame,
                )
                ref = bytes(store.serialize_cdr(bm.make_chunk(msgtype, **kw, **arrays), msgtype))
                assert bm.chunk_to_cdr(msgtype, **kw, **arrays) == ref
                chunk = bm.chunk_from_cdr(msgtype, ref)
                assert (
                    chunk.stamp_ns,
                    chunk.first_sample_index,
                    chunk.sample_rate,
                    chunk.header.frame_id,
                ) == (kw['stamp_ns'], kw['first_sample_index'], 500.0, frame)
                assert len(chunk) == n and bm.stamp_to_ns(chunk.header.stamp) == kw['stamp_ns']
                for k in names:
                    np.testing.assert_array_equal(bm.chunk_arrays(chunk)[k], arrays[k])


def test_chunk_header_equals_rosbags_in_both_byte_orders():
    rng = np.random.default_rng(4)
    store = bm.typestore()
    for msgtype in bm.CHUNK_TYPES:
        for frame in FRAMES:
            for n in SIZES:
                arrays = {k: rng.standard_normal(n) for k in bm.chunk_signal_names(msgtype)}
                msg = bm.make_chunk(
                    msgtype,
                    stamp_ns=3_000_000_001 + 1_000_003 * n,
                    sample_rate=250.0,
                    first_sample_index=2**40 + n,
                    frame_id=frame,
                    **arrays,
                )
                for little_endian in (True, False):
                    data = bytes(store.serialize_cdr(msg, msgtype, little_endian=little_endian))
                    decoded = store.deserialize_cdr(data, msgtype)
                    assert bm.chunk_header(data) == _header_of(decoded)
                    assert bm.chunk_header(data) == (_header_of(msg)[0], 2**40 + n, n)


@pytest.fixture(scope='module')
def simulation_bag(tmp_path_factory) -> Path:
    """Every chunk stream of a model run (pressure, force and its parts, limb BCG)."""
    w = generate_bp(6.0)
    path = tmp_path_factory.mktemp('cdr') / 'sim'
    with bm.BagWriter(path) as writer:
        write_simulation(
            writer,
            run_model(w.p0, w.p1, w.p2, FS),
            chunk_size=70,
            start_ns=1_500_000_000,
            frame_id='subject-3',
        )
    return path


@pytest.mark.parametrize('topic', (*CHUNK_TOPICS, FORCE_ASCENDING, FORCE_DESCENDING))
def test_chunk_header_of_recorded_chunks(simulation_bag, topic):
    """Real messages of every chunk type, as a bag holds them: the header read from the
    bytes is the one rosbags decodes."""
    raw = [data for _, data in read_raw(simulation_bag, topic)]
    decoded = [m.msg for m in bm.read_messages(simulation_bag, [topic])]
    assert len(raw) == len(decoded) > 10
    assert [bm.chunk_header(d) for d in raw] == [_header_of(m) for m in decoded]


def test_chunk_header_of_the_sample_bag():
    bag = ROOT / 'bags' / 'representative'
    raw = [data for _, data in read_raw(bag, PRESSURE)]
    decoded = [m.msg for m in bm.read_messages(bag, [PRESSURE])]
    assert raw and [bm.chunk_header(d) for d in raw] == [_header_of(m) for m in decoded]


def test_pressure_force_and_limb_chunks_share_their_layout():
    """Header, sample_rate and first_sample_index, then the arrays: a pressure chunk starts
    with the force chunk of its first array, and a limb chunk is a force chunk with the
    array twice more."""
    rng = np.random.default_rng(5)
    for n in (0, 1, 50):
        p = {k: rng.standard_normal(n) for k in bm.chunk_signal_names(bm.PRESSURE_CHUNK)}
        data = bm.chunk_to_cdr(
            bm.PRESSURE_CHUNK, stamp_ns=5, sample_rate=1e3, first_sample_index=9, **p
        )
        force = bm.chunk_to_cdr(
            bm.FORCE_CHUNK, stamp_ns=5, sample_rate=1e3, first_sample_index=9, force=p['p0_inlet']
        )
        assert data[: len(force)] == force
        start = len(force) - (8 * n + 8 if n else 4)
        limb = force + force[start:] * 2
        assert limb == bm.chunk_to_cdr(
            bm.LIMB_BCG_CHUNK,
            stamp_ns=5,
            sample_rate=1e3,
            first_sample_index=9,
            scale_displacement=p['p0_inlet'],
            wrist_displacement=p['p0_inlet'],
            wrist_acceleration=p['p0_inlet'],
        )
        assert bm.chunk_header(data) == bm.chunk_header(force) == bm.chunk_header(limb)
        assert bm.chunk_header(data) == (5, 9, n)


def test_beat_record_cdr_equals_the_serialized_message():
    from bcg_nodes.core.analysis import analyse

    w = generate_bp(12.0)
    sim = run_model(w.p0, w.p1, w.p2, FS)
    records, _ = sim.features()
    flat = np.zeros_like(w.p0)  # no BCG: every wave missing, with its reason
    missing, _ = analyse(FS, w.p0, flat, flat, flat)
    assert records and missing
    for rec in records + missing:
        for stamp, frame in ((0, ''), (98_765_432_101, 'subject-3')):
            msg = bm.to_message(bm.BEAT_FEATURES, rec, stamp_ns=stamp, frame_id=frame)
            assert bm.record_to_cdr(bm.BEAT_FEATURES, rec, stamp_ns=stamp, frame_id=frame) == bytes(
                bm.typestore().serialize_cdr(msg, bm.BEAT_FEATURES)
            )


@pytest.mark.parametrize('stamp_ns', (0, 1, 1_700_000_123_456_789))
def test_clock_cdr_equals_rosbags(stamp_ns):
    store = bm.typestore()
    clock = store.types['rosgraph_msgs/msg/Clock']
    sec, nanosec = divmod(stamp_ns, 10**9)
    msg = clock(clock=store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec))
    assert bm.clock_to_cdr(stamp_ns) == bytes(store.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock'))
