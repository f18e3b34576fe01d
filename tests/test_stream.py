"""Arrays -> chunk streams in a bag -> arrays: exact, whatever the chunking and order."""

from __future__ import annotations

import numpy as np
import pytest

import bcg_msgs_py as bm

pytestmark = pytest.mark.unit

RATE = 500.0


def _signals(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.normal(12e3, 2e3, n) for k in bm.chunk_signal_names(bm.PRESSURE_CHUNK)}


def _chunks(signals, sizes, first=0, rate=RATE, start_ns=0):
    out, i = [], 0
    n = len(signals['p0_inlet'])
    for size in sizes:
        if i >= n:
            break
        out.append(
            bm.make_chunk(
                bm.PRESSURE_CHUNK,
                stamp_ns=start_ns + round(i / rate * 1e9),
                sample_rate=rate,
                first_sample_index=first + i,
                **{k: v[i : i + size] for k, v in signals.items()},
            )
        )
        i += size
    return out


@pytest.mark.parametrize('chunk_size', [1, 7, 50, 1000, 5000])
def test_bag_round_trip_exact(tmp_path, chunk_size):
    signals = _signals(3001)
    with bm.BagWriter(tmp_path / 'b') as writer:
        n = bm.write_stream(
            writer,
            '/bp',
            bm.PRESSURE_CHUNK,
            sample_rate=RATE,
            signals=signals,
            chunk_size=chunk_size,
            start_ns=5_000_000_000,
            frame_id='s1',
        )
    assert n == -(-3001 // chunk_size)
    report = bm.read_stream(tmp_path / 'b', bm.PRESSURE_CHUNK)
    assert (report.topic, len(report.segments), report.gaps) == ('/bp', 1, [])
    [seg] = report.segments
    assert (seg.sample_rate, seg.first_sample_index, seg.start_ns, seg.frame_id) == (
        RATE,
        0,
        5_000_000_000,
        's1',
    )
    for k, v in signals.items():
        np.testing.assert_array_equal(seg.signals[k], v)


def test_any_order_random_chunking():
    rng = np.random.default_rng(3)
    signals = _signals(2000)
    chunks = _chunks(signals, rng.integers(1, 120, 500))
    rng.shuffle(chunks)
    [seg] = bm.join_chunks(chunks).segments
    for k, v in signals.items():
        np.testing.assert_array_equal(seg.signals[k], v)


def test_gap_splits_never_fills():
    signals = _signals(1000)
    chunks = _chunks(signals, [100] * 10)
    del chunks[4]  # samples 400..499 lost
    report = bm.join_chunks(chunks)
    assert report.gaps == [(400, 100)]
    a, b = report.segments
    assert (a.first_sample_index, a.n_samples, b.first_sample_index, b.n_samples) == (
        0,
        400,
        500,
        500,
    )
    assert b.start_ns == round(500 / RATE * 1e9)
    np.testing.assert_array_equal(b.signals['p2_outlet'], signals['p2_outlet'][500:])
    assert not any(np.isnan(s.signals['p0_inlet']).any() for s in report.segments)


def test_duplicates_and_overlaps_counted():
    signals = _signals(600)
    chunks = _chunks(signals, [100] * 6)
    chunks += [chunks[2], chunks[2]]  # two duplicates
    overlap = bm.make_chunk(
        bm.PRESSURE_CHUNK,
        stamp_ns=0,
        sample_rate=RATE,
        first_sample_index=550,
        **{k: np.r_[v[550:600], np.arange(30.0)] for k, v in signals.items()},
    )
    report = bm.join_chunks(chunks + [overlap])
    assert (report.duplicate_chunks, report.overlapping_samples) == (2, 50)
    [seg] = report.segments
    assert seg.n_samples == 630
    np.testing.assert_array_equal(seg.signals['p1_arch'][600:], np.arange(30.0))


def test_rate_change_starts_a_segment():
    a = _chunks(_signals(300), [100] * 3, rate=RATE)
    b = _chunks(_signals(200, 2), [100] * 2, first=300, rate=1000.0)
    report = bm.join_chunks(b + a)
    assert report.rate_changes == [(300, RATE, 1000.0)]
    assert [(s.sample_rate, s.first_sample_index, s.n_samples) for s in report.segments] == [
        (RATE, 0, 300),
        (1000.0, 300, 200),
    ]


def test_stream_errors(tmp_path, samples):
    with bm.BagWriter(tmp_path / 'two') as writer:
        for topic in ('/a', '/b'):
            bm.write_stream(
                writer,
                topic,
                bm.FORCE_CHUNK,
                sample_rate=RATE,
                signals={'force': np.zeros(10)},
                chunk_size=5,
            )
        writer.write('/w', samples[bm.WAVE], 1)
    with pytest.raises(bm.BagError, match=r'several bcg_msgs/msg/ForceChunk topics \(/a, /b\)'):
        bm.read_stream(tmp_path / 'two', bm.FORCE_CHUNK)
    assert bm.read_stream(tmp_path / 'two', bm.FORCE_CHUNK, '/b').n_samples == 10
    with pytest.raises(bm.BagError, match='holds bcg_msgs/msg/Wave, not'):
        bm.read_stream(tmp_path / 'two', bm.FORCE_CHUNK, '/w')
    with pytest.raises(bm.BagError, match='no topic of type bcg_msgs/msg/PressureChunk'):
        bm.read_stream(tmp_path / 'two', bm.PRESSURE_CHUNK)
    with pytest.raises(ValueError, match='chunk_size must be'):
        with bm.BagWriter(tmp_path / 'c') as writer:
            bm.write_stream(
                writer,
                '/c',
                bm.FORCE_CHUNK,
                sample_rate=RATE,
                signals={'force': np.zeros(3)},
                chunk_size=0,
            )
