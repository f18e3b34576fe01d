"""The paper's PWV and PPA perturbations (Fig. 5), as changes of the arterial tree.

`perturb` keeps P0 and propagates P1, P2 again through a changed tree: PWV +x % scales the
aortic wave speeds by (1 + x); PPA +x % scales the distal beds' impedance
(`ArterialParams.distal_reflection`) until P2's pulse amplification is x % higher.
`ppa_reach` is how far the amplification of a given tree can move at all.

Conventions: pressures in Pa, PWV in m/s, changes and PPA dimensionless fractions.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import optimize

from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.propagation import PressurePropagator, propagate_periodic

__all__ = ['perturb', 'ppa_reach']

_DISTAL_RANGE = (0.35, 5.0)  # ArterialParams.distal_reflection bounds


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


def _amplification(waves: AorticWaves, arteries: ArterialParams) -> float:
    """PP(P2) / PP(P0) of the waves' P0 propagated through `arteries` (`_pulse` per beat)."""
    return _pulse(_propagate_waves(waves, arteries)[1], waves) / _pulse(waves.p0, waves)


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
        tree, see `bcg_nodes.core.averaging.representative_waves`). A multi-beat record is
        propagated from rest at its first sample: its first ~1 s is a warm-up (one periodic
        beat has none).
    """
    if not (-0.5 < pwv_change < 1.0 and -0.5 < ppa_change < 1.0):
        raise ParameterError(
            f'pwv_change ({pwv_change:g}) and ppa_change ({ppa_change:g}) must '
            'be in (-0.5, 1) (fractions: 0.2 means +20 %)'
        )
    if waves.arteries is None:
        raise InputError(
            'these waves carry no arterial tree (measured three-site waves?): '
            'perturb needs waves made by simulate / import of one site, or '
            'waves.replace(arteries=ArterialParams(...))'
        )
    params = waves.arteries
    if pwv_change != 0.0:
        params = params.replace(aortic_pwv=ArterialTree(params).aortic_pwv * (1.0 + pwv_change))
    p1, p2 = _propagate_waves(waves, params)
    if ppa_change != 0.0:
        nominal = _pulse(p2, waves) / _pulse(waves.p0, waves)
        target = (1.0 + ppa_change) * nominal

        def miss(k: float) -> float:
            return _amplification(waves, params.replace(distal_reflection=k)) - target

        k = _solve_distal(miss, params.distal_reflection)
        if k is None:
            lo, hi = ppa_reach(waves.replace(arteries=params))
            raise ParameterError(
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
        raise InputError('these waves carry no arterial tree: see perturb')
    base = perturb(waves, pwv_change=pwv_change) if pwv_change else waves
    params = base.arteries
    nominal = _amplification(waves, params)
    ends = [
        _amplification(waves, params.replace(distal_reflection=float(k))) / nominal - 1.0
        for k in np.clip(np.geomspace(*_DISTAL_RANGE, 13), *_DISTAL_RANGE)
    ]
    return float(min(ends)), float(max(ends))
