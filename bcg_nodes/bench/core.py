"""Section 1, **core**: samples/s of the model core against an ``lfilter`` floor.

On one long generated BP array (1 kHz): the aorta + body filter, the body filter alone (one
call, and in 50- and 500-sample chunks), and the whole core with the wave analysis. The floor
is ``scipy.signal.lfilter`` of a linear filter of the same order (10; a 10th-order
Butterworth, ``(b, a)`` form) on the same data, in the same chunks (``zi`` carried). Each
figure is the best of ``repeat`` runs, alternated with its floor's.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.signal

from bcg_nodes.bench.common import FS, Run, generate_bp, progress, run_child
from bcg_nodes.core.analysis import WaveAnalyzer, analyse
from bcg_nodes.core.aorta import AortaParams, ascending_component, descending_component
from bcg_nodes.core.streaming import StreamingBodyFilter, simulate

__all__ = ['CoreStream', 'measure', 'section']


class CoreStream:
    """The core on consecutive chunks of P0, P1, P2 (Pa), chained as the nodes chain it:
    eq. 1 (the aorta), the streaming body filter, the wave analysis; counts its beats."""

    def __init__(self, fs: float = FS) -> None:
        self.areas = AortaParams()
        self.filter = StreamingBodyFilter(fs)
        self.analyzer = WaveAnalyzer(fs)
        self.samples_in = self.samples_out = self.beats = 0

    def process(self, p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> None:
        """Take the next chunk."""
        areas, analyzer, start = self.areas, self.analyzer, self.samples_in
        force = -(areas.area_ascending * (p0 - p1)) + areas.area_descending * (p1 - p2)
        out = self.filter.process(force)
        self.beats += len(analyzer.add_pressure(start, p0)) + len(analyzer.add_force(start, force))
        self.beats += len(analyzer.add_limb(self.samples_out, out.x5, out.a2))
        self.samples_in += p0.size
        self.samples_out += len(out)


def _seconds(run: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


def measure(seconds: float, repeat: int) -> dict[str, Any]:
    """The section's figures on ``seconds`` of generated BP (in a child process)."""
    waves = generate_bp(seconds)
    p0, p1, p2 = waves.p0, waves.p1, waves.p2
    n = p0.size
    areas = AortaParams()
    force = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
    b, a = scipy.signal.butter(10, 0.25)
    zi0 = np.zeros(len(a) - 1)

    def floor_one() -> object:
        return scipy.signal.lfilter(b, a, force, zi=zi0)

    def floor_chunks(size: int) -> Callable[[], object]:
        def run() -> object:
            zi = zi0
            for s in range(0, n, size):
                _, zi = scipy.signal.lfilter(b, a, force[s : s + size], zi=zi)
            return zi

        return run

    def filter_one() -> object:
        return simulate(force, FS)

    def filter_chunks(size: int) -> Callable[[], object]:
        def run() -> object:
            f = StreamingBodyFilter(FS)
            for s in range(0, n, size):
                f.process(force[s : s + size])
            return f.flush()

        return run

    def aorta_body() -> object:
        f = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
        return simulate(f, FS)

    def full_core() -> object:
        f = ascending_component(p0, p1, areas) + descending_component(p1, p2, areas)
        limb = simulate(f, FS)
        return analyse(FS, p0, limb.x5, limb.a2, f)

    def streaming_core(size: int) -> Callable[[], object]:
        def run() -> object:
            stream = CoreStream(FS)
            for s in range(0, n, size):
                stream.process(p0[s : s + size], p1[s : s + size], p2[s : s + size])
            return stream.beats

        return run

    rows: dict[str, Any] = {
        'samples': n,
        'seconds_of_data': seconds,
        'fs_hz': FS,
        'repeat': repeat,
        'floor': 'scipy.signal.lfilter, 10th-order Butterworth (b, a), same '
        'data (the force), same chunks, zi carried',
    }
    floors = {'one': floor_one, 50: floor_chunks(50), 500: floor_chunks(500)}
    items = [
        ('filter_one_call', filter_one, 'one'),
        ('filter_chunks_50', filter_chunks(50), 50),
        ('filter_chunks_500', filter_chunks(500), 500),
        ('aorta_body_one_call', aorta_body, 'one'),
        ('core_with_waves_one_call', full_core, 'one'),
        ('core_with_waves_chunks_50', streaming_core(50), 50),
        ('core_with_waves_chunks_500', streaming_core(500), 500),
    ]
    for name, run, floor_key in items:
        # warm up both, then alternate them (the machine's speed drifts): best of each
        floor = floors[floor_key]
        floor(), run()
        reps = repeat if 'waves' not in name else max(1, repeat // 3)
        t_floor = t = math.inf
        for _ in range(reps):
            t_floor = min(t_floor, _seconds(floor))
            t = min(t, _seconds(run))
        rows[name] = {
            'samples_per_s': n / t,
            'floor_samples_per_s': n / t_floor,
            'ratio': t_floor / t,
            'seconds': t,
        }
        progress(f'core: {name} {n / t:.3g} samples/s, floor {n / t_floor:.3g}: {t_floor / t:.3f}')
    return rows


def section(run: Run) -> dict[str, Any]:
    """The section in a child process with one BLAS thread, as lfilter has (on 2 cores
    OpenBLAS's second thread costs more than it brings for these matrix sizes)."""
    progress('core')
    threads = os.environ.get('OPENBLAS_NUM_THREADS', '1')
    core = run_child(
        measure,
        seconds=run.plan['core_s'],
        repeat=run.plan['repeat'],
        env={'OPENBLAS_NUM_THREADS': threads},
    )
    core['openblas_threads'] = threads
    return {'core': core}
