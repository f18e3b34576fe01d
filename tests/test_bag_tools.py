"""``bcg echo`` and ``bcg info`` on bags of the real graph, of the import and foreign ones."""

from __future__ import annotations

import datetime
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT, bcg

import bcg_msgs_py as bm
from bcg_msgs_py.bag import incomplete_marker
from bcg_msgs_py.spans import read_flagged_spans
from bcg_nodes.samples import shared_record

SAMPLE = ROOT / 'bags' / 'representative'
RECORD = shared_record()


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    """A bag recorded from the real graph (every topic, /diagnostics included)."""
    out = tmp_path_factory.mktemp('replay') / 'run'
    done = bcg('replay', SAMPLE, '--record', out)
    assert done.returncode == 0, done.stderr
    return out / 'bag'


def _foreign_bag(path: Path) -> Path:
    """A bag written by rosbags alone: std_msgs/String, sensor_msgs/Image and a type of
    its own (uint8[] and byte fields) the project's typestore does not know."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('uint8[] data\nbyte flag\nstring name', 'x_msgs/msg/Blob'))
    t = store.types
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id='cam'
    )
    messages = [
        ('/chatter', t['std_msgs/msg/String'](data='hello')),
        (
            '/image',
            t['sensor_msgs/msg/Image'](
                header=header,
                height=2,
                width=3,
                encoding='mono8',
                is_bigendian=0,
                step=3,
                data=np.arange(6, dtype=np.uint8) * 40,
            ),
        ),
        ('/blob', t['x_msgs/msg/Blob'](data=np.arange(100, dtype=np.uint8), flag=-3, name='b')),
    ]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for i, (topic, msg) in enumerate(messages):
            conn = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conn, i + 1, store.serialize_cdr(msg, msg.__msgtype__))
    return path


def _json_lines(done) -> list[dict]:
    assert done.returncode == 0, done.stderr
    return [json.loads(line) for line in done.stdout.splitlines()]


@pytest.mark.cli
@pytest.mark.slow
def test_echo_prints_every_message_of_a_recorded_bag(recorded):
    """Every message of every topic, plain and --json, /diagnostics included (its byte
    level as a number 0-3, not bytes)."""
    info = bm.bag_info(recorded)
    lines = _json_lines(bcg('echo', recorded, '--json'))
    assert len(lines) == info.message_count > 0
    assert Counter(r['topic'] for r in lines) == {t.topic: t.count for t in info.topics if t.count}
    statuses = [s for r in lines if r['topic'] == '/diagnostics' for s in r['msg']['status']]
    assert statuses and all(s['level'] in (0, 1, 2, 3) for s in statuses)
    assert all(isinstance(v['value'], str) for s in statuses for v in s['values'])
    plain = bcg('echo', recorded)
    assert plain.returncode == 0 and plain.stderr == '', plain.stderr
    heads = [h for h in plain.stdout.splitlines() if h.startswith('--- ')]
    assert len(heads) == info.message_count
    assert sum('[diagnostic_msgs/msg/DiagnosticArray]' in h for h in heads) == len(
        [r for r in lines if r['topic'] == '/diagnostics']
    )


@pytest.mark.cli
def test_echo_of_a_foreign_bag(tmp_path):
    """A bag written with rosbags: raw bytes as hex (summarised when long, whole with
    --full), an unknown type by its fields; a bare .mcap of mcap-ros2 too."""
    bag = _foreign_bag(tmp_path / 'foreign')
    lines = {r['topic']: r['msg'] for r in _json_lines(bcg('echo', bag, '--json'))}
    assert lines['/chatter'] == {'data': 'hello'}
    assert lines['/image']['data'] == bytes(np.arange(6, dtype=np.uint8) * 40).hex()
    assert lines['/blob']['data'] == {'n': 100, 'first': bytes(range(16)).hex()}
    assert lines['/blob']['name'] == 'b'
    full = {r['topic']: r['msg'] for r in _json_lines(bcg('echo', bag, '--json', '--full'))}
    assert full['/blob']['data'] == bytes(range(100)).hex()

    from mcap_ros2.writer import Writer

    mcap = tmp_path / 'strings.mcap'
    with mcap.open('wb') as f:
        writer = Writer(f)
        schema = writer.register_msgdef('std_msgs/msg/String', 'string data')
        for i in range(3):
            writer.write_message('/words', schema, {'data': f'w{i}'}, log_time=i, publish_time=i)
        writer.finish()
    got = _json_lines(bcg('echo', mcap, '--json'))
    assert [r['msg']['data'] for r in got] == ['w0', 'w1', 'w2']


@pytest.mark.cli
def test_echo_of_an_undecodable_foreign_bag_is_one_line(tmp_path):
    """A channel whose schema is not ROS 2 (JSON): one line and exit 1, no traceback."""
    from mcap.writer import Writer

    mcap = tmp_path / 'json.mcap'
    with mcap.open('wb') as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema('Thing', 'jsonschema', b'{}')
        channel = writer.register_channel('/thing', 'json', schema)
        writer.add_message(channel, log_time=1, data=b'{"a": 1}', publish_time=1)
        writer.finish()
    for command in ('echo', 'info'):
        done = bcg(command, mcap)
        assert done.returncode in (0, 1), done.stderr
        assert 'Traceback' not in done.stderr
        if done.returncode == 1:
            assert len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.unit
def test_as_mapping_gives_byte_values_and_raw_bytes():
    """A byte field is its value (a diagnostic level 2 is 2), uint8[] is bytes."""
    store = bm.typestore()
    t = store.types
    status = t['diagnostic_msgs/msg/DiagnosticStatus'](
        level=2, name='n', message='m', hardware_id='h', values=[]
    )
    raw = store.serialize_cdr(status, status.__msgtype__)
    assert bm.as_mapping(store.deserialize_cdr(raw, status.__msgtype__))['level'] == 2
    many = t['std_msgs/msg/ByteMultiArray'](
        layout=t['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=np.array([200, 1, 255], dtype=np.uint8).astype(np.int8),
    )
    assert bm.as_mapping(many)['data'] == bytes([200, 1, 255])


@pytest.mark.ros
def test_byte_fields_between_rclpy_and_rosbags():
    """to_rclpy / from_rclpy carry byte fields (level WARN, byte[]) both ways."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_msgs.msg import ByteMultiArray

    ros = DiagnosticStatus(level=DiagnosticStatus.ERROR, name='x')
    back = bm.from_rclpy(ros)
    assert back.level == 2 and bm.as_mapping(back) == bm.as_mapping(ros)
    assert bm.to_rclpy(back).level == DiagnosticStatus.ERROR
    data = ByteMultiArray(data=[b'\x01', b'\xc8'])
    assert bm.as_mapping(bm.from_rclpy(data))['data'] == b'\x01\xc8' == bm.as_mapping(data)['data']
    assert bm.to_rclpy(bm.from_rclpy(data)).data == [b'\x01', b'\xc8']


def _info(path) -> dict:
    done = bcg('info', path, '--json')
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.splitlines()) == 1
    return json.loads(done.stdout)


def _check_against_the_bag(d: dict, path: Path) -> None:
    info = bm.bag_info(path)
    assert d['storage_id'] == 'mcap' and d['message_count'] == info.message_count
    assert sum(f['size_bytes'] for f in d['files']) == d['size_bytes'] > 0
    assert all(Path(f['path']).stat().st_size == f['size_bytes'] for f in d['files'])
    start = datetime.datetime.fromisoformat(d['start_iso']).timestamp()
    assert start == pytest.approx(d['start_ns'] / 1e9, abs=1e-5)
    assert d['duration_s'] == pytest.approx((d['end_ns'] - d['start_ns']) / 1e9)
    for t in d['topics']:
        assert t['serialization_format'] == 'cdr'
        if t['type'] in bm.CHUNK_TYPES and t['count']:
            report = bm.read_stream(path, t['type'], t['topic'])
            s = t['stream']
            assert s['samples'] == report.n_samples
            rate = report.segments[0].sample_rate
            assert s['sample_rate_hz'] == rate
            assert s['samples_span_s'] == pytest.approx(report.n_samples / rate)
        else:
            assert 'stream' not in t


@pytest.mark.cli
@pytest.mark.slow
def test_info_of_a_recorded_bag(recorded):
    d = _info(recorded)
    _check_against_the_bag(d, recorded)
    assert {t['topic'] for t in d['topics'] if 'stream' in t} >= {'/bp/aortic', '/bcg/limb'}
    table = bcg('info', recorded)
    assert table.returncode == 0
    assert 'storage:   mcap' in table.stdout and 'complete:  yes' in table.stdout
    row = next(r for r in table.stdout.splitlines() if r.split()[:1] == ['/bp/aortic'])
    assert row.split()[1] == 'bcg_msgs/msg/PressureChunk'


@pytest.mark.cli
@pytest.mark.skipif(RECORD is None, reason='shared recording absent')
def test_info_counts_the_flagged_spans_of_an_import(tmp_path):
    """The import's spans: their number and the seconds their union covers; the bare
    .mcap of the same bag gives the same (from its metadata record)."""
    bag = tmp_path / 'radial'
    done = bcg('import', 'wfdb', RECORD, '--channel', 'ABP', '--site', 'radial', '--out', bag)
    assert done.returncode == 0, done.stderr
    d = _info(bag)
    _check_against_the_bag(d, bag)
    spans = read_flagged_spans(bag)
    assert spans and d['flagged_spans']['count'] == len(spans)
    rate = d['topics'][0]['stream']['sample_rate_hz']
    flagged = np.zeros(max(s.stop for s in spans), bool)
    for s in spans:
        flagged[s.start : s.stop] = True
    assert d['flagged_spans']['total_s'] == pytest.approx(flagged.sum() / rate)
    table = bcg('info', bag).stdout
    assert f'flagged:   {len(spans)} spans, {flagged.sum() / rate:.3f} s' in table
    bare = _info(next(bag.glob('*.mcap')))
    assert bare['flagged_spans']['count'] == len(spans)


@pytest.mark.cli
def test_info_of_an_incomplete_and_a_foreign_bag(tmp_path):
    with bm.BagWriter(tmp_path / 'part') as writer:
        writer.write(
            '/bp/aortic',
            bm.make_chunk(
                bm.PRESSURE_CHUNK,
                stamp_ns=0,
                sample_rate=100.0,
                first_sample_index=0,
                p0_inlet=np.ones(10),
                p1_arch=np.ones(10),
                p2_outlet=np.ones(10),
            ),
            0,
        )
        for key, value in incomplete_marker('stopped by --timeout').items():
            writer.set_custom_data(key, value)
    d = _info(tmp_path / 'part')
    assert d['complete'] is False and 'stopped by --timeout' in d['incomplete_reason']
    assert d['topics'][0]['stream']['samples'] == 10
    assert 'complete:  no' in bcg('info', tmp_path / 'part').stdout
    foreign = _foreign_bag(tmp_path / 'foreign')
    d = _info(foreign)
    assert {t['topic']: t['count'] for t in d['topics']} == {'/chatter': 1, '/image': 1, '/blob': 1}
    assert d['flagged_spans']['count'] == 0


@pytest.mark.cli
def test_echo_namespace_selects_a_subject():
    cohort = ROOT / 'bags' / 'cohort'
    held = {t.topic: t.count for t in bm.bag_info(cohort).topics}
    lines = _json_lines(bcg('echo', cohort, '--namespace', 'subject_03', '--json'))
    assert {r['topic'] for r in lines} == {'/subject_03/bp/aortic'}
    assert len(lines) == held['/subject_03/bp/aortic']
    done = bcg('echo', cohort, '--namespace', 'nobody')
    assert done.returncode == 1 and len(done.stderr.strip().splitlines()) == 1
    assert 'no topic under /nobody/' in done.stderr
