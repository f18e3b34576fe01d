"""Bags we write open in independent readers; bad bags fail with a clear message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from msgsamples import cdr, plain, same
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

import bcg_msgs_py as bm

pytestmark = pytest.mark.unit

TOPICS = {
    bm.PRESSURE_CHUNK: '/bp/aortic',
    bm.FORCE_CHUNK: '/bcg/force',
    bm.LIMB_BCG_CHUNK: '/bcg/limb',
    bm.WAVE: '/test/wave',
    bm.WAVE_PAIR: '/test/pair',
    bm.SIGNAL_WAVES: '/test/signal_waves',
    bm.BEAT_FEATURES: '/bcg/beats',
    bm.BP_ESTIMATE: '/bcg/bp_estimate',
}
REPEATS = 30


@pytest.fixture
def bag(tmp_path, samples) -> Path:
    path = tmp_path / 'bag'
    with bm.BagWriter(path) as writer:
        for i in range(REPEATS):
            for msgtype, topic in TOPICS.items():
                writer.write(topic, samples[msgtype], log_time_ns=1_000_000_000 + i * 1_000_000)
    return path


def _mcap_file(bag: Path) -> Path:
    files = list(bag.glob('*.mcap'))
    assert len(files) == 1, files
    return files[0]


def test_layout_is_rosbag2_mcap(bag):
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == REPEATS * len(TOPICS)
    assert meta['compression_mode'] in ('', 'NONE', None)  # storage-internal, not rosbag2's
    with _mcap_file(bag).open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}


def test_mcap_ros2_decodes_with_embedded_schemas_only(bag, samples):
    counts: dict[str, int] = {}
    with _mcap_file(bag).open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            msgtype = (
                schema.name.replace('/', '/msg/') if '/msg/' not in schema.name else schema.name
            )
            assert channel.topic == TOPICS[msgtype]
            assert same(plain(decoded), bm.as_mapping(samples[msgtype])), msgtype
            counts[msgtype] = counts.get(msgtype, 0) + 1
    assert counts == {t: REPEATS for t in TOPICS}


def test_rosbags_anyreader_with_base_store_only(bag, samples):
    """A reader that knows nothing of bcg_msgs gets the types from the bag itself."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {v: k for k, v in TOPICS.items()}
        n = 0
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            assert bm.as_mapping(msg).keys() == bm.as_mapping(samples[conn.msgtype]).keys()
            assert raw == cdr(samples[conn.msgtype])
            n += 1
    assert n == REPEATS * len(TOPICS)


def test_read_back_exact_and_in_order(bag, samples):
    got = list(bm.read_messages(bag))
    assert len(got) == REPEATS * len(TOPICS)
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    for m in got:
        assert cdr(m.msg) == cdr(samples[m.msgtype])
    only = list(bm.read_messages(bag, topics=['/bcg/force']))
    assert len(only) == REPEATS and {m.topic for m in only} == {'/bcg/force'}
    by_type = list(bm.read_messages(bag, msgtypes=[bm.PRESSURE_CHUNK]))
    np.testing.assert_array_equal(by_type[0].msg.p1_arch, samples[bm.PRESSURE_CHUNK].p1_arch)


def test_bare_mcap_file_reads_too(bag):
    assert len(list(bm.read_messages(_mcap_file(bag)))) == REPEATS * len(TOPICS)


def test_info(bag):
    info = bm.bag_info(bag)
    assert info.message_count == REPEATS * len(TOPICS)
    assert {t.topic: t.count for t in info.topics} == {t: REPEATS for t in TOPICS.values()}
    assert info.start_ns == 1_000_000_000
    assert info.end_ns == 1_000_000_000 + (REPEATS - 1) * 1_000_000
    assert info.duration_s == pytest.approx((REPEATS - 1) * 1e-3)


def test_raw_bytes_written_as_is(tmp_path, samples):
    msg = samples[bm.FORCE_CHUNK]
    with bm.BagWriter(tmp_path / 'raw') as writer:
        with pytest.raises(bm.BagError, match='add_topic'):
            writer.write('/f', cdr(msg), 1)
        writer.add_topic('/f', bm.FORCE_CHUNK)
        writer.write('/f', cdr(msg), 1)
    [back] = bm.read_messages(tmp_path / 'raw')
    assert cdr(back.msg) == cdr(msg)


def test_missing_topics_are_named_with_what_the_bag_holds(bag):
    with pytest.raises(bm.BagError, match=r'has no topic /nope; it holds: .*/bcg/force'):
        list(bm.read_messages(bag, topics=['/nope', '/bcg/force']))


def test_bag_without_our_types(tmp_path):
    store = bm.typestore()
    header = bm.make_header(5)
    with bm.BagWriter(tmp_path / 'foreign') as writer:
        writer.write('/chatter', store.types['std_msgs/msg/String'](data='hi'), 5)
        writer.write('/h', header, 6)
    with pytest.raises(
        bm.BagError,
        match=r'no topic of type bcg_msgs/msg/PressureChunk; '
        r'it holds: /chatter \(std_msgs/msg/String\)',
    ):
        list(bm.read_messages(tmp_path / 'foreign', msgtypes=[bm.PRESSURE_CHUNK]))


def _mkdir(path: Path) -> Path:
    path.mkdir()
    return path


def _file(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    'make, match',
    [
        (lambda p: p / 'does-not-exist', 'no such bag'),
        (lambda p: _mkdir(p / 'd'), 'without metadata.yaml: not a rosbag2 bag'),
        (lambda p: _file(p / 'x.mcap', b'hello, not a bag'), 'not an MCAP file'),
        (lambda p: _file(p / 'empty.mcap', b''), 'not an MCAP file'),
    ],
)
def test_not_a_bag(tmp_path, make, match):
    path = make(tmp_path)
    with pytest.raises(bm.BagError, match=match):
        bm.bag_info(path)
    with pytest.raises(bm.BagError, match=match):
        list(bm.read_messages(path))


def test_truncated_bag_is_refused_with_a_hint(bag):
    f = _mcap_file(bag)
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(bm.BagError, match='cannot be read as a bag'):
        bm.bag_info(bag)


def test_writer_refuses_to_clobber(bag, tmp_path, samples):
    with pytest.raises(bm.BagError, match='already exists'):
        bm.BagWriter(bag)
    not_a_bag = tmp_path / 'precious'
    not_a_bag.mkdir()
    (not_a_bag / 'thesis.tex').write_text('x')
    with pytest.raises(bm.BagError, match='not a bag; refusing'):
        bm.BagWriter(not_a_bag, overwrite=True)
    with bm.BagWriter(bag, overwrite=True) as writer:
        writer.write('/only', samples[bm.WAVE], 1)
    assert bm.bag_info(bag).message_count == 1


def test_type_mismatch_on_a_topic(tmp_path, samples):
    with bm.BagWriter(tmp_path / 'b') as writer:
        writer.write('/x', samples[bm.WAVE], 1)
        with pytest.raises(bm.BagError, match='holds bcg_msgs/msg/Wave'):
            writer.write('/x', samples[bm.WAVE_PAIR], 2)


@pytest.mark.unit
def test_a_topic_held_only_under_namespaces_is_named_short() -> None:
    """A cohort bag's error stays one short line: the namespaced copies are one entry."""
    cohort = Path(__file__).resolve().parents[1] / 'bags' / 'cohort'
    with pytest.raises(bm.BagError) as err:
        list(bm.read_messages(cohort, topics=['/bp/aortic']))
    text = str(err.value)
    assert 'it is under 20 namespaces, /subject_01 … /subject_20: choose one' in text
    assert 'it holds: /bp/aortic (bcg_msgs/msg/PressureChunk) under 20 namespaces' in text
    assert len(text) < 300, text
    from bcg_msgs_py.bag import held_listing

    assert held_listing([('/a/x/y', 'T'), ('/b/x/y', 'T')]) == '/a/x/y (T), /b/x/y (T)'
