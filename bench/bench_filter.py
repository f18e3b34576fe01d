#!/usr/bin/env python
"""Throughput of the streaming body filter against an lfilter floor (not a test).

For a long random force record (default 10 minutes at 1 kHz) this measures, in one run,
samples per second of :class:`bcg_nodes.core.streaming.StreamingBodyFilter` fed in chunks
of 50 and 500 samples and in one call (each followed by ``flush()``), and the *floor*:
``scipy.signal.lfilter`` of a linear filter of the same order (10; a 10th-order
Butterworth in transfer-function form) on the same data with the same chunking and its
``zi`` carried. ``slowdown`` is floor rate / filter rate. Each figure is the best of
``--repeat`` runs.

Usage::

    python bench/bench_filter.py [--seconds 600] [--fs 1000] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable

import numpy as np
import scipy
import scipy.signal

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bcg_nodes.core.streaming import StreamingBodyFilter  # noqa: E402


def _best_time(run: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def _filter_run(force: np.ndarray, fs: float, chunk: int | None) -> Callable[[], object]:
    def run() -> object:
        filt = StreamingBodyFilter(fs)
        if chunk is None:
            filt.process(force)
        else:
            for start in range(0, force.size, chunk):
                filt.process(force[start : start + chunk])
        return filt.flush()

    return run


def _floor_run(force: np.ndarray, chunk: int | None) -> Callable[[], object]:
    b, a = scipy.signal.butter(10, 0.25)

    def run() -> object:
        zi = np.zeros(max(len(a), len(b)) - 1)
        if chunk is None:
            return scipy.signal.lfilter(b, a, force, zi=zi)
        out = None
        for start in range(0, force.size, chunk):
            out, zi = scipy.signal.lfilter(b, a, force[start : start + chunk], zi=zi)
        return out

    return run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="record length (s)")
    parser.add_argument("--fs", type=float, default=1000.0, help="sample rate (Hz)")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args(argv)

    n = int(round(args.seconds * args.fs))
    force = np.random.default_rng(0).standard_normal(n)
    rows = []
    for chunk in (50, 500, None):
        t_filter = _best_time(_filter_run(force, args.fs, chunk), args.repeat)
        t_floor = _best_time(_floor_run(force, chunk), args.repeat)
        rows.append(
            {
                "chunk": "one-shot" if chunk is None else chunk,
                "filter_samples_per_s": n / t_filter,
                "floor_samples_per_s": n / t_floor,
                "slowdown": t_filter / t_floor,
            }
        )
    report = {
        "samples": n,
        "fs_hz": args.fs,
        "repeat": args.repeat,
        "floor": "scipy.signal.lfilter, order-10 Butterworth (b, a), same chunks, zi carried",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "cpus": os.cpu_count(),
        "results": rows,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{n} samples ({args.seconds:g} s at {args.fs:g} Hz), best of {args.repeat}")
    print(f"{'chunk':>9}  {'filter [samples/s]':>19}  {'floor [samples/s]':>18}  slowdown")
    for row in rows:
        print(
            f"{row['chunk']!s:>9}  {row['filter_samples_per_s']:19.3e}  "
            f"{row['floor_samples_per_s']:18.3e}  {row['slowdown']:8.1f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
