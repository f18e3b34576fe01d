"""Cohorts of simulated subjects: population spreads and their draws.

A `CohortSpec` gives one truncated-normal `Spread` per subject parameter (heart rate,
aortic SBP / DBP, aortic PWV and its abdominal gradient, body size, lower-body impedance,
ejection timing and stroke volume); `generate_cohort` draws and fits the subjects
(`bcg_nodes.core.subject.fit_subject`). Two populations like the paper's:
`OLDER_CARDIAC_SURGERY` (its Data 1) and `YOUNG_HEALTHY` (its Data 2); the sources of their
spreads are in their docstrings (Reference Values for Arterial Stiffness' Collaboration
2010, Hickson et al. 2010, Sugawara et al. 2008, McEniery et al. 2005).

Conventions: each `Spread` is in its parameter's SI unit (pressures Pa, PWV m/s, times s,
volumes m^3; heart rate bpm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.checks import RngLike, generator
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.propagation import EjectionFlow
from bcg_nodes.core.subject import FittedSubject, Subject, fit_subject
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

__all__ = ['OLDER_CARDIAC_SURGERY', 'YOUNG_HEALTHY', 'CohortSpec', 'Spread', 'generate_cohort']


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
            raise ParameterError(f'need low <= mean <= high and sd >= 0, got {self}')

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
        raise ParameterError(f'n must be >= 1, got {n}')
    gen = generator(rng)
    out: list[FittedSubject] = []
    failures = 0
    while len(out) < n:
        hr = float(spec.heart_rate_bpm.sample(gen, 1)[0])
        for _ in range(1000):
            sbp, dbp = float(spec.sbp.sample(gen, 1)[0]), float(spec.dbp.sample(gen, 1)[0])
            if sbp - dbp >= spec.min_pulse_pressure:
                break
        else:
            raise ParameterError(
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
