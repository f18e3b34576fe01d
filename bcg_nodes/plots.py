"""Figures: one beat through the model (like the paper's Fig. 3), and a beat's detected waves.

Units on every axis: pressure in mmHg (converted here, at the edge), force in N,
displacement in µm, acceleration in mm/s², time in ms after the beat onset.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcg_nodes.core.analysis import BeatRecord  # noqa: E402
from bcg_nodes.core.pipeline import Simulation  # noqa: E402
from bcg_nodes.core.units import pa_to_mmhg  # noqa: E402

__all__ = ['plot_beat']

# (Simulation attribute, axis label, scale to the plotted unit, BeatRecord field)
_PANELS = (
    ('force', 'force BCG (N)', 1.0, 'force'),
    ('scale_displacement', 'scale displacement (µm)', 1e6, 'scale'),
    ('wrist_displacement', 'wrist displacement (µm)', 1e6, None),
    ('wrist_acceleration', 'wrist acceleration (mm/s²)', 1e3, 'wrist'),
)


def plot_beat(sim: Simulation, onset_index: float, end_index: float, path: str | Path, *,
              record: BeatRecord | None = None, title: str = '') -> Path:
    """Draw one beat: P0/P1/P2, force, scale and wrist displacement, wrist acceleration.

    Parameters
    ----------
    sim : Simulation
    onset_index, end_index : float
        The beat, as (fractional) sample indices into ``sim``'s arrays.
    path : str or Path
        PNG to write.
    record : BeatRecord, optional
        When given, the detected waves are marked and labelled on their signals.
    """
    fs = sim.sample_rate
    lo = max(0, int(onset_index - 0.05 * fs))
    hi = min(sim.n_samples, int(np.ceil(end_index)) + 1)
    t_ms = (np.arange(lo, hi) - onset_index) / fs * 1e3
    fig, axes = plt.subplots(5, 1, figsize=(7, 11), sharex=True)
    ax = axes[0]
    for name, label in (('p0', 'P0 inlet'), ('p1', 'P1 arch'), ('p2', 'P2 outlet')):
        ax.plot(t_ms, pa_to_mmhg(getattr(sim, name)[lo:hi]), label=label)
    ax.set_ylabel('aortic pressure (mmHg)')
    ax.legend(loc='upper right', fontsize=8)
    for ax, (attr, label, scale, field) in zip(axes[1:], _PANELS):
        ax.plot(t_ms, getattr(sim, attr)[lo:hi] * scale, color='k', lw=1.2)
        ax.set_ylabel(label)
        if record is not None and field is not None:
            _mark(ax, getattr(record, field).waves, scale)
    for ax in axes:
        ax.axvline(0.0, color='0.6', lw=0.8, ls='--')
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('time after beat onset (ms)')
    fig.suptitle(title or 'one beat through the model')
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _mark(ax: plt.Axes, waves: Sequence, scale: float) -> None:
    for w in waves:
        if not w.found:
            continue
        t, y = w.time_after_onset * 1e3, w.amplitude * scale
        ax.plot([t], [y], 'o', color='tab:red', ms=5)
        ax.annotate(w.label, (t, y), textcoords='offset points',
                    xytext=(0, 7 if w.polarity > 0 else -13), ha='center', color='tab:red',
                    fontweight='bold')


def plot_soak(hours: Sequence[float], rss_mb: Sequence[float], features: Sequence[int],
              path: str | Path, *, title: str = 'soak') -> Path:
    """Peak RSS (MB) and beat features against hours of data replayed (one point per block).

    Parameters
    ----------
    hours : sequence of float
        Data replayed so far (h), one entry per generation block.
    rss_mb : sequence of float
        Peak resident set size of the process at that point (MB).
    features : sequence of int
        BeatFeatures messages received so far.
    path : str or Path
        PNG written here.
    """
    fig, (ax_mem, ax_beats) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax_mem.plot(hours, rss_mb, lw=1.2)
    ax_mem.set_ylabel('peak RSS (MB)')
    lo = min(rss_mb) if len(rss_mb) else 0.0
    ax_mem.set_ylim(lo - 5, max(max(rss_mb, default=lo), lo + 20) + 5)
    ax_mem.grid(alpha=0.3)
    ax_beats.plot(hours, features, lw=1.2, color='tab:green')
    ax_beats.set_ylabel('features (beats)')
    ax_beats.set_xlabel('data replayed (h at 1 kHz)')
    ax_beats.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
