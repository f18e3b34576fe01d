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

* CSV structure: no header, a missing or duplicated column, a row with the wrong number
  of fields, a value that is not a number -- the message names the line (1-based, as in
  an editor) and the column;
* time: not strictly increasing (names the line and the previous one); irregular
  sampling (names the first irregular line) unless ``resample=True``;
* units: an unknown pressure unit (lists the allowed ones), none declared, or a header
  unit that contradicts the caller's;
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

import csv
import dataclasses
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import SITES as ARTERIAL_SITES
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.errors import InputError
from bcg_nodes.core.plausibility import IMPOSSIBLE_PRESSURE, PRESSURE_RANGE_PA, possible
from bcg_nodes.core.propagation import PressurePropagator, central_from_peripheral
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
    'detect_artefacts',
    'fill_missing',
    'from_arrays',
    'read_csv',
    'read_wfdb',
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
_TIME_UNITS = {'s': 1.0, 'ms': 1e-3}
_TIME_NAMES = ('time', 't')
_MISSING = {'', 'nan', 'na', 'n/a', 'null', 'none', '-'}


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
        return [
            (self.start_time + a / self.fs, self.start_time + b / self.fs)
            for a, b in _runs(self.flagged_mask())
        ]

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
        for a, b in _runs(bad):
            what = f'{b - a} missing samples ({(b - a) / fs:.3f} s) from sample {a}'
            if (b - a) / fs > max_fill:
                flags.append(
                    FlaggedSpan(
                        a,
                        b,
                        'nan_gap',
                        channel,
                        f'{what}: longer than {max_fill:g} s, bridged linearly, not usable',
                    )
                )
            else:
                flags.append(
                    FlaggedSpan(
                        a, b, 'nan_interpolated', channel, f'{what}: filled by linear interpolation'
                    )
                )
    return p, flags


def _drop_impossible(p: np.ndarray, channel: str) -> tuple[np.ndarray, list[FlaggedSpan]]:
    """Physically impossible samples (Pa; finite, outside `PRESSURE_RANGE_PA`) made missing,
    so that `fill_missing` fills them and no filter (the tree's propagation) sees them; each
    run flagged ``impossible_pressure``."""
    bad = np.isfinite(p) & ~possible(p)
    if not bad.any():
        return p, []
    lo, hi = (pa_to_mmhg(v) for v in PRESSURE_RANGE_PA)
    flags = [
        FlaggedSpan(
            a,
            b,
            IMPOSSIBLE_PRESSURE,
            channel,
            f'{channel} {b - a} samples outside the physically possible {lo:g} to {hi:g} mmHg '
            f'(from {pa_to_mmhg(p[a:b].min()):.3g} to {pa_to_mmhg(p[a:b].max()):.3g} mmHg): '
            'treated as missing',
        )
        for a, b in _runs(bad)
    ]
    return np.where(bad, np.nan, p), flags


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
    checks = [
        (
            'implausible_low',
            p < lo,
            lambda s: (
                f'below {rules.plausible_mmhg[0]:g} mmHg (min {pa_to_mmhg(s.min()):.1f} mmHg)'
            ),
        ),
        (
            'implausible_high',
            p > hi,
            lambda s: (
                f'above {rules.plausible_mmhg[1]:g} mmHg (max {pa_to_mmhg(s.max()):.1f} mmHg)'
            ),
        ),
        (
            'no_pulsatility',
            flat,
            lambda s: (
                f'peak-to-peak below {rules.min_pulse_mmhg:g} '
                f'mmHg over {rules.pulse_window:g} s windows (range {pa_to_mmhg(s.min()):.1f} to '
                f'{pa_to_mmhg(s.max()):.1f} mmHg)'
            ),
        ),
        (
            'slew',
            fast,
            lambda s: (
                f'changes faster than {rules.max_slew_mmhg_per_s:g} mmHg/s '
                f'(up to {pa_to_mmhg(np.abs(np.diff(s)).max() * fs):.0f} mmHg/s)'
            ),
        ),
    ]
    flags = []
    gap = int(round(rules.merge_gap * fs))
    for reason, mask, describe in checks:
        for a, b in _runs(_close(mask, gap)):
            flags.append(FlaggedSpan(a, b, reason, channel, f'{channel} {describe(p[a:b])}'))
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


# --- CSV --------------------------------------------------------------------------------------

_HEADER_FIELD = re.compile(
    r'^\s*(?P<name>[^\[\(]*?)\s*(?:[\[\(]\s*(?P<unit>[^\]\)]*?)\s*'
    r'[\]\)])?\s*$'
)


def _parse_header(fields: list[str], line: int) -> list[tuple[str, str | None]]:
    out = []
    for f in fields:
        m = _HEADER_FIELD.match(f)
        if m is None or not m['name']:
            raise BPImportError(f'line {line}: header field {f!r} is not "name" or "name [unit]"')
        out.append((m['name'].lower(), m['unit'] or None))
    names = [name for name, _ in out]
    for name in names:
        try:
            float(name)
        except ValueError:
            continue
        raise BPImportError(
            f'line {line}: no header: the first line must name the columns, '
            'e.g. "time [s],p0 [mmHg]" (lines starting with "#" are comments, '
            'so a header written as "# time,..." is not seen)'
        )
    dup = sorted({name for name in names if names.count(name) > 1})
    if dup:
        raise BPImportError(f'line {line}: duplicate column name(s) {dup}')
    return out


def _column(names: list[str], wanted: str, line: int, role: str) -> int:
    try:
        return names.index(wanted.lower())
    except ValueError:
        raise BPImportError(
            f'line {line}: no column {wanted!r} for {role}; the columns are {names}'
        ) from None


def _check_times(t: np.ndarray, lines: np.ndarray) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        raise BPImportError(
            f'line {lines[i]}: time {t[i]:g} s is not after {t[i - 1]:g} s '
            f'(line {lines[i - 1]}): times must increase strictly'
        )


def _regular_grid(t: np.ndarray) -> tuple[float, float, int | None]:
    """(start, interval, index of the first irregular sample or None)."""
    dt = np.diff(t)
    med = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - med) > 0.5 * med)
    if off.size:
        return float(t[0]), med, int(off[0]) + 1
    i = np.arange(t.size)
    slope, icpt = np.polyfit(i, t, 1)
    resid = np.abs(t - (icpt + slope * i))
    far = np.flatnonzero(resid > 0.25 * slope)
    return float(icpt), float(slope), (int(far[0]) if far.size else None)


def _resample(
    t: np.ndarray, values: list[np.ndarray], dt: float
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Linear interpolation onto ``t[0] + k dt``; points inside holes > 1.5 dt -> NaN."""
    grid = t[0] + np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1) * dt
    j = np.clip(np.searchsorted(t, grid, side='right') - 1, 0, t.size - 2)
    hole = (t[j + 1] - t[j] > 1.5 * dt) & (grid > t[j] + 1e-9 * dt)
    out = []
    for v in values:
        w = (grid - t[j]) / (t[j + 1] - t[j])
        r = v[j] + w * (v[j + 1] - v[j])  # NaN neighbours give NaN
        r[hole] = np.nan
        out.append(r)
    return grid, out


def read_csv(
    path: str | Path,
    *,
    columns: str | Sequence[str] = 'p0',
    unit: str | None = None,
    fs: float | None = None,
    time_column: str | None = None,
    delimiter: str = ',',
    resample: bool = False,
    site: str = 'aortic_root',
    arteries: ArterialParams = DEFAULT_ARTERIES,
    rules: ArtefactRules = ArtefactRules(),
) -> BPRecord:
    """Import pressures from a CSV file.

    The first line that is neither blank nor a ``#`` comment is the header; fields are
    ``name`` or ``name [unit]`` / ``name (unit)``, e.g. ``time [s],p0 [mmHg]``. Names are
    matched case-insensitively. Empty cells and ``nan`` / ``NA`` are missing samples.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : str or sequence of str
        One pressure column (at `site`; P0, P1, P2 derived) or three (P0, P1, P2), by name.
    unit : str, optional
        Pressure unit (``'mmHg'``, ``'kPa'``, ``'Pa'``) for columns whose header gives none;
        a header unit that differs is an error.
    fs : float, optional
        Sample rate, Hz. Without it the time column gives the times.
    time_column : str, optional
        Name of the time column (unit ``s`` or ``ms`` in its header; default s). Default:
        a column named ``time`` or ``t`` when `fs` is not given.
    delimiter : str
        Field separator.
    resample : bool
        Irregular time stamps: False (default) raises naming the first irregular line;
        True interpolates linearly onto a uniform grid at the median interval, with an
        `IrregularSamplingWarning` (holes become flagged missing samples).
    site, arteries
        As in `from_arrays`: the measurement site of one-site input and the tree.
        For one-site files.
    rules : ArtefactRules
        Flag thresholds.

    Returns
    -------
    BPRecord
    """
    path = Path(path)
    wanted = [columns] if isinstance(columns, str) else list(columns)
    if len(wanted) not in (1, 3):
        raise BPImportError(f'columns: give one name (P0) or three (P0, P1, P2), got {wanted}')
    rows: list[list[str]] = []
    lines: list[int] = []
    header: list[tuple[str, str | None]] | None = None
    header_line = 0
    with path.open(newline='') as fh:
        for line, row in enumerate(csv.reader(fh, delimiter=delimiter), start=1):
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith('#'):
                continue
            if header is None:
                header, header_line = _parse_header(row, line), line
            else:
                rows.append(row)
                lines.append(line)
    if header is None:
        raise BPImportError(f'{path}: empty file (no header line)')
    names = [name for name, _ in header]
    idx = [_column(names, w, header_line, 'pressure') for w in wanted]

    units = []
    for i in idx:
        name, head_unit = header[i]
        if head_unit is None and unit is None:
            raise BPImportError(
                f'line {header_line}: column {name!r} has no unit: pass unit= or write it in '
                f'the header, e.g. "{name} [mmHg]"; allowed units: {", ".join(PRESSURE_UNITS)}'
            )
        try:
            col_unit = pressure_unit(head_unit if head_unit is not None else unit)
            if head_unit is not None and unit is not None and pressure_unit(unit) != col_unit:
                raise BPImportError(
                    f'line {header_line}: column {name!r} is in {head_unit} '
                    f'by its header but unit={unit!r} was passed'
                )
        except UnknownUnitError as e:
            raise BPImportError(f'line {header_line}: column {name!r}: {e}') from None
        units.append(col_unit)

    if time_column is None and fs is None:
        found = [n for n in _TIME_NAMES if n in names]
        if not found:
            raise BPImportError(
                f'{path}: no time column (named {" or ".join(_TIME_NAMES)}) '
                'and no sample rate: pass fs= or time_column='
            )
        time_column = found[0]
    t_idx = _column(names, time_column, header_line, 'time') if time_column else None
    t_scale = 1.0
    if t_idx is not None:
        t_unit = header[t_idx][1] or 's'
        if t_unit not in _TIME_UNITS:
            raise BPImportError(
                f'line {header_line}: time unit {t_unit!r} is not one of {", ".join(_TIME_UNITS)}'
            )
        t_scale = _TIME_UNITS[t_unit]

    data = np.empty((len(rows), len(header)))
    needed = set(idx) | ({t_idx} if t_idx is not None else set())
    for r, (row, line) in enumerate(zip(rows, lines)):
        if len(row) != len(header):
            raise BPImportError(f'line {line}: {len(row)} fields, the header has {len(header)}')
        for c in needed:
            cell = row[c].strip()
            if cell.lower() in _MISSING:
                if c == t_idx:
                    raise BPImportError(f'line {line}: time is missing')
                data[r, c] = np.nan
                continue
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise BPImportError(
                    f'line {line}: column {names[c]!r}: {cell!r} is not a number'
                ) from None
            if c == t_idx and not np.isfinite(data[r, c]):
                raise BPImportError(f'line {line}: time {cell!r} is not finite')
    line_no = np.array(lines)
    values = [data[:, i] for i in idx]
    start_time = 0.0
    if t_idx is not None and len(rows) >= 2:
        t = data[:, t_idx] * t_scale
        _check_times(t, line_no)
        start, dt, irregular = _regular_grid(t)
        if irregular is not None:
            where = (
                f'line {line_no[irregular]}: time {t[irregular]:g} s breaks the '
                f'{dt:g} s sampling interval (median)'
            )
            if not resample:
                raise BPImportError(
                    f'{where}: irregular sampling. Fix the file, or pass '
                    f'resample=True to interpolate onto a uniform '
                    f'{1 / dt:g} Hz grid'
                )
            warnings.warn(
                f'{path}: {where}; resampled linearly onto a uniform {1 / dt:g} Hz grid',
                IrregularSamplingWarning,
                stacklevel=2,
            )
            grid, values = _resample(t, values, dt)
            start = float(grid[0])
        if fs is not None and abs(fs * dt - 1.0) > 1e-3:
            raise BPImportError(f'fs={fs:g} Hz contradicts the time column ({1 / dt:g} Hz)')
        fs, start_time = 1.0 / dt, start
    elif fs is None:
        raise BPImportError(f'{path}: too few rows ({len(rows)}) to read a sample rate')

    if len(set(units)) == 1:
        pressures, common = values, units[0]
    else:
        pressures, common = [to_pa(v, u) for v, u in zip(values, units)], 'Pa'
    described = ', '.join(f'{names[i]!r} ({u})' for i, u in zip(idx, units))
    return from_arrays(
        pressures,
        fs,
        common,
        start_time=start_time,
        source=f'CSV {path}: {described} at {fs:g} Hz',
        site=site,
        arteries=arteries,
        rules=rules,
    )


# --- WFDB -------------------------------------------------------------------------------------


def read_wfdb(
    record: str | Path,
    *,
    channels: str | int | Sequence[str | int] = 'ABP',
    sampfrom: int = 0,
    sampto: int | None = None,
    site: str = 'aortic_root',
    arteries: ArterialParams = DEFAULT_ARTERIES,
    rules: ArtefactRules = ArtefactRules(),
) -> BPRecord:
    """Import pressures from a PhysioNet WFDB record (``.hea`` + signal files).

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
    try:
        header = wfdb.rdheader(str(record))
    except FileNotFoundError as e:
        raise FileNotFoundError(f'WFDB record {record}: {e}') from None
    names, units = list(header.sig_name), list(header.units)
    listing = ', '.join(f'{i} {n!r} ({u})' for i, (n, u) in enumerate(zip(names, units)))
    wanted = [channels] if isinstance(channels, (str, int)) else list(channels)
    if len(wanted) not in (1, 3):
        raise BPImportError(f'channels: give one (P0) or three (P0, P1, P2), got {wanted}')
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
    rec = wfdb.rdrecord(str(record), channels=unique, sampfrom=sampfrom, sampto=sampto)
    signals = np.asarray(rec.p_signal, dtype=float)
    pressures = [to_pa(signals[:, unique.index(i)], u) for i, u in zip(idx, chan_units)]
    base = f', base time {rec.base_time}' if rec.base_time is not None else ''
    described = ', '.join(f'{names[i]!r} (index {i}, {units[i]})' for i in idx)
    return from_arrays(
        pressures,
        float(rec.fs),
        'Pa',
        start_time=sampfrom / float(rec.fs),
        source=f'WFDB record {record}: {described} at {rec.fs:g} Hz{base}',
        site=site,
        arteries=arteries,
        rules=rules,
    )
