"""Import of recorded blood pressure: CSV files and PhysioNet WFDB records.

A recording holds either one site or three aortic sites P0, P1, P2. A one-site record is
measured at the aortic root (the default) or at a peripheral site -- ``'brachial'``,
``'radial'``, ``'femoral'``, ``'finger'`` (`PERIPHERAL_SITES`). A peripheral pressure is
first turned into an aortic-root estimate (`bcg_nodes.core.propagation.central_from_peripheral`:
the arterial tree's own transfer function to that site, inverted and band-limited to
10-15 Hz like a generalized transfer function, Chen et al., Circulation 95:1827, 1997);
then P1 and P2 come from propagating P0 along the aorta (`PressurePropagator`), for both.
Every import returns a `BPRecord`: sample rate, the three pressures in Pa, start time, the
measurement site, which pressures were measured and which estimated and how, and the
flagged spans where the data is not to be trusted.

What bad input gives
--------------------
Errors (`BPImportError`, a `ValueError`) -- the input cannot be used as it is:

* CSV structure: a missing or duplicated column, several that may be the pressure and
  none chosen (lists them), a row with the wrong number of fields, a value that is not a
  number -- the message names the line (1-based, as in an editor), the column and the
  ``bcg import csv`` flag that fixes it (`bcg_nodes.core.csv_layout` reads the layout);
* time: not strictly increasing (names the line and the previous one); irregular
  sampling (names the first irregular line) unless ``resample=True`` (``--resample``);
* units: an unknown pressure unit (lists the allowed ones), none declared, a header
  unit that contradicts the caller's, or values that are no arterial pressure in their unit
  but typical in another (kPa given as mmHg: names that unit; CSV, ``unit_check``);
* WFDB: a channel that does not exist or is not a pressure (names the channel and its
  unit, lists the record's channels);
* too short (below `MIN_DURATION` s, names the minimum) or too slowly sampled (below
  `MIN_FS` Hz), or a channel with no valid sample at all.

Flagged spans (`FlaggedSpan`) -- the record imports, the span says what is wrong:

* ``nan_interpolated`` -- missing samples (NaN, empty cell, +-inf) in a run up to
  ``rules.max_fill`` s: filled by linear interpolation (or the nearest value at the
  ends);
* ``nan_gap`` -- a longer run: bridged the same way so the arrays stay finite (a NaN would
  poison every filter downstream), but not usable;
* ``impossible_pressure`` -- samples outside the physically possible range
  (`bcg_nodes.core.plausibility`, -50 to 500 mmHg): treated as missing (filled and flagged
  as above too), so no filter carries them on whatever their magnitude;
* ``implausible_low`` / ``implausible_high`` -- below / above ``rules.plausible_mmhg``
  (the real record's 0 mmHg flush and 270 mmHg saturation);
* ``no_pulsatility`` -- peak-to-peak below ``rules.min_pulse_mmhg`` over a whole
  ``rules.pulse_window`` (a flat line: flush, clot, disconnected transducer);
* ``slew`` -- faster than ``rules.max_slew_mmhg_per_s`` between two samples (steps from
  flushing, zeroing, saturation);
* ``propagation_warmup`` -- one-site records: the start of P1 and P2 until the tree's
  step response has settled to 1 % (at least the P0 -> P2 wave-front delay; ~0.5-1 s), which
  would need P0 before the record started (the tree is taken at rest at P0's first value);
* ``central_estimate_edge`` -- peripheral records: the first and last ``max(1 s, 3 x the
  root -> site transit time)`` of the aortic-root estimate, which needs the peripheral
  pressure beyond the record's ends (mirrored there).

Each artefact span is closed over gaps shorter than ``rules.merge_gap``. In a one-site
record a span found in the measured pressure is extended by the P0 -> P2 delay, since P1 and
P2 carry it that much later, and for a peripheral site also by the root -> site transit plus
0.25 s on both sides (the inverse filter spreads it both ways).

Irregular sampling is an error by default; ``resample=True`` interpolates linearly onto
a uniform grid at the median interval, with an `IrregularSamplingWarning`, and grid points
inside holes longer than 1.5 intervals become missing samples (flagged as above).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tempfile
import warnings
from collections.abc import Generator, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from bcg_nodes.core import csv_layout
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import SITES as ARTERIAL_SITES
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.bp_scan import (
    ARTEFACTS,
    ChannelScan,
    SpanTracker,
    artefact_detail,
    missing_flag,
)
from bcg_nodes.core.errors import InputError
from bcg_nodes.core.files import regular_file
from bcg_nodes.core.plausibility import (
    IMPOSSIBLE_PRESSURE,
    PRESSURE_RANGE_PA,
    likely_unit,
    possible,
)
from bcg_nodes.core.propagation import (
    CentralEstimator,
    PressurePropagator,
    central_from_peripheral,
)
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.units import (
    PRESSURE_UNITS,
    UnknownUnitError,
    mmhg_to_pa,
    pa_to_mmhg,
    pressure_unit,
    to_pa,
)

__all__ = [
    'MIN_DURATION',
    'MIN_FS',
    'ArtefactRules',
    'BPImportError',
    'BPRecord',
    'DEFAULT_ARTERIES',
    'FlaggedSpan',
    'IrregularSamplingWarning',
    'MEASUREMENT_SITES',
    'PERIPHERAL_SITES',
    'UNIT_CHECK_ROWS',
    'detect_artefacts',
    'fill_missing',
    'from_arrays',
    'read_csv',
    'read_wfdb',
    'RecordStream',
    'stream_arrays',
    'stream_csv',
    'stream_wfdb',
]

MIN_DURATION: float = 2.0
"""Shortest record accepted, s: one diastolic-baseline window, a whole beat at >= 30 bpm."""

MIN_FS: float = 50.0
"""Lowest sample rate accepted, Hz."""

SITES = ('p0', 'p1', 'p2')
PERIPHERAL_SITES = ('brachial', 'radial', 'femoral', 'finger')
MEASUREMENT_SITES = ('aortic_root',) + PERIPHERAL_SITES
DEFAULT_ARTERIES = ArterialParams(aortic_pwv=7.0)
"""The tree imports use unless told otherwise: the PWDB baseline at an aortic PWV of 7 m/s
(a middle-aged adult; Reference Values for Arterial Stiffness' Collaboration 2010)."""
UNIT_CHECK_ROWS = 10_000
"""Rows of a CSV whose pressures are checked against their unit (`stream_csv`'s
``unit_check``): 10 s at 1 kHz, 40 s at 250 Hz."""


class BPImportError(InputError):
    """Input that cannot be imported; the message says where and what to do."""


class IrregularSamplingWarning(UserWarning):
    """A CSV with irregular time stamps was resampled onto a uniform grid."""


@dataclass(frozen=True)
class ArtefactRules:
    """Thresholds of the artefact flags (mmHg at this edge, as named).

    Parameters
    ----------
    max_fill : float
        Longest run of missing samples that is interpolated and still usable, s.
    plausible_mmhg : tuple of float
        Plausible arterial pressure range, mmHg (default 20-250: below 20 mmHg is a
        flushed / open line, above 250 mmHg a saturated transducer).
    pulse_window : float
        Window for the pulsatility check, s (longer than a beat at >= 40 bpm).
    min_pulse_mmhg : float
        Smallest peak-to-peak pressure in a pulse window, mmHg.
    max_slew_mmhg_per_s : float
        Fastest plausible change, mmHg/s (default 5000, about twice the steepest upstroke
        of the generator's most extreme allowed shape; arterial dP/dt max is 500-2500).
    merge_gap : float
        Flags of one reason closer than this are joined, s.
    """

    max_fill: float = 0.2
    plausible_mmhg: tuple[float, float] = (20.0, 250.0)
    pulse_window: float = 1.5
    min_pulse_mmhg: float = 10.0
    max_slew_mmhg_per_s: float = 5000.0
    merge_gap: float = 0.5


@dataclass(frozen=True, eq=False)
class BPRecord:
    """An imported blood-pressure record.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    p0, p1, p2 : ndarray, shape (n,)
        Aortic root, arch, outlet pressure, Pa; finite everywhere (see `flags`).
    start_time : float
        Time of sample 0, s (from the CSV time column, or the WFDB ``sampfrom`` offset).
    source : str
        Where the data came from: file, channels, units, how P1 / P2 were obtained.
    flags : tuple of FlaggedSpan
        Spans not to be trusted, sorted by start.
    measured : tuple of str
        Which of p0, p1, p2 are measured: ``('p0', 'p1', 'p2')``, ``('p0',)`` (aortic
        root), or ``()`` (a peripheral site: all three estimated).
    site : str
        Where the one-site pressure was measured (`MEASUREMENT_SITES`), ``'aortic_root'``
        for three-site records.
    arteries : ArterialParams or None
        The tree that estimated P0 (peripheral sites) and made P1, P2 (one-site records),
        else None.
    method : str
        How the estimated pressures were made (empty when all are measured).
    """

    fs: float
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    start_time: float
    source: str
    flags: tuple[FlaggedSpan, ...]
    measured: tuple[str, ...]
    site: str = 'aortic_root'
    arteries: ArterialParams | None = None
    method: str = ''

    def __post_init__(self) -> None:
        for name in SITES:
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_samples(self) -> int:
        return self.p0.size

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""
        return self.start_time + np.arange(self.p0.size) / self.fs

    def flagged_mask(self, reasons: Sequence[str] | None = None) -> np.ndarray:
        """Boolean mask, shape (n,), True inside any flag (or any of `reasons`)."""
        mask = np.zeros(self.p0.size, dtype=bool)
        for f in self.flags:
            if reasons is None or f.reason in reasons:
                mask[f.start : f.stop] = True
        return mask

    def flagged_intervals(self) -> list[tuple[float, float]]:
        """The union of all flags as merged (start, end) intervals in s."""
        return _intervals(self.flags, self.fs, self.start_time)

    @property
    def estimated(self) -> tuple[str, ...]:
        """Which of p0, p1, p2 are model estimates."""
        return tuple(s for s in SITES if s not in self.measured)

    def waves(self) -> AorticWaves:
        """The record as `AorticWaves` (onsets unknown; tree and delays if one-site)."""
        delays = None
        if self.arteries is not None:
            delays = ArterialTree(self.arteries).aortic_delays
        return AorticWaves(
            fs=self.fs,
            p0=self.p0,
            p1=self.p1,
            p2=self.p2,
            start_time=self.start_time,
            delays=delays,
            arteries=self.arteries,
        )


# --- shared pipeline ------------------------------------------------------------------------


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def fill_missing(
    p: np.ndarray, fs: float, *, max_fill: float = 0.2, channel: str = 'p0'
) -> tuple[np.ndarray, list[FlaggedSpan]]:
    """Fill non-finite samples by linear interpolation and flag every run.

    Parameters
    ----------
    p : ndarray, shape (n,)
        Pressure (any unit) with NaN / inf for missing samples.
    fs : float
        Sample rate, Hz.
    max_fill : float
        Runs up to this long (s) are ``nan_interpolated``; longer ones ``nan_gap``.
    channel : str
        Channel name for the flags.

    Returns
    -------
    filled : ndarray, shape (n,)
        Finite everywhere (runs at the ends hold the nearest valid value).
    flags : list of FlaggedSpan

    Raises
    ------
    BPImportError
        If no sample of the channel is valid.
    """
    p = np.array(p, dtype=float)
    bad = ~np.isfinite(p)
    if bad.all():
        raise BPImportError(f'channel {channel} has no valid sample (all {p.size} missing)')
    flags = []
    if bad.any():
        idx = np.arange(p.size)
        p[bad] = np.interp(idx[bad], idx[~bad], p[~bad])
        flags = [missing_flag(a, b, fs, max_fill, channel) for a, b in _runs(bad)]
    return p, flags


def _drop_impossible(p: np.ndarray, channel: str) -> tuple[np.ndarray, list[FlaggedSpan]]:
    """Physically impossible samples (Pa; finite, outside `PRESSURE_RANGE_PA`) made missing,
    so that `fill_missing` fills them and no filter (the tree's propagation) sees them; each
    run flagged ``impossible_pressure``."""
    bad = np.isfinite(p) & ~possible(p)
    if not bad.any():
        return p, []
    flags = [_impossible_flag(a, b, p[a:b].min(), p[a:b].max(), channel) for a, b in _runs(bad)]
    return np.where(bad, np.nan, p), flags


def _impossible_flag(a: int, b: int, low: float, high: float, channel: str) -> FlaggedSpan:
    """The ``impossible_pressure`` flag of samples ``a <= n < b`` from `low` to `high` Pa."""
    lo, hi = (pa_to_mmhg(v) for v in PRESSURE_RANGE_PA)
    return FlaggedSpan(
        a,
        b,
        IMPOSSIBLE_PRESSURE,
        channel,
        f'{channel} {b - a} samples outside the physically possible {lo:g} to {hi:g} mmHg '
        f'(from {pa_to_mmhg(low):.3g} to {pa_to_mmhg(high):.3g} mmHg): '
        'treated as missing',
    )


def _close(mask: np.ndarray, gap: int) -> np.ndarray:
    """Join runs of True separated by fewer than `gap` False samples."""
    if gap <= 0 or not mask.any():
        return mask
    out = mask.copy()
    runs = _runs(mask)
    for (_, b), (a, _) in zip(runs[:-1], runs[1:]):
        if a - b < gap:
            out[b:a] = True
    return out


def detect_artefacts(
    p: np.ndarray, fs: float, *, rules: ArtefactRules = ArtefactRules(), channel: str = 'p0'
) -> list[FlaggedSpan]:
    """Flag physiologically implausible stretches of a (finite) pressure signal.

    Parameters
    ----------
    p : ndarray, shape (n,)
        Pressure, Pa.
    fs : float
        Sample rate, Hz.
    rules : ArtefactRules
        Thresholds.
    channel : str
        Channel name for the flags.

    Returns
    -------
    list of FlaggedSpan
        ``implausible_low``, ``implausible_high``, ``no_pulsatility`` and ``slew`` spans.
    """
    p = np.asarray(p, dtype=float)
    lo, hi = (mmhg_to_pa(v) for v in rules.plausible_mmhg)
    w = max(2, int(round(rules.pulse_window * fs)))
    flat = np.zeros(p.size, dtype=bool)
    if p.size >= w:
        # Peak-to-peak of every whole window [c - w//2, c - w//2 + w) inside the signal; a
        # sample is flat if some flat window holds it (the union of the flat windows).
        ptp = ndimage.maximum_filter1d(p, w) - ndimage.minimum_filter1d(p, w)
        starts = np.flatnonzero(
            ptp[w // 2 : p.size - w + w // 2 + 1] < mmhg_to_pa(rules.min_pulse_mmhg)
        )
        cover = np.zeros(p.size + 1, dtype=int)
        np.add.at(cover, starts, 1)
        np.add.at(cover, starts + w, -1)
        flat = np.cumsum(cover[:-1]) > 0
    fast = np.zeros(p.size, dtype=bool)
    steps = np.abs(np.diff(p)) * fs > mmhg_to_pa(rules.max_slew_mmhg_per_s)
    fast[:-1] |= steps
    fast[1:] |= steps
    masks = {'implausible_low': p < lo, 'implausible_high': p > hi, 'no_pulsatility': flat}
    masks['slew'] = fast
    flags = []
    gap = int(round(rules.merge_gap * fs))
    for reason in ARTEFACTS:
        for a, b in _runs(_close(masks[reason], gap)):
            s = p[a:b]
            step = float(np.abs(np.diff(s)).max()) if reason == 'slew' else 0.0
            detail = artefact_detail(reason, rules, fs, float(s.min()), float(s.max()), step)
            flags.append(FlaggedSpan(a, b, reason, channel, f'{channel} {detail}'))
    return flags


def from_arrays(
    pressures: Sequence[np.ndarray],
    fs: float,
    unit: str,
    *,
    start_time: float = 0.0,
    source: str = 'arrays',
    site: str = 'aortic_root',
    arteries: ArterialParams = DEFAULT_ARTERIES,
    rules: ArtefactRules = ArtefactRules(),
) -> BPRecord:
    """Build a `BPRecord` from one (P0) or three (P0, P1, P2) pressure arrays.

    The pipeline every importer shares: checks, unit conversion, missing-sample filling,
    artefact flags, and for one site the arterial tree: a central estimate if the site is
    peripheral, then P1 and P2 by propagation.

    Parameters
    ----------
    pressures : sequence of ndarray
        One array (P0) or three (P0, P1, P2) of one length; NaN / inf = missing.
    fs : float
        Sample rate, Hz (>= `MIN_FS`).
    unit : str
        Their unit: ``'mmHg'``, ``'kPa'`` or ``'Pa'``.
    start_time : float
        Time of sample 0, s.
    source : str
        Description kept in the record.
    site : str
        Measurement site of one-site input (`MEASUREMENT_SITES`; default the aortic root).
    arteries : ArterialParams
        The subject's tree for one-site input (default `DEFAULT_ARTERIES`).
    rules : ArtefactRules
        Flag thresholds.

    Returns
    -------
    BPRecord
    """
    unit = _check_setup(len(pressures), fs, unit, site)
    arrays = [np.asarray(p, dtype=float) for p in pressures]
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        raise BPImportError(
            f'pressures must be 1-D of one length, got shapes {[a.shape for a in arrays]}'
        )
    n = arrays[0].size
    _check_duration(n, fs, source)
    sites = SITES[: len(arrays)]
    filled, flags = {}, []
    for name, a in zip(sites, arrays):
        pa, impossible = _drop_impossible(to_pa(a, unit), name)
        filled[name], missing = fill_missing(pa, fs, max_fill=rules.max_fill, channel=name)
        flags += impossible + missing
        flags += detect_artefacts(filled[name], fs, rules=rules, channel=name)
    if len(arrays) == 3:
        return BPRecord(
            fs=float(fs),
            p0=filled['p0'],
            p1=filled['p1'],
            p2=filled['p2'],
            start_time=float(start_time),
            source=source,
            flags=tuple(sorted(flags, key=lambda f: (f.start, f.stop, f.reason))),
            measured=sites,
        )
    tree = ArterialTree(arteries)
    p0 = filled['p0']
    if site != 'aortic_root':
        p0 = central_from_peripheral(p0, fs, site, tree)
    propagator = PressurePropagator(fs, tree)
    p1, p2 = propagator.process(p0)
    method, measured, source = _one_site_text(site, tree, source)
    return BPRecord(
        fs=float(fs),
        p0=p0,
        p1=p1,
        p2=p2,
        start_time=float(start_time),
        source=source,
        flags=_one_site_flags(flags, n, fs, site, propagator),
        measured=measured,
        site=site,
        arteries=arteries,
        method=method,
    )


def _check_setup(n_channels: int, fs: float, unit: str, site: str) -> str:
    """The checks of `from_arrays` that need no samples; returns the canonical unit."""
    if site not in MEASUREMENT_SITES:
        raise BPImportError(
            f'unknown measurement site {site!r}; use one of {", ".join(MEASUREMENT_SITES)}'
        )
    if n_channels == 3 and site != 'aortic_root':
        raise BPImportError(
            'three pressures are the aortic P0, P1, P2: a measurement site '
            'applies to one-site records only'
        )
    if n_channels not in (1, 3):
        raise BPImportError(f'give one pressure (P0) or three (P0, P1, P2), got {n_channels}')
    try:
        unit = pressure_unit(unit)
    except UnknownUnitError as e:
        raise BPImportError(str(e)) from None
    if not (np.isfinite(fs) and fs >= MIN_FS):
        raise BPImportError(f'sample rate {fs:g} Hz is too low: the minimum is {MIN_FS:g} Hz')
    return unit


def _check_duration(n: int, fs: float, source: str) -> None:
    if n / fs < MIN_DURATION:
        raise BPImportError(
            f'{source}: record too short: {n / fs:.3f} s ({n} samples at '
            f'{fs:g} Hz); the minimum is {MIN_DURATION:g} s'
        )


def _one_site_text(site: str, tree: ArterialTree, source: str) -> tuple[str, tuple[str, ...], str]:
    """(method, measured, source) of a one-site record measured at `site`."""
    method = ''
    if site != 'aortic_root':
        transit = tree.site_transit(site)
        method = (
            f'P0 estimated from the {ARTERIAL_SITES[site].description} pressure by the '
            f"inverse of the tree's root -> {site} transfer function (transit "
            f'{transit * 1e3:.0f} ms), band-limited to 10-15 Hz; '
        )
    d2 = tree.site_transit('iliac_bifurcation')
    pwv = tree.aortic_pwv
    method += (
        f'P1, P2 propagated from P0 through the arterial tree (PWDB baseline, aortic '
        f'PWV {pwv:.1f} m/s, wave-front delays {tree.site_transit("arch") * 1e3:.1f} / '
        f'{d2 * 1e3:.1f} ms to the arch / iliac bifurcation)'
    )
    measured = ('p0',) if site == 'aortic_root' else ()
    source += (
        f'; measured at the {ARTERIAL_SITES[site].description}; '
        f'{"P0 measured; " if measured else ""}{method}'
    )
    return method, measured, source


def _one_site_flags(
    flags: list[FlaggedSpan], n: int, fs: float, site: str, propagator: PressurePropagator
) -> tuple[FlaggedSpan, ...]:
    """The flags of a one-site record of `n` samples: those of the measured pressure
    extended for the derived ones, the central estimate's edges, the propagation warm-up."""
    tree = propagator.tree
    d2 = tree.site_transit('iliac_bifurcation')
    lag = int(math.ceil(d2 * fs))
    before = after = 0
    if site != 'aortic_root':
        transit = tree.site_transit(site)
        spread = int(math.ceil((transit + 0.25) * fs))
        before = after = spread
        edge = min(n, int(math.ceil(max(1.0, 3 * transit) * fs)))
        flags = [dataclasses.replace(f, channel='p0') for f in flags]
        flags += [
            FlaggedSpan(
                0,
                edge,
                'central_estimate_edge',
                'p0',
                'the central estimate needs the peripheral pressure before the '
                'record (mirrored there)',
            ),
            FlaggedSpan(
                max(0, n - edge),
                n,
                'central_estimate_edge',
                'p0',
                'the central estimate needs the peripheral pressure after the '
                'record (mirrored there)',
            ),
        ]
    warm = max(lag, propagator.settling_samples(0.01))
    flags = [
        FlaggedSpan(
            max(0, f.start - before),
            min(n, f.stop + lag + after),
            f.reason,
            f.channel,
            f.detail + f'; extended by {before} / {lag + after} samples for the derived pressures',
        )
        if f.reason != 'central_estimate_edge'
        else f
        for f in flags
    ]
    flags.append(
        FlaggedSpan(
            0,
            min(n, warm),
            'propagation_warmup',
            'all',
            f'P1/P2 need P0 up to {d2 * 1e3:.1f} ms before the record and '
            f'settle to 1 % within {warm / fs:.2f} s: the tree starts at rest '
            "at P0's first value",
        )
    )
    return tuple(sorted(flags, key=lambda f: (f.start, f.stop, f.reason)))


class RecordStream:
    """A record imported chunk by chunk: what `from_arrays` makes, in bounded memory.

    `stream_arrays`, `stream_csv` and `stream_wfdb` build one. What needs no samples is
    known at once (`fs`, `start_time`, `source`, `site`, `measured`, `estimated`,
    `arteries`, `method`); `chunks` yields the record's (P0, P1, P2) in Pa, chunk by chunk,
    once; after it, `flags` and `n_samples` are set. The samples equal `from_arrays` on the
    whole arrays: P0 of a measured site and the filled samples bit for bit, P1 and P2 to
    rounding (the propagation in chunks), a central estimate to 0.01 Pa (its blocks,
    `bcg_nodes.core.propagation.CentralEstimator`); the flags are the same. Memory holds the
    filters' spans (about 100 s of samples for a peripheral site, 16 s otherwise), not the
    record (except a three-site record's longest missing run, held to keep the sites aligned).
    `record` collects everything into a `BPRecord` (whole arrays).
    """

    def __init__(
        self,
        pieces: Iterable[Sequence[np.ndarray]],
        n_channels: int,
        fs: float,
        unit: str,
        *,
        start_time: float = 0.0,
        source: str = 'arrays',
        site: str = 'aortic_root',
        arteries: ArterialParams = DEFAULT_ARTERIES,
        rules: ArtefactRules = ArtefactRules(),
    ) -> None:
        self.unit = _check_setup(n_channels, fs, unit, site)
        self.fs, self.start_time, self.site, self.rules = float(fs), float(start_time), site, rules
        self._pieces, self._sites = pieces, SITES[:n_channels]
        self._raw_source = source
        self.arteries: ArterialParams | None = None
        self.tree: ArterialTree | None = None
        if n_channels == 3:
            self.source, self.measured, self.method = source, self._sites, ''
        else:
            self.arteries, self.tree = arteries, ArterialTree(arteries)
            self.method, self.measured, self.source = _one_site_text(site, self.tree, source)
        self.flags: tuple[FlaggedSpan, ...] = ()
        self.n_samples = 0
        self._used = False

    @property
    def estimated(self) -> tuple[str, ...]:
        """Which of p0, p1, p2 are model estimates."""
        return tuple(s for s in SITES if s not in self.measured)

    def flagged_intervals(self) -> list[tuple[float, float]]:
        """The union of all flags as merged (start, end) intervals in s (after `chunks`)."""
        return _intervals(self.flags, self.fs, self.start_time)

    def chunks(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(P0, P1, P2) in Pa, chunk by chunk (sizes vary); once per stream.

        Raises
        ------
        BPImportError
            As `from_arrays` (too short, a channel with no valid sample); raised when the
            stream reaches the point where it is known, so a consumer may have taken
            chunks before (nothing before `MIN_DURATION` s of samples).
        """
        if self._used:
            raise BPImportError('a RecordStream gives its chunks once')
        self._used = True
        fs, rules = self.fs, self.rules
        scans = [ChannelScan(fs, rules, name) for name in self._sites]
        wrong = [SpanTracker(1) for _ in self._sites]
        queues: list[list[np.ndarray]] = [[] for _ in self._sites]
        derive = self._derive()
        next(derive)
        n, held = 0, int(math.ceil(MIN_DURATION * fs))
        for piece in self._pieces:
            if len(piece) != len(self._sites):
                raise BPImportError(f'{len(piece)} channels in a chunk, expected {len(scans)}')
            sizes = {np.size(x) for x in piece}
            if len(sizes) != 1:
                raise BPImportError(f'the channels of a chunk differ in length: {sorted(sizes)}')
            for scan, track, queue, x in zip(scans, wrong, queues, piece):
                pa = to_pa(np.asarray(x, dtype=float).ravel(), self.unit)
                bad = np.isfinite(pa) & ~possible(pa)
                track.push(bad, pa, n)
                queue += scan.push(np.where(bad, np.nan, pa) if bad.any() else pa)
            n += sizes.pop()
            if n >= held:
                yield from derive.send(_take(queues, final=False))
        _check_duration(n, fs, self._raw_source)
        flags: list[FlaggedSpan] = []
        for name, scan, track, queue in zip(self._sites, scans, wrong, queues):
            try:
                rest, found = scan.finish()
            except InputError as e:
                raise BPImportError(str(e)) from None
            track.finish()
            flags += [_impossible_flag(a, b, lo, hi, name) for a, b, lo, hi, _ in track.spans]
            flags += found
            queue += rest
        yield from derive.send(_take(queues, final=True))
        yield from derive.send(None)
        self.n_samples = n
        if self.tree is None:
            self.flags = tuple(sorted(flags, key=lambda f: (f.start, f.stop, f.reason)))
        else:
            self.flags = _one_site_flags(flags, n, fs, self.site, self._propagator)

    def _derive(self) -> Generator[list, list[np.ndarray] | None, None]:
        """Coroutine: filled channel samples in (None: the end), (P0, P1, P2) chunks out."""
        out: list = []
        if self.tree is None:
            while (got := (yield out)) is not None:
                out = [tuple(got)] if got[0].size else []
            yield []
            return
        self._propagator = PressurePropagator(self.fs, self.tree)
        central = None
        if self.site != 'aortic_root':
            central = CentralEstimator(self.fs, self.site, self.tree)
        while True:
            got = yield out
            if got is None:
                p0 = central.finish() if central is not None else np.empty(0)
            else:
                p0 = central.push(got[0]) if central is not None else got[0]
            out = []
            if p0.size:
                p1, p2 = self._propagator.process(p0)
                out = [(p0, p1, p2)]
            if got is None:
                yield out
                return

    def record(self) -> BPRecord:
        """Every chunk joined: the whole record."""
        parts = list(self.chunks())
        joined = [np.concatenate([c[i] for c in parts]) for i in range(3)] if parts else []
        return BPRecord(
            fs=self.fs,
            p0=joined[0],
            p1=joined[1],
            p2=joined[2],
            start_time=self.start_time,
            source=self.source,
            flags=self.flags,
            measured=self.measured,
            site=self.site,
            arteries=self.arteries,
            method=self.method,
        )


def _intervals(
    flags: Sequence[FlaggedSpan], fs: float, start_time: float
) -> list[tuple[float, float]]:
    """The union of the flags' samples as merged (start, end) intervals, s."""
    out: list[list[int]] = []
    for f in sorted((f for f in flags if f.stop > f.start), key=lambda f: f.start):
        if out and f.start <= out[-1][1]:
            out[-1][1] = max(out[-1][1], f.stop)
        else:
            out.append([f.start, f.stop])
    return [(start_time + a / fs, start_time + b / fs) for a, b in out]


def _take(queues: list[list[np.ndarray]], final: bool) -> list[np.ndarray]:
    """The samples every channel has (all, when `final`), taken off the queues."""
    have = [sum(x.size for x in q) for q in queues]
    m = max(have) if final else min(have)
    out = []
    for q in queues:
        joined = np.concatenate(q) if q else np.empty(0)
        out.append(joined[:m])
        q[:] = [joined[m:]] if joined.size > m else []
    return out


def stream_arrays(
    pressures: Sequence[np.ndarray], fs: float, unit: str, *, chunk: int = 1 << 16, **kw: Any
) -> RecordStream:
    """`from_arrays`' input as a `RecordStream` of `chunk`-sample pieces (tests, benches)."""
    arrays = [np.asarray(p, dtype=float) for p in pressures]
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        raise BPImportError(
            f'pressures must be 1-D of one length, got shapes {[a.shape for a in arrays]}'
        )
    n = arrays[0].size
    pieces = ([a[i : i + chunk] for a in arrays] for i in range(0, n, max(1, chunk)))
    return RecordStream(pieces, len(arrays), fs, unit, **kw)


# --- CSV --------------------------------------------------------------------------------------


def _check_times(t: np.ndarray, lines: np.ndarray) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        raise BPImportError(
            f'line {lines[i]}: time {t[i]:g} s is not after {t[i - 1]:g} s '
            f'(line {lines[i - 1]}): times must increase strictly'
        )


def _interpolate(
    t: np.ndarray, values: list[np.ndarray], grid: np.ndarray, dt: float
) -> list[np.ndarray]:
    """`values` (each shape (n,), at times `t`) linearly interpolated at `grid` (inside or at
    the end of ``t[0]..t[-1]``); grid points inside holes longer than 1.5 `dt` -> NaN."""
    j = np.clip(np.searchsorted(t, grid, side='right') - 1, 0, t.size - 2)
    hole = (t[j + 1] - t[j] > 1.5 * dt) & (grid > t[j] + 1e-9 * dt)
    out = []
    for v in values:
        w = (grid - t[j]) / (t[j + 1] - t[j])
        r = v[j] + w * (v[j + 1] - v[j])  # NaN neighbours give NaN
        r[hole] = np.nan
        out.append(r)
    return out


def stream_csv(
    path: str | Path,
    *,
    columns: str | Sequence[str] | None = None,
    unit: str | None = None,
    fs: float | None = None,
    time_column: str | None = None,
    delimiter: str | None = None,
    resample: bool = False,
    unit_check: bool = True,
    site: str = 'aortic_root',
    arteries: ArterialParams = DEFAULT_ARTERIES,
    rules: ArtefactRules = ArtefactRules(),
    chunk_rows: int = 1 << 16,
) -> RecordStream:
    """Import pressures from a CSV file, chunk by chunk (`read_csv`: the whole record).

    The file's layout is read by `bcg_nodes.core.csv_layout`: the delimiter (tab, ``;``,
    ``,``, blanks) and a decimal comma detected, blank and ``#`` comment lines skipped, the
    header (or none: columns ``1``, ``2``, ...) with units as ``name [unit]``, ``name
    (unit)``, ``name_unit`` or a row of units under it. Names are matched
    case-insensitively. Empty cells and ``nan`` / ``NA`` are missing samples. The messages
    name the ``bcg import csv`` flags (``--columns`` for `columns`, and so on).

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : str or sequence of str, optional
        One pressure column (at `site`; P0, P1, P2 derived) or three (P0, P1, P2), by name.
        Default: the one column that may be a pressure (not time; a pressure unit or
        none), or ``p0, p1, p2`` if those are the ones; several others are an error that
        lists them.
    unit : str, optional
        Pressure unit (``'mmHg'``, ``'kPa'``, ``'Pa'``) for columns whose header gives none;
        a header unit that differs is an error.
    fs : float, optional
        Sample rate, Hz. Without it the time column gives the times.
    time_column : str, optional
        Name of the time column (unit ``s`` or ``ms`` in its header; default s). Default,
        when `fs` is not given: a column named ``time`` / ``t`` or in a time unit, or the
        first of a file without a header.
    delimiter : str, optional
        Field separator (``' '``: runs of blanks); None: detected.
    resample : bool
        Irregular time stamps: False (default) raises naming the first irregular line;
        True interpolates linearly onto a uniform grid at the median interval, with an
        `IrregularSamplingWarning` (holes become flagged missing samples).
    unit_check : bool
        Refuse a column whose first `UNIT_CHECK_ROWS` samples are no arterial pressure in
        its unit but typical in another (`bcg_nodes.core.plausibility.likely_unit`: kPa
        given as mmHg), naming that unit (default True).
    site, arteries
        As in `from_arrays`: the measurement site of one-site input and the tree.
        For one-site files.
    rules : ArtefactRules
        Flag thresholds.
    chunk_rows : int
        Rows parsed at a time (memory; the result does not depend on it).

    Returns
    -------
    RecordStream
    """
    path = Path(path)
    wanted = None if columns is None else [columns] if isinstance(columns, str) else list(columns)
    fh = regular_file(path, 'CSV file').open(
        newline='', encoding='utf-8-sig'
    )  # Excel's 'CSV UTF-8' starts with a BOM
    try:
        try:
            text = csv_layout.CsvText(fh, str(path), delimiter)
            layout, numbered = csv_layout.read_layout(text)
            idx, t_idx = csv_layout.choose_columns(layout, wanted, time_column, fs, str(path))
            cols = [layout.columns[i] for i in idx]
            units = [csv_layout.column_unit(c, unit, layout.header_line) for c in cols]
            t_scale = 1.0
            if t_idx is not None:
                t_scale = csv_layout.time_scale(layout.columns[t_idx], layout.header_line)
        except InputError as e:
            raise BPImportError(str(e)) from None
        names = layout.names
        parse = _RowParser(len(names), idx, t_idx, names, t_scale, chunk_rows, text.decimal)
        blocks = parse.blocks(numbered)
        if unit_check:
            blocks = _unit_checked(blocks, cols, units, path)
        start_time = 0.0
        if t_idx is not None:
            timing = _Timing(path, fs, resample, blocks, chunk_rows)  # the file once, spooled
            fs, start_time, blocks = timing.fs, timing.start_time, timing.blocks()
            if t_scale == 1.0 and fs < MIN_FS <= fs * 1e3:  # ms read as s
                time = layout.columns[t_idx]
                raise BPImportError(
                    f'{path}: the time column {time.label!r} in s gives {fs:g} Hz, too slow (the '
                    f'minimum is {MIN_FS:g} Hz): if it is in ms, write "{time.name} [ms]" in the '
                    'header, or pass --fs'
                )
        elif fs is None:
            raise BPImportError(f'{path}: too few rows (0) to read a sample rate')
        common = units[0] if len(set(units)) == 1 else 'Pa'
        pieces = (
            [b[:, 2 + k] if common != 'Pa' else to_pa(b[:, 2 + k], u) for k, u in enumerate(units)]
            for b in blocks
        )
        described = ', '.join(f'{names[i]!r} ({u})' for i, u in zip(idx, units))
        header = 'no header, ' if layout.headerless else ''
        return RecordStream(
            _closing(pieces, fh, path),
            len(idx),
            fs,
            common,
            start_time=start_time,
            source=f'CSV {path} ({header}{text.described}): {described} at {fs:g} Hz',
            site=site,
            arteries=arteries,
            rules=rules,
        )
    except BPImportError as e:
        fh.close()
        raise _in_file(e, path) from None
    except BaseException:
        fh.close()
        raise


def _in_file(e: BPImportError, path: Path) -> BPImportError:
    """`e` with its message starting with the file's name."""
    return e if str(e).startswith(str(path)) else BPImportError(f'{path}: {e}')


def _unit_checked(
    blocks: Iterator[np.ndarray], cols: list[csv_layout.Column], units: list[str], path: Path
) -> Iterator[np.ndarray]:
    """`blocks` (parsed, ``[line, time, pressures...]``), after the first `UNIT_CHECK_ROWS`
    rows' pressures are found to fit their units (read ahead now, then given again).

    Raises
    ------
    BPImportError
        A column whose values are no arterial pressure in its unit but typical in another
        (`likely_unit`); the message names that unit and the flag to pass.
    """
    taken, have = [], 0
    for b in blocks:
        taken.append(b)
        have += b.shape[0]
        if have >= UNIT_CHECK_ROWS:
            break
    if taken:
        head = np.concatenate(taken)[:UNIT_CHECK_ROWS]
        for k, (col, u) in enumerate(zip(cols, units)):
            values = head[:, 2 + k]
            other = likely_unit(values, u)
            if other is None:
                continue
            finite = values[np.isfinite(values)]
            med = float(np.median(finite))
            fix = (
                f'correct its header to "{col.name} [{other}]"'
                if col.unit is not None
                else f'pass --unit {other}'
            )
            raise BPImportError(
                f'{path}: column {col.name!r} is in {u} by '
                f'{"its header" if col.unit is not None else "--unit"}, but its values (median '
                f'{med:.4g}, {finite.min():.4g} to {finite.max():.4g} in the first '
                f'{values.size} rows) would be {pa_to_mmhg(to_pa(med, u)):.3g} mmHg: they '
                f'look like {other} ({pa_to_mmhg(to_pa(med, other)):.0f} mmHg); {fix}, or '
                f'pass --no-unit-check to import them as {u}'
            )
    return itertools.chain(taken, blocks)


def read_csv(path: str | Path, **kw: Any) -> BPRecord:
    """Import pressures from a CSV file as a whole `BPRecord` (`stream_csv`'s options)."""
    return stream_csv(path, **kw).record()


def _closing(pieces: Iterator[list[np.ndarray]], fh: Any, path: Path) -> Iterator[list[np.ndarray]]:
    """`pieces`, closing `fh` at their end (or when dropped); their errors name `path`."""
    with fh:
        try:
            yield from pieces
        except BPImportError as e:
            raise _in_file(e, path) from None


def _said(e: BaseException) -> str:
    """An exception's message on one line, at most 200 characters."""
    text = ' '.join(str(e).split()) or type(e).__name__
    return text if len(text) <= 200 else text[:197] + '...'


class _RowParser:
    """CSV rows -> float blocks ``[line, time (s), pressure columns...]``, `rows` at a time;
    a bad row or cell raises naming its line."""

    def __init__(
        self,
        width: int,
        idx: list[int],
        t_idx: int | None,
        names: list[str],
        t_scale: float,
        rows: int,
        decimal: str = '.',
    ) -> None:
        self.width, self.idx, self.t_idx, self.names = width, idx, t_idx, names
        self.t_scale, self.rows, self.decimal = t_scale, max(1, int(rows)), decimal

    def _block(self, rows: list[tuple[int, list[str]]]) -> np.ndarray:
        cols = ([self.t_idx] if self.t_idx is not None else [-1]) + self.idx
        data = np.empty((len(rows), 2 + len(self.idx)))
        for r, (line, row) in enumerate(rows):
            if len(row) != self.width:
                raise BPImportError(f'line {line}: {len(row)} fields, the header has {self.width}')
            data[r, 0] = line
            data[r, 1] = np.nan
            for k, c in enumerate(cols):
                if c < 0:
                    continue
                cell = row[c].strip()
                if cell.lower() in csv_layout.MISSING:
                    if c == self.t_idx:
                        raise BPImportError(f'line {line}: time is missing')
                    data[r, 1 + k] = np.nan
                    continue
                try:
                    data[r, 1 + k] = float(cell.replace(',', '.') if self.decimal == ',' else cell)
                except ValueError:
                    value = csv_layout.number(cell, self.decimal)  # quoted
                    if value is None:
                        raise BPImportError(
                            f'line {line}: column {self.names[c]!r}: '
                            f'{csv_layout.not_a_number(cell)}'
                        ) from None
                    data[r, 1 + k] = value
                if c == self.t_idx and not np.isfinite(data[r, 1 + k]):
                    raise BPImportError(f'line {line}: time {cell!r} is not finite')
        data[:, 1] *= self.t_scale
        return data

    def blocks(self, numbered: Iterator[tuple[int, list[str]]]) -> Iterator[np.ndarray]:
        rows: list[tuple[int, list[str]]] = []
        for item in numbered:
            rows.append(item)
            if len(rows) == self.rows:
                yield self._block(rows)
                rows = []
        if rows:
            yield self._block(rows)


class _Timing:
    """A CSV's sample rate and start from its time column, in bounded memory.

    Reads the parsed blocks once into a temporary file (8 bytes a value); the checks, the
    grid and any resampling are then made on it block by block. The grid is a least-squares
    line through the times (to rounding of ``np.polyfit``; the sums over fixed blocks of the
    spool, so it does not depend on how the rows were parsed). When some interval is more
    than 45 % off the shortest, the median interval is found exactly (``np.median``'s, by
    narrowing bins in passes over the spool) and an interval more than 50 % off it makes the
    file irregular: an error, or with ``resample=True`` a linear resampling at that interval,
    made `rows` at a time (equal, bit for bit, for any `rows`).
    """

    def __init__(
        self,
        path: Path,
        fs: float | None,
        resample: bool,
        blocks: Iterator[np.ndarray],
        rows: int = 1 << 16,
    ) -> None:
        self.path, self._spool, self.rows = path, tempfile.TemporaryFile(), max(1, int(rows))
        self.n, prev, dt_lo, dt_hi, width = 0, None, math.inf, 0.0, 0
        for b in blocks:
            t, width = b[:, 1], b.shape[1]
            both = t if prev is None else np.concatenate([[prev[1]], t])
            lines = b[:, 0] if prev is None else np.concatenate([[prev[0]], b[:, 0]])
            _check_times(both, lines.astype(np.int64))
            dt = np.diff(both)
            if dt.size:
                dt_lo, dt_hi = min(dt_lo, float(dt.min())), max(dt_hi, float(dt.max()))
            prev = (b[-1, 0], b[-1, 1])
            self.n += b.shape[0]
            self._spool.write(np.ascontiguousarray(b).tobytes())
        self.width = width
        self._resample_dt: float | None = None
        if self.n < 2:
            if fs is None:
                raise BPImportError(f'{path}: too few rows ({self.n}) to read a sample rate')
            self.fs, self.start_time = float(fs), 0.0
            return
        irregular = None
        if dt_hi - dt_lo > 0.45 * dt_lo:  # some interval may be 50 % off the median
            med = self._median_interval(dt_lo, dt_hi)
            start, dt, irregular = self._row(0)[0], med, self._first_off(med)
        if irregular is None:
            start, dt, irregular = self._fit()
        if irregular is not None:
            t, line = self._row(irregular)
            where = f'line {line}: time {t:g} s breaks the {dt:g} s sampling interval (median)'
            if not resample:
                raise BPImportError(
                    f'{where}: irregular sampling. Fix the file, or pass '
                    f'--resample to interpolate onto a uniform '
                    f'{1 / dt:g} Hz grid'
                )
            warnings.warn(
                f'{path}: {where}; resampled linearly onto a uniform {1 / dt:g} Hz grid',
                IrregularSamplingWarning,
                stacklevel=4,
            )
            start, self._resample_dt = self._row(0)[0], dt
        if fs is not None and abs(fs * dt - 1.0) > 1e-3:
            raise BPImportError(f'--fs {fs:g} Hz contradicts the time column ({1 / dt:g} Hz)')
        self.fs, self.start_time = 1.0 / dt, start

    def _read(self, rows: int = 1 << 16) -> Iterator[np.ndarray]:
        self._spool.seek(0)
        while data := self._spool.read(rows * self.width * 8):
            yield np.frombuffer(data).reshape(-1, self.width)

    def _row(self, i: int) -> tuple[float, int]:
        self._spool.seek(i * self.width * 8)
        row = np.frombuffer(self._spool.read(self.width * 8))
        return float(row[1]), int(row[0])

    def _intervals(self) -> Iterator[np.ndarray]:
        """The time column's intervals (s), block by block."""
        prev = None
        for b in self._read():
            t = b[:, 1] if prev is None else np.concatenate([[prev], b[:, 1]])
            prev = b[-1, 1]
            yield np.diff(t)

    def _median_interval(self, lo: float, hi: float) -> float:
        """``np.median`` of the intervals (all within ``[lo, hi]``), exactly."""
        m = self.n - 1
        middle = [self._order_statistic(r, lo, hi) for r in sorted({(m - 1) // 2, m // 2})]
        return float(np.mean(np.array(middle)))  # np.median's mean of the middle two

    def _order_statistic(self, rank: int, lo: float, hi: float, bins: int = 1024) -> float:
        """The `rank`-th smallest interval (0-based), by narrowing ``[lo, hi]`` to the bin
        that holds it, a pass over the spool each, until at most 65536 are left (sorted) or
        they are all one value."""
        below, closed = 0, True
        while True:
            edges = np.linspace(lo, hi, bins + 1)
            counts = np.zeros(bins, dtype=np.int64)
            n_below, held, n_in, v_lo, v_hi = 0, [], 0, math.inf, -math.inf
            for d in self._intervals():
                n_below += int(np.count_nonzero(d < lo))
                x = d[(d >= lo) & ((d <= hi) if closed else (d < hi))]
                if not x.size:
                    continue
                n_in += x.size
                v_lo, v_hi = min(v_lo, float(x.min())), max(v_hi, float(x.max()))
                idx = np.clip(np.searchsorted(edges, x, side='right') - 1, 0, bins - 1)
                counts += np.bincount(idx, minlength=bins)
                if n_in <= 1 << 16:
                    held.append(x)
            below = n_below
            k = rank - below
            if v_lo == v_hi:
                return v_lo
            if n_in <= 1 << 16:
                return float(np.sort(np.concatenate(held))[k])
            b = int(np.searchsorted(np.cumsum(counts), k, side='right'))
            lo, hi, closed = float(edges[b]), float(edges[b + 1]), closed and b == bins - 1
            if hi <= lo:
                hi, closed = lo, True

    def _first_off(self, med: float) -> int | None:
        """Index of the first sample whose interval is more than 50 % off `med`, or None."""
        i0 = 1
        for d in self._intervals():
            off = np.flatnonzero(np.abs(d - med) > 0.5 * med)
            if off.size:
                return i0 + int(off[0])
            i0 += d.size
        return None

    def _fit(self) -> tuple[float, float, int | None]:
        """(intercept, slope, first sample off the line by > 0.25 slope or None); the sums
        over the spool's own blocks, so the fit does not depend on how the rows came."""
        n = self.n
        t_mean = sum(float(b[:, 1].sum()) for b in self._read()) / n
        i_mean, sxy, i0 = (n - 1) / 2.0, 0.0, 0
        for b in self._read():
            i = np.arange(i0, i0 + b.shape[0]) - i_mean
            sxy += float(i @ (b[:, 1] - t_mean))
            i0 += b.shape[0]
        slope = sxy / (n * (n * n - 1.0) / 12.0)
        icpt = t_mean - slope * i_mean
        i0 = 0
        for b in self._read():
            i = np.arange(i0, i0 + b.shape[0])
            far = np.flatnonzero(np.abs(b[:, 1] - (icpt + slope * i)) > 0.25 * slope)
            if far.size:
                return icpt, slope, i0 + int(far[0])
            i0 += b.shape[0]
        return icpt, slope, None

    def _resampled(self, dt: float) -> Iterator[np.ndarray]:
        """The rows linearly interpolated onto ``t[0] + k dt``, `rows` rows of the spool at a
        time (with the row before each block)."""
        t0, t_end = self._row(0)[0], self._row(self.n - 1)[0]
        total = int(math.floor((t_end - t0) / dt + 1e-9)) + 1
        k, carry, seen = 0, np.empty((0, self.width)), 0
        for b in self._read(self.rows):
            block = np.concatenate([carry, b])
            seen += b.shape[0]
            if block.shape[0] < 2:
                carry = block
                continue
            t = block[:, 1]
            stop = total if seen == self.n else min(total, int((t[-1] - t0) / dt) + 2)
            grid = t0 + np.arange(k, stop) * dt
            if seen < self.n:  # the points from the block's last time on: the next block's
                grid = grid[: int(np.searchsorted(grid, t[-1], side='left'))]
            values = _interpolate(t, [block[:, c] for c in range(2, self.width)], grid, dt)
            yield np.column_stack([np.zeros(grid.size), grid, *values])
            k, carry = k + grid.size, block[-1:]

    def blocks(self) -> Iterator[np.ndarray]:
        """The parsed (or resampled) rows again, block by block; the spool closed after."""
        with self._spool:
            if self._resample_dt is not None:  # handed on as the rows: 65536 at a time
                yield from _reblocked(self._resampled(self._resample_dt), 1 << 16)
            else:
                yield from self._read()


def _reblocked(blocks: Iterator[np.ndarray], rows: int) -> Iterator[np.ndarray]:
    """2-D `blocks` re-cut into blocks of `rows` rows (the last one shorter)."""
    held: list[np.ndarray] = []
    have = 0
    for b in blocks:
        held.append(b)
        have += b.shape[0]
        while have >= rows:
            joined = np.concatenate(held)
            yield joined[:rows]
            held, have = [joined[rows:]], have - rows
    if have:
        yield np.concatenate(held)


# --- WFDB -------------------------------------------------------------------------------------


def stream_wfdb(
    record: str | Path,
    *,
    channels: str | int | Sequence[str | int] = 'ABP',
    sampfrom: int = 0,
    sampto: int | None = None,
    site: str = 'aortic_root',
    arteries: ArterialParams = DEFAULT_ARTERIES,
    rules: ArtefactRules = ArtefactRules(),
    block: int = 1 << 18,
) -> RecordStream:
    """Import pressures from a PhysioNet WFDB record (``.hea`` + signal files), read in
    blocks of `block` samples (``rdrecord``'s ``sampfrom`` / ``sampto``; `read_wfdb`: the
    whole record).

    Parameters
    ----------
    record : str or Path
        Record path without extension (a ``.hea`` / ``.dat`` suffix is ignored).
    channels : str or int or sequence
        One channel (P0) or three (P0, P1, P2), each by name (``'ABP'``; exact, then
        case-insensitive) or index.
    sampfrom, sampto : int
        Sample range to read (``sampto`` exclusive; None: to the end).
    site, arteries
        As in `from_arrays`: the measurement site of one-site input and the tree.
        For one-site records.
    rules : ArtefactRules
        Flag thresholds.

    Returns
    -------
    BPRecord
        In the units the record declares per channel (converted to Pa); ``start_time =
        sampfrom / fs``.
    """
    import wfdb

    record = Path(record)
    if record.suffix in ('.hea', '.dat'):
        record = record.with_suffix('')
    hea = record.with_name(record.name + '.hea')
    if hea.exists():
        regular_file(hea, 'WFDB header')
    try:
        header = wfdb.rdheader(str(record))
    except FileNotFoundError as e:
        raise FileNotFoundError(f'WFDB record {record}: {e}') from None
    except OSError:
        raise
    except Exception as e:  # wfdb raises many types for a header it cannot parse
        raise BPImportError(f'WFDB record {record}: unreadable header: {_said(e)}') from None
    for name in dict.fromkeys(header.file_name or []):
        if (record.parent / name).exists():
            regular_file(record.parent / name, 'WFDB signal file')
    names, units = list(header.sig_name), list(header.units)
    listing = ', '.join(f'{i} {n!r} ({u})' for i, (n, u) in enumerate(zip(names, units)))
    wanted = [channels] if isinstance(channels, (str, int)) else list(channels)
    if len(wanted) not in (1, 3):
        raise BPImportError(f'--channel: give one (P0) or three (P0, P1, P2), got {wanted}')
    idx = []
    for w in wanted:
        if isinstance(w, (int, np.integer)):
            if not 0 <= w < len(names):
                raise BPImportError(
                    f'{record}: channel index {w} out of range; the record '
                    f'has {len(names)} channels: {listing}'
                )
            idx.append(int(w))
        else:
            exact = [i for i, n in enumerate(names) if n == w]
            loose = [i for i, n in enumerate(names) if n.lower() == str(w).lower()]
            if not (exact or loose):
                raise BPImportError(f'{record}: no channel named {w!r}; channels: {listing}')
            idx.append((exact or loose)[0])
    chan_units = []
    for i in idx:
        try:
            chan_units.append(pressure_unit(units[i]))
        except UnknownUnitError:
            raise BPImportError(
                f'{record}: channel {names[i]!r} (index {i}) is in {units[i]!r}, not a '
                f'pressure unit ({", ".join(PRESSURE_UNITS)}); choose a pressure channel: '
                f'{listing}'
            ) from None
    unique = sorted(set(idx))  # wfdb cannot read a channel twice
    fs = float(header.fs or 0.0)
    if not (math.isfinite(fs) and fs > 0):
        raise BPImportError(f'{record}: the header gives a sample rate of {header.fs!r} Hz')
    length = int(header.sig_len or 0)
    stop = length if sampto is None else min(int(sampto), length)
    if not 0 <= sampfrom < max(stop, 1):
        raise BPImportError(
            f'{record}: sample range {sampfrom}-{stop} is outside the record (0-{length})'
        )

    def blocks() -> Iterator[list[np.ndarray]]:
        for a in range(sampfrom, stop, block):
            try:
                rec = wfdb.rdrecord(
                    str(record), channels=unique, sampfrom=a, sampto=min(stop, a + block)
                )
            except OSError:
                raise
            except Exception as e:  # a truncated or malformed signal file
                raise BPImportError(
                    f'WFDB record {record}: samples {a}-{min(stop, a + block)} unreadable: '
                    f'{_said(e)}'
                ) from None
            signals = np.asarray(rec.p_signal, dtype=float)
            yield [to_pa(signals[:, unique.index(i)], u) for i, u in zip(idx, chan_units)]

    base = f', base time {header.base_time}' if header.base_time is not None else ''
    described = ', '.join(f'{names[i]!r} (index {i}, {units[i]})' for i in idx)
    return RecordStream(
        blocks(),
        len(idx),
        fs,
        'Pa',
        start_time=sampfrom / fs,
        source=f'WFDB record {record}: {described} at {fs:g} Hz{base}',
        site=site,
        arteries=arteries,
        rules=rules,
    )


def read_wfdb(record: str | Path, **kw: Any) -> BPRecord:
    """Import pressures from a WFDB record as a whole `BPRecord` (`stream_wfdb`'s options)."""
    return stream_wfdb(record, **kw).record()
