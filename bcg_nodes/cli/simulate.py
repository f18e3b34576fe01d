"""``bcg simulate``: BP (a bag, or generated) -> force BCG -> limb BCG, a bag and a figure.

``--measured-like PRESET`` writes instead a synthetic recording that looks like an imported
measured one (BP on ``/bp/aortic``, scale, wrist and ECG on ``/measured/*``) with its truth
in the metadata (:mod:`bcg_nodes.measured_bags`, :mod:`bcg_nodes.core.measured_like`)."""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import bcg_msgs_py as bm
from bcg_nodes.cli.common import (
    EXIT_OK,
    Subparsers,
    command,
    model_params,
    out_options,
    param_option,
)
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.topics import PRESSURE, namespaced

if TYPE_CHECKING:
    from bcg_nodes.core.subject import Subject

__all__ = ['MAX_DURATION_S', 'register']

_PRESETS = ('CLEAN', 'MODERATE', 'NOISY', 'MOVEMENT')
"""``--measured-like`` presets: the SensorNoise constants of bcg_nodes.core.measured_like."""

MAX_DURATION_S = 3600.0
"""Longest generated run, s: simulate holds every stream of the run in memory at once (measured:
about 350 bytes a sample, 250 MB peak for 300 s at 1 kHz; an hour at 1 kHz about 1.4 GB)."""


def register(sub: Subparsers) -> None:
    """Add ``simulate``."""
    p = command(
        sub,
        'simulate',
        _simulate,
        'BP -> force BCG -> limb BCG: write a bag with every '
        'stream and the beat features, and a Fig. 3-like PNG',
    )
    p.add_argument('--bp', type=Path, help='BP bag to use (default: generate BP)')
    subject = p.add_mutually_exclusive_group()
    subject.add_argument(
        '--namespace',
        default='',
        metavar='NS',
        help='subject namespace in --bp: NS/bp/aortic, e.g. subject_03 (with '
        '--measured-like: the namespace the recording is written under)',
    )
    subject.add_argument('--topic', help='pressure topic in --bp, in full (default: the only one)')
    p.add_argument('--hr', type=float, default=72.0, help='heart rate, bpm (generated BP)')
    p.add_argument('--sbp-mmhg', type=float, default=120.0, help='aortic systolic, mmHg')
    p.add_argument('--dbp-mmhg', type=float, default=70.0, help='aortic diastolic, mmHg')
    p.add_argument(
        '--pwv',
        type=float,
        default=7.0,
        help='aortic PWV (root to iliac '
        'bifurcation) of the arterial tree, m/s (default: %(default)s)',
    )
    p.add_argument(
        '--sv-ml', type=float, default=70.0, help='stroke volume, ml (default: %(default)s)'
    )
    p.add_argument(
        '--duration',
        type=float,
        default=30.0,
        help=f'seconds of generated BP (at most {MAX_DURATION_S:g})',
    )
    p.add_argument('--fs', type=float, default=1000.0, help='sample rate, Hz (generated BP)')
    p.add_argument('--seed', type=int, default=0, help='random seed (variability)')
    p.add_argument(
        '--no-variability', dest='variability', action='store_false', help='identical beats'
    )
    p.add_argument(
        '--measured-like',
        metavar='PRESET',
        type=str.upper,
        choices=_PRESETS,
        help='write a synthetic measured-like recording instead (BP, measured scale, wrist '
        'and ECG as an import leaves them, the truth in the metadata) with the sensor noise '
        f'of PRESET: {", ".join(_PRESETS)}; --param sets its body parameters',
    )
    param_option(p)
    out_options(p, 'out/simulated')
    p.add_argument(
        '--png',
        default=None,
        help='figure of one beat (default: out/simulated.png; empty to skip; not with '
        '--measured-like)',
    )


def _check_generator_flags(args: argparse.Namespace) -> None:
    """The generator's flags, checked before any work so that a refusal names the flag in the
    flag's unit (the model checks the same ranges again, by field name in SI units)."""
    from bcg_nodes.core.checks import in_range
    from bcg_nodes.core.schedule import FS_RANGE, MIN_PULSE
    from bcg_nodes.core.units import pa_to_mmhg

    in_range('--hr', args.hr, 30.0, 200.0, 'bpm')
    in_range('--fs', args.fs, *FS_RANGE, 'Hz')
    in_range('--pwv', args.pwv, 3.0, 25.0, 'm/s')
    in_range('--sv-ml', args.sv_ml, 10.0, 200.0, 'ml')
    if not args.sbp_mmhg - args.dbp_mmhg >= pa_to_mmhg(MIN_PULSE):
        raise ParameterError(
            f'--sbp-mmhg {args.sbp_mmhg:g} must exceed --dbp-mmhg {args.dbp_mmhg:g} by at '
            f'least {pa_to_mmhg(MIN_PULSE):.0f} mmHg'
        )


def _subject(args: argparse.Namespace) -> Subject:
    """The generator flags' subject (--hr, --sbp-mmhg, --dbp-mmhg, --sv-ml, --pwv)."""
    from bcg_nodes.core.arteries import ArterialParams
    from bcg_nodes.core.propagation import EjectionFlow
    from bcg_nodes.core.subject import Subject
    from bcg_nodes.core.units import mmhg_to_pa

    return Subject(
        heart_rate_bpm=args.hr,
        sbp=mmhg_to_pa(args.sbp_mmhg),
        dbp=mmhg_to_pa(args.dbp_mmhg),
        flow=EjectionFlow(stroke_volume=args.sv_ml * 1e-6),
        arteries=ArterialParams(aortic_pwv=args.pwv),
    )


def _check_duration(duration: float) -> None:
    if not (math.isfinite(duration) and 0 < duration <= MAX_DURATION_S):
        raise ParameterError(
            f'--duration {duration:g} s: give 2 to {MAX_DURATION_S:g} s (the limit: '
            'simulate holds the whole run in memory; for longer data stream a bag '
            'through bcg replay)'
        )


def _measured_like(args: argparse.Namespace) -> int:
    """``--measured-like PRESET``: a synthetic measured recording with BP and its truth."""
    from bcg_nodes.core import measured_like
    from bcg_nodes.core.body import BodyParams
    from bcg_nodes.core.schedule import Variability
    from bcg_nodes.measured_bags import write_measured_like

    if args.bp or args.topic:
        raise ParameterError('--measured-like generates its BP: not with --bp or --topic')
    if args.png:
        raise ParameterError(
            '--measured-like draws no --png (bcg compare BAG --png FILE draws the recording '
            'against the model)'
        )
    if args.chunk < 1:
        raise ParameterError(f'--chunk {args.chunk}: give at least 1 sample per message')
    _check_generator_flags(args)
    _check_duration(args.duration)
    params = model_params(args.param)
    aorta = [p.partition('=')[0] for p in args.param if p.startswith('area_')]
    if aorta:
        raise ParameterError(
            f'--measured-like takes body parameters (--param NAME=VALUE of m1..k5), not '
            f'{", ".join(aorta)}'
        )
    out = Path(args.out)
    bm.check_output(out, overwrite=args.overwrite, inputs=[])
    rec = measured_like.make_measured_like(
        args.duration,
        args.fs,
        subject=_subject(args),
        body=params.body,
        noise=getattr(measured_like, args.measured_like),
        variability=Variability.typical() if args.variability else Variability(),
        rng=args.seed,
    )
    with bm.BagWriter(out, overwrite=args.overwrite, inputs=[]) as writer:
        counts = write_measured_like(
            writer,
            rec,
            preset=args.measured_like,
            seed=args.seed,
            chunk_size=args.chunk,
            namespace=args.namespace,
        )
    d = rec.describe()
    changed = {k: v for k, v in rec.body.as_dict().items() if v != getattr(BodyParams(), k)}
    body = ', '.join(f'{k}={v:g}' for k, v in changed.items()) or 'Table 1'
    print(
        f'source: synthetic measured-like recording, preset {args.measured_like}, seed '
        f'{args.seed}: {d["heart_rate_bpm"]:g} bpm, {d["sbp_mmhg"]:.0f}/{d["dbp_mmhg"]:.0f} '
        f'mmHg, {args.duration:g} s at {rec.fs:g} Hz; body {body}'
    )
    print(
        f'truth: {rec.onsets.size} beats, {len(rec.movement)} movement burst(s) (flagged), '
        'in custom_data limb_bcg.truth'
    )
    listing = ', '.join(f'{n} on {t}' for t, n in counts.items())
    print(f'wrote {out}: {listing} (messages)')
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import bag_features, write_features, write_simulation
    from bcg_nodes.core.pipeline import run_model
    from bcg_nodes.core.schedule import Variability
    from bcg_nodes.core.subject import fit_subject, simulate
    from bcg_nodes.plots import plot_beat

    if args.measured_like:
        return _measured_like(args)
    if args.png is None:
        args.png = 'out/simulated.png'
    params = model_params(args.param)
    if args.chunk < 1:
        raise ParameterError(f'--chunk {args.chunk}: give at least 1 sample per message')
    if not args.bp:
        _check_generator_flags(args)
    out = Path(args.out)
    inputs = [args.bp] if args.bp else []
    bm.check_output(out, overwrite=args.overwrite, inputs=inputs)
    if args.png:
        bm.check_file_output(args.png, [*inputs, out], overwrite=args.overwrite)
    if args.bp:
        topic = args.topic or (namespaced(args.namespace, PRESSURE) if args.namespace else None)
        src = bm.read_stream(args.bp, bm.PRESSURE_CHUNK, topic)
        seg = max(src.segments, key=lambda s: s.n_samples)
        fs = seg.sample_rate
        p = seg.signals
        sim = run_model(p['p0_inlet'], p['p1_arch'], p['p2_outlet'], fs, params)
        source = f'{Path(args.bp).name} ({src.topic}, {seg.n_samples} samples at {fs:g} Hz)'
    else:
        fs = args.fs
        _check_duration(args.duration)
        subject = fit_subject(_subject(args))
        waves = simulate(
            subject,
            fs,
            args.duration,
            first_onset=0.3,
            variability=Variability.typical() if args.variability else None,
            rng=args.seed,
        )
        sim = run_model(waves.p0, waves.p1, waves.p2, fs, params)
        ppa = subject.ppa
        source = (
            f'generated: {args.hr:g} bpm, {args.sbp_mmhg:g}/{args.dbp_mmhg:g} mmHg at '
            f'the aortic root, stroke volume {args.sv_ml:g} ml, aortic PWV {args.pwv:g} '
            f'm/s, PPA root -> bifurcation {ppa:.2f}, {args.duration:g} s at {fs:g} Hz '
            '(P0 from the ejection through the arterial tree, P1 / P2 propagated)'
        )
    with tempfile.TemporaryDirectory(prefix='bcg-simulate-') as scratch:
        with bm.BagWriter(Path(scratch) / 'streams') as writer:  # the features' input
            write_simulation(writer, sim, chunk_size=args.chunk)
        feats = bag_features(Path(scratch) / 'streams')
    with bm.BagWriter(out, overwrite=args.overwrite, inputs=inputs) as writer:
        n = write_simulation(writer, sim, chunk_size=args.chunk)
        n += write_features(writer, feats.records)
    print(f'source: {source}')
    print(f'wrote {out}: {n} messages, {len(feats.records)} beats')
    if args.png and any(r.valid for r in feats.records):
        png = plot_beat(sim, feats.records, args.png, bag=out, source=f'source: {source}')
        print(f'wrote {png}')
    return EXIT_OK
