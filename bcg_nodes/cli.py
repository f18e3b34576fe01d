"""The ``bcg`` command: the project's jobs, and what ``ros2 bag`` / ``ros2 topic`` would do here.

Subcommands::

    bcg demo [--out DIR]                      main job: the sample bag through the model
    bcg replay BAG [--record OUT_DIR] [--rate R]
                                              the whole graph in one process on a BP bag
    bcg node NAME [--ros-args ...]            run one node as its own process
    bcg monitor [--json] [--ros-args ...]     live view of the graph's topics
    bcg model [--param NAME=VALUE ...] [--json]
                                              modal frequencies, damping, DC gains
    bcg simulate [--bp BAG | generator options] [--out BAG] [--png FILE]
                                              BP -> force -> limb BCG, bag + Fig. 3 PNG
    bcg features BAG [--namespace NS | --all-namespaces] [--json] [--png FILE]
                                              per-beat I/J/K and J/K/L waves, summary
    bcg import csv FILE ... --out BAG         recorded BP (CSV) -> BP bag
    bcg import wfdb RECORD ... --out BAG      recorded BP (PhysioNet WFDB) -> BP bag
    bcg paper [--out DIR]                     the paper's analyses: report, JSON, figures
    bcg bench [--json] [--quick]              benchmarks against floors measured in the run
    bcg sample-bags [--out DIR]               rebuild the shipped sample bags
    bcg record --out DIR [--topics ...]       record topics into a crash-safe MCAP bag
    bcg bag repair BAG [--out OUT]            recover a bag left by a killed recorder
    bcg info BAG [--json]                     topics, types, counts and time span of a bag
    bcg echo BAG [--topic T ...] [--json]     print the messages of a bag (arrays summarised)

Units: SI in bags and JSON (Pa, N, m, m/s^2, s); tables label their units (ms, µm, mm/s²,
mmHg). Exit codes: 0 success; 1 the input could not be used (one line on stderr says why);
2 wrong command-line usage.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import bcg_msgs_py as bm

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE = 0, 1, 2


def ensure_local_discovery() -> None:
    """Keep DDS discovery on this machine unless the user chose otherwise (DESIGN.md)."""
    if 'ROS_STATIC_PEERS' not in os.environ:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def _jsonable(value: Any) -> Any:
    """NaN/inf become null so the output is valid JSON."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _params(pairs: Sequence[str]):
    """``NAME=VALUE`` strings -> ModelParams (body parameters and the aortic areas)."""
    from bcg_nodes.core.aorta import AortaParams
    from bcg_nodes.core.body import BodyParams
    from bcg_nodes.core.pipeline import ModelParams

    body, aorta = {}, {}
    for pair in pairs:
        name, sep, value = pair.partition('=')
        if not sep:
            raise ValueError(f'--param takes NAME=VALUE, got {pair!r}')
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f'--param {name}: {value!r} is not a number') from None
        (aorta if name in ('area_ascending', 'area_descending') else body)[name] = number
    return ModelParams(BodyParams.from_mapping(body), AortaParams(**aorta))


# --- bcg model -----------------------------------------------------------------------------


def _model(args: argparse.Namespace) -> int:
    from bcg_nodes.core import body

    params = _params(args.param).body
    m = body.modes(params)
    gains = body.dc_gain(params, ('x5', 'x2'))
    out = {
        'parameters': params.as_dict(),
        'modes': [
            {'frequency_hz': float(f), 'damping_ratio': float(z)}
            for f, z in zip(m.frequency_hz, m.damping_ratio)
        ],
        'dc_gain_m_per_n': {
            'scale_displacement': float(gains[0]),
            'wrist_displacement': float(gains[1]),
        },
    }
    if args.json:
        print(json.dumps(out))
        return EXIT_OK
    print('5-DOF body + scale model (SI units)')
    print(f'{"mode":>4}  {"frequency (Hz)":>14}  {"damping ratio":>13}')
    for i, mode in enumerate(out['modes'], 1):
        print(f'{i:>4}  {mode["frequency_hz"]:>14.3f}  {mode["damping_ratio"]:>13.4f}')
    print(
        f'DC gain, scale displacement x5 per newton: {gains[0]:.4e} m/N  (1/k5 = '
        f'{1 / params.k5:.4e})'
    )
    print(f'DC gain, wrist displacement x2 per newton: {gains[1]:.4e} m/N')
    return EXIT_OK


# --- bcg simulate --------------------------------------------------------------------------


def _simulate(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import bag_features, write_features, write_simulation
    from bcg_nodes.core import bp
    from bcg_nodes.core.pipeline import run_model
    from bcg_nodes.core.units import mmhg_to_pa
    from bcg_nodes.plots import plot_beat

    params = _params(args.param)
    if args.bp:
        src = bm.read_stream(args.bp, bm.PRESSURE_CHUNK, args.topic)
        seg = max(src.segments, key=lambda s: s.n_samples)
        fs = seg.sample_rate
        p = seg.signals
        sim = run_model(p['p0_inlet'], p['p1_arch'], p['p2_outlet'], fs, params)
        source = f'{Path(args.bp).name} ({src.topic}, {seg.n_samples} samples at {fs:g} Hz)'
    else:
        fs = args.fs
        subject = bp.fit_subject(
            bp.Subject(
                heart_rate_bpm=args.hr,
                sbp=mmhg_to_pa(args.sbp_mmhg),
                dbp=mmhg_to_pa(args.dbp_mmhg),
                flow=bp.EjectionFlow(stroke_volume=args.sv_ml * 1e-6),
                arteries=bp.ArterialParams(aortic_pwv=args.pwv),
            )
        )
        waves = bp.simulate(
            subject,
            fs,
            args.duration,
            first_onset=0.3,
            variability=bp.Variability.typical() if args.variability else None,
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
    out = Path(args.out)
    with bm.BagWriter(out, overwrite=args.overwrite) as writer:
        n = write_simulation(writer, sim, chunk_size=args.chunk)
    feats = bag_features(out)
    with bm.BagWriter(out, overwrite=True) as writer:  # rewrite with the features added
        n = write_simulation(writer, sim, chunk_size=args.chunk)
        n += write_features(writer, feats.records)
    print(f'source: {source}')
    print(f'wrote {out}: {n} messages, {len(feats.records)} beats')
    beat = next((r for r in feats.records if r.valid), None)
    if args.png and beat is not None:
        k = beat.onset_sample_index
        png = plot_beat(
            sim,
            k + (beat.onset_time * fs - k),
            beat.onset_time * fs + beat.duration * fs,
            args.png,
            record=beat,
            title=f'beat {beat.beat_index} of {Path(args.out).name}: {source}',
        )
        print(f'wrote {png}')
    return EXIT_OK


# --- bcg features --------------------------------------------------------------------------

_TABLE_UNITS = {'m': (1e6, 'µm'), 'm/s^2': (1e3, 'mm/s²'), 'N': (1.0, 'N')}


def _features(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import bag_features, namespaces
    from bcg_nodes.core.stats import summarise_beats, summarise_subjects
    from bcg_nodes.plots import plot_beat

    if args.all_namespaces:
        subjects = {}
        for ns in namespaces(args.bag):
            subjects[ns or '/'] = summarise_beats(
                bag_features(args.bag, ns, _params(args.param)).records
            )
            print(f'{ns or "/"}: {subjects[ns or "/"]["valid_beats"]} valid beats', file=sys.stderr)
        cohort = summarise_subjects(subjects)
        if args.json:
            print(json.dumps(_jsonable({'subjects': subjects, 'cohort': cohort})))
        else:
            _print_cohort(args.bag, cohort)
        return EXIT_OK
    feats = bag_features(args.bag, args.namespace, _params(args.param))
    summary = summarise_beats(feats.records)
    if args.json:
        for r in feats.records:
            print(
                json.dumps(_jsonable({'beat': bm.as_mapping(bm.to_message(bm.BEAT_FEATURES, r))}))
            )
        print(
            json.dumps(
                _jsonable(
                    {
                        'summary': summary,
                        'simulated': feats.simulated,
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
        )
    else:
        _print_summary(args.bag, feats, summary)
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


def _print_summary(bag: Path, feats, summary: dict, source: str = '') -> None:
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


# --- bcg import ----------------------------------------------------------------------------


def _import(args: argparse.Namespace) -> int:
    from bcg_nodes.bags import write_pressure
    from bcg_nodes.core import bp_import
    from bcg_nodes.core.arteries import ArterialParams

    tree = dict(site=args.site, arteries=ArterialParams(aortic_pwv=args.pwv))
    if args.format == 'csv':
        columns = args.columns.split(',')
        rec = bp_import.read_csv(
            args.source,
            columns=columns if len(columns) > 1 else columns[0],
            unit=args.unit,
            fs=args.fs,
            time_column=args.time_column,
            resample=args.resample,
            **tree,
        )
    else:
        channels = [int(c) if c.isdigit() else c for c in args.channel.split(',')]
        rec = bp_import.read_wfdb(
            args.source, channels=channels if len(channels) > 1 else channels[0], **tree
        )
    out = Path(args.out)
    with bm.BagWriter(out, overwrite=args.overwrite) as writer:
        n = write_pressure(
            writer,
            rec.p0,
            rec.p1,
            rec.p2,
            rec.fs,
            chunk_size=args.chunk,
            start_ns=max(0, round(rec.start_time * 1e9)),
            frame_id=Path(args.source).name,
        )
        writer.set_custom_data('limb_bcg.source', rec.source)
        writer.set_custom_data('limb_bcg.measurement_site', rec.site)
        writer.set_custom_data('limb_bcg.measured', ','.join(rec.measured))
        writer.set_custom_data('limb_bcg.estimated', ','.join(rec.estimated))
        writer.set_custom_data('limb_bcg.estimation_method', rec.method)
        writer.set_custom_data(
            'limb_bcg.flagged_spans',
            json.dumps(
                [
                    {
                        'start': f.start,
                        'stop': f.stop,
                        'reason': f.reason,
                        'channel': f.channel,
                        'detail': f.detail,
                    }
                    for f in rec.flags
                ]
            ),
        )
    site_hint = (
        ' (the default: give --site for a peripheral record)'
        if args.site == 'aortic_root' and len(rec.measured) == 1
        else ''
    )
    print(f'source: {rec.source}')
    print(
        f'{rec.n_samples} samples at {rec.fs:g} Hz ({rec.n_samples / rec.fs:.1f} s), '
        f'measurement site: {rec.site}'
        f'{site_hint}'
    )
    print(
        f'measured: {", ".join(rec.measured) or "none of P0, P1, P2"}; estimated: '
        f'{", ".join(rec.estimated) or "none"}'
    )
    for a, b in rec.flagged_intervals():
        print(f'flagged: {a:8.2f}-{b:8.2f} s')
    print(f'wrote {out}: {n} pressure messages on /bp/aortic')
    return EXIT_OK


# --- bcg sample-bags, demo -----------------------------------------------------------------


def _sample_bags(args: argparse.Namespace) -> int:
    from bcg_nodes.samples import write_cohort_bag, write_representative_bag

    out = Path(args.out)
    for path in (
        write_representative_bag(out / 'representative'),
        write_cohort_bag(out / 'cohort'),
    ):
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'wrote {path} ({size / 1e6:.2f} MB)')
    return EXIT_OK


def _demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    print(f'== the sample BP bag {args.bag} through the model ==')
    code = _run(
        [
            'simulate',
            '--bp',
            str(args.bag),
            '--out',
            str(out / 'simulated'),
            '--overwrite',
            '--png',
            str(out / 'beat.png'),
        ]
    )
    if code:
        return code
    print('\n== per-beat waves ==')
    return _run(['features', str(out / 'simulated')])


def _replay(args: argparse.Namespace) -> int:
    import time

    from bcg_nodes.bags import BEATS
    from bcg_nodes.core.stats import summarise_beats
    from bcg_nodes.harness import PIPELINE, Graph

    info = bm.bag_info(args.bag)
    pressure = [t for t in info.topics if t.msgtype == bm.PRESSURE_CHUNK]
    total = sum(t.count for t in pressure) or 1
    params: dict[str, dict[str, Any]] = {
        'bp_playback': {
            'bag': str(args.bag),
            'rate': args.rate,
            'chunk_size': args.chunk,
            **({'topic': args.topic} if args.topic else {}),
        }
    }
    nodes = list(PIPELINE)
    record = None
    if args.record:
        record = Path(args.record) / 'bag'
        nodes.append('recorder')
        params['recorder'] = {'output': str(record), 'overwrite': True}
    t0 = time.monotonic()
    with Graph(nodes, params) as graph:
        playback = graph.nodes['bp_playback']
        last = [0.0]

        def progress() -> bool:
            now = time.monotonic()
            if now - last[0] >= 1.0:
                last[0] = now
                done = playback.counters['chunks']
                print(
                    f'\rreplay: {done} chunks played ({done / total:.0%} of the bag), '
                    f'{len(graph.messages.get(BEATS, []))} beats, {now - t0:.0f} s',
                    end='',
                    file=sys.stderr,
                    flush=True,
                )
            return False

        result = graph.run(until=lambda: progress() or graph.ended(), timeout=args.timeout)
        if record is not None:
            graph.nodes['recorder'].finish()
    print(file=sys.stderr)
    if args.png or record is not None:
        png = _replay_figure(result, Path(args.png) if args.png else record.parent / 'beat.png')
        if png:
            print(f'wrote {png}')
    beats = result.messages.get(BEATS, [])
    summary = summarise_beats(beats)
    print(
        f'replayed {args.bag}: {playback.counters["samples"]} samples in '
        f'{playback.counters["chunks"]} chunks, {result.wall_s:.1f} s wall'
    )
    if record is not None:
        rec = bm.bag_info(record)
        print(f'recorded {record}: {rec.message_count} messages on {len(rec.topics)} topics')
    if args.json:
        print(json.dumps(_jsonable({'summary': summary})))
    else:
        feats = argparse.Namespace(
            simulated=False,
            sample_rate=float(result.messages['/bp/aortic'][0].sample_rate),
            spans=[],
        )
        _print_summary(Path(args.bag), feats, summary, 'limb BCG from the ROS graph')
    return EXIT_OK


def _replay_figure(result: Any, path: Path) -> Path | None:
    """Fig. 3-like PNG of the first valid beat, from the streams the graph published."""
    from bcg_nodes.bags import BEATS, FORCE, LIMB, PRESSURE
    from bcg_nodes.core.pipeline import Simulation
    from bcg_nodes.plots import plot_beat

    streams = {t: result.chunks(t) for t in (PRESSURE, FORCE, LIMB)}
    if any(len(s.segments) != 1 for s in streams.values()):
        return None  # gaps: no single time base to draw on
    p, f, limb = (streams[t].segments[0] for t in (PRESSURE, FORCE, LIMB))
    n = min(p.n_samples, f.n_samples, limb.n_samples)
    beat = next((b for b in result.messages.get(BEATS, []) if b.valid), None)
    if beat is None or not (
        p.first_sample_index == f.first_sample_index == limb.first_sample_index
    ):
        return None
    nan = np.full(n, np.nan)
    sim = Simulation(
        p.sample_rate,
        *(p.signals[k][:n] for k in ('p0_inlet', 'p1_arch', 'p2_outlet')),
        f.signals['force'][:n],
        nan,
        nan,
        limb.signals['scale_displacement'][:n],
        limb.signals['wrist_displacement'][:n],
        limb.signals['wrist_acceleration'][:n],
    )
    onset = beat.onset_time * p.sample_rate - p.first_sample_index
    return plot_beat(
        sim,
        onset,
        onset + beat.duration * p.sample_rate,
        path,
        record=beat,
        title=f'beat {beat.beat_index}, from the ROS graph',
    )


def _paper(args: argparse.Namespace) -> int:
    from bcg_nodes import paper

    targets = {
        k: v
        for k, v in (
            ('target_mean_mmhg', args.target_map_mmhg),
            ('target_diastolic_mmhg', args.target_dbp_mmhg),
        )
        if v is not None
    }
    paper.run(
        args.out,
        n_subjects=args.subjects,
        duration=args.duration,
        fs=args.fs,
        seed=args.seed,
        **targets,
    )
    print(
        f'wrote {Path(args.out) / "report.md"}, {Path(args.out) / "results.json"} and the figures'
    )
    return EXIT_OK


def _node(args: argparse.Namespace) -> int:
    from bcg_nodes.harness import node_class
    from bcg_nodes.nodes.runner import run_node

    return run_node(node_class(args.name), args.ros_args)


def _run(argv: Sequence[str]) -> int:
    """Run another subcommand as if from the command line."""
    args = _parser().parse_args(list(argv))
    return args.run(args)


# --- bcg info / echo -----------------------------------------------------------------------


def _info(args: argparse.Namespace) -> int:
    info = bm.bag_info(args.bag)
    if args.json:
        print(
            json.dumps(
                {
                    'path': str(info.path),
                    'message_count': info.message_count,
                    'start_ns': info.start_ns,
                    'end_ns': info.end_ns,
                    'duration_s': info.duration_s,
                    'topics': [
                        {'topic': t.topic, 'type': t.msgtype, 'count': t.count} for t in info.topics
                    ],
                }
            )
        )
        return EXIT_OK
    print(f'bag:       {info.path}')
    print(f'messages:  {info.message_count}')
    print(f'duration:  {info.duration_s:.3f} s')
    print(f'start:     {info.start_ns / 1e9:.9f} s')
    print('topics:')
    width = max((len(t.topic) for t in info.topics), default=0)
    for t in info.topics:
        print(f'  {t.topic:<{width}}  {t.count:>8} msgs  {t.msgtype}')
    return EXIT_OK


def _summarise(value: Any, full: bool) -> Any:
    """Long arrays become {n, min, max, first}; NaN becomes null (valid JSON)."""
    if isinstance(value, dict):
        return {k: _summarise(v, full) for k, v in value.items()}
    if isinstance(value, list):
        if not full and len(value) > 8 and all(isinstance(v, float) for v in value):
            a = np.asarray(value)
            finite = a[np.isfinite(a)]
            return {
                'n': a.size,
                'min': float(finite.min()) if finite.size else None,
                'max': float(finite.max()) if finite.size else None,
                'first': _jsonable(value[:3]),
            }
        return [_summarise(v, full) for v in value]
    return _jsonable(value)


def _echo(args: argparse.Namespace) -> int:
    for item in bm.read_messages(args.bag, topics=args.topic or None):
        body = _summarise(bm.as_mapping(item.msg), args.full)
        if args.json:
            print(
                json.dumps(
                    {
                        'topic': item.topic,
                        'type': item.msgtype,
                        'log_time_ns': item.log_time_ns,
                        'msg': body,
                    }
                )
            )
        else:
            print(f'--- {item.topic} [{item.msgtype}] at {item.log_time_ns / 1e9:.6f} s')
            print(json.dumps(body, indent=2))
    return EXIT_OK


# --- entry point ---------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='bcg',
        description='limb-bcg: aortic blood pressure -> limb ballistocardiogram '
        '(ROS 2 Jazzy). Units are SI throughout (Pa, N, m, m/s^2, s).',
    )
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def command(
        name: str,
        run: Callable[[argparse.Namespace], int],
        help_: str,
        parent: Any = sub,
        passthrough: bool = False,
    ) -> argparse.ArgumentParser:
        p = parent.add_parser(name, help=help_, description=help_, add_help=not passthrough)
        p.set_defaults(run=run)
        return p

    def param_option(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            '--param',
            action='append',
            default=[],
            metavar='NAME=VALUE',
            help='model parameter in SI units, e.g. k5=900e3 or area_ascending=6e-4 (repeatable)',
        )

    def out_options(p: argparse.ArgumentParser, default: str | None) -> None:
        p.add_argument(
            '--out',
            default=default,
            required=default is None,
            help='bag directory to write' + (' (default: %(default)s)' if default else ''),
        )
        p.add_argument('--overwrite', action='store_true', help='replace an existing bag')
        p.add_argument(
            '--chunk', type=int, default=50, help='samples per message (default: %(default)s)'
        )

    p = command(
        'demo',
        _demo,
        'main job: the shipped sample BP bag through the model, '
        'bag + figure + per-beat wave summary',
    )
    p.add_argument(
        '--bag',
        default=str(Path(__file__).resolve().parents[1] / 'bags' / 'representative'),
        help='BP bag (default: %(default)s)',
    )
    p.add_argument('--out', default='out/demo', help='output directory (default: %(default)s)')

    p = command(
        'replay',
        _replay,
        'run the whole graph in one process on a BP bag, record '
        'every topic, print the beat-feature summary',
    )
    p.add_argument('bag', type=Path, help='BP bag (rosbag2 directory or .mcap)')
    p.add_argument('--record', help='directory to record every topic into (OUT/bag)')
    p.add_argument(
        '--rate',
        type=float,
        default=0.0,
        help='playback rate: 1.0 real time, 0 = as fast as the graph consumes (default)',
    )
    p.add_argument(
        '--chunk', type=int, default=0, help='re-chunk to this many samples (default: as recorded)'
    )
    p.add_argument('--topic', help='pressure topic in the bag (default: the only one)')
    p.add_argument('--json', action='store_true', help='the summary as JSON')
    p.add_argument('--png', help='figure of one beat (default with --record: OUT_DIR/beat.png)')
    p.add_argument('--timeout', type=float, default=3600.0, help='give up after this many s')

    p = command(
        'monitor',
        _passthrough_monitor,
        'live view of the graph: rates, latency, gaps and '
        'drops, the last beat, node health (Ctrl-C stops)',
        passthrough=True,
    )
    p.add_argument(
        'args', nargs=argparse.REMAINDER, help='[--json] [--ros-args -p window_s:=5.0 ...]'
    )

    p = command('paper', _paper, "reproduce the paper's analyses: report.md, results.json, PNGs")
    p.add_argument('--out', default='out/paper', help='directory (default: %(default)s)')
    p.add_argument('--subjects', type=int, default=20, help='cohort size (default: 20)')
    p.add_argument('--duration', type=float, default=30.0, help='s of BP per subject')
    p.add_argument('--fs', type=float, default=500.0, help='sample rate, Hz')
    p.add_argument('--seed', type=int, default=2019, help='cohort seed')
    p.add_argument(
        '--target-map-mmhg',
        type=float,
        default=None,
        help='BP standardisation: group-average mean pressure, mmHg (default: '
        "young healthy adults like the paper's Data 2, paper.TARGET_MEAN_MMHG)",
    )
    p.add_argument(
        '--target-dbp-mmhg',
        type=float,
        default=None,
        help='BP standardisation: group-average diastolic pressure, mmHg '
        '(default: paper.TARGET_DIASTOLIC_MMHG)',
    )

    p = command(
        'record',
        _passthrough_record,
        'record topics into an MCAP bag (crash-safe; Ctrl-C closes '
        'it): bcg record --out DIR [--topics T ...] [--regex R]',
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='recorder options (--help for them)')
    bag = sub.add_parser('bag', help='bag tools', description='bag tools')
    bsub = bag.add_subparsers(dest='tool', required=True, metavar='TOOL')
    p = command(
        'repair',
        _passthrough_repair,
        'make a bag left by a killed recorder readable again: bcg bag repair BAG [--out OUT]',
        bsub,
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='BAG [--out OUT]')

    p = command(
        'bench',
        _passthrough_bench,
        'benchmarks: speed and memory, each as a ratio '
        'to its floor measured in the same run (--json, --quick)',
        passthrough=True,
    )
    p.add_argument('args', nargs=argparse.REMAINDER, help='[--json] [--quick]')

    p = command('node', _node, 'run one node of the graph as this process (Ctrl-C stops it)')
    p.add_argument(
        'name',
        choices=['bp_playback', 'aorta', 'body', 'wave_analysis', 'recorder', 'monitor'],
        help='node',
    )
    p.add_argument(
        'ros_args',
        nargs=argparse.REMAINDER,
        help='--ros-args -p name:=value -r from:=to ... (ROS 2 syntax)',
    )

    p = command(
        'model', _model, 'modal frequencies (Hz), damping ratios and DC gains of the body model'
    )
    param_option(p)
    p.add_argument('--json', action='store_true', help='one JSON object')

    p = command(
        'simulate',
        _simulate,
        'BP -> force BCG -> limb BCG: write a bag with every '
        'stream and the beat features, and a Fig. 3-like PNG',
    )
    p.add_argument('--bp', type=Path, help='BP bag to use (default: generate BP)')
    p.add_argument('--topic', help='pressure topic in --bp (default: the only one)')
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
    p.add_argument('--duration', type=float, default=30.0, help='seconds of generated BP')
    p.add_argument('--fs', type=float, default=1000.0, help='sample rate, Hz (generated BP)')
    p.add_argument('--seed', type=int, default=0, help='random seed (variability)')
    p.add_argument(
        '--no-variability', dest='variability', action='store_false', help='identical beats'
    )
    param_option(p)
    out_options(p, 'out/simulated')
    p.add_argument(
        '--png',
        default='out/simulated.png',
        help='figure of one beat (default: %(default)s; empty to skip)',
    )

    p = command(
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

    bp_sites = ['aortic_root', 'brachial', 'radial', 'femoral', 'finger']
    imp = sub.add_parser(
        'import',
        help='recorded BP -> BP bag',
        description='recorded BP -> '
        'BP bag. One site (aortic root by default, or --site brachial / '
        'radial / femoral / finger: aortic root estimated first) gives P1 and '
        'P2 by propagation along the arterial tree; three sites are P0, P1, P2.',
    )
    isub = imp.add_subparsers(dest='format', required=True, metavar='FORMAT')
    p = command('csv', _import, 'import a CSV file', isub)
    p.add_argument('source', help='CSV file with a header row')
    p.add_argument(
        '--columns',
        default='p0',
        help='pressure column(s): one name, or three '
        'comma-separated for P0,P1,P2 (default: %(default)s)',
    )
    p.add_argument('--unit', help='pressure unit, mmHg, kPa or Pa (or in the header: "p0 [mmHg]")')
    p.add_argument('--fs', type=float, help='sample rate, Hz, when there is no time column')
    p.add_argument('--time-column', help='time column (s, or "t [ms]")')
    p.add_argument(
        '--resample', action='store_true', help='resample irregular timing (default: refuse it)'
    )
    p = command('wfdb', _import, 'import a PhysioNet WFDB record', isub)
    p.add_argument('source', help='record path without extension')
    p.add_argument(
        '--channel',
        default='ABP',
        help='channel name or index, or three comma-separated (default: %(default)s)',
    )
    for p in (isub.choices['csv'], isub.choices['wfdb']):
        p.add_argument(
            '--site',
            default='aortic_root',
            choices=bp_sites,
            help='where a one-site pressure was measured (default: %(default)s)',
        )
        p.add_argument(
            '--pwv',
            type=float,
            default=7.0,
            help='aortic PWV of the arterial '
            'tree used for one-site records, m/s (default: %(default)s)',
        )
        out_options(p, None)

    p = command('sample-bags', _sample_bags, 'rebuild the shipped sample BP bags (seeded)')
    p.add_argument('--out', default='bags', help='directory (default: %(default)s)')

    p = command('info', _info, 'show the topics, types, message counts and time span of a bag')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='one JSON object instead of a table')

    p = command('echo', _echo, 'print the messages of a bag, in log-time order')
    p.add_argument('bag', type=Path, help='rosbag2 bag directory or .mcap file')
    p.add_argument('--topic', action='append', help='only this topic (repeatable)')
    p.add_argument('--json', action='store_true', help='one JSON line per message')
    p.add_argument('--full', action='store_true', help='print whole arrays, not summaries')
    return parser


def _passthrough_record(argv: list[str]) -> int:
    from bcg_nodes.nodes.recorder import record_main

    return record_main(argv)


def _passthrough_repair(argv: list[str]) -> int:
    from bcg_nodes.recording import repair_main

    return repair_main(argv)


def _passthrough_monitor(argv: list[str]) -> int:
    from bcg_nodes.nodes.monitor import monitor_main

    return monitor_main(argv)


def _passthrough_bench(argv: list[str]) -> int:
    from bcg_nodes.bench import main as bench_main

    return bench_main(argv)


_PASSTHROUGH = {
    ('record',): (1, _passthrough_record),
    ('bag', 'repair'): (2, _passthrough_repair),
    ('monitor',): (1, _passthrough_monitor),
    ('bench',): (1, _passthrough_bench),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``bcg`` command line; returns the exit code."""
    ensure_local_discovery()
    argv = list(sys.argv[1:] if argv is None else argv)
    passthrough = _PASSTHROUGH.get(tuple(argv[:2])) or _PASSTHROUGH.get(tuple(argv[:1]))
    if passthrough is not None:  # these parse their own options (and --ros-args)
        depth, run = passthrough
        return run(argv[depth:])
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except (bm.BagError, ValueError, FileNotFoundError, KeyError) as exc:
        print(f'bcg {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `bcg echo ... | head`
        sys.stderr.close()
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
