"""Physical plausibility: the one rule for samples no living body can produce.

A sample outside these bounds is not an artefact to be analysed around but an impossible
value (a unit error, a corrupt file, a sensor fault): it is treated like a missing
(non-finite) sample wherever samples enter the model — the import
(:func:`bcg_nodes.core.bp_import.from_arrays`: filled and flagged ``impossible_pressure``),
the aorta stage (:class:`bcg_nodes.core.stages.AortaStage`: skipped, a counted gap), the
body stage (:class:`bcg_nodes.core.stages.BodyStage`: the chunk rejected, the filter
restarted at rest) and the onset detector (:class:`bcg_nodes.core.onsets.OnsetDetector`:
flagged, held out of its filter state) — so that no filter carries it on and the stream
after it is analysed normally, whatever its magnitude.

Constants
---------
PRESSURE_RANGE_PA : (-50 mmHg, 500 mmHg) in Pa. Arterial pressure is a gauge pressure
    (against the atmosphere). The highest intra-arterial pressures measured in humans are
    about 480/350 mmHg (brachial, heavy double-leg press; MacDougall et al., J Appl Physiol
    58:785-790, 1985); nothing physiological exceeds 500 mmHg. Below about -50 mmHg an
    artery would collapse (its transmural pressure far below zero), and a mis-zeroed
    transducer is off by a few mmHg only. (Narrower physiological ranges, which flag but
    keep samples, are the onset detector's 20-300 mmHg and the import's 20-250 mmHg.)
FORCE_LIMIT_N : 1e4 N, the largest force-BCG magnitude accepted by the body stage: about
    14 times a 70 kg adult's weight, and 150 times the force that the pressure bounds can
    make through eq. 1 at the default aortic areas (about 65 N); the heartbeat's is about
    1 N. Through the body model (largest DC gain 3.4e-5 m/N) it bounds the limb
    displacements to 0.34 m.
PHYSIOLOGICAL_MEDIAN_MMHG : (20, 300) mmHg, the range a record's median arterial pressure
    lies in, shock to hypertensive crisis: a median outside it in the declared unit is a
    candidate unit error (:func:`likely_unit`).
TYPICAL_MEDIAN_MMHG : (40, 200) mmHg, where the median of nearly every arterial record lies
    (mean arterial pressure 50-150 mmHg in adults). It spans a factor 5, less than the
    smallest ratio of two pressure units (kPa / mmHg = 7.5), so at most one unit puts a
    median there.
"""

from __future__ import annotations

import numpy as np

from bcg_nodes.core.units import PA_PER_MMHG, PRESSURE_UNITS

__all__ = [
    'FORCE_LIMIT_N',
    'IMPOSSIBLE_PRESSURE',
    'PHYSIOLOGICAL_MEDIAN_MMHG',
    'PRESSURE_RANGE_PA',
    'TYPICAL_MEDIAN_MMHG',
    'likely_unit',
    'possible',
    'possible_runs',
]

PRESSURE_RANGE_PA: tuple[float, float] = (-50.0 * PA_PER_MMHG, 500.0 * PA_PER_MMHG)
FORCE_LIMIT_N: float = 1e4
PHYSIOLOGICAL_MEDIAN_MMHG: tuple[float, float] = (20.0, 300.0)
TYPICAL_MEDIAN_MMHG: tuple[float, float] = (40.0, 200.0)

IMPOSSIBLE_PRESSURE = 'impossible_pressure'
"""The reason of a span of finite pressure samples outside :data:`PRESSURE_RANGE_PA`."""


def _bounds(low: float | None, high: float | None) -> tuple[float, float]:
    lo, hi = PRESSURE_RANGE_PA
    return (lo if low is None else low, hi if high is None else high)


def possible(x: np.ndarray, low: float | None = None, high: float | None = None) -> np.ndarray:
    """Mask, shape of ``x``: True where a sample is finite and within ``[low, high]``
    (default :data:`PRESSURE_RANGE_PA`, Pa)."""
    lo, hi = _bounds(low, high)
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid='ignore'):
        return (x >= lo) & (x <= hi)  # NaN compares False


def possible_runs(
    *signals: np.ndarray, low: float | None = None, high: float | None = None
) -> list[tuple[int, int]]:
    """``[start, end)`` of the runs of samples possible (:func:`possible`) in every signal
    (equal shapes (n,)); one min/max pass per signal when all are (the usual chunk)."""
    lo, hi = _bounds(low, high)
    n = len(signals[0])
    if not n:
        return []
    if all(float(s.min()) >= lo and float(s.max()) <= hi for s in signals):  # NaN: False
        return [(0, n)]
    good = np.logical_and.reduce([possible(s, lo, hi) for s in signals])
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def likely_unit(values: np.ndarray, unit: str) -> str | None:
    """The pressure unit `values` are far more likely in than `unit`, or None.

    Parameters
    ----------
    values : ndarray, any shape
        Arterial pressure samples as written in a file, in `unit` (non-finite ignored).
    unit : str
        Their declared unit, one of ``PRESSURE_UNITS``.

    Returns
    -------
    str or None
        None when the finite samples' median, read in `unit`, lies in
        :data:`PHYSIOLOGICAL_MEDIAN_MMHG` (or there is no finite sample, or no unit fits
        better); else the one other unit of ``PRESSURE_UNITS`` that puts the median in
        :data:`TYPICAL_MEDIAN_MMHG` -- e.g. a median of 13 declared mmHg gives ``'kPa'``
        (13 kPa = 98 mmHg), 13 000 declared mmHg gives ``'Pa'``.
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    median = float(np.median(x))

    def mmhg(u: str) -> float:
        return median * PRESSURE_UNITS[u] / PA_PER_MMHG

    lo, hi = PHYSIOLOGICAL_MEDIAN_MMHG
    if lo <= mmhg(unit) <= hi:
        return None
    lo, hi = TYPICAL_MEDIAN_MMHG
    fits = [u for u in PRESSURE_UNITS if u != unit and lo <= mmhg(u) <= hi]
    return fits[0] if fits else None
