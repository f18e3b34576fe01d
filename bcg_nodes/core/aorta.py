"""Force BCG from aortic blood pressures (Yousefian et al., Sci Rep 2019, eq. 1).

.. math:: F_{BCG}(t) = A_D\\,[P_1(t) - P_2(t)] - A_A\\,[P_0(t) - P_1(t)]

with :math:`P_0, P_1, P_2` the aortic inlet (root), arch and outlet pressures and
:math:`A_A, A_D` the ascending and descending aortic cross-sectional areas. The first term
is the *descending* component (pressure gradient along the descending aorta), the second
the *ascending* component; their sum is the force BCG (positive = headward).

Units: pressures in Pa (1 mmHg = 133.322 Pa), areas in m^2, force in N.

Default areas
-------------
The paper takes A_A, A_D from its ref. 40 (Kim et al., Sci Rep 2016) without printing
them. Defaults here are from aortic diameters measured by MRI in healthy adults (Davis
et al., J Cardiovasc Magn Reson 16:9, 2014): ascending aorta ~26.7 mm and proximal
descending aorta ~20.6 mm, i.e. A = pi d^2 / 4 = 5.6 cm^2 and 3.3 cm^2 (rounded).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import positive
from .errors import InputError, ParameterError
from .plausibility import possible

__all__ = [
    'AortaParams',
    'force_bcg',
    'ascending_component',
    'descending_component',
]


@dataclasses.dataclass(frozen=True)
class AortaParams:
    """Aortic cross-sectional areas of eq. 1.

    Parameters
    ----------
    area_ascending : float
        :math:`A_A`, ascending aorta, m^2 (default 5.6e-4, ~26.7 mm diameter).
    area_descending : float
        :math:`A_D`, descending aorta, m^2 (default 3.3e-4, ~20.6 mm diameter).

    Raises
    ------
    ValueError
        If an area is not a finite real number > 0 (the message names it).
    """

    area_ascending: float = 5.6e-4
    area_descending: float = 3.3e-4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_area(f.name, getattr(self, f.name)))

    def replace(self, **changes: Any) -> AortaParams:
        """Copy with some areas changed; unknown names raise ``ValueError``."""
        valid = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(valid))
        if unknown:
            raise ParameterError(
                f'unknown AortaParams parameter(s) {", ".join(map(repr, unknown))}; '
                f'valid names are: {", ".join(valid)}'
            )
        return dataclasses.replace(self, **changes)


def _check_area(name: str, value: Any) -> float:
    return positive('AortaParams', name, value, 'm^2', '; e.g. 5.6e-4 for 5.6 cm^2')


def _pressures(**named: ArrayLike) -> list[NDArray[np.float64]]:
    arrays = []
    for name, value in named.items():
        a = np.asarray(value, dtype=np.float64)
        bad = ~possible(a)  # non-finite, or physically impossible (core.plausibility)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            where = f' at index {idx[0] if len(idx) == 1 else idx}' if idx else ''
            raise InputError(
                f'{name}{where} is {float(a[bad].flat[0])!r}: pressures must be finite and '
                f'physically possible (-50 to 500 mmHg, in Pa); fill or drop gaps first'
            )
        arrays.append(a)
    try:
        np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        shapes = ', '.join(f'{n} {a.shape}' for n, a in zip(named, arrays))
        raise InputError(f'pressure shapes do not broadcast: {shapes}') from None
    return arrays


def ascending_component(
    p0: ArrayLike, p1: ArrayLike, params: AortaParams | None = None
) -> NDArray[np.float64]:
    """Ascending component of eq. 1, :math:`-A_A (P_0 - P_1)`, in N.

    Parameters
    ----------
    p0, p1 : array_like
        Aortic inlet and arch pressure (Pa), broadcastable.
    params : AortaParams, optional
        Areas; default :class:`AortaParams()`.
    """
    params = AortaParams() if params is None else params
    a0, a1 = _pressures(p0=p0, p1=p1)
    return -(params.area_ascending * (a0 - a1))


def descending_component(
    p1: ArrayLike, p2: ArrayLike, params: AortaParams | None = None
) -> NDArray[np.float64]:
    """Descending component of eq. 1, :math:`A_D (P_1 - P_2)`, in N.

    Parameters
    ----------
    p1, p2 : array_like
        Aortic arch and outlet pressure (Pa), broadcastable.
    params : AortaParams, optional
        Areas; default :class:`AortaParams()`.
    """
    params = AortaParams() if params is None else params
    a1, a2 = _pressures(p1=p1, p2=p2)
    return params.area_descending * (a1 - a2)


def force_bcg(
    p0: ArrayLike, p1: ArrayLike, p2: ArrayLike, params: AortaParams | None = None
) -> NDArray[np.float64]:
    """Force BCG on the upper torso, paper eq. 1, in N (positive = headward).

    :math:`F = A_D(P_1 - P_2) - A_A(P_0 - P_1)`, equal to
    ``descending_component(p1, p2) + ascending_component(p0, p1)``.

    Parameters
    ----------
    p0, p1, p2 : array_like
        Aortic inlet (root), arch and outlet pressures in Pa, broadcastable to one shape.
    params : AortaParams, optional
        Areas; default :class:`AortaParams()`.

    Returns
    -------
    ndarray
        Force in N, broadcast shape of the pressures.

    Raises
    ------
    ValueError
        If a pressure holds NaN/inf (the message names it and the index) or the shapes
        do not broadcast.

    Examples
    --------
    >>> round(float(force_bcg(13000.0, 12800.0, 12600.0)), 6)  # Pa in, N out
    -0.046
    """
    params = AortaParams() if params is None else params
    _pressures(p0=p0, p1=p1, p2=p2)
    return descending_component(p1, p2, params) + ascending_component(p0, p1, params)
