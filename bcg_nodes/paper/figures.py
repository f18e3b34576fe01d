"""The figures of the paper's analyses, drawn from their numbers into PNG files.

One function per figure of :mod:`bcg_nodes.paper.analyses` that has no plot of its own
elsewhere (the sensitivity, calibration, Table 2 and Fig. 2-3 figures are drawn by
:mod:`bcg_nodes.core.sensitivity`, :mod:`bcg_nodes.core.calibration` and
:mod:`bcg_nodes.plots`): the pressure physiology, the time-domain parameter changes, the
Fig. 4 decomposition and the Fig. 5 PWV / PPA trends. Units on the axes: pressure in mmHg,
times in ms, force in N, displacement in µm, acceleration in mm/s², changes in %.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcg_nodes.paper.reference import feature_label  # noqa: E402

__all__ = [
    'feature_label',
    'plot_decomposition',
    'plot_physiology',
    'plot_pwv_ppa',
    'plot_time_domain',
]

_DPI = 100


def _save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)


def plot_physiology(
    path: Path,
    *,
    pwv: np.ndarray,
    ppa: np.ndarray,
    path_over_pwv_ms: tuple[np.ndarray, np.ndarray],
    foot_delay_ms: tuple[np.ndarray, np.ndarray],
    map_change_mmhg: np.ndarray,
    dbp_change_mmhg: np.ndarray,
) -> None:
    """Per subject (arrays of shape (n,)): pulse amplification against aortic PWV (m/s);
    measured foot-to-foot delays against path / PWV to the arch and the bifurcation (ms);
    mean and diastolic pressure change root -> outlet (mmHg)."""
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    ax[0].plot(pwv, ppa, 'o')
    ax[0].set(xlabel='aortic PWV (m/s)', ylabel='PP(P2) / PP(P0)', title='pulse amplification')
    for j, (lab, mk) in enumerate((('arch (P1)', 's'), ('iliac bifurcation (P2)', 'o'))):
        ax[1].plot(path_over_pwv_ms[j], foot_delay_ms[j], mk, label=lab)
    lim = [0, float(np.nanmax(foot_delay_ms[1])) * 1.1]
    ax[1].plot(lim, lim, 'k--', lw=0.8, label='identity')
    ax[1].set(
        xlabel='path / PWV (ms)',
        ylabel='foot-to-foot delay, measured (ms)',
        title='delays from the root',
    )
    ax[1].legend(fontsize=8)
    x = np.arange(len(pwv)) + 1
    ax[2].bar(x - 0.2, map_change_mmhg, 0.4, label='mean P2 − P0')
    ax[2].bar(x + 0.2, dbp_change_mmhg, 0.4, label='diastolic P2 − P0')
    ax[2].axhline(0, color='k', lw=0.8)
    ax[2].set(xlabel='subject', ylabel='change root → outlet (mmHg)', title='levels')
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    _save(fig, path)


def plot_time_domain(
    path: Path, rows: dict[str, dict[str, dict[str, float]]], names: list[str], change: float
) -> None:
    """Two heat maps (parameter -change, +change) of ``rows[param][f'{c:+.0%}'][feature]``,
    the % change of each feature in ``names``."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), sharey=True)
    for ax, key in zip(axes, (f'{-change:+.0%}', f'{change:+.0%}')):
        grid = np.array([[rows[p][key][n] for n in names] for p in rows])
        lim = np.nanmax(np.abs(grid)) or 1.0
        im = ax.imshow(grid, cmap='RdBu_r', vmin=-lim, vmax=lim, aspect='auto')
        ax.set_xticks(
            range(len(names)),
            [feature_label(n) for n in names],
            rotation=60,
            ha='right',
            fontsize=8,
        )
        ax.set_yticks(range(len(rows)), list(rows))
        ax.set_title(f'parameter {key}: change of feature (%)')
        fig.colorbar(im, ax=ax, label='change (%)')
    _save(fig, path)


_DECOMPOSITION_UNITS = {
    'force': ('N', 1),
    'scale_displacement': ('µm', 1e6),
    'wrist_displacement': ('µm', 1e6),
    'wrist_acceleration': ('mm/s²', 1e3),
}


def plot_decomposition(
    path: Path,
    parts: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    onset: float,
    fs: float,
    duration: float,
) -> None:
    """Total, ascending and descending part of each signal (``parts[name]``, SI units, keys
    of ``_DECOMPOSITION_UNITS``) from 50 ms before the beat onset (sample ``onset``, at
    ``fs`` Hz) to the end of the beat (``duration`` s)."""
    lo, hi = int(onset - 0.05 * fs), int(onset + duration * fs)
    t = (np.arange(lo, hi) - onset) / fs * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
    for ax, (name, (tot, a, d)) in zip(axes, parts.items()):
        unit, k = _DECOMPOSITION_UNITS[name]
        ax.plot(t, tot[lo:hi] * k, 'k', label='total')
        ax.plot(t, a[lo:hi] * k, 'tab:blue', label='ascending (−A_A(P0−P1))')
        ax.plot(t, d[lo:hi] * k, 'tab:orange', label='descending (A_D(P1−P2))')
        ax.set_ylabel(f'{name.replace("_", " ")} ({unit})', fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, framealpha=0.85)
    axes[-1].set_xlabel('time after beat onset (ms)')
    fig.suptitle('decomposition of the representative beat (Fig. 4)')
    _save(fig, path)


def plot_pwv_ppa(path: Path, rows: dict[str, Any]) -> None:
    """Feature change (%, from the middle step) against the PWV and the PPA change (%):
    ``rows['pwv']`` / ``rows['ppa']`` hold ``steps`` (fractions) and ``values`` (feature
    name -> one value per step); intervals (names ending in 'ms') above, amplitudes below.
    A perturbation without steps leaves its column empty."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for col, which in enumerate(('pwv', 'ppa')):
        steps = np.asarray(rows[which]['steps'])
        if not steps.size:
            continue
        for row, kind in enumerate(('ms', 'amp')):
            ax = axes[row, col]
            for n, values in rows[which]['values'].items():
                if (kind == 'ms') == n.endswith('ms'):
                    v = np.asarray(values)
                    ax.plot(
                        steps * 100,
                        100 * (v / v[len(v) // 2] - 1),
                        'o-',
                        label=feature_label(n),
                        ms=3,
                    )
            ax.set_xlabel(f'{which.upper()} change (%)')
            ax.set_ylabel('feature change (%)')
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, framealpha=0.85, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    fig.suptitle('PWV and PPA perturbations (Fig. 5)')
    _save(fig, path)
