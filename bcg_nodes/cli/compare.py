"""``bcg compare BAG``: the model on a recording's BP set beside its measured limb BCG.

The bag holds the aortic BP (``/bp/aortic``, PressureChunk: P0, P1, P2) and measured BCG
(``/measured/scale_displacement`` and/or ``/measured/wrist_acceleration``, SignalChunk,
:mod:`bcg_msgs_py.measured`) on one sample grid. The model runs on the BP with the body
parameters given (``--param``), and :func:`bcg_nodes.core.compare.compare` compares beat by
beat and on the ensemble: waveform correlation, wave-timing differences (measured - model)
and amplitude ratios (measured / model). The table shows timings in ms, amplitudes in µm and
mm/s², ratios and r dimensionless; ``--json`` the same in SI (s, m, m/s^2); ``--csv`` one row
per beat; ``--png`` the overlay figure (:func:`bcg_nodes.plots.plot_compare`).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import math
import sys
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, bag_options, command, param_option
from bcg_nodes.core.beat_table import DISPLAY_UNITS

__all__ = ['per_beat_csv', 'register']

_FIELDS = {'scale': 'scale_displacement', 'wrist': 'wrist_acceleration'}
"""Compared signal -> the name of its measured topic after ``/measured/``."""


def register(sub: Subparsers) -> None:
    """Add ``compare``."""
    p = command(
        sub,
        'compare',
        _compare,
        "the model on a bag's BP against its measured limb BCG: per beat and on the "
        'ensemble, waveform correlation, wave-timing differences and amplitude ratios',
    )
    bag_options(p)
    param_option(p)
    p.add_argument('--json', action='store_true', help='the comparison as one JSON object (SI)')
    p.add_argument(
        '--csv',
        metavar='FILE',
        help="one row per beat ('-': stdout, instead of the table): correlation, timing "
        'differences (ms) and amplitude ratios per signal',
    )
    p.add_argument(
        '--png',
        metavar='FILE',
        help='the overlay figure: ensemble mean ± SD of measured and model, waves marked, '
        'and the per-beat timing differences',
    )
    p.add_argument(
        '--overwrite', action='store_true', help='replace an existing --csv or --png FILE'
    )


def _compare(args: argparse.Namespace) -> int:
    from bcg_nodes.cli.common import model_params
    from bcg_nodes.core.compare import compare

    if args.csv == '-' and args.json:
        print(
            'bcg compare: --csv - and --json both want stdout; give --csv a FILE',
            file=sys.stderr,
        )
        return EXIT_USAGE
    for given in (args.csv if args.csv != '-' else None, args.png):
        if given:
            bm.check_file_output(given, [args.bag], overwrite=args.overwrite)
    params = model_params(args.param)
    data = read_recording(args.bag, args.namespace)
    result = compare(
        data['fs'],
        *data['pressure'],
        scale=data['measured'].get('scale'),
        wrist=data['measured'].get('wrist'),
        spans=data['spans'],
        params=params,
    )
    say = sys.stderr if args.json or args.csv == '-' else sys.stdout
    if args.csv:
        text = per_beat_csv(result)
        if args.csv == '-':
            sys.stdout.write(text)
        else:
            path = bm.write_file_output(args.csv, text, overwrite=args.overwrite, inputs=[args.bag])
            print(f'wrote {path} ({len(result.beats)} beats)', file=say)
    if args.json:
        from bcg_nodes.runtime import to_json

        out = result.as_dict()
        out['bag'] = str(args.bag)
        out['namespace'] = args.namespace
        out['first_sample_index'] = data['first']
        out['params'] = {
            'body': dataclasses.asdict(params.body),
            'aorta': dataclasses.asdict(params.aorta),
        }
        print(to_json(out))
    elif args.csv != '-':
        print_table(args.bag, result, data)
    if args.png:
        from bcg_nodes.core.errors import InputError
        from bcg_nodes.plots import plot_compare

        try:
            png = plot_compare(result, args.png, subject=args.namespace.strip('/'), bag=args.bag)
        except InputError as e:
            print(f'bcg compare: no figure: {e}', file=sys.stderr)
        else:
            print(f'wrote {png}', file=say)
    return EXIT_OK


def read_recording(bag: Path, namespace: str) -> dict[str, Any]:
    """The BP and measured BCG of a bag on their common sample range.

    Returns ``{'fs': Hz, 'pressure': (p0, p1, p2) Pa, 'measured': {'scale': m, 'wrist':
    m/s^2} (those present), 'spans': flagged spans (indices from the range's start),
    'first': the range's first stream index, 'topics': the measured topics used}``.

    Raises:
        InputError: no BP stream ("compare needs BP"), no measured scale or wrist stream
            (the message names what the bag holds), different sample rates, a BP stream
            with gaps or no common samples.
    """
    from bcg_msgs_py.bag import held_listing
    from bcg_msgs_py.measured import read_measured
    from bcg_nodes.core.errors import InputError
    from bcg_nodes.topics import PRESSURE, namespaced

    topic = namespaced(namespace, PRESSURE)
    info = bm.bag_info(bag)
    held = sorted({(t.topic, t.msgtype) for t in info.topics})
    if not any(t == topic and m == bm.PRESSURE_CHUNK for t, m in held):
        raise InputError(
            f'compare needs BP: {bag} has no {bm.PRESSURE_CHUNK} stream on {topic}; it holds: '
            f'{held_listing(held) or "no topics"}'
        )
    try:
        rec = read_measured(bag, namespace)
    except bm.BagError as e:
        raise InputError(f'compare needs a measured BCG: {e}') from None
    measured = {
        k: rec.signals[f'/measured/{name}']
        for k, name in _FIELDS.items()
        if f'/measured/{name}' in rec.signals
    }
    if not measured:
        raise InputError(
            f'compare needs a measured BCG: {bag} has no '
            f'{" or ".join(namespaced(namespace, "/measured/" + n) for n in _FIELDS.values())}; '
            f'its measured streams: {", ".join(rec.signals)}'
        )
    pressure = bm.read_stream(bag, bm.PRESSURE_CHUNK, topic)
    if len(pressure.segments) > 1:
        raise InputError(
            f'{bag}: the BP stream {topic} has {len(pressure.segments) - 1} gap(s); compare '
            'needs one run of BP samples'
        )
    seg = pressure.segments[0]
    if not math.isclose(seg.sample_rate, rec.fs, rel_tol=1e-9):
        raise InputError(
            f'{bag}: the BP ({topic}) is at {seg.sample_rate:g} Hz, the measured BCG at '
            f'{rec.fs:g} Hz: compare needs them on one sample grid'
        )
    first = max(seg.first_sample_index, rec.first_sample_index)
    end = min(seg.first_sample_index + seg.n_samples, rec.first_sample_index + rec.n_samples)
    if end - first < 2:
        raise InputError(
            f'{bag}: the BP (samples {seg.first_sample_index}-'
            f'{seg.first_sample_index + seg.n_samples}) and the measured BCG (samples '
            f'{rec.first_sample_index}-{rec.first_sample_index + rec.n_samples}) do not overlap'
        )
    a, m = first - seg.first_sample_index, first - rec.first_sample_index
    p = tuple(seg.signals[k][a : a + end - first] for k in ('p0_inlet', 'p1_arch', 'p2_outlet'))
    spans = [
        dataclasses.replace(f, start=max(0, f.start - first), stop=f.stop - first)
        for f in rec.flags
        if f.stop > first and f.start < end
    ]
    return {
        'fs': float(rec.fs),
        'pressure': p,
        'measured': {k: x[m : m + end - first] for k, x in measured.items()},
        'spans': spans,
        'first': first,
        'topics': [namespaced(namespace, '/measured/' + _FIELDS[k]) for k in measured],
    }


def _median_iqr(d: Any, factor: float, digits: int) -> str:
    """``median [q1, q3]`` of a Description times ``factor``, '-' when empty."""
    if not d.n:
        return '-'
    return (
        f'{d.median * factor:.{digits}f} [{d.q1 * factor:.{digits}f}, {d.q3 * factor:.{digits}f}]'
    )


def print_table(bag: Path, result: Any, data: dict[str, Any]) -> None:
    """The comparison as text: per signal, over the beats valid in both, median [q1, q3]
    and n of r, timing differences (ms) and amplitude ratios; then the ensemble's waves,
    model beside measured (ms, µm or mm/s²), its r, best lag and ratios."""
    n_valid = len(result.valid_beats)
    print(
        f'bag: {bag}  (model on the BP vs measured {", ".join(data["topics"])}, '
        f'{result.sample_rate:g} Hz)'
    )
    print(f'beats: {len(result.beats)} ({n_valid} valid in both)')
    tally: dict[str, int] = {}
    for b in result.beats:
        if not b.valid:
            for reason in b.invalid_reason.split('; '):
                key = reason.split(' at samples')[0]
                tally[key] = tally.get(key, 0) + 1
    for reason, count in sorted(tally.items(), key=lambda kv: -kv[1]):
        print(f'  {count:>5}  {reason}')
    for s in result.summary.values():
        print(f'\n{s["signal"]}: per beat, median [q1, q3] over the valid beats')
        r = s['correlation']
        print(f'  {"correlation r":<37} {_median_iqr(r, 1, 3):<26} {r.n:>4}')
        for label, w in s['waves'].items():
            d = w['time_difference_s']
            row = f'{label} time, measured - model (ms)'
            print(f'  {row:<37} {_median_iqr(d, 1e3, 1):<26} {d.n:>4}')
        for key, pair in s['pairs'].items():
            d = pair['interval_difference_s']
            row = f'{key} interval, measured - model (ms)'
            print(f'  {row:<37} {_median_iqr(d, 1e3, 1):<26} {d.n:>4}')
        for key, pair in s['pairs'].items():
            d = pair['amplitude_ratio']
            row = f'{key} amplitude, measured / model'
            print(f'  {row:<37} {_median_iqr(d, 1, 3):<26} {d.n:>4}')
    ens = result.ensemble
    if ens is None:
        print('\nensemble: no beat valid in both')
        return
    for s in ens.signals.values():
        shown = DISPLAY_UNITS[s.unit]
        print(
            f'\n{s.signal}: ensemble of {ens.n_beats} beats: r {s.correlation:.3f}, '
            f'best lag {s.lag_s * 1e3:+.1f} ms (r {s.lag_correlation:.3f})'
        )
        print(f'  {"wave":<6} {"model (ms)":>11} {"measured (ms)":>14} {"diff (ms)":>10}')
        for w in s.waves:
            print(
                f'  {w.label:<6} {w.model_s * 1e3:>11.1f} {w.measured_s * 1e3:>14.1f} '
                f'{w.difference_s * 1e3:>10.1f}'
            )
        amp = f'({shown.label})'
        print(f'  {"pair":<6} {"model " + amp:>14} {"measured " + amp:>17} {"ratio":>7}')
        for p in s.pairs:
            print(
                f'  {p.key:<6} {p.model_amplitude * shown.factor:>14.3f} '
                f'{p.measured_amplitude * shown.factor:>17.3f} {p.amplitude_ratio:>7.3f}'
            )


def per_beat_csv(result: Any) -> str:
    """One row per beat: index, onset (s), valid, reason, and per signal r, each wave's
    timing difference (ms), each pair's interval difference (ms) and amplitude ratio."""
    header = ['beat_index', 'onset_time_s', 'valid', 'invalid_reason']
    names = list(result.signals)
    first = result.beats[0].signals if result.beats else {}
    for name in names:
        header.append(f'{name}_correlation')
        header += [f'{name}_{w.label}_time_difference_ms' for w in first[name].waves]
        for p in first[name].pairs:
            k = p.key.replace('-', '_')
            header += [f'{name}_{k}_interval_difference_ms', f'{name}_{k}_amplitude_ratio']
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(header)

    def num(v: float, factor: float = 1.0) -> str:
        return f'{v * factor:.6g}' if math.isfinite(v) else ''

    for b in result.beats:
        row = [b.beat_index, f'{b.onset_time:.6f}', int(b.valid), b.invalid_reason]
        for name in names:
            s = b.signals[name]
            row.append(num(s.correlation))
            row += [num(w.difference_s, 1e3) for w in s.waves]
            for p in s.pairs:
                row += [num(p.interval_difference_s, 1e3), num(p.amplitude_ratio)]
        writer.writerow(row)
    return out.getvalue()
