"""BlockRunner: an offline detector streamed in fixed blocks gives the same detections
whatever the chunk sizes, and spans over block edges come out whole."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from bcg_nodes.core.blockwise import BlockRunner
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.spans import FlaggedSpan

pytestmark = pytest.mark.unit


@dataclass(frozen=True)
class Peak:
    index: int
    value: float


def local_maxima(window: np.ndarray, first: int):
    """Peaks above 0.5 and spans where |x| > 2, both in stream indices."""
    k = (
        np.flatnonzero(
            (window[1:-1] > window[:-2]) & (window[1:-1] >= window[2:]) & (window[1:-1] > 0.5)
        )
        + 1
    )
    big = np.abs(window) > 2
    spans = []
    edges = np.flatnonzero(np.diff(np.r_[0, big.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        spans.append(FlaggedSpan(first + int(a), first + int(b), 'big', 'x'))
    return [Peak(first + int(i), float(window[i])) for i in k], spans


def signal(n=5000, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    x = np.sin(2 * np.pi * t / 97.0) + 0.05 * rng.standard_normal(n)
    x[1190:1230] = 5.0  # crosses the block edge at 1200
    x[3000:3010] = -4.0
    return x


def run(x, chunks, block=200, context=30, sep=60):
    r = BlockRunner(local_maxima, block, context, min_separation=sep)
    found, spans = [], []
    i = 0
    for c in chunks:
        d, s = r.process(x[i : i + c])
        found += d
        spans += s
        i += c
    d, s = r.flush()
    return found + d, sorted(spans + s, key=lambda s: s.start)


def test_any_chunking_gives_the_whole_signal_detections():
    x = signal()
    whole = run(x, [x.size])
    rng = np.random.default_rng(0)
    for _ in range(5):
        sizes = rng.integers(1, 700, 200)
        sizes = sizes[np.cumsum(sizes) <= x.size]
        sizes = list(sizes) + [x.size - int(np.sum(sizes))]
        assert run(x, sizes) == whole
    assert run(x, [1] * x.size) == whole
    peaks = [p.index for p in whole[0]]
    assert np.all(np.diff(peaks) >= 60)
    assert 40 < len(peaks) < 60


def test_a_span_over_a_block_edge_is_one_span():
    _, spans = run(signal(), [5000])
    assert [(s.start, s.stop, s.reason) for s in spans] == [
        (1190, 1230, 'big'),
        (3000, 3010, 'big'),
    ]


def test_memory_stays_one_window():
    r = BlockRunner(local_maxima, 200, 30)
    x = signal(20000)
    for i in range(0, x.size, 333):
        r.process(x[i : i + 333])
        assert r._buf.size <= 200 + 2 * 30 + 333


@pytest.mark.parametrize('kw', [{'block': 0}, {'context': -1}, {'min_separation': 1.5}])
def test_bad_sizes_are_named(kw):
    args = {'block': 10, 'context': 0, 'min_separation': 0} | kw
    with pytest.raises(ParameterError, match=next(iter(kw))):
        BlockRunner(local_maxima, **args)
