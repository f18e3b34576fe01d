"""``bcg features``: the per-beat waves of a bag and their summary, and the summary tables
(also printed by ``bcg replay``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.cli.common import EXIT_OK, Subparsers, command, model_params, param_option
from bcg_nodes.runtime import to_json

__all__ = ['print_summary', 'register']

_TABLE_UNITS = {'m': (1e6, 'µm'), 'm/s^2': (1e3, 'mm/s²'), 'N': (1.0, 'N')}
"""SI unit of a signal -> (factor, unit) of the tables."""


def register(sub: Subparsers) -> None:
    """Add ``features``."""
    p = command(
        sub,
        'features',
        _features,
        'per-beat I/J/K (scale), J/K/L (wrist) and force waves '
        'of a bag, and their summary (the limb BCG is simulated when the bag has BP only)',
    )
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--namespace', default='', help='subject namespace, e.g. subject_03')
    p.add_argument(
        '--all-namespaces',
        action='store_true',
        help='every subject in the bag, and mean ± SE over subjects',
    )
    p.add_argument('--json', action='store_true', help='one JSON line per beat, then a summary')
    p.add_argument('--png', help='draw the first valid beat with its waves marked')
    param_option(p)


def _features(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import bag_features, namespaces
    from bcg_nodes.core.stats import summarise_beats, summarise_subjects
    from bcg_nodes.plots import plot_beat

    if args.png:
        bm.check_file_output(args.png, [args.bag])
    incomplete = bm.incomplete_reason(args.bag)
    if incomplete:
        print(
            f'bcg features: warning: {args.bag} is incomplete ({incomplete}); '
            'these features are of the part it holds, not of a whole record',
            file=sys.stderr,
        )
    if args.all_namespaces:
        subjects = {}
        for ns in namespaces(args.bag):
            subjects[ns or '/'] = summarise_beats(
                bag_features(args.bag, ns, model_params(args.param)).records
            )
            print(f'{ns or "/"}: {subjects[ns or "/"]["valid_beats"]} valid beats', file=sys.stderr)
        cohort = summarise_subjects(subjects)
        if args.json:
            print(to_json({'subjects': subjects, 'cohort': cohort}))
        else:
            _print_cohort(args.bag, cohort)
        return EXIT_OK
    feats = bag_features(args.bag, args.namespace, model_params(args.param))
    summary = summarise_beats(feats.records)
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
    else:
        print_summary(args.bag, feats, summary)
    if args.png:
        beat = next((r for r in feats.records if r.valid), None)
        if beat is None or not feats.segments:
            print('no valid simulated beat to draw', file=sys.stderr)
        else:
            sim = feats.segments[0]
            first = feats.stream.segments[0].first_sample_index
            onset = beat.onset_time * feats.sample_rate - first
            png = plot_beat(
                sim,
                onset,
                onset + beat.duration * feats.sample_rate,
                args.png,
                record=beat,
                title=f'{args.bag}: beat {beat.beat_index}',
            )
            print(f'wrote {png}', file=sys.stderr if args.json else sys.stdout)
    return EXIT_OK


def _print_cohort(bag: Path, cohort: dict) -> None:
    print(
        f"bag: {bag}, {cohort['subjects']} subjects: mean ± SE over subjects of each subject's mean"
    )
    for name, sig in cohort['signals'].items():
        scale, unit = _TABLE_UNITS[sig['unit']]
        present = ', '.join(
            f'{k} {v["present_in"]}/{cohort["subjects"]}' for k, v in sig['waves'].items()
        )
        print(f'\n{name} (waves present in: {present})')
        print(f'  {"pair":<5} {"interval (ms)":>16} {"|amplitude| (" + unit + ")":>22}  subjects')
        for key, pair in sig['pairs'].items():
            iv, am = pair['interval_s'], pair['amplitude']
            if not iv['n']:
                continue
            print(
                f'  {key:<5} {iv["mean"] * 1e3:>9.1f} ± {(iv["se"] or 0) * 1e3:<4.1f}'
                f' {abs(am["mean"]) * scale:>14.3f} ± {(am["se"] or 0) * scale:<5.3f}  {iv["n"]}'
            )


def print_summary(bag: Path, feats: Any, summary: dict, source: str = '') -> None:
    """The table of one subject's beats: ``feats`` has ``simulated``, ``sample_rate`` (Hz)
    and the flagged ``spans``; ``summary`` is :func:`~bcg_nodes.core.stats.summarise_beats`'s."""
    source = source or ('limb BCG simulated from BP' if feats.simulated else 'recorded BCG')
    print(f'bag: {bag}  ({source}, {feats.sample_rate:g} Hz)')
    print(
        f'beats: {summary["beats"]} ({summary["valid_beats"]} valid), heart rate '
        f'{summary["heart_rate_bpm"]["mean"] or float("nan"):.1f} bpm'
    )
    for span in feats.spans:
        print(
            f'flagged: {span.start / feats.sample_rate:8.2f}-{span.stop / feats.sample_rate:8.2f}'
            f' s  {span.reason}'
        )
    for name, sig in summary['signals'].items():
        scale, unit = _TABLE_UNITS[sig['unit']]
        presence = ', '.join(f'{k} {v["presence"]:.0%}' for k, v in sig['waves'].items())
        print(f'\n{name} (waves present: {presence})')
        print(f'  {"pair":<5} {"interval (ms)":>16} {"|amplitude| (" + unit + ")":>22}  beats')
        for key, pair in sig['pairs'].items():
            iv, am = pair['interval_s'], pair['amplitude']
            if not iv['n']:
                print(f'  {key:<5} {"-":>16} {"-":>22}  0')
                continue
            se_iv = (iv['se'] or 0) * 1e3
            se_am = (am['se'] or 0) * scale
            print(
                f'  {key:<5} {iv["mean"] * 1e3:>9.1f} ± {se_iv:<4.1f}'
                f' {abs(am["mean"]) * scale:>14.3f} ± {se_am:<5.3f}  {iv["n"]}'
            )
