"""Simulated subjects: ejection flow -> aortic-root pressure -> P1, P2 by the arterial tree.

The paper's measured waves are not public, so they are made by wave propagation through
the arterial tree (`bcg_nodes.core.arteries`, `bcg_nodes.core.propagation`). A `Subject`
has a heart rate, target aortic SBP / DBP, an ejection flow and a tree; `fit_subject` sets
the tree's peripheral resistance and compliance (and, if needed, the stroke volume) so that
its steady beat hits the targets (`FittedSubject`); `simulate` drives the tree with the
flow of a beat schedule (`bcg_nodes.core.schedule`), which makes P0 (with its reflected-wave
augmentation, dicrotic notch and Windkessel diastolic decay) and propagates it to P1 and P2
(`bcg_nodes.core.aortic_waves.AorticWaves`). The beat onsets (ejection onsets, the feet of
P0) are exact.

Conventions: pressures in Pa, times in s, heart rates in beats per minute (``..._bpm``),
volumes in m^3. Convert mmHg with `bcg_nodes.core.units`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import OUTFLOW_PRESSURE, ArterialParams, ArterialTree
from bcg_nodes.core.checks import RngLike
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.propagation import (
    EjectionFlow,
    PressurePropagator,
    ejection_flow,
    periodic_root_pressure,
    propagate_periodic,
    root_pressure,
)
from bcg_nodes.core.schedule import Variability, beat_schedule, check_levels, sample_count
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

__all__ = ['FittedSubject', 'Subject', 'fit_subject', 'simulate']

_LEAD_IN = 12.0  # s of beats before the record: the tree reaches its steady state
_SV_RANGE = (40e-6, 120e-6)  # m^3: physiological resting stroke volumes a fit may use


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
        check_levels(self.heart_rate_bpm, self.sbp, self.dbp)
        if self.dbp <= OUTFLOW_PRESSURE:
            raise ParameterError(
                f"dbp {pa_to_mmhg(self.dbp):.1f} mmHg must exceed the beds' "
                f'outflow pressure {pa_to_mmhg(OUTFLOW_PRESSURE):.1f} mmHg'
            )


@dataclass(frozen=True, eq=False)
class FittedSubject:
    """A subject with its peripheral resistance and compliance (possibly stroke volume) fitted.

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
        raise ParameterError(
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

    1. `fit_subject` (unless given a `FittedSubject`): resistance, compliance (and, if
       needed, stroke volume) for the subject's targets.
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
        As in `bcg_nodes.core.beat_shape.generate_p0`.

    Returns
    -------
    AorticWaves
        With exact `onset_times`, the wave-front `delays` to the arch and the iliac
        bifurcation (sum of segment transit times) and the fitted `arteries`.
    """
    n = sample_count(fs, duration)
    fitted = subject if isinstance(subject, FittedSubject) else fit_subject(subject)
    subj = fitted.subject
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
