"""Aortic blood-pressure waves: generation, travel down the aorta, cohorts, averaging.

The force BCG (paper eq. 1) needs three aortic pressures: P0 at the aortic root (inlet), P1
at the arch and P2 at the iliac bifurcation (outlet). The paper's measured waves are not
public, so this module makes them (DESIGN.md, "Blood-pressure input"):

* **P0 generator** -- `BeatShape`, `beat_schedule`, `evaluate_p0`, `generate_p0`: a
  continuous multi-beat aortic-root wave with given heart rate, systolic and diastolic
  pressure, upstroke, ejection duration, dicrotic notch and diastolic decay, and the exact
  beat onsets (feet) as the reference for onset detection.
* **Travel model** -- `TravelModel`, `fractional_delay`, `diastolic_baseline`, `propagate`:
  P1 and P2 are the same pulse delayed by path length / PWV, P2's pulse amplified (PPA)
  about its diastolic level; works from any P0, generated or imported.
* **Perturbations** -- `TravelModel.perturbed`, `perturb`, `estimate_delay`: the paper's
  PWV +x % (both delays shortened by the factor 1/(1+x)) and PPA +x % (P2's pulse x1+x).
* **Variability and cohorts** -- `Variability`, `Subject`, `simulate`, `Spread`,
  `CohortSpec`, `OLDER_CARDIAC_SURGERY`, `YOUNG_HEALTHY`, `generate_cohort`.
* **Averaging and standardisation** -- `representative_waves`, `Standardisation`,
  `fit_standardisation`: onset-aligned ensemble averages (one beat, periodic), and the
  paper's affine scaling of BP so that the group mean and diastolic levels hit targets.

Conventions: pressures in Pa, times in s, heart rates in beats per minute (named
``..._bpm``), PWV in m/s, PPA and fractions dimensionless. Convert mmHg with
`bcg_nodes.core.units`. Sample ``n`` of a signal is at time ``start_time + n / fs``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate, ndimage, optimize, stats

from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

__all__ = [
    'FS_RANGE',
    'OLDER_CARDIAC_SURGERY',
    'YOUNG_HEALTHY',
    'AorticWaves',
    'BeatSchedule',
    'BeatShape',
    'CohortSpec',
    'GeneratedP0',
    'Spread',
    'Standardisation',
    'Subject',
    'TravelModel',
    'Variability',
    'beat_schedule',
    'diastolic_baseline',
    'ejection_duration_weissler',
    'estimate_delay',
    'evaluate_p0',
    'fit_standardisation',
    'fractional_delay',
    'generate_cohort',
    'generate_p0',
    'perturb',
    'propagate',
    'representative_waves',
    'simulate',
]

FS_RANGE: tuple[float, float] = (100.0, 10_000.0)
"""Sample rates (Hz) the generator accepts."""

_MIN_DIASTOLE = 0.05       # s: shortest diastolic decay a beat may keep
_MIN_PULSE = mmhg_to_pa(10.0)  # Pa: smallest pulse pressure of a generated beat

RngLike = np.random.Generator | int | None


def _rng(rng: RngLike) -> np.random.Generator:
    """A Generator from a Generator, a seed, or None (fresh, not reproducible)."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _frozen_array(x: object, name: str, ndim: int = 1) -> np.ndarray:
    a = np.array(x, dtype=float)
    if a.ndim != ndim:
        raise ValueError(f'{name} must be a {ndim}-D array, got shape {a.shape}')
    a.setflags(write=False)
    return a


def _check_range(name: str, value: float, low: float, high: float, unit: str = '') -> None:
    if not (low <= value <= high):
        raise ValueError(f'{name} = {value:g}{unit} is outside the allowed range '
                         f'[{low:g}, {high:g}]{unit}')


# ============================================================================================
# P0: beat shape, schedule, generator
# ============================================================================================

def ejection_duration_weissler(heart_rate_bpm: float | np.ndarray) -> float | np.ndarray:
    """Left-ventricular ejection time from heart rate (Weissler et al., Circulation 1968).

    ``LVET = 0.413 - 0.0017 * HR`` s (men; women: 0.418 - 0.0016 HR). It is used as the
    time from the foot of the aortic-root wave to the dicrotic-notch minimum.

    Parameters
    ----------
    heart_rate_bpm : float or ndarray
        Heart rate in beats per minute.

    Returns
    -------
    float or ndarray
        Ejection duration in s, same shape as the input.
    """
    if isinstance(heart_rate_bpm, np.ndarray):
        return 0.413 - 0.0017 * heart_rate_bpm.astype(float)
    return 0.413 - 0.0017 * float(heart_rate_bpm)


@dataclass(frozen=True)
class BeatShape:
    """Shape of one aortic-root beat, in time from its foot (all times in s).

    A beat of period ``T`` with foot pressure ``D``, systolic pressure ``S`` (pulse
    ``PP = S - D``) and next foot pressure ``D'`` is built from four smooth pieces:

    1. upstroke, ``0 <= t < foot_to_peak``: ``D + PP sin(pi t / (2 foot_to_peak))**p``
       with ``p = upstroke_exponent``; rises from the foot with zero slope and reaches the
       systolic peak ``S`` with zero slope;
    2. late systole, up to ``ejection_duration``: falls from ``S`` to the notch minimum
       ``Pn = D + notch_level PP`` as ``cos(pi/2 s**m)**2`` (``s`` the fraction of the
       phase, ``m = decline_exponent``): slow at first, steepest just before valve
       closure, zero slope at the notch minimum;
    3. dicrotic rebound, ``rebound_duration`` long: a cubic Hermite from the notch minimum
       (slope 0) up to ``Pn + notch_depth PP``, joining the diastolic decay with its slope;
    4. diastole, to ``T``: exponential decay with time constant ``diastolic_tau`` that
       reaches the next foot pressure ``D'`` exactly at ``T`` (a Windkessel decay toward an
       asymptote below ``D'``).

    The wave is continuous everywhere and smooth except at the foot (the corner where the
    diastolic decay meets the upstroke). Its maximum is ``S`` at ``foot_to_peak``; the beat
    is lowest at its feet; the notch is a true local minimum ``notch_depth PP`` deep.

    Parameters
    ----------
    foot_to_peak : float
        Foot-to-peak (upstroke) time, s, 0.06-0.15. Default 0.09.
    ejection_duration : float or None
        Foot to notch minimum, s. None (default): `ejection_duration_weissler` of each
        beat's heart rate.
    notch_level : float
        Notch minimum above the foot, fraction of the pulse pressure, 0.2-0.8. Default 0.5.
    notch_depth : float
        Dicrotic rebound above the notch minimum, fraction of the pulse pressure, 0.02-0.25.
        Default 0.08.
    rebound_duration : float
        Notch minimum to the start of the diastolic decay, s, 0.01-0.1. Default 0.04.
    decline_exponent : float
        Time warp of the late-systolic fall, 1-4. Default 1.3.
    upstroke_exponent : float
        Exponent ``p`` of the upstroke, 1-2. Default 1.5: the steepest rise is at 0.39 of
        the upstroke and the intersecting-tangent foot lies ``0.09 foot_to_peak`` after the
        true foot (``p = 2``: 0.5 and 0.18).
    diastolic_tau : float
        Diastolic decay time constant, s, 0.3-5. Default 1.5.
    """

    foot_to_peak: float = 0.09
    ejection_duration: float | None = None
    notch_level: float = 0.5
    notch_depth: float = 0.08
    rebound_duration: float = 0.04
    decline_exponent: float = 1.3
    upstroke_exponent: float = 1.5
    diastolic_tau: float = 1.5

    def __post_init__(self) -> None:
        _check_range('foot_to_peak', self.foot_to_peak, 0.06, 0.15, ' s')
        if self.ejection_duration is not None:
            _check_range('ejection_duration', self.ejection_duration, 0.1, 0.5, ' s')
            if self.ejection_duration <= self.foot_to_peak + 0.02:
                raise ValueError(
                    f'ejection_duration {self.ejection_duration:g} s must exceed foot_to_peak '
                    f'{self.foot_to_peak:g} s by at least 0.02 s')
        _check_range('notch_level', self.notch_level, 0.2, 0.8)
        _check_range('notch_depth', self.notch_depth, 0.02, 0.25)
        if self.notch_level + self.notch_depth > 0.9:
            raise ValueError(f'notch_level + notch_depth = '
                             f'{self.notch_level + self.notch_depth:g} must be <= 0.9 so the '
                             'dicrotic wave stays below the systolic peak')
        _check_range('rebound_duration', self.rebound_duration, 0.01, 0.1, ' s')
        _check_range('decline_exponent', self.decline_exponent, 1.0, 4.0)
        _check_range('upstroke_exponent', self.upstroke_exponent, 1.0, 2.0)
        _check_range('diastolic_tau', self.diastolic_tau, 0.3, 5.0, ' s')


@dataclass(frozen=True)
class Variability:
    """Beat-to-beat variability of heart rate and pressures (all default to none).

    Beat ``k`` starting at ``t_k`` gets ``X_k = X + sd_X z + resp_X sin(2 pi resp_rate t_k +
    resp_phase)`` for X in heart rate, systolic and diastolic (foot) pressure, with ``z``
    independent standard normal draws from the caller's `numpy.random.Generator` (beats
    before the reference onset, only a lead-in, take the sinusoid one mean period before
    their end, an estimate of their onset).

    Parameters
    ----------
    hr_sd_bpm : float
        Standard deviation of the beat heart rate, bpm.
    sbp_sd, dbp_sd : float
        Standard deviation of the beat systolic / diastolic pressure, Pa.
    resp_rate : float
        Respiratory rate, Hz (default 0.25 Hz = 15 breaths/min).
    resp_hr_bpm : float
        Respiratory sinus arrhythmia amplitude, bpm.
    resp_sbp, resp_dbp : float
        Respiratory modulation amplitudes of systolic / diastolic pressure, Pa.
    resp_phase : float
        Phase of the respiratory sinusoid at t = 0, rad.
    """

    hr_sd_bpm: float = 0.0
    sbp_sd: float = 0.0
    dbp_sd: float = 0.0
    resp_rate: float = 0.25
    resp_hr_bpm: float = 0.0
    resp_sbp: float = 0.0
    resp_dbp: float = 0.0
    resp_phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ('hr_sd_bpm', 'sbp_sd', 'dbp_sd', 'resp_hr_bpm', 'resp_sbp', 'resp_dbp'):
            if getattr(self, name) < 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name):g}')
        _check_range('resp_rate', self.resp_rate, 0.05, 1.0, ' Hz')

    @classmethod
    def typical(cls) -> Variability:
        """Resting short-term variability: HR sd 2 bpm, SBP sd 3 mmHg, DBP sd 2 mmHg,
        15 breaths/min with 3 bpm sinus arrhythmia and 3 / 1.5 mmHg SBP / DBP swing
        (short-term BP variability is a few mmHg; Parati et al., Nat Rev Cardiol 2013)."""
        return cls(hr_sd_bpm=2.0, sbp_sd=mmhg_to_pa(3.0), dbp_sd=mmhg_to_pa(2.0),
                   resp_rate=0.25, resp_hr_bpm=3.0, resp_sbp=mmhg_to_pa(3.0),
                   resp_dbp=mmhg_to_pa(1.5))

    @property
    def is_random(self) -> bool:
        """True if any random (standard-deviation) term is non-zero."""
        return self.hr_sd_bpm > 0 or self.sbp_sd > 0 or self.dbp_sd > 0


@dataclass(frozen=True, eq=False)
class BeatSchedule:
    """Beat timings and pressures of a multi-beat wave.

    Beat ``k`` spans ``[onset_times[k], onset_times[k + 1])``; its foot pressure (DBP) is
    ``foot_pressure[k]``, its systolic peak ``sbp[k]``, and its diastole decays to
    ``foot_pressure[k + 1]``.

    Attributes
    ----------
    onset_times : ndarray, shape (K + 1,)
        Foot instants, s, strictly increasing (exact, not rounded to samples).
    sbp : ndarray, shape (K,)
        Systolic pressure of each beat, Pa.
    foot_pressure : ndarray, shape (K + 1,)
        Pressure at each foot, Pa.
    """

    onset_times: np.ndarray
    sbp: np.ndarray
    foot_pressure: np.ndarray

    def __post_init__(self) -> None:
        for name in ('onset_times', 'sbp', 'foot_pressure'):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), name))
        k = self.sbp.size
        if k < 1 or self.onset_times.size != k + 1 or self.foot_pressure.size != k + 1:
            raise ValueError(f'a schedule of {k} beats needs {k + 1} onset_times and '
                             f'foot_pressure values, got {self.onset_times.size} and '
                             f'{self.foot_pressure.size}')
        if np.any(np.diff(self.onset_times) <= 0):
            raise ValueError('onset_times must increase strictly')

    @property
    def periods(self) -> np.ndarray:
        """Beat periods, s, shape (K,)."""
        return np.diff(self.onset_times)

    @property
    def heart_rate_bpm(self) -> np.ndarray:
        """Beat heart rates ``60 / period``, bpm, shape (K,)."""
        return 60.0 / self.periods


def beat_schedule(t_start: float, t_stop: float, *, heart_rate_bpm: float, sbp: float,
                  dbp: float, variability: Variability | None = None, rng: RngLike = None,
                  first_onset: float = 0.0) -> BeatSchedule:
    """Beats covering ``[t_start, t_stop]``, one foot exactly at `first_onset`.

    Beats from `first_onset` onward are drawn first, in order, then the beats before it
    (from an independent child stream of `rng`), so the beats after `first_onset` do not
    depend on `t_start`: a longer lead-in (e.g. for a slower PWV) leaves them unchanged.

    Parameters
    ----------
    t_start, t_stop : float
        Time span to cover, s.
    heart_rate_bpm : float
        Mean heart rate, bpm, 30-200.
    sbp, dbp : float
        Mean systolic and diastolic (foot) pressure, Pa.
    variability : Variability, optional
        Beat-to-beat variability; None for identical beats.
    rng : numpy.random.Generator or int or None
        Random source or seed; used only if `variability` has random terms (None: a fresh,
        unseeded generator).
    first_onset : float
        Time of the reference foot, s.

    Returns
    -------
    BeatSchedule
        With ``onset_times[0] <= t_start`` and ``onset_times[-1] > t_stop``.
    """
    _check_range('heart_rate_bpm', heart_rate_bpm, 30.0, 200.0, ' bpm')
    if sbp - dbp < _MIN_PULSE:
        raise ValueError(f'sbp {pa_to_mmhg(sbp):.1f} mmHg must exceed dbp '
                         f'{pa_to_mmhg(dbp):.1f} mmHg by at least '
                         f'{pa_to_mmhg(_MIN_PULSE):.0f} mmHg')
    if t_stop < t_start:
        raise ValueError(f't_stop {t_stop:g} s is before t_start {t_start:g} s')
    var = variability if variability is not None else Variability()
    forward, backward = (_rng(rng).spawn(2) if var.is_random else (None, None))

    def draw(t: float, gen: np.random.Generator | None) -> tuple[float, float, float]:
        z = gen.standard_normal(3) if gen is not None else np.zeros(3)
        resp = math.sin(2 * math.pi * var.resp_rate * t + var.resp_phase)
        hr = heart_rate_bpm + var.hr_sd_bpm * z[0] + var.resp_hr_bpm * resp
        s = sbp + var.sbp_sd * z[1] + var.resp_sbp * resp
        d = dbp + var.dbp_sd * z[2] + var.resp_dbp * resp
        if not 30.0 <= hr <= 200.0:
            raise ValueError(f'beat at t = {t:.3f} s drew heart rate {hr:.1f} bpm, outside '
                             '30-200 bpm: reduce the heart-rate variability')
        if s - d < _MIN_PULSE:
            raise ValueError(f'beat at t = {t:.3f} s drew pulse pressure '
                             f'{pa_to_mmhg(s - d):.1f} mmHg (< {pa_to_mmhg(_MIN_PULSE):.0f}):'
                             ' reduce the pressure variability')
        return 60.0 / hr, s, d

    onsets, sbps, feet = [], [], []
    t = first_onset
    while True:                       # the reference foot and the beats after it
        period, s, d = draw(t, forward)
        onsets.append(t)
        sbps.append(s)
        feet.append(d)
        if t > t_stop:
            break
        t += period
    sbps.pop()                        # the last foot only closes the previous beat
    before_t, before_s, before_d = [], [], []
    t = first_onset
    while t > t_start:                # beats before the reference foot, backwards
        period, s, d = draw(t - 60.0 / heart_rate_bpm, backward)   # ~ at their onset
        t -= period
        before_t.append(t)
        before_s.append(s)
        before_d.append(d)
    return BeatSchedule(onset_times=before_t[::-1] + onsets, sbp=before_s[::-1] + sbps,
                        foot_pressure=before_d[::-1] + feet)


def _beat_geometry(schedule: BeatSchedule, shape: BeatShape) -> dict[str, np.ndarray]:
    """Per-beat landmark times and pressures; raises if a beat cannot hold the shape."""
    period = schedule.periods
    ejection = (np.full(period.shape, shape.ejection_duration)
                if shape.ejection_duration is not None
                else ejection_duration_weissler(schedule.heart_rate_bpm))
    d0, d1, s = schedule.foot_pressure[:-1], schedule.foot_pressure[1:], schedule.sbp
    pp = s - d0
    notch = d0 + shape.notch_level * pp
    rebound = notch + shape.notch_depth * pp
    diastole = period - ejection - shape.rebound_duration
    bad = np.flatnonzero((diastole < _MIN_DIASTOLE) | (ejection < shape.foot_to_peak + 0.02))
    if bad.size:
        k = bad[0]
        raise ValueError(
            f'beat {k} (t = {schedule.onset_times[k]:.3f} s, {schedule.heart_rate_bpm[k]:.0f} '
            f'bpm, period {period[k]:.3f} s) cannot hold the shape: foot_to_peak '
            f'{shape.foot_to_peak:g} s, ejection {ejection[k]:.3f} s, rebound '
            f'{shape.rebound_duration:g} s and >= {_MIN_DIASTOLE:g} s of diastole; lower the '
            'heart rate or shorten ejection_duration / foot_to_peak')
    bad = np.flatnonzero(rebound - d1 < 0.05 * pp)
    if bad.size:
        k = bad[0]
        raise ValueError(f'beat {k} (t = {schedule.onset_times[k]:.3f} s): the next foot '
                         f'pressure {pa_to_mmhg(d1[k]):.1f} mmHg is not below the dicrotic '
                         f'wave {pa_to_mmhg(rebound[k]):.1f} mmHg; diastole must decay -- '
                         'reduce the diastolic variability or raise notch_level')
    e1 = np.exp(-diastole / shape.diastolic_tau)
    decay_slope = -(rebound - d1) / (shape.diastolic_tau * (1.0 - e1))
    return dict(period=period, ejection=ejection, d0=d0, d1=d1, s=s, pp=pp, notch=notch,
                rebound=rebound, e1=e1, decay_slope=decay_slope)


def evaluate_p0(t: np.ndarray, schedule: BeatSchedule, shape: BeatShape = BeatShape()
                ) -> np.ndarray:
    """Aortic-root pressure of a beat schedule at arbitrary times (exact, no sampling).

    Parameters
    ----------
    t : array_like
        Times, s, any shape, within ``[schedule.onset_times[0], schedule.onset_times[-1])``.
    schedule : BeatSchedule
        Beat timings and pressures.
    shape : BeatShape
        Beat shape (see `BeatShape` for the formulas).

    Returns
    -------
    ndarray
        Pressure in Pa, same shape as `t`.
    """
    t = np.asarray(t, dtype=float)
    on = schedule.onset_times
    k = np.searchsorted(on, t, side='right') - 1
    if np.any(k < 0) or np.any(k >= on.size - 1):
        raise ValueError(f'times span [{t.min():.4f}, {t.max():.4f}] s, outside the schedule '
                         f'[{on[0]:.4f}, {on[-1]:.4f}) s')
    geo = _beat_geometry(schedule, shape)
    tau = t - on[k]
    tp, td, tau_d = shape.foot_to_peak, shape.rebound_duration, shape.diastolic_tau
    out = np.empty_like(t)

    def piece(mask: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        kk = k[mask]
        return tau[mask], {name: v[kk] for name, v in geo.items()}

    up = tau < tp
    x, g = piece(up)
    out[up] = g['d0'] + g['pp'] * np.sin(0.5 * np.pi * x / tp) ** shape.upstroke_exponent

    late = ~up & (tau < geo['ejection'][k])
    x, g = piece(late)
    w = ((x - tp) / (g['ejection'] - tp)) ** shape.decline_exponent
    out[late] = g['notch'] + (g['s'] - g['notch']) * np.cos(0.5 * np.pi * w) ** 2

    reb = ~up & ~late & (tau < geo['ejection'][k] + td)
    x, g = piece(reb)
    u = (x - g['ejection']) / td
    out[reb] = ((2 * u**3 - 3 * u**2 + 1) * g['notch'] + (3 * u**2 - 2 * u**3) * g['rebound']
                + (u**3 - u**2) * td * g['decay_slope'])

    dia = ~up & ~late & ~reb
    x, g = piece(dia)
    u = x - g['ejection'] - td
    out[dia] = g['d1'] + (g['rebound'] - g['d1']) * (np.exp(-u / tau_d) - g['e1']) / (
        1.0 - g['e1'])
    return out


def _check_fs(fs: float) -> None:
    _check_range('fs', fs, *FS_RANGE, ' Hz')


def _n_samples(fs: float, duration: float) -> int:
    n = int(round(duration * fs))
    if n < 2:
        raise ValueError(f'duration {duration:g} s at {fs:g} Hz gives {n} samples; need >= 2')
    return n


@dataclass(frozen=True, eq=False)
class GeneratedP0:
    """A generated aortic-root wave and its exact beat reference.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    start_time : float
        Time of sample 0, s.
    p0 : ndarray, shape (n,)
        Aortic-root pressure, Pa.
    schedule : BeatSchedule
        All beats used, including those that start before sample 0.
    shape : BeatShape
        The beat shape.

    Notes
    -----
    **Foot (onset) definition.** The foot of a beat is the instant its systolic upstroke
    starts: the join of the previous beat's diastolic decay and this beat's upstroke. By
    construction it is the end-diastolic minimum of the continuous wave -- the pressure
    there is the beat's DBP, falls before it and rises after it. `onset_times` are these
    instants exactly (not rounded); `onset_indices` are the nearest samples,
    ``round((onset_time - start_time) * fs)``, within half a sample of the true foot (that
    sample need not be the lowest sample of the beat). Detectors based on the intersecting
    tangent find the foot ``0.09 foot_to_peak`` later (default shape, see `BeatShape`).
    """

    fs: float
    start_time: float
    p0: np.ndarray
    schedule: BeatSchedule
    shape: BeatShape

    def __post_init__(self) -> None:
        object.__setattr__(self, 'p0', _frozen_array(self.p0, 'p0'))

    @property
    def time(self) -> np.ndarray:
        """Sample times, s, shape (n,)."""
        return self.start_time + np.arange(self.p0.size) / self.fs

    @property
    def _in_window(self) -> np.ndarray:
        on = self.schedule.onset_times[:-1]
        return (on >= self.start_time) & (on < self.start_time + self.p0.size / self.fs)

    @property
    def onset_times(self) -> np.ndarray:
        """Exact feet of the beats that start inside the signal, s, shape (m,)."""
        return self.schedule.onset_times[:-1][self._in_window]

    @property
    def onset_indices(self) -> np.ndarray:
        """Nearest sample of each foot in `onset_times`, int, shape (m,)."""
        return np.round((self.onset_times - self.start_time) * self.fs).astype(int)

    @property
    def beat_sbp(self) -> np.ndarray:
        """Systolic pressure of each beat in `onset_times`, Pa."""
        return self.schedule.sbp[self._in_window]

    @property
    def beat_dbp(self) -> np.ndarray:
        """Foot (diastolic) pressure of each beat in `onset_times`, Pa."""
        return self.schedule.foot_pressure[:-1][self._in_window]

    @property
    def beat_heart_rate_bpm(self) -> np.ndarray:
        """Heart rate (60 / period) of each beat in `onset_times`, bpm."""
        return self.schedule.heart_rate_bpm[self._in_window]


def generate_p0(fs: float, duration: float, *, heart_rate_bpm: float, sbp: float,
                dbp: float, shape: BeatShape = BeatShape(),
                variability: Variability | None = None, rng: RngLike = None,
                first_onset: float = 0.0, start_time: float = 0.0) -> GeneratedP0:
    """Continuous multi-beat aortic-root pressure with exact beat onsets.

    Parameters
    ----------
    fs : float
        Sample rate, Hz, 100-10 000.
    duration : float
        Signal length, s (``round(duration * fs)`` samples).
    heart_rate_bpm : float
        Heart rate, bpm.
    sbp, dbp : float
        Systolic and diastolic pressure, Pa (e.g. ``units.mmhg_to_pa(120)``).
    shape : BeatShape
        Beat shape.
    variability : Variability, optional
        Beat-to-beat variability (None: identical beats).
    rng : numpy.random.Generator or int or None
        Random source or seed for `variability`.
    first_onset : float
        Time of one foot, s (default 0: the signal starts at a foot).
    start_time : float
        Time of sample 0, s.

    Returns
    -------
    GeneratedP0
        ``p0`` in Pa, shape ``(round(duration * fs),)``, and the beat reference.

    Notes
    -----
    Each beat reaches exactly `sbp` and its foot is exactly `dbp` (without variability) in
    continuous time. Sampled, the peak is missed by at most ``PP p (pi / (4 fs
    foot_to_peak))**2 / 2`` (``p = shape.upstroke_exponent``): 0.01 mmHg at 500 Hz for PP
    40 mmHg and a 90 ms upstroke, 0.8 mmHg at 125 Hz for PP 100 mmHg and 60 ms; the lowest
    sample is above the foot by at most the diastolic slope / fs (~0.3 mmHg at 125 Hz).
    """
    _check_fs(fs)
    n = _n_samples(fs, duration)
    t = start_time + np.arange(n) / fs
    schedule = beat_schedule(t[0], t[-1], heart_rate_bpm=heart_rate_bpm, sbp=sbp, dbp=dbp,
                             variability=variability, rng=rng, first_onset=first_onset)
    return GeneratedP0(fs=fs, start_time=start_time, p0=evaluate_p0(t, schedule, shape),
                       schedule=schedule, shape=shape)


# ============================================================================================
# Travel model
# ============================================================================================

@dataclass(frozen=True)
class TravelModel:
    """The aortic pulse travelling from the root (P0) to the arch (P1) and outlet (P2).

    ``P1(t) = P0(t - d1)``, ``P2(t) = B(t - d2) + ppa (P0(t - d2) - B(t - d2))`` with
    ``d1 = arch_distance / pwv``, ``d2 = outlet_distance / pwv`` and ``B`` the diastolic
    baseline of P0 (see `propagate`).

    Parameters
    ----------
    pwv : float
        Aortic pulse wave velocity, m/s, 3-20. Default 7.
    ppa : float
        Pulse-pressure amplification of P2 over P0 (ratio of pulse amplitudes), 0.5-2.5.
        Default 1.2.
    arch_distance : float
        Root to the arch (P1), m. Default 0.12.
    outlet_distance : float
        Root to the iliac bifurcation (P2), m. Default 0.46 (both from the Pulse Wave
        Database geometry, DESIGN.md).
    """

    pwv: float = 7.0
    ppa: float = 1.2
    arch_distance: float = 0.12
    outlet_distance: float = 0.46

    def __post_init__(self) -> None:
        _check_range('pwv', self.pwv, 3.0, 20.0, ' m/s')
        _check_range('ppa', self.ppa, 0.5, 2.5)
        if not 0 < self.arch_distance < self.outlet_distance <= 1.5:
            raise ValueError(f'need 0 < arch_distance ({self.arch_distance:g} m) < '
                             f'outlet_distance ({self.outlet_distance:g} m) <= 1.5 m')

    @property
    def delays(self) -> tuple[float, float]:
        """(P0 -> P1, P0 -> P2) delays, s."""
        return self.arch_distance / self.pwv, self.outlet_distance / self.pwv

    def perturbed(self, *, pwv_change: float = 0.0, ppa_change: float = 0.0) -> TravelModel:
        """The paper's perturbations: PWV x (1 + `pwv_change`), PPA x (1 + `ppa_change`).

        ``pwv_change = 0.2`` (PWV +20 %) shortens both delays by the same factor 1/1.2
        (-16.7 %; the paper words it as shortening the intervals "by the same percentage");
        ``ppa_change = 0.2`` makes P2's pulse 20 % larger, P0 and P1 unchanged.
        """
        return dataclasses.replace(self, pwv=self.pwv * (1.0 + pwv_change),
                                   ppa=self.ppa * (1.0 + ppa_change))


def fractional_delay(x: np.ndarray, delay: float, *, periodic: bool = False) -> np.ndarray:
    """Delay a uniformly sampled signal by a (fractional) number of samples.

    ``y[n] = x(n - delay)`` with ``x(.)`` the quintic B-spline interpolant of the samples
    (`scipy.ndimage.shift`, order 5): no rounding to whole samples. An integer delay
    reproduces the samples exactly; a 7 Hz sine sampled at 125 Hz is delayed with a
    relative error below 1e-6. Unlike a Fourier (linear-phase) delay, the influence of a
    sample decays geometrically with distance, so a step in a real record (a flush, a
    saturated plateau) does not ring through the whole signal.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal.
    delay : float
        Delay in samples; negative advances the signal.
    periodic : bool
        True if `x` holds exactly one period (e.g. a representative beat): the delay wraps
        around. False: values before the start (after the end) are the first (last) sample
        held, so the first ``ceil(delay)`` outputs (last ``ceil(-delay)``) repeat it.

    Returns
    -------
    ndarray, shape (n,)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f'x must be 1-D with >= 2 samples, got shape {x.shape}')
    return ndimage.shift(x, delay, order=5, mode='grid-wrap' if periodic else 'nearest')


def diastolic_baseline(p: np.ndarray, fs: float, *, window: float = 2.0,
                       periodic: bool = False, exclude: np.ndarray | None = None
                       ) -> np.ndarray:
    """Slowly varying diastolic level of a pulsatile pressure.

    The running minimum over `window` (longer than one beat, so each window holds a foot),
    smoothed by a running mean over the same window. For identical beats it is exactly the
    diastolic pressure; for a single periodic beat it is its minimum.

    Parameters
    ----------
    p : ndarray, shape (n,)
        Pressure, Pa.
    fs : float
        Sample rate, Hz.
    window : float
        Window, s; must exceed the longest beat period (default 2 s: heart rates >= 30 bpm).
    periodic : bool
        True if `p` holds exactly one period.
    exclude : ndarray of bool, shape (n,), optional
        Samples to ignore (artefacts); where a whole window is excluded the baseline is
        interpolated linearly from the neighbouring valid level.

    Returns
    -------
    ndarray, shape (n,)
        Baseline, Pa.
    """
    p = np.asarray(p, dtype=float)
    if periodic:
        return np.full(p.shape, p.min())
    q = p.copy()
    if exclude is not None and np.any(exclude) and not np.all(exclude):
        q[exclude] = np.inf
    w = max(1, int(round(window * fs)))
    low = ndimage.minimum_filter1d(q, w, mode='nearest')
    bad = ~np.isfinite(low)
    if bad.any():
        idx = np.arange(p.size)
        low[bad] = np.interp(idx[bad], idx[~bad], low[~bad])
    return ndimage.uniform_filter1d(low, w, mode='nearest')


def propagate(p0: np.ndarray, fs: float, travel: TravelModel = TravelModel(), *,
              diastolic: float | np.ndarray | None = None, periodic: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
    """P1 (arch) and P2 (outlet) from P0 (root) by the travel model.

    Parameters
    ----------
    p0 : ndarray, shape (n,)
        Aortic-root pressure, Pa (generated or imported).
    fs : float
        Sample rate, Hz.
    travel : TravelModel
        PWV, PPA and path lengths.
    diastolic : float or ndarray or None
        Diastolic level ``B`` of P0 about which P2's pulse is scaled, Pa: a constant, an
        array of shape (n,), or None for `diastolic_baseline` of `p0`.
    periodic : bool
        True if `p0` is one period (the delays wrap around; see `fractional_delay`).

    Returns
    -------
    p1, p2 : ndarray, shape (n,)
        Pa. Non-periodic: the first ``ceil(d * fs)`` samples of each (``d`` its delay)
        precede the data and hold P0's first value.
    """
    p0 = np.asarray(p0, dtype=float)
    base = (diastolic_baseline(p0, fs, periodic=periodic) if diastolic is None
            else np.broadcast_to(np.asarray(diastolic, dtype=float), p0.shape))
    d1, d2 = travel.delays
    p1 = fractional_delay(p0, d1 * fs, periodic=periodic)
    p2 = fractional_delay(base + travel.ppa * (p0 - base), d2 * fs, periodic=periodic)
    return p1, p2


# ============================================================================================
# Three-site waves, subjects, perturbation
# ============================================================================================

@dataclass(frozen=True, eq=False)
class AorticWaves:
    """P0 (root), P1 (arch), P2 (outlet) on one time base -- the force-BCG input.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    p0, p1, p2 : ndarray, shape (n,)
        Pressures, Pa (read-only).
    start_time : float
        Time of sample 0, s.
    onset_times : ndarray or None
        Feet of P0 inside the signal, s (exact for generated waves), or None if unknown.
    delays : tuple of float or None
        (P0 -> P1, P0 -> P2) delays, s, if known (travel model), else None.
    periodic : bool
        True if the arrays hold exactly one beat (a representative wave) that repeats.
    """

    fs: float
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    start_time: float = 0.0
    onset_times: np.ndarray | None = None
    delays: tuple[float, float] | None = None
    periodic: bool = False

    def __post_init__(self) -> None:
        for name in ('p0', 'p1', 'p2'):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), name))
        if not self.p0.shape == self.p1.shape == self.p2.shape:
            raise ValueError(f'p0, p1, p2 must have one shape, got {self.p0.shape}, '
                             f'{self.p1.shape}, {self.p2.shape}')
        if self.fs <= 0:
            raise ValueError(f'fs must be > 0, got {self.fs:g}')
        if self.onset_times is not None:
            object.__setattr__(self, 'onset_times',
                               _frozen_array(self.onset_times, 'onset_times'))

    @property
    def n_samples(self) -> int:
        return self.p0.size

    @property
    def duration(self) -> float:
        """``n_samples / fs``, s (one period if `periodic`)."""
        return self.p0.size / self.fs

    @property
    def time(self) -> np.ndarray:
        """Sample times, s, shape (n,)."""
        return self.start_time + np.arange(self.p0.size) / self.fs

    @property
    def onset_indices(self) -> np.ndarray | None:
        """Nearest sample of each onset, or None."""
        if self.onset_times is None:
            return None
        return np.round((self.onset_times - self.start_time) * self.fs).astype(int)

    def replace(self, **changes: object) -> AorticWaves:
        """A copy with some fields changed (`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Subject:
    """One simulated subject: mean haemodynamics, beat shape and aortic travel.

    Parameters
    ----------
    heart_rate_bpm : float
        Mean heart rate, bpm.
    sbp, dbp : float
        Aortic-root systolic / diastolic pressure, Pa.
    shape : BeatShape
        Aortic-root beat shape.
    travel : TravelModel
        PWV, PPA, path lengths.
    """

    heart_rate_bpm: float = 70.0
    sbp: float = mmhg_to_pa(120.0)
    dbp: float = mmhg_to_pa(70.0)
    shape: BeatShape = field(default_factory=BeatShape)
    travel: TravelModel = field(default_factory=TravelModel)


def simulate(subject: Subject, fs: float, duration: float, *,
             variability: Variability | None = None, rng: RngLike = None,
             first_onset: float = 0.0, start_time: float = 0.0) -> AorticWaves:
    """Generate P0 for a subject and propagate it to P1, P2.

    P0 is generated from ``start_time - lead`` (``lead`` > the P0 -> P2 delay), propagated
    with `propagate` using the exact diastolic baseline (straight lines through the beat
    feet), and the lead-in is cut: P1 and P2 are real travelled pulses from sample 0. The
    beats at and after `first_onset` are independent of the travel model, so runs that
    differ only in PWV / PPA share the same P0.

    Parameters
    ----------
    subject : Subject
    fs : float
        Sample rate, Hz, 100-10 000.
    duration : float
        Length, s.
    variability, rng, first_onset, start_time
        As in `generate_p0`.

    Returns
    -------
    AorticWaves
        With exact `onset_times` and the travel `delays`.
    """
    _check_fs(fs)
    n = _n_samples(fs, duration)
    n_lead = int(math.ceil((subject.travel.delays[1] + 0.25) * fs))
    t = start_time + np.arange(-n_lead, n) / fs
    schedule = beat_schedule(t[0], t[-1], heart_rate_bpm=subject.heart_rate_bpm,
                             sbp=subject.sbp, dbp=subject.dbp, variability=variability,
                             rng=rng, first_onset=first_onset)
    p0 = evaluate_p0(t, schedule, subject.shape)
    base = np.interp(t, schedule.onset_times, schedule.foot_pressure)
    p1, p2 = propagate(p0, fs, subject.travel, diastolic=base)
    on = schedule.onset_times
    inside = on[(on >= start_time) & (on < start_time + n / fs)]
    return AorticWaves(fs=fs, p0=p0[n_lead:], p1=p1[n_lead:], p2=p2[n_lead:],
                       start_time=start_time, onset_times=inside,
                       delays=subject.travel.delays)


def estimate_delay(reference: np.ndarray, delayed: np.ndarray, fs: float, *,
                   max_delay: float = 0.3, periodic: bool = False) -> float:
    """Delay of `delayed` behind `reference`, to a small fraction of a sample.

    The integer lag of the cross-correlation peak within ``+-max_delay`` is refined by
    maximising the correlation coefficient between the reference and the delayed signal
    advanced by a fractional lag (`fractional_delay`), over the reference's inner part
    (the ends, ``max_delay`` long, left out). Normalising by both signals' energy over the
    same samples makes it unbiased: a plain cross-correlation of finite records is biased
    by ~0.5 ms for 20 s of BP. An affine change of the delayed copy (gain and offset, e.g.
    PPA) does not bias it.

    Parameters
    ----------
    reference, delayed : ndarray, shape (n,)
        Signals on the same time base.
    fs : float
        Sample rate, Hz.
    max_delay : float
        Largest |delay| searched, s.
    periodic : bool
        One-period signals: circular shifts, all samples used.

    Returns
    -------
    float
        Delay, s (positive: `delayed` lags `reference`).
    """
    a = np.asarray(reference, dtype=float)
    b = np.asarray(delayed, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f'signals must be 1-D of one length, got {a.shape} and {b.shape}')
    margin = 0 if periodic else int(math.ceil(max_delay * fs)) + 2
    if a.size < 4 * margin or a.size < 8:
        raise ValueError(f'signals of {a.size} samples are too short to search delays up to '
                         f'{max_delay:g} s: need >= {max(8, 4 * margin)} samples')
    inner = slice(margin, a.size - margin)
    ref = a[inner] - a[inner].mean()

    def neg_corr(lag: float) -> float:          # -correlation coefficient at a lag (samples)
        seg = fractional_delay(b, -lag, periodic=periodic)[inner]
        seg = seg - seg.mean()
        return -float(ref @ seg / math.sqrt((ref @ ref) * (seg @ seg)))

    m = a.size if periodic else 2 * a.size
    xc = np.fft.irfft(np.fft.rfft(b - b.mean(), m) * np.conj(np.fft.rfft(a - a.mean(), m)), m)
    lags = np.fft.fftfreq(m, 1.0 / m)            # 0, 1, ..., -1 in samples
    allowed = np.abs(lags) <= max_delay * fs
    k0 = lags[allowed][np.argmax(xc[allowed])]
    best = optimize.minimize_scalar(neg_corr, bounds=(k0 - 1.0, k0 + 1.0), method='bounded',
                                    options={'xatol': 1e-5})
    return float(best.x) / fs


def perturb(waves: AorticWaves, *, pwv_change: float = 0.0, ppa_change: float = 0.0,
            delays: tuple[float, float] | None = None) -> AorticWaves:
    """Apply the paper's PWV / PPA perturbations to existing P0, P1, P2 waves.

    PWV x (1 + `pwv_change`): P1 and P2 are advanced so that the P0 -> P1 and P0 -> P2
    delays shrink by the same factor ``1 / (1 + pwv_change)``. PPA x (1 + `ppa_change`):
    P2's pulse is scaled about its diastolic baseline (`diastolic_baseline`). P0 is never
    changed, nor is P1's amplitude. Works on measured three-site waves and on
    representative (periodic) waves; for waves made by the travel model it agrees with
    re-propagating P0 through ``travel.perturbed(...)``.

    Parameters
    ----------
    waves : AorticWaves
    pwv_change, ppa_change : float
        Fractional changes (0.2 = +20 %), each > -0.9.
    delays : tuple of float, optional
        (P0 -> P1, P0 -> P2) delays, s. Default: ``waves.delays``, else estimated with
        `estimate_delay`.

    Returns
    -------
    AorticWaves
        With the new `delays`. Non-periodic: the last ``ceil(shift * fs)`` samples of P1 and
        P2 hold their last value (data beyond the end is unknown).
    """
    if pwv_change <= -0.9 or ppa_change <= -0.9:
        raise ValueError(f'pwv_change ({pwv_change:g}) and ppa_change ({ppa_change:g}) must '
                         'be > -0.9 (fractions: 0.2 means +20 %)')
    if delays is None:
        delays = waves.delays
    if delays is None:
        delays = (estimate_delay(waves.p0, waves.p1, waves.fs, periodic=waves.periodic),
                  estimate_delay(waves.p0, waves.p2, waves.fs, periodic=waves.periodic))
    factor = 1.0 / (1.0 + pwv_change)
    shift = [d * (factor - 1.0) * waves.fs for d in delays]   # samples, <= 0 for PWV up
    p1 = fractional_delay(waves.p1, shift[0], periodic=waves.periodic)
    p2 = fractional_delay(waves.p2, shift[1], periodic=waves.periodic)
    base = diastolic_baseline(p2, waves.fs, periodic=waves.periodic)
    p2 = base + (1.0 + ppa_change) * (p2 - base)
    return waves.replace(p1=p1, p2=p2, delays=(delays[0] * factor, delays[1] * factor))


# ============================================================================================
# Cohorts
# ============================================================================================

@dataclass(frozen=True)
class Spread:
    """A truncated normal distribution of one subject parameter (in its SI unit).

    Parameters
    ----------
    mean, sd : float
        Mean and standard deviation of the untruncated normal.
    low, high : float
        Truncation bounds (values outside are never drawn).
    """

    mean: float
    sd: float
    low: float
    high: float

    def __post_init__(self) -> None:
        if not (self.low <= self.mean <= self.high) or self.sd < 0:
            raise ValueError(f'need low <= mean <= high and sd >= 0, got {self}')

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """`size` independent draws."""
        if self.sd == 0:
            return np.full(size, self.mean)
        a, b = (self.low - self.mean) / self.sd, (self.high - self.mean) / self.sd
        return stats.truncnorm.rvs(a, b, loc=self.mean, scale=self.sd, size=size,
                                   random_state=rng)


def _mmhg_spread(mean: float, sd: float, low: float, high: float) -> Spread:
    return Spread(mmhg_to_pa(mean), mmhg_to_pa(sd), mmhg_to_pa(low), mmhg_to_pa(high))


@dataclass(frozen=True)
class CohortSpec:
    """Physiological spread of a population, one `Spread` per subject parameter.

    Attributes
    ----------
    name : str
    heart_rate_bpm : Spread (bpm)
    sbp, dbp : Spread (Pa)
        Aortic-root systolic / diastolic pressure; pairs with ``sbp - dbp`` below
        `min_pulse_pressure` are redrawn.
    pwv : Spread (m/s)
    ppa : Spread (ratio)
    foot_to_peak : Spread (s)
    notch_level, notch_depth : Spread (fractions of the pulse pressure)
    diastolic_tau : Spread (s)
    min_pulse_pressure : float (Pa)
    """

    name: str
    heart_rate_bpm: Spread
    sbp: Spread
    dbp: Spread
    pwv: Spread
    ppa: Spread
    foot_to_peak: Spread
    notch_level: Spread
    notch_depth: Spread
    diastolic_tau: Spread
    min_pulse_pressure: float = mmhg_to_pa(20.0)


OLDER_CARDIAC_SURGERY = CohortSpec(
    name='older cardiac-surgery patients (like the paper\'s Data 1: N=20, 64 +- 9 y)',
    heart_rate_bpm=Spread(72.0, 10.0, 50.0, 100.0),
    sbp=_mmhg_spread(118.0, 15.0, 95.0, 160.0),
    dbp=_mmhg_spread(64.0, 8.0, 50.0, 85.0),
    pwv=Spread(9.5, 2.0, 6.0, 15.0),
    ppa=Spread(1.15, 0.08, 1.0, 1.4),
    foot_to_peak=Spread(0.10, 0.02, 0.06, 0.15),
    notch_level=Spread(0.55, 0.08, 0.35, 0.75),
    notch_depth=Spread(0.06, 0.02, 0.03, 0.12),
    diastolic_tau=Spread(1.6, 0.3, 1.0, 2.5),
)
"""Older, cardiovascular-disease population, anaesthetised for cardiac surgery.

* HR 72 +- 10 bpm (50-100) and aortic BP 118 +- 15 / 64 +- 8 mmHg (SBP 95-160, DBP 50-85):
  typical pre-bypass haemodynamics under general anaesthesia.
* PWV 9.5 +- 2.0 m/s (6-15): aortic PWV at 60-69 y is about 8-11 m/s, more with
  hypertension (Reference Values for Arterial Stiffness' Collaboration, Eur Heart J
  31:2338, 2010).
* PPA 1.15 +- 0.08 (1.0-1.4): central-to-peripheral pulse amplification falls with age
  toward ~1.1-1.3 (McEniery et al., J Am Coll Cardiol 46:1753, 2005; aorto-iliac less than
  aorto-brachial). The paper (Discussion) instead supposes its older Data 1 had *larger*
  PPA than its young Data 2; we follow the physiological literature.
* Shape: upstroke 0.10 +- 0.02 s (0.06-0.15), notch level 0.55 +- 0.08 PP and depth
  0.06 +- 0.02 PP (stiff aortas: higher, shallower incisura), diastolic tau 1.6 +- 0.3 s.
"""

YOUNG_HEALTHY = CohortSpec(
    name='young healthy adults (like the paper\'s Data 2: N=10, 24 +- 2.3 y)',
    heart_rate_bpm=Spread(68.0, 9.0, 50.0, 95.0),
    sbp=_mmhg_spread(105.0, 9.0, 90.0, 130.0),
    dbp=_mmhg_spread(68.0, 7.0, 55.0, 85.0),
    pwv=Spread(6.0, 0.8, 4.5, 8.0),
    ppa=Spread(1.35, 0.10, 1.1, 1.6),
    foot_to_peak=Spread(0.08, 0.012, 0.06, 0.11),
    notch_level=Spread(0.45, 0.06, 0.3, 0.6),
    notch_depth=Spread(0.10, 0.03, 0.04, 0.18),
    diastolic_tau=Spread(1.5, 0.3, 1.0, 2.5),
)
"""Young healthy adults standing at rest.

* HR 68 +- 9 bpm (50-95); central (aortic) BP 105 +- 9 / 68 +- 7 mmHg (central SBP is
  ~10-15 mmHg below brachial in the young).
* PWV 6.0 +- 0.8 m/s (4.5-8): about 6 m/s under 30 y (Reference Values Collaboration 2010).
* PPA 1.35 +- 0.10 (1.1-1.6): large amplification in the young (McEniery et al. 2005).
* Shape: upstroke 0.08 +- 0.012 s, notch level 0.45 +- 0.06 PP, depth 0.10 +- 0.03 PP.
"""


def generate_cohort(n: int = 20, spec: CohortSpec = OLDER_CARDIAC_SURGERY,
                    rng: RngLike = None) -> tuple[Subject, ...]:
    """N subjects drawn independently from a population spread.

    Every parameter is drawn from its `Spread` (truncated normal); SBP/DBP pairs whose
    pulse pressure is below ``spec.min_pulse_pressure`` are redrawn. The ejection duration
    follows each beat's heart rate (`ejection_duration_weissler`).

    Parameters
    ----------
    n : int
        Number of subjects (default 20, as the paper's Data 1).
    spec : CohortSpec
        Population (`OLDER_CARDIAC_SURGERY` or `YOUNG_HEALTHY`, or your own).
    rng : numpy.random.Generator or int or None
        Random source or seed (the same seed gives the same cohort).

    Returns
    -------
    tuple of Subject
    """
    if n < 1:
        raise ValueError(f'n must be >= 1, got {n}')
    gen = _rng(rng)
    hr = spec.heart_rate_bpm.sample(gen, n)
    sbp, dbp = spec.sbp.sample(gen, n), spec.dbp.sample(gen, n)
    for _ in range(1000):
        low = sbp - dbp < spec.min_pulse_pressure
        if not low.any():
            break
        sbp[low], dbp[low] = spec.sbp.sample(gen, low.sum()), spec.dbp.sample(gen, low.sum())
    else:
        raise ValueError(f'{spec.name}: cannot draw SBP/DBP pairs with pulse pressure >= '
                         f'{pa_to_mmhg(spec.min_pulse_pressure):.0f} mmHg')
    draws = {name: getattr(spec, name).sample(gen, n)
             for name in ('pwv', 'ppa', 'foot_to_peak', 'notch_level', 'notch_depth',
                          'diastolic_tau')}
    return tuple(
        Subject(heart_rate_bpm=float(hr[i]), sbp=float(sbp[i]), dbp=float(dbp[i]),
                shape=BeatShape(foot_to_peak=float(draws['foot_to_peak'][i]),
                                notch_level=float(draws['notch_level'][i]),
                                notch_depth=float(draws['notch_depth'][i]),
                                diastolic_tau=float(draws['diastolic_tau'][i])),
                travel=TravelModel(pwv=float(draws['pwv'][i]), ppa=float(draws['ppa'][i])))
        for i in range(n))


# ============================================================================================
# Representative waves and standardisation
# ============================================================================================

def _beat_windows(waves: AorticWaves) -> tuple[np.ndarray, np.ndarray]:
    """Whole beats of one recording: (onsets of each beat, periods), s, shape (n_beats,)."""
    if waves.periodic:
        return np.array([waves.start_time]), np.array([waves.duration])
    if waves.onset_times is None:
        raise ValueError('the waves have no onset_times: detect the beat onsets first and '
                         'pass them with waves.replace(onset_times=...)')
    t = waves.time
    on = waves.onset_times[(waves.onset_times >= t[0]) & (waves.onset_times <= t[-1])]
    if on.size < 2:
        raise ValueError(f'need >= 2 onsets inside the signal for one whole beat, got '
                         f'{on.size}')
    return on[:-1], np.diff(on)


def _beats(waves: AorticWaves, n_out: int) -> np.ndarray:
    """Beats of one recording resampled to `n_out` samples each, shape (n_beats, 3, n_out)
    for (p0, p1, p2): a cubic spline of the samples, evaluated on each beat's own grid."""
    data = np.stack([waves.p0, waves.p1, waves.p2])
    t = waves.time
    if waves.periodic:                   # close the period so the spline wraps smoothly
        t = np.append(t, t[0] + waves.duration)
        spline = interpolate.CubicSpline(t, np.concatenate([data, data[:, :1]], axis=1),
                                         axis=1, bc_type='periodic')
    else:
        spline = interpolate.CubicSpline(t, data, axis=1)
    onsets, periods = _beat_windows(waves)
    grid = onsets[:, None] + periods[:, None] * (np.arange(n_out) / n_out)[None, :]
    return np.moveaxis(spline(grid), 0, 1)


def representative_waves(recordings: AorticWaves | Sequence[AorticWaves], *,
                         n_samples: int | None = None) -> AorticWaves:
    """Onset-aligned ensemble average: one representative (periodic) beat of P0, P1, P2.

    Every beat (from one P0 foot to the next, the same window for all three sites) is
    resampled to `n_samples` points spanning its own period (time-normalised: cubic spline
    of the samples) and the beats are averaged, first within each recording, then over
    recordings with equal weight per recording (the paper's group average over subjects).
    The result's period is the mean of the recordings' mean periods and its sample rate is
    ``n_samples / period``. Time normalisation scales each beat's P0 -> P1 / P2 delays by
    ``period / beat period``; the result's `delays` are the mean of the inputs' delays so
    scaled (None if any input has none).

    Parameters
    ----------
    recordings : AorticWaves or sequence of AorticWaves
        Multi-beat waves with `onset_times`, or periodic one-beat waves (e.g. earlier
        results of this function).
    n_samples : int, optional
        Samples in the representative beat. Default: mean period x the first recording's
        sample rate.

    Returns
    -------
    AorticWaves
        ``periodic=True``, ``start_time=0``, ``onset_times=[0.]`` (P0's foot at sample 0).
    """
    recs = [recordings] if isinstance(recordings, AorticWaves) else list(recordings)
    if not recs:
        raise ValueError('no recordings to average')
    periods = np.array([_beat_windows(rec)[1].mean() for rec in recs])
    period = float(periods.mean())
    n_out = int(round(period * recs[0].fs)) if n_samples is None else n_samples
    if n_out < 16:
        raise ValueError(f'n_samples = {n_out} is too small; use >= 16')
    means = [_beats(rec, n_out).mean(axis=0) for rec in recs]
    delays = [np.asarray(rec.delays) / per for rec, per in zip(recs, periods)
              if rec.delays is not None]                     # as fractions of a beat
    avg = np.mean(means, axis=0)
    rep_delays = (tuple(float(d) for d in np.mean(delays, axis=0) * period)
                  if len(delays) == len(recs) else None)
    return AorticWaves(fs=n_out / period, p0=avg[0], p1=avg[1], p2=avg[2], start_time=0.0,
                       onset_times=np.array([0.0]), delays=rep_delays, periodic=True)


@dataclass(frozen=True)
class Standardisation:
    """An affine pressure scaling ``P -> gain P + offset`` applied to all three sites.

    Attributes
    ----------
    gain : float
        Dimensionless, > 0.
    offset : float
        Pa.
    """

    gain: float
    offset: float

    def apply(self, waves: AorticWaves) -> AorticWaves:
        """The waves with every site scaled (onsets, delays unchanged; PPA preserved)."""
        return waves.replace(**{site: self.gain * getattr(waves, site) + self.offset
                                for site in ('p0', 'p1', 'p2')})


def fit_standardisation(reference: AorticWaves, *, target_mean: float,
                        target_diastolic: float, site: str = 'p0') -> Standardisation:
    """The paper's standardisation: match the group-average mean and diastolic levels.

    With ``M`` the mean and ``D`` the minimum (diastolic level) of `site` in the
    group-average representative beat, ``gain = (target_mean - target_diastolic) / (M - D)``
    and ``offset = target_diastolic - gain D``. Applied to every subject's waves (all three
    sites), the group average of the results has exactly the target levels.

    Parameters
    ----------
    reference : AorticWaves
        The group-average representative waves (`representative_waves`, periodic).
    target_mean, target_diastolic : float
        Target mean and diastolic pressure, Pa (e.g. of another group's brachial BP).
    site : {'p0', 'p1', 'p2'}
        The site whose levels are matched.

    Returns
    -------
    Standardisation
    """
    if not reference.periodic:
        raise ValueError('reference must be the group-average representative beat '
                         '(representative_waves(...)), not a multi-beat recording')
    if site not in ('p0', 'p1', 'p2'):
        raise ValueError(f"site must be 'p0', 'p1' or 'p2', got {site!r}")
    if target_mean <= target_diastolic:
        raise ValueError(f'target_mean ({pa_to_mmhg(target_mean):.1f} mmHg) must exceed '
                         f'target_diastolic ({pa_to_mmhg(target_diastolic):.1f} mmHg)')
    p = getattr(reference, site)
    mean, dia = float(p.mean()), float(p.min())
    gain = (target_mean - target_diastolic) / (mean - dia)
    return Standardisation(gain=gain, offset=target_diastolic - gain * dia)
