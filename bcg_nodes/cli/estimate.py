"""``bcg estimate``: blood-pressure features from the limb BCG (issue 17).

Forms::

    bcg estimate BAG [--estimator ridge|model] [--sensor scale|wrist|both] [--measured]
                 [--namespace NS] [--reading 't=30,sbp=120,dbp=80,unit=mmHg' ...]
                 [--model FILE] [--body-prior table1|marginalise] [--json] [--csv FILE|-]
                 [--png FILE] [--overwrite]
    bcg estimate simulate ...     a simulated cohort (.npz)    (bcg_nodes.cli.estimate_data)
    bcg estimate train ...        the ridge estimator (.json)  (bcg_nodes.cli.estimate_data)
    bcg estimate evaluate [--train DATASET.npz] [--test NAME=DATASET.npz ...] [--model FILE]
                 [--estimators ridge,model] [--model-subjects N] [--mimic] [--quick]
                 [--out DIR] [--overwrite] [--json]

``bcg estimate BAG``: the bag's beats -- the model's waves of its BP, exactly as ``bcg
features BAG`` computes them (:func:`bcg_nodes.bags.bag_features`), or with ``--measured``
the measured BCG's beats as ``bcg features --measured`` gives them
(:func:`bcg_nodes.measured_features.measured_features`) -- through
:func:`bcg_nodes.core.bp_estimator.estimate_beats`, the estimator the ``bp_estimator`` node
runs: a table per beat and the summary (PWV m/s, PTT ms, PP mmHg, PPA, and DBP / MBP / SBP
mmHg once a ``--reading`` calibrates them; valid counts and the invalid beats' reasons; the
calibration in force). ``--json``: one ``{"estimate": ...}`` line per beat (SI), then the
summary line. The first word after ``estimate`` is the BAG unless it is one of the
subcommand words (a bag named like one: ``./simulate``).

``bcg estimate evaluate``: the estimators on held-out subjects (the core:
:mod:`bcg_nodes.core.bp_evaluation`; figures :mod:`bcg_nodes.bp_plots`). Training: the
ridge models trained here on ``--train`` (without ``--test``: ``--train`` split by subject,
a quarter held out), else ``--model FILE``, else the shipped model. A test set sharing a
subject with the training set is refused. ``--quick``: small cohorts simulated on the fly
and a small beat library (a fresh clone, under 2 minutes). ``--mimic``: also the real MIMIC
arterial-pressure record of ``tests/data/physionet`` through the model at several bodies and
PWVs (real-BP-driven beats). Writes ``eval-bp.json``, ``eval-bp.txt`` and the Bland-Altman
figures ``eval-bp-ba-ESTIMATOR-MODE.png`` (PWV and PP panels by sensor; ``eval-bp-mimic-...``
for the MIMIC beats) into ``--out`` (default ``bench/results``), each file by the overwrite
rule; progress on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.cli import estimate_data
from bcg_nodes.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, command
from bcg_nodes.runtime import to_json

__all__ = ['register']

BAG_FORM = 'BAG'
"""The name under which the ``bcg estimate BAG`` form is registered beside the words."""
WORDS = ('simulate', 'train', 'evaluate')
ROOT = Path(__file__).resolve().parents[2]
MIMIC_RECORD = ROOT / 'tests' / 'data' / 'physionet' / '3975656_0015'
"""The shipped MIMIC-III record (radial ABP, 300 s at 125 Hz; tests/data/README.md)."""
MIMIC_PWVS = (6.0, 8.0, 10.0)
"""Aortic PWVs (m/s) of the trees that make the record aortic, one per MIMIC person in turn."""
OUT_FILES = ('eval-bp.json', 'eval-bp.txt')
MIMIC_TRACE = 'eval-bp-mimic-trace.png'
"""The MIMIC person 0's PP and SBP, true beat by beat and estimated (ridge, one reading)."""


class _BagOrWord(argparse._SubParsersAction):
    """Subcommand words, where any other first word is the BAG of ``bcg estimate BAG``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        if values and (values[0] not in WORDS):
            values = [BAG_FORM, *values]
        super().__call__(parser, namespace, values, option_string)


class _AnyWord(dict):
    """The subparsers' choices: the registered words, and any word not an option (a BAG)."""

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and (dict.__contains__(self, key) or not key.startswith('-'))


def register(sub: Subparsers) -> None:
    """Add ``estimate`` and its forms."""
    p = command(
        sub,
        'estimate',
        _usage,
        'BP features (PWV, PTT, PP, PPA; DBP/MBP/SBP after a calibration) from the limb BCG: '
        'of a bag (bcg estimate BAG), and simulate / train / evaluate the estimators',
    )
    words = p.add_subparsers(
        dest='estimate_form',
        required=True,
        metavar='BAG|simulate|train|evaluate',
        action=_BagOrWord,
    )
    bag = words.add_parser(
        BAG_FORM,
        prog='bcg estimate',
        help='the per-beat BP features of a bag (the model on its BP, or --measured)',
        description='the per-beat BP features of a bag through the bp_estimator core '
        '(the node path): table per beat and summary',
    )
    _bag_arguments(bag)
    bag.set_defaults(run=_estimate_bag)
    for name, help_, add, run in (
        (
            'simulate',
            estimate_data.SIMULATE_HELP,
            estimate_data.add_simulate_arguments,
            estimate_data.run_simulate,
        ),
        (
            'train',
            estimate_data.TRAIN_HELP,
            estimate_data.add_train_arguments,
            estimate_data.run_train,
        ),
    ):
        q = words.add_parser(name, help=help_, description=help_)
        add(q)
        q.set_defaults(run=run)
    ev = words.add_parser(
        'evaluate',
        help='the estimators on held-out simulated subjects (and real-BP-driven beats): '
        'r, MAE, bias ± SD, trend r, per mode, sensor and noise level; report and figures',
        description='the estimators on held-out simulated subjects (and real-BP-driven '
        'beats): r, MAE, bias ± SD, trend r, per mode, sensor and noise level',
    )
    _evaluate_arguments(ev)
    ev.set_defaults(run=_evaluate)
    words._name_parser_map = _AnyWord(words._name_parser_map)  # every form registered
    words.choices = words._name_parser_map


def _usage(args: argparse.Namespace) -> int:  # pragma: no cover - argparse requires a form
    print('bcg estimate: give a BAG or one of simulate, train, evaluate', file=sys.stderr)
    return EXIT_USAGE


# --- bcg estimate BAG ---------------------------------------------------------------------


def _bag_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', type=Path, metavar='BAG', help='rosbag2 bag directory or .mcap file')
    p.add_argument(
        '--namespace',
        default='',
        metavar='NS',
        help='subject namespace: its topics under /NS, e.g. subject_03',
    )
    p.add_argument(
        '--estimator',
        choices=('ridge', 'model'),
        default='ridge',
        help='ridge: the trained data-driven estimator (per beat); model: the forward model '
        'inverted over the last 10 valid beats (slower; builds its beat library first, '
        'tens of s) (default: %(default)s)',
    )
    p.add_argument(
        '--sensor',
        choices=('scale', 'wrist', 'both'),
        default='wrist',
        help="whose waves (default: %(default)s, the node's default)",
    )
    p.add_argument(
        '--measured',
        action='store_true',
        help='the measured BCG of the bag (/measured/*), beats as bcg features --measured '
        'gives them, instead of the model on its BP',
    )
    p.add_argument(
        '--reading',
        action='append',
        default=[],
        metavar='TEXT',
        help="a calibration reading, e.g. 't=30,sbp=120,dbp=80,unit=mmHg' or 't=30,pwv=7.5' "
        '(time on the beats clock, s; repeatable): offset / ratio from one, offset + scale '
        'from two or more',
    )
    p.add_argument(
        '--model',
        type=Path,
        metavar='FILE',
        help='ridge: the trained bundles (bcg estimate train; default the shipped model)',
    )
    p.add_argument(
        '--param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='model: a body parameter of the person in SI units, e.g. the values bcg fit '
        'gives (k5=900e3, c14=1.2e3; repeatable): the body taken as known (or the centre of '
        'the marginalised draws) instead of Table 1',
    )
    p.add_argument(
        '--body-prior',
        choices=('table1', 'marginalise'),
        default='table1',
        help='model: the body taken as Table 1, or unknown and marginalised (default: %(default)s)',
    )
    p.add_argument('--json', action='store_true', help='one JSON line per beat, then a summary')
    p.add_argument(
        '--csv',
        metavar='FILE',
        help="the per-beat table as CSV ('-': stdout, instead of the summary); columns named "
        'with their display unit (pwv_m_s, ptt_ms, pp_mmhg, ...)',
    )
    p.add_argument('--png', metavar='FILE', help='the estimates over time, readings marked')
    p.add_argument(
        '--overwrite', action='store_true', help='replace an existing --csv or --png FILE'
    )


_COLUMNS = (
    ('pwv', 'pwv_m_s', 'm/s', 1.0),
    ('ptt', 'ptt_ms', 'ms', 1e3),
    ('pp', 'pp_mmhg', 'mmHg', None),
    ('ppa', 'ppa', '', 1.0),
    ('dbp', 'dbp_mmhg', 'mmHg', None),
    ('mbp', 'mbp_mmhg', 'mmHg', None),
    ('sbp', 'sbp_mmhg', 'mmHg', None),
)
"""Estimate, CSV column, display unit, factor from SI (None: Pa -> mmHg)."""


def _display(value: float, factor: float | None) -> float:
    from bcg_nodes.core.units import pa_to_mmhg

    return float(pa_to_mmhg(value)) if factor is None else value * factor


def _beats(args: argparse.Namespace) -> tuple[list, str]:
    """The bag's beats (BeatRecords) and what they are, as ``bcg features`` computes them."""
    if args.measured:
        from bcg_nodes.measured_features import measured_features

        feats = measured_features(args.bag, args.namespace)
        for note in feats.notes:
            print(f'note: {note}', file=sys.stderr)
        return list(feats.beats), f'measured BCG, beats on {feats.reference}'
    from bcg_nodes.bags import bag_features
    from bcg_nodes.core.pipeline import ModelParams

    feats = bag_features(args.bag, args.namespace, ModelParams())
    return list(feats.records), (
        'limb BCG simulated from BP' if feats.simulated else 'recorded BCG'
    )


def _estimate_bag(args: argparse.Namespace) -> int:
    from bcg_nodes.core import bp_estimator as be
    from bcg_nodes.core.errors import ParameterError

    if args.csv == '-' and args.json:
        print(
            'bcg estimate: --csv - and --json both want stdout; give --csv a FILE', file=sys.stderr
        )
        return EXIT_USAGE
    if args.model is not None and args.estimator != 'ridge':
        print("bcg estimate: --model is the ridge estimator's (--estimator ridge)", file=sys.stderr)
        return EXIT_USAGE
    if args.param and args.estimator != 'model':
        print(
            "bcg estimate: --param (the person's body) is the model-based estimator's "
            '(--estimator model)',
            file=sys.stderr,
        )
        return EXIT_USAGE
    for path in (args.csv if args.csv != '-' else None, args.png):
        if path:
            bm.check_file_output(path, [args.bag], overwrite=args.overwrite)
    readings = [be.parse_reading(text) for text in args.reading]
    records, source = _beats(args)
    kwargs: dict[str, Any] = {'estimator': args.estimator, 'sensor': args.sensor}
    if args.estimator == 'ridge':
        bundles = be.load_bundles(args.model)
        if args.sensor not in bundles:
            raise ParameterError(
                f'--sensor {args.sensor}: the model has bundles for {", ".join(sorted(bundles))}'
            )
        kwargs['bundle'] = bundles[args.sensor]
    else:
        from bcg_nodes.cli.common import model_params

        kwargs['body_prior'] = args.body_prior
        if args.param:
            kwargs['body'] = model_params(args.param).body
        print('estimate: building the beat library (tens of s)...', file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    estimator = be.BpEstimator(readings=readings, **kwargs)
    estimates = estimator.update(records)
    estimator.finish()
    seconds = time.perf_counter() - t0
    cols = be.as_arrays(estimates)
    summary = _bag_summary(estimates, cols, estimator, source, seconds)
    say = sys.stderr if args.json or args.csv == '-' else sys.stdout
    for line in estimator.reading_errors:
        print(f'bcg estimate: warning: {line}', file=sys.stderr)
    if args.csv:
        _write_csv(args, cols)
    if args.json:
        for e in estimates:
            print(to_json({'estimate': _estimate_dict(e)}))
        print(to_json({'summary': summary}))
    elif args.csv != '-':
        _print_bag(args.bag, estimates, summary)
    if args.png:
        from bcg_nodes.bp_plots import plot_estimates
        from bcg_nodes.core.errors import InputError

        try:
            png = plot_estimates(
                cols,
                args.png,
                readings=[r.time_s for r in readings],
                title=f'{args.bag}: {args.estimator} / {args.sensor} ({source})',
            )
        except InputError as e:
            print(f'bcg estimate: no figure: {e}', file=sys.stderr)
        else:
            print(f'wrote {png}', file=say)
    return EXIT_OK


def _estimate_dict(e: Any) -> dict[str, Any]:
    """One BpEstimate as JSON (SI; None for NaN)."""
    import dataclasses

    return dataclasses.asdict(e)


def _bag_summary(
    estimates: list, cols: dict, estimator: Any, source: str, seconds: float
) -> dict[str, Any]:
    """Per estimate: valid and calibrated counts, mean / SD (SI), invalid reasons."""
    from collections import Counter

    import numpy as np

    out: dict[str, Any] = {
        'source': source,
        'estimator': estimator.estimator,
        'sensor': estimator.sensor,
        'beats': len(estimates),
        'valid_beats': int(cols['valid'].sum()),
        'invalid_reasons': dict(Counter(e.invalid_reason for e in estimates if not e.valid)),
        'calibration': {
            k: {'offset': o, 'scale': s, 'readings': n}
            for k, (o, s, n) in estimator.calibration.items()
        },
        'reading_errors': list(estimator.reading_errors),
        'seconds': seconds,
        'estimates': {},
    }
    for name, *_ in _COLUMNS:
        ok = cols[f'{name}_valid']
        v = cols[name][ok]
        reasons = Counter(getattr(e, name).reason for e in estimates if not getattr(e, name).valid)
        out['estimates'][name] = {
            'unit': estimator_unit(name),
            'valid': int(ok.sum()),
            'calibrated': int((ok & cols[f'{name}_calibrated']).sum()),
            'mean': float(np.mean(v)) if v.size else None,
            'sd': float(np.std(v, ddof=1)) if v.size > 1 else None,
            'invalid_reasons': dict(reasons.most_common(5)),
        }
    return out


def estimator_unit(name: str) -> str:
    from bcg_nodes.core.bp_estimator import ESTIMATES

    return ESTIMATES[name]


def _print_bag(bag: Path, estimates: list, summary: dict) -> None:
    print(
        f'bag: {bag}  ({summary["source"]}; {summary["estimator"]} estimator, '
        f'{summary["sensor"]} sensor)'
    )
    print(f'beats: {summary["beats"]} ({summary["valid_beats"]} valid)')
    head = ' '.join(f'{c:>9}' for _, c, _, _ in _COLUMNS)
    print(f'\n  {"beat":>5} {"t (s)":>8} {head}  note')
    for e in estimates:
        cells = []
        for name, _, _, factor in _COLUMNS:
            v = getattr(e, name)
            cell = f'{_display(v.value, factor):.2f}' if v.valid else '-'
            cells.append(f'{cell + ("*" if v.valid and v.calibrated else ""):>9}')
        print(f'  {e.beat_index:>5} {e.onset_time:>8.2f} {" ".join(cells)}  {e.invalid_reason}')
    print('  (* calibrated)')
    print(f'\n  {"estimate":<16} {"valid":>6} {"calibrated":>10} {"mean ± SD":>20}')
    for name, _, unit, factor in _COLUMNS:
        s = summary['estimates'][name]
        spread = '-'
        if s['mean'] is not None:
            sd = '' if s['sd'] is None else f' ± {_display(s["sd"], factor):.2f}'
            spread = f'{_display(s["mean"], factor):.2f}{sd}'
        label = f'{name.upper()} ({unit})' if unit else name.upper()
        print(f'  {label:<16} {s["valid"]:>6} {s["calibrated"]:>10} {spread:>20}')
        for why, k in s['invalid_reasons'].items():
            print(f'  {"":<16} {k:>6} invalid: {why}')
    for k, c in summary['calibration'].items():
        print(
            f'calibration {k}: offset {c["offset"]:.4g}, scale {c["scale"]:.4g} '
            f'({c["readings"]} readings, SI units)'
        )


def _write_csv(args: argparse.Namespace, cols: dict) -> None:
    import math

    header = ['beat_index', 'onset_time_s', 'valid', 'heart_rate_bpm']
    for name, column, _, _ in _COLUMNS:  # e.g. pwv_m_s, pwv_sd_m_s, pwv_valid, ...
        sd = f'{name}_sd{column[len(name) :]}'
        header += [column, sd, f'{name}_valid', f'{name}_calibrated']
    lines = [','.join(header)]
    for i in range(cols['beat_index'].size):
        row = [
            str(int(cols['beat_index'][i])),
            f'{cols["onset_time"][i]:.6f}',
            str(int(cols['valid'][i])),
            f'{cols["heart_rate_bpm"][i]:.3f}',
        ]
        for name, _, _, factor in _COLUMNS:
            for key in (name, f'{name}_sd'):
                v = float(cols[key][i])
                row.append('' if not math.isfinite(v) else f'{_display(v, factor):.6g}')
            row += [str(int(cols[f'{name}_valid'][i])), str(int(cols[f'{name}_calibrated'][i]))]
        lines.append(','.join(row))
    text = '\n'.join(lines) + '\n'
    if args.csv == '-':
        sys.stdout.write(text)
        return
    path = bm.write_file_output(args.csv, text, overwrite=args.overwrite, inputs=[args.bag])
    print(f'wrote {path} ({len(lines) - 1} beats)', file=sys.stderr if args.json else sys.stdout)


# --- bcg estimate evaluate ----------------------------------------------------------------


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        '--train',
        type=Path,
        metavar='DATASET.npz',
        help='train the ridge estimators on this cohort (bcg estimate simulate); without '
        '--test, a quarter of its subjects are held out for the evaluation instead',
    )
    p.add_argument(
        '--test',
        action='append',
        default=[],
        metavar='NAME=DATASET.npz',
        help='a held-out cohort, e.g. moderate=eval_moderate.npz (repeatable: one per noise '
        'level; NAME defaults to the file stem)',
    )
    p.add_argument(
        '--model',
        type=Path,
        metavar='FILE',
        help='the trained ridge bundles to evaluate (bcg estimate train; default the shipped '
        'model; not with --train)',
    )
    p.add_argument(
        '--estimators',
        default='ridge,model',
        metavar='NAME,...',
        help='ridge, model or both (default: %(default)s)',
    )
    p.add_argument(
        '--model-subjects',
        type=int,
        default=10,
        metavar='N',
        help='the model-based estimator (slower) runs on the first N held-out subjects of '
        'each test set (default: %(default)s)',
    )
    p.add_argument(
        '--mimic',
        action='store_true',
        help='also the real MIMIC arterial-pressure record through the model at several '
        'bodies and PWVs, plus noise (real-BP-driven beats)',
    )
    p.add_argument(
        '--quick',
        action='store_true',
        help='small cohorts simulated on the fly and a small beat library (< 2 min)',
    )
    p.add_argument(
        '--seed', type=int, default=0, metavar='S', help='the split / body draws seed (default 0)'
    )
    p.add_argument(
        '--out',
        type=Path,
        default=ROOT / 'bench' / 'results',
        metavar='DIR',
        help='where eval-bp.json, eval-bp.txt and the figures go (default: bench/results)',
    )
    p.add_argument(
        '--overwrite',
        action='store_true',
        help="replace this command's existing files in --out (only those)",
    )
    p.add_argument('--json', action='store_true', help='print the report as JSON on stdout')


def _say(msg: str) -> None:
    print(f'evaluate: {msg}', file=sys.stderr, flush=True)


def _tests(args: argparse.Namespace) -> dict[str, Path]:
    from bcg_nodes.core.errors import ParameterError

    out: dict[str, Path] = {}
    for text in args.test:
        name, sep, path = text.partition('=')
        if not sep:
            name, path = Path(text).stem, text
        if not name or not path:
            raise ParameterError(f'--test {text!r}: give NAME=DATASET.npz')
        if name in out:
            raise ParameterError(f'--test {name}: given twice')
        out[name] = Path(path)
    return out


def _evaluate(args: argparse.Namespace) -> int:
    from bcg_nodes.core import bp_estimator as be
    from bcg_nodes.core import bp_evaluation as ev
    from bcg_nodes.core.bp_dataset import BpDataset
    from bcg_nodes.core.errors import ParameterError

    estimators = tuple(x.strip() for x in args.estimators.split(',') if x.strip())
    bad = [x for x in estimators if x not in be.ESTIMATORS]
    if bad or not estimators:
        print(
            f'bcg estimate evaluate: --estimators {args.estimators}: choose from ridge, model',
            file=sys.stderr,
        )
        return EXIT_USAGE
    if args.quick and (args.train or args.test):
        print(
            'bcg estimate evaluate: --quick simulates its own cohorts: not with --train / --test',
            file=sys.stderr,
        )
        return EXIT_USAGE
    if args.train and args.model:
        print(
            'bcg estimate evaluate: --train trains the ridge models here; --model loads '
            'trained ones: give one of them',
            file=sys.stderr,
        )
        return EXIT_USAGE
    if not (args.quick or args.train or args.test):
        print(
            'bcg estimate evaluate: give --test NAME=DATASET.npz (and --train or --model), '
            '--train alone (a held-out split), or --quick',
            file=sys.stderr,
        )
        return EXIT_USAGE
    if args.model_subjects < 1:
        raise ParameterError(f'--model-subjects {args.model_subjects}: give N >= 1')
    tests_given = _tests(args)
    test_ds = {name: BpDataset.load(path) for name, path in tests_given.items()}  # readable?
    if args.model is not None:
        be.load_bundles(args.model)
    inputs = [p for p in (args.train, args.model, *tests_given.values()) if p is not None]
    pngs = [
        args.out / f'eval-bp{pre}-ba-{est}-{mode}.png'
        for pre in ('', *(('-mimic',) if args.mimic else ()))
        for est in estimators
        for mode in ev.MODES
    ]
    if args.mimic and 'ridge' in estimators:
        pngs.append(args.out / MIMIC_TRACE)
    for path in [args.out / f for f in OUT_FILES] + pngs:
        bm.check_file_output(path, inputs, overwrite=args.overwrite)
    t_start = time.perf_counter()
    setup: dict[str, Any] = {'quick': bool(args.quick), 'estimators': ','.join(estimators)}
    training: dict[str, Any] = {}
    train_ds = None
    if args.quick:
        _say('simulating the quick cohorts (8 training, 3 + 3 test subjects)...')
        t0 = time.perf_counter()
        train_ds, test_ds = ev.quick_cohorts(rng=args.seed + 17)
        n_sim = len(train_ds.draws) + sum(len(d.draws) for d in test_ds.values())
        sim_s = time.perf_counter() - t0
        setup['simulation'] = f'{n_sim} subjects in {sim_s:.1f} s ({n_sim / sim_s:.2f} subjects/s)'
    else:
        if args.train:
            _say(f'loading {args.train}...')
            train_ds = BpDataset.load(args.train)
            if not test_ds:
                train_ds, held = train_ds.split(0.25, rng=args.seed)
                test_ds = {'held-out split': held}
                setup['split'] = (
                    f'{args.train.name}: {len(train_ds.draws)} subjects to train, '
                    f'{len(held.draws)} held out'
                )
    tests = {name: ev.Beats.from_dataset(ds) for name, ds in test_ds.items()}
    bundles = None
    if 'ridge' in estimators:
        if train_ds is not None:
            _say(f'training the ridge estimators on {len(train_ds.draws)} subjects...')
            bundles = {s: be.train_ridge(train_ds, s, rng=args.seed) for s in be.SENSORS}
            training = {'subjects': len(train_ds.draws), 'beats': train_ds.n_beats}
            if args.train:
                training['dataset'] = args.train.name
            training.update(_cohort(train_ds.spec))
        else:
            bundles = be.load_bundles(args.model)
            first = next(iter(bundles.values()))
            shipped = 'shipped (bcg_nodes/models/bp_ridge.json)'
            training = {
                'model': str(args.model) if args.model else shipped,
                'subjects': first.training.get('n_subjects'),
                'dataset': first.training.get('dataset'),
                'cohort': first.training.get('cohort'),
            }
        setup['training'] = training
    for name, beats in tests.items():
        ev.check_held_out(train_ds, beats, name, training=None if train_ds else training)
    model_tests = None
    n_draws = 24
    library = None
    if 'model' in estimators:
        t0 = time.perf_counter()
        _say('building the beat library' + (' (quick)' if args.quick else ' (~70 s)') + '...')
        library = ev.quick_library() if args.quick else ev.full_library()
        setup['library'] = _describe_library(library, time.perf_counter() - t0)
    if args.quick:
        n_draws = 12
        model_tests = ['moderate']
        args.model_subjects = min(args.model_subjects, 2)
    setup['model'] = (
        f'bp_inversion, body marginalised over {n_draws} draws ±20 %, ensembles of 10 beats, '
        f'first {args.model_subjects} held-out subjects per test set'
    )
    pairs: dict[str, Any] = {}
    result = ev.evaluate(
        tests,
        bundles=bundles,
        library=library,
        estimators=estimators,
        model_subjects=args.model_subjects,
        model_tests=model_tests,
        n_draws=n_draws,
        rng=args.seed,
        progress=_say,
        pairs=pairs,
    )
    target_test = next((n for n in tests if 'moderate' in n), next(iter(tests)))
    _say('identifiability (its own beat library, ~10 s)...')
    ident = ev.identifiability_table(ev.identifiability_library(), n_draws=8 if args.quick else 24)
    report: dict[str, Any] = {
        'setup': setup,
        'evaluation': result,
        'identifiability': ident,
        'target_test': target_test,
        'targets': ev.check_targets(result, target_test),
        'literature': list(ev.LITERATURE),
        'mimic': None,
    }
    mimic_pairs: dict[str, Any] = {}
    if args.mimic:
        _say(f'MIMIC: {MIMIC_RECORD.name} through the model at {len(MIMIC_PWVS) * 2} bodies...')
        mimic = _mimic_beats(args.seed)
        report['mimic'] = ev.evaluate(
            {'MIMIC real BP (moderate-SNR white noise)': mimic},
            bundles=bundles,
            library=library,
            estimators=estimators,
            model_subjects=args.model_subjects,
            n_draws=n_draws,
            rng=args.seed,
            progress=_say,
            pairs=mimic_pairs,
        )
        report['mimic']['note'] = (
            'PWV is fixed per person here (the tree that made the record aortic), so a '
            'calibrated PWV or PTT is exact by construction and its trend r undefined; PP, DBP '
            "and SBP carry the record's real beat-to-beat variation"
        )
        report['mimic']['record'] = (
            f'{MIMIC_RECORD.name} (MIMIC-III, radial ABP made aortic by trees of PWV '
            f'{", ".join(f"{v:g}" for v in MIMIC_PWVS)} m/s), {mimic.subjects.size} bodies ±20 %'
        )
    report['seconds'] = time.perf_counter() - t_start
    text = ev.render(report)
    written = []
    args.out.mkdir(parents=True, exist_ok=True)
    written += _figures(
        args.out,
        '',
        pairs.get(target_test, {}),
        result['tests'][target_test],
        estimators,
        target_test,
    )
    for name, by in mimic_pairs.items():
        written += _figures(
            args.out, '-mimic', by, report['mimic']['tests'][name], estimators, name
        )
    if args.mimic and bundles is not None:
        written += _mimic_trace(args.out / MIMIC_TRACE, mimic, bundles)
    report['files'] = [p.name for p in written] + list(OUT_FILES)
    written.append(
        bm.write_file_output(
            args.out / 'eval-bp.json',
            to_json(report) + '\n',
            overwrite=args.overwrite,
            inputs=inputs,
        )
    )
    written.append(
        bm.write_file_output(
            args.out / 'eval-bp.txt', text, overwrite=args.overwrite, inputs=inputs
        )
    )
    for p in written:
        print(f'wrote {p}', file=sys.stderr)
    if args.json:
        print(to_json(report))
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _cohort(spec: dict) -> dict[str, Any]:
    """How a dataset was simulated (``bcg estimate simulate`` records subjects, noise, seed
    under its spec's ``run``, `bp_dataset.RUN_KEY`), else nothing."""
    c = spec.get('run')
    return {'cohort': c} if isinstance(c, dict) and 'seed' in c else {}


def _describe_library(library: Any, seconds: float) -> str:
    from bcg_nodes.core.units import pa_to_mmhg

    pp, hr = pa_to_mmhg(library.pp), library.heart_rate_bpm
    return (
        f'PWV {library.pwv.min():g}-{library.pwv.max():g} m/s x {library.pwv.size}, PP '
        f'{pp.min():.0f}-{pp.max():.0f} mmHg x {pp.size}, HR {hr.min():g}-{hr.max():g} bpm x '
        f'{hr.size}, built in {seconds:.0f} s'
    )


def _figures(
    out: Path, prefix: str, by: dict, scores: dict, estimators: tuple, test: str
) -> list[Path]:
    """The Bland-Altman figures of one test set: one per estimator and mode, PWV and PP
    panels by sensor (``by``: its pairs, ``scores``: its entry of the results)."""
    from bcg_nodes.bp_plots import plot_bland_altman
    from bcg_nodes.core import bp_evaluation as ev
    from bcg_nodes.core.errors import InputError

    paths = []
    for est in estimators:
        sensors = by.get(est, {})
        for mode in ev.MODES:
            panels = {
                name: {
                    s: (*p[mode][name], scores[est][s]['modes'][mode][name])
                    for s, p in sensors.items()
                }
                for name in ('pwv', 'pp')
            }
            path = out / f'eval-bp{prefix}-ba-{est}-{mode}.png'
            try:
                paths.append(
                    plot_bland_altman(
                        panels,
                        path,
                        title=f'{"real-BP-driven" if prefix else "simulated, held-out"}: {test}; '
                        f'{est} estimator, {mode.replace("_", " ")} (limits: bias ± 1.96 SD, '
                        'repeated-measures SD)',
                    )
                )
            except InputError as e:
                _say(f'no figure {path.name}: {e}')
    return paths


def _mimic_trace(path: Path, beats: Any, bundles: dict) -> list[Path]:
    """The first MIMIC person's PP and SBP over its beats: the real BP's, and the ridge
    estimates of each sensor after one reading (:func:`bcg_nodes.bp_plots.plot_traces`)."""
    import numpy as np

    from bcg_nodes.bp_plots import plot_traces
    from bcg_nodes.core import bp_evaluation as ev
    from bcg_nodes.core.errors import InputError

    person = beats.subset([0])
    panels: dict[str, dict[str, tuple]] = {'pp': {}, 'sbp': {}}
    for sensor, bundle in bundles.items():
        rows = ev.ridge_rows(bundle, person)
        first, second = ev.reading_masks(rows, ev.READING_BEATS)
        value, valid = ev.calibrated(rows, 'one_reading', first, second)
        for name in panels:
            panels[name].setdefault('truth', (rows.truth[name], person.valid))
            panels[name][sensor] = (value[name], valid[name] & ~first)
    try:
        return [
            plot_traces(
                np.arange(person.n),
                panels,
                path,
                title='real-BP-driven beats (MIMIC record through the model, body 1): true and '
                'estimated (ridge, one reading) PP and SBP',
            )
        ]
    except InputError as e:
        _say(f'no figure {path.name}: {e}')
        return []


def _mimic_beats(seed: int) -> Any:
    """The MIMIC record's real-BP-driven beats (``bp_evaluation.mimic_beats``)."""
    from bcg_nodes.core import bp_evaluation as ev
    from bcg_nodes.core.arteries import ArterialParams
    from bcg_nodes.core.bp_import import read_wfdb

    by = {}
    fs = 0.0
    for pwv in MIMIC_PWVS:
        rec = read_wfdb(
            MIMIC_RECORD, channels='ABP', site='radial', arteries=ArterialParams(aortic_pwv=pwv)
        )
        by[pwv] = (rec.p0, rec.p1, rec.p2, rec.flagged_mask())
        fs = rec.fs
    return ev.mimic_beats(fs, by, persons=2 * len(MIMIC_PWVS), rng=seed)
