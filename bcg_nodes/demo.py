"""The sample bag ``bcg demo`` writes: a chunked aortic-pressure stream, as the player reads it.

The pressure is a *test pattern* (a raised-cosine pulse train, 72 bpm, 80/120 mmHg, the same
pulse delayed along the aorta), not physiology: it exercises the chunk conventions (stamp of
the first sample, sample rate, running sample index) end to end.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import bcg_msgs_py as bm

MMHG = 133.322387415  # Pa


def test_pattern(duration_s: float, sample_rate: float) -> dict[str, np.ndarray]:
    """P0, P1, P2 test-pattern pressures (Pa), shape (round(duration_s * sample_rate),)."""
    t = np.arange(round(duration_s * sample_rate)) / sample_rate
    period, systole = 60.0 / 72.0, 0.3

    def pulse(delay: float) -> np.ndarray:
        phase = np.mod(t - delay, period)
        bump = np.where(phase < systole, 0.5 - 0.5 * np.cos(2 * np.pi * phase / systole), 0.0)
        return (80.0 + 40.0 * bump) * MMHG

    return {'p0_inlet': pulse(0.0), 'p1_arch': pulse(0.12 / 7.0), 'p2_outlet': pulse(0.46 / 7.0)}


def write_demo_bag(path: Path, *, duration_s: float = 10.0, sample_rate: float = 1000.0,
                   chunk: int = 50, topic: str = '/bp/aortic') -> Path:
    """Write ``duration_s`` of test-pattern pressure in ``chunk``-sample messages to a bag."""
    signals = test_pattern(duration_s, sample_rate)
    n = signals['p0_inlet'].size
    with bm.BagWriter(path, overwrite=True) as writer:
        for start in range(0, n, chunk):
            stamp_ns = round(start / sample_rate * 1e9)
            msg = bm.make_chunk(bm.PRESSURE_CHUNK, stamp_ns=stamp_ns, sample_rate=sample_rate,
                                first_sample_index=start, frame_id='test-pattern',
                                **{k: v[start:start + chunk] for k, v in signals.items()})
            writer.write(topic, msg, stamp_ns)
    return path
