"""``bcg features``: the per-beat waves of a bag and their summary, and the summary tables
(also printed by ``bcg replay``).

``--csv FILE|-`` writes the per-beat table (:mod:`bcg_nodes.core.beat_table`: one row per
beat, fixed columns); the text summary gives per signal and wave mean ± SD, the SE apart,
median [q1, q3] (the quartiles) and n over the valid beats, and tallies the invalid beats'
reasons; the cohort table (``--all-namespaces``) gives mean ± SE over the subjects' means.
Signals in :data:`~bcg_nodes.core.beat_table.SIGNAL_FIELDS` order in all of them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.cli.common import (
    EXIT_OK,
    EXIT_USAGE,
    Subparsers,
    bag_options,
    command,
    model_params,
    param_option,
)
from bcg_nodes.core.beat_table import DISPLAY_UNITS
from bcg_nodes.runtime import to_json

__all__ = ['print_summary', 'register']

_DIGITS = {'ms': 1, 'bpm': 1, 'µm': 3, 'mm/s²': 2, 'N': 3}
"""Decimals shown in the text tables, per display unit."""


def register(sub: Subparsers) -> None:
    """Add ``features``."""
    p = command(
        sub,
        'features',
        _features,
        'per-beat I/J/K (scale), J/K/L (wrist) and force waves '
        'of a bag, and their summary (the limb BCG is simulated when the bag has BP only)',
    )
    bag_options(p)
    p.add_argument(
        '--all-namespaces',
        action='store_true',
        help='every subject in the bag, and mean ± SE over subjects',
    )
    p.add_argument('--json', action='store_true', help='one JSON line per beat, then a summary')
    p.add_argument(
        '--csv',
        metavar='FILE',
        help="the per-beat table as CSV ('-': stdout, instead of the summary): one row per "
        'beat, each column named with its unit (e.g. heart_rate_bpm, scale_J_time_ms, '
        'wrist_J_amplitude_mm_s2)',
    )
    p.add_argument(
        '--overwrite', action='store_true', help='replace an existing --csv or figure FILE'
    )
    p.add_argument(
        '--png',
        metavar='FILE',
        help='the representative beat: mean ± SD of the valid beats, waves marked (with '
        "--all-namespaces one file per subject, FILE's stem + _SUBJECT)",
    )
    p.add_argument(
        '--recording-png',
        metavar='FILE',
        help='the whole recording: pressure, BCG, onsets, J waves, flagged spans, heart rate '
        '(per subject as --png)',
    )
    p.add_argument(
        '--measured',
        action='store_true',
        help='the measured BCG of the bag (/measured/*: an import or a measured-like '
        'recording): beats from ECG R peaks, BP feet or BCG J peaks, waves timed from them, '
        'and N-beat ensembles',
    )
    p.add_argument(
        '--reference',
        default='auto',
        choices=['auto', 'ecg_r', 'bp_onset', 'bcg_j'],
        help='--measured: the beat reference (default auto: ECG, else BP, else the BCG)',
    )
    p.add_argument(
        '--ensemble-beats',
        type=int,
        default=10,
        metavar='N',
        help='--measured: valid beats per gated ensemble average (default: %(default)s)',
    )
    param_option(p)


def _features(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import bag_features, namespaces
    from bcg_nodes.core.beat_table import beat_rows, table_csv
    from bcg_nodes.core.stats import summarise_beats, summarise_subjects

    if args.csv == '-' and args.json:
        print(
            'bcg features: --csv - and --json both want stdout; give --csv a FILE', file=sys.stderr
        )
        return EXIT_USAGE
    if args.csv and args.csv != '-':
        bm.check_file_output(args.csv, [args.bag], overwrite=args.overwrite)
    if args.measured:
        return _measured(args)
    figure_subjects = namespaces(args.bag) if args.all_namespaces else [args.namespace]
    for ns in figure_subjects:
        for path in _figure_paths(args, ns).values():
            bm.check_file_output(path, [args.bag], overwrite=args.overwrite)
    incomplete = bm.incomplete_reason(args.bag)
    if incomplete:
        print(
            f'bcg features: warning: {args.bag} is incomplete ({incomplete}); '
            'these features are of the part it holds, not of a whole record',
            file=sys.stderr,
        )
    if args.all_namespaces:
        subjects, rows = {}, []
        for ns in figure_subjects:
            feats = bag_features(args.bag, ns, model_params(args.param))
            _write_figures(args, ns, feats)
            records = feats.records
            subjects[ns or '/'] = summarise_beats(records)
            rows += beat_rows(records, ns or '/')
            print(f'{ns or "/"}: {subjects[ns or "/"]["valid_beats"]} valid beats', file=sys.stderr)
        cohort = summarise_subjects(subjects)
        if args.csv:
            _write_csv(args, table_csv(rows, subject=True), len(rows))
        if args.json:
            print(to_json({'subjects': subjects, 'cohort': cohort}))
        elif args.csv != '-':
            _print_cohort(args.bag, cohort)
        return EXIT_OK
    feats = bag_features(args.bag, args.namespace, model_params(args.param))
    summary = summarise_beats(feats.records)
    if args.csv:
        rows = beat_rows(feats.records, args.namespace or None)
        _write_csv(args, table_csv(rows, subject=bool(args.namespace)), len(rows))
    if args.json:
        for r in feats.records:
            print(to_json({'beat': bm.as_mapping(bm.to_message(bm.BEAT_FEATURES, r))}))
        print(
            to_json(
                {
                    'summary': summary,
                    'simulated': feats.simulated,
                    'complete': not incomplete,
                    'incomplete_reason': incomplete,
                    'sample_rate_hz': feats.sample_rate,
                    'flagged_spans': [
                        {
                            'start_s': s.start / feats.sample_rate,
                            'end_s': s.stop / feats.sample_rate,
                            'reason': s.reason,
                        }
                        for s in feats.spans
                    ],
                    'stream': {
                        'gaps': feats.stream.gaps,
                        'duplicate_chunks': feats.stream.duplicate_chunks,
                    },
                }
            )
        )
    elif args.csv != '-':
        print_summary(args.bag, feats, summary)
    _write_figures(args, args.namespace, feats)
    return EXIT_OK


def _measured(args: argparse.Namespace) -> int:
    """``bcg features BAG --measured``: the measured recording's beats, ensembles, summary."""
    from bcg_nodes.core.beat_table import beat_rows, table_csv
    from bcg_nodes.core.errors import ParameterError
    from bcg_nodes.core.stats import summarise_beats
    from bcg_nodes.measured_features import measured_features

    if args.all_namespaces or args.recording_png:
        flag = '--all-namespaces' if args.all_namespaces else '--recording-png'
        print(
            f'bcg features: {flag} is not for --measured (use --namespace, --png)', file=sys.stderr
        )
        return EXIT_USAGE
    if args.ensemble_beats < 1:
        raise ParameterError(f'--ensemble-beats {args.ensemble_beats}: give N >= 1')
    if args.png:
        bm.check_file_output(args.png, [args.bag], overwrite=args.overwrite)
    feats = measured_features(
        args.bag,
        args.namespace,
        reference=args.reference,
        ensemble_beats=args.ensemble_beats,
        body=model_params(args.param).body,
    )
    measured = [s for s in ('scale', 'wrist') if s in feats.streams]
    summary = summarise_beats(feats.beats)
    names = {'scale': 'scale_displacement', 'wrist': 'wrist_acceleration'}
    summary['signals'] = {
        k: v for k, v in summary['signals'].items() if k in {names[m] for m in measured}
    }
    say = sys.stderr if args.json or args.csv == '-' else sys.stdout
    for note in feats.notes:
        print(f'note: {note}', file=sys.stderr)
    if args.csv:
        rows = beat_rows(feats.beats, args.namespace or None)
        _write_csv(args, table_csv(rows, subject=bool(args.namespace)), len(rows))
    if args.json:
        for r in feats.beats:
            print(to_json({'beat': bm.as_mapping(bm.to_message(bm.BEAT_FEATURES, r))}))
        for e in feats.ensembles:
            print(to_json({'ensemble': bm.as_mapping(bm.to_message(bm.BEAT_FEATURES, e.record))}))
        print(
            to_json(
                {
                    'summary': summary,
                    'reference': feats.reference,
                    'reference_stream': feats.reference_stream,
                    'streams': sorted(feats.streams),
                    'ensembles': len(feats.ensembles),
                    'ensemble_beats': args.ensemble_beats,
                    'sample_rate_hz': feats.sample_rate,
                    'notes': feats.notes,
                    'flagged_spans': [
                        {
                            'start_s': s.start / feats.sample_rate,
                            'end_s': s.stop / feats.sample_rate,
                            'reason': s.reason,
                        }
                        for s in feats.spans
                    ],
                }
            )
        )
    elif args.csv != '-':
        source = (
            f'measured {", ".join(measured)}; beats on {feats.reference} '
            f'({feats.reference_stream}); {len(feats.ensembles)} ensembles of '
            f'{args.ensemble_beats} beats'
        )
        print_summary(args.bag, feats, summary, source)
        _print_ensembles(feats.ensembles, measured)
    if args.png:
        from bcg_nodes.core.errors import InputError
        from bcg_nodes.measured_plots import plot_measured

        try:
            png = plot_measured(
                feats.sample_rate,
                {k: feats.streams[k] for k in measured},
                feats.beats,
                args.png,
                spans=feats.spans,
                reference=feats.reference,
                title=f'{args.bag}: measured BCG, beats on {feats.reference}',
            )
        except InputError as e:
            print(f'bcg features: no figure: {e}', file=sys.stderr)
        else:
            print(f'wrote {png}', file=say)
    return EXIT_OK


def _print_ensembles(ensembles: list, signals: list[str]) -> None:
    """One line per ensemble: its beats and the waves of its mean (ms after the reference,
    display units)."""
    if not ensembles:
        return
    print('\nensembles (waves of the gated mean; time after the reference)')
    for e in ensembles:
        r = e.record
        parts = []
        for name in signals:
            sig = getattr(r, name)
            shown = DISPLAY_UNITS[sig.unit]
            waves = ' '.join(
                f'{w.label} {w.time_after_onset * 1e3:.1f} ms' if w.found else f'{w.label} -'
                for w in sig.waves
            )
            pairs = ' '.join(
                f'{p.from_label}-{p.to_label} {abs(p.amplitude) * shown.factor:.3g} {shown.label}'
                for p in sig.pairs
                if p.valid
            )
            parts.append(f'{name}: {waves}; {pairs}')
        state = '' if r.valid else f'  ({r.invalid_reason})'
        print(f'  #{r.beat_index:<3} {e.n_beats:>3} beats  ' + ' | '.join(parts) + state)


def _figure_paths(args: argparse.Namespace, namespace: str) -> dict[str, Path]:
    """The figures asked for one subject, by kind ('beat', 'recording'): the paths as given,
    or with ``--all-namespaces`` one file per subject (``STEM_SUBJECT.png``, the root
    namespace ``root``) - a file each rather than a grid, so every subject's figure is as
    legible as a single subject's and is drawn by the same function."""
    out = {}
    for kind, given in (('beat', args.png), ('recording', args.recording_png)):
        if given:
            path = Path(given)
            if args.all_namespaces:
                path = path.with_name(f'{path.stem}_{namespace.strip("/") or "root"}{path.suffix}')
            out[kind] = path
    return out


def _write_figures(args: argparse.Namespace, namespace: str, feats: Any) -> None:
    """Draw the figures asked for (:func:`_figure_paths`) of one subject's features: a
    'wrote FILE' line for each (stderr when stdout has JSON or CSV), or a line saying why
    not (stderr)."""
    from bcg_nodes.core.errors import InputError
    from bcg_nodes.plots import plot_beat, plot_recording, segments_from_streams
    from bcg_nodes.topics import FORCE, LIMB, namespaced

    paths = _figure_paths(args, namespace)
    if not paths:
        return
    say = sys.stderr if args.json or getattr(args, 'csv', None) == '-' else sys.stdout
    if feats.simulated:  # the model's run per pressure segment, matched to its stream indices
        segments = [
            (seg.first_sample_index, sim)
            for seg in feats.stream.segments
            for sim in feats.segments
            if sim.n_samples == seg.n_samples
            and np.array_equal(sim.p0, seg.signals['p0_inlet'], equal_nan=True)
        ]
    else:
        segments = segments_from_streams(
            feats.stream,
            bm.read_stream(args.bag, bm.FORCE_CHUNK, namespaced(namespace, FORCE)),
            bm.read_stream(args.bag, bm.LIMB_BCG_CHUNK, namespaced(namespace, LIMB)),
        )
    who = namespace.strip('/')
    for kind, path in paths.items():
        try:
            if kind == 'beat':
                png = plot_beat(segments, feats.records, path, subject=who, bag=args.bag)
            else:
                png = plot_recording(
                    segments, feats.records, path, feats.spans, subject=who, bag=args.bag
                )
        except InputError as e:  # nothing to draw: the features still stand
            print(f'bcg features: {who or args.bag}: no {kind} figure: {e}', file=sys.stderr)
        else:
            print(f'wrote {png}', file=say)


def _write_csv(args: argparse.Namespace, text: str, rows: int) -> None:
    """The per-beat table to ``--csv`` (stdout for '-'), by the output rule for files."""
    if args.csv == '-':
        sys.stdout.write(text)
        return
    path = bm.write_file_output(args.csv, text, overwrite=args.overwrite, inputs=[args.bag])
    print(f'wrote {path} ({rows} beats)', file=sys.stderr if args.json else sys.stdout)


def _num(value: float | None, digits: int) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _stat_row(label: str, d: dict, factor: float, unit: str) -> str:
    """One line of the subject table: ``label (unit)``, mean ± SD, SE, median [q1, q3], n of a
    :class:`~bcg_nodes.core.stats.Description` dict in SI units, shown times ``factor``."""
    k = _DIGITS[unit]

    def v(key: str) -> float | None:
        return None if d[key] is None else d[key] * factor

    spread = f'{_num(v("mean"), k):>9} ± {_num(v("sd"), k):<8}'
    quartiles = f'{_num(v("median"), k):>9} [{_num(v("q1"), k)}, {_num(v("q3"), k)}]'
    name = f'{label} ({unit})'
    return f'  {name:<22} {spread} {_num(v("se"), k):>8}  {quartiles:<27} {d["n"]:>4}'


def _print_reasons(tally: dict[str, int]) -> None:
    if tally:
        print('invalid beats, by reason (a beat with several reasons counts under each):')
        for reason, count in tally.items():
            print(f'  {count:>5}  {reason}')


def _print_cohort(bag: Path, cohort: dict) -> None:
    n = cohort['subjects']
    print(f'bag: {bag}, {n} subjects; each value: mean ± SE over subjects of the subject means')
    hr = cohort['heart_rate_bpm']
    hr_text = f'{_num(hr["mean"], 1)} ± {_num(hr["se"], 1)} bpm'
    print(f'heart rate: {hr_text} (mean ± SE, {hr["n"]} subjects)')
    _print_reasons(cohort['invalid_reasons'])
    for name, sig in cohort['signals'].items():
        shown = DISPLAY_UNITS[sig['unit']]
        present = ', '.join(f'{k} {v["present_in"]}/{n}' for k, v in sig['waves'].items())
        print(f'\n{name} (waves present in: {present})')
        amp = f'|amplitude| ({shown.label})'
        print(f'  {"pair":<5} {"interval (ms)":>16} {amp:>22}  subjects')
        # the "±" of each header over the "±" of its column's values
        print(f'  {"":<5} {"mean":>9} ± {"SE":<4} {"mean":>14} ± SE')
        for key, pair in sig['pairs'].items():
            iv, am = pair['interval_s'], pair['amplitude']
            if not iv['n']:
                continue
            print(
                f'  {key:<5} {iv["mean"] * 1e3:>9.1f} ± {(iv["se"] or 0) * 1e3:<4.1f}'
                f' {abs(am["mean"]) * shown.factor:>14.3f} ± {(am["se"] or 0) * shown.factor:<5.3f}'
                f'  {iv["n"]}'
            )


def print_summary(bag: Path, feats: Any, summary: dict, source: str = '') -> None:
    """The table of one subject's beats: ``feats`` has ``simulated``, ``sample_rate`` (Hz)
    and the flagged ``spans``; ``summary`` is :func:`~bcg_nodes.core.stats.summarise_beats`'s.

    Per signal (in ``summary``'s order, :data:`~bcg_nodes.core.beat_table.SIGNAL_FIELDS`):
    each wave's time after the onset and amplitude, then each pair's interval and
    amplitude (signed: to-wave minus from-wave), as mean ± SD, SE, median [q1, q3] and n
    over the valid beats that have them; then the invalid beats' reasons, counted."""
    source = source or ('limb BCG simulated from BP' if feats.simulated else 'recorded BCG')
    print(f'bag: {bag}  ({source}, {feats.sample_rate:g} Hz)')
    print(f'beats: {summary["beats"]} ({summary["valid_beats"]} valid)')
    _print_reasons(summary.get('invalid_reasons', {}))
    for span in feats.spans:
        print(
            f'flagged: {span.start / feats.sample_rate:8.2f}-{span.stop / feats.sample_rate:8.2f}'
            f' s  {span.reason}'
        )
    print(f'\n  {"over the valid beats":<22} {"mean ± SD":^20} {"SE":>8}  ', end='')
    print(f'{"median [q1, q3]":<27} {"n":>4}')
    print(_stat_row('heart rate', summary['heart_rate_bpm'], 1.0, 'bpm'))
    for name, sig in summary['signals'].items():
        shown = DISPLAY_UNITS[sig['unit']]
        presence = ', '.join(f'{k} {v["presence"]:.0%}' for k, v in sig['waves'].items())
        print(f'\n{name} (waves present: {presence})')
        for label, wave in sig['waves'].items():
            print(_stat_row(f'{label} time', wave['time_s'], 1e3, 'ms'))
        for label, wave in sig['waves'].items():
            print(_stat_row(f'{label} amplitude', wave['amplitude'], shown.factor, shown.label))
        for key, pair in sig['pairs'].items():
            print(_stat_row(f'{key} interval', pair['interval_s'], 1e3, 'ms'))
        for key, pair in sig['pairs'].items():
            print(_stat_row(f'{key} amplitude', pair['amplitude'], shown.factor, shown.label))
