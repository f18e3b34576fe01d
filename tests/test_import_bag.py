"""``bcg import bag``: a measured BCG from a bag made elsewhere (bcg_msgs_py.foreign).

The foreign bags are written here with rosbags' own writer (MCAP and sqlite3 storage, the
ROS 2 Jazzy types): ``sensor_msgs/msg/Imu`` at ~200 Hz with header stamps (regular, or with
timing jitter), ``std_msgs/msg/Float64`` ECG at 250 Hz (log time only) and
``geometry_msgs/msg/Vector3Stamped``. The known signals are analytic, so the imported
streams are checked against their projection to interpolation error.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from bcg_msgs_py.foreign import HEADER_STAMP, LOG_TIME, read_fields
from bcg_msgs_py.measured import MEASURED_KEY, read_measured
from bcg_nodes.core.errors import InputError
from tests.helpers import bcg

TS = get_typestore(Stores.ROS2_JAZZY)
G = 9.80665
T0_NS = 1_700_000_000_000_000_000
"""The recording's first stamp (an epoch time, as a driver writes it)."""
AXIS = np.array([0.2, 0.95, 0.24]) / np.linalg.norm([0.2, 0.95, 0.24])


def _bcg(t: np.ndarray) -> np.ndarray:
    """The known head-to-foot acceleration, m/s^2 (1.2 Hz 'beats' plus a harmonic)."""
    return 0.05 * np.sin(2 * np.pi * 1.2 * t) + 0.02 * np.sin(2 * np.pi * 4.8 * t + 0.3)


def _acc(t: np.ndarray) -> np.ndarray:
    """Three sensor axes (m/s^2, shape (n, 3)): gravity along AXIS plus the BCG on it and an
    orthogonal disturbance."""
    other = np.cross(AXIS, [1.0, 0.0, 0.0])
    other /= np.linalg.norm(other)
    return np.outer(G + _bcg(t), AXIS) + np.outer(0.01 * np.sin(2 * np.pi * 0.7 * t), other)


def _ecg(t: np.ndarray) -> np.ndarray:
    """A smooth stand-in ECG, mV."""
    return 0.8 * np.sin(2 * np.pi * 1.2 * t) ** 9


def _bp(t: np.ndarray) -> np.ndarray:
    """A smooth aortic pressure, mmHg (80-120)."""
    return 100.0 + 20.0 * np.sin(2 * np.pi * 1.2 * t)


def _stamp(ns: int):
    return TS.types['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int):
    return TS.types['std_msgs/msg/Header'](stamp=_stamp(ns), frame_id='imu_link')


def _imu(ns: int, acc: np.ndarray, scale: float):
    Vector3, Quat = TS.types['geometry_msgs/msg/Vector3'], TS.types['geometry_msgs/msg/Quaternion']
    zero9 = np.zeros(9)
    return TS.types['sensor_msgs/msg/Imu'](
        header=_header(ns),
        orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=zero9,
        angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=zero9,
        linear_acceleration=Vector3(x=acc[0] / scale, y=acc[1] / scale, z=acc[2] / scale),
        linear_acceleration_covariance=zero9,
    )


def write_foreign(
    path: Path,
    *,
    seconds: float = 12.0,
    fs: float = 200.0,
    jitter: float = 0.0,
    storage: StoragePlugin = StoragePlugin.MCAP,
    scale: float = 1.0,
    seed: int = 0,
) -> np.ndarray:
    """A bag as a ROS 2 user records it: /imu (Imu, `fs` Hz, stamps with `jitter` x the
    interval, acceleration in m/s^2 / `scale`; a sqlite3 bag without message definitions,
    as Humble's rosbag2 wrote them), /ecg (Float64 mV, 250 Hz, log time),
    /vec (Vector3Stamped, 100 Hz), /bp (Float64 mmHg, 100 Hz), /status (Float64, no message).
    Returns the Imu times, s since the first stamp."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t_imu = np.arange(n) / fs + jitter / fs * rng.uniform(-1, 1, n)
    t_imu[0] = 0.0
    t_ecg = np.arange(int(seconds * 250)) / 250.0
    t_vec = np.arange(int(seconds * 100)) / 100.0
    acc = _acc(t_imu)
    Float64 = TS.types['std_msgs/msg/Float64']
    Vector3 = TS.types['geometry_msgs/msg/Vector3']
    V3S = TS.types['geometry_msgs/msg/Vector3Stamped']
    with Writer(path, version=9, storage_plugin=storage) as w:

        def add(topic: str, msgtype: str):
            return w.add_connection(topic, msgtype, typestore=TS)

        imu = add('/imu', 'sensor_msgs/msg/Imu')
        ecg = add('/ecg', 'std_msgs/msg/Float64')
        vec = add('/vec', 'geometry_msgs/msg/Vector3Stamped')
        bp = add('/bp', 'std_msgs/msg/Float64')
        add('/status', 'std_msgs/msg/Float64')
        events = []
        for t, a in zip(t_imu, acc):
            ns = T0_NS + round(t * 1e9)
            events.append((ns + 3_000_000, imu, _imu(ns, a, scale)))  # logged 3 ms late
        for t in t_ecg:
            ns = T0_NS + round(t * 1e9)
            events.append((ns, ecg, Float64(data=float(_ecg(np.array([t]))[0]))))
        for t in t_vec:
            ns = T0_NS + round(t * 1e9)
            events.append((ns, bp, Float64(data=float(_bp(np.array([t]))[0]))))
            v = Vector3(x=float(_bcg(np.array([t]))[0]), y=0.0, z=0.0)
            events.append((ns, vec, V3S(header=_header(ns), vector=v)))
        for ns, conn, msg in sorted(events, key=lambda e: e[0]):
            w.write(conn, ns, TS.serialize_cdr(msg, conn.msgtype))
    if storage == StoragePlugin.SQLITE3:  # as rosbag2 before Jazzy wrote it: no definitions
        with sqlite3.connect(next(path.glob('*.db3'))) as db:
            db.execute('DELETE FROM message_definitions')
    return t_imu


@pytest.fixture(scope='module')
def regular(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('foreign') / 'regular'
    write_foreign(path)
    return path


@pytest.fixture(scope='module')
def jittery(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('foreign') / 'jittery'
    write_foreign(path, jitter=0.3, storage=StoragePlugin.SQLITE3, scale=G, seed=1)
    return path


IMU_FIELDS = 'linear_acceleration.x,linear_acceleration.y,linear_acceleration.z'


# --- read_fields ------------------------------------------------------------------------------


@pytest.mark.unit
def test_read_fields_takes_header_stamps_and_values(regular):
    s = read_fields(regular, '/imu', IMU_FIELDS.split(','))
    assert s.msgtype == 'sensor_msgs/msg/Imu' and s.time_source == HEADER_STAMP
    assert s.values.shape == (2400, 3) and s.times_s.shape == (2400,)
    t = s.times_s - T0_NS / 1e9
    assert np.allclose(t, np.arange(2400) / 200.0, atol=1e-6)  # stamps, not the 3 ms late log
    assert np.allclose(s.values, _acc(np.arange(2400) / 200.0), atol=1e-12)


@pytest.mark.unit
def test_read_fields_without_header_uses_log_time(regular):
    s = read_fields(regular, '/ecg', ['data'])
    assert s.time_source == LOG_TIME and s.values.shape == (3000, 1)
    assert np.allclose(s.times_s - T0_NS / 1e9, np.arange(3000) / 250.0, atol=1e-6)
    v = read_fields(regular, '/vec', ['vector.x'])
    assert v.time_source == HEADER_STAMP and v.msgtype == 'geometry_msgs/msg/Vector3Stamped'


@pytest.mark.unit
def test_read_fields_of_a_sqlite_bag_without_definitions(jittery):
    from rosbags.highlevel import AnyReader

    with AnyReader([jittery], default_typestore=TS) as r:
        assert {c.msgdef.format.name for c in r.connections} == {'NONE'}  # Jazzy's store reads it
    s = read_fields(jittery, '/imu', IMU_FIELDS.split(','))
    assert s.time_source == HEADER_STAMP and s.values.shape == (2400, 3)
    assert np.allclose(s.values, _acc(s.times_s - T0_NS / 1e9) / G, atol=1e-9)
    assert np.ptp(np.diff(s.times_s)) > 0.5 / 200  # the jitter is in the stamps


@pytest.mark.unit
def test_read_fields_errors_say_what_the_bag_holds(regular, tmp_path):
    with pytest.raises(InputError) as e:
        read_fields(regular, '/acc', ['data'])
    assert 'no topic /acc' in str(e.value)
    assert '/imu (sensor_msgs/msg/Imu)' in str(e.value) and '/ecg (std_msgs/msg/Float64)' in str(
        e.value
    )
    with pytest.raises(InputError) as e:
        read_fields(regular, '/imu', ['linear_acceleration.w'])
    assert "no 'w' in linear_acceleration (geometry_msgs/msg/Vector3)" in str(e.value)
    assert 'its fields: x, y, z' in str(e.value)
    with pytest.raises(InputError) as e:
        read_fields(regular, '/imu', ['accel'])
    assert 'its fields: header, orientation, orientation_covariance' in str(e.value)
    with pytest.raises(InputError, match="'orientation_covariance' is an array"):
        read_fields(regular, '/imu', ['orientation_covariance'])
    with pytest.raises(InputError, match="'header.frame_id' is a string, not numeric"):
        read_fields(regular, '/imu', ['header.frame_id'])
    with pytest.raises(InputError, match="'linear_acceleration' is a message"):
        read_fields(regular, '/imu', ['linear_acceleration'])
    with pytest.raises(InputError, match='/status .*holds no message'):
        read_fields(regular, '/status', ['data'])
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all')
    from bcg_msgs_py.errors import BagError

    with pytest.raises(BagError, match='is not an MCAP file'):
        read_fields(junk, '/imu', ['data'])


# --- bcg import bag ---------------------------------------------------------------------------


def _import(src: Path, out: Path, *extra: object):
    return bcg('import', 'bag', src, '--topic', '/imu', '--field', IMU_FIELDS, *extra, '--out', out)


@pytest.mark.cli
def test_import_bag_wrist_projection_ecg_and_metadata(regular, tmp_path):
    out = tmp_path / 'measured'
    axis = ','.join(f'{a:.6f}' for a in AXIS)
    done = _import(
        regular,
        out,
        '--signal',
        'wrist_acceleration',
        '--unit',
        'm/s^2',
        '--axis',
        axis,
        '--ecg-topic',
        '/ecg',
        '--ecg-field',
        'data',
        '--ecg-unit',
        'mV',
    )
    assert done.returncode == 0, done.stderr
    assert 'samples at 200 Hz' in done.stdout and f'wrote {out}' in done.stdout
    rec = read_measured(out)
    t = np.arange(rec.n_samples) / rec.fs
    assert rec.fs == pytest.approx(200.0, rel=1e-6) and rec.n_samples == 2400
    assert rec.start_ns == T0_NS
    wrist = rec.signals['/measured/wrist_acceleration']
    assert np.max(np.abs(wrist - (G + _bcg(t)))) < 1e-6  # the projection on the given axis
    ecg = rec.signals['/measured/ecg']  # 250 Hz -> low-passed, onto the 200 Hz grid, in V
    inside = t <= (3000 - 1) / 250.0
    assert np.max(np.abs(ecg[inside] - 1e-3 * _ecg(t[inside]))) < 0.03 * 0.8e-3
    meta = json.loads(
        yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information'][
            'custom_data'
        ][MEASURED_KEY]
    )
    w = meta['/measured/wrist_acceleration']
    assert '/imu (sensor_msgs/msg/Imu; time from header.stamp)' in w['source']
    assert w['channels'] == IMU_FIELDS.split(',') and w['source_unit'] == 'm/s^2'
    assert (
        meta['/measured/ecg']['channels'] == ['data'] and '/ecg' in meta['/measured/ecg']['source']
    )


@pytest.mark.cli
def test_import_bag_refuses_jitter_unless_resampled_and_converts_g(jittery, tmp_path):
    out = tmp_path / 'measured'
    args = ('--signal', 'wrist_acceleration', '--unit', 'g', '--axis', 'estimate')
    done = _import(jittery, out, *args)
    assert done.returncode == 1, done.stdout
    line = done.stderr.strip()
    assert '\n' not in line and '/imu: message ' in line and 'irregular sampling' in line
    assert '--resample' in line and not out.exists()
    done = _import(jittery, out, *args, '--resample')
    assert done.returncode == 0, done.stderr
    rec = read_measured(out)
    assert rec.fs == pytest.approx(200.0, rel=1e-2)  # the median interval of jittered stamps
    t = np.arange(rec.n_samples) / rec.fs
    wrist = rec.signals['/measured/wrist_acceleration']
    # g -> m/s^2; the axis estimated (sign from gravity); jittered stamps interpolated
    assert np.median(wrist) == pytest.approx(G, rel=1e-3)
    assert np.max(np.abs(wrist - (G + _bcg(t)))) < 0.002
    w = rec.info['/measured/wrist_acceleration']
    assert w['source_unit'] == 'g' and w['axis_estimated']
    assert np.dot(w['axis'], AXIS) > 0.999


@pytest.mark.cli
def test_import_bag_one_field_of_a_stamped_vector(regular, tmp_path):
    out = tmp_path / 'vec'
    done = bcg(
        'import', 'bag', regular, '--topic', '/vec', '--field', 'vector.x',
        '--signal', 'wrist_acceleration', '--unit', 'mg', '--no-unit-check', '--out', out,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rec = read_measured(out)
    t = np.arange(rec.n_samples) / rec.fs
    assert rec.fs == pytest.approx(100.0)
    assert np.allclose(rec.signals['/measured/wrist_acceleration'], 1e-3 * G * _bcg(t), atol=1e-9)


@pytest.mark.cli
def test_import_bag_errors_are_one_line(regular, tmp_path):
    out = tmp_path / 'x'
    base = ('--signal', 'wrist_acceleration', '--unit', 'm/s^2')
    cases = [
        (
            ('--topic', '/acc', '--field', 'data'),
            'no topic /acc; its topics: /bp (std_msgs/msg/Float64), /ecg',
        ),
        (('--topic', '/imu', '--field', 'accel.x'), 'its fields: header, orientation'),
        (('--topic', '/imu', '--field', 'orientation_covariance'), 'is an array'),
        (('--topic', '/status', '--field', 'data'), 'holds no message'),
    ]
    for flags, expected in cases:
        done = bcg('import', 'bag', regular, *flags, *base, '--out', out)
        assert done.returncode == 1, (flags, done.stdout)
        assert expected in done.stderr and done.stderr.count('\n') == 1, done.stderr
    done = bcg('import', 'bag', regular, '--topic', '/imu', '--field', 'data', '--out', out)
    assert done.returncode == 2 and '--signal' in done.stderr


@pytest.mark.cli
def test_import_bag_bp_topic_onto_the_bcg_grid(regular, tmp_path):
    import bcg_msgs_py as bm
    from bcg_nodes.core.units import mmhg_to_pa

    out = tmp_path / 'with_bp'
    args = ('--topic', '/imu', '--field', 'linear_acceleration.y', '--signal', 'wrist_acceleration')
    flags = ('--unit', 'm/s^2', '--bp-topic', '/bp', '--bp-field', 'data')
    done = bcg('import', 'bag', regular, *args, *flags, '--bp-unit', 'Pa', '--out', out)
    assert done.returncode == 1 and 'looks like mmHg' in done.stderr, done.stderr
    done = bcg('import', 'bag', regular, *args, *flags, '--bp-unit', 'mmHg', '--out', out)
    assert done.returncode == 0, done.stderr
    assert '/bp/aortic (Pa): BP measured at aortic_root' in done.stdout
    p0 = np.concatenate([m.msg.p0_inlet for m in bm.read_messages(out, ['/bp/aortic'])])
    t = np.arange(p0.size) / 200.0
    inside = t <= (1200 - 1) / 100.0  # the 100 Hz BP's own time range
    assert p0.size == 2400 and np.max(np.abs(p0[inside] - mmhg_to_pa(_bp(t[inside])))) < 5.0
