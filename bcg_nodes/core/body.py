"""5-DOF body + scale vibration model (Yousefian et al., Sci Rep 2019, Fig. 1b, eq. 2).

The body is four lumped masses -- m1 head and upper torso, m2 arms, m3 internal organs,
m4 legs -- plus the scale platform m5, joined by parallel spring-damper pairs::

    m1-m2 (c12, k12)   m1-m3 (c13, k13)   m1-m4 (c14, k14)
    m3-m4 (c34, k34)   m4-m5 (c45, k45)   m5-ground (c5, k5)

The scale is the only link to ground and the force BCG ``F`` acts on m1 (a choice, documented
with the topology in ``docs/model.md``; the paper's figure is not in its text). Displacements are
measured from static equilibrium, positive headward, in metres; forces in newtons.
The equations of motion are

.. math:: M \\ddot x + C \\dot x + K x = e_1 F(t)

and the paper's outputs are the scale displacement ``x5`` (:math:`B_s = H_s F`), the wrist
displacement ``x2`` and the wrist acceleration ``a2`` = :math:`\\ddot x_2`
(:math:`B_w = H_w F`), eq. 2.

Output names used throughout: ``"x1".."x5"`` displacements (m), ``"v1".."v5"`` velocities
(m/s), ``"a1".."a5"`` accelerations (m/s^2); :data:`OUTPUTS` = ``("x5", "x2", "a2")``.

The state vector is ``z = [x1..x5, v1..v5]`` (shape ``(10,)``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import positive
from .errors import ParameterError

__all__ = [
    'BodyParams',
    'OUTPUTS',
    'DISPLACEMENTS',
    'PAIRS',
    'StateSpace',
    'Modes',
    'mass_matrix',
    'damping_matrix',
    'stiffness_matrix',
    'state_space',
    'transfer_function',
    'frequency_response',
    'modes',
    'dc_gain',
    'describe_param',
]

#: The paper's outputs: scale displacement x5 (H_s), wrist displacement x2, wrist
#: acceleration a2 = d^2 x2 / dt^2 (H_w), eq. 2.
OUTPUTS: tuple[str, ...] = ('x5', 'x2', 'a2')
#: All mass displacements, m1..m5.
DISPLACEMENTS: tuple[str, ...] = ('x1', 'x2', 'x3', 'x4', 'x5')
#: Spring-damper pairs as (suffix, i, j), 0-based mass indices; j = None is ground.
PAIRS: tuple[tuple[str, int, int | None], ...] = (
    ('12', 0, 1),
    ('13', 0, 2),
    ('14', 0, 3),
    ('34', 2, 3),
    ('45', 3, 4),
    ('5', 4, None),
)

_N_MASS = 5
_N_STATE = 2 * _N_MASS

#: The masses, as :class:`BodyParams` documents them (m1..m5).
MASS_NAMES: tuple[str, ...] = (
    'head + upper torso',
    'arms',
    'internal organs',
    'legs',
    'scale platform',
)
_KIND = {'m': ('mass', 'kg'), 'c': ('damping', 'N·s/m'), 'k': ('stiffness', 'N/m')}


def describe_param(name: str) -> str:
    """One line on a :class:`BodyParams` field for help texts: what it is and its SI unit,
    e.g. ``'m1'`` -> ``'mass of head + upper torso (kg; paper Table 1)'``, ``'c5'`` ->
    ``'damping of scale platform-ground (N·s/m; paper Table 1)'``.

    Raises:
        KeyError: ``name`` is not a field of :class:`BodyParams`.
    """
    kind, unit = _KIND[name[:1]]
    if name[0] == 'm':
        what = MASS_NAMES[int(name[1:]) - 1]
    else:
        _, i, j = next(p for p in PAIRS if p[0] == name[1:])
        what = f'{MASS_NAMES[i]}-{"ground" if j is None else MASS_NAMES[j]}'
    return f'{kind} of {what} ({unit}; paper Table 1)'


@dataclasses.dataclass(frozen=True)
class BodyParams:
    """Mass, damping and stiffness parameters of the 5-DOF model (SI units).

    Defaults are the calibrated values of the paper's Table 1 (stiffness converted from
    kN/m to N/m).

    Parameters
    ----------
    m1, m2, m3, m4, m5 : float
        Masses in kg: head + upper torso, arms, internal organs, legs, scale platform.
    c12, c13, c14, c34, c45, c5 : float
        Damping in N*s/m of the pairs m1-m2, m1-m3, m1-m4, m3-m4, m4-m5, m5-ground.
    k12, k13, k14, k34, k45, k5 : float
        Stiffness in N/m (not kN/m) of the same pairs.

    Raises
    ------
    ValueError
        If any value is not a finite real number > 0. The message names the parameter.

    Examples
    --------
    >>> p = BodyParams()
    >>> p.k5
    833000.0
    >>> p.replace(c14=1200.0).c14
    1200.0
    """

    m1: float = 9.0
    m2: float = 8.0
    m3: float = 23.0
    m4: float = 25.0
    m5: float = 2.5
    c12: float = 271.0
    c13: float = 53.0
    c14: float = 1056.0
    c34: float = 32.0
    c45: float = 1141.0
    c5: float = 722.0
    k12: float = 40.7e3
    k13: float = 3.15e3
    k14: float = 31.3e3
    k34: float = 2.28e3
    k45: float = 425.3e3
    k5: float = 833.0e3

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            object.__setattr__(self, f.name, _check_positive(f.name, value))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Parameter names in declaration order (m1..m5, c12..c5, k12..k5)."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: BodyParams | None = None) -> BodyParams:
        """Build from a mapping of name -> value; missing names keep ``base`` (default: Table 1).

        Raises
        ------
        ValueError
            On an unknown name (the message lists the valid ones) or an invalid value.
        """
        base = cls() if base is None else base
        return base.replace(**dict(values))

    def replace(self, **changes: Any) -> BodyParams:
        """Return a copy with some parameters changed (validated like the constructor).

        Raises
        ------
        ValueError
            On an unknown name (the message lists the valid ones) or an invalid value.
        """
        unknown = sorted(set(changes) - set(self.names()))
        if unknown:
            raise ParameterError(
                f'unknown body model parameter(s) {", ".join(map(repr, unknown))}; '
                f'valid names are: {", ".join(self.names())}'
            )
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{name: value}`` dict (SI units)."""
        return {name: getattr(self, name) for name in self.names()}


def _check_positive(name: str, value: Any) -> float:
    unit = {'m': 'kg', 'c': 'N*s/m', 'k': 'N/m'}[name[0]]
    return positive('BodyParams', name, value, unit)


def mass_matrix(params: BodyParams) -> NDArray[np.float64]:
    """Mass matrix ``M`` (kg), diagonal, shape ``(5, 5)``."""
    return np.diag([params.m1, params.m2, params.m3, params.m4, params.m5])


def _coupling_matrix(params: BodyParams, prefix: str) -> NDArray[np.float64]:
    out = np.zeros((_N_MASS, _N_MASS))
    for suffix, i, j in PAIRS:
        value = getattr(params, prefix + suffix)
        out[i, i] += value
        if j is not None:
            out[j, j] += value
            out[i, j] -= value
            out[j, i] -= value
    return out


def damping_matrix(params: BodyParams) -> NDArray[np.float64]:
    """Damping matrix ``C`` (N*s/m), symmetric, shape ``(5, 5)``, topology :data:`PAIRS`."""
    return _coupling_matrix(params, 'c')


def stiffness_matrix(params: BodyParams) -> NDArray[np.float64]:
    """Stiffness matrix ``K`` (N/m), symmetric positive definite, shape ``(5, 5)``."""
    return _coupling_matrix(params, 'k')


class StateSpace(NamedTuple):
    """Continuous state space ``dz/dt = A z + B F``, ``y = C z + D F``.

    ``A`` is ``(10, 10)`` in 1/s and 1/s^2, ``B`` ``(10, 1)``, ``C`` ``(p, 10)``,
    ``D`` ``(p, 1)`` (scipy.signal convention); ``outputs`` names the ``p`` rows of ``y``.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    outputs: tuple[str, ...]


def _output_index(name: str) -> tuple[str, int]:
    if (
        not isinstance(name, str)
        or len(name) != 2
        or name[0] not in 'xva'
        or name[1] not in '12345'
    ):
        raise ParameterError(
            f"unknown output {name!r}: use 'x1'..'x5' (displacement, m), 'v1'..'v5' "
            f"(velocity, m/s) or 'a1'..'a5' (acceleration, m/s^2)"
        )
    return name[0], int(name[1]) - 1


def _check_outputs(outputs: Sequence[str] | str) -> tuple[str, ...]:
    names = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    if not names:
        raise ParameterError("outputs is empty: name at least one output, e.g. ('x5', 'x2', 'a2')")
    for name in names:
        _output_index(name)
    return names


def state_space(params: BodyParams, outputs: Sequence[str] = OUTPUTS) -> StateSpace:
    """Continuous state-space model of the body from the force BCG on m1.

    Parameters
    ----------
    params : BodyParams
        Model parameters.
    outputs : sequence of str, optional
        Output names (``"x1".."x5"``, ``"v1".."v5"``, ``"a1".."a5"``); default
        :data:`OUTPUTS` = scale displacement x5 (m), wrist displacement x2 (m) and wrist
        acceleration a2 (m/s^2). Pass :data:`DISPLACEMENTS` for all mass displacements.

    Returns
    -------
    StateSpace
        ``(A, B, C, D, outputs)``; state ``z = [x1..x5, v1..v5]`` (m, m/s), input F (N).

    Notes
    -----
    With :math:`M\\ddot x + C\\dot x + Kx = e_1F`:
    :math:`A = [[0, I], [-M^{-1}K, -M^{-1}C]]`, :math:`B = [0; M^{-1}e_1]`. An acceleration
    output is the corresponding row of ``[A | B]`` (only ``a1`` has ``D != 0``).
    """
    names = _check_outputs(outputs)
    m_inv = 1.0 / np.diag(mass_matrix(params))
    a = np.zeros((_N_STATE, _N_STATE))
    a[:_N_MASS, _N_MASS:] = np.eye(_N_MASS)
    a[_N_MASS:, :_N_MASS] = -m_inv[:, None] * stiffness_matrix(params)
    a[_N_MASS:, _N_MASS:] = -m_inv[:, None] * damping_matrix(params)
    b = np.zeros((_N_STATE, 1))
    b[_N_MASS, 0] = m_inv[0]
    c = np.zeros((len(names), _N_STATE))
    d = np.zeros((len(names), 1))
    for row, name in enumerate(names):
        kind, i = _output_index(name)
        if kind == 'x':
            c[row, i] = 1.0
        elif kind == 'v':
            c[row, _N_MASS + i] = 1.0
        else:
            c[row] = a[_N_MASS + i]
            d[row, 0] = b[_N_MASS + i, 0]
    return StateSpace(a, b, c, d, names)


def _poly_det(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Determinant of a polynomial matrix ``p[i, j, :]`` (coefficients, highest first)."""
    n = p.shape[0]
    if n == 1:
        return p[0, 0]
    total = np.zeros(1)
    for j in range(n):
        if not np.any(p[0, j]):
            continue
        minor = np.delete(np.delete(p, 0, axis=0), j, axis=1)
        term = np.polymul(p[0, j], _poly_det(minor))
        total = np.polyadd(total, term if j % 2 == 0 else -term)
    return total


def transfer_function(
    params: BodyParams, output: str = 'x5'
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transfer function from the force BCG on m1 to one output, paper eq. 2.

    ``H_s(s) = transfer_function(p, "x5")`` (scale displacement, m/N) and
    ``H_w(s) = transfer_function(p, "a2")`` (wrist acceleration, m/s^2/N).

    Parameters
    ----------
    params : BodyParams
        Model parameters.
    output : str, optional
        One output name (see :func:`state_space`). Default ``"x5"``.

    Returns
    -------
    num, den : ndarray
        Polynomial coefficients in ``s`` (rad/s), highest power first, scipy.signal
        convention; ``den`` is monic of degree 10 (the characteristic polynomial).

    Notes
    -----
    Exact polynomial algebra (Cramer's rule on :math:`Z(s) = Ms^2 + Cs + K`, no
    ``ss2tf`` cancellation): :math:`X_j/F = \\operatorname{cof}_{1j}Z(s) / \\det Z(s)`;
    velocity and acceleration multiply by ``s`` and ``s^2``. High-order polynomials are
    for analysis and display; evaluate responses with :func:`frequency_response`.
    """
    kind, j = _output_index(output)
    z = np.stack([mass_matrix(params), damping_matrix(params), stiffness_matrix(params)], axis=-1)
    den = _poly_det(z)
    minor = np.delete(np.delete(z, 0, axis=0), j, axis=1)
    num = _poly_det(minor) * (-1.0) ** j
    num = np.polymul(num, {'x': [1.0], 'v': [1.0, 0.0], 'a': [1.0, 0.0, 0.0]}[kind])
    lead = den[0]
    num = np.trim_zeros(np.asarray(num, dtype=float) / lead, 'f')
    return (num if num.size else np.zeros(1)), np.asarray(den, dtype=float) / lead


def frequency_response(
    params: BodyParams, f_hz: ArrayLike, outputs: Sequence[str] = OUTPUTS
) -> NDArray[np.complex128]:
    """Continuous frequency response ``H(j 2 pi f)`` of each output per newton on m1.

    Parameters
    ----------
    params : BodyParams
        Model parameters.
    f_hz : array_like
        Frequencies in Hz, any shape ``S`` (0 gives the DC gain).
    outputs : sequence of str, optional
        Output names; default :data:`OUTPUTS`.

    Returns
    -------
    ndarray of complex, shape ``(len(outputs),) + S``
        Units per newton: m/N (x), m/s/N (v), m/s^2/N (a).

    Notes
    -----
    Solves :math:`(K - \\omega^2 M + j\\omega C)X = e_1` per frequency (well conditioned
    at every frequency, unlike evaluating the degree-10 polynomials of eq. 2).
    """
    names = _check_outputs(outputs)
    f = np.asarray(f_hz, dtype=float)
    w = 2.0 * np.pi * f.ravel()
    m, c, k = mass_matrix(params), damping_matrix(params), stiffness_matrix(params)
    z = k[None] - (w**2)[:, None, None] * m[None] + 1j * w[:, None, None] * c[None]
    e1 = np.zeros((w.size, _N_MASS, 1), dtype=complex)
    e1[:, 0, 0] = 1.0
    x = np.linalg.solve(z, e1)[..., 0]  # (n_f, 5)
    out = np.empty((len(names), w.size), dtype=complex)
    factor = {'x': np.ones_like(w, dtype=complex), 'v': 1j * w, 'a': -(w**2) + 0j}
    for row, name in enumerate(names):
        kind, i = _output_index(name)
        out[row] = factor[kind] * x[:, i]
    return out.reshape((len(names),) + f.shape)


class Modes(NamedTuple):
    """Modal data, one entry per mode (conjugate pair), sorted by natural frequency.

    ``frequency_hz`` natural frequency :math:`|\\lambda|/2\\pi` (Hz); ``damping_ratio``
    :math:`\\zeta = -\\operatorname{Re}\\lambda/|\\lambda|` (a real, overdamped pole reports
    1 and its corner frequency); ``eigenvalues`` the upper-half-plane :math:`\\lambda` (1/s).
    """

    frequency_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128]


def modes(params: BodyParams) -> Modes:
    """Natural frequencies (Hz) and damping ratios of the 5-DOF model.

    Returns
    -------
    Modes
        Arrays of equal length (5 when every mode is underdamped, more when some
        eigenvalues are real), sorted by ``frequency_hz``.
    """
    lam = np.linalg.eigvals(state_space(params, ('x1',)).A)
    lam = lam[lam.imag >= 0.0]
    lam = lam[np.argsort(np.abs(lam))]
    mag = np.abs(lam)
    return Modes(mag / (2.0 * np.pi), -lam.real / mag, lam)


def dc_gain(params: BodyParams, outputs: Sequence[str] = OUTPUTS) -> NDArray[np.float64]:
    """Static gain of each output per newton of constant force on m1.

    Returns
    -------
    ndarray, shape ``(len(outputs),)``
        m/N for displacements (``x`` = :math:`K^{-1}e_1`; ``x5`` is exactly ``1/k5``
        because the scale spring carries the whole force), 0 for velocities and
        accelerations.
    """
    names = _check_outputs(outputs)
    x = np.linalg.solve(stiffness_matrix(params), np.eye(_N_MASS)[:, 0])
    return np.array([x[_output_index(n)[1]] if n[0] == 'x' else 0.0 for n in names])
