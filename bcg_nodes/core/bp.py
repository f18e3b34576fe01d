"""Aortic blood-pressure waves: subjects, generation, perturbation, cohorts, averaging.

The force BCG (paper eq. 1) needs three aortic pressures: P0 at the aortic root (inlet), P1
at the end of the arch and P2 at the iliac bifurcation (outlet). The paper's measured waves
are not public, so this module makes them, by wave propagation through the arterial tree
(`bcg_nodes.core.arteries`, `bcg_nodes.core.propagation`):

* **Subjects** -- `Subject`, `fit_subject`, `FittedSubject`, `simulate`: heart rate, target
  aortic SBP / DBP, an ejection flow and a tree; the flow drives the tree, which makes P0
  (with its reflected-wave augmentation, dicrotic notch and Windkessel diastolic decay) and
  propagates it to P1 and P2. The beat onsets (ejection onsets, the feet of P0) are exact.
* **Perturbations** -- `perturb`: the paper's PWV +x % (aortic wave speeds x (1 + x)) and
  PPA +x % (the distal beds' impedance, found so that P2's pulse amplification is x %
  higher), both as changes of the tree; `estimate_delay`, `fractional_delay`.
* **P0 alone** -- `BeatShape`, `beat_schedule`, `evaluate_p0`, `generate_p0`: a parametric
  aortic-root wave (upstroke, ejection, notch, exponential diastole) with exact feet, for
  onset-detector tests and for users who want a root pressure of a given shape.
* **Variability and cohorts** -- `Variability`, `Spread`, `CohortSpec`,
  `OLDER_CARDIAC_SURGERY`, `YOUNG_HEALTHY`, `generate_cohort`, `mean_arteries`.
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate, ndimage, optimize, stats

from bcg_nodes.core.arteries import OUTFLOW_PRESSURE, ArterialParams, ArterialTree
from bcg_nodes.core.propagation import (
    EjectionFlow,
    PressurePropagator,
    ejection_flow,
    periodic_root_pressure,
    propagate_periodic,
    root_pressure,
)
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

__all__ = [
    'FS_RANGE',
    'OLDER_CARDIAC_SURGERY',
    'YOUNG_HEALTHY',
    'AorticWaves',
    'ArterialParams',
    'ArterialTree',
    'BeatSchedule',
    'BeatShape',
    'CohortSpec',
    'EjectionFlow',
    'FittedSubject',
    'PressurePropagator',
    'GeneratedP0',
    'Spread',
    'Standardisation',
    'Subject',
    'Variability',
    'beat_schedule',
    'ejection_duration_weissler',
    'estimate_delay',
    'evaluate_p0',
    'fit_standardisation',
    'fit_subject',
    'fractional_delay',
    'generate_cohort',
    'generate_p0',
    'mean_arteries',
    'perturb',
    'ppa_reach',
    'representative_waves',
    'simulate',
]

FS_RANGE: tuple[float, float] = (100.0, 10_000.0)
"""Sample rates (Hz) the generator accepts."""

_MIN_DIASTOLE = 0.05  # s: shortest diastolic decay a beat may keep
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
        raise ValueError(
            f'{name} = {value:g}{unit} is outside the allowed range [{low:g}, {high:g}]{unit}'
        )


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
                    f'{self.foot_to_peak:g} s by at least 0.02 s'
                )
        _check_range('notch_level', self.notch_level, 0.2, 0.8)
        _check_range('notch_depth', self.notch_depth, 0.02, 0.25)
        if self.notch_level + self.notch_depth > 0.9:
            raise ValueError(
                f'notch_level + notch_depth = '
                f'{self.notch_level + self.notch_depth:g} must be <= 0.9 so the '
                'dicrotic wave stays below the systolic peak'
            )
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
        return cls(
            hr_sd_bpm=2.0,
            sbp_sd=mmhg_to_pa(3.0),
            dbp_sd=mmhg_to_pa(2.0),
            resp_rate=0.25,
            resp_hr_bpm=3.0,
            resp_sbp=mmhg_to_pa(3.0),
            resp_dbp=mmhg_to_pa(1.5),
        )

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
            raise ValueError(
                f'a schedule of {k} beats needs {k + 1} onset_times and '
                f'foot_pressure values, got {self.onset_times.size} and '
                f'{self.foot_pressure.size}'
            )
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


def beat_schedule(
    t_start: float,
    t_stop: float,
    *,
    heart_rate_bpm: float,
    sbp: float,
    dbp: float,
    variability: Variability | None = None,
    rng: RngLike = None,
    first_onset: float = 0.0,
) -> BeatSchedule:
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
        raise ValueError(
            f'sbp {pa_to_mmhg(sbp):.1f} mmHg must exceed dbp '
            f'{pa_to_mmhg(dbp):.1f} mmHg by at least '
            f'{pa_to_mmhg(_MIN_PULSE):.0f} mmHg'
        )
    if t_stop < t_start:
        raise ValueError(f't_stop {t_stop:g} s is before t_start {t_start:g} s')
    var = variability if variability is not None else Variability()
    forward, backward = _rng(rng).spawn(2) if var.is_random else (None, None)

    def draw(t: float, gen: np.random.Generator | None) -> tuple[float, float, float]:
        z = gen.standard_normal(3) if gen is not None else np.zeros(3)
        resp = math.sin(2 * math.pi * var.resp_rate * t + var.resp_phase)
        hr = heart_rate_bpm + var.hr_sd_bpm * z[0] + var.resp_hr_bpm * resp
        s = sbp + var.sbp_sd * z[1] + var.resp_sbp * resp
        d = dbp + var.dbp_sd * z[2] + var.resp_dbp * resp
        if not 30.0 <= hr <= 200.0:
            raise ValueError(
                f'beat at t = {t:.3f} s drew heart rate {hr:.1f} bpm, outside '
                '30-200 bpm: reduce the heart-rate variability'
            )
        if s - d < _MIN_PULSE:
            raise ValueError(
                f'beat at t = {t:.3f} s drew pulse pressure '
                f'{pa_to_mmhg(s - d):.1f} mmHg (< {pa_to_mmhg(_MIN_PULSE):.0f}):'
                ' reduce the pressure variability'
            )
        return 60.0 / hr, s, d

    onsets, sbps, feet = [], [], []
    t = first_onset
    while True:  # the reference foot and the beats after it
        period, s, d = draw(t, forward)
        onsets.append(t)
        sbps.append(s)
        feet.append(d)
        if t > t_stop:
            break
        t += period
    sbps.pop()  # the last foot only closes the previous beat
    before_t, before_s, before_d = [], [], []
    t = first_onset
    while t > t_start:  # beats before the reference foot, backwards
        period, s, d = draw(t - 60.0 / heart_rate_bpm, backward)  # ~ at their onset
        t -= period
        before_t.append(t)
        before_s.append(s)
        before_d.append(d)
    return BeatSchedule(
        onset_times=before_t[::-1] + onsets,
        sbp=before_s[::-1] + sbps,
        foot_pressure=before_d[::-1] + feet,
    )


def _beat_geometry(schedule: BeatSchedule, shape: BeatShape) -> dict[str, np.ndarray]:
    """Per-beat landmark times and pressures; raises if a beat cannot hold the shape."""
    period = schedule.periods
    ejection = (
        np.full(period.shape, shape.ejection_duration)
        if shape.ejection_duration is not None
        else ejection_duration_weissler(schedule.heart_rate_bpm)
    )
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
            'heart rate or shorten ejection_duration / foot_to_peak'
        )
    bad = np.flatnonzero(rebound - d1 < 0.05 * pp)
    if bad.size:
        k = bad[0]
        raise ValueError(
            f'beat {k} (t = {schedule.onset_times[k]:.3f} s): the next foot '
            f'pressure {pa_to_mmhg(d1[k]):.1f} mmHg is not below the dicrotic '
            f'wave {pa_to_mmhg(rebound[k]):.1f} mmHg; diastole must decay -- '
            'reduce the diastolic variability or raise notch_level'
        )
    e1 = np.exp(-diastole / shape.diastolic_tau)
    decay_slope = -(rebound - d1) / (shape.diastolic_tau * (1.0 - e1))
    return dict(
        period=period,
        ejection=ejection,
        d0=d0,
        d1=d1,
        s=s,
        pp=pp,
        notch=notch,
        rebound=rebound,
        e1=e1,
        decay_slope=decay_slope,
    )


def evaluate_p0(
    t: np.ndarray, schedule: BeatSchedule, shape: BeatShape = BeatShape()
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
        raise ValueError(
            f'times span [{t.min():.4f}, {t.max():.4f}] s, outside the schedule '
            f'[{on[0]:.4f}, {on[-1]:.4f}) s'
        )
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
    out[reb] = (
        (2 * u**3 - 3 * u**2 + 1) * g['notch']
        + (3 * u**2 - 2 * u**3) * g['rebound']
        + (u**3 - u**2) * td * g['decay_slope']
    )

    dia = ~up & ~late & ~reb
    x, g = piece(dia)
    u = x - g['ejection'] - td
    out[dia] = g['d1'] + (g['rebound'] - g['d1']) * (np.exp(-u / tau_d) - g['e1']) / (1.0 - g['e1'])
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


def generate_p0(
    fs: float,
    duration: float,
    *,
    heart_rate_bpm: float,
    sbp: float,
    dbp: float,
    shape: BeatShape = BeatShape(),
    variability: Variability | None = None,
    rng: RngLike = None,
    first_onset: float = 0.0,
    start_time: float = 0.0,
) -> GeneratedP0:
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
    schedule = beat_schedule(
        t[0],
        t[-1],
        heart_rate_bpm=heart_rate_bpm,
        sbp=sbp,
        dbp=dbp,
        variability=variability,
        rng=rng,
        first_onset=first_onset,
    )
    return GeneratedP0(
        fs=fs,
        start_time=start_time,
        p0=evaluate_p0(t, schedule, shape),
        schedule=schedule,
        shape=shape,
    )


# ============================================================================================
# Three-site waves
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
        (P0 -> P1, P0 -> P2) wave-front delays, s, if known (the tree's transit times),
        else None.
    periodic : bool
        True if the arrays hold exactly one beat (a representative wave) that repeats.
    arteries : ArterialParams or None
        The arterial tree P1, P2 were propagated through (generated or one-site imported
        waves), else None (measured three-site waves).
    """

    fs: float
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    start_time: float = 0.0
    onset_times: np.ndarray | None = None
    delays: tuple[float, float] | None = None
    periodic: bool = False
    arteries: ArterialParams | None = None

    def __post_init__(self) -> None:
        for name in ('p0', 'p1', 'p2'):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), name))
        if not self.p0.shape == self.p1.shape == self.p2.shape:
            raise ValueError(
                f'p0, p1, p2 must have one shape, got {self.p0.shape}, '
                f'{self.p1.shape}, {self.p2.shape}'
            )
        if self.fs <= 0:
            raise ValueError(f'fs must be > 0, got {self.fs:g}')
        if self.onset_times is not None:
            object.__setattr__(self, 'onset_times', _frozen_array(self.onset_times, 'onset_times'))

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


# ============================================================================================
# Subjects: ejection flow -> P0 -> P1, P2 through the arterial tree
# ============================================================================================


@dataclass(frozen=True)
class Subject:
    """One simulated subject: mean haemodynamics, ejection and arterial tree.

    The aortic-root pressure is made by the tree from the ejection flow
    (`bcg_nodes.core.propagation.root_pressure`), P1 and P2 by propagating it along the aorta.
    `simulate` sets the peripheral resistance and compliance so that the steady beat of P0
    peaks at `sbp` and has its foot at `dbp` at the flow's stroke volume (`fit_subject`).
    The pulse-pressure amplification to P2 is the tree's (`FittedSubject.ppa`), not a
    parameter.

    Parameters
    ----------
    heart_rate_bpm : float
        Mean heart rate, bpm, 30-200.
    sbp, dbp : float
        Aortic-root systolic / diastolic pressure targets, Pa.
    flow : EjectionFlow
        The ejection: stroke volume and shape.
    arteries : ArterialParams
        Subject-level changes of the baseline tree (PWV, gradient, size, beds). Default: the
        baseline at an aortic PWV of 8 m/s (a middle-aged adult).
    """

    heart_rate_bpm: float = 70.0
    sbp: float = mmhg_to_pa(120.0)
    dbp: float = mmhg_to_pa(70.0)
    flow: EjectionFlow = field(default_factory=EjectionFlow)
    arteries: ArterialParams = field(default_factory=lambda: ArterialParams(aortic_pwv=8.0))

    def __post_init__(self) -> None:
        _check_range('heart_rate_bpm', self.heart_rate_bpm, 30.0, 200.0, ' bpm')
        if self.sbp - self.dbp < _MIN_PULSE:
            raise ValueError(
                f'sbp {pa_to_mmhg(self.sbp):.1f} mmHg must exceed dbp '
                f'{pa_to_mmhg(self.dbp):.1f} mmHg by at least '
                f'{pa_to_mmhg(_MIN_PULSE):.0f} mmHg'
            )
        if self.dbp <= OUTFLOW_PRESSURE:
            raise ValueError(
                f"dbp {pa_to_mmhg(self.dbp):.1f} mmHg must exceed the beds' "
                f'outflow pressure {pa_to_mmhg(OUTFLOW_PRESSURE):.1f} mmHg'
            )


@dataclass(frozen=True, eq=False)
class FittedSubject:
    """A subject with its stroke volume, resistance and distal reflection fitted.

    Attributes
    ----------
    subject : Subject
        With ``arteries.resistance_scale`` and ``compliance_scale`` (and possibly
        ``flow.stroke_volume``) set by `fit_subject`.
    steady_p0, steady_p2 : ndarray
        One steady beat of P0 and of P2 at 512 samples per beat, Pa.
    residual : float
        Largest miss of SBP and DBP over the targets, Pa.
    """

    subject: Subject
    steady_p0: np.ndarray
    steady_p2: np.ndarray
    residual: float

    @property
    def ppa(self) -> float:
        """Pulse-pressure amplification root -> iliac bifurcation of the steady beat."""
        return float(np.ptp(self.steady_p2) / np.ptp(self.steady_p0))


def _steady_beat(subject: Subject, n: int = 512) -> tuple[np.ndarray, np.ndarray, float]:
    """(P0, P2) of the steady periodic beat at the mean heart rate, and its sample rate."""
    period = 60.0 / subject.heart_rate_bpm
    fs = n / period
    t = np.arange(n) / fs
    q = ejection_flow(t, np.array([0.0, period]), subject.flow)
    tree = ArterialTree(subject.arteries)
    p0 = periodic_root_pressure(q, fs, tree)
    p2 = propagate_periodic(p0, fs, tree, ('iliac_bifurcation',))[0]
    return p0, p2, fs


def fit_subject(subject: Subject) -> FittedSubject:
    """Set peripheral resistance and compliance to the targets.

    The steady beat of P0 (periodic flow at the mean heart rate through the tree) must peak
    at ``subject.sbp`` with its minimum at ``subject.dbp``: two equations, solved for the
    peripheral resistance and the beds' compliance (`ArterialParams.resistance_scale`,
    `compliance_scale`, 0.2-5 and 0.1-5) by least squares at the subject's stroke volume
    (the mean pressure is cardiac output x resistance above the outflow pressure; the pulse
    pressure grows with the stroke volume over the compliance). When the arteries' own
    compliance leaves too little to the beds (a compliant tree and a large pulse pressure),
    the stroke volume is fitted too (within 40-120 ml), as near the subject's as the targets
    allow: the `FittedSubject` holds the volume used.

    Raises
    ------
    ValueError
        If a target cannot be reached within those bounds by 0.5 mmHg: the message names
        it and what the tree reached.
    """
    fitted = _fit_levels(subject)
    p0, p2, _ = _steady_beat(fitted)
    miss = max(abs(p0.max() - subject.sbp), abs(p0.min() - subject.dbp))
    if miss > mmhg_to_pa(0.5):
        raise ValueError(
            f'cannot reach {pa_to_mmhg(subject.sbp):.0f}/{pa_to_mmhg(subject.dbp):.0f} mmHg at '
            f'the aortic root with this tree (got {pa_to_mmhg(p0.max()):.1f}/'
            f'{pa_to_mmhg(p0.min()):.1f} mmHg at stroke volume '
            f'{fitted.flow.stroke_volume * 1e6:.0f} ml, resistance x'
            f'{fitted.arteries.resistance_scale:.2f}, compliance x'
            f'{fitted.arteries.compliance_scale:.2f}): change the pressures, the stroke '
            'volume or the PWV'
        )
    return FittedSubject(fitted, p0, p2, float(miss))


def _fit_levels(subject: Subject) -> Subject:
    """Resistance and bed compliance for SBP / DBP; if they cannot reach them, the stroke
    volume too (40-120 ml, kept as near the subject's as the targets allow)."""
    target = np.array([subject.sbp, subject.dbp])
    sv0 = subject.flow.stroke_volume

    def make(x: np.ndarray) -> Subject:
        sv = float(np.exp(x[2])) if x.size > 2 else sv0
        return dataclasses.replace(
            subject,
            flow=dataclasses.replace(subject.flow, stroke_volume=sv),
            arteries=subject.arteries.replace(
                resistance_scale=float(np.exp(x[0])), compliance_scale=float(np.exp(x[1]))
            ),
        )

    def levels(x: np.ndarray) -> np.ndarray:
        p0, _, _ = _steady_beat(make(x), n=256)
        return (np.array([p0.max(), p0.min()]) - target) / mmhg_to_pa(1.0)

    x0 = np.log([subject.arteries.resistance_scale, subject.arteries.compliance_scale])
    lo, hi = np.log([0.2, 0.1]), np.log([5.0, 5.0])
    res = optimize.least_squares(levels, x0, bounds=(lo, hi), xtol=1e-10, ftol=1e-10)
    if np.max(np.abs(res.fun)) <= 0.25:
        return make(res.x)

    def with_volume(x: np.ndarray) -> np.ndarray:  # 10 % off the volume costs 0.2 mmHg
        return np.append(levels(x), 2.0 * (x[2] - math.log(sv0)))

    x1 = np.append(res.x, math.log(float(np.clip(sv0, *_SV_RANGE))))
    res = optimize.least_squares(
        with_volume,
        x1,
        bounds=(np.append(lo, math.log(_SV_RANGE[0])), np.append(hi, math.log(_SV_RANGE[1]))),
        xtol=1e-10,
        ftol=1e-10,
    )
    return make(res.x)


def _solve_distal(miss: Callable[[float], float], k0: float) -> float | None:
    """The `ArterialParams.distal_reflection` nearest to `k0` (in log) where `miss` is 0.

    PPA is not monotonic in the lower body's impedance over its whole range, so the range
    is scanned on a log grid (13 points and `k0`) and the sign change nearest `k0` refined by
    Brent's method. None if `miss` has no sign change in the range.
    """
    lo, hi = _DISTAL_RANGE
    grid = np.unique(np.clip(np.append(np.geomspace(lo, hi, 13), k0), lo, hi))
    values = np.array([miss(float(k)) for k in grid])
    best = None
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:]):
        if fa == 0.0:
            root = float(a)
        elif fa * fb < 0:
            root = float(
                np.exp(
                    optimize.brentq(
                        lambda x: miss(float(np.clip(np.exp(x), lo, hi))),
                        np.log(a),
                        np.log(b),
                        xtol=1e-6,
                    )
                )
            )
        else:
            continue
        if best is None or abs(np.log(root / k0)) < abs(np.log(best / k0)):
            best = root
    if best is None and values[-1] == 0.0:
        best = float(grid[-1])
    return None if best is None else float(np.clip(best, lo, hi))


_LEAD_IN = 12.0  # s of beats before the record: the tree reaches its steady state
_DISTAL_RANGE = (0.35, 5.0)  # ArterialParams.distal_reflection bounds
_SV_RANGE = (40e-6, 120e-6)  # m^3: physiological resting stroke volumes a fit may use


def simulate(
    subject: Subject | FittedSubject,
    fs: float,
    duration: float,
    *,
    variability: Variability | None = None,
    rng: RngLike = None,
    first_onset: float = 0.0,
    start_time: float = 0.0,
) -> AorticWaves:
    """Ejection flow -> P0 -> P1, P2 for a subject, with exact beat onsets.

    1. `fit_subject` (unless given a `FittedSubject`): resistance, compliance (and distal
       reflection) for the subject's targets.
    2. `beat_schedule` draws the beats (onsets, per-beat systolic / diastolic draws) from
       ``start_time - 12 s``; each beat's stroke volume is scaled by its drawn pulse pressure
       over the mean one, so SBP varies beat to beat and DBP follows from the tree (the drawn
       DBP itself is not imposed).
    3. P0 = `root_pressure` of the flow; P1, P2 = `PressurePropagator` of P0 (the same filter
       as for imported P0); the 12 s lead-in is cut.

    The beat onsets are the ejection onsets: the foot of P0 (its end-diastolic minimum,
    where the upstroke starts). The beats at and after `first_onset` do not depend on the
    lead-in. Runs that differ only in the tree share the beat schedule.

    Parameters
    ----------
    subject : Subject or FittedSubject
    fs : float
        Sample rate, Hz, 100-10 000.
    duration : float
        Length, s.
    variability, rng, first_onset, start_time
        As in `generate_p0`.

    Returns
    -------
    AorticWaves
        With exact `onset_times`, the wave-front `delays` to the arch and the iliac
        bifurcation (sum of segment transit times) and the fitted `arteries`.
    """
    _check_fs(fs)
    fitted = subject if isinstance(subject, FittedSubject) else fit_subject(subject)
    subj = fitted.subject
    n = _n_samples(fs, duration)
    n_lead = int(math.ceil(_LEAD_IN * fs))
    t = start_time + np.arange(-n_lead, n) / fs
    schedule = beat_schedule(
        t[0],
        t[-1],
        heart_rate_bpm=subj.heart_rate_bpm,
        sbp=subj.sbp,
        dbp=subj.dbp,
        variability=variability,
        rng=rng,
        first_onset=first_onset,
    )
    pulse = (schedule.sbp - schedule.foot_pressure[:-1]) / (subj.sbp - subj.dbp)
    q = ejection_flow(t, schedule.onset_times, subj.flow, volume_scale=pulse)
    tree = ArterialTree(subj.arteries)
    p0 = root_pressure(q, fs, tree)
    p1, p2 = PressurePropagator(fs, tree).process(p0)
    on = schedule.onset_times
    inside = on[(on >= start_time) & (on < start_time + n / fs)]
    return AorticWaves(
        fs=fs,
        p0=p0[n_lead:],
        p1=p1[n_lead:],
        p2=p2[n_lead:],
        start_time=start_time,
        onset_times=inside,
        delays=tree.aortic_delays,
        arteries=subj.arteries,
    )


# ============================================================================================
# Delays and perturbations
# ============================================================================================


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


def estimate_delay(
    reference: np.ndarray,
    delayed: np.ndarray,
    fs: float,
    *,
    max_delay: float = 0.3,
    periodic: bool = False,
) -> float:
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
        raise ValueError(
            f'signals of {a.size} samples are too short to search delays up to '
            f'{max_delay:g} s: need >= {max(8, 4 * margin)} samples'
        )
    inner = slice(margin, a.size - margin)
    ref = a[inner] - a[inner].mean()

    def neg_corr(lag: float) -> float:  # -correlation coefficient at a lag (samples)
        seg = fractional_delay(b, -lag, periodic=periodic)[inner]
        seg = seg - seg.mean()
        return -float(ref @ seg / math.sqrt((ref @ ref) * (seg @ seg)))

    m = a.size if periodic else 2 * a.size
    xc = np.fft.irfft(np.fft.rfft(b - b.mean(), m) * np.conj(np.fft.rfft(a - a.mean(), m)), m)
    lags = np.fft.fftfreq(m, 1.0 / m)  # 0, 1, ..., -1 in samples
    allowed = np.abs(lags) <= max_delay * fs
    k0 = lags[allowed][np.argmax(xc[allowed])]
    best = optimize.minimize_scalar(
        neg_corr, bounds=(k0 - 1.0, k0 + 1.0), method='bounded', options={'xatol': 1e-5}
    )
    return float(best.x) / fs


def _propagate_waves(waves: AorticWaves, arteries: ArterialParams) -> tuple[np.ndarray, ...]:
    if waves.periodic:
        return tuple(propagate_periodic(waves.p0, waves.fs, arteries))
    return tuple(PressurePropagator(waves.fs, arteries).process(waves.p0))


def _pulse(p: np.ndarray, waves: AorticWaves) -> float:
    """Mean beat pulse pressure (max - min per beat; the whole signal if periodic), Pa."""
    if waves.periodic or waves.onset_times is None or waves.onset_times.size < 2:
        return float(np.ptp(p))
    idx = waves.onset_indices
    idx = idx[(idx >= 0) & (idx < p.size)]
    return float(np.mean([np.ptp(p[a:b]) for a, b in zip(idx[:-1], idx[1:]) if b > a + 1]))


def perturb(waves: AorticWaves, *, pwv_change: float = 0.0, ppa_change: float = 0.0) -> AorticWaves:
    """The paper's PWV / PPA perturbations (Fig. 5), as changes of the arterial tree.

    P0 is kept; P1 and P2 are propagated again from it through the changed tree (so P0 is
    never changed, P1 barely -- through the reflections that return to the arch):

    * PWV x (1 + `pwv_change`): every aortic segment's Young's modulus x (1 + pwv_change)^2,
      so every aortic wave speed, and the aortic PWV, x (1 + pwv_change) and the wave-front
      delays to the arch and the bifurcation / (1 + pwv_change) (exactly for the
      Moens-Korteweg speeds; foot-to-foot delays within a few % of that);
    * PPA x (1 + `ppa_change`): `ArterialParams.distal_reflection` (the impedance of the
      lower body, 0.35-5 x) found so that ``PP(P2) / PP(P0)`` is (1 + `ppa_change`) times
      that of the tree after the PWV change. A stiff aorta cannot go far (`ppa_reach`);
      a change out of reach raises ``ValueError`` naming the reach.

    Parameters
    ----------
    waves : AorticWaves
        With `arteries` (generated waves, or representative waves of generated subjects).
    pwv_change, ppa_change : float
        Fractional changes (0.2 = +20 %), each in (-0.5, 1).

    Returns
    -------
    AorticWaves
        New P1, P2, `arteries` and `delays`. With both changes 0 it is the waves propagated
        again through their own tree (for a representative beat: through the cohort's mean
        tree, see `representative_waves`). A multi-beat record is propagated from rest at its
        first sample: its first ~1 s is a warm-up (one periodic beat has none).
    """
    if not (-0.5 < pwv_change < 1.0 and -0.5 < ppa_change < 1.0):
        raise ValueError(
            f'pwv_change ({pwv_change:g}) and ppa_change ({ppa_change:g}) must '
            'be in (-0.5, 1) (fractions: 0.2 means +20 %)'
        )
    if waves.arteries is None:
        raise ValueError(
            'these waves carry no arterial tree (measured three-site waves?): '
            'perturb needs waves made by simulate / import of one site, or '
            'waves.replace(arteries=ArterialParams(...))'
        )
    params = waves.arteries
    if pwv_change != 0.0:
        params = params.replace(aortic_pwv=ArterialTree(params).aortic_pwv * (1.0 + pwv_change))
    p1, p2 = _propagate_waves(waves, params)
    if ppa_change != 0.0:
        pp0 = _pulse(waves.p0, waves)
        nominal = _pulse(p2, waves) / pp0
        target = (1.0 + ppa_change) * nominal

        def miss(k: float) -> float:
            trial = params.replace(distal_reflection=k)
            return _pulse(_propagate_waves(waves, trial)[1], waves) / pp0 - target

        k = _solve_distal(miss, params.distal_reflection)
        if k is None:
            lo, hi = ppa_reach(waves.replace(arteries=params))
            raise ValueError(
                f'PPA {ppa_change:+.0%} is out of reach of this tree: its lower-body '
                f'impedance x{_DISTAL_RANGE[0]:g}-{_DISTAL_RANGE[1]:g} moves '
                f'PP(P2)/PP(P0) = {nominal:.3f} only by {lo:+.1%} to {hi:+.1%} '
                '(see ppa_reach)'
            )
        params = params.replace(distal_reflection=k)
        p1, p2 = _propagate_waves(waves, params)
    return waves.replace(p1=p1, p2=p2, arteries=params, delays=ArterialTree(params).aortic_delays)


def ppa_reach(waves: AorticWaves, *, pwv_change: float = 0.0) -> tuple[float, float]:
    """The PPA changes `perturb` can make on these waves: (lowest, highest) fraction.

    The extremes of the pulse-pressure amplification P2 / P0 over
    `ArterialParams.distal_reflection` (0.35-5, a 13-point log grid), relative to the waves'
    own tree (after a `pwv_change`). A stiff aorta's amplification is bounded by its
    wavelength: at an aortic PWV of ~10 m/s the reach is about -2 % to +9 %, short of the
    paper's +-20 %.
    """
    if waves.arteries is None:
        raise ValueError('these waves carry no arterial tree: see perturb')
    base = perturb(waves, pwv_change=pwv_change) if pwv_change else waves
    params = base.arteries
    pp0 = _pulse(waves.p0, waves)
    nominal = _pulse(_propagate_waves(waves, params)[1], waves) / pp0
    ends = [
        _pulse(_propagate_waves(waves, params.replace(distal_reflection=float(k)))[1], waves)
        / pp0
        / nominal
        - 1.0
        for k in np.clip(np.geomspace(*_DISTAL_RANGE, 13), *_DISTAL_RANGE)
    ]
    return float(min(ends)), float(max(ends))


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
        return stats.truncnorm.rvs(a, b, loc=self.mean, scale=self.sd, size=size, random_state=rng)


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
    aortic_pwv : Spread (m/s)
        Root-to-bifurcation PWV (`ArterialParams.aortic_pwv`).
    abdominal_gradient : Spread (ratio)
        Abdominal / thoracic PWV (`ArterialParams.abdominal_gradient`).
    length_scale : Spread (ratio)
        Body size: arch and outlet distances (0.119 m, 0.464 m at 1).
    distal_reflection : Spread (ratio)
        Impedance of the lower body (`ArterialParams.distal_reflection`); the pulse-pressure
        amplification PP(P2) / PP(P0) follows from it, the PWV and the rest of the tree.
    peak_flow_time : Spread (s)
    stroke_volume : Spread (m^3)
    min_pulse_pressure : float (Pa)
    """

    name: str
    heart_rate_bpm: Spread
    sbp: Spread
    dbp: Spread
    aortic_pwv: Spread
    abdominal_gradient: Spread
    length_scale: Spread
    distal_reflection: Spread
    peak_flow_time: Spread
    stroke_volume: Spread
    min_pulse_pressure: float = mmhg_to_pa(20.0)


OLDER_CARDIAC_SURGERY = CohortSpec(
    name="older cardiac-surgery patients (like the paper's Data 1: N=20, 64 +- 9 y)",
    heart_rate_bpm=Spread(72.0, 10.0, 50.0, 100.0),
    sbp=_mmhg_spread(118.0, 15.0, 95.0, 160.0),
    dbp=_mmhg_spread(64.0, 8.0, 50.0, 85.0),
    aortic_pwv=Spread(9.5, 2.0, 6.0, 15.0),
    abdominal_gradient=Spread(1.0, 0.1, 0.8, 1.25),
    length_scale=Spread(1.05, 0.06, 0.9, 1.2),
    distal_reflection=Spread(1.0, 0.3, 0.5, 2.0),
    peak_flow_time=Spread(0.085, 0.012, 0.06, 0.12),
    stroke_volume=Spread(65e-6, 10e-6, 45e-6, 90e-6),
)
"""Older, cardiovascular-disease population, anaesthetised for cardiac surgery.

* HR 72 +- 10 bpm (50-100) and aortic BP 118 +- 15 / 64 +- 8 mmHg (SBP 95-160, DBP 50-85):
  typical pre-bypass haemodynamics under general anaesthesia.
* Aortic PWV 9.5 +- 2.0 m/s (6-15): 8-11 m/s at 60-69 y, more with hypertension (Reference
  Values for Arterial Stiffness' Collaboration, Eur Heart J 31:2338, 2010); the thoracic
  aorta stiffens most with age, so the abdominal / thoracic PWV ratio falls toward 1
  (1.0 +- 0.1; Hickson et al., J Am Coll Cardiol Img 3:1247, 2010).
* Body size 1.05 +- 0.06 of the PWDB's 25-year-old (aorta lengthens with age, ~+10 %
  from 20 to 70 y: Sugawara et al., J Hum Hypertens 22:652, 2008; height ~ +-5 %): arch and
  outlet distances vary across subjects, independently of the PWV, so P1 and P2 delays are
  not collinear.
* Lower-body impedance x1.0 +- 0.3 (0.5-2). The pulse-pressure amplification root ->
  bifurcation is not drawn: it follows from the tree (about 1.1-1.3 at these PWVs;
  aorto-iliac amplification falls with age, McEniery et al., J Am Coll Cardiol 46:1753,
  2005). The paper (Discussion) supposes its older Data 1 had *larger* PPA than its young
  Data 2; the physics here agrees with the literature instead.
* Peak aortic flow 85 +- 12 ms after onset (the PWDB's 79 ms at 25 y, later with age);
  stroke volume 65 +- 10 ml (45-90; cardiac output ~4.7 L/min under anaesthesia). The
  peripheral resistance and compliance are then fitted per subject to its SBP / DBP
  (`fit_subject`).
"""

YOUNG_HEALTHY = CohortSpec(
    name="young healthy adults (like the paper's Data 2: N=10, 24 +- 2.3 y)",
    heart_rate_bpm=Spread(68.0, 9.0, 50.0, 95.0),
    sbp=_mmhg_spread(105.0, 9.0, 90.0, 130.0),
    dbp=_mmhg_spread(68.0, 7.0, 55.0, 85.0),
    aortic_pwv=Spread(6.0, 0.8, 4.5, 8.0),
    abdominal_gradient=Spread(1.15, 0.1, 0.9, 1.4),
    length_scale=Spread(0.97, 0.05, 0.85, 1.1),
    distal_reflection=Spread(1.0, 0.3, 0.5, 2.0),
    peak_flow_time=Spread(0.079, 0.01, 0.06, 0.1),
    stroke_volume=Spread(75e-6, 10e-6, 55e-6, 100e-6),
)
"""Young healthy adults standing at rest.

* HR 68 +- 9 bpm (50-95); central (aortic) BP 105 +- 9 / 68 +- 7 mmHg (central SBP is
  ~10-15 mmHg below brachial in the young).
* PWV 6.0 +- 0.8 m/s (4.5-8): about 6 m/s under 30 y (Reference Values Collaboration 2010),
  rising along the aorta (abdominal / thoracic 1.15 +- 0.1).
* Lower-body impedance x1.0 +- 0.3; PPA follows (about 1.3-1.4: large in the young,
  McEniery et al. 2005).
* Body size 0.97 +- 0.05 (the paper's Data 2: 165 +- 10 cm, 4 men and 6 women); stroke
  volume 75 +- 10 ml standing.
"""


def generate_cohort(
    n: int = 20, spec: CohortSpec = OLDER_CARDIAC_SURGERY, rng: RngLike = None
) -> tuple[FittedSubject, ...]:
    """N subjects drawn independently from a population spread, each fitted.

    Every parameter is drawn from its `Spread` (truncated normal); SBP/DBP pairs whose
    pulse pressure is below ``spec.min_pulse_pressure`` are redrawn, and so is a subject
    whose targets the tree cannot reach at a resting stroke volume of 40-120 ml
    (`fit_subject` raises: a large pulse pressure drawn with a compliant aorta; at most 20
    redraws). The redraws favour stiffer aortas: 50 older subjects (seed 5) have a mean PWV
    of 10.2 m/s against the 9.5 m/s of the spread.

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
    tuple of FittedSubject
    """
    if n < 1:
        raise ValueError(f'n must be >= 1, got {n}')
    gen = _rng(rng)
    out: list[FittedSubject] = []
    failures = 0
    while len(out) < n:
        hr = float(spec.heart_rate_bpm.sample(gen, 1)[0])
        for _ in range(1000):
            sbp, dbp = float(spec.sbp.sample(gen, 1)[0]), float(spec.dbp.sample(gen, 1)[0])
            if sbp - dbp >= spec.min_pulse_pressure:
                break
        else:
            raise ValueError(
                f'{spec.name}: cannot draw SBP/DBP pairs with pulse pressure >= '
                f'{pa_to_mmhg(spec.min_pulse_pressure):.0f} mmHg'
            )
        draw = {
            name: float(getattr(spec, name).sample(gen, 1)[0])
            for name in (
                'aortic_pwv',
                'abdominal_gradient',
                'length_scale',
                'distal_reflection',
                'peak_flow_time',
                'stroke_volume',
            )
        }
        subject = Subject(
            heart_rate_bpm=hr,
            sbp=sbp,
            dbp=dbp,
            flow=EjectionFlow(
                peak_flow_time=draw['peak_flow_time'], stroke_volume=draw['stroke_volume']
            ),
            arteries=ArterialParams(
                aortic_pwv=draw['aortic_pwv'],
                abdominal_gradient=draw['abdominal_gradient'],
                length_scale=draw['length_scale'],
                distal_reflection=draw['distal_reflection'],
            ),
        )
        try:
            out.append(fit_subject(subject))
        except ValueError:
            failures += 1
            if failures > 20:
                raise
    return tuple(out)


def mean_arteries(params: Sequence[ArterialParams]) -> ArterialParams:
    """Field-wise mean of subjects' trees (``aortic_pwv`` None counts as the baseline's)."""
    if not params:
        raise ValueError('no ArterialParams to average')
    values = {}
    for f in dataclasses.fields(ArterialParams):
        xs = [
            getattr(p, f.name) if getattr(p, f.name) is not None else ArterialTree(p).aortic_pwv
            for p in params
        ]
        values[f.name] = float(np.mean(xs))
    return ArterialParams(**values)


# ============================================================================================
# Representative waves and standardisation
# ============================================================================================


def _beat_windows(waves: AorticWaves) -> tuple[np.ndarray, np.ndarray]:
    """Whole beats of one recording: (onsets of each beat, periods), s, shape (n_beats,)."""
    if waves.periodic:
        return np.array([waves.start_time]), np.array([waves.duration])
    if waves.onset_times is None:
        raise ValueError(
            'the waves have no onset_times: detect the beat onsets first and '
            'pass them with waves.replace(onset_times=...)'
        )
    t = waves.time
    on = waves.onset_times[(waves.onset_times >= t[0]) & (waves.onset_times <= t[-1])]
    if on.size < 2:
        raise ValueError(f'need >= 2 onsets inside the signal for one whole beat, got {on.size}')
    return on[:-1], np.diff(on)


def _beats(waves: AorticWaves, n_out: int) -> np.ndarray:
    """Beats of one recording resampled to `n_out` samples each, shape (n_beats, 3, n_out)
    for (p0, p1, p2): a cubic spline of the samples, evaluated on each beat's own grid."""
    data = np.stack([waves.p0, waves.p1, waves.p2])
    t = waves.time
    if waves.periodic:  # close the period so the spline wraps smoothly
        t = np.append(t, t[0] + waves.duration)
        spline = interpolate.CubicSpline(
            t, np.concatenate([data, data[:, :1]], axis=1), axis=1, bc_type='periodic'
        )
    else:
        spline = interpolate.CubicSpline(t, data, axis=1)
    onsets, periods = _beat_windows(waves)
    grid = onsets[:, None] + periods[:, None] * (np.arange(n_out) / n_out)[None, :]
    return np.moveaxis(spline(grid), 0, 1)


def representative_waves(
    recordings: AorticWaves | Sequence[AorticWaves], *, n_samples: int | None = None
) -> AorticWaves:
    """Onset-aligned ensemble average: one representative (periodic) beat of P0, P1, P2.

    Every beat (from one P0 foot to the next, the same window for all three sites) is
    resampled to `n_samples` points spanning its own period (time-normalised: cubic spline
    of the samples) and the beats are averaged, first within each recording, then over
    recordings with equal weight per recording (the paper's group average over subjects).
    The result's period is the mean of the recordings' mean periods and its sample rate is
    ``n_samples / period``. Time normalisation scales each beat's P0 -> P1 / P2 delays by
    ``period / beat period``; the result's `delays` are the mean of the inputs' delays so
    scaled (None if any input has none), and its `arteries` the field-wise mean of the
    inputs' trees (`mean_arteries`; None if any has none): the tree `perturb` changes.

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
    delays = [
        np.asarray(rec.delays) / per for rec, per in zip(recs, periods) if rec.delays is not None
    ]  # as fractions of a beat
    avg = np.mean(means, axis=0)
    rep_delays = (
        tuple(float(d) for d in np.mean(delays, axis=0) * period)
        if len(delays) == len(recs)
        else None
    )
    arteries = (
        mean_arteries([rec.arteries for rec in recs])
        if all(rec.arteries is not None for rec in recs)
        else None
    )
    return AorticWaves(
        fs=n_out / period,
        p0=avg[0],
        p1=avg[1],
        p2=avg[2],
        start_time=0.0,
        onset_times=np.array([0.0]),
        delays=rep_delays,
        periodic=True,
        arteries=arteries,
    )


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
        return waves.replace(
            **{site: self.gain * getattr(waves, site) + self.offset for site in ('p0', 'p1', 'p2')}
        )


def fit_standardisation(
    reference: AorticWaves, *, target_mean: float, target_diastolic: float, site: str = 'p0'
) -> Standardisation:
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
        raise ValueError(
            'reference must be the group-average representative beat '
            '(representative_waves(...)), not a multi-beat recording'
        )
    if site not in ('p0', 'p1', 'p2'):
        raise ValueError(f"site must be 'p0', 'p1' or 'p2', got {site!r}")
    if target_mean <= target_diastolic:
        raise ValueError(
            f'target_mean ({pa_to_mmhg(target_mean):.1f} mmHg) must exceed '
            f'target_diastolic ({pa_to_mmhg(target_diastolic):.1f} mmHg)'
        )
    p = getattr(reference, site)
    mean, dia = float(p.mean()), float(p.min())
    gain = (target_mean - target_diastolic) / (mean - dia)
    return Standardisation(gain=gain, offset=target_diastolic - gain * dia)
