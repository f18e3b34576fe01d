"""``bcg import csv`` on the CSV files researchers export (issue 15, item 5).

Each file is written here the way its tool writes it (Excel's semicolons and decimal
commas, a BOM, tabs, LabChart's ``Key=`` lines, MATLAB's blank-aligned columns, pandas'
quoted header, numpy's ``# `` header, PhysioNet's quoted names over a row of units, no
header, one column), then
imported into a real bag through the ``bcg`` command (in-process for most, a subprocess
for a few) and read back: every sample and the sample rate must be the source's to the
digits written. Then the errors: several pressure columns, a header unit against
``--unit``, values in another unit than declared, each one line naming the flag.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers import bcg

import bcg_msgs_py as bm
import bcg_nodes.cli
from bcg_nodes.core import csv_layout
from bcg_nodes.core.bp_import import UNIT_CHECK_ROWS, BPImportError, read_csv, stream_csv
from bcg_nodes.core.plausibility import likely_unit, possible
from bcg_nodes.core.units import PA_PER_KPA, PA_PER_MMHG, from_pa, mmhg_to_pa

FS = 250.0
N = 1500  # 6 s


def source(n: int = N, fs: float = FS) -> tuple[np.ndarray, np.ndarray]:
    """(t in s, p in mmHg): a pulse-like wave at 72 bpm, 80 to 120 mmHg."""
    t = 2.0 + np.arange(n) / fs
    return t, 80.0 + 40.0 * np.sin(np.pi * 1.2 * t) ** 8


def lines(rows: list[str], path: Path, newline: str = '\n', bom: bool = False) -> Path:
    path.write_bytes(('\ufeff' if bom else '').encode() + (newline.join(rows) + newline).encode())
    return path


def decimal_comma(x: float, digits: int) -> str:
    return f'{x:.{digits}f}'.replace('.', ',')


# Each writer: (path, t [s], p [mmHg]) -> (file, extra flags, unit written, digits of p).
Writer = Callable[[Path, np.ndarray, np.ndarray], tuple[Path, list[str], str, int]]


def excel_semicolon(path, t, p):
    rows = ['Zeit [s];ABP [mmHg]'] + [
        f'{decimal_comma(a, 4)};{decimal_comma(b, 3)}' for a, b in zip(t, p)
    ]
    return lines(rows, path, newline='\r\n', bom=True), [], 'mmHg', 3


def tab_kpa_bom(path, t, p):
    kpa = from_pa(mmhg_to_pa(p), 'kPa')
    rows = ['time\tp0 (kPa)'] + [f'{a:.4f}\t{b:.6f}' for a, b in zip(t, kpa)]
    return lines(rows, path, bom=True), [], 'kPa', 6


def matlab_blanks(path, t, p):
    rows = ['# exported by MATLAB writematrix', ''] + [
        f'   {a:.4f}   {b:.4f}' for a, b in zip(t, p)
    ]
    rows.insert(400, '')  # a blank line inside the data
    rows.insert(700, '# a comment inside the data')
    return lines(rows, path), ['--unit', 'mmHg'], 'mmHg', 4


def one_column(path, t, p):
    return lines([f'{b:.4f}' for b in p], path), ['--fs', str(FS), '--unit', 'mmHg'], 'mmHg', 4


def one_named_column(path, t, p):
    rows = ['ABP [mmHg]'] + [f'{b:.4f}' for b in p]
    return lines(rows, path), ['--fs', str(FS)], 'mmHg', 4


def physionet(path, t, p):
    rows = ["'Elapsed time','ABP'", "'seconds','mmHg'"] + [f'{a:.3f},{b:.3f}' for a, b in zip(t, p)]
    return lines(rows, path), [], 'mmHg', 3


def pandas_quoted(path, t, p):
    rows = ['"time [s]","ABP [mmHg]"'] + [f'{float(a)!r},{float(b)!r}' for a, b in zip(t, p)]
    return lines(rows, path), [], 'mmHg', 12


def pandas_with_index(path, t, p):
    rows = [',time [s],ABP [mmHg]'] + [f'{k},{a:.5f},{b:.4f}' for k, (a, b) in enumerate(zip(t, p))]
    return lines(rows, path), [], 'mmHg', 4


def numpy_savetxt(path, t, p):
    np.savetxt(path, np.column_stack([t, p]), delimiter=',', header='time [s],p0 [mmHg]')
    return path, [], 'mmHg', 12


def suffix_units(path, t, p):
    pa = mmhg_to_pa(p)
    rows = ['t_ms,bp_Pa'] + [f'{a * 1e3:.2f},{b:.2f}' for a, b in zip(t, pa)]
    return lines(rows, path), [], 'Pa', 2


def no_header_time_and_pressure(path, t, p):
    rows = [f'{a:.4f};{decimal_comma(b, 3)}' for a, b in zip(t, p)]
    return lines(rows, path), ['--unit', 'mmHg'], 'mmHg', 3


def labchart(path, t, p):
    keys = [
        'Interval=\t0.004 s',
        'ExcelDateTime=\t4.6e4\t18/12/2026 10:00:00',
        'TimeFormat=\tStartOfBlock',
        'DateFormat=\t',
        'ChannelTitle=\tECG\tBP',
        'Range=\t2.000 mV\t200.000 mmHg',
        'UnitName=\tmV\tmmHg',
        'TopValue=\t1\t200',
        'BottomValue=\t-1\t-200',
    ]
    rows = keys + [f'{a:.3f}\t0.01\t{b:.3f}' for a, b in zip(t, p)]
    return lines(rows, path), [], 'mmHg', 3


WRITERS: dict[str, Writer] = {
    'LabChart text export: Key= lines, an ECG channel': labchart,
    'excel semicolon, decimal comma, CRLF, BOM': excel_semicolon,
    'tab, BOM, kPa in the header': tab_kpa_bom,
    'MATLAB blank-aligned, no header, comments and blank lines': matlab_blanks,
    'one column, no header, --fs': one_column,
    'one named column, --fs': one_named_column,
    "PhysioNet: 'quoted' names over a row of units": physionet,
    'pandas: quoted header': pandas_quoted,
    'pandas: its index, an unnamed column': pandas_with_index,
    'numpy savetxt: # header': numpy_savetxt,
    'name_unit headers: t_ms, bp_Pa': suffix_units,
    'no header: time; pressure with decimal comma': no_header_time_and_pressure,
}


def pressure_of(bag: Path) -> tuple[np.ndarray, set[float], list[int], int]:
    """(P0 in Pa, the sample rates, the first sample indices, the first stamp in ns)."""
    msgs = list(bm.read_messages(bag))
    p0 = np.concatenate([m.msg.p0_inlet for m in msgs])
    rates = {m.msg.sample_rate for m in msgs}
    starts = [m.msg.first_sample_index for m in msgs]
    stamp = msgs[0].msg.header.stamp
    return p0, rates, starts, stamp.sec * 10**9 + stamp.nanosec


def check_bag(bag: Path, p_mmhg: np.ndarray, unit: str, digits: int, timed: bool) -> None:
    p0, rates, starts, stamp_ns = pressure_of(bag)
    assert p0.size == p_mmhg.size
    assert starts == sorted(starts) and starts[0] == 0  # one stream, no gap
    assert len(rates) == 1 and rates.pop() == pytest.approx(FS, rel=1e-6)
    if timed:
        assert stamp_ns == pytest.approx(2e9, abs=1e3)  # the time column's start, 2 s
    written = from_pa(mmhg_to_pa(p_mmhg), unit)
    got = from_pa(p0, unit)
    np.testing.assert_allclose(got, written, rtol=1e-12, atol=0.51 * 10.0**-digits)


@pytest.mark.unit
@pytest.mark.parametrize('kind', list(WRITERS))
def test_exported_csv_imports_to_the_source_samples(tmp_path: Path, kind: str, capsys) -> None:
    t, p = source()
    path, flags, unit, digits = WRITERS[kind](tmp_path / 'bp.csv', t, p)
    bag = tmp_path / 'bag'
    assert bcg_nodes.cli.main(['import', 'csv', str(path), *flags, '--out', str(bag)]) == 0
    out = capsys.readouterr().out
    assert f'{N} samples at {FS:g} Hz' in out
    check_bag(bag, p, unit, digits, timed='--fs' not in flags)


@pytest.mark.cli
def test_excel_and_headerless_files_through_the_command(tmp_path: Path) -> None:
    t, p = source()
    for name in ('excel semicolon, decimal comma, CRLF, BOM', 'one column, no header, --fs'):
        path, flags, unit, digits = WRITERS[name](tmp_path / 'bp.csv', t, p)
        bag = tmp_path / name.split()[0]
        done = bcg('import', 'csv', path, *flags, '--out', bag)
        assert done.returncode == 0, done.stderr
        check_bag(bag, p, unit, digits, timed='--fs' not in flags)
        assert done.stdout.count('\n') >= 3 and done.stderr == ''


@pytest.mark.unit
def test_detection_of_the_delimiter_and_decimal_mark(tmp_path: Path) -> None:
    cases = {
        '1,5;80,2\n2,5;81,0\n': (';', ','),
        'a\tb\n1,5\t80,2\n': ('\t', ','),
        'time,p0\n0.0,80.2\n0.004,81\n': (',', '.'),
        '"t [s]" "p0 [mmHg]"\n 0.0   80.2\n 0.004  81\n': (' ', '.'),
        't [s] p0 [mmHg]\n0.0 80.2\n': (' ', '.'),
        'p0 [mmHg]\n80,2\n81,5\n': (None, ','),
        'p0\n80.2\n': (None, '.'),
        # one broken row does not change the delimiter (the row's error names it)
        'time,p0\n0,80\n1,81\n2,82,7\n3,83\n': (',', '.'),
    }
    for k, (text, expected) in enumerate(cases.items()):
        path = tmp_path / f'{k}.csv'
        path.write_text(text)
        with path.open(newline='') as fh:
            found = csv_layout.CsvText(fh, str(path))
            assert (found.delimiter, found.decimal) == expected, text


# --- which column ------------------------------------------------------------------------------


@pytest.mark.cli
def test_several_pressure_columns_are_listed_then_chosen(tmp_path: Path) -> None:
    t, p = source()
    rows = ['time [s],ABP [mmHg],PAP [mmHg],ECG [mV]'] + [
        f'{a:.4f},{b:.3f},{b / 4:.3f},0.1' for a, b in zip(t, p)
    ]
    path = lines(rows, tmp_path / 'two.csv')
    done = bcg('import', 'csv', path, '--out', tmp_path / 'bag')
    assert done.returncode == 1 and done.stdout == ''
    assert done.stderr.count('\n') == 1 and 'Traceback' not in done.stderr
    assert "2 columns may be the pressure: 'ABP [mmHg]', 'PAP [mmHg]'; pass --columns" in (
        done.stderr
    )
    assert not (tmp_path / 'bag').exists()
    done = bcg('import', 'csv', path, '--columns', 'abp', '--out', tmp_path / 'bag')
    assert done.returncode == 0, done.stderr
    check_bag(tmp_path / 'bag', p, 'mmHg', 3, timed=True)


@pytest.mark.unit
def test_p0_p1_p2_columns_are_the_three_sites(tmp_path: Path) -> None:
    t, p = source()
    rows = ['t,p2,p0,p1'] + [f'{a:.4f},{b - 5:.3f},{b:.3f},{b - 2:.3f}' for a, b in zip(t, p)]
    rec = read_csv(lines(rows, tmp_path / 'three.csv'), unit='mmHg')
    assert rec.measured == ('p0', 'p1', 'p2')
    for site, offset in (('p0', 0.0), ('p1', 2.0), ('p2', 5.0)):
        np.testing.assert_allclose(getattr(rec, site), mmhg_to_pa(p - offset), atol=0.0006 * 134)


@pytest.mark.unit
def test_header_unit_and_flag_that_disagree_name_both(tmp_path: Path) -> None:
    t, p = source()
    path = lines(
        ['t (ms),p0 [kPa]'] + [f'{a * 1e3:.1f},{b / 7.5:.4f}' for a, b in zip(t, p)],
        tmp_path / 'bp.csv',
    )
    with pytest.raises(
        BPImportError,
        match=r"line 1: column 'p0' is in kPa by its header but --unit mmHg was passed: drop "
        r'--unit or correct the header',
    ):
        read_csv(path, unit='mmHg')
    assert read_csv(path, unit='kPa').fs == pytest.approx(FS)  # agreeing is fine


# --- values in another unit than declared ------------------------------------------------------

FACTOR = {'Pa': 1.0, 'kPa': PA_PER_KPA, 'mmHg': PA_PER_MMHG}


@pytest.mark.unit
@pytest.mark.parametrize('where', ['header', '--unit'])
@pytest.mark.parametrize(
    ('true', 'declared'),
    [
        ('kPa', 'mmHg'),
        ('Pa', 'mmHg'),
        ('mmHg', 'kPa'),
        ('mmHg', 'Pa'),
        ('kPa', 'Pa'),
        ('Pa', 'kPa'),
    ],
)
def test_values_in_another_unit_are_refused_naming_it(
    tmp_path: Path, true: str, declared: str, where: str
) -> None:
    t, p = source()
    values = mmhg_to_pa(p) / FACTOR[true]
    header = f'time,p0 [{declared}]' if where == 'header' else 'time,p0'
    path = lines([header] + [f'{a:.4f},{v:.6g}' for a, v in zip(t, values)], tmp_path / 'bp.csv')
    unit = declared if where == '--unit' else None
    fix = f'pass --unit {true}' if where == '--unit' else f'correct its header to "p0 [{true}]"'
    with pytest.raises(BPImportError) as e:
        read_csv(path, unit=unit)
    msg = str(e.value)
    assert f"column 'p0' is in {declared} by {'its header' if unit is None else '--unit'}" in msg
    assert f'they look like {true} (' in msg and fix in msg and '--no-unit-check' in msg
    assert '\n' not in msg
    # the escape hatch imports them as declared: possible pressures, or none at all
    as_declared = values * FACTOR[declared]
    if possible(as_declared).all():
        rec = read_csv(path, unit=unit, unit_check=False)
        np.testing.assert_allclose(rec.p0, as_declared, rtol=1e-5)
    else:
        with pytest.raises(BPImportError, match='channel p0 has no valid sample'):
            read_csv(path, unit=unit, unit_check=False)


@pytest.mark.unit
def test_no_unit_check_flag_imports_as_declared(tmp_path: Path, capsys) -> None:
    t, p = source()
    kpa = mmhg_to_pa(p) / PA_PER_KPA
    path = lines(['t,p0'] + [f'{a:.4f},{v:.5f}' for a, v in zip(t, kpa)], tmp_path / 'bp.csv')
    argv = ['import', 'csv', str(path), '--unit', 'mmHg', '--out', str(tmp_path / 'bag')]
    assert bcg_nodes.cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'pass --unit kPa' in err
    assert not (tmp_path / 'bag').exists()
    assert bcg_nodes.cli.main(argv + ['--no-unit-check']) == 0
    p0, _, _, _ = pressure_of(tmp_path / 'bag')
    np.testing.assert_allclose(p0, mmhg_to_pa(np.round(kpa, 5)), rtol=1e-9)  # as mmHg


@pytest.mark.unit
def test_low_but_arterial_or_flat_records_are_not_refused(tmp_path: Path) -> None:
    t, p = source()
    for name, values in {
        'shock': 22.0 + (p - 80.0) / 4.0,  # 22-32 mmHg: low, physiological
        'flush': np.full(p.size, 0.3),  # a flushed line: flagged, not a unit error
        'mis-zeroed': np.full(p.size, -4.0),
    }.items():
        path = lines(
            ['t,p0 [mmHg]'] + [f'{a:.4f},{v:.4f}' for a, v in zip(t, values)],
            tmp_path / f'{name}.csv',
        )
        rec = read_csv(path)
        np.testing.assert_allclose(rec.p0[np.isfinite(values)], mmhg_to_pa(values), atol=0.1)


@pytest.mark.unit
def test_likely_unit() -> None:
    rng = np.random.default_rng(3)
    wave = 70.0 + 50.0 * rng.random(2000)  # 70-120 mmHg
    assert likely_unit(wave, 'mmHg') is None
    assert likely_unit(wave * PA_PER_MMHG / PA_PER_KPA, 'mmHg') == 'kPa'
    assert likely_unit(wave * PA_PER_MMHG, 'mmHg') == 'Pa'
    assert likely_unit(wave, 'kPa') == likely_unit(wave, 'Pa') == 'mmHg'
    assert likely_unit(wave * PA_PER_MMHG, 'kPa') == 'Pa'
    assert likely_unit(np.r_[wave, [np.nan] * 3000, [1e9] * 100], 'mmHg') is None  # median
    assert likely_unit(np.full(10, np.nan), 'mmHg') is None
    assert likely_unit(np.full(10, 5.0), 'mmHg') is None  # 5 kPa = 38 mmHg: not typical
    assert likely_unit(np.full(10, 6.0), 'mmHg') == 'kPa'  # 45 mmHg


@pytest.mark.unit
def test_unit_check_reads_the_same_rows_at_any_chunk_size(tmp_path: Path) -> None:
    n = UNIT_CHECK_ROWS + 3000
    t, p = source(n)
    good = lines(['t,p0 [mmHg]'] + [f'{a:.4f},{b:.3f}' for a, b in zip(t, p)], tmp_path / 'g.csv')
    kpa = mmhg_to_pa(p) / PA_PER_KPA
    bad = lines(['t,p0 [mmHg]'] + [f'{a:.4f},{b:.4f}' for a, b in zip(t, kpa)], tmp_path / 'b.csv')
    records, errors = [], set()
    for rows in (7, 1000, UNIT_CHECK_ROWS, 1 << 16):
        records.append(read_csv(good, chunk_rows=rows))
        with pytest.raises(BPImportError) as e:
            stream_csv(bad, chunk_rows=rows)  # refused before any chunk is read
        errors.add(str(e.value))
    assert len(errors) == 1 and f'in the first {UNIT_CHECK_ROWS} rows' in errors.pop()
    for rec in records:
        assert rec.n_samples == n and rec.fs == records[0].fs and rec.flags == records[0].flags
        np.testing.assert_array_equal(rec.p0, records[0].p0)
        np.testing.assert_array_equal(rec.p2, records[0].p2)


# --- errors name the flags ---------------------------------------------------------------------


@pytest.mark.unit
def test_errors_name_flags_not_python_arguments(tmp_path: Path, capsys) -> None:
    t, p = source()
    plain = lines(['t,p0'] + [f'{a:.4f},{b:.3f}' for a, b in zip(t, p)], tmp_path / 'a.csv')
    untimed = lines(['p0 [mmHg]'] + [f'{b:.3f}' for b in p], tmp_path / 'b.csv')
    clock = lines(
        ['time,p0 [mmHg]'] + [f'0:{a:06.3f},{b:.3f}' for a, b in zip(t, p)], tmp_path / 'c.csv'
    )
    in_ms = lines([f'{a * 1e3:.0f} {b:.3f}' for a, b in zip(t, p)], tmp_path / 'd.csv')
    cases = [
        ([plain], '--unit', "column 'p0' has no unit: pass --unit"),
        ([untimed], '--fs', 'no time column (named time or t, or in s or ms) and no sample rate'),
        ([plain, '--unit', 'mmHg', '--columns', 'p0,t'], '--columns', 'give one name'),
        ([plain, '--unit', 'mmHg', '--fs', '100', '--time-column', 't'], '--fs 100', 'contradicts'),
        ([plain, '--unit', 'mmHg', '--time-column', 'x'], '--time-column', "no column 'x'"),
        ([clock], '--fs', "'0:02.000' is not a number but a clock time"),
        ([in_ms, '--unit', 'mmHg'], '--fs', "the time column '1' in s gives 0.25 Hz, too slow"),
    ]
    for args, flag, said in cases:
        argv = ['import', 'csv', *map(str, args), '--out', str(tmp_path / 'bag')]
        assert bcg_nodes.cli.main(argv) == 1, args
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and flag in err and said in err, err
        assert f'{args[0]}: ' in err  # the file named
        assert not any(f'{name}=' in err for name in ('unit', 'fs', 'columns', 'time_column'))


# --- --resample, streamed ----------------------------------------------------------------------


@pytest.mark.unit
def test_resample_streams_the_same_grid_at_any_chunk_size(tmp_path: Path) -> None:
    """An irregular file (jitter up to 40 % of the interval, holes of 3 and 40 intervals)
    resampled at 7, 1000 and 65536 rows a time: the median interval is numpy's exactly, the
    samples are linear interpolation (np.interp) with the holes missing, and equal bit for bit
    whatever the chunking (the time column is not loaded whole)."""
    rng = np.random.default_rng(11)
    n, dt = 70_000, 1 / FS
    t = 1.0 + np.arange(n) * dt + rng.uniform(-0.2, 0.2, n) * dt
    keep = np.ones(n, bool)
    keep[5000:5002] = keep[40000:40039] = False
    t = t[keep]
    p = 100.0 + 20.0 * np.sin(2 * np.pi * 1.1 * t)
    path = lines(
        ['t,p0 [mmHg]'] + [f'{a!r},{b!r}' for a, b in zip(t.tolist(), p.tolist())],
        tmp_path / 'irregular.csv',
    )
    med = float(np.median(np.diff(t)))
    records = []
    for rows in (7, 1000, 1 << 16):
        with pytest.warns(csv_layout_warning(), match='resampled linearly'):
            records.append(read_csv(path, resample=True, chunk_rows=rows))
    first = records[0]
    assert first.fs == 1.0 / med and first.start_time == t[0]
    grid = t[0] + np.arange(int(np.floor((t[-1] - t[0]) / med + 1e-9)) + 1) * med
    assert first.n_samples == grid.size
    expected = mmhg_to_pa(np.interp(grid, t, p))
    j = np.searchsorted(t, grid, side='right') - 1
    gap = np.zeros(grid.size, bool)  # inside the holes: missing samples, filled
    inside = j < t.size - 1
    gap[inside] = (t[j[inside] + 1] - t[j[inside]] > 1.5 * med) & (grid[inside] > t[j[inside]])
    assert 39 <= gap.sum() <= 43  # 3 and 40 jittered intervals long: about 2 + 39 points
    np.testing.assert_allclose(first.p0[~gap], expected[~gap], rtol=0, atol=1e-9)
    missing = [f for f in first.flags if f.reason in ('nan_interpolated', 'nan_gap')]
    assert len(missing) == 2
    for rec in records[1:]:
        np.testing.assert_array_equal(rec.p0, first.p0)
        np.testing.assert_array_equal(rec.p2, first.p2)
        assert rec.flags == first.flags and rec.fs == first.fs


def csv_layout_warning() -> type[Warning]:
    from bcg_nodes.core.bp_import import IrregularSamplingWarning

    return IrregularSamplingWarning
