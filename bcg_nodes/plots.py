"""Figures: one beat through the model (like the paper's Fig. 3), a beat's detected waves,
the sensitivity functions (eq. 3) and a calibration's convergence (eq. 4).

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
from matplotlib.figure import Figure  # noqa: E402

from bcg_nodes.core import calibration, sensitivity  # noqa: E402
from bcg_nodes.core.analysis import BeatRecord  # noqa: E402
from bcg_nodes.core.body import BodyParams  # noqa: E402
from bcg_nodes.core.pipeline import Simulation  # noqa: E402
from bcg_nodes.core.units import pa_to_mmhg  # noqa: E402

__all__ = [
    'plot_beat',
    'plot_convergence',
    'plot_limb_bcg',
    'plot_pressures_and_force',
    'plot_sensitivities',
    'plot_soak',
    'plot_table2',
]

# (Simulation attribute, axis label, scale to the plotted unit, BeatRecord field)
_PANELS = (
    ('force', 'force BCG (N)', 1.0, 'force'),
    ('scale_displacement', 'scale displacement (µm)', 1e6, 'scale'),
    ('wrist_displacement', 'wrist displacement (µm)', 1e6, None),
    ('wrist_acceleration', 'wrist acceleration (mm/s²)', 1e3, 'wrist'),
)


def plot_beat(
    sim: Simulation,
    onset_index: float,
    end_index: float,
    path: str | Path,
    *,
    record: BeatRecord | None = None,
    title: str = '',
) -> Path:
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
        ax.annotate(
            w.label,
            (t, y),
            textcoords='offset points',
            xytext=(0, 7 if w.polarity > 0 else -13),
            ha='center',
            color='tab:red',
            fontweight='bold',
        )


def plot_soak(
    hours: Sequence[float],
    rss_mb: Sequence[float],
    features: Sequence[int],
    path: str | Path,
    *,
    title: str = 'soak',
) -> Path:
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


def _beat_window(sim: Simulation, onset_index: float, end_index: float) -> tuple[slice, np.ndarray]:
    fs = sim.sample_rate
    lo = max(0, int(onset_index - 0.05 * fs))
    hi = min(sim.n_samples, int(np.ceil(end_index)) + 1)
    return slice(lo, hi), (np.arange(lo, hi) - onset_index) / fs * 1e3


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pressures_and_force(
    sim: Simulation,
    onset_index: float,
    end_index: float,
    path: str | Path,
    *,
    record: BeatRecord | None = None,
    title: str = '',
) -> Path:
    """Like the paper's Fig. 2: P0, P1, P2 (mmHg) and the force BCG (N) over one beat.

    The force is drawn with its ascending (−A_A(P0−P1)) and descending (A_D(P1−P2))
    components (eq. 1); with ``record`` the force waves I, J, K are marked on it. Time in
    ms from the P0 foot (``onset_index``, a fractional sample index into ``sim``).
    """
    win, t_ms = _beat_window(sim, onset_index, end_index)
    fig, (ax_p, ax_f) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for name, label in (('p0', 'P0 aortic root'), ('p1', 'P1 arch'), ('p2', 'P2 iliac outlet')):
        ax_p.plot(t_ms, pa_to_mmhg(getattr(sim, name)[win]), label=label)
    ax_p.set_ylabel('aortic pressure (mmHg)')
    ax_p.legend(loc='upper right', fontsize=8)
    ax_f.plot(t_ms, sim.force[win], 'k', lw=1.4, label='force BCG F')
    ax_f.plot(t_ms, sim.force_ascending[win], color='tab:blue', lw=1, label='ascending −A_A(P0−P1)')
    ax_f.plot(
        t_ms, sim.force_descending[win], color='tab:orange', lw=1, label='descending A_D(P1−P2)'
    )
    ax_f.set_ylabel('force BCG (N, headward +)')
    ax_f.legend(loc='lower right', fontsize=7)
    if record is not None:
        _mark(ax_f, record.force.waves, 1.0)
    for ax in (ax_p, ax_f):
        ax.axvline(0.0, color='0.6', lw=0.8, ls='--')
        ax.grid(alpha=0.3)
    ax_f.set_xlabel('time after the P0 foot (ms)')
    fig.suptitle(title or 'aortic pressures and force BCG over one beat (cf. Fig. 2)')
    fig.tight_layout()
    return _save(fig, path)


def plot_limb_bcg(
    sim: Simulation,
    onset_index: float,
    end_index: float,
    path: str | Path,
    *,
    record: BeatRecord | None = None,
    title: str = '',
) -> Path:
    """Like the paper's Fig. 3: one beat of scale displacement (µm, waves I, J, K) and wrist
    acceleration (mm/s², waves J, K, L), time in ms from the P0 foot."""
    win, t_ms = _beat_window(sim, onset_index, end_index)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for ax, (attr, label, scale, fld) in zip(axes, (_PANELS[1], _PANELS[3])):
        ax.plot(t_ms, getattr(sim, attr)[win] * scale, color='k', lw=1.2)
        ax.set_ylabel(label)
        if record is not None:
            _mark(ax, getattr(record, fld).waves, scale)
        ax.axvline(0.0, color='0.6', lw=0.8, ls='--')
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('time after the P0 foot (ms)')
    fig.suptitle(title or 'scale and wrist BCG over one beat (cf. Fig. 3)')
    fig.tight_layout()
    return _save(fig, path)


#: Table 2 feature-name suffix -> (panel title, axis label)
_T2_UNITS = {
    'ms': ('intervals', 'interval (ms)'),
    'um': ('scale amplitudes', 'amplitude (µm)'),
    'mm/s2': ('wrist amplitudes', 'amplitude (mm/s²)'),
}


def plot_table2(
    series: dict[str, dict[str, tuple[float, float] | None]], path: str | Path, *, title: str = ''
) -> Path:
    """Table 2 as a plot: grouped mean ± SE error bars, one panel per unit.

    Parameters
    ----------
    series : dict
        Row label (e.g. 'ours, calibrated', 'paper model', 'paper experiment') -> feature
        name ('scale I-J ms', 'wrist K-L mm/s2', ...) -> (mean, SE) in the unit the name ends
        with, or None / missing when that row has no value. Features are taken in the
        order they first appear.
    path : str or Path
        PNG to write.
    """
    names: list[str] = []
    for row in series.values():
        names += [n for n in row if n not in names]
    units = [u for u in _T2_UNITS if any(n.endswith(' ' + u) for n in names)]
    fig, axes = plt.subplots(
        1,
        len(units),
        figsize=(4.6 * len(units) + 1, 4.6),
        squeeze=False,
        gridspec_kw={'width_ratios': [sum(n.endswith(' ' + u) for n in names) for u in units]},
    )
    width = 0.8 / max(1, len(series))
    colours = ('tab:blue', 'tab:gray', 'tab:green', 'tab:orange', 'tab:purple')
    for ax, unit in zip(axes[0], units):
        feats = [n for n in names if n.endswith(' ' + unit)]
        x = np.arange(len(feats))
        for k, (label, row) in enumerate(series.items()):
            vals = [row.get(n) for n in feats]
            m = np.array([v[0] if v and v[0] is not None else np.nan for v in vals], float)
            e = np.array([v[1] if v and v[1] is not None else np.nan for v in vals], float)
            off = (k - (len(series) - 1) / 2) * width
            ax.errorbar(
                x + off,
                m,
                yerr=np.nan_to_num(e),
                fmt='o',
                ms=5,
                capsize=3,
                color=colours[k % len(colours)],
                label=label,
            )
        ax.set_xticks(x, [n[: -len(unit) - 1] for n in feats], rotation=30, ha='right', fontsize=8)
        ax.set_title(_T2_UNITS[unit][0], fontsize=10)
        ax.set_ylabel(_T2_UNITS[unit][1])
        ax.grid(alpha=0.3, axis='y')
    axes[0][0].legend(fontsize=7, loc='best')
    fig.suptitle(title or 'Table 2: mean ± SE over subjects')
    fig.tight_layout()
    return _save(fig, path)


def plot_sensitivities(
    params: BodyParams,
    path: str | Path,
    band: Sequence[float] = sensitivity.DEFAULT_BAND,
    outputs: Sequence[str] = ('x5', 'a2'),
    f_range: Sequence[float] = (0.1, 100.0),
) -> Path:
    """Bode magnitude plots of the sensitivity functions (eq. 3), saved as PNG.

    One row per output, one panel per parameter group (masses, dampers, springs):
    :math:`|S_\\theta(jf)|` against frequency in Hz, both axes logarithmic, the band shaded.

    Parameters
    ----------
    params : BodyParams
        Nominal values.
    path : str or Path
        PNG file to write (parent directories are created).
    band : (float, float), optional
        Band in Hz to shade (default 0.5-25, where the BCG has its energy).
    outputs : sequence of str, optional
        Outputs, one row each; default scale ``"x5"`` and wrist acceleration ``"a2"``.
    f_range : (float, float), optional
        Plotted frequencies, Hz (default 0.1-100).

    Returns
    -------
    Path
        The written file.
    """
    lo, hi = sensitivity.check_band(band)
    f0, f1 = sensitivity.check_band(f_range)
    f = np.geomspace(f0, f1, 1500)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    titles = {'mass': 'masses', 'damping': 'dampers', 'stiffness': 'springs'}
    fig = Figure(figsize=(13, 3.6 * len(outputs)))
    axes = fig.subplots(len(outputs), 3, sharex=True, squeeze=False)
    for row, output in enumerate(outputs):
        sens = sensitivity.sensitivity(params, f, output)
        for col, (group, names) in enumerate(sensitivity.GROUPS.items()):
            ax = axes[row, col]
            for name in names:
                mag = np.abs(sens[name])
                ax.loglog(f, np.where(mag > 0, mag, np.nan), label=f'${name[0]}_{{{name[1:]}}}$')
            ax.axvspan(lo, hi, color='0.92', zorder=0)
            ax.set_ylim(1e-4, None)
            ax.grid(True, which='both', alpha=0.3)
            label = sensitivity.OUTPUT_LABELS.get(output, output)
            ax.set_title(f'{label}: {titles[group]}', fontsize=9)
            ax.legend(fontsize=7, ncol=2, loc='best')
            if col == 0:
                ax.set_ylabel(r'$|S_\theta(jf)|$ (dimensionless)')
            if row == len(outputs) - 1:
                ax.set_xlabel('frequency $f$ (Hz)')
    fig.suptitle(f'Parametric sensitivity functions, eq. 3 (shaded: band {lo:g}-{hi:g} Hz)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_convergence(result: calibration.CalibrationResult, path: str | Path) -> Path:
    """Save a PNG: J vs iteration (log y) and each free parameter vs iteration.

    Parameters are drawn relative to their start (``theta / theta_0``, log y), with the
    bounds dashed; a dotted line marks where a polish stage begins. ``J = 0`` (an exact
    fit) is drawn at a tenth of the smallest positive J. Returns the path written.
    """
    path = Path(path)
    it = np.array([h.iteration for h in result.history])
    j = np.array([h.j for h in result.history])
    floor = max(float(np.min(j[j > 0])) if np.any(j > 0) else 1e-300, 1e-300) * 0.1
    fig = Figure(figsize=(7.0, 6.0), layout='constrained')
    ax_j, ax_p = fig.subplots(2, 1, sharex=True)
    ax_j.semilogy(it, np.maximum(j, floor), 'o-', ms=3)
    ax_j.set_ylabel('J (eq. 4)')
    ax_j.set_title(
        f'calibration ({result.method}): J {result.j_before:.3g} -> {result.j_after:.3g}'
    )
    ax_j.grid(True, which='both', alpha=0.3)
    for name in result.free:
        start = getattr(result.initial, name)
        ratio = np.array([h.values[name] for h in result.history]) / start
        (line,) = ax_p.semilogy(
            it,
            ratio,
            'o-',
            ms=3,
            label=f'{name} (start {start:.4g}, end {getattr(result.params, name):.4g})',
        )
        for b in result.bounds[name]:
            ax_p.axhline(b / start, color=line.get_color(), ls='--', lw=0.8, alpha=0.5)
    polish = [h.iteration for h in result.history if h.stage == 'polish']
    if polish:
        for ax in (ax_j, ax_p):
            ax.axvline(polish[0] - 0.5, color='0.5', lw=0.8, ls=':')
        ax_j.annotate(
            'polish',
            (polish[0], 1.0),
            xycoords=('data', 'axes fraction'),
            va='top',
            fontsize='small',
            color='0.4',
        )
    ax_p.set_xlabel('iteration')
    ax_p.set_ylabel('parameter / start')
    ax_p.grid(True, which='both', alpha=0.3)
    ax_p.legend(fontsize='small')
    fig.savefig(path, dpi=100)
    return path
