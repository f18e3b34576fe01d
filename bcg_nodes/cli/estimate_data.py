"""``bcg estimate simulate`` and ``bcg estimate train``: simulated BP cohorts and the trained
data-driven estimator (issue 17 item 2).

For the dispatcher (:mod:`bcg_nodes.cli.estimate`, which registers ``bcg estimate``), each
subcommand is a pair: a function that adds its options to a parser, and its run function::

    from bcg_nodes.cli import estimate_data

    p = subcommands.add_parser('simulate', help=estimate_data.SIMULATE_HELP,
                               description=estimate_data.SIMULATE_HELP)
    estimate_data.add_simulate_arguments(p)
    p.set_defaults(run=estimate_data.run_simulate)   # run_simulate(args) -> exit code

    p = subcommands.add_parser('train', help=estimate_data.TRAIN_HELP,
                               description=estimate_data.TRAIN_HELP)
    estimate_data.add_train_arguments(p)
    p.set_defaults(run=estimate_data.run_train)      # run_train(args) -> exit code

Errors are raised (``ParameterError`` / ``InputError``, one line, exit 1, printed by
:mod:`bcg_nodes.cli`); both return ``EXIT_OK`` on success.

``bcg estimate simulate --subjects N --noise clean|moderate|noisy|SNR_DB --seed S
[--segments K --segment-s S --fs HZ --workers W] --out FILE.npz [--overwrite] [--json]``
simulates a cohort (`bcg_nodes.core.bp_dataset.simulate_dataset`: ``DatasetSpec`` with the
given noise, segments, segment length and sample rate, everything else its defaults) in a
process pool and saves it as one ``.npz`` (`BpDataset.save`, written at a hidden sibling
and renamed into place when complete). The dataset depends on ``--seed`` only, never on
``--workers``. Progress goes to stderr (subjects done / total, subjects/s, ETA); with
``--json`` stdout is the summary (subjects, beats, valid beats, the spec's shape, the speed).
The file's spec gains a ``run`` entry (`bp_dataset.RUN_KEY`) naming how it was made
(subjects, noise, seed), beside its ``cohort`` (the population); the trained model's
``training`` metadata carries it on as ``cohort``.

``bcg estimate train DATASET.npz --sensor scale|wrist|both|all --out MODEL.json [--overwrite]
[--json]`` trains `bcg_nodes.core.bp_estimator.train_ridge` per sensor (``all``: the three)
and writes them as one JSON (`save_bundles`); it prints per sensor and estimate the
grouped cross-validated RMSE and the ridge alpha chosen.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

__all__ = [
    'NOISE_PRESETS',
    'SIMULATE_HELP',
    'TRAIN_HELP',
    'add_simulate_arguments',
    'add_train_arguments',
    'dataset_summary',
    'parse_noise',
    'run_simulate',
    'run_train',
]

SIMULATE_HELP = (
    'simulate a BP training / evaluation cohort (labelled beats of simulated subjects) in a '
    'process pool, seeded, into one .npz'
)
TRAIN_HELP = 'train the data-driven (ridge) BP estimator per sensor on a simulated cohort; one JSON'

NOISE_PRESETS = ('noiseless', 'clean', 'moderate', 'noisy', 'movement')
"""``--noise`` names: the `bcg_nodes.core.measured_like` SensorNoise presets (upper case
there); a number instead is a white-noise SNR in dB."""

_PROGRESS_EVERY_S = 2.0  # s between progress lines (and always the last one)


def _positive_int(flag: str, low: int = 1, high: int | None = None):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{flag} takes an integer, got {text!r}') from None
        if value < low or (high is not None and value > high):
            bound = f'{low}-{high}' if high is not None else f'>= {low}'
            raise argparse.ArgumentTypeError(f'{flag} = {value} must be {bound}')
        return value

    return parse


def _output_options(p: argparse.ArgumentParser, metavar: str, what: str) -> None:
    """``--out FILE`` (required), ``--overwrite`` and ``--json``."""
    from bcg_nodes.cli.common import overwrite_option

    p.add_argument('--out', type=Path, required=True, metavar=metavar, help=f'{what} to write')
    overwrite_option(p, what)
    p.add_argument('--json', action='store_true', help='print the summary as JSON on stdout')


def add_simulate_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``bcg estimate simulate`` (read by :func:`run_simulate`)."""
    p.add_argument(
        '--subjects',
        type=_positive_int('--subjects'),
        required=True,
        metavar='N',
        help='subjects to simulate (each with all its segments)',
    )
    p.add_argument(
        '--noise',
        default='moderate',
        metavar='PRESET|SNR_DB',
        help=f'sensor noise: {"|".join(NOISE_PRESETS)} (bcg_nodes.core.measured_like presets) '
        'or a white-noise SNR in dB (default: %(default)s)',
    )
    p.add_argument(
        '--seed',
        type=_positive_int('--seed', 0),
        default=0,
        metavar='S',
        help='root seed: subject i always gets the i-th child (default: %(default)s)',
    )
    p.add_argument(
        '--segments',
        type=_positive_int('--segments', 1, 20),
        default=None,
        metavar='K',
        help='steady segments per subject (interventions between them), 1-20 (default: 3)',
    )
    p.add_argument(
        '--segment-s',
        type=float,
        default=None,
        metavar='S',
        help='length of one segment, s, 5-3600 (default: 30)',
    )
    p.add_argument(
        '--fs',
        type=float,
        default=None,
        metavar='HZ',
        help='sample rate, Hz, 100-10000 (default: 250)',
    )
    p.add_argument(
        '--workers',
        type=_positive_int('--workers'),
        default=None,
        metavar='W',
        help='processes (default: every core this process may use; 1: no pool); the data do '
        'not depend on it',
    )
    p.add_argument(
        '--first-subject',
        type=_positive_int('--first-subject', 0),
        default=0,
        metavar='K',
        help='simulate subjects K .. K+N-1 of the seed, each as in one run of all: a cohort '
        'grown in parts (bcg estimate train takes the parts together) (default: %(default)s)',
    )
    _output_options(p, 'FILE.npz', 'dataset')


def parse_noise(text: str) -> tuple[str, Any]:
    """``--noise`` text -> (its canonical name, what `DatasetSpec.noise` takes).

    Raises
    ------
    ParameterError
        Neither a preset name nor a finite number (dB).
    """
    from bcg_nodes.core import measured_like
    from bcg_nodes.core.errors import ParameterError

    name = text.strip().lower()
    if name in NOISE_PRESETS:
        return name, getattr(measured_like, name.upper())
    try:
        snr = float(name)
    except ValueError:
        snr = math.nan
    if not math.isfinite(snr):
        raise ParameterError(
            f'--noise {text!r}: give one of {", ".join(NOISE_PRESETS)} or an SNR in dB'
        )
    return f'snr {snr:g} dB', snr


def _spec(args: argparse.Namespace, noise: Any) -> Any:
    """The `DatasetSpec` the options ask for (defaults where an option is not given)."""
    import dataclasses

    from bcg_nodes.core.bp_dataset import DatasetSpec, Interventions
    from bcg_nodes.core.checks import in_range

    kw: dict[str, Any] = {'noise': noise}
    if args.segments is not None:
        kw['interventions'] = dataclasses.replace(Interventions(), n_segments=args.segments)
    if args.segment_s is not None:
        kw['segment_s'] = in_range('--segment-s', args.segment_s, 5.0, 3600.0, 's')
    if args.fs is not None:
        kw['fs'] = in_range('--fs', args.fs, 100.0, 10_000.0, 'Hz')
    return DatasetSpec(**kw)


class _Progress:
    """Subjects done / total, subjects/s and ETA on stderr, every few seconds and at the end."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.t0 = time.perf_counter()
        self.last = -math.inf

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if done < total and now - self.last < _PROGRESS_EVERY_S:
            return
        self.last = now
        elapsed = now - self.t0
        rate = done / elapsed if elapsed > 0 else math.nan
        eta = (total - done) / rate if rate > 0 else math.nan
        print(
            f'simulate: {done}/{total} subjects, {rate:.2f} subjects/s, '
            f'elapsed {_duration(elapsed)}, ETA {_duration(eta)}',
            file=sys.stderr,
            flush=True,
        )


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return '?'
    s = int(round(s))
    return f'{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}'


def dataset_summary(ds: Any) -> dict[str, Any]:
    """What a `BpDataset` holds (JSON-able, SI): subjects, beats, valid beats, beats usable
    with every feature, segments, segment length, sample rate, why beats are not valid
    (counts), the ``cohort`` entry of its spec if any, and per estimate target its median
    and 5-95 % range over the valid beats."""
    import numpy as np

    from bcg_nodes.core.bp_dataset import RUN_KEY

    reasons: dict[str, int] = {}
    for r in ds.reason[~ds.valid]:
        reasons[str(r)] = reasons.get(str(r), 0) + 1
    spec = ds.spec
    targets = {}
    for k, v in ds.targets.items():
        x = v[ds.valid & np.isfinite(v)]
        if x.size:
            p5, p50, p95 = np.percentile(x, [5, 50, 95])
            targets[k] = {'median': float(p50), 'p5': float(p5), 'p95': float(p95)}
    return {
        'cohort': spec.get(RUN_KEY),
        'subjects': len(ds.draws),
        'beats': ds.n_beats,
        'valid_beats': int(ds.valid.sum()),
        'usable_beats': int(ds.usable().sum()),
        'segments': spec['interventions']['n_segments'],
        'segment_s': spec['segment_s'],
        'fs_hz': spec['fs_hz'],
        'features': len(ds.feature_names),
        'invalid_reasons': dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        'targets': targets,
    }


def run_simulate(args: argparse.Namespace) -> int:
    """``bcg estimate simulate``: simulate, save atomically, summarise."""
    import dataclasses
    import os

    import bcg_msgs_py as bm
    from bcg_nodes.cli.common import EXIT_OK
    from bcg_nodes.core.bp_dataset import RUN_KEY, _cpu_count, simulate_dataset

    noise_name, noise = parse_noise(args.noise)
    spec = _spec(args, noise)
    out = bm.check_file_output(args.out, overwrite=args.overwrite)
    workers = args.workers or _cpu_count()
    used = min(workers, args.subjects)
    print(
        f'simulate: {args.subjects} subjects x {spec.interventions.n_segments} segments x '
        f'{spec.segment_s:g} s at {spec.fs:g} Hz, noise {noise_name}, seed {args.seed}, '
        f'{used} workers ({_cpu_count()} cores) -> {out}',
        file=sys.stderr,
        flush=True,
    )
    t0 = time.perf_counter()
    ds = simulate_dataset(
        spec,
        args.subjects,
        rng=args.seed,
        workers=workers,
        progress=_Progress(args.subjects),
        first_subject=args.first_subject,
    )
    seconds = time.perf_counter() - t0
    cohort: dict[str, Any] = {'subjects': args.subjects, 'noise': noise_name, 'seed': args.seed}
    if args.first_subject:
        cohort['first_subject'] = args.first_subject
    ds = dataclasses.replace(ds, spec={**ds.spec, RUN_KEY: cohort})
    bm.check_file_output(out, overwrite=args.overwrite)  # again: it may have appeared since
    out.parent.mkdir(parents=True, exist_ok=True)
    ds.save(out)
    print(f'wrote {out} ({os.path.getsize(out) / 1e6:.1f} MB)', file=sys.stderr)
    summary = {
        'out': str(out),
        **dataset_summary(ds),
        'speed': {
            'seconds': seconds,
            'subjects_per_s': args.subjects / seconds,
            'beats_per_s': ds.n_beats / seconds,
            'workers': used,
            'cores': _cpu_count(),
        },
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        sp = summary['speed']
        print(
            f'{summary["subjects"]} subjects, {summary["beats"]} beats '
            f'({summary["valid_beats"]} valid, {summary["usable_beats"]} with every feature) '
            f'in {seconds:.1f} s: {sp["subjects_per_s"]:.2f} subjects/s, '
            f'{sp["beats_per_s"]:.0f} beats/s on {used} workers'
        )
    return EXIT_OK


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``bcg estimate train`` (read by :func:`run_train`)."""
    p.add_argument(
        'dataset',
        type=Path,
        nargs='+',
        metavar='DATASET.npz',
        help='a simulated cohort, or its parts (one seed and noise, made with --first-subject)',
    )
    p.add_argument(
        '--sensor',
        choices=('scale', 'wrist', 'both', 'all'),
        default='all',
        help="whose features: one sensor, both together, or 'all' three models "
        '(default: %(default)s)',
    )
    p.add_argument(
        '--estimates',
        default='pwv,ptt,pp,ppa',
        metavar='NAME,...',
        help='what to estimate, comma-separated (default: %(default)s)',
    )
    p.add_argument(
        '--seed',
        type=_positive_int('--seed', 0),
        default=0,
        metavar='S',
        help="the cross-validation folds' seed (default: %(default)s)",
    )
    _output_options(p, 'MODEL.json', 'model')


_DISPLAY = {'pwv': ('m/s', 1.0), 'ptt': ('ms', 1e3), 'pp': ('mmHg', None), 'ppa': ('', 1.0)}
"""Estimate -> (display unit, factor from SI; None: Pa -> mmHg) for the printed table."""


def _estimates(text: str) -> tuple[str, ...]:
    from bcg_nodes.core.bp_estimator import RIDGE_ESTIMATES
    from bcg_nodes.core.errors import ParameterError

    names = tuple(dict.fromkeys(t.strip() for t in text.split(',') if t.strip()))
    bad = [n for n in names if n not in RIDGE_ESTIMATES]
    if bad or not names:
        raise ParameterError(
            f'--estimates {text!r}: choose from {", ".join(RIDGE_ESTIMATES)} (comma-separated)'
        )
    return names


def _load_cohort(paths: list[Path]) -> Any:
    """One `BpDataset` of a cohort's parts (`BpDataset.concat`): they must share the noise
    and the seed; the ``run`` entry of the whole names its subjects, noise and seed (and
    ``first_subject`` unless it starts at subject 0).

    Raises
    ------
    InputError
        A part is not a dataset, or the parts differ in noise, seed, spec or share subjects.
    """
    import dataclasses

    from bcg_nodes.core.bp_dataset import RUN_KEY, BpDataset
    from bcg_nodes.core.errors import InputError

    parts = [BpDataset.load(p) for p in paths]
    if len(parts) == 1:
        return parts[0]
    kinds = {
        ((p.spec.get(RUN_KEY) or {}).get('noise'), (p.spec.get(RUN_KEY) or {}).get('seed'))
        for p in parts
    }
    if len(kinds) != 1 or None in next(iter(kinds)):
        raise InputError(
            'the datasets are not parts of one cohort (bcg estimate simulate with one --noise '
            f'and --seed): noise, seed {sorted(map(str, kinds))}'
        )
    noise, seed = kinds.pop()
    bare = [
        dataclasses.replace(p, spec={k: v for k, v in p.spec.items() if k != RUN_KEY})
        for p in parts
    ]
    whole = BpDataset.concat(bare)
    ids = sorted(d.subject_id for d in whole.draws)
    cohort: dict[str, Any] = {'subjects': len(ids), 'noise': noise, 'seed': seed}
    if ids[0] or ids != list(range(ids[0], ids[0] + len(ids))):
        cohort['subject_ids'] = [ids[0], ids[-1]]
    return dataclasses.replace(whole, spec={**whole.spec, RUN_KEY: cohort})


def run_train(args: argparse.Namespace) -> int:
    """``bcg estimate train``: one ridge bundle per sensor, saved together as one JSON."""
    import bcg_msgs_py as bm
    from bcg_nodes.cli.common import EXIT_OK
    from bcg_nodes.core import bp_estimator
    from bcg_nodes.core.bp_dataset import RUN_KEY
    from bcg_nodes.core.units import pa_to_mmhg

    estimates = _estimates(args.estimates)
    out = bm.check_file_output(args.out, args.dataset, overwrite=args.overwrite)
    ds = _load_cohort(args.dataset)
    sensors = bp_estimator.SENSORS if args.sensor == 'all' else (args.sensor,)
    about = {'dataset': ', '.join(p.name for p in args.dataset), 'cohort': ds.spec.get(RUN_KEY)}
    print(
        f'train: {len(ds.draws)} subjects, {ds.n_beats} beats ({int(ds.valid.sum())} valid) '
        f'from {", ".join(map(str, args.dataset))}; sensors {", ".join(sensors)}; '
        f'estimates {", ".join(estimates)}',
        file=sys.stderr,
        flush=True,
    )
    bundles = {}
    for sensor in sensors:
        t0 = time.perf_counter()
        bundles[sensor] = bp_estimator.train_ridge(
            ds, sensor, estimates=estimates, about=about, rng=args.seed
        )
        print(f'train: {sensor} in {time.perf_counter() - t0:.1f} s', file=sys.stderr)
    bm.check_file_output(out, args.dataset, overwrite=args.overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    bp_estimator.save_bundles(bundles, out, overwrite=args.overwrite)
    print(f'wrote {out} ({out.stat().st_size / 1e3:.0f} kB)', file=sys.stderr)
    table = {
        sensor: {name: _model_summary(m) for name, m in b.models.items()}
        for sensor, b in bundles.items()
    }
    if args.json:
        summary = {
            'out': str(out),
            'dataset': [str(p) for p in args.dataset],
            'cohort': about['cohort'],
            'training_beats': {s: b.training.get('n_training_beats') for s, b in bundles.items()},
            'bytes': out.stat().st_size,
            'models': table,
        }
        print(json.dumps(summary, indent=2))
        return EXIT_OK
    print(f'{"sensor":<7}{"estimate":<10}{"CV RMSE":>12}  {"unit":<6}{"alpha":>10}{"beats":>9}')
    for sensor, rows in table.items():
        for name, r in rows.items():
            unit, factor = _DISPLAY.get(name, ('', 1.0))
            rmse = pa_to_mmhg(r['cv_rmse']) if factor is None else r['cv_rmse'] * factor
            print(
                f'{sensor:<7}{name:<10}{rmse:>12.4g}  {unit:<6}{r["alpha"]:>10.3g}{r["n_beats"]:>9}'
            )
    return EXIT_OK


def _model_summary(m: Any) -> dict[str, Any]:
    """A `RidgeModel`'s cross-validated RMSE at its alpha (SI, the target's unit), the alpha,
    the residual and within-subject SDs and its training size."""
    return {
        'target': m.target,
        'unit': m.unit,
        'cv_rmse': float(m.cv_rmse[list(m.alphas).index(m.alpha)]),
        'alpha': float(m.alpha),
        'residual_sd': float(m.residual_sd),
        'within_sd': float(m.within_sd),
        'n_beats': int(m.n_beats),
        'n_subjects': int(m.n_subjects),
        'features': len(m.columns),
    }
