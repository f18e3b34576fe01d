"""``bcg import csv`` and ``bcg import wfdb``: a recorded BP file -> a BP bag; with ``--signal``
(and ``bcg import bag``, a bag made elsewhere) a measured BCG -> /measured/* topics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import bcg_msgs_py as bm
from bcg_msgs_py.spans import FLAGGED_SPANS_KEY, spans_to_json
from bcg_nodes.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, command, out_options
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.topics import PRESSURE

__all__ = ['register']

_SITES = ['aortic_root', 'brachial', 'radial', 'femoral', 'finger']
"""Where a one-site pressure may have been measured (``--site``): ``bp_import.MEASUREMENT_SITES``
written out, as importing bp_import (scipy) would slow every ``bcg`` command by ~1.5 s."""
_SIGNALS = ['scale_displacement', 'scale_force', 'wrist_acceleration']
"""The measured BCG signals (``--signal``): ``measured_import.BCG_SIGNALS`` written out, as
for the sites."""
_UNITS = 'scale_displacement m, mm, µm; scale_force N; wrist_acceleration m/s^2, g, mg; or counts'
_MEASURED_ONLY = {
    'csv': ('gain', 'axis', 'ecg_column', 'ecg_unit', 'ecg_gain', 'bp_column', 'bp_unit', 'second'),
    'wfdb': (
        'unit',
        'no_unit_check',
        'gain',
        'axis',
        'ecg_channel',
        'ecg_unit',
        'ecg_gain',
        'bp_channel',
    ),
}
"""The options of a measured import (``--signal``), by format."""


def register(sub: Subparsers) -> None:
    """Add ``import`` with its formats ``csv``, ``wfdb`` and ``bag``."""
    imp = sub.add_parser(
        'import',
        help='recorded BP (or measured BCG: --signal) -> bag',
        description='recorded BP -> '
        'BP bag. One site (aortic root by default, or --site brachial / '
        'radial / femoral / finger: aortic root estimated first) gives P1 and '
        'P2 by propagation along the arterial tree; three sites are P0, P1, P2. '
        'With --signal: a measured BCG (scale or wrist; with ECG and BP if given) -> '
        '/measured/* topics in SI, on one sample grid with /bp/aortic.',
    )
    isub = imp.add_subparsers(dest='format', required=True, metavar='FORMAT')
    csv = command(isub, 'csv', _import, 'import a CSV file')
    csv.add_argument(
        'source', help='CSV file: delimiter (, ; tab blanks), decimal comma and header detected'
    )
    csv.add_argument(
        '--columns',
        help='pressure column(s): one name, or three comma-separated for P0,P1,P2 (default: '
        'the one column not time, or p0,p1,p2; without a header columns are numbered 1, 2, ...); '
        'with --signal: the BCG column, or three x,y,z of a wrist accelerometer',
    )
    csv.add_argument(
        '--unit',
        help='pressure unit, mmHg, kPa or Pa (or in the header: "p0 [mmHg]", "p0 (kPa)", "p0_Pa"); '
        f'with --signal: the BCG unit ({_UNITS})',
    )
    csv.add_argument('--fs', type=float, help='sample rate, Hz, when there is no time column')
    csv.add_argument(
        '--time-column', help='time column (default: time or t; s, or ms as "t [ms]" / "t_ms")'
    )
    csv.add_argument(
        '--resample', action='store_true', help='resample irregular timing (default: refuse it)'
    )
    csv.add_argument(
        '--no-unit-check',
        action='store_true',
        help='import values that look like another unit (default: refuse them)',
    )
    wfdb = command(isub, 'wfdb', _import, 'import a PhysioNet WFDB record')
    wfdb.add_argument('source', help='record path without extension')
    wfdb.add_argument(
        '--channel',
        help='channel name or index, or three comma-separated (default: ABP; with --signal: '
        'the BCG channel, or three x,y,z)',
    )
    wfdb.add_argument(
        '--unit', help=f"with --signal: the BCG channel unit, if not the header's ({_UNITS})"
    )
    wfdb.add_argument(
        '--no-unit-check',
        action='store_true',
        help='with --signal: import values that look like another unit (default: refuse them)',
    )
    wfdb.add_argument('--ecg-channel', help='with --signal: an ECG channel (name or index)')
    wfdb.add_argument(
        '--bp-channel',
        help="with --signal: a BP channel (name or index; its unit the header's), onto "
        '/bp/aortic through the BP import (--site, --pwv)',
    )
    csv.add_argument(
        '--ecg-column', help='with --signal: an ECG column (in FILE, else in --second)'
    )
    csv.add_argument(
        '--bp-column',
        help='with --signal: a BP column (in FILE, else in --second), onto /bp/aortic on the '
        "BCG's sample grid through the BP import (--site, --pwv)",
    )
    csv.add_argument('--bp-unit', help='with --bp-column: mmHg, kPa or Pa (unless in the header)')
    csv.add_argument(
        '--second',
        metavar='FILE',
        help='with --signal: a second CSV on the same clock (its time column on the first '
        "file's time axis) holding the --ecg-column / --bp-column not in FILE; resampled "
        "onto FILE's grid",
    )
    bag = command(isub, 'bag', _import, 'import a measured BCG from a bag made elsewhere')
    bag.add_argument('source', help='a rosbag2 directory (MCAP or sqlite3) or an .mcap file')
    bag.add_argument('--topic', required=True, help='the BCG topic, in full (e.g. /imu)')
    bag.add_argument(
        '--field',
        required=True,
        metavar='F[,F2,F3]',
        help='its numeric field, by dotted path (data, vector.x), or three x,y,z of a wrist '
        'accelerometer (linear_acceleration.x,linear_acceleration.y,linear_acceleration.z)',
    )
    bag.add_argument('--unit', help=f'the BCG unit: a bag does not say it ({_UNITS})')
    bag.add_argument(
        '--resample',
        action='store_true',
        help='resample irregular message times onto a uniform grid (default: refuse them)',
    )
    bag.add_argument(
        '--no-unit-check',
        action='store_true',
        help='import values that look like another unit (default: refuse them)',
    )
    bag.add_argument('--ecg-topic', help='an ECG topic (its rate any: onto the BCG grid)')
    bag.add_argument('--ecg-field', help='with --ecg-topic: its numeric field (e.g. data)')
    bag.add_argument('--bp-topic', help='a BP topic, onto /bp/aortic through the BP import')
    bag.add_argument('--bp-field', help='with --bp-topic: its numeric field')
    bag.add_argument('--bp-unit', help='with --bp-topic: mmHg, kPa or Pa')
    bag.add_argument(
        '--namespace',
        default='',
        metavar='NS',
        help='write the imported topics under /NS (a subject, e.g. subject_03)',
    )
    for p in (csv, wfdb, bag):
        _measured_options(p, required=p is bag)
    for p in (csv, wfdb, bag):
        p.add_argument(
            '--site',
            default='aortic_root',
            choices=_SITES,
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


def _measured_options(p: argparse.ArgumentParser, required: bool = False) -> None:
    """The options of a measured import that every format has (`required`: ``--signal``)."""
    p.add_argument(
        '--signal',
        required=required,
        choices=_SIGNALS,
        help='import a measured BCG instead of BP: onto /measured/<signal> in SI (m, N, m/s^2)',
    )
    p.add_argument(
        '--gain', type=float, help='with --unit counts: the SI value of one count (N, m, m/s^2)'
    )
    p.add_argument(
        '--axis',
        metavar='X,Y,Z|estimate',
        help='three axes: the head-to-foot axis in the sensor frame, pointing headward, or '
        "'estimate' (default: the first principal axis of the 0.7-20 Hz band, its sign "
        'from gravity)',
    )
    p.add_argument('--ecg-unit', help='the ECG unit, V, mV, µV or counts (unless in the header)')
    p.add_argument('--ecg-gain', type=float, help='with --ecg-unit counts: V per count')


def _import(args: argparse.Namespace) -> int:
    if args.signal is not None:
        return _import_measured(args)
    given = [n for n in _MEASURED_ONLY[args.format] if getattr(args, n) not in (None, False)]
    if given:
        flags = ', '.join('--' + n.replace('_', '-') for n in given)
        verb = 'needs' if len(given) == 1 else 'need'
        print(
            f'bcg import {args.format}: {flags} {verb} --signal (a measured BCG)', file=sys.stderr
        )
        return EXIT_USAGE
    from bcg_nodes.bags import write_pressure_stream
    from bcg_nodes.core import bp_import
    from bcg_nodes.core.arteries import ArterialParams

    tree = dict(site=args.site, arteries=ArterialParams(aortic_pwv=args.pwv))
    source = Path(args.source)
    inputs = [source] if args.format == 'csv' else [source.with_suffix(s) for s in ('.hea', '.dat')]
    out = Path(args.out)
    bm.check_output(out, overwrite=args.overwrite, inputs=inputs)  # before the long read
    if args.format == 'csv':
        columns = args.columns.split(',') if args.columns is not None else None
        rec = bp_import.stream_csv(
            args.source,
            columns=columns,
            unit=args.unit,
            fs=args.fs,
            time_column=args.time_column,
            resample=args.resample,
            unit_check=not args.no_unit_check,
            **tree,
        )
    else:
        channel = 'ABP' if args.channel is None else args.channel
        channels = [int(c) if c.isdigit() else c for c in channel.split(',')]
        rec = bp_import.stream_wfdb(
            args.source, channels=channels if len(channels) > 1 else channels[0], **tree
        )
    with bm.BagWriter(out, overwrite=args.overwrite, inputs=inputs) as writer:
        n = write_pressure_stream(  # chunk by chunk: memory flat in the record's length
            writer,
            rec.chunks(),
            rec.fs,
            chunk_size=args.chunk,
            start_ns=max(0, round(rec.start_time * 1e9)),
            frame_id=Path(args.source).name,
        )
        _bp_metadata(writer, rec)
        writer.set_custom_data(FLAGGED_SPANS_KEY, spans_to_json(rec.flags))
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
    print(f'wrote {out}: {n} pressure messages on {PRESSURE}')
    return EXIT_OK


def _bp_metadata(writer: bm.BagWriter, rec: Any) -> None:
    """A BP record's description (source, site, measured / estimated, method) in the bag."""
    writer.set_custom_data('limb_bcg.source', rec.source)
    writer.set_custom_data('limb_bcg.measurement_site', rec.site)
    writer.set_custom_data('limb_bcg.measured', ','.join(rec.measured))
    writer.set_custom_data('limb_bcg.estimated', ','.join(rec.estimated))
    writer.set_custom_data('limb_bcg.estimation_method', rec.method)


def _axis(text: str | None) -> list[float] | str | None:
    """``--axis``: None, ``'estimate'`` or three numbers."""
    if text is None or text.strip().lower() == 'estimate':
        return None if text is None else 'estimate'
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        values = []
    if len(values) != 3:
        raise ParameterError(f"--axis takes x,y,z (three numbers) or 'estimate', got {text!r}")
    return values


def _import_measured(args: argparse.Namespace) -> int:
    """``bcg import csv|wfdb|bag --signal S``: a measured BCG (ECG, BP) -> /measured/* (and
    /bp/aortic) on one sample grid."""
    from bcg_msgs_py.measured import MEASURED_KEY, write_measured
    from bcg_nodes.bags import write_pressure_stream
    from bcg_nodes.core import measured_import as mi
    from bcg_nodes.core.arteries import ArterialParams
    from bcg_nodes.topics import MEASURED_ECG, MEASURED_SCALE, MEASURED_SCALE_FORCE, MEASURED_WRIST

    topics = {
        'scale_displacement': MEASURED_SCALE,
        'scale_force': MEASURED_SCALE_FORCE,
        'wrist_acceleration': MEASURED_WRIST,
        mi.ECG: MEASURED_ECG,
    }
    source = Path(args.source)
    if args.format == 'csv':
        inputs = [source] + ([Path(args.second)] if args.second else [])
    elif args.format == 'bag':
        inputs = [source]
    else:
        inputs = [source.with_suffix(s) for s in ('.hea', '.dat')]
    out = Path(args.out)
    bm.check_output(out, overwrite=args.overwrite, inputs=inputs)
    common: dict[str, Any] = dict(
        unit=args.unit,
        gain=args.gain,
        axis=_axis(args.axis),
        ecg_unit=args.ecg_unit,
        ecg_gain=args.ecg_gain,
        unit_check=not args.no_unit_check,
        site=args.site,
        arteries=ArterialParams(aortic_pwv=args.pwv),
    )
    if args.format == 'csv':
        rec = mi.read_csv(
            args.source,
            args.signal,
            columns=args.columns.split(',') if args.columns is not None else None,
            ecg_column=args.ecg_column,
            bp_column=args.bp_column,
            bp_unit=args.bp_unit,
            second=args.second,
            fs=args.fs,
            time_column=args.time_column,
            resample=args.resample,
            **common,
        )
    elif args.format == 'bag':
        from bcg_msgs_py.foreign import read_bag

        rec = read_bag(
            args.source,
            args.signal,
            topic=args.topic,
            fields=args.field,
            ecg_topic=args.ecg_topic,
            ecg_field=args.ecg_field,
            bp_topic=args.bp_topic,
            bp_field=args.bp_field,
            bp_unit=args.bp_unit,
            resample=args.resample,
            **common,
        )
    else:
        if args.channel is None:
            raise ParameterError('bcg import wfdb --signal needs --channel (the BCG channel)')
        rec = mi.read_wfdb(
            args.source,
            args.signal,
            channels=args.channel.split(','),
            ecg_channel=args.ecg_channel,
            bp_channel=args.bp_channel,
            **common,
        )
    namespace = getattr(args, 'namespace', '')
    start_ns = max(0, round(rec.start_time * 1e9))
    streams = {topics[s]: x for s, x in rec.signals.items()}
    info = {topics[s]: i for s, i in rec.info.items()}
    with bm.BagWriter(out, overwrite=args.overwrite, inputs=inputs) as writer:
        counts = write_measured(
            writer,
            streams,
            rec.fs,
            start_ns=start_ns,
            chunk_size=args.chunk,
            frame_id=source.name,
            info=info,
            namespace=namespace,
        )
        if rec.bp is not None:
            counts[PRESSURE] = write_pressure_stream(
                writer,
                [(rec.bp.p0, rec.bp.p1, rec.bp.p2)],
                rec.fs,
                chunk_size=args.chunk,
                start_ns=start_ns,
                namespace=namespace,
                frame_id=source.name,
            )
            _bp_metadata(writer, rec.bp)
        else:
            writer.set_custom_data('limb_bcg.source', '; '.join(rec.sources))
        writer.set_custom_data(FLAGGED_SPANS_KEY, spans_to_json(rec.flags))
    for line in _measured_summary(rec, info, counts, out, MEASURED_KEY):
        print(line)
    return EXIT_OK


def _measured_summary(
    rec: Any, info: dict[str, dict[str, Any]], counts: dict[str, int], out: Path, key: str
) -> list[str]:
    """What a measured import wrote where: topics, units, gain, axis, flags."""
    lines = [
        f'source: {"; ".join(rec.sources)}',
        f'{rec.n_samples} samples at {rec.fs:g} Hz ({rec.n_samples / rec.fs:.1f} s) from '
        f'{rec.start_time:.3f} s, one sample grid for every topic',
    ]
    for topic, i in info.items():
        cols = ', '.join(repr(c) for c in i['channels'])
        what = f'{topic} ({i["unit"]}): {i["signal"]} from {cols} in {i["source_unit"]}'
        if i['gain'] is not None:
            what += f' x gain {i["gain"]:g} {i["unit"]}/count'
        if i['axis'] is not None:
            vec = ', '.join(f'{a:.3f}' for a in i['axis'])
            what += f'; projected on the head-to-foot axis ({vec})'
            est = rec.axis
            if est is not None:
                sign = (
                    f'sign from gravity, {est.gravity:+.2f} m/s^2 on it: headward when standing'
                    if est.sign_from_gravity
                    else 'sign arbitrary (gravity below 0.1 g on it)'
                )
                what += (
                    f' estimated: first principal axis of the 0.7-20 Hz band, '
                    f'{100 * est.explained:.1f} % of its variance; {sign}'
                )
            else:
                what += ' as given'
        lines.append(what)
    if rec.bp is not None:
        lines.append(
            f'{PRESSURE} (Pa): BP measured at {rec.bp.site}, measured '
            f'{", ".join(rec.bp.measured) or "none of P0, P1, P2"}; estimated '
            f'{", ".join(rec.bp.estimated) or "none"}'
        )
    for a, b in rec.flagged_intervals():
        lines.append(f'flagged: {a:8.2f}-{b:8.2f} s')
    listing = ', '.join(f'{n} on {t}' for t, n in counts.items())
    lines.append(f'wrote {out}: {listing} (messages); descriptions in custom_data {key}')
    return lines
