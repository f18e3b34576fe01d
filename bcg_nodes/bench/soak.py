"""Soak: hours of 1 kHz BP through the ROS graph as fast as it goes (not part of CI).

Usage: python -m bcg_nodes.bench.soak [--hours 24] [--fs 1000] [--chunk 100] [--json]
                                      [--plot soak.png]

Generates a continuous aortic pressure stream block by block (one beat schedule for the whole
run, so blocks join without a seam; P1 and P2 as P0 delayed along the aorta, P2's pulse
amplified about the beat's diastolic level), feeds it to aorta -> body -> wave_analysis in one
process (paced on the limb stream, so nothing may drop), and checks at the end:

* messages lost: every pressure sample comes out as limb BCG (sample indices complete), and
  the wave analysis takes in every pressure, force and limb sample (no gap in any stream);
* memory: peak RSS after each hour of data; growth over the run < 10 MB;
* features: one BeatFeatures per complete generated beat (one whose successor's foot and
  upstroke lie in the stream), all valid, none that matches no generated beat (a beat whose
  successor's foot lies in the last 0.2 s may or may not be found: counted apart);
* delivery: the soak's own /bcg/beats subscription receives every beat the wave analysis
  published, and keeps up while the stream is fed (``collector_beats_behind_max``: the most
  beats published and not yet received after a block), on the harness's default executor.

Progress goes to stderr; the figures to stdout (a table, or one JSON object with --json, which
also holds the RSS / feature series); ``--plot`` draws peak RSS and features against hours.
DDS discovery stays on loopback (unless the environment says otherwise) and the run takes a
DDS domain of its own (:mod:`bcg_nodes.domains`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from bcg_nodes.bench.common import ensure_environment, peak_rss_mb
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.beat_shape import BeatShape, evaluate_p0
from bcg_nodes.core.propagation import PressurePropagator
from bcg_nodes.core.schedule import Variability, beat_schedule
from bcg_nodes.core.units import mmhg_to_pa
from bcg_nodes.harness import Graph
from bcg_nodes.runtime import to_json
from bcg_nodes.topics import BEATS, LIMB


def unmatched(reference: np.ndarray, found: np.ndarray, tolerance_s: float) -> list[float]:
    """Reference times (s, sorted) with no found time (s, sorted) within ``tolerance_s``."""
    if found.size == 0:
        return reference.tolist()
    i = np.clip(np.searchsorted(found, reference), 1, found.size - 1)
    nearest = np.minimum(np.abs(found[i - 1] - reference), np.abs(found[i] - reference))
    if found.size == 1:
        nearest = np.abs(found[0] - reference)
    return reference[nearest > tolerance_s].tolist()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hours', type=float, default=24.0)
    parser.add_argument('--fs', type=float, default=1000.0)
    parser.add_argument('--chunk', type=int, default=100)
    parser.add_argument('--block-s', type=float, default=60.0, help='generation block (s)')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--plot', type=Path, help='PNG of peak RSS and features over the run')
    parser.add_argument('--batch-s', type=float, help="wave_analysis batch_s (default: the node's)")
    parser.add_argument(
        '--executor',
        choices=('single', 'events'),
        default='single',
        help="the graph's executor (default single: the harness's default)",
    )
    parser.add_argument(
        '--end-timeout',
        type=float,
        default=600.0,
        help='s to wait for the end of the stream after the last block',
    )
    args = parser.parse_args(argv)
    ensure_environment()
    fs, total_s = args.fs, args.hours * 3600.0
    schedule = beat_schedule(
        0.0,
        total_s,
        heart_rate_bpm=72.0,
        sbp=mmhg_to_pa(120),
        dbp=mmhg_to_pa(70),
        variability=Variability.typical(),
        rng=24,
        first_onset=0.3,
    )
    shape = BeatShape()
    propagator = PressurePropagator(fs, ArterialParams(aortic_pwv=7.0))  # streams P1, P2
    beats_in = int(np.sum((schedule.onset_times >= 0) & (schedule.onset_times < total_s)))
    n_total = int(round(total_s * fs))
    block = int(round(args.block_s * fs))
    memory = []
    t0 = time.monotonic()
    params = {} if args.batch_s is None else {'wave_analysis': {'batch_s': args.batch_s}}
    with Graph(
        nodes=('aorta', 'body', 'wave_analysis'),
        collect=(LIMB, BEATS),
        params=params,
        executor=args.executor,
    ) as graph:
        graph.wait_for_connections()
        limb_seen = {'samples': 0}
        onset_list: list[float] = []  # 8 bytes a beat, not a message
        valid_count = [0]
        behind = [0]  # most beats published and not yet received, after a block

        def take_beats() -> None:
            for b in graph.messages.pop(BEATS, []):
                onset_list.append(b.onset_time)
                valid_count[0] += bool(b.valid)

        for start in range(0, n_total, block):
            t = np.arange(start, min(start + block, n_total)) / fs
            p0 = evaluate_p0(t, schedule, shape)
            p1, p2 = propagator.process(p0)
            graph.feed(
                p0,
                p1,
                p2,
                fs,
                chunk_size=args.chunk,
                first_sample_index=start,
                start_ns=round(start / fs * 1e9),
                end=start + block >= n_total,
            )
            if start + block < n_total:  # keep the collector's memory flat
                graph.messages.pop(LIMB, None)  # (the end marker stays for ended())
            take_beats()
            wave_beats = graph.nodes['wave_analysis'].counters['beats']
            behind[0] = max(behind[0], wave_beats - graph.received[BEATS])
            done_s = (start + t.size) / fs
            memory.append((done_s / 3600.0, peak_rss_mb(), len(onset_list)))
            wall = time.monotonic() - t0
            print(
                f'\rsoak: {done_s / 3600:.2f} h of {args.hours:g} h, '
                f'{done_s / max(wall, 1e-9):.0f}x real time, RSS {peak_rss_mb():.0f} MB, '
                f'{wave_beats} beats, {graph.received[BEATS]} received',
                end='',
                file=sys.stderr,
                flush=True,
            )
        try:
            graph.run(timeout=args.end_timeout)
            finished = True
        except TimeoutError as exc:  # report what came, do not crash
            print(f'\nsoak: {exc}', file=sys.stderr)
            finished = False
        take_beats()
        received = dict(graph.received)
        body = graph.nodes['body'].counters
        wave = graph.nodes['wave_analysis'].counters
        limb_seen['samples'] = body['limb_samples']
    print(file=sys.stderr)
    wall = time.monotonic() - t0
    warm = memory[len(memory) // 10]  # after the first tenth (warm-up)
    growth = memory[-1][1] - warm[1]
    onsets = np.sort(np.asarray(onset_list))
    ref = schedule.onset_times[(schedule.onset_times >= 0) & (schedule.onset_times < total_s)]
    # a beat is complete when its successor's foot and upstroke (0.2 s) are in the stream
    complete = ref[:-1][ref[1:] <= total_s - 0.2]
    tail = ref[:-1][ref[1:] > total_s - 0.2]  # successor's upstroke cut: either way
    missing = unmatched(complete, onsets, tolerance_s=0.03)
    spurious = unmatched(onsets, np.sort(np.concatenate([complete, tail])), tolerance_s=0.03)
    result = {
        'hours': args.hours,
        'sample_rate_hz': fs,
        'chunk': args.chunk,
        'wall_s': wall,
        'finished': finished,
        'collector_received': received,
        'collector_beats_behind_max': behind[0],
        'beats_published': int(wave['beats']),
        'real_time_factor': total_s / wall,
        'samples_in': n_total,
        'limb_samples_out': limb_seen['samples'],
        'messages_lost': int(n_total - limb_seen['samples']),
        'gaps_seen': int(
            body['force_gaps'] + wave['limb_gaps'] + wave['pressure_gaps'] + wave['force_gaps']
        ),
        'wave_analysis_samples_in': {
            k: int(wave[f'{k}_samples']) for k in ('pressure', 'limb', 'force')
        },
        'beats_generated': beats_in,
        'complete_beats': int(complete.size),
        'features': int(onsets.size),
        'valid_features': int(valid_count[0]),
        'beats_not_found_s': missing[:20],
        'features_matching_no_beat_s': spurious[:20],
        'tail_beats_found': int(onsets.size - complete.size + len(missing) - len(spurious)),
        'rss_mb': {'start': memory[0][1], 'after_warm_up': warm[1], 'end': memory[-1][1]},
        'rss_growth_mb': growth,
        'series': {
            'hours': [round(m[0], 4) for m in memory],
            'peak_rss_mb': [round(m[1], 2) for m in memory],
            'features': [m[2] for m in memory],
        },
        'pass': bool(
            finished
            and received.get(BEATS, 0) == wave['beats']
            and n_total == limb_seen['samples']
            and not missing
            and not spurious
            and all(wave[f'{k}_samples'] == n_total for k in ('pressure', 'limb', 'force'))
            and complete.size <= onsets.size <= complete.size + tail.size
            and valid_count[0] == onsets.size
            and growth < 10.0
        ),
    }
    if args.plot:
        from bcg_nodes.plots import plot_soak

        plot_soak(
            *result['series'].values(),
            args.plot,
            title=(
                f'soak: {args.hours:g} h of {fs:g} Hz BP, {result["messages_lost"]} samples lost, '
                f'{result["features"]}/{result["complete_beats"]} beats, RSS '
                f'{growth:+.1f} MB after warm-up'
            ),
        )
        print(f'plot: {args.plot}', file=sys.stderr)
    if args.json:
        print(to_json(result))
    else:
        for k, v in result.items():
            if k != 'series':
                print(f'{k:>18}: {v}')
    return 0 if result['pass'] else 1


if __name__ == '__main__':
    sys.exit(main())
