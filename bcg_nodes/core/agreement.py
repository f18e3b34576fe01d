"""Agreement of estimates with a reference, as blood-pressure validation studies report it.

:func:`agreement` sets estimates beside reference values (both in one unit, SI: Pa, m/s, s)
and gives :class:`Agreement`:

* ``n`` pairs (``n_subjects`` when subject ids are given);
* Pearson's ``r`` with its 95 % confidence interval by Fisher's z:
  ``tanh(atanh(r) +- 1.96 / sqrt(n - 3))`` (NaN for n < 4 or a constant side);
* ``mae`` (mean absolute error) and ``rmse`` of estimate minus reference;
* ``bias`` (mean difference, estimate minus reference) and ``sd`` of the differences, and the
  Bland-Altman 95 % limits of agreement ``bias +- 1.96 sd`` (Bland & Altman, *Statistical
  methods for assessing agreement between two methods of clinical measurement*, Lancet 1986).

With several pairs per subject (``subjects`` given), the differences of one subject are not
independent and their plain SD (``sd_naive``, ddof = 1) understates the spread of a new
subject's differences. ``sd`` is then the SD of Bland & Altman, *Agreement between methods of
measurement with multiple observations per individual*, J Biopharm Stat 17 (2007), the case
"true value varies": a one-way analysis of variance of the differences by subject, with
``n`` subjects, ``m_i`` pairs of subject ``i``, ``N = sum m_i``::

    MS_within  = sum_i sum_j (d_ij - dbar_i)^2 / (N - n)        -> sd_within^2
    MS_between = sum_i m_i (dbar_i - dbar)^2 / (n - 1)
    sd_between^2 = max(0, (MS_between - MS_within) / ((N^2 - sum m_i^2) / ((n - 1) N)))
    sd^2 = sd_between^2 + sd_within^2

``bias`` stays the mean of all N differences. When every subject has one pair (N = n), or
there is one subject, the analysis has no second component and ``sd`` is ``sd_naive``.

Within-subject trend: ``trend_r`` is Pearson's r of the changes from each subject's mean
(estimate minus its subject's mean against reference minus its subject's mean, pooled over
subjects: the repeated-measures correlation of Bakdash & Marusich, Front Psychol 2017),
``n_trend`` the pairs of subjects with at least two; it says whether an estimator tracks a
person's changes, which a per-person offset calibration cannot fix. NaN without subject ids.

Inputs must be finite and of equal length; ``nonfinite='drop'`` drops the pairs with a
non-finite side instead (``n_dropped`` counts them). Fewer than two pairs, unequal lengths or
a non-finite value (by default) raise :class:`~bcg_nodes.core.errors.InputError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from bcg_nodes.core.compare import pearson
from bcg_nodes.core.errors import InputError, ParameterError

__all__ = ['Z95', 'Agreement', 'agreement', 'fisher_ci', 'repeated_measures_sd']

Z95 = 1.959963984540054
"""The two-sided 95 % normal quantile."""


@dataclass(frozen=True)
class Agreement:
    """Agreement of estimates with a reference; values in ``unit`` (r dimensionless)."""

    n: int
    n_subjects: int
    n_dropped: int
    unit: str
    r: float
    r_ci_low: float
    r_ci_high: float
    mae: float
    rmse: float
    bias: float
    sd: float
    sd_naive: float
    sd_between: float
    sd_within: float
    loa_low: float
    loa_high: float
    trend_r: float
    n_trend: int

    def as_dict(self) -> dict[str, float | int | str | None]:
        """Plain JSON-ready numbers (None where a value is undefined, never NaN)."""
        out: dict[str, float | int | str | None] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float):
                out[key] = float(value) if math.isfinite(value) else None
            else:
                out[key] = value
        return out


def fisher_ci(r: float, n: int, z: float = Z95) -> tuple[float, float]:
    """The confidence interval of Pearson's r by Fisher's z transform,
    ``tanh(atanh(r) +- z / sqrt(n - 3))``; (NaN, NaN) for n < 4 or a non-finite r."""
    if n < 4 or not math.isfinite(r):
        return math.nan, math.nan
    if abs(r) >= 1.0:
        return r, r
    centre, half = math.atanh(r), z / math.sqrt(n - 3)
    return math.tanh(centre - half), math.tanh(centre + half)


def repeated_measures_sd(
    differences: np.ndarray, subjects: np.ndarray
) -> tuple[float, float, float]:
    """(sd, sd_between, sd_within) of differences with several per subject, Bland & Altman
    (2007), true value varying (module docstring); shapes (N,) and (N,)."""
    d = np.asarray(differences, dtype=float)
    _, inverse, counts = np.unique(subjects, return_inverse=True, return_counts=True)
    n_sub, total = counts.size, d.size
    if n_sub < 2 or total == n_sub:
        sd = float(d.std(ddof=1))
        return sd, math.nan, math.nan
    means = np.bincount(inverse, weights=d) / counts
    ms_within = float(((d - means[inverse]) ** 2).sum()) / (total - n_sub)
    ms_between = float((counts * (means - d.mean()) ** 2).sum()) / (n_sub - 1)
    divisor = (total**2 - float((counts**2).sum())) / ((n_sub - 1) * total)
    var_between = max(0.0, (ms_between - ms_within) / divisor)
    return math.sqrt(var_between + ms_within), math.sqrt(var_between), math.sqrt(ms_within)


def _trend_r(est: np.ndarray, ref: np.ndarray, subjects: np.ndarray) -> tuple[float, int]:
    """Pearson's r of the deviations from each subject's mean, over subjects with >= 2 pairs."""
    _, inverse, counts = np.unique(subjects, return_inverse=True, return_counts=True)
    keep = counts[inverse] >= 2
    if keep.sum() < 3:
        return math.nan, int(keep.sum())
    inv = inverse[keep]
    e, r = est[keep], ref[keep]
    safe = np.maximum(np.bincount(inv), 1)
    de = e - (np.bincount(inv, weights=e) / safe)[inv]
    dr = r - (np.bincount(inv, weights=r) / safe)[inv]
    return pearson(de, dr), int(keep.sum())


def agreement(
    estimate: Sequence[float] | np.ndarray,
    reference: Sequence[float] | np.ndarray,
    subjects: Sequence[object] | np.ndarray | None = None,
    unit: str = '',
    nonfinite: Literal['raise', 'drop'] = 'raise',
) -> Agreement:
    """Agreement of ``estimate`` with ``reference`` (shapes (N,), one unit), optionally with
    a subject id per pair (shape (N,), any hashable values of one type); module docstring.

    Raises:
        InputError: unequal lengths, fewer than two usable pairs, or a non-finite value
            (with ``nonfinite='raise'``).
        ParameterError: ``nonfinite`` is neither 'raise' nor 'drop'.
    """
    if nonfinite not in ('raise', 'drop'):
        raise ParameterError(f"nonfinite must be 'raise' or 'drop', got {nonfinite!r}")
    est = np.asarray(estimate, dtype=float).ravel()
    ref = np.asarray(reference, dtype=float).ravel()
    if est.size != ref.size:
        raise InputError(f'agreement of {est.size} estimates with {ref.size} reference values')
    sub = None if subjects is None else np.asarray(subjects).ravel()
    if sub is not None and sub.size != est.size:
        raise InputError(f'{sub.size} subject ids for {est.size} pairs: need one per pair')
    finite = np.isfinite(est) & np.isfinite(ref)
    n_bad = int((~finite).sum())
    if n_bad and nonfinite == 'raise':
        raise InputError(
            f'{n_bad} of {est.size} pairs have a non-finite estimate or reference '
            "(pass nonfinite='drop' to leave them out)"
        )
    est, ref = est[finite], ref[finite]
    sub = None if sub is None else sub[finite]
    if est.size < 2:
        raise InputError(f'agreement needs at least 2 finite pairs, got {est.size}')
    d = est - ref
    sd_naive = float(d.std(ddof=1))
    if sub is None:
        sd, sd_between, sd_within, n_sub = sd_naive, math.nan, math.nan, 0
        trend, n_trend = math.nan, 0
    else:
        sd, sd_between, sd_within = repeated_measures_sd(d, sub)
        n_sub = int(np.unique(sub).size)
        trend, n_trend = _trend_r(est, ref, sub)
    r = pearson(est, ref)
    low, high = fisher_ci(r, int(est.size))
    bias = float(d.mean())
    return Agreement(
        n=int(est.size),
        n_subjects=n_sub,
        n_dropped=n_bad,
        unit=unit,
        r=r,
        r_ci_low=low,
        r_ci_high=high,
        mae=float(np.abs(d).mean()),
        rmse=float(math.sqrt(float((d**2).mean()))),
        bias=bias,
        sd=sd,
        sd_naive=sd_naive,
        sd_between=sd_between,
        sd_within=sd_within,
        loa_low=bias - Z95 * sd,
        loa_high=bias + Z95 * sd,
        trend_r=trend,
        n_trend=n_trend,
    )
