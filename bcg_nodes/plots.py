"""Figures: a recording's representative beat (the ensemble average ± SD of its valid beats,
waves marked, missing ones named) and the whole recording (pressure, BCG, onsets, J waves,
flagged spans, heart rate); one beat through the model (like the paper's Fig. 2 and 3), the
sensitivity functions (eq. 3) and a calibration's convergence (eq. 4).

Units on every axis: pressure in mmHg (converted here, at the edge), force in N,
displacement in µm, acceleration in mm/s², time in ms after the beat onset.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from bcg_nodes.core import calibration, sensitivity  # noqa: E402
from bcg_nodes.core.analysis import BeatRecord  # noqa: E402
from bcg_nodes.core.averaging import aligned_beats, ensemble_mean_sd  # noqa: E402
from bcg_nodes.core.body import BodyParams  # noqa: E402
from bcg_nodes.core.errors import InputError  # noqa: E402
from bcg_nodes.core.pipeline import Simulation  # noqa: E402
from bcg_nodes.core.spans import FlaggedSpan  # noqa: E402
from bcg_nodes.core.units import pa_to_mmhg  # noqa: E402

__all__ = [
    'Segment',
    'beat_figure',
    'plot_beat',
    'plot_compare',
    'plot_convergence',
    'plot_fit',
    'plot_limb_bcg',
    'plot_pressures_and_force',
    'plot_recording',
    'plot_sensitivities',
    'plot_soak',
    'plot_table2',
    'recording_figure',
    'segments_from_streams',
]

Segment = tuple[int, Simulation]
"""A run of a recording's signals: (stream sample index of the Simulation's sample 0, the
signals). Beats' ``onset_time`` (s) counts from stream index 0."""

# (Simulation attribute, axis label, scale to the plotted unit, BeatRecord field)
_PANELS = (
    ('force', 'force BCG (N)', 1.0, 'force'),
    ('scale_displacement', 'scale BCG (µm)', 1e6, 'scale'),
    ('wrist_displacement', 'wrist displacement (µm)', 1e6, None),
    ('wrist_acceleration', 'wrist BCG (mm/s²)', 1e3, 'wrist'),
)
_PRESSURES = (('p0', 'P0 inlet'), ('p1', 'P1 arch'), ('p2', 'P2 outlet'))
_LEGEND = {'fontsize': 8, 'framealpha': 0.85, 'loc': 'upper left', 'bbox_to_anchor': (1.01, 1.0)}
"""Every figure's legend: outside the data, to the right of its panel, 8 pt."""


_WAVE_KEYS = [
    Line2D([], [], marker='o', color='tab:red', ls='-', label='wave: mean, bar ± SD of time'),
    Line2D(
        [],
        [],
        marker='o',
        color='tab:red',
        mfc='white',
        ls='none',
        label='wave missing in most beats',
    ),
]


def _segments(signals: Simulation | Sequence[Segment]) -> list[Segment]:
    return [(0, signals)] if isinstance(signals, Simulation) else list(signals)


def segments_from_streams(pressure: Any, force: Any, limb: Any) -> list[Segment]:
    """The figures' input from three chunk streams (``bcg_msgs_py`` stream reports: pressure,
    force, limb BCG), one :data:`Segment` per run of samples all three cover; the force
    components, not in those streams, are NaN."""
    out: list[Segment] = []
    for p in pressure.segments:
        lo, hi = p.first_sample_index, p.first_sample_index + p.n_samples
        for f in force.segments:
            for b in limb.segments:
                a = max(lo, f.first_sample_index, b.first_sample_index)
                z = min(hi, f.first_sample_index + f.n_samples, b.first_sample_index + b.n_samples)
                if z - a < 2:
                    continue

                def cut(seg: Any, name: str, a: int = a, z: int = z) -> np.ndarray:
                    k = a - seg.first_sample_index
                    return np.asarray(seg.signals[name][k : k + z - a], dtype=float)

                nan = np.full(z - a, np.nan)
                sim = Simulation(
                    p.sample_rate,
                    *(cut(p, k) for k in ('p0_inlet', 'p1_arch', 'p2_outlet')),
                    cut(f, 'force'),
                    nan,
                    nan,
                    *(
                        cut(b, k)
                        for k in ('scale_displacement', 'wrist_displacement', 'wrist_acceleration')
                    ),
                )
                out.append((a, sim))
    return sorted(out, key=lambda s: s[0])


def _headline(subject: str, bag: str | Path | None, what: str) -> str:
    where = f'  ·  bag {Path(bag).name}' if bag else ''
    return f'{subject}: {what}{where}' if subject else f'{what}{where}'


@dataclass(frozen=True)
class _Ensemble:
    """The averaged beats: time grid (ms after onset, shape (n,)), the records averaged, and
    per Simulation attribute the (mean, SD) in SI units, shapes (n,)."""

    t_ms: np.ndarray
    records: list[Any]
    stats: dict[str, tuple[np.ndarray, np.ndarray]]


_ATTRS = ('p0', 'p1', 'p2', *(a for a, *_ in _PANELS))


def _ensemble(segments: list[Segment], records: Sequence[Any], pre_s: float) -> _Ensemble:
    valid = [r for r in records if r.valid]
    if not valid or not segments:
        raise InputError('no valid beat to draw')
    fs = segments[0][1].sample_rate
    n_before = int(round(pre_s * fs))
    n_after = max(2, int(round(float(np.median([r.duration for r in valid])) * fs)))
    windows, used_records = [], []
    for first, sim in segments:
        on = np.array([r.onset_time * fs - first for r in valid])
        mine = (on >= 0) & (on < sim.n_samples)
        stacked = np.stack([getattr(sim, a) for a in _ATTRS])
        w, used = aligned_beats(stacked, on[mine], n_before, n_after)
        windows.append(w)
        used_records += [r for r, u in zip((r for r, m in zip(valid, mine) if m), used) if u]
    all_w = np.concatenate(windows, axis=1)
    if not used_records:
        raise InputError('no valid beat lies whole inside the signals')
    mean, sd = ensemble_mean_sd(all_w)
    t_ms = np.arange(-n_before, n_after) / fs * 1e3
    return _Ensemble(t_ms, used_records, {a: (mean[i], sd[i]) for i, a in enumerate(_ATTRS)})


def _band(ax: plt.Axes, t: np.ndarray, mean: np.ndarray, sd: np.ndarray, scale: float, **kw: Any):
    (line,) = ax.plot(t, mean * scale, lw=1.3, gid='mean', **kw)
    ax.fill_between(
        t,
        (mean - sd) * scale,
        (mean + sd) * scale,
        color=line.get_color(),
        alpha=0.25,
        lw=0,
        gid='band',
    )
    return line


def _mark_mean_waves(ax: plt.Axes, records: Sequence[Any], field: str, scale: float) -> bool:
    """Each wave at its mean time and amplitude over the beats that have it, its time SD as
    a horizontal bar; hollow when missing in most beats, and every wave absent from some
    beats named in a note. True when a wave is hollow or absent from every beat."""
    notes = []
    hollow = False
    n = len(records)
    for label in [w.label for w in getattr(records[0], field).waves]:
        waves = [next(w for w in getattr(r, field).waves if w.label == label) for r in records]
        found = [w for w in waves if w.found]
        if len(found) < n:
            notes.append(f'{label}: not found in {n - len(found)} of {n} beats')
        most = 2 * len(found) > n
        hollow |= not most
        if not found:
            continue
        t = np.array([w.time_after_onset for w in found]) * 1e3
        a = np.array([w.amplitude for w in found]) * scale
        sd = float(t.std(ddof=1)) if t.size > 1 else 0.0
        ax.errorbar(
            [t.mean()],
            [a.mean()],
            xerr=[sd],
            fmt='o',
            ms=6,
            color='tab:red',
            mfc='tab:red' if most else 'white',
            capsize=3,
            lw=1.2,
            zorder=5,
            gid=f'wave:{label}' if most else f'missing:{label}',
        )
        ax.annotate(
            label if most else f'{label} (missing)',
            (t.mean(), a.mean()),
            textcoords='offset points',
            xytext=(0, 8 if waves[0].polarity > 0 else -14),
            ha='center',
            color='tab:red',
            fontweight='bold',
            fontsize=9,
        )
    if notes:
        ax.text(  # beside the panel, under its legend: outside the data
            1.02,
            0.02,
            '\n'.join(notes),
            transform=ax.transAxes,
            fontsize=8,
            color='tab:red',
            va='bottom',
            bbox={'facecolor': 'white', 'alpha': 0.85, 'edgecolor': 'tab:red', 'lw': 0.6},
            gid='missing-note',
        )
    return hollow


def beat_figure(
    signals: Simulation | Sequence[Segment],
    records: Sequence[Any],
    *,
    subject: str = '',
    bag: str | Path | None = None,
    source: str = '',
    pre_s: float = 0.05,
) -> Figure:
    """The representative beat: the ensemble average ± SD of the valid beats, waves marked.

    Every valid beat is aligned at its onset and cut over one common window, ``pre_s``
    before the onset to the median beat duration after it
    (:func:`bcg_nodes.core.averaging.aligned_beats`); the panels (P0/P1/P2 in mmHg, force
    in N, scale BCG in µm, wrist displacement in µm, wrist BCG in mm/s²) show the mean and a
    ± 1 SD band. Each signal's waves (I/J/K force and scale, J/K/L wrist) are drawn at their
    mean time and amplitude over the beats that have them, a horizontal bar ± 1 SD of the
    time; a wave found in at most half of the beats is hollow and labelled missing, and
    every wave absent from some beats is listed ('K: not found in 12 of 40 beats').

    Parameters
    ----------
    signals : Simulation or sequence of Segment
        The recording's signals (SI units); a Simulation alone starts at stream index 0.
    records : sequence of BeatRecord (or ``bcg_msgs/BeatFeatures`` messages)
        Every beat of the recording; the valid ones are averaged, all are counted.
    subject, bag, source : str
        Named in the title (the subject or namespace, the bag, where the signals came from).
    pre_s : float
        Window before the onset, s.

    Returns
    -------
    Figure
        Not yet saved (:func:`plot_beat` saves it).
    """
    segments = _segments(signals)
    ens = _ensemble(segments, records, pre_s)
    n, n_valid = len(ens.records), sum(1 for r in records if r.valid)
    fig = Figure(figsize=(9.5, 12), layout='constrained')
    axes = fig.subplots(5, 1, sharex=True)
    for (attr, label), colour in zip(_PRESSURES, ('tab:blue', 'tab:orange', 'tab:green')):
        _band(axes[0], ens.t_ms, *ens.stats[attr], pa_to_mmhg(1.0), color=colour, label=label)
    axes[0].fill_between([], [], [], color='0.5', alpha=0.25, label='± 1 SD')
    axes[0].set_ylabel('aortic pressure (mmHg)')
    axes[0].legend(title=f'mean of {n} beats', title_fontsize=8, **_LEGEND)
    for ax, (attr, label, scale, field) in zip(axes[1:], _PANELS):
        _band(ax, ens.t_ms, *ens.stats[attr], scale, color='k', label=f'mean of {n} beats')
        ax.fill_between([], [], [], color='k', alpha=0.25, label='± 1 SD')
        handles, _ = ax.get_legend_handles_labels()
        if field is not None:
            hollow = _mark_mean_waves(ax, ens.records, field, scale)
            handles += _WAVE_KEYS[: 2 if hollow else 1]
        ax.set_ylabel(label)
        ax.margins(y=0.12)  # room for the wave labels
        ax.legend(handles=handles, **_LEGEND)
    for ax in axes:
        ax.axvline(0.0, color='0.6', lw=0.8, ls='--')
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('time after beat onset (ms)')
    what = f'representative beat, mean ± SD of {n} beats ({n_valid} valid of {len(records)})'
    wrapped = textwrap.fill(source, 130) if source else ''
    fig.suptitle(_headline(subject, bag, what) + (f'\n{wrapped}' if source else ''), fontsize=10)
    return fig


def plot_beat(
    signals: Simulation | Sequence[Segment], records: Sequence[Any], path: str | Path, **kw: Any
) -> Path:
    """Write :func:`beat_figure` (same arguments, ``kw``) as a PNG at ``path``."""
    return _save(beat_figure(signals, records, **kw), path)


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` for drawing: unchanged when short, else min / max per bin (``max_points``
    points in all, each bin's minimum then maximum) so every peak survives the decimation."""
    if y.size <= max_points:
        return t, y
    edges = np.unique(np.linspace(0, y.size, max_points // 2 + 1).astype(int))
    starts, ends = edges[:-1], edges[1:] - 1
    lo, hi = np.fmin.reduceat(y, starts), np.fmax.reduceat(y, starts)
    return np.column_stack([t[starts], t[ends]]).ravel(), np.column_stack([lo, hi]).ravel()


_SPAN_COLOURS = ('tab:orange', 'tab:purple', 'tab:brown', 'tab:pink', 'tab:olive', 'tab:cyan')


def recording_figure(
    signals: Simulation | Sequence[Segment],
    records: Sequence[Any],
    spans: Sequence[FlaggedSpan] = (),
    *,
    subject: str = '',
    bag: str | Path | None = None,
    max_points: int = 6000,
) -> Figure:
    """The whole recording: P0 (mmHg) with the beat onsets as ticks, the scale BCG (µm) and
    wrist BCG (mm/s²) with each beat's J wave marked, and the heart rate (bpm, 60 / beat
    duration, at each onset; invalid beats hollow) over time (s from stream index 0).

    Long signals are drawn as a min / max envelope of at most ``max_points`` points
    (:func:`_envelope`), so peaks survive. Flagged spans (sample indices of the stream) are
    shaded in every panel, one colour per reason, the reasons in the legend.

    Parameters
    ----------
    signals : Simulation or sequence of Segment
        The recording's signals (SI units); a Simulation alone starts at stream index 0.
    records : sequence of BeatRecord (or ``bcg_msgs/BeatFeatures`` messages)
    spans : sequence of FlaggedSpan
    subject, bag : str
        Named in the title.
    """
    segments = _segments(signals)
    if not segments:
        raise InputError('no signals to draw')
    fs = segments[0][1].sample_rate
    fig = Figure(figsize=(13, 9.5), layout='constrained')
    ax_p, ax_s, ax_w, ax_hr = fig.subplots(4, 1, sharex=True)
    rows = (
        (ax_p, 'p0', pa_to_mmhg(1.0), 'P0 aortic pressure (mmHg)', None),
        (ax_s, 'scale_displacement', 1e6, 'scale BCG (µm)', 'scale'),
        (ax_w, 'wrist_acceleration', 1e3, 'wrist BCG (mm/s²)', 'wrist'),
    )
    for ax, attr, scale, label, field in rows:
        for k, (first, sim) in enumerate(segments):
            t = (first + np.arange(sim.n_samples)) / fs
            ax.plot(
                *_envelope(t, getattr(sim, attr) * scale, max_points),
                color='k',
                lw=0.6,
                gid='signal',
                label=label.split(' (')[0] if k == 0 else None,
            )
        ax.set_ylabel(label)
        if field is not None:
            js = [
                (r.onset_time, next(w for w in getattr(r, field).waves if w.label == 'J'))
                for r in records
            ]
            js = [(on + w.time_after_onset, w.amplitude * scale) for on, w in js if w.found]
            if js:
                x, y = np.array(js).T
                ax.plot(
                    x,
                    y,
                    'v' if field == 'scale' else '^',
                    color='tab:red',
                    ms=3,
                    ls='none',
                    gid='J',
                    label=f'J wave ({len(js)} beats)',
                )
    onsets = np.array([r.onset_time for r in records])
    ax_p.vlines(
        onsets,
        0.0,
        0.07,
        transform=ax_p.get_xaxis_transform(),
        color='tab:blue',
        lw=0.8,
        gid='onsets',
        label=f'beat onsets ({onsets.size})',
    )
    ok = np.array([bool(r.valid) for r in records], bool)
    durations = np.array([r.duration for r in records], float)
    hr = 60.0 / durations if records else np.empty(0)
    # the line breaks where valid beats do not follow each other (invalid beats, gaps)
    x, y, d = onsets[ok], hr[ok], durations[ok]
    breaks = np.flatnonzero(x[1:] - (x[:-1] + d[:-1]) > 0.5 * d[:-1]) + 1
    ax_hr.plot(
        np.insert(x, breaks, np.nan),
        np.insert(y, breaks, np.nan),
        'o-',
        ms=3,
        lw=0.9,
        color='tab:green',
        gid='hr',
        label=f'valid beats ({ok.sum()})',
    )
    if (~ok).any():
        ax_hr.plot(
            onsets[~ok],
            hr[~ok],
            'o',
            ms=4,
            mfc='white',
            color='tab:red',
            gid='hr-invalid',
            label=f'invalid beats ({(~ok).sum()})',
        )
    ax_hr.set_ylabel('heart rate (bpm)')
    ax_hr.set_xlabel('time (s)')
    colours: dict[str, str] = {}
    for span in spans:
        colour = colours.setdefault(span.reason, _SPAN_COLOURS[len(colours) % len(_SPAN_COLOURS)])
        for ax in (ax_p, ax_s, ax_w, ax_hr):
            ax.axvspan(
                span.start / fs,
                span.stop / fs,
                color=colour,
                alpha=0.25,
                lw=0,
                gid=f'span:{span.reason}',
            )
    for ax in (ax_p, ax_s, ax_w, ax_hr):
        ax.grid(alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if ax is ax_p:  # the spans' reasons once, beside the top panel
            handles += [
                Patch(color=c, alpha=0.25, label=f'flagged: {r}') for r, c in colours.items()
            ]
        ax.legend(handles=handles, **_LEGEND)
    n_valid = int(ok.sum())
    what = f'whole recording, {len(records)} beats ({n_valid} valid), {len(spans)} flagged spans'
    fig.suptitle(_headline(subject, bag, what), fontsize=10)
    return fig


def plot_recording(
    signals: Simulation | Sequence[Segment],
    records: Sequence[Any],
    path: str | Path,
    spans: Sequence[FlaggedSpan] = (),
    **kw: Any,
) -> Path:
    """Write :func:`recording_figure` (same arguments, ``kw``) as a PNG at ``path``."""
    return _save(recording_figure(signals, records, spans, **kw), path)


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
    ax_f.legend(loc='lower right', fontsize=8, framealpha=0.85)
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
    axes[0][0].legend(fontsize=8, loc='best', framealpha=0.85)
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
            ax.legend(fontsize=8, ncol=2, loc='best', framealpha=0.85)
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


_COMPARE_PANELS = {
    'scale': ('scale BCG (µm)', 1e6),
    'wrist': ('wrist BCG (mm/s²)', 1e3),
}
"""The compared signals' axis labels and the scale from SI to the plotted unit."""


def plot_compare(
    comparison: Any, path: str | Path, *, subject: str = '', bag: str | Path | None = None
) -> Path:
    """Model against measurement (:class:`bcg_nodes.core.compare.Comparison`): per compared
    signal the ensemble mean ± SD of the measured and of the modelled BCG on the same beats,
    each one's waves marked on its own mean (scale I/J/K, wrist J/K/L), r and the best lag
    in the panel's title; then the per-beat wave-timing differences (measured - model, ms)
    against the beat's onset time, invalid beats left out.

    Raises:
        InputError: no beat is valid in both (nothing to average).
    """
    ens = comparison.ensemble
    if ens is None:
        raise InputError('no beat is valid in both the model and the measurement')
    names = list(comparison.signals)
    fig, axes = plt.subplots(
        len(names) + 1, 1, figsize=(9.5, 2.9 * (len(names) + 1)), squeeze=False
    )
    t_ms = ens.times * 1e3
    for ax, name in zip(axes[:, 0], names):
        label, scale = _COMPARE_PANELS[name]
        for who, (mean, sd), record, colour in (
            ('measured', ens.measured[name], ens.measured_record, 'tab:orange'),
            ('model', ens.model[name], ens.model_record, 'tab:blue'),
        ):
            offset = float(np.mean(mean[t_ms >= 0]))  # displacement offset removed
            _band(ax, t_ms, mean - offset, sd, scale, color=colour, label=f'{who} mean ± SD')
            for w in getattr(record, name).waves:
                if not w.found:
                    continue
                ax.plot(
                    [w.time_after_onset * 1e3],
                    [(w.amplitude - offset) * scale],
                    'v' if w.polarity < 0 else '^',
                    color=colour,
                    mec='black',
                    ms=7,
                    zorder=5,
                    gid=f'{who}:{w.label}',
                )
                ax.annotate(
                    w.label,
                    (w.time_after_onset * 1e3, (w.amplitude - offset) * scale),
                    textcoords='offset points',
                    xytext=(0, 8 if w.polarity > 0 else -14),
                    ha='center',
                    color=colour,
                    fontweight='bold',
                    fontsize=9,
                )
        s = ens.signals[name]
        ratios = ', '.join(f'{p.key} ×{p.amplitude_ratio:.2f}' for p in s.pairs)
        ax.set_title(
            f'{name}: r = {s.correlation:.3f}, best lag {s.lag_s * 1e3:+.1f} ms '
            f'(r {s.lag_correlation:.3f}); measured/model {ratios}',
            fontsize=9,
        )
        ax.axvline(0, color='0.5', lw=0.8, ls=':')
        ax.set_ylabel(label + ', mean removed')
        ax.set_xlabel('time after the aortic foot (ms)')
        ax.grid(alpha=0.3)
        ax.legend(**_LEGEND)
    ax = axes[-1, 0]
    markers = {'scale': 'o', 'wrist': 's'}
    valid = comparison.valid_beats
    for name in names:
        labels = [w.label for w in valid[0].signals[name].waves] if valid else []
        for i, label in enumerate(labels):
            t = np.array([b.onset_time for b in valid])
            d = np.array([b.signals[name].waves[i].difference_s for b in valid]) * 1e3
            ax.plot(t, d, markers[name], ms=4, ls='-', lw=0.6, label=f'{name} {label}')
    ax.axhline(0, color='0.3', lw=0.8)
    ax.set_xlabel('beat onset (s)')
    ax.set_ylabel('measured - model (ms)')
    ax.set_title(
        f'wave timing per beat ({len(valid)} valid of {len(comparison.beats)})', fontsize=9
    )
    ax.grid(alpha=0.3)
    ax.legend(ncols=2, **_LEGEND)
    fig.suptitle(
        _headline(subject, bag, f'model against measurement: ensemble of {ens.n_beats} beats'),
        fontsize=10,
    )
    fig.tight_layout()
    return _save(fig, path)


def plot_fit(
    result: Any,
    measured: Any,
    table1: dict[str, np.ndarray],
    path: str | Path,
    *,
    subject: str = '',
    bag: str | Path | None = None,
) -> Path:
    """A fit to one person (:class:`bcg_nodes.core.fit.FitResult`) over its measured ensemble
    (:class:`bcg_nodes.core.fit.MeasuredEnsemble`): per fitted signal the measured mean ± SD,
    the fitted model (its offset and time shift in) and the Table 1 model (``table1``, SI,
    on the ensemble's samples; moved by its mean difference from the measured mean), in µm
    and mm/s² against ms after the aortic foot; the fitted values and the residual in the
    title."""
    names = list(result.signals)
    fig, axes = plt.subplots(len(names), 1, figsize=(9.5, 3.0 * len(names)), squeeze=False)
    t_ms = measured.time * 1e3
    for ax, name in zip(axes[:, 0], names):
        label, scale = _COMPARE_PANELS[name]
        mean = getattr(measured, name)
        sd = getattr(measured, f'sd_{name}')
        _band(
            ax,
            t_ms,
            mean,
            np.zeros_like(mean) if sd is None else sd,
            scale,
            color='tab:orange',
            label=f'measured mean ± SD ({measured.n_beats} beats)',
        )
        ax.plot(t_ms, result.fitted[name] * scale, color='tab:blue', lw=1.3, label='fitted model')
        if name in table1:
            ref = np.asarray(table1[name], dtype=float)
            ref = ref + float(np.mean(mean - ref))
            ax.plot(t_ms, ref * scale, color='0.35', lw=1.0, ls='--', label='Table 1 model')
        ax.axvline(0, color='0.5', lw=0.8, ls=':')
        ax.set_title(f'{name}: residual {100 * result.residual[name]:.1f} % RMS', fontsize=9)
        ax.set_ylabel(label)
        ax.set_xlabel('time after the aortic foot (ms)')
        ax.grid(alpha=0.3)
        ax.legend(**_LEGEND)
    table = BodyParams()
    fitted = ', '.join(
        f'{n} {getattr(result.params, n):.4g} '
        f'(×{getattr(result.params, n) / getattr(table, n):.2f} Table 1)'
        for n in result.free
    )
    fig.suptitle(_headline(subject, bag, f'fit ({result.form}): {fitted}'), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
