"""A parametric aortic-root pressure wave with exact beat feet.

`BeatShape` is the shape of one beat (upstroke, late-systolic fall, dicrotic notch and
rebound, exponential Windkessel diastole), `evaluate_p0` the wave of a beat schedule
(`bcg_nodes.core.schedule`) at any times, `generate_p0` a sampled multi-beat wave
(`GeneratedP0`) with its exact onsets: for onset-detector tests and for users who want a
root pressure of a given shape. Unlike the simulated subjects (`bcg_nodes.core.subject`),
no arterial tree is involved. The default ejection time is Weissler's
(`ejection_duration_weissler`; Weissler et al., Circulation 1968).

Conventions: pressures in Pa, times in s, heart rates in beats per minute (``..._bpm``).
Sample ``n`` of a signal is at time ``start_time + n / fs``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bcg_nodes.core.checks import RngLike, frozen_array, in_ranges
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.schedule import BeatSchedule, Variability, beat_schedule, sample_count
from bcg_nodes.core.units import pa_to_mmhg

__all__ = [
    'BeatShape',
    'GeneratedP0',
    'ejection_duration_weissler',
    'evaluate_p0',
    'generate_p0',
]

_MIN_DIASTOLE = 0.05  # s: shortest diastolic decay a beat may keep

# BeatShape's allowed values and their units
_RANGES: dict[str, tuple[float, float]] = {
    'foot_to_peak': (0.06, 0.15),
    'ejection_duration': (0.1, 0.5),
    'notch_level': (0.2, 0.8),
    'notch_depth': (0.02, 0.25),
    'rebound_duration': (0.01, 0.1),
    'decline_exponent': (1.0, 4.0),
    'upstroke_exponent': (1.0, 2.0),
    'diastolic_tau': (0.3, 5.0),
}
_UNITS: dict[str, str] = {
    'foot_to_peak': 's',
    'ejection_duration': 's',
    'rebound_duration': 's',
    'diastolic_tau': 's',
}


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
        ranges = dict(_RANGES)
        if self.ejection_duration is None:
            del ranges['ejection_duration']
        in_ranges(self, ranges, _UNITS)
        if self.ejection_duration is not None and (
            self.ejection_duration <= self.foot_to_peak + 0.02
        ):
            raise ParameterError(
                f'ejection_duration {self.ejection_duration:g} s must exceed foot_to_peak '
                f'{self.foot_to_peak:g} s by at least 0.02 s'
            )
        if self.notch_level + self.notch_depth > 0.9:
            raise ParameterError(
                f'notch_level + notch_depth = '
                f'{self.notch_level + self.notch_depth:g} must be <= 0.9 so the '
                'dicrotic wave stays below the systolic peak'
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
        raise ParameterError(
            f'beat {k} (t = {schedule.onset_times[k]:.3f} s, {schedule.heart_rate_bpm[k]:.0f} '
            f'bpm, period {period[k]:.3f} s) cannot hold the shape: foot_to_peak '
            f'{shape.foot_to_peak:g} s, ejection {ejection[k]:.3f} s, rebound '
            f'{shape.rebound_duration:g} s and >= {_MIN_DIASTOLE:g} s of diastole; lower the '
            'heart rate or shorten ejection_duration / foot_to_peak'
        )
    bad = np.flatnonzero(rebound - d1 < 0.05 * pp)
    if bad.size:
        k = bad[0]
        raise ParameterError(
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
        raise InputError(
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
        object.__setattr__(self, 'p0', frozen_array(self.p0, 'p0'))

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
    n = sample_count(fs, duration)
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
