"""Parametric sensitivity of the limb BCG to the body parameters (Yousefian et al. 2019, eq. 3).

The normalised sensitivity function of a transfer function :math:`H` (eq. 2) to a
parameter :math:`\\theta` of the 5-DOF body model is (eq. 3)

.. math:: S_\\theta(j\\omega) = \\frac{\\theta_0}{H(j\\omega)}
          \\frac{\\partial H(j\\omega)}{\\partial\\theta}\\Big|_{\\theta=\\theta_0},

the complex, dimensionless ratio of the relative change of :math:`H` to a small relative
change of :math:`\\theta`: :math:`\\delta H / H \\approx S_\\theta\\,\\delta\\theta/\\theta`.
The paper's two are :math:`S_{S,\\theta}` for the scale displacement ``x5`` (:math:`H_s`)
and :math:`S_{W,\\theta}` for the wrist acceleration ``a2`` (:math:`H_w`), for all 17
parameters m1..m5, c12..c5, k12..k5.

Analytic derivative
-------------------
With the dynamic stiffness :math:`Z(s) = s^2M + sC + K` (symmetric), the displacements are
:math:`X = Z^{-1}e_1F` and, differentiating :math:`ZX = e_1F`,
:math:`\\partial X/\\partial\\theta = -Z^{-1}(\\partial Z/\\partial\\theta)X`, with

- :math:`\\partial Z/\\partial m_i = s^2 e_ie_i^T`,
- :math:`\\partial Z/\\partial c_{ij} = s\\,(e_i-e_j)(e_i-e_j)^T`, ground pair ``c5``:
  :math:`s\\,e_5e_5^T`,
- :math:`\\partial Z/\\partial k_{ij} = (e_i-e_j)(e_i-e_j)^T`, ground pair ``k5``:
  :math:`e_5e_5^T`.

For the output :math:`H = s^p X_o/F` (``p`` = 0, 1, 2 for ``x``, ``v``, ``a``) the adjoint
vector :math:`u = Z^{-1}e_o` (:math:`Z` is symmetric) gives every derivative from two solves
per frequency: :math:`\\partial H/\\partial\\theta = -s^p\\,u^T(\\partial Z/\\partial\\theta)x`
with :math:`x = Z^{-1}e_1`, i.e. :math:`-s^{p+2}u_ix_i` for a mass and
:math:`-s^{p+q}(u_i-u_j)(x_i-x_j)` for a pair (``q`` = 1 damper, 0 spring). The factor
:math:`s^p` cancels in eq. 3, so the wrist-acceleration sensitivities equal the wrist
displacement ones (``S`` of ``a2`` = ``S`` of ``x2``, also at DC, where :math:`H_w = 0`).

Criticality metric
------------------
A relative change :math:`\\delta\\theta/\\theta` changes the BCG spectrum by
:math:`\\delta Y(f) \\approx S_\\theta(jf)\\,Y(f)\\,\\delta\\theta/\\theta` with
:math:`Y = H F` the limb BCG. By Parseval, the relative RMS change of the BCG waveform
(restricted to a band) per unit relative parameter change is

.. math:: R_\\theta = \\left[\\frac{\\int_{band} |S_\\theta(jf)|^2\\,|H(jf)F(jf)|^2\\,df}
                              {\\int_{band} |H(jf)F(jf)|^2\\,df}\\right]^{1/2}

(weighting ``"bcg"``, the default): :math:`|S_\\theta|^2` averaged with the energy spectrum
of a typical BCG, so that bands where the BCG has no energy do not count. ``F`` is the
force BCG of one beat of the project's default subject (:func:`typical_force_spectrum`).
Weighting ``"flat"`` is the unweighted RMS of :math:`|S_\\theta|` over the band, uniform in
log-frequency -- the average height of the Bode magnitude plot the paper reads.

The paper's pre-calibration nominal parameter values are not printed; the paper fixes all
masses and k12..k45 at nominal and calibrates only c14, c5 and k5, so Table 1
(:class:`~bcg_nodes.core.body.BodyParams` defaults) differs from the nominal set in those
three only. :func:`compare_with_paper` evaluates at Table 1 and scans c14, c5, k5.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bcg_nodes.core.errors import InputError, ParameterError

from .body import PAIRS, BodyParams, damping_matrix, mass_matrix, stiffness_matrix

__all__ = [
    'GROUPS',
    'DEFAULT_BAND',
    'Weighting',
    'PAPER_MOST_CRITICAL',
    'derivative',
    'sensitivity',
    'typical_force_spectrum',
    'criticality',
    'rank',
    'most_critical',
    'compare_with_paper',
    'check_band',
    'OUTPUT_LABELS',
]

#: Parameter groups of the paper's ranking: masses, dampers (damping), springs (stiffness).
GROUPS: dict[str, tuple[str, ...]] = {
    'mass': ('m1', 'm2', 'm3', 'm4', 'm5'),
    'damping': ('c12', 'c13', 'c14', 'c34', 'c45', 'c5'),
    'stiffness': ('k12', 'k13', 'k14', 'k34', 'k45', 'k5'),
}

#: The paper's most critical parameters per output (Results, sensitivity paragraph).
PAPER_MOST_CRITICAL: dict[str, dict[str, str]] = {
    'x5': {'mass': 'm2', 'damping': 'c14', 'stiffness': 'k5'},
    'a2': {'mass': 'm2', 'damping': 'c14', 'stiffness': 'k12'},
}

#: Default band (Hz) where the BCG carries its energy.
DEFAULT_BAND: tuple[float, float] = (0.5, 25.0)

Weighting = Literal['bcg', 'flat'] | Callable[[NDArray[np.float64]], NDArray[np.float64]]

_N_MASS = 5
_N_GRID = 2000
OUTPUT_LABELS = {
    'x5': 'scale displacement $x_5$ ($H_s$)',
    'a2': 'wrist acceleration $\\ddot x_2$ ($H_w$)',
}


def _parse_output(output: str) -> tuple[int, int]:
    """``(power of s, 0-based mass index)`` of an output name ``x1..x5``, ``v1..``, ``a1..``."""
    if (
        not isinstance(output, str)
        or len(output) != 2
        or output[0] not in 'xva'
        or output[1] not in '12345'
    ):
        raise ParameterError(
            f"unknown output {output!r}: use 'x5' (scale displacement, H_s), 'a2' (wrist "
            f"acceleration, H_w) or any of 'x1'..'x5', 'v1'..'v5', 'a1'..'a5'"
        )
    return 'xva'.index(output[0]), int(output[1]) - 1


def _solve(
    params: BodyParams, f_hz: ArrayLike, index: int
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128], tuple[int, ...]]:
    """``s``, ``x = Z^-1 e1`` and ``u = Z^-1 e_index``, flattened over frequency."""
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise InputError('f_hz must be finite (Hz)')
    s = 2j * np.pi * f.ravel()
    z = (
        (s**2)[:, None, None] * mass_matrix(params)
        + s[:, None, None] * damping_matrix(params)
        + stiffness_matrix(params)
    )
    rhs = np.zeros((s.size, _N_MASS, 2), dtype=complex)
    rhs[:, 0, 0] = 1.0
    rhs[:, index, 1] = 1.0
    sol = np.linalg.solve(z, rhs)
    return s, sol[..., 0], sol[..., 1], f.shape


def _dx(
    s: NDArray[np.complex128], x: NDArray[np.complex128], u: NDArray[np.complex128]
) -> dict[str, NDArray[np.complex128]]:
    """``d X_o / d theta`` per newton (before the output's ``s^p``), shape ``(n_f,)``."""
    out: dict[str, NDArray[np.complex128]] = {}
    for i, name in enumerate(GROUPS['mass']):
        out[name] = -(s**2) * u[:, i] * x[:, i]
    for suffix, i, j in PAIRS:
        du = u[:, i] if j is None else u[:, i] - u[:, j]
        dx = x[:, i] if j is None else x[:, i] - x[:, j]
        out['c' + suffix] = -s * du * dx
        out['k' + suffix] = -du * dx
    return {name: out[name] for name in BodyParams.names()}


def derivative(
    params: BodyParams, f_hz: ArrayLike, output: str = 'x5'
) -> dict[str, NDArray[np.complex128]]:
    """Analytic partial derivatives :math:`\\partial H(j2\\pi f)/\\partial\\theta` (eq. 3).

    Parameters
    ----------
    params : BodyParams
        Parameter values :math:`\\theta_0` at which to differentiate (SI units).
    f_hz : array_like
        Frequencies in Hz, any shape ``S`` (0 allowed).
    output : str, optional
        ``"x5"`` (scale displacement, :math:`H_s`, m/N, default), ``"a2"`` (wrist
        acceleration, :math:`H_w`, m/s^2/N), or any ``"x1".."x5"``, ``"v1"..``, ``"a1"..``.

    Returns
    -------
    dict of str to complex ndarray, shape ``S``
        One entry per parameter in :meth:`BodyParams.names` order; units of ``H`` per unit
        of the parameter (e.g. m/N per kg, per N*s/m, per N/m for ``"x5"``).

    Notes
    -----
    :math:`\\partial H/\\partial\\theta = -s^p u^T (\\partial Z/\\partial\\theta) x` with
    :math:`x = Z^{-1}e_1`, :math:`u = Z^{-1}e_o`, :math:`Z = s^2M + sC + K` (module notes).
    """
    power, index = _parse_output(output)
    s, x, u, shape = _solve(params, f_hz, index)
    return {name: (s**power * d).reshape(shape) for name, d in _dx(s, x, u).items()}


def sensitivity(
    params: BodyParams, f_hz: ArrayLike, output: str = 'x5'
) -> dict[str, NDArray[np.complex128]]:
    """Normalised parametric sensitivity functions :math:`S_\\theta(j2\\pi f)`, paper eq. 3.

    Parameters
    ----------
    params : BodyParams
        Nominal values :math:`\\theta_0` (SI units).
    f_hz : array_like
        Frequencies in Hz, any shape ``S`` (0 gives the DC limit).
    output : str, optional
        ``"x5"`` for :math:`S_{S,\\theta}` (scale displacement, default), ``"a2"`` for
        :math:`S_{W,\\theta}` (wrist acceleration); any output of
        :func:`~bcg_nodes.core.body.frequency_response` is accepted.

    Returns
    -------
    dict of str to complex ndarray, shape ``S``
        :math:`S_\\theta = (\\theta_0/H)\\,\\partial H/\\partial\\theta`, dimensionless, one
        entry per parameter in :meth:`BodyParams.names` order.

    Notes
    -----
    Velocity/acceleration outputs share the sensitivities of the displacement of the same
    mass (the :math:`s^p` factor cancels), which also defines them at DC. At DC the mass
    and damper sensitivities are 0 and, for ``"x5"``, :math:`S_{k5} = -1`
    (:math:`H_s(0) = 1/k_5`) and the other springs' are 0.

    Examples
    --------
    >>> s = sensitivity(BodyParams(), 0.0, "x5")
    >>> round(float(s["k5"].real), 12), float(abs(s["m2"]))
    (-1.0, 0.0)
    """
    _, index = _parse_output(output)
    s, x, u, shape = _solve(params, f_hz, index)
    h = x[:, index]
    values = params.as_dict()
    return {name: (values[name] * d / h).reshape(shape) for name, d in _dx(s, x, u).items()}


@functools.lru_cache(maxsize=1)
def _typical_force_beat(fs: float = 1000.0) -> NDArray[np.float64]:
    from .aorta import force_bcg
    from .subject import Subject, simulate

    waves = simulate(Subject(), fs, 6.0)
    force = force_bcg(waves.p0, waves.p1, waves.p2)
    on = waves.onset_indices
    assert on is not None and on.size >= 4
    beat = force[on[2] : on[3] + 1]
    # Remove the straight line through the two feet (the periodic repetition is then
    # continuous), then the mean (the static part, outside any BCG band; without it the
    # one-beat spectrum would leak the DC line into the lowest band).
    beat = beat - np.linspace(beat[0], beat[-1], beat.size)
    beat = beat - beat.mean()
    beat.setflags(write=False)
    return beat


@functools.lru_cache(maxsize=8)
def _force_on_grid(lo: float, hi: float) -> NDArray[np.float64]:
    spec = typical_force_spectrum(np.geomspace(lo, hi, _N_GRID))
    spec.setflags(write=False)
    return spec


def typical_force_spectrum(f_hz: ArrayLike) -> NDArray[np.float64]:
    """Energy spectral density :math:`|F(jf)|^2` of one typical force-BCG beat (eq. 1).

    Parameters
    ----------
    f_hz : array_like
        Frequencies in Hz, any shape ``S``.

    Returns
    -------
    ndarray, shape ``S``
        :math:`|\\int F(t)e^{-j2\\pi ft}dt|^2` in (N*s)^2.

    Notes
    -----
    The beat is the third of :func:`bcg_nodes.core.subject.simulate` for the default
    ``Subject()`` (70 bpm, 120/70 mmHg at the root, 70 ml ejected into the baseline arterial
    tree, aortic PWV 5.8 m/s) at 1 kHz, turned into a force
    by :func:`bcg_nodes.core.aorta.force_bcg` with the default areas, foot to foot, minus
    the line through its feet (so its periodic repetition is continuous) and minus its mean
    (so the spectrum is 0 at DC). At the heart-rate harmonics ``k/T`` it equals ``T^2``
    times the squared Fourier coefficients of the repeating force; in between it is their
    smooth envelope, so the weighting does not depend on where the harmonics fall.
    """
    fs = 1000.0
    beat = _typical_force_beat(fs)
    f = np.asarray(f_hz, dtype=float)
    t = np.arange(beat.size) / fs
    spec = np.exp(-2j * np.pi * np.outer(f.ravel(), t)) @ beat / fs
    return (np.abs(spec) ** 2).reshape(f.shape)


def check_band(band: Sequence[float]) -> tuple[float, float]:
    """``(low, high)`` Hz of a frequency band, checked: finite, ``0 < low < high``."""
    lo, hi = (float(b) for b in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo < hi):
        raise ParameterError(f'band must be (low, high) Hz with 0 < low < high, got {band!r}')
    return lo, hi


def criticality(
    params: BodyParams,
    output: str = 'x5',
    band: Sequence[float] = DEFAULT_BAND,
    weighting: Weighting = 'bcg',
) -> dict[str, float]:
    """Scalar criticality metric per parameter (band RMS of :math:`|S_\\theta|`, eq. 3).

    Parameters
    ----------
    params : BodyParams
        Nominal values.
    output : str, optional
        ``"x5"`` (scale, default) or ``"a2"`` (wrist acceleration), or another output.
    band : (float, float), optional
        Frequency band in Hz, default (0.5, 25) where the BCG has its energy.
    weighting : {"bcg", "flat"} or callable, optional
        ``"bcg"`` (default): weight :math:`|S_\\theta|^2` by the energy spectrum
        :math:`|H(jf)F(jf)|^2` of the typical BCG (:func:`typical_force_spectrum`) over
        linear frequency; the metric is then the relative RMS change of the BCG waveform
        in the band per unit relative change of :math:`\\theta` (Parseval). ``"flat"``:
        unweighted RMS over log-frequency (the mean height of the Bode plot). A callable
        ``w(f_hz) -> ndarray`` is a custom force energy spectrum used like ``"bcg"``.

    Returns
    -------
    dict of str to float
        Dimensionless metric :math:`\\ge 0` per parameter, :meth:`BodyParams.names` order.

    Notes
    -----
    Trapezoidal integration on 2000 log-spaced frequencies spanning the band (the
    narrowest resonance of Table 1, 2.35 Hz with damping ratio 0.12, spans ~50 of them).
    """
    lo, hi = check_band(band)
    f = np.geomspace(lo, hi, _N_GRID)
    sens = sensitivity(params, f, output)
    if isinstance(weighting, str) and weighting == 'flat':
        w = np.ones_like(f)
        measure = np.log(f)
    else:
        if isinstance(weighting, str) and weighting == 'bcg':
            force = _force_on_grid(lo, hi)
        elif callable(weighting) and not isinstance(weighting, str):
            force = np.asarray(weighting(f), dtype=float)
        else:
            raise ParameterError(
                f"weighting must be 'bcg', 'flat' or a callable, got {weighting!r}"
            )
        power, index = _parse_output(output)
        _, x, _, _ = _solve(params, f, index)
        h = (2j * np.pi * f) ** power * x[:, index]
        w = np.abs(h) ** 2 * force
        if w.shape != f.shape or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ParameterError('the weighting spectrum must be finite, >= 0 and not all 0')
        measure = f
    norm = np.trapezoid(w, measure)
    return {
        name: float(np.sqrt(np.trapezoid(w * np.abs(v) ** 2, measure) / norm))
        for name, v in sens.items()
    }


def rank(
    params: BodyParams,
    output: str = 'x5',
    band: Sequence[float] = DEFAULT_BAND,
    weighting: Weighting = 'bcg',
) -> list[tuple[str, float]]:
    """All 17 parameters sorted by :func:`criticality`, most critical first.

    Parameters
    ----------
    params, output, band, weighting
        As in :func:`criticality`.

    Returns
    -------
    list of (str, float)
        ``(name, metric)``, descending metric; ties keep :meth:`BodyParams.names` order.
    """
    metric = criticality(params, output, band, weighting)
    return sorted(metric.items(), key=lambda item: -item[1])


def most_critical(
    params: BodyParams,
    output: str = 'x5',
    band: Sequence[float] = DEFAULT_BAND,
    weighting: Weighting = 'bcg',
) -> dict[str, str]:
    """The most critical mass, damping and stiffness parameter for one output.

    Parameters
    ----------
    params, output, band, weighting
        As in :func:`criticality`.

    Returns
    -------
    dict
        ``{"mass": name, "damping": name, "stiffness": name}`` (the paper reports
        m2, c14, k5 for ``"x5"`` and m2, c14, k12 for ``"a2"``).
    """
    metric = criticality(params, output, band, weighting)
    return {group: max(names, key=lambda n: metric[n]) for group, names in GROUPS.items()}


def _grouped(metric: dict[str, float], top: int) -> dict[str, list[list[Any]]]:
    return {
        group: [[n, round(metric[n], 6)] for n in sorted(names, key=lambda n: -metric[n])[:top]]
        for group, names in GROUPS.items()
    }


def compare_with_paper(
    params: BodyParams | None = None,
    band: Sequence[float] = DEFAULT_BAND,
    scan_factors: Sequence[float] = (0.5, 1.0, 2.0),
) -> dict[str, Any]:
    """Our most critical parameters against the paper's, as a JSON-ready dict.

    Parameters
    ----------
    params : BodyParams, optional
        Where to evaluate; default Table 1 (calibrated) values, ``BodyParams()``.
    band : (float, float), optional
        Band in Hz (default 0.5-25).
    scan_factors : sequence of float, optional
        Factors applied to each of c14, c5, k5 (the only parameters the paper's calibration
        changed) in a full grid, as a stand-in for the unprinted nominal values.

    Returns
    -------
    dict
        ``note``; ``band_hz``; per output (``"x5"``, ``"a2"``): ``paper`` picks; for each
        weighting (``"bcg"``, ``"flat"``) ``ours`` picks, ``agree`` per group, ``top3`` per
        group as ``[name, metric]``, ``paper_over_top`` (metric of the paper's pick over
        that of our top pick, 1.0 when they agree); and, over the scan grid, for each
        group the fraction of the grid in which the paper's pick is the top one
        (``scan_paper_pick_is_top``) and how often each parameter is (``scan_winners``).
    """
    params = BodyParams() if params is None else params
    lo, hi = check_band(band)
    result: dict[str, Any] = {
        'note': (
            'Evaluated at the given parameters (default: the calibrated Table 1 values). '
            "The paper's pre-calibration nominal values are not printed; its calibration "
            'changed only c14, c5 and k5, which the scan varies by the given factors.'
        ),
        'band_hz': [lo, hi],
        'params': params.as_dict(),
        'scan_factors': [float(x) for x in scan_factors],
    }
    values = params.as_dict()
    grid = [
        params.replace(c14=values['c14'] * a, c5=values['c5'] * b, k5=values['k5'] * c)
        for a, b, c in itertools.product(scan_factors, repeat=3)
    ]
    for output, paper in PAPER_MOST_CRITICAL.items():
        entry: dict[str, Any] = {'paper': dict(paper)}
        for weighting in ('bcg', 'flat'):
            metric = criticality(params, output, (lo, hi), weighting)
            ours = {g: max(names, key=lambda n: metric[n]) for g, names in GROUPS.items()}
            winners: dict[str, dict[str, int]] = {g: {} for g in GROUPS}
            for p in grid:
                picks = most_critical(p, output, (lo, hi), weighting)
                for g in GROUPS:
                    winners[g][picks[g]] = winners[g].get(picks[g], 0) + 1
            entry[weighting] = {
                'ours': ours,
                'agree': {g: ours[g] == paper[g] for g in GROUPS},
                'top3': _grouped(metric, 3),
                'paper_over_top': {g: round(metric[paper[g]] / metric[ours[g]], 4) for g in GROUPS},
                'scan_paper_pick_is_top': {
                    g: winners[g].get(paper[g], 0) / len(grid) for g in GROUPS
                },
                'scan_winners': winners,
            }
        result[output] = entry
    return result
