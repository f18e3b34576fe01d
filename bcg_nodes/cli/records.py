"""``bcg import csv`` and ``bcg import wfdb``: a recorded BP file -> a BP bag."""

from __future__ import annotations

import argparse
from pathlib import Path

import bcg_msgs_py as bm
from bcg_msgs_py.spans import FLAGGED_SPANS_KEY, spans_to_json
from bcg_nodes.cli.common import EXIT_OK, Subparsers, command, out_options
from bcg_nodes.topics import PRESSURE

__all__ = ['register']

_SITES = ['aortic_root', 'brachial', 'radial', 'femoral', 'finger']
"""Where a one-site pressure may have been measured (``--site``): ``bp_import.MEASUREMENT_SITES``
written out, as importing bp_import (scipy) would slow every ``bcg`` command by ~1.5 s."""


def register(sub: Subparsers) -> None:
    """Add ``import`` with its formats ``csv`` and ``wfdb``."""
    imp = sub.add_parser(
        'import',
        help='recorded BP -> BP bag',
        description='recorded BP -> '
        'BP bag. One site (aortic root by default, or --site brachial / '
        'radial / femoral / finger: aortic root estimated first) gives P1 and '
        'P2 by propagation along the arterial tree; three sites are P0, P1, P2.',
    )
    isub = imp.add_subparsers(dest='format', required=True, metavar='FORMAT')
    csv = command(isub, 'csv', _import, 'import a CSV file')
    csv.add_argument(
        'source', help='CSV file: delimiter (, ; tab blanks), decimal comma and header detected'
    )
    csv.add_argument(
        '--columns',
        help='pressure column(s): one name, or three comma-separated for P0,P1,P2 (default: '
        'the one column not time, or p0,p1,p2; without a header columns are numbered 1, 2, ...)',
    )
    csv.add_argument(
        '--unit',
        help='pressure unit, mmHg, kPa or Pa (or in the header: "p0 [mmHg]", "p0 (kPa)", "p0_Pa")',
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
        help='import values that look like another pressure unit (default: refuse them)',
    )
    wfdb = command(isub, 'wfdb', _import, 'import a PhysioNet WFDB record')
    wfdb.add_argument('source', help='record path without extension')
    wfdb.add_argument(
        '--channel',
        default='ABP',
        help='channel name or index, or three comma-separated (default: %(default)s)',
    )
    for p in (csv, wfdb):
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


def _import(args: argparse.Namespace) -> int:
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
        channels = [int(c) if c.isdigit() else c for c in args.channel.split(',')]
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
        writer.set_custom_data('limb_bcg.source', rec.source)
        writer.set_custom_data('limb_bcg.measurement_site', rec.site)
        writer.set_custom_data('limb_bcg.measured', ','.join(rec.measured))
        writer.set_custom_data('limb_bcg.estimated', ','.join(rec.estimated))
        writer.set_custom_data('limb_bcg.estimation_method', rec.method)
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
