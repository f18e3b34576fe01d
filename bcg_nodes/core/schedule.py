"""Beat schedules: when each beat of a generated pressure wave starts, and its pressures.

`beat_schedule` draws the beats covering a time span -- onsets, systolic and foot
(diastolic) pressures -- from mean levels and a `Variability` (beat-to-beat scatter and
respiratory modulation; short-term BP variability after Parati et al., Nat Rev Cardiol
2013). The same schedule drives the parametric root pressure (`bcg_nodes.core.beat_shape`)
and the ejections of simulated subjects (`bcg_nodes.core.subject`). `sample_count` is the
one check of the sample rate (`FS_RANGE`) and length of a generated wave.

Conventions: pressures in Pa, times in s, heart rates in beats per minute (``..._bpm``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bcg_nodes.core.checks import RngLike, frozen_array, generator, in_range, in_ranges
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

__all__ = [
    'FS_RANGE',
    'MIN_PULSE',
    'BeatSchedule',
    'Variability',
    'beat_schedule',
    'check_levels',
    'sample_count',
]

FS_RANGE: tuple[float, float] = (100.0, 10_000.0)
"""Sample rates (Hz) the generators accept."""

MIN_PULSE = mmhg_to_pa(10.0)
"""Smallest pulse pressure of a generated beat, Pa."""


def sample_count(fs: float, duration: float) -> int:
    """Samples of a generated wave: ``round(duration * fs)``, with fs within `FS_RANGE`.

    Raises
    ------
    ValueError
        If fs is outside `FS_RANGE` or the wave would have fewer than 2 samples.
    """
    in_range('fs', fs, *FS_RANGE, 'Hz')
    n = int(round(duration * fs))
    if n < 2:
        raise ParameterError(f'duration {duration:g} s at {fs:g} Hz gives {n} samples; need >= 2')
    return n


def check_levels(heart_rate_bpm: float, sbp: float, dbp: float) -> None:
    """Check mean levels of a schedule or subject: 30-200 bpm, SBP >= DBP + `MIN_PULSE`.

    Raises
    ------
    ValueError
        Naming the level that is not allowed.
    """
    in_range('heart_rate_bpm', heart_rate_bpm, 30.0, 200.0, 'bpm')
    if sbp - dbp < MIN_PULSE:
        raise ParameterError(
            f'sbp {pa_to_mmhg(sbp):.1f} mmHg must exceed dbp '
            f'{pa_to_mmhg(dbp):.1f} mmHg by at least '
            f'{pa_to_mmhg(MIN_PULSE):.0f} mmHg'
        )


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
                raise ParameterError(f'{name} must be >= 0, got {getattr(self, name):g}')
        in_ranges(self, {'resp_rate': (0.05, 1.0)}, {'resp_rate': 'Hz'})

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
            object.__setattr__(self, name, frozen_array(getattr(self, name), name))
        k = self.sbp.size
        if k < 1 or self.onset_times.size != k + 1 or self.foot_pressure.size != k + 1:
            raise InputError(
                f'a schedule of {k} beats needs {k + 1} onset_times and '
                f'foot_pressure values, got {self.onset_times.size} and '
                f'{self.foot_pressure.size}'
            )
        if np.any(np.diff(self.onset_times) <= 0):
            raise InputError('onset_times must increase strictly')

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
    check_levels(heart_rate_bpm, sbp, dbp)
    if t_stop < t_start:
        raise ParameterError(f't_stop {t_stop:g} s is before t_start {t_start:g} s')
    var = variability if variability is not None else Variability()
    forward, backward = generator(rng).spawn(2) if var.is_random else (None, None)

    def draw(t: float, gen: np.random.Generator | None) -> tuple[float, float, float]:
        z = gen.standard_normal(3) if gen is not None else np.zeros(3)
        resp = math.sin(2 * math.pi * var.resp_rate * t + var.resp_phase)
        hr = heart_rate_bpm + var.hr_sd_bpm * z[0] + var.resp_hr_bpm * resp
        s = sbp + var.sbp_sd * z[1] + var.resp_sbp * resp
        d = dbp + var.dbp_sd * z[2] + var.resp_dbp * resp
        if not 30.0 <= hr <= 200.0:
            raise ParameterError(
                f'beat at t = {t:.3f} s drew heart rate {hr:.1f} bpm, outside '
                '30-200 bpm: reduce the heart-rate variability'
            )
        if s - d < MIN_PULSE:
            raise ParameterError(
                f'beat at t = {t:.3f} s drew pulse pressure '
                f'{pa_to_mmhg(s - d):.1f} mmHg (< {pa_to_mmhg(MIN_PULSE):.0f}):'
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
