"""The whole model offline: aortic pressures → force BCG → limb BCG → per-beat features.

The same classes the nodes run chunk by chunk (:func:`~bcg_nodes.core.aorta.force_bcg`,
:class:`~bcg_nodes.core.streaming.StreamingBodyFilter`,
:class:`~bcg_nodes.core.analysis.WaveAnalyzer`), here on whole arrays, so live streams, bag
replay and offline analysis give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.aorta import AortaParams, ascending_component, descending_component
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.streaming import simulate as body_response

__all__ = ['ModelParams', 'Simulation', 'run_model']


@dataclass(frozen=True)
class ModelParams:
    """Everything the model needs besides the pressures: body (Table 1) and aorta (eq. 1)."""

    body: BodyParams = field(default_factory=BodyParams)
    aorta: AortaParams = field(default_factory=AortaParams)


@dataclass(frozen=True)
class Simulation:
    """Pressures in, every model signal out, on one time base (arrays of shape (n,)).

    Attributes
    ----------
    sample_rate : float
        Hz.
    p0, p1, p2 : ndarray
        Aortic root, arch and outlet pressure (Pa).
    force, force_ascending, force_descending : ndarray
        Force BCG and its ascending / descending components (N); force = sum of the two.
    scale_displacement, wrist_displacement, wrist_acceleration : ndarray
        x5 (m), x2 (m), ẍ2 (m/s^2).
    """

    sample_rate: float
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    force: np.ndarray
    force_ascending: np.ndarray
    force_descending: np.ndarray
    scale_displacement: np.ndarray
    wrist_displacement: np.ndarray
    wrist_acceleration: np.ndarray

    @property
    def n_samples(self) -> int:
        return self.p0.size

    def features(self) -> tuple[list[BeatRecord], list[FlaggedSpan]]:
        """Per-beat features and flagged spans (beats from P0, waves from the BCG)."""
        return analyse(
            self.sample_rate, self.p0, self.scale_displacement, self.wrist_acceleration, self.force
        )


def run_model(
    p0: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    sample_rate: float,
    params: ModelParams = ModelParams(),
) -> Simulation:
    """Run eq. 1 and the discretised 5-DOF model (eq. 2) on whole pressure arrays (Pa)."""
    p0, p1, p2 = (np.asarray(p, dtype=np.float64) for p in (p0, p1, p2))
    asc = ascending_component(p0, p1, params.aorta)
    desc = descending_component(p1, p2, params.aorta)
    force = asc + desc
    limb = body_response(force, sample_rate, params.body)
    return Simulation(float(sample_rate), p0, p1, p2, force, asc, desc, limb.x5, limb.x2, limb.a2)
