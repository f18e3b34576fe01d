"""Measured BCG import (issue 16): units, gain, axes, ECG / BP on one grid, the bag's form.

The core (`bcg_nodes.core.measured_import`) and the bag layer (`bcg_msgs_py.measured`) are
checked in the test's process; ``bcg import csv|wfdb --signal`` through the command, on CSV
files and WFDB records made here, and its bags read back with independent readers (mcap with
the mcap_ros2 decoder, rosbags' AnyReader with the bag's own schemas).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

import bcg_msgs_py as bm
from bcg_msgs_py.measured import (
    MEASURED_KEY,
    STREAM_GAP,
    read_measured,
    write_measured,
)
from bcg_nodes.core import measured_import as mi
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.units import mmhg_to_pa
from bcg_nodes.topics import MEASURED_ECG, MEASURED_SCALE, MEASURED_SCALE_FORCE, MEASURED_WRIST
from tests.helpers import ROOT, bcg

G = mi.STANDARD_GRAVITY
FS = 250.0


def _bcg_wave(n: int, fs: float, amp: float = 0.05, hr: float = 1.1, seed: int = 0) -> np.ndarray:
    """A BCG-like wave (I/J/K as three Gaussians a beat, beat-to-beat jitter 3 %), shape (n,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    x = np.zeros(n)
    beat = 0.0
    while beat < t[-1]:
        tt = t - beat - 0.2
        x += amp * (
            np.exp(-((tt / 0.03) ** 2))
            - 0.6 * np.exp(-(((tt - 0.08) / 0.03) ** 2))
            - 0.4 * np.exp(-(((tt + 0.07) / 0.02) ** 2))
        )
        beat += (1 + 0.03 * rng.standard_normal()) / hr
    return x


def _pressure_mmhg(n: int, fs: float) -> np.ndarray:
    t = np.arange(n) / fs
    return 80 + 40 * np.clip(np.sin(2 * np.pi * 1.1 * t), 0, None) ** 2


def _unit_vector(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _wrist(n: int, axis: np.ndarray, gravity: float = 0.97, seed: int = 1) -> np.ndarray:
    """Three-axis wrist acceleration (m/s^2), the BCG along `axis`, gravity mostly along it."""
    rng = np.random.default_rng(seed)
    x = _bcg_wave(n, FS)
    return (
        np.outer(x, axis)
        + gravity * G * axis
        + np.array([0.4, -0.2, 0.1])
        + 0.003 * rng.standard_normal((n, 3))
    )


def _csv(path, header: list[str], columns: list[np.ndarray], fmt: str = '.7g') -> None:
    rows = [','.join(header)]
    for row in zip(*columns):
        rows.append(','.join('' if not np.isfinite(v) else format(v, fmt) for v in row))
    path.write_text('\n'.join(rows) + '\n')


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(_unit_vector(a), _unit_vector(b)))))))


# --- units and their plausibility ------------------------------------------------------------


@pytest.mark.unit
def test_units_aliases_and_gain():
    assert mi.measured_unit('scale_displacement', 'um') == 'µm'
    assert mi.measured_unit('wrist_acceleration', 'm/s2') == 'm/s^2'
    assert mi.measured_unit('ecg', 'uV') == 'µV'
    assert mi.si_factor('wrist_acceleration', 'mg', None) == pytest.approx(G * 1e-3)
    assert mi.si_factor('scale_force', 'counts', 0.02) == 0.02
    with pytest.raises(ParameterError, match='allowed: N, counts'):
        mi.measured_unit('scale_force', 'kg')
    with pytest.raises(ParameterError, match='needs --gain'):
        mi.si_factor('scale_force', 'counts', None)
    with pytest.raises(ParameterError, match='--gain converts raw counts'):
        mi.si_factor('wrist_acceleration', 'g', 2.0)


@pytest.mark.unit
def test_likely_unit_finds_the_unit_values_are_in():
    n = 5000
    axis = _unit_vector([0.1, 1.0, 0.2])
    acc = _wrist(n, axis)  # m/s^2, gravity included
    one = acc @ axis
    assert mi.likely_unit('wrist_acceleration', one, 'g', G) == 'm/s^2'  # ~9.8 "g"
    assert mi.likely_unit('wrist_acceleration', one, 'm/s^2', 1.0) is None
    assert mi.likely_unit('wrist_acceleration', acc / G, 'm/s^2', 1.0) == 'g'  # |a| ~ 1 "m/s^2"
    assert mi.likely_unit('wrist_acceleration', acc / G, 'g', G) is None
    assert mi.likely_unit('wrist_acceleration', acc / G * 1e3, 'g', G) == 'mg'
    d = _bcg_wave(n, FS, amp=5e-6)  # m
    assert mi.likely_unit('scale_displacement', d * 1e6, 'm', 1.0) == 'µm'
    assert mi.likely_unit('scale_displacement', d, 'µm', 1e-6) == 'm'
    assert mi.likely_unit('scale_displacement', d * 1e6, 'µm', 1e-6) is None
    ecg = 1e-3 * np.sin(np.arange(n) / 20)  # V
    assert mi.likely_unit('ecg', ecg * 1e3, 'V', 1.0) == 'mV'
    assert mi.likely_unit('ecg', ecg * 1e6, 'mV', 1e-3) == 'µV'
    assert mi.likely_unit('ecg', ecg * 1e3, 'mV', 1e-3) is None
    force = 2.0 * _bcg_wave(n, FS, amp=1.0)  # N
    assert mi.likely_unit('scale_force', force * 1e4, 'N', 1.0) == 'counts'
    assert mi.likely_unit('scale_force', force * 1e4, 'counts', 1e-4) is None
    assert mi.likely_unit('scale_force', force * 1e4, 'counts', 1.0) == 'counts'  # wrong gain


# --- the head-to-foot axis -------------------------------------------------------------------


@pytest.mark.unit
def test_estimated_axis_is_the_bcg_axis_signed_by_gravity():
    n = int(60 * FS)
    for true in ([0.2, 0.95, 0.24], [-0.6, 0.1, -0.8], [0.0, 0.0, 1.0]):
        axis = _unit_vector(true)
        est = mi.estimate_axis(_wrist(n, axis), FS)
        assert _angle_deg(est.axis, axis) < 2.0, (true, est)
        assert est.sign_from_gravity and float(est.axis @ axis) > 0, est  # headward
        assert est.gravity == pytest.approx(0.97 * G, rel=0.05)
        assert est.explained > 0.9
    lying = mi.estimate_axis(_wrist(n, _unit_vector([-0.6, 0.1, -0.8]), gravity=0.0), FS)
    assert not lying.sign_from_gravity
    big = np.argmax(np.abs(lying.axis))
    assert lying.axis[big] > 0  # the documented fallback: the largest component positive


# --- the pipeline ---------------------------------------------------------------------------


@pytest.mark.unit
def test_missing_samples_are_filled_and_flagged_like_the_bp_import():
    n = int(20 * FS)
    x = _bcg_wave(n, FS)
    x[1000:1010] = np.nan  # 40 ms: interpolated
    x[3000:3200] = np.inf  # 0.8 s: a gap
    rec = mi.from_arrays('wrist_acceleration', mi.Channels(x, ('acc',), 'm/s^2'), FS)
    y = rec.signals['wrist_acceleration']
    assert np.all(np.isfinite(y)) and np.array_equal(y[:1000], x[:1000])
    got = [(f.reason, f.start, f.stop, f.channel) for f in rec.flags]
    assert got == [
        ('nan_interpolated', 1000, 1010, 'wrist_acceleration'),
        ('nan_gap', 3000, 3200, 'wrist_acceleration'),
    ]


@pytest.mark.unit
def test_three_axes_only_for_the_wrist_and_axis_checked():
    acc = _wrist(int(10 * FS), _unit_vector([0, 1, 0]))
    with pytest.raises(ParameterError, match='give one column'):
        mi.from_arrays('scale_force', mi.Channels(acc, ('a', 'b', 'c'), 'N'), FS)
    with pytest.raises(ParameterError, match='--axis takes three numbers'):
        mi.from_arrays(
            'wrist_acceleration', mi.Channels(acc, ('a', 'b', 'c'), 'm/s^2'), FS, axis=[0, 0, 0]
        )
    rec = mi.from_arrays(
        'wrist_acceleration', mi.Channels(acc, ('a', 'b', 'c'), 'm/s^2'), FS, axis=[0, 2, 0]
    )
    np.testing.assert_array_equal(rec.signals['wrist_acceleration'], acc[:, 1])
    assert rec.info['wrist_acceleration']['axis'] == [0.0, 1.0, 0.0] and rec.axis is None


# --- bags ---------------------------------------------------------------------------------------


def _info(signal: str, unit: str) -> dict:
    return {'signal': signal, 'unit': unit, 'source': 'test', 'channels': ['c']} | {
        'source_unit': unit
    }


@pytest.mark.unit
def test_write_measured_reads_back_bit_for_bit_and_blocks_equal_arrays(tmp_path):
    n = 4321
    wrist = _bcg_wave(n, FS)
    ecg = 1e-3 * np.sin(np.arange(n) / 7)
    info = {MEASURED_WRIST: _info('wrist_acceleration', 'm/s^2'), MEASURED_ECG: _info('ecg', 'V')}
    with bm.BagWriter(tmp_path / 'whole') as w:
        whole = write_measured(
            w, {MEASURED_WRIST: wrist, MEASURED_ECG: ecg}, FS, start_ns=5 * 10**9, info=info
        )
    blocks = {MEASURED_WRIST: iter(np.array_split(wrist, 13)), MEASURED_ECG: iter([ecg])}
    with bm.BagWriter(tmp_path / 'blocks') as w:
        parts = write_measured(w, blocks, FS, start_ns=5 * 10**9, info=info, namespace='subject_02')
    assert whole == {MEASURED_WRIST: math.ceil(n / 50), MEASURED_ECG: math.ceil(n / 50)}
    assert sorted(parts.values()) == sorted(whole.values())
    for path, ns in ((tmp_path / 'whole', ''), (tmp_path / 'blocks', 'subject_02')):
        rec = read_measured(path, ns)
        assert rec.fs == FS and rec.start_ns == 5 * 10**9 and rec.n_samples == n
        assert np.array_equal(rec.signals[MEASURED_WRIST], wrist)
        assert np.array_equal(rec.signals[MEASURED_ECG], ecg)
        assert rec.info[MEASURED_ECG]['unit'] == 'V' and rec.flags == ()
    with bm.BagWriter(tmp_path / 'short') as w, pytest.raises(ParameterError, match='differ in'):
        write_measured(w, {MEASURED_WRIST: wrist, MEASURED_ECG: ecg[:-1]}, FS, info=info)


@pytest.mark.unit
def test_write_measured_memory_is_flat_for_streams_given_in_blocks(tmp_path):
    """2 x 2 million samples (32 MB) in blocks of 10 000: a few MB traced at the peak."""
    import tracemalloc

    n = 2_000_000

    def blocks(seed: int):
        rng = np.random.default_rng(seed)
        for _ in range(0, n, 10_000):
            yield rng.standard_normal(10_000)

    info = {MEASURED_WRIST: _info('wrist_acceleration', 'm/s^2'), MEASURED_ECG: _info('ecg', 'V')}
    tracemalloc.start()
    try:
        with bm.BagWriter(tmp_path / 'bag') as w:
            counts = write_measured(
                w, {MEASURED_WRIST: blocks(1), MEASURED_ECG: blocks(2)}, 1000.0,
                chunk_size=500, info=info,
            )  # fmt: skip
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    print(f'write_measured: 32 MB of samples in blocks, peak traced {peak / 1e6:.1f} MB')
    assert counts == {MEASURED_WRIST: n // 500, MEASURED_ECG: n // 500}
    assert peak < 8e6, peak


@pytest.mark.unit
def test_read_measured_gaps_are_flagged_rate_changes_refused(tmp_path):
    x = np.arange(1000, dtype=float)
    with bm.BagWriter(tmp_path / 'gap') as w:
        for a in (0, 100, 300, 400):  # 200-299 lost
            bm.write_stream(
                w,
                MEASURED_SCALE,
                bm.SIGNAL_CHUNK,
                sample_rate=FS,
                signals={'samples': x[a : a + 100]},
                chunk_size=100,
                first_sample_index=a,
                start_ns=round(a / FS * 1e9),
            )
    rec = read_measured(tmp_path / 'gap')
    y = rec.signals[MEASURED_SCALE]
    assert y.size == 500 and np.all(np.isnan(y[200:300])) and np.array_equal(y[300:], x[300:500])
    assert [(f.reason, f.start, f.stop) for f in rec.flags] == [(STREAM_GAP, 200, 300)]
    with bm.BagWriter(tmp_path / 'rate') as w:
        for a, fs in ((0, FS), (100, 2 * FS)):
            bm.write_stream(
                w,
                MEASURED_SCALE,
                bm.SIGNAL_CHUNK,
                sample_rate=fs,
                signals={'samples': x[:100]},
                chunk_size=100,
                first_sample_index=a,
            )
    rate = 'changes its sample rate from 250 to 500 Hz at sample 100'
    with pytest.raises(bm.BagError, match=rate):
        read_measured(tmp_path / 'rate')


@pytest.mark.unit
def test_read_measured_on_a_foreign_or_truncated_bag_says_what_it_holds(tmp_path):
    with pytest.raises(bm.BagError, match=r'no measured stream .* it holds: /bp/aortic'):
        read_measured(ROOT / 'bags' / 'representative')
    with bm.BagWriter(tmp_path / 'bag') as w:
        write_measured(
            w,
            {MEASURED_SCALE: _bcg_wave(20000, FS, amp=5e-6)},
            FS,
            info={MEASURED_SCALE: _info('scale_displacement', 'm')},
        )
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    data = mcap.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(bm.BagError):
        read_measured(cut)
    with pytest.raises(bm.BagError, match='under /subject_01/measured/'):
        read_measured(tmp_path / 'bag', 'subject_01')


# --- bcg import csv / wfdb --signal ----------------------------------------------------------


def _run_ok(*args):
    done = bcg('import', *args)
    assert done.returncode == 0, done.stderr
    return done.stdout


def _mcap_samples(bag) -> dict[str, np.ndarray]:
    """Every SignalChunk topic's samples by the mcap reader and its ROS 2 decoder."""
    out: dict[str, list] = {}
    with next(bag.glob('*.mcap')).open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _m, msg in reader.iter_decoded_messages():
            if schema.name == 'bcg_msgs/msg/SignalChunk':
                out.setdefault(channel.topic, []).append((msg.first_sample_index, msg.samples))
    return {t: np.concatenate([s for _, s in sorted(v)]) for t, v in out.items()}


@pytest.mark.cli
@pytest.mark.parametrize('given', [False, True], ids=['estimated', 'given'])
def test_wrist_three_axes_in_g_projected_on_the_head_to_foot_axis(tmp_path, given):
    n = int(40 * FS)
    axis = _unit_vector([0.25, 0.9, -0.35])
    acc = _wrist(n, axis)
    t = np.arange(n) / FS
    _csv(tmp_path / 'w.csv', ['time', 'ax [g]', 'ay [g]', 'az [g]'], [t, *(acc / G).T], '.8g')
    flags = ['--axis', ','.join(f'{a:.6f}' for a in axis)] if given else []
    bag = tmp_path / 'bag'
    signal = ('--signal', 'wrist_acceleration')
    stdout = _run_ok('csv', tmp_path / 'w.csv', *signal, *flags, '--out', bag)
    rec = read_measured(bag)
    meta = rec.info[MEASURED_WRIST]
    assert meta['source_unit'] == 'g' and meta['unit'] == 'm/s^2' and meta['gain'] is None
    assert meta['channels'] == ['ax [g]', 'ay [g]', 'az [g]']
    assert meta['axis_estimated'] is (not given)
    error = _angle_deg(meta['axis'], axis)
    print(f'axis {"given" if given else "estimated"}: angle error {error:.3f} deg')
    assert error < (1e-3 if given else 2.0)
    assert float(np.dot(meta['axis'], axis)) > 0  # headward
    expected = acc @ np.asarray(meta['axis'])
    np.testing.assert_allclose(rec.signals[MEASURED_WRIST], expected, atol=1e-6 * G)
    assert 'projected on the head-to-foot axis' in stdout
    assert ('estimated: first principal axis' in stdout) is (not given)
    assert f'on {MEASURED_WRIST}' in stdout and '(m/s^2)' in stdout
    # independent readers: mcap + mcap_ros2, rosbags with the bag's own schemas only
    np.testing.assert_array_equal(_mcap_samples(bag)[MEASURED_WRIST], rec.signals[MEASURED_WRIST])
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == MEASURED_WRIST]
        first = next(reader.messages(connections=conns))
        msg = reader.deserialize(first[2], conns[0].msgtype)
    assert msg.sample_rate == pytest.approx(FS) and msg.first_sample_index == 0
    np.testing.assert_array_equal(msg.samples, rec.signals[MEASURED_WRIST][: msg.samples.size])


@pytest.mark.cli
@pytest.mark.slow
def test_g_declared_for_values_in_m_s2_is_refused_unless_told(tmp_path):
    n = int(20 * FS)
    one = _wrist(n, _unit_vector([0, 1, 0]))[:, 1]  # m/s^2, ~9.5
    _csv(tmp_path / 'w.csv', ['t', 'acc'], [np.arange(n) / FS, one])
    args = ('csv', tmp_path / 'w.csv', '--signal', 'wrist_acceleration', '--unit', 'g')
    done = bcg('import', *args, '--out', tmp_path / 'bag')
    assert done.returncode == 1, done.stderr
    line = done.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "column 'acc' in g by --unit" in line and 'they look like m/s^2' in line, line
    assert '--no-unit-check' in line and not (tmp_path / 'bag').exists()
    _run_ok(*args, '--no-unit-check', '--out', tmp_path / 'bag')
    np.testing.assert_allclose(read_measured(tmp_path / 'bag').signals[MEASURED_WRIST], one * G)
    _run_ok(*args[:-1], 'm/s^2', '--out', tmp_path / 'si')
    np.testing.assert_allclose(read_measured(tmp_path / 'si').signals[MEASURED_WRIST], one)


@pytest.mark.cli
@pytest.mark.slow
def test_scale_force_in_counts_with_a_gain(tmp_path):
    n = int(20 * FS)
    counts = np.round(5e5 + 5e3 * _bcg_wave(n, FS, amp=1.0))  # 2e-4 N a count: 100 N
    _csv(tmp_path / 'f.csv', ['force'], [counts], '.0f')
    args = ('csv', tmp_path / 'f.csv', '--signal', 'scale_force', '--fs', FS, '--unit', 'counts')
    done = bcg('import', *args, '--out', tmp_path / 'bag')
    assert done.returncode == 1 and 'needs --gain' in done.stderr, done.stderr
    stdout = _run_ok(*args, '--gain', 2e-4, '--out', tmp_path / 'bag')
    rec = read_measured(tmp_path / 'bag')
    np.testing.assert_allclose(rec.signals[MEASURED_SCALE_FORCE], counts * 2e-4)
    assert rec.info[MEASURED_SCALE_FORCE]['gain'] == 2e-4
    assert rec.info[MEASURED_SCALE_FORCE]['source_unit'] == 'counts'
    assert 'x gain 0.0002 N/count' in stdout and MEASURED_SCALE_FORCE in stdout
    done = bcg('import', *args[:-1], 'N', '--out', tmp_path / 'n')  # a spread of ~8000 "N": counts
    assert done.returncode == 1 and 'if they are raw counts pass --unit counts' in done.stderr


@pytest.mark.cli
def test_scale_with_ecg_and_bp_in_the_same_file_share_one_grid(tmp_path):
    fs, n = 500.0, 6000
    t = np.arange(n) / fs
    disp = 4e-6 * _bcg_wave(n, fs, amp=1.0)
    ecg = 1.2e-3 * np.sin(2 * np.pi * 1.1 * t) ** 15
    bp = _pressure_mmhg(n, fs)
    disp[2000:2004] = np.nan
    header = ['time', 'scale [um]', 'ecg [mV]', 'abp']
    _csv(tmp_path / 's.csv', header, [t, disp * 1e6, ecg * 1e3, bp])
    bag = tmp_path / 'bag'
    stdout = _run_ok(
        'csv',
        tmp_path / 's.csv',
        '--signal',
        'scale_displacement',
        '--ecg-column',
        'ecg',
        '--bp-column',
        'abp',
        '--bp-unit',
        'mmHg',
        '--out',
        bag,
    )
    rec = read_measured(bag)
    assert set(rec.signals) == {MEASURED_SCALE, MEASURED_ECG}
    np.testing.assert_allclose(rec.signals[MEASURED_ECG], ecg, rtol=1e-6, atol=1e-12)
    good = np.isfinite(disp)
    np.testing.assert_allclose(rec.signals[MEASURED_SCALE][good], disp[good], rtol=1e-6)
    mine = [(f.reason, f.start, f.stop) for f in rec.flags if f.channel == 'scale_displacement']
    assert mine == [('nan_interpolated', 2000, 2004)]
    pressure = bm.read_stream(bag, bm.PRESSURE_CHUNK, '/bp/aortic')
    seg = pressure.segments[0]
    assert len(pressure.segments) == 1 and seg.sample_rate == rec.fs
    assert seg.first_sample_index == rec.first_sample_index and seg.n_samples == rec.n_samples
    assert seg.start_ns == rec.start_ns
    np.testing.assert_allclose(seg.signals['p0_inlet'], mmhg_to_pa(bp), rtol=1e-6)
    assert '/bp/aortic (Pa): BP measured at aortic_root' in stdout
    assert "'scale [um]' in µm" in stdout and "'ecg [mV]' in mV" in stdout
    info = bcg('info', bag, '--json')
    assert info.returncode == 0, info.stderr
    report = json.loads(info.stdout)
    topics = {x['topic']: x for x in report['topics']}
    assert {MEASURED_SCALE, MEASURED_ECG, '/bp/aortic'} <= set(topics)
    assert topics[MEASURED_SCALE]['stream']['samples'] == n
    assert report['flagged_spans']['total_s'] is not None
    assert json.loads(bm.bag_info(bag).custom_data[MEASURED_KEY])[MEASURED_SCALE]['unit'] == 'm'


@pytest.mark.cli
def test_ecg_and_bp_from_a_second_file_on_the_same_clock(tmp_path):
    fs, n = 500.0, 10000  # the BCG file: 20 s from t = 100 s
    t = 100 + np.arange(n) / fs
    disp = 4e-6 * _bcg_wave(n, fs, amp=1.0)
    _csv(tmp_path / 'bcg.csv', ['t', 'scale [um]'], [t, disp * 1e6], '.9g')
    fs2, m = 200.0, 3800  # the second file: 19 s from t = 101 s, so 1 s of the grid lacks it
    t2 = 101 + np.arange(m) / fs2

    def p_of(tt):
        return 90 + 30 * np.sin(2 * np.pi * 1.1 * tt)

    def e_of(tt):
        return 1e-3 * np.sin(2 * np.pi * 1.3 * tt)

    _csv(tmp_path / 'ref.csv', ['t', 'ECG [V]', 'ABP [mmHg]'], [t2, e_of(t2), p_of(t2)], '.9g')
    bag = tmp_path / 'bag'
    _run_ok(
        'csv',
        tmp_path / 'bcg.csv',
        '--signal',
        'scale_displacement',
        '--second',
        tmp_path / 'ref.csv',
        '--ecg-column',
        'ECG',
        '--bp-column',
        'ABP',
        '--out',
        bag,
    )
    rec = read_measured(bag)
    assert rec.fs == pytest.approx(fs) and rec.n_samples == n
    inside = (t >= 101 + 0.05) & (t <= t2[-1] - 0.05)
    np.testing.assert_allclose(rec.signals[MEASURED_ECG][inside], e_of(t[inside]), atol=2e-6)
    p0 = bm.read_stream(bag, bm.PRESSURE_CHUNK, '/bp/aortic').segments[0].signals['p0_inlet']
    assert p0.size == n
    np.testing.assert_allclose(p0[inside], mmhg_to_pa(p_of(t[inside])), rtol=2e-3)
    missing = [(f.start, f.stop) for f in rec.flags if f.reason == 'nan_gap' and f.channel == 'ecg']
    assert missing[0] == (0, 500), rec.flags  # 100-101 s: before the second file starts
    done = bcg(
        'import', 'csv', tmp_path / 'bcg.csv', '--signal', 'scale_displacement',
        '--second', tmp_path / 'ref.csv', '--ecg-column', 'ecg2', '--out', tmp_path / 'x',
    )  # fmt: skip
    assert done.returncode == 1
    assert "no column 'ecg2' for the ECG (--ecg-column)" in done.stderr
    assert 'bcg.csv' in done.stderr and 'ref.csv' in done.stderr


@pytest.mark.cli
@pytest.mark.slow
def test_errors_name_the_line_column_and_channel(tmp_path):
    n = 2000
    x = 4e-6 * _bcg_wave(n, FS, amp=1.0) * 1e6
    _csv(tmp_path / 'a.csv', ['t', 'scale [um]'], [np.arange(n) / FS, x])
    lines = (tmp_path / 'a.csv').read_text().splitlines()
    lines[41] = lines[41].split(',')[0] + ',12..5'
    (tmp_path / 'bad.csv').write_text('\n'.join(lines) + '\n')
    base = ('--signal', 'scale_displacement', '--out', tmp_path / 'bag')
    done = bcg('import', 'csv', tmp_path / 'bad.csv', *base)
    assert done.returncode == 1
    assert "line 42: column 'scale': '12..5' is not a number" in done.stderr
    done = bcg('import', 'csv', tmp_path / 'a.csv', *base, '--columns', 'disp')
    assert done.returncode == 1 and "no column 'disp' for scale_displacement (--columns)" in (
        done.stderr
    )
    done = bcg('import', 'csv', tmp_path / 'a.csv', *base, '--unit', 'mm')
    assert done.returncode == 1 and 'is in um by its header but --unit mm' in done.stderr
    done = bcg('import', 'csv', tmp_path / 'a.csv', '--gain', '2', '--out', tmp_path / 'bag')
    assert done.returncode == 2 and '--gain needs --signal' in done.stderr
    wfdb = pytest.importorskip('wfdb')
    sig = np.column_stack([x, np.sin(np.arange(n) / 9)])
    wfdb.wrsamp(
        'rec', fs=FS, units=['um', 'mV'], sig_name=['SCALE', 'ECG'], p_signal=sig,
        fmt=['16', '16'], write_dir=str(tmp_path),
    )  # fmt: skip
    done = bcg('import', 'wfdb', tmp_path / 'rec', '--signal', 'scale_displacement',
               '--channel', 'WRIST', '--out', tmp_path / 'bag')  # fmt: skip
    assert done.returncode == 1
    assert "--channel: no channel named 'WRIST'; channels: 0 'SCALE' (um), 1 'ECG' (mV)" in (
        done.stderr
    )


@pytest.mark.cli
def test_wfdb_record_with_ecg_and_bp(tmp_path):
    wfdb = pytest.importorskip('wfdb')
    n = int(20 * FS)
    axis = _unit_vector([0.0, 0.3, 1.0])
    acc = _wrist(n, axis) / G * 1e3  # mg
    t = np.arange(n) / FS
    ecg = np.sin(2 * np.pi * 1.1 * t) ** 9  # mV
    bp = _pressure_mmhg(n, FS)
    wfdb.wrsamp(
        'rec', fs=FS, units=['mg', 'mg', 'mg', 'mV', 'mmHg'],
        sig_name=['ACC_X', 'ACC_Y', 'ACC_Z', 'ECG', 'ABP'],
        p_signal=np.column_stack([acc, ecg, bp]), fmt=['32'] * 3 + ['16', '16'],
        adc_gain=[1000.0] * 3 + [10000.0, 100.0], baseline=[0] * 5, write_dir=str(tmp_path),
    )  # fmt: skip
    bag = tmp_path / 'bag'
    stdout = _run_ok(
        'wfdb', tmp_path / 'rec', '--signal', 'wrist_acceleration',
        '--channel', 'ACC_X,ACC_Y,ACC_Z', '--ecg-channel', 'ECG', '--bp-channel', 'ABP',
        '--site', 'radial', '--out', bag,
    )  # fmt: skip
    rec = read_measured(bag)
    meta = rec.info[MEASURED_WRIST]
    assert meta['source_unit'] == 'mg' and meta['channels'] == ['ACC_X', 'ACC_Y', 'ACC_Z']
    error = _angle_deg(meta['axis'], axis)
    print(f'WFDB axis estimated: angle error {error:.3f} deg')
    assert error < 2.0
    np.testing.assert_allclose(rec.signals[MEASURED_ECG], ecg * 1e-3, atol=1e-7)
    pressure = bm.read_stream(bag, bm.PRESSURE_CHUNK, '/bp/aortic')
    assert pressure.n_samples == rec.n_samples
    assert bm.bag_info(bag).custom_data['limb_bcg.measurement_site'] == 'radial'
    assert 'BP measured at radial' in stdout
