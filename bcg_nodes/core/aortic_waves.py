"""Aortic pressures at the three sites of the force BCG, on one time base.

The force BCG (paper eq. 1, `bcg_nodes.core.aorta`) needs P0 at the aortic root (inlet),
P1 at the end of the arch and P2 at the iliac bifurcation (outlet). `AorticWaves` holds
them with what is known of their beats (onsets, wave-front delays, the arterial tree they
were propagated through): made by `bcg_nodes.core.subject.simulate`, imported by
`bcg_nodes.core.bp_import`, perturbed by `bcg_nodes.core.perturbation`, averaged by
`bcg_nodes.core.averaging`.

Conventions: pressures in Pa, times in s. Sample ``n`` is at time ``start_time + n / fs``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.checks import frozen_array
from bcg_nodes.core.errors import InputError, ParameterError

__all__ = ['AorticWaves']


@dataclass(frozen=True, eq=False)
class AorticWaves:
    """P0 (root), P1 (arch), P2 (outlet) on one time base -- the force-BCG input.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    p0, p1, p2 : ndarray, shape (n,)
        Pressures, Pa (read-only).
    start_time : float
        Time of sample 0, s.
    onset_times : ndarray or None
        Feet of P0 inside the signal, s (exact for generated waves), or None if unknown.
    delays : tuple of float or None
        (P0 -> P1, P0 -> P2) wave-front delays, s, if known (the tree's transit times),
        else None.
    periodic : bool
        True if the arrays hold exactly one beat (a representative wave) that repeats.
    arteries : ArterialParams or None
        The arterial tree P1, P2 were propagated through (generated or one-site imported
        waves), else None (measured three-site waves).
    """

    fs: float
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    start_time: float = 0.0
    onset_times: np.ndarray | None = None
    delays: tuple[float, float] | None = None
    periodic: bool = False
    arteries: ArterialParams | None = None

    def __post_init__(self) -> None:
        for name in ('p0', 'p1', 'p2'):
            object.__setattr__(self, name, frozen_array(getattr(self, name), name))
        if not self.p0.shape == self.p1.shape == self.p2.shape:
            raise InputError(
                f'p0, p1, p2 must have one shape, got {self.p0.shape}, '
                f'{self.p1.shape}, {self.p2.shape}'
            )
        if self.fs <= 0:
            raise ParameterError(f'fs must be > 0, got {self.fs:g}')
        if self.onset_times is not None:
            object.__setattr__(self, 'onset_times', frozen_array(self.onset_times, 'onset_times'))

    @property
    def n_samples(self) -> int:
        """Number of samples, n."""
        return self.p0.size

    @property
    def duration(self) -> float:
        """``n_samples / fs``, s (one period if `periodic`)."""
        return self.p0.size / self.fs

    @property
    def time(self) -> np.ndarray:
        """Sample times, s, shape (n,)."""
        return self.start_time + np.arange(self.p0.size) / self.fs

    @property
    def onset_indices(self) -> np.ndarray | None:
        """Nearest sample of each onset, or None."""
        if self.onset_times is None:
            return None
        return np.round((self.onset_times - self.start_time) * self.fs).astype(int)

    def replace(self, **changes: object) -> AorticWaves:
        """A copy with some fields changed (`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)
