"""Import of recorded BP: CSV and WFDB, units, bad input, artefact flags (real record), the
measurement site and the central estimate of a peripheral record."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import wfdb

import bcg_msgs_py as bm
from bcg_nodes.bags import write_pressure, write_pressure_stream
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.bp_import import (
    DEFAULT_ARTERIES,
    MEASUREMENT_SITES,
    MIN_DURATION,
    PERIPHERAL_SITES,
    BPImportError,
    IrregularSamplingWarning,
    from_arrays,
    read_csv,
    read_wfdb,
    stream_arrays,
    stream_wfdb,
)
from bcg_nodes.core.propagation import PressurePropagator
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.core.units import PA_PER_MMHG, mmhg_to_pa, pa_to_mmhg
from bcg_nodes.samples import shared_record

pytestmark = pytest.mark.unit

RECORD = shared_record()
FS = 250.0


@pytest.fixture(scope='module')
def waves() -> AorticWaves:
    return simulate(Subject(heart_rate_bpm=68.0), FS, 8.0, variability=Variability.typical(), rng=1)


def write_csv(path: Path, header: list[str], columns: list[np.ndarray], fmt: str = '%.6f') -> Path:
    """Write columns the plain way (numpy), independent of the reader."""
    np.savetxt(
        path, np.column_stack(columns), delimiter=',', header=','.join(header), comments='', fmt=fmt
    )
    return path


def reasons(rec) -> list[str]:
    return [f.reason for f in rec.flags]


def outlet_lag(rec, fs: float) -> int:
    """Samples of the record's tree's P0 -> P2 (iliac bifurcation) wave-front delay."""
    return int(np.ceil(ArterialTree(rec.arteries).site_transit('iliac_bifurcation') * fs))


# --- CSV round trips ---------------------------------------------------------------------------


def test_csv_round_trip_one_site_in_mmhg(tmp_path: Path, waves: AorticWaves) -> None:
    t = waves.time + 12.5
    path = write_csv(
        tmp_path / 'bp.csv', ['time [s]', 'P0 [mmHg]'], [t, pa_to_mmhg(waves.p0)], fmt='%.9f'
    )
    rec = read_csv(path)
    assert rec.fs == pytest.approx(FS, rel=1e-9)
    assert rec.start_time == pytest.approx(12.5, abs=1e-9)
    # the default site is the aortic root, and the record says so
    assert rec.site == 'aortic_root'
    assert rec.measured == ('p0',) and rec.estimated == ('p1', 'p2')
    assert rec.arteries == DEFAULT_ARTERIES
    np.testing.assert_allclose(rec.p0, waves.p0, rtol=0, atol=1e-6 * PA_PER_MMHG)
    # P1, P2 come from the arterial tree: P0 streamed through it, not delayed copies of P0
    p1, p2 = PressurePropagator(FS, ArterialTree(rec.arteries)).process(rec.p0)
    np.testing.assert_allclose(rec.p1, p1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.p2, p2, rtol=0, atol=1e-9)
    lag = outlet_lag(rec, FS)
    settle = PressurePropagator(FS, ArterialTree(rec.arteries)).settling_samples(0.01)
    assert settle > lag  # the tree's memory outlasts the wave-front delay
    assert reasons(rec) == ['propagation_warmup']
    assert rec.flags[0].start == 0 and rec.flags[0].stop == max(lag, settle)
    assert "'p0' (mmHg)" in rec.source and 'arterial tree' in rec.source
    assert 'measured at the aortic root' in rec.source and 'P0 measured' in rec.source
    assert 'aortic PWV 7.0 m/s' in rec.method and rec.method in rec.source


def test_one_site_import_is_the_tree_not_a_delayed_copy(tmp_path: Path, waves: AorticWaves) -> None:
    """With the simulated subject's own tree, import gives back the simulated P1 and P2."""
    path = write_csv(
        tmp_path / 'bp.csv',
        ['time [s]', 'P0 [mmHg]'],
        [waves.time, pa_to_mmhg(waves.p0)],
        fmt='%.9f',
    )
    rec = read_csv(path, arteries=waves.arteries)
    assert rec.arteries == waves.arteries
    assert rec.waves().delays == pytest.approx(waves.delays, rel=1e-12)
    # The import starts the tree at rest at P0's first value; the simulation had beats before
    # the record. Once that memory has died out (well within 1 s), both are one filter.
    settled = int(1.0 * FS)
    for site in ('p1', 'p2'):
        np.testing.assert_allclose(
            getattr(rec, site)[settled:],
            getattr(waves, site)[settled:],
            rtol=0,
            atol=mmhg_to_pa(0.05),
        )
    # ... and that filter is not a delay: P2 is amplified and reshaped, its mean does not rise
    lag = outlet_lag(rec, FS)
    k2 = int(round(waves.delays[1] * FS))
    copy = pa_to_mmhg(rec.p2[lag:] - rec.p0[lag - k2 : rec.n_samples - k2])
    assert np.abs(copy).max() > 5.0
    p0, p2 = pa_to_mmhg(rec.p0[settled:]), pa_to_mmhg(rec.p2[settled:])
    assert 1.05 < np.ptp(p2) / np.ptp(p0) < 1.8
    assert p2.mean() <= p0.mean() + 1e-6


def test_csv_round_trip_three_sites_with_declared_rate_and_unit(
    tmp_path: Path, waves: AorticWaves
) -> None:
    kpa = [getattr(waves, s) / 1000.0 for s in ('p0', 'p1', 'p2')]
    path = write_csv(tmp_path / 'three.csv', ['root', 'arch', 'outlet'], kpa, fmt='%.8f')
    rec = read_csv(path, columns=['root', 'arch', 'outlet'], unit='kPa', fs=FS)
    assert rec.measured == ('p0', 'p1', 'p2') and rec.estimated == ()
    assert rec.arteries is None and rec.method == '' and rec.site == 'aortic_root'
    for site in ('p0', 'p1', 'p2'):
        np.testing.assert_allclose(getattr(rec, site), getattr(waves, site), atol=1e-4)
    assert rec.flags == ()
    assert rec.waves().delays is None


def test_csv_units_per_column_in_the_header(tmp_path: Path, waves: AorticWaves) -> None:
    path = write_csv(
        tmp_path / 'mixed.csv',
        ['t (ms)', 'p0 [Pa]', 'p1 [kPa]', 'p2 [mm Hg]'],
        [waves.time * 1e3, waves.p0, waves.p1 / 1e3, pa_to_mmhg(waves.p2)],
        fmt='%.9f',
    )
    rec = read_csv(path, columns=('p0', 'p1', 'p2'))
    assert rec.fs == pytest.approx(FS)
    for site in ('p0', 'p1', 'p2'):
        np.testing.assert_allclose(getattr(rec, site), getattr(waves, site), atol=1e-3)


# --- CSV bad input -----------------------------------------------------------------------------


def small_csv(tmp_path: Path, body: list[str], header: str = 'time [s],p0 [mmHg]') -> Path:
    path = tmp_path / 'small.csv'
    path.write_text('\n'.join([header] + body) + '\n')
    return path


def beat_rows(n: int = 600, fs: float = 125.0) -> list[str]:
    t = np.arange(n) / fs
    p = 90 + 25 * np.sin(2 * np.pi * 1.2 * t)
    return [f'{a:.3f},{b:.2f}' for a, b in zip(t, p)]


def test_csv_non_monotonic_time_names_the_line(tmp_path: Path) -> None:
    rows = beat_rows()
    rows[5], rows[6] = rows[6], rows[5]  # data rows 6, 7 are file lines 7, 8
    with pytest.raises(
        BPImportError,
        match=r'line 8: time 0.04 s is not after 0.048 s '
        r'\(line 7\): times must increase strictly',
    ):
        read_csv(small_csv(tmp_path, rows))


def test_csv_irregular_sampling_is_an_error_or_resampled(tmp_path: Path) -> None:
    rows = beat_rows()
    rows = rows[:300] + rows[310:]  # 80 ms hole after data row 300 (line 301)
    path = small_csv(tmp_path, rows)
    with pytest.raises(
        BPImportError,
        match=r'line 302: time 2.48 s breaks the 0.008 s '
        r'sampling interval.*--resample',
    ):
        read_csv(path)
    with pytest.warns(IrregularSamplingWarning, match='line 302'):
        rec = read_csv(path, resample=True)
    assert rec.fs == pytest.approx(125.0)
    assert rec.n_samples == 600
    hole = [f for f in rec.flags if f.reason == 'nan_interpolated']
    lag = outlet_lag(rec, 125.0)  # extended for the derived P1/P2
    assert [(f.start, f.stop) for f in hole] == [(300, 310 + lag)]
    expected = 90 + 25 * np.sin(2 * np.pi * 1.2 * np.arange(600) / 125.0)
    ok = np.ones(600, bool)
    ok[299:310] = False
    np.testing.assert_allclose(pa_to_mmhg(rec.p0[ok]), expected[ok], atol=0.01)


def test_csv_jittered_time_stamps_are_regular(tmp_path: Path) -> None:
    t = np.arange(900) / 300.0  # 3.333 ms, written to 1 ms: +-0.5 ms jitter
    rows = [f'{a:.3f},{90 + 25 * np.sin(2 * np.pi * a):.2f}' for a in t]
    rec = read_csv(small_csv(tmp_path, rows))
    assert rec.fs == pytest.approx(300.0, rel=1e-3)


def test_csv_bad_cells_and_rows_name_the_line(tmp_path: Path) -> None:
    rows = beat_rows()
    rows[9] = '0.072,abc'
    with pytest.raises(BPImportError, match=r"line 11: column 'p0': 'abc' is not a number"):
        read_csv(small_csv(tmp_path, rows))
    rows = beat_rows()
    rows[3] = '0.024,90.0,7'
    with pytest.raises(BPImportError, match='line 5: 3 fields, the header has 2'):
        read_csv(small_csv(tmp_path, rows))
    rows = beat_rows()
    rows[20] = ',90.0'
    with pytest.raises(BPImportError, match='line 22: time is missing'):
        read_csv(small_csv(tmp_path, rows))


def test_csv_columns_header_and_rate(tmp_path: Path) -> None:
    rows = beat_rows()
    with pytest.raises(
        BPImportError,
        match=r"line 1: no column 'abp' for pressure \(--columns\); the "
        r"columns are \['time', 'p0'\]",
    ):
        read_csv(small_csv(tmp_path, rows), columns='abp')
    # no header: the columns are numbered; with --fs both may be the pressure
    headerless = small_csv(tmp_path, rows[1:], header=rows[0])
    with pytest.raises(
        BPImportError, match=r"2 columns may be the pressure: '1', '2' \(no header.*--columns"
    ):
        read_csv(headerless, fs=125.0, unit='mmHg')
    rec = read_csv(headerless, fs=125.0, unit='mmHg', columns='2')
    assert rec.n_samples == len(rows)
    with pytest.raises(BPImportError, match='no time column.*pass --fs or --time-column'):
        read_csv(small_csv(tmp_path, [r.split(',')[1] for r in rows], header='p0 [mmHg]'))
    with pytest.raises(BPImportError, match=r'--fs 100 Hz contradicts the time column \(125 Hz\)'):
        read_csv(small_csv(tmp_path, rows), fs=100.0, time_column='time')
    with pytest.raises(BPImportError, match='--columns: give one name.*or three'):
        read_csv(small_csv(tmp_path, rows), columns=['p0', 'time'])


def test_csv_units_must_be_known_and_declared(tmp_path: Path) -> None:
    rows = beat_rows()
    with pytest.raises(
        BPImportError,
        match=r"line 1: column 'p0': unknown pressure unit "
        r"'psi': allowed units are Pa, kPa, mmHg",
    ):
        read_csv(small_csv(tmp_path, rows, header='time [s],p0 [psi]'))
    with pytest.raises(
        BPImportError,
        match=r"line 1: column 'p0' has no unit: pass --unit or "
        r'write it in the header.*Pa, kPa, mmHg',
    ):
        read_csv(small_csv(tmp_path, rows, header='time,p0'))
    with pytest.raises(BPImportError, match="unknown pressure unit 'cmH2O'"):
        read_csv(small_csv(tmp_path, rows, header='time,p0'), unit='cmH2O')
    with pytest.raises(
        BPImportError,
        match=r"column 'p0' is in mmHg by its header but "
        r'--unit kPa was passed',
    ):
        read_csv(small_csv(tmp_path, rows), unit='kPa')
    with pytest.raises(BPImportError, match=r"time unit 'min' is not one of s, ms"):
        read_csv(small_csv(tmp_path, rows, header='time [min],p0 [mmHg]'))


def test_csv_too_short_says_the_minimum(tmp_path: Path) -> None:
    with pytest.raises(
        BPImportError,
        match=rf'record too short: 1.600 s \(200 samples at '
        rf'125 Hz\); the minimum is {MIN_DURATION:g} s',
    ):
        read_csv(small_csv(tmp_path, beat_rows(200)))


def test_csv_nan_runs_are_filled_and_flagged(tmp_path: Path) -> None:
    rows = beat_rows(1000)
    for i in range(100, 110):  # 10 samples = 0.08 s: short
        rows[i] = rows[i].split(',')[0] + ',nan'
    for i in range(500, 550):  # 50 samples = 0.4 s: long
        rows[i] = rows[i].split(',')[0] + ','
    rows[999] = rows[999].split(',')[0] + ',NaN'  # at the end: held
    rec = read_csv(small_csv(tmp_path, rows), columns='p0', arteries=ArterialParams(aortic_pwv=9.2))
    assert np.isfinite(rec.p0).all() and np.isfinite(rec.p1).all() and np.isfinite(rec.p2).all()
    assert rec.arteries.aortic_pwv == 9.2
    lag = outlet_lag(rec, 125.0)
    # the wave front reaches the bifurcation at path / PWV (the tree's root -> P2 path)
    path_length = ArterialTree(DEFAULT_ARTERIES).site_transit('iliac_bifurcation') * 7.0
    assert lag == int(np.ceil(path_length / 9.2 * 125.0))
    assert lag < outlet_lag(read_csv(small_csv(tmp_path, rows), columns='p0'), 125.0)
    spans = {(f.reason, f.start): f for f in rec.flags}
    short, long = spans[('nan_interpolated', 100)], spans[('nan_gap', 500)]
    assert (short.stop, long.stop) == (110 + lag, 550 + lag)  # extended for P1/P2
    assert 'filled by linear interpolation' in short.detail
    assert 'not usable' in long.detail
    assert spans[('nan_interpolated', 999)].stop == 1000
    line = np.interp(
        np.arange(100, 110),
        [99, 110],
        [float(rows[99].split(',')[1]), float(rows[110].split(',')[1])],
    )
    np.testing.assert_allclose(pa_to_mmhg(rec.p0[100:110]), line, atol=1e-9)
    assert rec.p0[999] == rec.p0[998]


def test_implausible_values_are_flagged_not_errors() -> None:
    fs = 125.0
    t = np.arange(int(20 * fs)) / fs
    p = 90 + 25 * np.sin(2 * np.pi * 1.2 * t)
    p[:500] = 0.0  # flush: 0-4 s at 0 mmHg
    p[1000:1100] = 270.0  # saturation: 8-8.8 s
    rec = from_arrays([p], fs, 'mmHg', source='synthetic')
    got = {f.reason for f in rec.flags}
    assert {'implausible_low', 'implausible_high', 'no_pulsatility', 'slew'} <= got
    low = next(f for f in rec.flags if f.reason == 'implausible_low')
    high = next(f for f in rec.flags if f.reason == 'implausible_high')
    assert low.start == 0 and 500 <= low.stop <= 500 + 10
    assert high.start == 1000 and 1100 <= high.stop <= 1100 + 10
    assert 'max 270.0 mmHg' in high.detail
    mask = rec.flagged_mask()
    assert not mask[1200:].any()


def test_from_arrays_checks_shapes_rate_and_unit() -> None:
    p = np.full(1000, 90.0)
    with pytest.raises(BPImportError, match='one pressure .* or three'):
        from_arrays([p, p], 125.0, 'mmHg')
    with pytest.raises(BPImportError, match='1-D of one length'):
        from_arrays([p, p, p[:-1]], 125.0, 'mmHg')
    with pytest.raises(BPImportError, match='sample rate 20 Hz is too low: the minimum is 50'):
        from_arrays([p], 20.0, 'mmHg')
    with pytest.raises(BPImportError, match="unknown pressure unit 'bar'"):
        from_arrays([p], 125.0, 'bar')
    with pytest.raises(BPImportError, match='channel p0 has no valid sample'):
        from_arrays([np.full(1000, np.nan)], 125.0, 'mmHg')


# --- WFDB --------------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def real() -> object:
    return read_wfdb(RECORD, channels='ABP')


def test_wfdb_real_record_by_name_and_index(real) -> None:
    raw = wfdb.rdrecord(str(RECORD))
    assert real.fs == 125.0 and real.n_samples == 37500 and real.start_time == 0.0
    np.testing.assert_allclose(real.p0, raw.p_signal[:, 2] * PA_PER_MMHG, rtol=1e-12)
    assert "'ABP' (index 2, mmHg)" in real.source
    by_index = read_wfdb(str(RECORD) + '.hea', channels=2)
    np.testing.assert_array_equal(by_index.p0, real.p0)
    np.testing.assert_array_equal(by_index.p2, real.p2)
    assert [f.reason for f in by_index.flags] == [f.reason for f in real.flags]


def test_wfdb_real_record_flags_the_first_8_s_artefact(real) -> None:
    first = real.flagged_intervals()[0]
    assert first[0] == 0.0 and 8.0 <= first[1] <= 9.0
    got = {f.reason for f in real.flags if f.start / real.fs < 8.0}
    assert {'implausible_low', 'implausible_high', 'no_pulsatility'} <= got
    mask = real.flagged_mask()
    assert mask[: int(8.0 * real.fs)].all()
    clean = slice(int(11 * real.fs), int(240 * real.fs))
    assert not mask[clean].any()
    # the derived P2 is plausible outside the flags: amplified, not below P0's diastole
    assert np.isfinite(real.p2).all()
    p0, p2 = pa_to_mmhg(real.p0[clean]), pa_to_mmhg(real.p2[clean])
    assert np.ptp(p2) == pytest.approx(1.2 * np.ptp(p0), rel=0.15)
    assert p2.min() > p0.min() - 5


def test_wfdb_sample_range_sets_start_time() -> None:
    rec = read_wfdb(RECORD, channels='ABP', sampfrom=1500, sampto=3000)
    assert rec.start_time == 12.0 and rec.n_samples == 1500
    assert not any(f.reason != 'propagation_warmup' for f in rec.flags)


def test_wfdb_channel_that_is_not_a_pressure_is_an_error() -> None:
    with pytest.raises(
        BPImportError,
        match=r"channel 'II' \(index 0\) is in 'mV', not a "
        r'pressure unit \(Pa, kPa, mmHg\)',
    ):
        read_wfdb(RECORD, channels='II')
    with pytest.raises(
        BPImportError,
        match=r"no channel named 'PAP'; channels: 0 'II' \(mV\), "
        r"1 'V' \(mV\), 2 'ABP' \(mmHg\)",
    ):
        read_wfdb(RECORD, channels='PAP')
    with pytest.raises(BPImportError, match='channel index 3 out of range'):
        read_wfdb(RECORD, channels=3)
    with pytest.raises(FileNotFoundError, match='WFDB record'):
        read_wfdb(RECORD.with_name('missing'))


def test_wfdb_missing_samples_are_flagged(tmp_path: Path) -> None:
    fs = 125.0
    t = np.arange(int(10 * fs)) / fs
    sig = np.column_stack(
        [
            90 + 25 * np.sin(2 * np.pi * 1.1 * t),
            70 + 20 * np.sin(2 * np.pi * 1.1 * (t - 0.05)),
            np.sin(2 * np.pi * 1.1 * t),
        ]
    )
    sig[300:306, 0] = np.nan
    wfdb.wrsamp(
        'rec',
        fs=fs,
        units=['mmHg', 'kPa', 'mV'],
        sig_name=['AOP', 'FAP', 'ECG'],
        p_signal=sig * [1, 0.1, 1],
        fmt=['16', '16', '16'],
        write_dir=str(tmp_path),
    )
    rec = read_wfdb(tmp_path / 'rec', channels=['AOP', 'FAP', 'AOP'])
    assert rec.measured == ('p0', 'p1', 'p2')
    np.testing.assert_allclose(rec.p1, sig[:, 1] * 0.1 * 1000, rtol=1e-3, atol=20)
    nan_flags = [f for f in rec.flags if f.reason == 'nan_interpolated']
    assert sorted((f.channel, f.start, f.stop) for f in nan_flags) == [
        ('p0', 300, 306),
        ('p2', 300, 306),
    ]
    with pytest.raises(BPImportError, match=r"channel 'ECG' \(index 2\) is in 'mV'"):
        read_wfdb(tmp_path / 'rec', channels=['AOP', 'FAP', 'ECG'])


# --- measurement site: peripheral records and the central estimate --------------------------


@pytest.fixture(scope='module')
def radial() -> object:
    return read_wfdb(RECORD, channels='ABP', site='radial')


def test_wfdb_default_site_is_the_aortic_root_and_says_so(real) -> None:
    assert real.site == 'aortic_root'
    assert real.measured == ('p0',) and real.estimated == ('p1', 'p2')
    assert 'measured at the aortic root' in real.source and 'P0 measured' in real.source
    assert 'central_estimate_edge' not in reasons(real)


def test_wfdb_radial_record_estimates_every_aortic_pressure(real, radial) -> None:
    n, fs = radial.n_samples, radial.fs
    assert radial.site == 'radial' and radial.arteries == DEFAULT_ARTERIES
    assert radial.measured == () and radial.estimated == ('p0', 'p1', 'p2')
    assert 'radial' in radial.source and 'P0 estimated' in radial.source
    assert 'P0 measured' not in radial.source
    assert radial.method and radial.method in radial.source
    # the central estimate is flagged at both ends: it needs the radial pressure beyond them
    edges = [f for f in radial.flags if f.reason == 'central_estimate_edge']
    transit = ArterialTree(radial.arteries).site_transit('radial')
    width = int(np.ceil(max(1.0, 3 * transit) * fs))
    assert sorted((f.start, f.stop) for f in edges) == [(0, width), (n - width, n)]
    assert all(f.channel == 'p0' for f in edges)
    # the measured pressure is the radial one (the default import keeps it as P0)
    assert not np.allclose(radial.p0, real.p0)
    ok = ~radial.flagged_mask() & ~real.flagged_mask()
    assert ok.sum() > 0.9 * n
    rad, central = pa_to_mmhg(real.p0[ok]), pa_to_mmhg(radial.p0[ok])
    # systolic pressure is amplified towards the periphery: central SBP is the lower one
    sbp_radial, sbp_central = np.percentile(rad, 95), np.percentile(central, 95)
    assert 5.0 < sbp_radial - sbp_central < 40.0
    # pulse pressure amplification aortic root -> radial, in the physiological range
    pp_radial = np.percentile(rad, 95) - np.percentile(rad, 5)
    pp_central = np.percentile(central, 95) - np.percentile(central, 5)
    assert 1.05 < pp_radial / pp_central < 1.8
    # mean pressure falls slightly from the root to the wrist: never rises, a few mmHg at most
    assert 0.0 <= central.mean() - rad.mean() < 5.0
    # P1, P2 are then propagated from the central estimate
    p1, p2 = PressurePropagator(fs, ArterialTree(radial.arteries)).process(radial.p0)
    np.testing.assert_allclose(radial.p1, p1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(radial.p2, p2, rtol=0, atol=1e-9)


@pytest.mark.parametrize('site', PERIPHERAL_SITES)
def test_central_estimate_recovers_the_root_pressure(site: str, waves: AorticWaves) -> None:
    """A peripheral pressure made by the tree from a known P0 gives that P0 back."""
    peripheral = PressurePropagator(FS, waves.arteries, sites=(site,)).process(waves.p0)[0]
    rec = from_arrays([peripheral], FS, 'Pa', site=site, arteries=waves.arteries)
    assert rec.site == site and rec.measured == ()
    ok = ~rec.flagged_mask()
    assert ok.sum() >= 0.7 * rec.n_samples
    err = pa_to_mmhg(rec.p0 - waves.p0)[ok]
    assert np.abs(err).max() < 2.0 and np.sqrt(np.mean(err**2)) < 0.5
    assert np.abs(pa_to_mmhg(rec.p2 - waves.p2)[ok]).max() < 2.0
    assert ArterialTree(waves.arteries).site_transit(site) > 0


def test_measurement_site_errors(waves: AorticWaves) -> None:
    three = [waves.p0, waves.p1, waves.p2]
    with pytest.raises(
        BPImportError,
        match='three pressures are the aortic P0, P1, P2: a '
        'measurement site applies to one-site records only',
    ):
        from_arrays(three, FS, 'Pa', site='radial')
    with pytest.raises(BPImportError, match='measurement site applies to one-site'):
        read_wfdb(RECORD, channels=['ABP', 'ABP', 'ABP'], site='radial')
    allowed = ', '.join(MEASUREMENT_SITES)
    assert allowed == 'aortic_root, brachial, radial, femoral, finger'
    with pytest.raises(
        BPImportError, match=f"unknown measurement site 'wrist'; use one of {allowed}"
    ):
        from_arrays([waves.p0], FS, 'Pa', site='wrist')
    with pytest.raises(BPImportError, match="unknown measurement site 'ankle'"):
        read_wfdb(RECORD, channels='ABP', site='ankle')


# --- streaming import: chunk by chunk equals the whole-array import ------------------------------


def damaged(p: np.ndarray, seed: int) -> np.ndarray:
    """A pressure (Pa) with every kind of damage the import fills or flags, at random places
    as well (so that chunk boundaries fall inside runs and merge gaps)."""
    p = p.copy()
    rng = np.random.default_rng(seed)
    p[:7] = p[-20:] = np.nan  # missing at both ends
    p[1000:1003] = np.nan  # filled
    p[5000:5400] = np.nan  # a gap
    p[9000:9800] = mmhg_to_pa(80.0)  # flat
    p[12000] += mmhg_to_pa(60.0)  # slew
    p[20000:20100] = mmhg_to_pa(10.0)  # low
    p[30000:30010] = mmhg_to_pa(900.0)  # impossible
    for i in rng.integers(0, p.size - 300, 30):
        p[i : i + rng.integers(1, 300)] = np.nan
    return p


@pytest.fixture(scope='module')
def long_waves() -> AorticWaves:
    return simulate(
        Subject(heart_rate_bpm=68.0), FS, 160.0, variability=Variability.typical(), rng=2
    )


@pytest.mark.parametrize('kind', ['aortic_root', 'radial', 'three_sites'])
def test_streamed_import_equals_the_whole_array_import(kind: str, long_waves: AorticWaves) -> None:
    w = long_waves
    if kind == 'three_sites':
        pressures, site = [damaged(w.p0, 1), damaged(w.p1, 2), damaged(w.p2, 3)], 'aortic_root'
    else:
        pressures, site = [damaged(w.p0, 4)], kind
    whole = from_arrays(pressures, FS, 'Pa', site=site)
    # P0 of a measured site and filled samples bit for bit; propagation in chunks to
    # rounding; the central estimate's blocks (64 s + 16 s margins) to 0.01 Pa
    tol = {'aortic_root': 1e-8, 'radial': 1e-2, 'three_sites': 0.0}[kind]
    for chunk in (7, 333, 4096, w.p0.size):
        streamed = stream_arrays(pressures, FS, 'Pa', site=site, chunk=chunk)
        assert streamed.flags == () and streamed.method == whole.method
        rec = streamed.record()
        assert rec.flags == whole.flags, chunk
        assert rec.n_samples == whole.n_samples and streamed.n_samples == whole.n_samples
        assert rec.source == whole.source and rec.measured == whole.measured
        if kind != 'radial':
            np.testing.assert_array_equal(rec.p0, whole.p0)
        for name in ('p0', 'p1', 'p2'):
            np.testing.assert_allclose(getattr(rec, name), getattr(whole, name), rtol=0, atol=tol)
        assert rec.flagged_intervals() == whole.flagged_intervals()


def test_streamed_csv_equals_the_arrays_at_any_chunk_size(
    tmp_path: Path, long_waves: AorticWaves
) -> None:
    w = long_waves
    p = pa_to_mmhg(damaged(w.p0, 5))
    t = 3.0 + np.arange(p.size) / FS
    path = write_csv(tmp_path / 'long.csv', ['time [s]', 'p0 [mmHg]'], [t, p], fmt='%.9f')
    data = np.genfromtxt(path, delimiter=',', skip_header=1)
    slope, icpt = np.polyfit(np.arange(t.size), data[:, 0], 1)
    records = [read_csv(path, chunk_rows=c) for c in (7, 1000, 1 << 16)]
    for rec in records:
        assert rec.fs == pytest.approx(1 / slope, rel=1e-12)
        assert rec.start_time == pytest.approx(icpt, abs=1e-12)
        whole = from_arrays([data[:, 1]], rec.fs, 'mmHg', start_time=rec.start_time)
        assert rec.flags == whole.flags
        np.testing.assert_array_equal(rec.p0, whole.p0)
        np.testing.assert_allclose(rec.p2, whole.p2, rtol=0, atol=1e-8)
        np.testing.assert_array_equal(rec.p2, records[0].p2)  # the same for any chunking


def test_streamed_wfdb_reads_blocks_equal_to_the_whole_record(real) -> None:
    raw = wfdb.rdrecord(str(RECORD), channels=[2])
    whole = from_arrays([raw.p_signal[:, 0]], raw.fs, 'mmHg')
    for block in (1000, 4096):
        rec = stream_wfdb(RECORD, channels='ABP', block=block).record()
        assert rec.flags == whole.flags == real.flags
        np.testing.assert_array_equal(rec.p0, whole.p0)
        np.testing.assert_allclose(rec.p1, whole.p1, rtol=0, atol=1e-8)


def test_pressure_written_in_pieces_is_the_whole_arrays_stream(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    p = [rng.normal(1e4, 100, 1037) for _ in range(3)]
    with bm.BagWriter(tmp_path / 'whole') as writer:
        n_whole = write_pressure(writer, *p, FS, chunk_size=50, start_ns=123)
    cuts = [0, 1, 49, 50, 51, 333, 1000, 1037]
    pieces = [tuple(x[a:b] for x in p) for a, b in zip(cuts[:-1], cuts[1:])]
    with bm.BagWriter(tmp_path / 'pieces') as writer:
        n_pieces = write_pressure_stream(writer, pieces, FS, chunk_size=50, start_ns=123)
    assert n_whole == n_pieces == 21
    a = list(bm.read_messages(tmp_path / 'whole'))
    b = list(bm.read_messages(tmp_path / 'pieces'))
    assert [m.log_time_ns for m in a] == [m.log_time_ns for m in b]
    for x, y in zip(a, b):
        assert x.msg.first_sample_index == y.msg.first_sample_index
        np.testing.assert_array_equal(x.msg.p2_outlet, y.msg.p2_outlet)
