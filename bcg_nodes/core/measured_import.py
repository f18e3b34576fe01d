"""Import of measured limb BCG: CSV files and WFDB records -> SI signals on one sample grid.

A measured recording is one BCG signal -- ``scale_displacement`` (m, mm, µm), ``scale_force``
(N), or ``wrist_acceleration`` (m/s^2, g = 9.80665 m/s^2, mg) -- in physical units or as raw
``counts`` with a gain (the SI value of one count), optionally with an ECG (V, mV, µV, counts)
and a BP channel on the same clock, in the same file or in a second CSV file. Every channel
comes out on the first file's sample grid, in SI (`SI_UNITS`), finite, with the spans not to
be trusted flagged (`bcg_nodes.core.spans.FlaggedSpan`, sample indices of that grid):

* missing samples (NaN, empty cells, +-inf): filled linearly and flagged ``nan_interpolated``
  / ``nan_gap`` (`bcg_nodes.core.bp_import.fill_missing`, the BP import's rule); a second
  file's samples outside its own time range are missing samples too;
* a BP channel goes through the BP import (`bcg_nodes.core.bp_import.from_arrays`: its site,
  arterial tree, artefact flags) on this grid -- a second file's BP is interpolated onto it
  first (low-passed at 0.45 of the grid's rate when it is sampled faster) -- so one sample
  index names the same instant on every topic.

Wrist acceleration from a three-axis sensor is projected on the head-to-foot axis, given
(``axis``: a vector in the sensor's frame pointing headward, normalised here) or estimated
(`estimate_axis`): the first principal axis (Jolliffe, *Principal Component Analysis*,
Springer 2002) of the three axes band-passed to 0.7-20 Hz -- which removes gravity and slow
posture changes and keeps the BCG's band (Inan et al., *Ballistocardiography and
seismocardiography: a review of recent advances*, IEEE J Biomed Health Inform 19:1414, 2015)
-- over the unflagged samples. Its sign: the raw (gravity-including) mean acceleration
projects positive on it -- an accelerometer at rest reads +1 g pointing up, so the axis
points headward for a subject standing still, as on a scale; when that projection is below
0.1 g (lying, or gravity removed in the file) the sign cannot be told and the largest
component is made positive (`AxisEstimate.sign_from_gravity` says which). The projected
signal keeps its gravity component (the mean), as measured.

Errors are `bcg_nodes.core.errors.InputError` (CSV structure and time: those of
`bcg_nodes.core.bp_import`, naming the line and column; a channel that does not exist, naming
the record's channels) or `ParameterError` (units, gain, axis), one line each. Values that
are implausible in their declared unit but typical in another (`likely_unit`: acceleration
declared g whose level is ~9.8, i.e. m/s^2) are refused unless ``unit_check=False``, as the
BP import refuses kPa declared mmHg (`bcg_nodes.core.plausibility.likely_unit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal as sps

from bcg_nodes.core import bp_import, csv_layout
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.files import regular_file
from bcg_nodes.core.plausibility import likely_unit as likely_pressure_unit
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.units import UnknownUnitError, pa_to_mmhg, pressure_unit, to_pa

__all__ = [
    'BCG_SIGNALS',
    'COUNTS',
    'ECG',
    'SI_UNITS',
    'STANDARD_GRAVITY',
    'UNITS',
    'AxisEstimate',
    'Channels',
    'MeasuredImport',
    'estimate_axis',
    'from_arrays',
    'likely_unit',
    'measured_unit',
    'read_csv',
    'read_wfdb',
    'si_factor',
]

STANDARD_GRAVITY = 9.80665
"""g, m/s^2 (the standard acceleration of gravity, CGPM 1901)."""
ECG = 'ecg'
BCG_SIGNALS = ('scale_displacement', 'scale_force', 'wrist_acceleration')
"""The measured BCG signals (``--signal``)."""
SI_UNITS: dict[str, str] = {
    'scale_displacement': 'm',
    'scale_force': 'N',
    'wrist_acceleration': 'm/s^2',
    ECG: 'V',
}
"""Each signal's SI unit, on the wire."""
COUNTS = 'counts'
"""Raw sensor counts: converted with a gain (the SI value of one count)."""
UNITS: dict[str, dict[str, float]] = {
    'scale_displacement': {'m': 1.0, 'mm': 1e-3, 'µm': 1e-6},
    'scale_force': {'N': 1.0},
    'wrist_acceleration': {'m/s^2': 1.0, 'g': STANDARD_GRAVITY, 'mg': 1e-3 * STANDARD_GRAVITY},
    ECG: {'V': 1.0, 'mV': 1e-3, 'µV': 1e-6},
}
"""Each signal's physical units -> SI per unit (and `COUNTS` for every signal)."""
_ALIASES = {
    'um': 'µm',
    'μm': 'µm',  # Greek mu
    'micrometre': 'µm',
    'micrometer': 'µm',
    'millimetre': 'mm',
    'millimeter': 'mm',
    'm/s2': 'm/s^2',
    'm/s²': 'm/s^2',
    'm/s/s': 'm/s^2',
    'ms^-2': 'm/s^2',
    'ms-2': 'm/s^2',
    'uv': 'µV',
    'μv': 'µV',
    'count': COUNTS,
    'adu': COUNTS,
    'nu': COUNTS,  # WFDB's "no unit"
}
_AXIS_BAND_HZ = (0.7, 20.0)
_SIGN_MIN_G = 0.1
_LEVEL_ROWS = bp_import.UNIT_CHECK_ROWS
_RULES = bp_import.ArtefactRules()


def measured_unit(signal: str, text: str) -> str:
    """The canonical unit of `signal` written `text` (case-insensitive, ``um`` = ``µm``).

    Raises:
        ParameterError: not a unit of that signal (the message lists them).
    """
    if signal not in UNITS:
        raise ParameterError(f'unknown signal {signal!r}; signals: {", ".join(SI_UNITS)}')
    key = text.strip().replace(' ', '')
    allowed = [*UNITS[signal], COUNTS]
    for name in allowed:
        if key.lower() == name.lower():
            return name
    alias = _ALIASES.get(key.lower())
    if alias in allowed:
        return alias
    raise ParameterError(f'{text!r} is not a unit of {signal}; allowed: {", ".join(allowed)}')


def si_factor(signal: str, unit: str, gain: float | None, flag: str = '--gain') -> float:
    """SI per unit of `signal` in `unit` (canonical); raw counts need `gain` (SI per count).

    Raises:
        ParameterError: counts without a gain, a gain for a physical unit, a gain that is
            zero or not finite.
    """
    if unit == COUNTS:
        if gain is None:
            raise ParameterError(
                f'{signal} in raw counts needs {flag} (the {SI_UNITS[signal]} of one count)'
            )
        if not (math.isfinite(gain) and gain != 0):
            raise ParameterError(f'{flag} must be a finite non-zero number, got {gain:g}')
        return float(gain)
    if gain is not None:
        raise ParameterError(
            f'{flag} converts raw counts: {signal} in {unit} takes none (or pass the unit counts)'
        )
    return UNITS[signal][unit]


# --- plausibility of a declared unit -----------------------------------------------------


def _level(signal: str, x: np.ndarray) -> float:
    """What the unit check reads, SI: the median magnitude of an acceleration (of the
    vector, for three axes: gravity included) or the 1st-99th percentile spread of the
    others."""
    x = x.reshape(x.shape[0], -1)
    ok = np.all(np.isfinite(x), axis=1)
    x = x[ok]
    if not x.size:
        return math.nan
    if signal == 'wrist_acceleration':
        return float(np.median(np.linalg.norm(x, axis=1)))
    p1, p99 = np.percentile(x[:, 0], [1, 99])
    return float(p99 - p1)


def _plausible(signal: str, level: float, n_axes: int) -> bool:
    """Whether a `_level` (SI) is one a body at rest can give: scale displacement spread
    1 nm-1 mm; scale force spread 1 mN-2 kN; wrist acceleration at most 2 g on one axis, and
    for three axes gravity (0.7-1.3 g) or none (below 0.5 m/s^2); ECG spread 50 µV-20 mV."""
    g = STANDARD_GRAVITY
    if signal == 'wrist_acceleration':
        if n_axes == 1:
            return level <= 2 * g
        return level <= 0.5 or 0.7 * g <= level <= 1.3 * g
    lo, hi = {'scale_displacement': (1e-9, 1e-3), 'scale_force': (1e-3, 2e3), ECG: (5e-5, 2e-2)}[
        signal
    ]
    return lo <= level <= hi


_TYPICAL = {'scale_displacement': 1e-5, 'wrist_acceleration': STANDARD_GRAVITY, ECG: 1.5e-3}
"""The level the candidate units are ranked by (closest in ratio first), SI: a 10 µm
displacement spread, gravity's 1 g, a 1.5 mV ECG spread."""


def likely_unit(signal: str, values: np.ndarray, unit: str, factor: float) -> str | None:
    """The unit `values` are far more likely in than `unit`, or None.

    Parameters
    ----------
    signal : str
    values : ndarray, shape (n,) or (n, 3)
        Samples as written in the source, in `unit` (rows with a non-finite value ignored).
    unit : str
        Their declared unit (canonical).
    factor : float
        SI per unit of `unit` (the gain for counts).

    Returns
    -------
    str or None
        None when the level read in `unit` is plausible (`_plausible`), or there is no finite
        sample; else the physical unit that makes it plausible and is closest to the typical
        level (`_TYPICAL`), or ``'counts'`` when none does (or `unit` is counts: a wrong gain).
    """
    level = _level(signal, np.asarray(values, dtype=float))
    n_axes = 1 if np.ndim(values) == 1 else np.shape(values)[1]
    if math.isnan(level) or _plausible(signal, level * factor, n_axes):
        return None
    fits = [
        u
        for u, f in UNITS[signal].items()
        if u != unit and _plausible(signal, level * f, n_axes) and level > 0
    ]
    if not fits or unit == COUNTS or signal not in _TYPICAL:
        return COUNTS
    return min(fits, key=lambda u: abs(math.log(level * UNITS[signal][u] / _TYPICAL[signal])))


def _check_unit(signal: str, ch: Channels, factor: float, where: str) -> None:
    """Refuse `ch` when `likely_unit` finds its values in another unit (the message names
    the unit, the values and the flags to pass)."""
    head = ch.values[:_LEVEL_ROWS]
    other = likely_unit(signal, head, ch.unit, factor)
    if other is None:
        return
    level = _level(signal, head)
    what = 'median magnitude' if signal == 'wrist_acceleration' else '1-99 % spread'
    si = SI_UNITS[signal]
    cols = ', '.join(repr(n) for n in ch.names)
    said = (
        f'{where}{"s" if len(ch.names) > 1 else ""} {cols} in {ch.unit} by {ch.declared_by}: '
        f'their {what} in the first '
        f'{head.shape[0]} rows, {level:.4g} {ch.unit}, would be {level * factor:.4g} {si}, '
        f'not a plausible {signal.replace("_", " ")}'
    )
    if other == COUNTS:
        fix = (
            'check the gain'
            if ch.unit == COUNTS
            else f'if they are raw counts pass {ch.flag} counts with the gain'
        )
    else:
        fix = (
            f'they look like {other} ({level * UNITS[signal][other]:.4g} {si}): pass '
            f'{ch.flag} {other}'
        )
    raise ParameterError(f'{said}; {fix}, or pass --no-unit-check to import them as {ch.unit}')


# --- the head-to-foot axis ----------------------------------------------------------------


@dataclass(frozen=True)
class AxisEstimate:
    """The head-to-foot axis of a three-axis recording, estimated (`estimate_axis`).

    Attributes
    ----------
    axis : ndarray, shape (3,)
        Unit vector in the sensor's frame (headward, see `sign_from_gravity`).
    explained : float
        Fraction of the band-passed signal's variance along it (0-1).
    sign_from_gravity : bool
        True when the sign was set by the gravity projection (>= 0.1 g); False: arbitrary
        (the largest component made positive).
    gravity : float
        The raw mean acceleration projected on the axis, m/s^2.
    """

    axis: np.ndarray
    explained: float
    sign_from_gravity: bool
    gravity: float


def _band_sos(fs: float) -> np.ndarray:
    lo, hi = _AXIS_BAND_HZ
    return sps.butter(2, [lo, min(hi, 0.45 * fs)], 'bandpass', fs=fs, output='sos')


def estimate_axis(acc: np.ndarray, fs: float, usable: np.ndarray | None = None) -> AxisEstimate:
    """The first principal axis of a three-axis acceleration band-passed to 0.7-20 Hz.

    Parameters
    ----------
    acc : ndarray, shape (n, 3)
        Acceleration, m/s^2, finite.
    fs : float
        Sample rate, Hz.
    usable : ndarray of bool, shape (n,), optional
        The samples the covariance is taken over (default: all).

    Returns
    -------
    AxisEstimate
        See the module docstring for the sign convention.
    """
    acc = np.asarray(acc, dtype=float)
    if acc.ndim != 2 or acc.shape[1] != 3:
        raise ParameterError(f'an axis is estimated from three axes (n, 3), got {acc.shape}')
    band = sps.sosfiltfilt(_band_sos(fs), acc - acc.mean(axis=0), axis=0)
    keep = np.ones(acc.shape[0], bool) if usable is None else np.asarray(usable, bool)
    pad = int(round(2.0 * fs))  # the filter's edge transients
    keep = keep.copy()
    keep[:pad] = keep[-pad:] = False
    if keep.sum() < 10:
        keep[:] = True
    values, vectors = np.linalg.eigh(np.cov(band[keep].T))
    axis = vectors[:, -1]
    gravity = float(acc[keep].mean(axis=0) @ axis)
    from_gravity = abs(gravity) >= _SIGN_MIN_G * STANDARD_GRAVITY
    flip = gravity < 0 if from_gravity else axis[np.argmax(np.abs(axis))] < 0
    if flip:
        axis, gravity = -axis, -gravity
    total = float(values.sum())
    return AxisEstimate(
        axis, float(values[-1] / total) if total > 0 else 0.0, from_gravity, gravity
    )


def _unit_axis(axis: Sequence[float]) -> np.ndarray:
    a = np.asarray(axis, dtype=float).ravel()
    if a.size != 3 or not np.all(np.isfinite(a)) or not np.linalg.norm(a) > 0:
        raise ParameterError(f'--axis takes three numbers x,y,z not all zero, got {list(axis)}')
    return a / np.linalg.norm(a)


# --- the common pipeline --------------------------------------------------------------------


@dataclass(frozen=True)
class Channels:
    """Samples of one role (the BCG, the ECG, the BP) as read from a source.

    Attributes
    ----------
    values : ndarray, shape (n,) or (n, k)
        As written in the source, in `unit`; NaN = missing.
    names : tuple of str
        The columns / channels they come from.
    unit : str
        Their unit, canonical (a measured or pressure unit).
    declared_by : str
        Where the unit was said: ``'--unit'``, ``'its header'``, ...
    flag : str
        The option that sets the unit (``'--unit'``, ``'--ecg-unit'``, ``'--bp-unit'``).
    source : str
        The file or record.
    """

    values: np.ndarray
    names: tuple[str, ...]
    unit: str
    declared_by: str = '--unit'
    flag: str = '--unit'
    source: str = ''


@dataclass(frozen=True, eq=False)
class MeasuredImport:
    """A measured recording on one sample grid, SI.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    start_time : float
        Time of sample 0, s (the first file's clock).
    signals : dict of str to ndarray, shape (n,)
        By signal (the BCG's, and ``'ecg'`` if given), in `SI_UNITS`, finite.
    info : dict of str to dict
        By signal: ``signal, unit, source, channels, source_unit, gain, axis,
        axis_estimated`` (the bag metadata's form, `bcg_msgs_py.measured`).
    flags : tuple of FlaggedSpan
        The measured channels' (channel = signal) and the BP import's, sorted by start.
    bp : BPRecord or None
        The BP channel through the BP import, on the same grid.
    axis : AxisEstimate or None
        The estimated axis (None when given, or one axis).
    """

    fs: float
    start_time: float
    signals: dict[str, np.ndarray]
    info: dict[str, dict[str, Any]]
    flags: tuple[FlaggedSpan, ...]
    bp: bp_import.BPRecord | None = None
    axis: AxisEstimate | None = None
    sources: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_samples(self) -> int:
        return next(iter(self.signals.values())).size

    @property
    def signal(self) -> str:
        """The BCG signal."""
        return next(s for s in self.signals if s != ECG)

    def flagged_intervals(self) -> list[tuple[float, float]]:
        """The union of all flags as merged (start, end) intervals in s."""
        return bp_import._intervals(self.flags, self.fs, self.start_time)


def _filled(x: np.ndarray, fs: float, channel: str, rules: bp_import.ArtefactRules):
    return bp_import.fill_missing(x, fs, max_fill=rules.max_fill, channel=channel)


def from_arrays(
    signal: str,
    bcg: Channels,
    fs: float,
    *,
    gain: float | None = None,
    axis: Sequence[float] | str | None = None,
    ecg: Channels | None = None,
    ecg_gain: float | None = None,
    bp: Channels | None = None,
    start_time: float = 0.0,
    site: str = 'aortic_root',
    arteries: ArterialParams = bp_import.DEFAULT_ARTERIES,
    unit_check: bool = True,
    rules: bp_import.ArtefactRules = _RULES,
    where: str = 'column',
) -> MeasuredImport:
    """The pipeline every measured import shares: units and gain to SI, unit check, missing
    samples filled and flagged, three axes projected, BP through the BP import.

    Parameters
    ----------
    signal : str
        One of `BCG_SIGNALS`.
    bcg : Channels
        One column, or three (wrist acceleration only: x, y, z of the sensor).
    fs : float
        Sample rate of every channel (they share the grid), Hz (>= ``bp_import.MIN_FS``).
    gain : float, optional
        SI per count of the BCG, when its unit is counts.
    axis : sequence of 3 float or ``'estimate'``, optional
        The head-to-foot axis (headward) for three axes; default ``'estimate'``.
    ecg, ecg_gain : Channels, float, optional
        The ECG (one channel) and its gain for counts.
    bp : Channels, optional
        One pressure channel (mmHg, kPa, Pa), measured at `site`.
    start_time : float
        Time of sample 0, s.
    site, arteries
        The BP's measurement site and tree (`bcg_nodes.core.bp_import.from_arrays`).
    unit_check : bool
        Refuse values implausible in their unit (`likely_unit`; default True).
    rules : ArtefactRules
        The missing-sample rule (``max_fill``) and the BP's artefact thresholds.
    where : str
        What the channels are called in messages (``'column'``, ``'channel'``).
    """
    if signal not in BCG_SIGNALS:
        raise ParameterError(f'unknown signal {signal!r}; signals: {", ".join(BCG_SIGNALS)}')
    if not (math.isfinite(fs) and fs >= bp_import.MIN_FS):
        raise InputError(
            f'sample rate {fs:g} Hz is too low: the minimum is {bp_import.MIN_FS:g} Hz'
        )
    values = np.asarray(bcg.values, dtype=float)
    values = values.reshape(values.shape[0], -1)
    n, k = values.shape
    bp_import._check_duration(n, fs, bcg.source or 'record')
    if k not in (1, 3) or (k == 3 and signal != 'wrist_acceleration'):
        raise ParameterError(
            f'{signal}: give one {where} (or three x, y, z for wrist_acceleration), got '
            f'{k}: {", ".join(bcg.names)}'
        )
    if k == 1 and axis is not None:
        raise ParameterError('--axis applies to three axes (x, y, z columns), not one')
    factor = si_factor(signal, bcg.unit, gain)
    if unit_check:
        _check_unit(
            signal, Channels(values, bcg.names, bcg.unit, bcg.declared_by, bcg.flag), factor, where
        )
    flags: list[FlaggedSpan] = []
    cols = []
    for j in range(k):
        filled, found = _filled(values[:, j] * factor, fs, signal, rules)
        cols.append(filled)
        flags += [f for f in found if f not in flags]
    estimate, axis_vec = None, None
    if k == 3:
        usable = np.ones(n, bool)
        for f in flags:
            usable[f.start : f.stop] = False
        acc = np.column_stack(cols)
        if axis is None or axis == 'estimate':
            estimate = estimate_axis(acc, fs, usable)
            axis_vec = estimate.axis
        else:
            axis_vec = _unit_axis(axis)  # type: ignore[arg-type]
        x = acc @ axis_vec
    else:
        x = cols[0]
    info = {
        signal: {
            'signal': signal,
            'unit': SI_UNITS[signal],
            'source': bcg.source,
            'channels': list(bcg.names),
            'source_unit': bcg.unit,
            'gain': factor if bcg.unit == COUNTS else None,
            'axis': None if axis_vec is None else [float(a) for a in axis_vec],
            'axis_estimated': estimate is not None,
        }
    }
    signals = {signal: x}
    sources = [bcg.source]
    if ecg is not None:
        e = np.asarray(ecg.values, dtype=float).reshape(n, -1)
        if e.shape[1] != 1:
            raise ParameterError(f'ECG: give one {where}, got {", ".join(ecg.names)}')
        efactor = si_factor(ECG, ecg.unit, ecg_gain, '--ecg-gain')
        if unit_check:
            _check_unit(ECG, ecg, efactor, where)
        signals[ECG], found = _filled(e[:, 0] * efactor, fs, ECG, rules)
        flags += found
        info[ECG] = {
            'signal': ECG,
            'unit': SI_UNITS[ECG],
            'source': ecg.source,
            'channels': list(ecg.names),
            'source_unit': ecg.unit,
            'gain': efactor if ecg.unit == COUNTS else None,
            'axis': None,
            'axis_estimated': False,
        }
        sources.append(ecg.source)
    record = None
    if bp is not None:
        p = np.asarray(bp.values, dtype=float).reshape(n, -1)
        if p.shape[1] != 1:
            raise ParameterError(f'BP: give one {where}, got {", ".join(bp.names)}')
        if unit_check:
            _check_pressure_unit(p[:_LEVEL_ROWS, 0], bp, where)
        record = bp_import.from_arrays(
            [p[:, 0]],
            fs,
            bp.unit,
            start_time=start_time,
            source=f'{bp.source}: {bp.names[0]!r} ({bp.unit})',
            site=site,
            arteries=arteries,
            rules=rules,
        )
        flags += record.flags
        sources.append(bp.source)
    return MeasuredImport(
        fs=float(fs),
        start_time=float(start_time),
        signals=signals,
        info=info,
        flags=tuple(sorted(flags, key=lambda f: (f.start, f.stop, f.reason, f.channel))),
        bp=record,
        axis=estimate,
        sources=tuple(dict.fromkeys(sources)),
    )


def _check_pressure_unit(values: np.ndarray, bp: Channels, where: str) -> None:
    """The BP import's unit check (`bcg_nodes.core.plausibility.likely_unit`) on one channel."""
    other = likely_pressure_unit(values, bp.unit)
    if other is None:
        return
    finite = values[np.isfinite(values)]
    med = float(np.median(finite))
    raise ParameterError(
        f'{where} {bp.names[0]!r} in {bp.unit} by {bp.declared_by}: its median {med:.4g} would '
        f'be {pa_to_mmhg(to_pa(med, bp.unit)):.3g} mmHg: it looks like {other} '
        f'({pa_to_mmhg(to_pa(med, other)):.0f} mmHg); pass {bp.flag} {other}, or '
        f'--no-unit-check to import it as {bp.unit}'
    )


# --- CSV --------------------------------------------------------------------------------------


def _prefixed(e: InputError, where: Path) -> InputError:
    """`e` (of its own type) with its message starting with the file or record `where`."""
    return e if str(e).startswith(str(where)) else type(e)(f'{where}: {e}')


class _CsvFile:
    """One CSV file's layout (`bcg_nodes.core.csv_layout`) and its rows, read once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = regular_file(self.path, 'CSV file').open(newline='', encoding='utf-8-sig')
        try:
            self.text = csv_layout.CsvText(self._fh, str(self.path))
            self.layout, self._rows = csv_layout.read_layout(self.text)
        except BaseException:
            self._fh.close()
            raise

    def has(self, name: str) -> bool:
        key = name.strip().strip('\'"').lower()
        return any(key in (c.name, c.label.lower()) for c in self.layout.columns)

    def index(self, name: str, role: str, flag: str) -> int:
        try:
            return self.layout.index(name, role, flag)
        except InputError as e:
            raise InputError(f'{self.path}: {e}') from None

    def time_index(self, time_column: str | None, fs: float | None) -> int | None:
        """The time column, by `csv_layout.choose_columns`' rule (its first column is
        named only to ask for the time)."""
        first = [self.layout.names[0]]
        try:
            return csv_layout.choose_columns(self.layout, first, time_column, fs, str(self.path))[1]
        except InputError as e:
            raise _prefixed(e, self.path) from None

    def unit(self, i: int, given: str | None, flag: str, canon: Any) -> tuple[str, str]:
        """(unit of column `i` by `canon`, where it was said): the header's or `given`;
        both must agree."""
        col, line = self.layout.columns[i], self.layout.header_line
        if col.unit is None and given is None:
            raise ParameterError(
                f'{self.path}: line {line}: column {col.name!r} has no unit: pass {flag} or '
                f'write it in the header, e.g. "{col.name} [unit]"'
            )
        try:
            header = canon(col.unit) if col.unit is not None else None
            flagged = canon(given) if given is not None else None
        except (ParameterError, UnknownUnitError) as e:
            raise ParameterError(f'{self.path}: line {line}: column {col.name!r}: {e}') from None
        if header is not None and flagged is not None and header != flagged:
            raise ParameterError(
                f'{self.path}: line {line}: column {col.name!r} is in {col.unit} by its header '
                f'but {flag} {given} was passed: drop {flag} or correct the header'
            )
        return (header, 'its header') if header is not None else (flagged, flag)  # type: ignore[return-value]

    def read(
        self, idx: list[int], t_idx: int | None, fs: float | None, resample: bool
    ) -> tuple[float, float, np.ndarray]:
        """(fs, start time s, values (n, len(idx))) of the columns `idx`, by the BP import's
        row parser and timing (`bcg_nodes.core.bp_import`: lines, times, resampling)."""
        with self._fh:
            try:
                names, layout = self.layout.names, self.layout
                t_scale = 1.0
                if t_idx is not None:
                    t_scale = csv_layout.time_scale(layout.columns[t_idx], layout.header_line)
                parse = bp_import._RowParser(
                    len(names), idx, t_idx, names, t_scale, 1 << 16, self.text.decimal
                )
                blocks = parse.blocks(self._rows)
                start = 0.0
                if t_idx is not None:
                    timing = bp_import._Timing(self.path, fs, resample, blocks)
                    fs, start, blocks = timing.fs, timing.start_time, timing.blocks()
                parts = list(blocks)
            except InputError as e:
                raise bp_import._in_file(bp_import.BPImportError(str(e)), self.path) from None
        if fs is None:
            raise InputError(f'{self.path}: too few rows (0) to read a sample rate')
        data = np.concatenate(parts) if parts else np.empty((0, 2 + len(idx)))
        return float(fs), float(start), data[:, 2:]

    @property
    def described(self) -> str:
        header = 'no header, ' if self.layout.headerless else ''
        return f'CSV {self.path} ({header}{self.text.described})'


def _onto_grid(
    values: np.ndarray, fs2: float, start2: float, fs: float, start: float, n: int
) -> np.ndarray:
    """A second file's columns (shape (m, k), at ``start2 + j / fs2``) linearly interpolated
    at ``start + i / fs``, i < n (low-passed at 0.45 fs first when fs2 > fs); NaN outside
    the second file's times, and where a neighbour is missing."""
    values = np.asarray(values, dtype=float).reshape(values.shape[0], -1)
    m = values.shape[0]
    if fs2 > fs and m > 30:
        bad = ~np.isfinite(values)
        filled = values.copy()
        j = np.arange(m)
        for c in range(values.shape[1]):
            ok = ~bad[:, c]
            if ok.any():
                filled[bad[:, c], c] = np.interp(j[bad[:, c]], j[ok], values[ok, c])
        sos = sps.butter(4, 0.45 * fs, fs=fs2, output='sos')
        values = np.where(bad, np.nan, sps.sosfiltfilt(sos, filled, axis=0))
    t2 = start2 + np.arange(m) / fs2
    grid = start + np.arange(n) / fs
    out = bp_import._interpolate(t2, list(values.T), grid, 1.0 / fs2)
    outside = (grid < t2[0] - 1e-9 / fs2) | (grid > t2[-1] + 1e-9 / fs2)
    return np.column_stack([np.where(outside, np.nan, o) for o in out])


def read_csv(
    path: str | Path,
    signal: str,
    *,
    columns: Sequence[str] | None = None,
    unit: str | None = None,
    gain: float | None = None,
    axis: Sequence[float] | str | None = None,
    ecg_column: str | None = None,
    ecg_unit: str | None = None,
    ecg_gain: float | None = None,
    bp_column: str | None = None,
    bp_unit: str | None = None,
    second: str | Path | None = None,
    fs: float | None = None,
    time_column: str | None = None,
    resample: bool = False,
    unit_check: bool = True,
    site: str = 'aortic_root',
    arteries: ArterialParams = bp_import.DEFAULT_ARTERIES,
    rules: bp_import.ArtefactRules = _RULES,
) -> MeasuredImport:
    """Import a measured BCG (and ECG, BP) from a CSV file, and a second one on its clock.

    Parameters
    ----------
    path : str or Path
        The CSV file (its layout read as the BP import reads one: delimiter, decimal comma,
        header, units in it).
    signal : str
        One of `BCG_SIGNALS`.
    columns : sequence of str, optional
        The BCG column, or three (x, y, z) of a wrist accelerometer. Default: the one column
        that is neither time nor named for ECG / BP, or the three if there are three.
    unit, gain
        The BCG's unit (`UNITS`, or counts with `gain` SI per count), unless its header has it.
    axis : sequence of 3 float or ``'estimate'``, optional
        Three axes: the head-to-foot axis (headward), or estimated (the default).
    ecg_column, ecg_unit, ecg_gain
        An ECG column (in `path`, else in `second`), its unit and gain.
    bp_column, bp_unit
        A BP column (in `path`, else in `second`), mmHg / kPa / Pa.
    second : str or Path, optional
        A second CSV file on the first's clock: its time column (required) is read on the
        first file's time axis; its columns are interpolated onto the first file's grid.
    fs, time_column, resample
        As in `bcg_nodes.core.bp_import.stream_csv` (`time_column` names the time column
        in both files; `resample` applies to both).
    unit_check : bool
        Refuse implausible values for their unit (`likely_unit`).
    site, arteries, rules
        As in `bcg_nodes.core.bp_import.from_arrays`.
    """
    first = _CsvFile(path)
    other = None
    try:
        other = _CsvFile(second) if second is not None else None
        t_idx = first.time_index(time_column, fs)
        roles: dict[str, tuple[_CsvFile, int]] = {}
        for role, name, flag in (
            ('ecg', ecg_column, '--ecg-column'),
            ('bp', bp_column, '--bp-column'),
        ):
            if name is None:
                continue
            if first.has(name) or other is None:
                roles[role] = (first, first.index(name, role.upper(), flag))
            elif other.has(name):
                roles[role] = (other, other.index(name, role.upper(), flag))
            else:
                raise InputError(
                    f'no column {name!r} for the {role.upper()} ({flag}) in {first.path} '
                    f'(columns {first.layout.names}) or {other.path} '
                    f'(columns {other.layout.names})'
                )
        if other is not None and not any(f is other for f, _ in roles.values()):
            raise ParameterError(
                f'--second {other.path}: no --ecg-column or --bp-column is read from it '
                f'(its columns: {other.layout.names})'
            )
        taken = {i for f, i in roles.values() if f is first} | {t_idx}
        if columns is not None:
            idx = [first.index(c, signal, '--columns') for c in columns]
        else:
            idx = [
                i
                for i, c in enumerate(first.layout.columns)
                if i not in taken and c.label and not c.is_time
            ]
            if len(idx) not in (1, 3):
                labels = ', '.join(repr(first.layout.columns[i].label) for i in idx) or 'none'
                raise InputError(
                    f'{first.path}: {len(idx)} columns may be the {signal}: {labels}; pass '
                    '--columns with one of them (or three x,y,z for wrist_acceleration)'
                )
        bcg_unit, bcg_by = _unit_of(first, idx, unit, '--unit', signal)
        ecg_unit_, ecg_by = (None, '')
        if 'ecg' in roles:
            f, i = roles['ecg']
            ecg_unit_, ecg_by = f.unit(i, ecg_unit, '--ecg-unit', lambda u: measured_unit(ECG, u))
        bp_unit_, bp_by = (None, '')
        if 'bp' in roles:
            f, i = roles['bp']
            bp_unit_, bp_by = f.unit(i, bp_unit, '--bp-unit', _pressure_unit)
        mine = [i for f, i in roles.values() if f is first]
        fs1, start, data = first.read(idx + mine, t_idx, fs, resample)
        n = data.shape[0]
        cols = {i: data[:, k] for k, i in enumerate(idx + mine)}
        if other is not None:
            t2 = other.time_index(time_column, None)
            theirs = [i for f, i in roles.values() if f is other]
            fs2, start2, data2 = other.read(theirs, t2, None, resample)
            if data2.shape[0] < 2:
                raise InputError(f'{other.path}: too few rows ({data2.shape[0]})')
            grid = _onto_grid(data2, fs2, start2, fs1, start, n)
            second_cols = {i: grid[:, k] for k, i in enumerate(theirs)}
    finally:
        for f in (first, other):
            if f is not None:
                f._fh.close()

    def column(role: str) -> np.ndarray:
        f, i = roles[role]
        return cols[i] if f is first else second_cols[i]

    def named(role: str) -> tuple[str, ...]:
        f, i = roles[role]
        return (f.layout.columns[i].label or f.layout.columns[i].name,)

    def described(f: _CsvFile) -> str:
        return f.described

    names = tuple(first.layout.columns[i].label or first.layout.columns[i].name for i in idx)
    bcg = Channels(
        np.column_stack([cols[i] for i in idx]), names, bcg_unit, bcg_by, '--unit', described(first)
    )
    ecg = bp = None
    if 'ecg' in roles:
        ecg = Channels(
            column('ecg'), named('ecg'), ecg_unit_, ecg_by, '--ecg-unit', roles['ecg'][0].described
        )
    if 'bp' in roles:
        bp = Channels(
            column('bp'), named('bp'), bp_unit_, bp_by, '--bp-unit', roles['bp'][0].described
        )
    try:
        return from_arrays(
            signal,
            bcg,
            fs1,
            gain=gain,
            axis=axis,
            ecg=ecg,
            ecg_gain=ecg_gain,
            bp=bp,
            start_time=start,
            site=site,
            arteries=arteries,
            unit_check=unit_check,
            rules=rules,
            where='column',
        )
    except InputError as e:
        raise _prefixed(e, first.path) from None


def _pressure_unit(text: str) -> str:
    return pressure_unit(text)


def _unit_of(
    f: _CsvFile, idx: list[int], given: str | None, flag: str, signal: str
) -> tuple[str, str]:
    """The one unit of the BCG columns `idx` (header or `given`; all alike)."""
    found = {f.unit(i, given, flag, lambda u: measured_unit(signal, u)) for i in idx}
    units = {u for u, _ in found}
    if len(units) > 1:
        listing = ', '.join(f'{f.layout.columns[i].name!r}' for i in idx)
        raise ParameterError(
            f'{f.path}: columns {listing} are in different units ({", ".join(sorted(units))}); '
            'give them one unit'
        )
    return sorted(found)[0]


# --- WFDB -------------------------------------------------------------------------------------


def _wfdb_channel(names: list[str], wanted: str, listing: str, record: Path, flag: str) -> int:
    """The index of channel `wanted` (an index, or a name: exact, then case-insensitive)."""
    if wanted.isdigit():
        i = int(wanted)
        if not 0 <= i < len(names):
            raise InputError(
                f'{record}: {flag} {wanted}: index out of range; the record has {len(names)} '
                f'channels: {listing}'
            )
        return i
    exact = [i for i, n in enumerate(names) if n == wanted]
    loose = [i for i, n in enumerate(names) if n.lower() == wanted.lower()]
    if not (exact or loose):
        raise InputError(f'{record}: {flag}: no channel named {wanted!r}; channels: {listing}')
    return (exact or loose)[0]


def read_wfdb(
    record: str | Path,
    signal: str,
    *,
    channels: Sequence[str],
    unit: str | None = None,
    gain: float | None = None,
    axis: Sequence[float] | str | None = None,
    ecg_channel: str | None = None,
    ecg_unit: str | None = None,
    ecg_gain: float | None = None,
    bp_channel: str | None = None,
    unit_check: bool = True,
    site: str = 'aortic_root',
    arteries: ArterialParams = bp_import.DEFAULT_ARTERIES,
    rules: bp_import.ArtefactRules = _RULES,
) -> MeasuredImport:
    """Import a measured BCG (and ECG, BP) from a PhysioNet WFDB record (``rdrecord``'s
    physical signals: the ADC gain applied; a channel's unit from the header unless `unit` /
    `ecg_unit` is given, and they must agree).

    Parameters are those of `read_csv`, with channels by name or index (`channels`: one, or
    three x, y, z; `ecg_channel`, `bp_channel`; the BP's unit is the header's).
    """
    import wfdb

    record = Path(record)
    if record.suffix in ('.hea', '.dat'):
        record = record.with_suffix('')
    try:
        header = wfdb.rdheader(str(record))
    except FileNotFoundError as e:
        raise FileNotFoundError(f'WFDB record {record}: {e}') from None
    except OSError:
        raise
    except Exception as e:  # wfdb raises many types for a header it cannot parse
        raise InputError(f'WFDB record {record}: unreadable header: {bp_import._said(e)}') from None
    names, units = list(header.sig_name), list(header.units)
    listing = ', '.join(f'{i} {n!r} ({u})' for i, (n, u) in enumerate(zip(names, units)))
    idx = [_wfdb_channel(names, c, listing, record, '--channel') for c in channels]
    extra = {}
    if ecg_channel is not None:
        extra['ecg'] = _wfdb_channel(names, ecg_channel, listing, record, '--ecg-channel')
    if bp_channel is not None:
        extra['bp'] = _wfdb_channel(names, bp_channel, listing, record, '--bp-channel')

    def unit_of(i: int, given: str | None, flag: str, canon: Any) -> tuple[str, str]:
        header_unit = None
        try:
            header_unit = canon(units[i]) if units[i] else None
        except (ParameterError, UnknownUnitError):
            if given is None:
                raise ParameterError(
                    f'{record}: channel {names[i]!r} (index {i}) is in {units[i]!r}: not a unit '
                    f'of it; pass {flag} or choose another channel: {listing}'
                ) from None
        if given is None:
            if header_unit is None:
                raise ParameterError(f'{record}: channel {names[i]!r} has no unit: pass {flag}')
            return header_unit, 'its header'
        try:
            flagged = canon(given)
        except (ParameterError, UnknownUnitError) as e:
            raise ParameterError(f'{flag}: {e}') from None
        if header_unit is not None and header_unit != flagged:
            raise ParameterError(
                f'{record}: channel {names[i]!r} is in {units[i]} by its header but {flag} '
                f'{given} was passed: drop {flag}'
            )
        return flagged, flag

    found = {unit_of(i, unit, '--unit', lambda u: measured_unit(signal, u)) for i in idx}
    if len({u for u, _ in found}) > 1:
        raise ParameterError(f'{record}: channels {channels} are in different units')
    bcg_unit, bcg_by = sorted(found)[0]
    wanted = sorted(set(idx) | set(extra.values()))
    try:
        rec = wfdb.rdrecord(str(record), channels=wanted)
    except OSError:
        raise
    except Exception as e:  # a truncated or malformed signal file
        raise InputError(
            f'WFDB record {record}: unreadable signals: {bp_import._said(e)}'
        ) from None
    data = np.asarray(rec.p_signal, dtype=float)

    def col(i: int) -> np.ndarray:
        return data[:, wanted.index(i)]

    fs = float(header.fs or 0.0)
    src = f'WFDB record {record} at {fs:g} Hz'
    bcg = Channels(
        np.column_stack([col(i) for i in idx]),
        tuple(names[i] for i in idx),
        bcg_unit,
        bcg_by,
        '--unit',
        src,
    )
    ecg = bp = None
    if 'ecg' in extra:
        i = extra['ecg']
        u, by = unit_of(i, ecg_unit, '--ecg-unit', lambda v: measured_unit(ECG, v))
        ecg = Channels(col(i), (names[i],), u, by, '--ecg-unit', src)
    if 'bp' in extra:
        i = extra['bp']
        u, by = unit_of(i, None, '--bp-channel', _pressure_unit)
        bp = Channels(col(i), (names[i],), u, by, '--bp-channel', src)
    try:
        return from_arrays(
            signal,
            bcg,
            fs,
            gain=gain,
            axis=axis,
            ecg=ecg,
            ecg_gain=ecg_gain,
            bp=bp,
            site=site,
            arteries=arteries,
            unit_check=unit_check,
            rules=rules,
            where='channel',
        )
    except InputError as e:
        raise _prefixed(e, record) from None
