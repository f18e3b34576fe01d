"""bcg_msgs definitions and their Python face: rclpy bytes == rosbags bytes, exact round trips."""

from __future__ import annotations

import re

import numpy as np
import pytest
from msgsamples import cdr, cdr_padding
from rclpy.serialization import deserialize_message, serialize_message

import bcg_msgs_py as bm


@pytest.mark.unit
def test_every_type_has_a_sample(samples):
    assert sorted(samples) == sorted(bm.MSG_TYPES)


@pytest.mark.ros
@pytest.mark.parametrize('msgtype', bm.MSG_TYPES)
def test_rclpy_bytes_equal_rosbags_bytes(samples, msgtype):
    """Equal bytes, except CDR alignment padding, which Fast CDR leaves uninitialised.

    rosbags writes zeros into padding; rclpy's serializer leaves whatever the buffer held
    (measured: different garbage from call to call). Every byte that is not padding is equal,
    and each side decodes the other's bytes to the same message.
    """
    msg = samples[msgtype]
    ours, theirs = cdr(msg), serialize_message(bm.to_rclpy(msg))
    assert len(theirs) == len(ours)
    differing = {i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b}
    padding = cdr_padding(msg)
    assert differing <= padding, f'non-padding bytes differ at {sorted(differing - padding)}'
    assert all(ours[i] == 0 for i in padding)
    assert cdr(bm.typestore().deserialize_cdr(theirs, msgtype)) == ours


@pytest.mark.ros
@pytest.mark.parametrize('msgtype', bm.MSG_TYPES)
def test_round_trips_are_exact(samples, msgtype):
    msg = samples[msgtype]
    # rosbags -> rclpy -> rosbags
    assert cdr(bm.from_rclpy(bm.to_rclpy(msg))) == cdr(msg)
    # rosbags bytes -> rclpy -> rosbags
    cls = type(bm.to_rclpy(msg))
    assert cdr(bm.from_rclpy(deserialize_message(cdr(msg), cls))) == cdr(msg)
    # bytes -> rosbags -> bytes
    assert cdr(bm.typestore().deserialize_cdr(cdr(msg), msgtype)) == cdr(msg)


@pytest.mark.ros
@pytest.mark.parametrize('msgtype', bm.CHUNK_TYPES)
def test_chunk_arrays_exact_for_both_flavours(samples, msgtype):
    msg = samples[msgtype]
    want = {name: getattr(msg, name) for name in bm.chunk_signal_names(msgtype)}
    for flavour in (msg, bm.to_rclpy(msg)):
        got = bm.chunk_arrays(flavour)
        assert list(got) == list(want)
        for name in want:
            assert got[name].dtype == np.float64
            np.testing.assert_array_equal(got[name], want[name])


@pytest.mark.ros
def test_special_values_survive():
    values = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308])
    msg = bm.make_chunk(
        bm.FORCE_CHUNK, stamp_ns=0, sample_rate=125.0, first_sample_index=0, force=values
    )
    back = bm.from_rclpy(bm.to_rclpy(msg))
    assert back.force.tobytes() == values.tobytes()


@pytest.mark.ros
def test_missing_wave_keeps_nan_and_reason(samples):
    wave = samples[bm.SIGNAL_WAVES].waves[2]
    assert wave.label == 'L' and not wave.found and wave.missing_reason
    back = bm.from_rclpy(bm.to_rclpy(wave))
    assert np.isnan(back.time_after_onset) and back.missing_reason == wave.missing_reason


@pytest.mark.ros
def test_constants():
    from bcg_msgs.msg import Wave

    assert (Wave.PEAK, Wave.VALLEY) == (1, -1)
    cls = bm.typestore().types[bm.WAVE]
    assert (cls.PEAK, cls.VALLEY) == (1, -1)


@pytest.mark.unit
def test_chunk_names():
    assert bm.chunk_signal_names(bm.PRESSURE_CHUNK) == ('p0_inlet', 'p1_arch', 'p2_outlet')
    assert bm.chunk_signal_names(bm.FORCE_CHUNK) == ('force',)
    assert bm.chunk_signal_names(bm.LIMB_BCG_CHUNK) == (
        'scale_displacement',
        'wrist_displacement',
        'wrist_acceleration',
    )
    with pytest.raises(KeyError, match='not a chunk type'):
        bm.chunk_signal_names(bm.WAVE)


@pytest.mark.ros
def test_stamp_and_header():
    header = bm.make_header(3_000_000_001, 'x')
    assert (header.stamp.sec, header.stamp.nanosec, header.frame_id) == (3, 1, 'x')
    assert bm.stamp_to_ns(header.stamp) == 3_000_000_001
    assert bm.stamp_to_ns(bm.to_rclpy(header).stamp) == 3_000_000_001
    with pytest.raises(ValueError, match='non-negative integer'):
        bm.make_header(-1)
    with pytest.raises(ValueError, match='non-negative integer'):
        bm.make_header(1.5)


@pytest.mark.unit
@pytest.mark.parametrize(
    'kwargs, match',
    [
        (dict(force=np.zeros(3), extra=np.zeros(3)), 'unknown: extra'),
        (dict(), 'missing: force'),
        (dict(force=np.zeros((2, 2))), r'1-D array.*\(2, 2\)'),
        (dict(force=np.zeros(3), sample_rate=0.0), 'sample_rate must be'),
        (dict(force=np.zeros(3), sample_rate=float('nan')), 'sample_rate must be'),
        (dict(force=np.zeros(3), first_sample_index=-4), 'first_sample_index must be'),
    ],
)
def test_make_chunk_rejects_bad_input(kwargs, match):
    args = dict(stamp_ns=0, sample_rate=100.0, first_sample_index=0) | kwargs
    with pytest.raises(ValueError, match=match):
        bm.make_chunk(bm.FORCE_CHUNK, **args)


@pytest.mark.unit
def test_make_chunk_rejects_unequal_lengths():
    with pytest.raises(ValueError, match='equal lengths'):
        bm.make_chunk(
            bm.PRESSURE_CHUNK,
            stamp_ns=0,
            sample_rate=100.0,
            first_sample_index=0,
            p0_inlet=np.zeros(3),
            p1_arch=np.zeros(3),
            p2_outlet=np.zeros(4),
        )


@pytest.mark.ros
def test_msg_files_are_the_source_of_truth():
    """The typestore is built from the .msg files, and rclpy's types agree with them."""
    from bcg_msgs.msg import BeatFeatures, PressureChunk

    assert bm.msg_dir().name == 'msg'
    assert set(PressureChunk.get_fields_and_field_types()) == {
        name for name, _ in bm.typestore().fielddefs[bm.PRESSURE_CHUNK][1]
    }
    assert set(BeatFeatures.get_fields_and_field_types()) == {
        name for name, _ in bm.typestore().fielddefs[bm.BEAT_FEATURES][1]
    }


@pytest.mark.unit
@pytest.mark.parametrize('msgtype', bm.MSG_TYPES)
def test_every_field_is_commented(msgtype):
    """Each field line in the .msg carries a comment (units for physical quantities)."""
    for line in bm.msg_text(msgtype).splitlines():
        code = line.split('#', 1)[0].strip()
        if code and '=' not in code:  # a field, not a constant
            assert '#' in line and line.split('#', 1)[1].strip(), f'{msgtype}: {line!r}'
    text = bm.msg_text(msgtype)
    for unit_field in (
        'p0_inlet',
        'force ',
        'scale_displacement',
        'wrist_acceleration',
        'time_after_onset',
        'sample_rate',
    ):
        for line in text.splitlines():
            words = line.split('#')[0].split()
            if words[1:2] == [unit_field.strip()] and words[0].startswith('float64'):
                assert re.search(r'\((Pa|N|m|m/s\^2|s|Hz)\)', line), line


@pytest.mark.ros
@pytest.mark.parametrize('msgtype', [bm.BEAT_FEATURES, bm.BP_ESTIMATE])
def test_core_record_round_trips_through_cdr(samples, msgtype):
    """message -> core record (BeatRecord / BpEstimate) -> record_to_cdr: the message's bytes;
    record -> CDR -> record: the same record, from either flavour or the bytes (NaN kept)."""
    from bcg_nodes.core.analysis import BeatRecord
    from bcg_nodes.core.bp_estimator import BpEstimate, Estimate
    from bcg_nodes.core.waves import PairResult, SignalResult, WaveResult

    msg = samples[msgtype]
    convert = bm.beat_record if msgtype == bm.BEAT_FEATURES else bm.bp_estimate
    record = convert(msg)
    assert type(record) is (BeatRecord if msgtype == bm.BEAT_FEATURES else BpEstimate)
    stamp = dict(stamp_ns=bm.stamp_to_ns(msg.header.stamp), frame_id=msg.header.frame_id)
    data = bm.record_to_cdr(msgtype, record, **stamp)
    assert data == cdr(msg)
    assert data == cdr(bm.to_message(msgtype, record, **stamp))
    for flavour in (data, bm.to_rclpy(msg), deserialize_message(data, type(bm.to_rclpy(msg)))):
        assert repr(convert(flavour)) == repr(record)  # repr: exact floats, NaN, int types
    if msgtype == bm.BEAT_FEATURES:
        assert type(record.wrist) is SignalResult and type(record.wrist.waves) is tuple
        assert all(type(w) is WaveResult for w in record.wrist.waves)
        assert all(type(p) is PairResult for p in record.scale.pairs)
        assert type(record.scale.waves[0].polarity) is int and record.scale.waves[0].polarity == -1
        missing = record.wrist.wave('L')
        assert not missing.found and np.isnan(missing.amplitude) and missing.missing_reason
    else:
        assert all(type(getattr(record, n)) is Estimate for n in ('pwv', 'pp', 'dbp', 'sbp'))
        assert not record.dbp.valid and np.isnan(record.dbp.value) and record.dbp.reason
        assert record.pp.calibrated and not record.pwv.calibrated


@pytest.mark.unit
def test_record_from_bad_bytes_is_one_line():
    with pytest.raises(ValueError, match='do not decode as bcg_msgs/msg/BeatFeatures'):
        bm.beat_record(b'\x00\x01\x00\x00\x01')
    with pytest.raises(ValueError, match='need their message type'):
        bm.to_record(dict, b'')
