"""The arterial tree as a linear 1-D (transmission-line) model, in the frequency domain.

Each artery is a uniform elastic tube (a *segment*); segments join at junctions into a tree
rooted at the aortic valve, and every terminal segment ends in a three-element Windkessel
(the vascular bed beyond it). Per unit length a segment has (Womersley 1957; Westerhof et
al., J Biomech 2:121, 1969; the linear form of Alastruey et al., J Biomech 44:2250, 2011):

* longitudinal impedance ``Z'(w) = i w rho / (A (1 - F10(alpha)))`` with Womersley's
  ``F10(a) = 2 J1(i^1.5 a) / (i^1.5 a J0(i^1.5 a))`` and ``alpha = r sqrt(w rho / mu)``:
  inertia plus frequency-dependent viscous friction (Poiseuille at w -> 0);
* transverse admittance ``Y'(w) = i w C' (1 + i w tau / 3) / (1 + i w tau)``,
  ``C' = A / (rho c0^2)``: compliance with a viscoelastic wall, a standard linear solid
  whose dynamic modulus rises from E (w -> 0) to 3 E (w -> inf) with time constant
  ``tau = wall_tau`` (Kelvin-Voigt at low frequency: loss tangent ~ (2/3) w tau);
* ``c0^2 = (2/3) E h / (rho r)`` (thin wall, Poisson ratio 0.5, as in the Pulse Wave
  Database, Charlton et al., Am J Physiol Heart Circ Physiol 317:H1062, 2019).

so that ``gamma = sqrt(Z' Y')`` (propagation) and ``Zc = sqrt(Z' / Y')`` (characteristic
impedance). A segment of length ``l`` loaded by ``Z_L`` has the reflection coefficient
``G = (Z_L - Zc) / (Z_L + Zc)`` at its end, the input impedance
``Zc (1 + G e^{-2 gamma l}) / (1 - G e^{-2 gamma l})`` and, at distance ``s`` from its
start, ``P(s) / P(0) = (e^{-gamma s} + G e^{-gamma (2 l - s)}) / (1 + G e^{-2 gamma l})``:
forward and reflected waves. Junctions add the children's admittances. The root
(aortic valve) is driven either by a pressure ``P0`` or by the ejection flow ``Q0``.

Geometry and beds: the baseline (25-year-old) subject of the Pulse Wave Database
(Charlton et al. 2019; network of Mynard & Smolich, Ann Biomed Eng 43:1443, 2015): segment
lengths, radii, Young's moduli, wall thicknesses and Windkessel values of every artery on
the way from the aortic root to the iliac bifurcation and the legs, the arm arteries to the
hands and fingers, the visceral branches and the extracranial head arteries. Two loops of
that network are cut to keep a tree (`BASELINE_TREE` says how): the circle of Willis (the
intracranial beds become Windkessels at the ends of the internal carotid and vertebral
arteries) and the palmar arches. The aortic path: root -> arch (end of aortic arch II)
0.119 m -> iliac bifurcation 0.464 m.

Subject-level changes (`ArterialParams`) scale the baseline: aortic and peripheral
stiffness (PWV), a thoracic/abdominal PWV gradient, body size (path lengths), peripheral
resistance and compliance, and the impedance of the beds below the iliac bifurcation (the
distal reflection). Units SI: m, m^2, Pa, m^3/s, Pa s/m^3, m^3/Pa, s; frequencies in Hz.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

from bcg_nodes.core.checks import in_ranges
from bcg_nodes.core.errors import InputError, ParameterError

__all__ = [
    'BASELINE_TREE',
    'BLOOD_DENSITY',
    'BLOOD_VISCOSITY',
    'OUTFLOW_PRESSURE',
    'SITES',
    'ArterialParams',
    'ArterialTree',
    'Segment',
    'Site',
    'Windkessel',
]

BLOOD_DENSITY = 1060.0  # kg/m^3 (Pulse Wave Database)
BLOOD_VISCOSITY = 0.0025  # Pa s (Pulse Wave Database)
OUTFLOW_PRESSURE = 4426.3  # Pa (33.2 mmHg): the Windkessels' outflow pressure in the PWDB
WALL_TAU = 0.004  # s: wall viscoelastic time constant, see ArterialParams


@dataclass(frozen=True)
class Windkessel:
    """Three-element Windkessel ``Z(w) = R1 + R2 / (1 + i w R2 C)`` of a vascular bed.

    Parameters
    ----------
    r1, r2 : float
        Proximal (characteristic) and peripheral resistance, Pa s/m^3.
    c : float
        Bed compliance, m^3/Pa.
    """

    r1: float
    r2: float
    c: float

    def impedance(self, f: np.ndarray) -> np.ndarray:
        """``Z(2 pi f)``, Pa s/m^3, shape of `f` (Hz)."""
        w = 2 * np.pi * np.asarray(f, dtype=float)
        return self.r1 + self.r2 / (1.0 + 1j * w * self.r2 * self.c)


@dataclass(frozen=True)
class Segment:
    """One uniform arterial segment of the tree.

    Parameters
    ----------
    name : str
        Unique name (snake case).
    parent : str or None
        Name of the segment it branches from (None for the ascending aorta, the root).
    length, radius, wall : float
        Length, lumen radius and wall thickness, m.
    young_modulus : float
        E, Pa.
    bed : Windkessel or None
        Windkessel at the segment's end: required for a terminal segment; on a segment with
        children it is a lumped bed in parallel with them (a cut loop's beds).
    """

    name: str
    parent: str | None
    length: float
    radius: float
    wall: float
    young_modulus: float
    bed: Windkessel | None = None

    @property
    def area(self) -> float:
        """Lumen area, m^2."""
        return math.pi * self.radius**2

    @property
    def wave_speed(self) -> float:
        """Moens-Korteweg speed ``c0 = sqrt(2 E h / (3 rho r))``, m/s."""
        return math.sqrt(2.0 * self.young_modulus * self.wall / (3.0 * BLOOD_DENSITY * self.radius))

    @property
    def compliance(self) -> float:
        """Volume compliance of the whole segment ``A l / (rho c0^2)``, m^3/Pa."""
        return self.area * self.length / (BLOOD_DENSITY * self.wave_speed**2)


def _wk(r1: float, r2: float, c: float) -> Windkessel:
    return Windkessel(r1, r2, c)


# Baseline subject of the Pulse Wave Database (Charlton et al. 2019), as distributed with
# openBF (models/Charlton2019): name, parent, length m, radius m, wall m, E Pa, bed.
# Rounded to 3-4 significant figures. Loops cut (the rest is the PWDB's own tree):
# * circle of Willis: the intracranial beds (PWDB posterior / middle / anterior cerebral
#   and anterior choroidal Windkessels: 1/R = 1.396e-9 m^3/(Pa s), C = 1.63e-10 m^3/Pa in
#   all) are split 40 % to each internal carotid and 10 % to each vertebral artery (the
#   carotids carry ~3/4 of cerebral blood flow: Zarrinkoob et al., J Cereb Blood Flow
#   Metab 35:648, 2015), each end a Windkessel with R1 = its segment's Zc (matched);
# * palmar arches: the superficial palmar arch II and deep palmar arch II are left out,
#   so the radial artery feeds digital arteries III and IV, the ulnar artery I and II.
_ZC = -1.0  # placeholder: R1 = characteristic impedance of the segment (matched end)

_TABLE: tuple[tuple, ...] = (
    # --- aorta: root to the iliac bifurcation ----------------------------------------------
    ('ascending_aorta', None, 0.060, 0.018105, 0.0019598, 497465.0, None),
    ('aortic_arch_1', 'ascending_aorta', 0.020, 0.015799, 0.0017557, 484565.0, None),
    ('aortic_arch_2', 'aortic_arch_1', 0.039, 0.015187, 0.0016998, 481127.0, None),
    ('thoracic_aorta_1', 'aortic_arch_2', 0.052, 0.0128535, 0.0014802, 467601.0, None),
    ('thoracic_aorta_2', 'thoracic_aorta_1', 0.104, 0.0096755, 0.0011706, 445108.0, None),
    ('abdominal_aorta_1', 'thoracic_aorta_2', 0.053, 0.007471, 0.00095818, 419962.0, None),
    ('abdominal_aorta_2', 'abdominal_aorta_1', 0.010, 0.007226, 0.00093528, 416172.0, None),
    ('abdominal_aorta_3', 'abdominal_aorta_2', 0.010, 0.006981, 0.00091259, 412110.0, None),
    ('abdominal_aorta_4', 'abdominal_aorta_3', 0.106, 0.0066135, 0.00087899, 405460.0, None),
    ('abdominal_aorta_5', 'abdominal_aorta_4', 0.010, 0.0062465, 0.00084597, 398094.0, None),
    # --- legs -------------------------------------------------------------------------------
    *(
        row
        for side in ('left', 'right')
        for row in (
            (
                f'{side}_common_iliac',
                'abdominal_aorta_5',
                0.0585,
                0.004397,
                0.0006879,
                349264.0,
                None,
            ),
            (
                f'{side}_external_iliac',
                f'{side}_common_iliac',
                0.1445,
                0.003368,
                0.00060158,
                319281.0,
                None,
            ),
            (
                f'{side}_internal_iliac',
                f'{side}_common_iliac',
                0.050,
                0.003226,
                0.00058913,
                315963.0,
                _wk(1.953e8, 4.197e9, 7.897e-11),
            ),
            (
                f'{side}_femoral',
                f'{side}_external_iliac',
                0.4435,
                0.0026945,
                0.00053968,
                308270.0,
                None,
            ),
            (
                f'{side}_deep_femoral',
                f'{side}_external_iliac',
                0.1265,
                0.001682,
                0.00042002,
                339672.0,
                _wk(8.711e8, 2.445e9, 1.2775e-10),
            ),
            (
                f'{side}_posterior_tibial',
                f'{side}_femoral',
                0.3215,
                0.0018065,
                0.00043759,
                330384.0,
                _wk(7.335e8, 1.803e9, 1.664e-10),
            ),
            (
                f'{side}_anterior_tibial',
                f'{side}_femoral',
                0.3435,
                0.0015,
                0.00039227,
                357330.0,
                _wk(1.1496e9, 2.680e9, 1.122e-10),
            ),
        )
    ),
    # --- visceral branches and intercostals -------------------------------------------------
    (
        'intercostals',
        'thoracic_aorta_1',
        0.080,
        0.00147,
        0.00038744,
        360761.0,
        _wk(1.2075e9, 4.184e8, 3.8109e-10),
    ),
    ('celiac_1', 'thoracic_aorta_2', 0.020, 0.004654, 0.00070922, 357044.0, None),
    ('celiac_2', 'celiac_1', 0.010, 0.003674, 0.00062775, 327471.0, None),
    (
        'hepatic',
        'celiac_1',
        0.071,
        0.00346,
        0.00060954,
        321616.0,
        _wk(1.6824e8, 4.3644e9, 7.6269e-11),
    ),
    (
        'splenic',
        'celiac_2',
        0.066,
        0.002939,
        0.0005631,
        310676.0,
        _wk(2.390e8, 1.6457e9, 1.9545e-10),
    ),
    (
        'gastric',
        'celiac_2',
        0.063,
        0.002449,
        0.0005146,
        308605.0,
        _wk(3.5927e8, 2.1374e9, 1.4821e-10),
    ),
    (
        'superior_mesenteric',
        'abdominal_aorta_1',
        0.059,
        0.003674,
        0.00062775,
        327471.0,
        _wk(1.4828e8, 1.0326e9, 3.0955e-10),
    ),
    (
        'left_renal',
        'abdominal_aorta_2',
        0.032,
        0.003184,
        0.0005854,
        315059.0,
        _wk(2.0089e8, 6.0673e8, 4.9296e-10),
    ),
    (
        'right_renal',
        'abdominal_aorta_3',
        0.032,
        0.003184,
        0.0005854,
        315059.0,
        _wk(2.0089e8, 6.0673e8, 4.9296e-10),
    ),
    (
        'inferior_mesenteric',
        'abdominal_aorta_4',
        0.050,
        0.00196,
        0.00045789,
        321593.0,
        _wk(6.0374e8, 3.5963e9, 8.8097e-11),
    ),
    # --- arms (right from the brachiocephalic trunk, left from the arch) -------------------
    ('brachiocephalic', 'ascending_aorta', 0.034, 0.008561, 0.0010621, 434075.0, None),
    ('right_subclavian', 'brachiocephalic', 0.034, 0.007042, 0.00091822, 413148.0, None),
    ('left_subclavian', 'aortic_arch_2', 0.034, 0.00643, 0.00086241, 401871.0, None),
    *(
        row
        for side, br_r, br_h, br_e in (
            ('right', 0.004813, 0.00072246, 361751.0),
            ('left', 0.0042925, 0.00067926, 346064.0),
        )
        for row in (
            (
                f'{side}_vertebral',
                f'{side}_subclavian',
                0.1485,
                0.0019905,
                0.00046176,
                320161.0,
                _wk(_ZC, 7.165e9, 1.63e-11),
            ),
            (f'{side}_brachial', f'{side}_subclavian', 0.422, br_r, br_h, br_e, None),
            (f'{side}_radial', f'{side}_brachial', 0.235, 0.001451, 0.00038434, 363017.0, None),
            (f'{side}_ulnar_1', f'{side}_brachial', 0.067, 0.002633, 0.00053357, 308061.0, None),
            (
                f'{side}_interosseous',
                f'{side}_ulnar_1',
                0.079,
                0.001115,
                0.00032366,
                414910.0,
                _wk(2.362e9, 7.111e9, 4.2043e-11),
            ),
            (f'{side}_ulnar_2', f'{side}_ulnar_1', 0.171, 0.002345, 0.00050338, 309806.0, None),
            (
                f'{side}_deep_palmar_arch_3',
                f'{side}_radial',
                0.030,
                0.000703,
                0.00023044,
                518566.0,
                None,
            ),
            (
                f'{side}_superficial_palmar_arch_3',
                f'{side}_radial',
                0.010,
                0.001217,
                0.00034333,
                396550.0,
                None,
            ),
            (
                f'{side}_digital_4',
                f'{side}_deep_palmar_arch_3',
                0.015,
                0.000703,
                0.00023044,
                518566.0,
                _wk(7.059e9, 1.7458e10, 1.6713e-11),
            ),
            (
                f'{side}_digital_3',
                f'{side}_superficial_palmar_arch_3',
                0.030,
                0.000998,
                0.00029956,
                439206.0,
                _wk(3.0846e9, 8.8244e9, 3.3683e-11),
            ),
            (
                f'{side}_deep_palmar_arch_1',
                f'{side}_ulnar_2',
                0.030,
                0.00147,
                0.00038744,
                360761.0,
                None,
            ),
            (
                f'{side}_superficial_palmar_arch_1',
                f'{side}_ulnar_2',
                0.010,
                0.001911,
                0.00045156,
                324105.0,
                None,
            ),
            (
                f'{side}_digital_1',
                f'{side}_deep_palmar_arch_1',
                0.025,
                0.00147,
                0.00038744,
                360761.0,
                _wk(1.2075e9, 4.1499e9, 7.3077e-11),
            ),
            (
                f'{side}_digital_2',
                f'{side}_superficial_palmar_arch_1',
                0.030,
                0.001531,
                0.00039719,
                353947.0,
                _wk(1.0939e9, 3.8333e9, 7.9268e-11),
            ),
        )
    ),
    # --- head: carotids to the internal / external carotid beds -----------------------------
    ('right_common_carotid', 'brachiocephalic', 0.094, 0.004562, 0.00070158, 354279.0, None),
    ('left_common_carotid', 'aortic_arch_1', 0.139, 0.004241, 0.00067499, 344483.0, None),
    (
        'right_internal_carotid',
        'right_common_carotid',
        0.178,
        0.003062,
        0.00057442,
        312671.0,
        _wk(_ZC, 1.7914e9, 6.52e-11),
    ),
    (
        'left_internal_carotid',
        'left_common_carotid',
        0.178,
        0.0028785,
        0.00055743,
        309871.0,
        _wk(_ZC, 1.7914e9, 6.52e-11),
    ),
    *(
        row
        for side, thy_r, thy_h, thy_e, thy_bed in (
            ('right', 0.001715, 0.00042478, 337005.0, _wk(8.312e8, 4.1663e9, 7.5177e-11)),
            ('left', 0.0011635, 0.00033316, 405870.0, _wk(2.1309e9, 1.3589e10, 2.4548e-11)),
        )
        for row in (
            (
                f'{side}_ophthalmic',
                f'{side}_internal_carotid',
                0.011,
                0.000459,
                0.00016245,
                608293.0,
                _wk(1.8636e10, 1.5017e11, 2.3933e-12),
            ),
            (
                f'{side}_external_carotid_1',
                f'{side}_common_carotid',
                0.041,
                0.002909 if side == 'right' else 0.0027555,
                0.0005603 if side == 'right' else 0.00054566,
                310261.0 if side == 'right' else 308648.0,
                None,
            ),
            (
                f'{side}_thyroid_facial',
                f'{side}_external_carotid_1',
                0.101,
                thy_r,
                thy_h,
                thy_e,
                thy_bed,
            ),
            (
                f'{side}_external_carotid_2',
                f'{side}_external_carotid_1',
                0.061,
                0.002296,
                0.00049796,
                310628.0,
                None,
            ),
            (
                f'{side}_maxillary',
                f'{side}_external_carotid_2',
                0.091,
                0.0009795,
                0.00029559,
                443388.0,
                _wk(3.2261e9, 3.7978e10, 9.5733e-12),
            ),
            (
                f'{side}_superficial_temporal',
                f'{side}_external_carotid_2',
                0.061,
                0.0018985,
                0.00044992,
                324789.0,
                None,
            ),
            (
                f'{side}_temporal_frontal',
                f'{side}_superficial_temporal',
                0.100,
                0.001102,
                0.00032106,
                417433.0,
                _wk(2.4299e9, 1.8262e10, 1.8772e-11),
            ),
            (
                f'{side}_temporal_parietal',
                f'{side}_superficial_temporal',
                0.101,
                0.001102,
                0.00032106,
                417433.0,
                _wk(2.4299e9, 1.8262e10, 1.8772e-11),
            ),
        )
    ),
)


def _baseline() -> tuple[Segment, ...]:
    segs = []
    for name, parent, length, radius, wall, e, bed in _TABLE:
        seg = Segment(name, parent, length, radius, wall, e, None)
        if bed is not None and bed.r1 == _ZC:  # matched end: R1 = Zc of the segment
            zc = BLOOD_DENSITY * seg.wave_speed / seg.area
            bed = Windkessel(zc, bed.r2 - zc, bed.c)
        segs.append(dataclasses.replace(seg, bed=bed))
    return tuple(segs)


BASELINE_TREE: tuple[Segment, ...] = _baseline()
"""Segments of the baseline subject (see the module docstring and `_TABLE`'s comments)."""

AORTIC_PATH = (
    'ascending_aorta',
    'aortic_arch_1',
    'aortic_arch_2',
    'thoracic_aorta_1',
    'thoracic_aorta_2',
    'abdominal_aorta_1',
    'abdominal_aorta_2',
    'abdominal_aorta_3',
    'abdominal_aorta_4',
    'abdominal_aorta_5',
)
THORACIC = AORTIC_PATH[:5]
ABDOMINAL = AORTIC_PATH[5:]
LOWER_BODY = tuple(
    s.name for s in BASELINE_TREE if 'iliac' in s.name or 'femoral' in s.name or 'tibial' in s.name
)
"""Segments below the iliac bifurcation (pelvis and legs)."""


@dataclass(frozen=True)
class Site:
    """A measurement point: a distance along one segment.

    Parameters
    ----------
    segment : str
        Segment name.
    fraction : float
        Position along it, 0 (its start) to 1 (its end).
    description : str
    """

    segment: str
    fraction: float
    description: str


SITES: dict[str, Site] = {
    'aortic_root': Site('ascending_aorta', 0.0, 'aortic root (P0, inlet)'),
    'arch': Site('aortic_arch_2', 1.0, 'end of the aortic arch (P1)'),
    'iliac_bifurcation': Site('abdominal_aorta_5', 1.0, 'aortic bifurcation (P2, outlet)'),
    'brachial': Site('left_brachial', 0.75, 'left brachial artery, cuff site (antecubital)'),
    'radial': Site('left_radial', 1.0, 'left radial artery at the wrist'),
    'femoral': Site('left_femoral', 0.1, 'left common femoral artery (groin)'),
    'finger': Site('left_digital_3', 1.0, 'left middle-finger digital artery'),
}
"""Named sites. Measured peripheral pressures are assumed on the left side."""


@dataclass(frozen=True)
class ArterialParams:
    """Subject-level changes of the baseline tree (all 1.0 / defaults: the PWDB subject).

    Parameters
    ----------
    aortic_pwv : float or None
        Target Moens-Korteweg PWV of the aortic path, root to iliac bifurcation (path length
        / sum of segment transit times), m/s, 3-25. None: the baseline's (5.8 m/s). For a
        factor ``k`` over the baseline, as arteries age (Charlton et al. 2019): the aorta's
        Young's modulus x k^2 (wave speed x k) and its radius x k^0.38 (`AORTIC_WIDENING`:
        +25 % diameter from 25 to 75 y), every other artery's wave speed x k^0.35
        (`PERIPHERAL_STIFFENING`; beds' R1 follow their Zc). The aorto-peripheral impedance
        ratio then stays near the baseline's (k^-0.11), as the mismatch narrows with age
        (Mitchell et al., Hypertension 43:1239, 2004): the junctions stay matched and the
        foot-to-foot delays path / PWV (within ~5 %, tested). Stiffening the aorta alone
        turns its branches and the bifurcation into open ends and smears the outlet pressure's
        upstroke (foot delays up to +50 %).
    abdominal_gradient : float
        Abdominal over thoracic PWV ratio at fixed `aortic_pwv`, 0.6-1.8 (1: the
        baseline's own gradient). PWV rises along the aorta, the more so in the young.
    length_scale : float
        Factor on every segment length (body size), 0.7-1.4.
    resistance_scale : float
        Factor on the peripheral resistance R2 of every bed, 0.2-5.
    compliance_scale : float
        Factor on the compliance C of every bed (the arteries' own compliance follows from
        their stiffness), 0.1-5.
    distal_reflection : float
        Factor ``k`` on every impedance below the iliac bifurcation (pelvis and legs): their
        arteries' lumen area / k at unchanged wave speed (Zc x k, compliance / k) and their
        beds' R1, R2 x k, C / k, so the input impedance of the lower body is k times the
        baseline's at every frequency and no delay changes. It moves the pulse amplification
        of P2 only a little and not monotonically (at an aortic PWV of 9 m/s: PP(P2)/PP(P0)
        1.13 at k = 0.35, 1.15 at 0.5, 1.11 at 1, 1.10 at 1.4, 1.13 at 5). Range 0.35-5.
    wall_tau : float
        Wall viscoelastic time constant, s, 0-0.02 (default 4 ms: a loss tangent of 0.08 at
        5 Hz, within the 0.05-0.2 Bergel measured on the thoracic aorta, J Physiol 156:458,
        1961).
    """

    aortic_pwv: float | None = None
    abdominal_gradient: float = 1.0
    length_scale: float = 1.0
    resistance_scale: float = 1.0
    compliance_scale: float = 1.0
    distal_reflection: float = 1.0
    wall_tau: float = WALL_TAU

    def __post_init__(self) -> None:
        checks = {
            'abdominal_gradient': (0.6, 1.8),
            'length_scale': (0.7, 1.4),
            'resistance_scale': (0.2, 5.0),
            'compliance_scale': (0.1, 5.0),
            'distal_reflection': (0.35, 5.0),
            'wall_tau': (0.0, 0.02),
        }
        if self.aortic_pwv is not None:
            checks['aortic_pwv'] = (3.0, 25.0)
        in_ranges(self, checks, {'aortic_pwv': 'm/s', 'wall_tau': 's'})

    def replace(self, **changes: float | None) -> ArterialParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def _path_transit(segments: Sequence[Segment], names: Sequence[str]) -> tuple[float, float]:
    by = {s.name: s for s in segments}
    length = sum(by[n].length for n in names)
    return length, sum(by[n].length / by[n].wave_speed for n in names)


_LINE_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_LINE_CACHE_SIZE = 4096  # entries of two complex arrays: ~16 MB at 129 frequencies


def _line_constants(seg: Segment, f: np.ndarray, wall_tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(gamma 1/m, Zc Pa s/m^3) of a viscoelastic Womersley line at frequencies f (Hz)."""
    w = 2 * np.pi * f
    rho, mu, a, r = BLOOD_DENSITY, BLOOD_VISCOSITY, seg.area, seg.radius
    z_long = np.empty(f.shape, dtype=complex)
    zero = w == 0
    z_long[zero] = 8 * mu / (math.pi * r**4)
    wn = w[~zero]
    alpha = r * np.sqrt(wn * rho / mu)
    z = alpha * np.exp(0.75j * np.pi)  # i^(3/2) alpha
    f10 = 2 * special.jve(1, z) / (z * special.jve(0, z))
    z_long[~zero] = 1j * wn * rho / (a * (1 - f10))
    c_per_length = a / (rho * seg.wave_speed**2)
    tau = wall_tau
    y_tr = 1j * w * c_per_length * (1 + 1j * w * tau / 3.0) / (1 + 1j * w * tau)
    with np.errstate(divide='ignore', invalid='ignore'):
        gamma = np.sqrt(z_long * y_tr)
        zc = np.sqrt(z_long / y_tr)
    # DC: a resistive line of zero admittance: gamma -> 0, Zc irrelevant (use Poiseuille)
    gamma[zero] = 0.0
    zc[zero] = z_long[zero] * seg.length
    gamma.setflags(write=False)
    zc.setflags(write=False)
    return gamma, zc


class ArterialTree:
    """A subject's arterial tree: segments, beds, and its frequency responses.

    Parameters
    ----------
    params : ArterialParams, optional
        Subject-level changes of the baseline.
    segments : sequence of Segment, optional
        The tree before `params` are applied (default `BASELINE_TREE`).

    Notes
    -----
    All responses are exact for the linear model at the given frequencies; the root is
    driven by a pressure (`pressure_transfer`) or a flow (`input_impedance`).
    """

    def __init__(
        self, params: ArterialParams | None = None, segments: Sequence[Segment] = BASELINE_TREE
    ) -> None:
        self.params = params if params is not None else ArterialParams()
        self.segments = _apply(tuple(segments), self.params)
        self._cache: dict[bytes, dict[str, tuple]] = {}  # solutions by frequency grid
        self._by_name = {s.name: s for s in self.segments}
        self._children: dict[str, list[str]] = {s.name: [] for s in self.segments}
        roots = []
        for s in self.segments:
            if s.parent is None:
                roots.append(s.name)
            elif s.parent not in self._by_name:
                raise InputError(f'segment {s.name!r}: parent {s.parent!r} is not in the tree')
            else:
                self._children[s.parent].append(s.name)
        if len(roots) != 1:
            raise InputError(f'the tree needs exactly one root segment, got {roots}')
        self.root = roots[0]
        for s in self.segments:
            if s.bed is None and not self._children[s.name]:
                raise InputError(
                    f'segment {s.name!r} has no children and no bed: a terminal '
                    'segment must end in a Windkessel'
                )

    # --- geometry ---------------------------------------------------------------------------
    def segment(self, name: str) -> Segment:
        try:
            return self._by_name[name]
        except KeyError:
            raise InputError(f'no segment {name!r} in the tree') from None

    def path_to(self, name: str) -> list[str]:
        """Segments from the root to `name` inclusive."""
        path = [name]
        while self.segment(path[-1]).parent is not None:
            path.append(self.segment(path[-1]).parent)
        return path[::-1]

    def site_distance(self, site: str | Site) -> float:
        """Path length from the aortic root to a site, m."""
        s = _site(site)
        path = self.path_to(s.segment)
        return (
            sum(self.segment(n).length for n in path[:-1])
            + s.fraction * self.segment(s.segment).length
        )

    def site_transit(self, site: str | Site) -> float:
        """Sum of Moens-Korteweg transit times root -> site (the wave-front delay), s."""
        s = _site(site)
        path = self.path_to(s.segment)
        last = self.segment(s.segment)
        return (
            sum(self.segment(n).length / self.segment(n).wave_speed for n in path[:-1])
            + s.fraction * last.length / last.wave_speed
        )

    @property
    def aortic_delays(self) -> tuple[float, float]:
        """Wave-front delays root -> arch (P1) and root -> iliac bifurcation (P2), s."""
        return self.site_transit('arch'), self.site_transit('iliac_bifurcation')

    @property
    def aortic_pwv(self) -> float:
        """Moens-Korteweg PWV root -> iliac bifurcation (path / transit), m/s."""
        return self.site_distance('iliac_bifurcation') / self.site_transit('iliac_bifurcation')

    @property
    def total_resistance(self) -> float:
        """DC input resistance at the root, Pa s/m^3."""
        return float(self.input_impedance(np.array([0.0]))[0].real)

    @property
    def total_compliance(self) -> float:
        """Arterial (segments) plus bed compliance, m^3/Pa."""
        return sum(s.compliance + (s.bed.c if s.bed else 0.0) for s in self.segments)

    # --- frequency responses -----------------------------------------------------------------
    def _line(self, seg: Segment, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gamma 1/m, Zc Pa s/m^3) of a segment at frequencies f (Hz); read-only arrays.

        They depend on the segment's geometry, its wave speed, the wall's tau and `f`
        only, not on the beds, so trees that differ in their beds alone (`fit_subject`
        iterating on the resistance / compliance scales) share them through
        `_LINE_CACHE` (bounded; the Womersley Bessel functions are most of a solve).
        """
        key = (seg.radius, seg.length, seg.wave_speed, self.params.wall_tau, f.tobytes())
        hit = _LINE_CACHE.get(key)
        if hit is None:
            hit = _line_constants(seg, f, self.params.wall_tau)
            if len(_LINE_CACHE) >= _LINE_CACHE_SIZE:
                _LINE_CACHE.clear()
            _LINE_CACHE[key] = hit
        return hit

    def _solve(self, f: np.ndarray) -> dict[str, tuple]:
        """Per segment: (gamma, Zc, Z_load at its end, Z_in at its start, reflection G)."""
        key = f.tobytes()
        if key in self._cache:
            return self._cache[key]
        out: dict[str, tuple] = {}
        zero = f == 0

        def visit(name: str) -> np.ndarray:
            seg = self._by_name[name]
            y = sum(1.0 / visit(c) for c in self._children[name])
            if seg.bed is not None:  # a bed at the end, in parallel
                y = y + 1.0 / seg.bed.impedance(f)
            z_load = 1.0 / y
            gamma, zc = self._line(seg, f)
            g = (z_load - zc) / (z_load + zc)
            e2 = np.exp(-2 * gamma * seg.length)
            z_in = zc * (1 + g * e2) / (1 - g * e2)
            z_in[zero] = z_load[zero] + zc[zero]  # DC: series Poiseuille resistance
            out[name] = (gamma, zc, z_load, z_in, g)
            return z_in

        visit(self.root)
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[key] = out
        return out

    def root_characteristic_impedance(self, f: np.ndarray) -> np.ndarray:
        """Characteristic impedance of the root segment, Pa s/m^3: the input impedance's
        limit at frequencies whose reflections have died out."""
        return self._line(self.segment(self.root), _freqs(f))[1]

    def input_impedance(self, f: np.ndarray) -> np.ndarray:
        """Input impedance at the aortic root ``P0 / Q0``, Pa s/m^3, shape of `f` (Hz)."""
        f = _freqs(f)
        return self._solve(f)[self.root][3]

    def pressure_transfer(self, f: np.ndarray, site: str | Site) -> np.ndarray:
        """``P_site / P0`` at frequencies `f` (Hz): root pressure -> pressure at a site."""
        f = _freqs(f)
        s = _site(site)
        sol = self._solve(f)
        h = np.ones(f.shape, dtype=complex)
        path = self.path_to(s.segment)
        zero = f == 0
        for name in path:
            gamma, zc, z_load, z_in, g = sol[name]
            seg = self._by_name[name]
            x = seg.length * (s.fraction if name == s.segment else 1.0)
            num = np.exp(-gamma * x) + g * np.exp(-gamma * (2 * seg.length - x))
            den = 1 + g * np.exp(-2 * gamma * seg.length)
            ratio = num / den
            # DC: a resistive divider along the segment
            ratio[zero] = (z_load[zero] + zc[zero] * (1 - x / seg.length)) / z_in[zero]
            h = h * ratio
        return h


def _freqs(f: np.ndarray) -> np.ndarray:
    f = np.atleast_1d(np.asarray(f, dtype=float))
    if f.ndim != 1 or np.any(f < 0) or not np.all(np.isfinite(f)):
        raise InputError('frequencies must be a 1-D array of finite values >= 0 (Hz)')
    return f


def _site(site: str | Site) -> Site:
    if isinstance(site, Site):
        return site
    try:
        return SITES[site]
    except KeyError:
        raise ParameterError(f'unknown site {site!r}; known sites: {", ".join(SITES)}') from None


AORTIC_WIDENING = 0.38
"""Aortic radius ~ k^0.38 for an aortic PWV x k: +25 % diameter when PWV goes from 6 to
11 m/s (25 -> 75 y; Hickson et al. 2010, Charlton et al. 2019)."""
PERIPHERAL_STIFFENING = 0.35
"""Non-aortic wave speed ~ k^0.35 for an aortic PWV x k: +23 % when the aortic PWV rises
80 % (muscular arteries stiffen far less with age: Charlton et al. 2019, McEniery et al.
2005)."""


def _stiffen(s: Segment, k: float, aortic: bool) -> Segment:
    """A segment of a tree whose aortic PWV is k times higher (see `ArterialParams`)."""
    if aortic:
        w = k**AORTIC_WIDENING
        return dataclasses.replace(
            s, young_modulus=s.young_modulus * k * k, radius=s.radius * w, wall=s.wall * w
        )
    kp = k**PERIPHERAL_STIFFENING  # Zc and c x kp; matched beds follow
    bed = None if s.bed is None else dataclasses.replace(s.bed, r1=s.bed.r1 * kp)
    return dataclasses.replace(s, young_modulus=s.young_modulus * kp * kp, bed=bed)


def _apply(segments: tuple[Segment, ...], p: ArterialParams) -> tuple[Segment, ...]:
    """The tree with subject-level changes applied (see `ArterialParams`)."""
    aortic = set(AORTIC_PATH)
    out = []
    for s in segments:
        e = s.young_modulus
        if s.name in ABDOMINAL:
            e *= p.abdominal_gradient**2
        k = p.distal_reflection if s.name in LOWER_BODY else 1.0
        bed = s.bed
        if bed is not None:
            r1 = bed.r1 * k
            bed = Windkessel(r1, bed.r2 * p.resistance_scale * k, bed.c * p.compliance_scale / k)
        shrink = 1.0 / math.sqrt(k)  # area / k, h / r kept: same wave speed
        out.append(
            dataclasses.replace(
                s,
                length=s.length * p.length_scale,
                young_modulus=e,
                radius=s.radius * shrink,
                wall=s.wall * shrink,
                bed=bed,
            )
        )
    if p.aortic_pwv is not None:
        length, transit = _path_transit(out, AORTIC_PATH)
        k2 = (p.aortic_pwv * transit / length) ** 2  # c ~ sqrt(E)
        k = math.sqrt(k2)
        out = [_stiffen(s, k, s.name in aortic) for s in out]
    return tuple(out)
