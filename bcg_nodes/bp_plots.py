"""Figures of the BP-feature estimates (issue 17): a recording's estimates over time
(``bcg estimate BAG --png``), the evaluation's Bland-Altman plots and estimates beside
their truth over a recording (``bcg estimate evaluate``).

Units on every axis, converted here at the edge from the SI the core gives: PWV in m/s,
PTT in ms, pressures in mmHg, time in s. Every figure is written atomically: drawn into a
hidden sibling ``.NAME.partial-PID.png`` and renamed into place when complete (the rule of
:mod:`bcg_msgs_py.output`; the caller checks the path first with ``check_file_output``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcg_msgs_py.output import fsync_dir  # noqa: E402
from bcg_nodes.bp_summary import SHOWN, shown  # noqa: E402
from bcg_nodes.core.errors import InputError  # noqa: E402

__all__ = ['SHOWN', 'plot_bland_altman', 'plot_estimates', 'plot_traces', 'save_atomic', 'shown']

_SENSOR_COLOURS = {'scale': 'tab:blue', 'wrist': 'tab:orange', 'both': 'tab:green'}
_LEGEND = {'fontsize': 8, 'framealpha': 0.85, 'loc': 'upper left', 'bbox_to_anchor': (1.01, 1.0)}
_MAX_POINTS = 4000  # per sensor and panel (a random subset beyond)


def _axis_label(name: str) -> str:
    label, unit = SHOWN[name]
    return f'{label} ({unit})' if unit else label


def save_atomic(fig: plt.Figure, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` to ``path`` through a hidden sibling renamed into place; closes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.parent / f'.{path.stem}.partial-{os.getpid()}{path.suffix}'
    try:
        fig.savefig(staged, dpi=dpi)
        os.replace(staged, path)
    except BaseException:
        staged.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    fsync_dir(path.parent)
    return path


def plot_estimates(
    columns: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    readings: Sequence[float] = (),
    title: str = '',
) -> Path:
    """A recording's per-beat estimates over time: PWV, PTT, PP and (when calibrated) DBP /
    SBP, each valid value with its ±1 SD bar, readings as vertical lines.

    Parameters
    ----------
    columns : mapping
        :func:`bcg_nodes.core.bp_estimator.as_arrays` of the estimates (SI).
    readings : sequence of float
        The readings' times, s.

    Raises
    ------
    InputError
        No valid estimate to draw.
    """
    t = np.asarray(columns['onset_time'], dtype=float)
    panels = [('pwv',), ('ptt',), ('pp',)]
    if np.asarray(columns['dbp_valid']).any():
        panels.append(('sbp', 'dbp'))
    if not any(np.asarray(columns[f'{n[0]}_valid']).any() for n in panels):
        raise InputError('no valid estimate to draw')
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.2 * len(panels) + 0.6), sharex=True)
    for ax, names in zip(np.atleast_1d(axes), panels):
        for name in names:
            ok = np.asarray(columns[f'{name}_valid'], dtype=bool)
            cal = ok & np.asarray(columns[f'{name}_calibrated'], dtype=bool)
            for sel, style, what in ((ok & ~cal, 'o', 'uncalibrated'), (cal, 's', 'calibrated')):
                if sel.any():
                    ax.errorbar(
                        t[sel],
                        shown(name, columns[name][sel]),
                        yerr=shown(name, columns[f'{name}_sd'][sel]),
                        fmt=style,
                        ms=3,
                        lw=0.6,
                        alpha=0.8,
                        label=f'{SHOWN[name][0]} {what}',
                    )
        for r in readings:
            ax.axvline(r, color='k', ls='--', lw=0.8)
        ax.set_ylabel(_axis_label(names[0]) if len(names) == 1 else 'pressure (mmHg)')
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(**_LEGEND)
    np.atleast_1d(axes)[-1].set_xlabel('time (s)' + ('; dashed: readings' if readings else ''))
    fig.suptitle(title or 'BP-feature estimates per beat (mean ± 1 SD)', fontsize=10)
    fig.tight_layout()
    return save_atomic(fig, path)


def plot_bland_altman(
    panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray, Mapping[str, Any]]]],
    path: str | Path,
    *,
    title: str,
    rng: int = 0,
) -> Path:
    """Bland-Altman plots, one panel per estimate (e.g. PWV and PP), points and limits by
    sensor.

    Parameters
    ----------
    panels : mapping estimate -> sensor -> (estimate, reference, agreement)
        Paired values (SI, shape (n,)) and their :class:`~bcg_nodes.core.agreement.Agreement`
        dict (``bias``, ``loa_low``, ``loa_high``, SI).

    Raises
    ------
    InputError
        No panel has any pair.
    """
    names = [n for n, by in panels.items() if any(len(v[0]) for v in by.values())]
    if not names:
        raise InputError('no pair to draw')
    gen = np.random.default_rng(rng)
    fig, axes = plt.subplots(1, len(names), figsize=(6.2 * len(names), 4.4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for sensor, (est, ref, stats) in panels[name].items():
            e, r = shown(name, est), shown(name, ref)
            if e.size == 0:
                continue
            if e.size > _MAX_POINTS:
                keep = gen.choice(e.size, _MAX_POINTS, replace=False)
                e, r = e[keep], r[keep]
            colour = _SENSOR_COLOURS.get(sensor, 'tab:gray')
            ax.scatter((e + r) / 2, e - r, s=4, alpha=0.35, color=colour, lw=0)
            bias = stats.get('bias')
            if bias is None:
                continue
            lo, hi = stats['loa_low'], stats['loa_high']
            b, lo, hi = (float(shown(name, x)) for x in (bias, lo, hi))
            unit = SHOWN[name][1]
            ax.axhline(b, color=colour, lw=1.2, label=f'{sensor}: bias {b:.2f} {unit}')
            ax.axhline(lo, color=colour, lw=0.8, ls='--', label=f'{sensor}: LoA {lo:.2f}, {hi:.2f}')
            ax.axhline(hi, color=colour, lw=0.8, ls='--')
        ax.axhline(0.0, color='k', lw=0.5)
        label = _axis_label(name)
        ax.set_xlabel(f'mean of estimate and truth: {label}')
        ax.set_ylabel(f'estimate - truth: {label}')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='best', framealpha=0.85)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_atomic(fig, path)


def plot_traces(
    beat: np.ndarray,
    panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
    path: str | Path,
    *,
    title: str,
) -> Path:
    """Estimates beside their truth over a recording, one panel per estimate.

    Parameters
    ----------
    beat : ndarray, shape (n,)
        The x axis: beat number within the person.
    panels : mapping estimate -> label -> (values, valid)
        SI values (n,) and their validity (n,); the label ``'truth'`` is drawn as a line.

    Raises
    ------
    InputError
        Nothing valid to draw.
    """
    names = [n for n, by in panels.items() if any(np.asarray(v[1]).any() for v in by.values())]
    if not names:
        raise InputError('nothing valid to draw')
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.6 * len(names) + 0.6), sharex=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        for label, (values, valid) in panels[name].items():
            ok = np.asarray(valid, dtype=bool)
            y = shown(name, np.where(ok, values, np.nan))
            if label == 'truth':
                ax.plot(beat, y, color='k', lw=1.0, label='truth (the real BP)')
            else:
                colour = _SENSOR_COLOURS.get(label, None)
                ax.plot(beat[ok], y[ok], '.', ms=3, alpha=0.7, color=colour, label=label)
        ax.set_ylabel(_axis_label(name))
        ax.grid(alpha=0.3)
        ax.legend(**_LEGEND)
    np.atleast_1d(axes)[-1].set_xlabel('beat')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_atomic(fig, path)
