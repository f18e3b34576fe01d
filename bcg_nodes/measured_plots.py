"""The figure of a measured recording: its BCG with the beats and waves marked, the beat
intervals, and the ensemble average of its beats.

Panels, top to bottom: each BCG signal over the recording (raw less its median, grey; the
band-pass the waves are read on, :mod:`bcg_nodes.core.bcg_filter`, black), the beat
references (J peaks, R peaks or BP feet: a tick per beat, red when the beat is invalid), each
beat's J wave (dot) and flagged spans (shaded); the intervals between consecutive references
(ms) with the median and the half / double-rate lines (a detector locked on a harmonic or on
every other beat shows up there); and per signal the ensemble average ± SD of the valid beats
around the reference, band-passed, with the median time and value of each wave (I/J/K,
J/K/L) over those beats marked. Units: µm (scale), mm/s² (wrist), or the raw unit given (e.g.
counts), time in s and ms after the reference.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.averaging import aligned_beats, ensemble_mean_sd
from bcg_nodes.core.bcg_filter import BandPass, band_pass
from bcg_nodes.core.errors import InputError
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.plots import _LEGEND, _mark, _save, plt

__all__ = ['DISPLAY', 'plot_measured']

DISPLAY: Mapping[str, tuple[str, float, str]] = {
    'scale': ('scale BCG', 1e6, 'µm'),
    'wrist': ('wrist BCG', 1e3, 'mm/s²'),
}
"""Signal -> (name, factor from SI, display unit)."""

_BAND = BandPass()
_REFERENCE_NAMES = {'bcg_j': 'J peak', 'ecg_r': 'ECG R peak', 'bp_onset': 'BP foot'}


def plot_measured(
    sample_rate: float,
    signals: Mapping[str, np.ndarray],
    beats: Sequence[BeatRecord],
    path: str | Path,
    *,
    spans: Sequence[FlaggedSpan] = (),
    reference: str = 'bcg_j',
    units: Mapping[str, tuple[float, str]] | None = None,
    pre_s: float = 0.25,
    post_s: float = 0.6,
    title: str = '',
    band: BandPass = _BAND,
) -> Path:
    """Draw the figure (module docstring) and write it as a PNG; return its path.

    Parameters
    ----------
    sample_rate : float
        Hz.
    signals : mapping
        ``{'scale': x5 (m), 'wrist': ẍ2 (m/s^2)}`` (either), shape (n,), sample 0 = stream
        index 0 of the beats.
    beats : sequence of BeatRecord
        The measured beats (waves timed from the reference).
    path : str or Path
    spans : sequence of FlaggedSpan
    reference : str
        What the beats are referenced on (for the labels).
    units : mapping, optional
        ``{signal: (factor, unit)}`` replacing :data:`DISPLAY`'s (e.g. ``(1.0, 'counts')``
        for raw counts).
    pre_s, post_s : float
        The ensemble window around the reference (s).
    title : str
    band : BandPass
        The band-pass the analysis read the waves on (the black trace, the ensembles).

    Raises
    ------
    InputError
        No signal, or no beats to mark.
    """
    fs = float(sample_rate)
    shown = [k for k in DISPLAY if k in signals]
    if not shown:
        raise InputError('nothing to draw: give a scale or a wrist signal')
    if not beats:
        raise InputError('nothing to draw: no beats were found')
    units = {k: (DISPLAY[k][1], DISPLAY[k][2]) for k in shown} | dict(units or {})
    ref_name = _REFERENCE_NAMES.get(reference, reference)
    n_rows = len(shown) + 1
    fig = plt.figure(figsize=(12, 2.6 * n_rows + 2.8))
    grid = fig.add_gridspec(n_rows + 1, len(shown), height_ratios=[1.0] * n_rows + [1.25])
    idx = np.array([b.onset_sample_index for b in beats])
    valid = np.array([b.valid for b in beats])
    first = None
    filtered: dict[str, np.ndarray] = {}
    for row, name in enumerate(shown):
        ax = fig.add_subplot(grid[row, :], sharex=first)
        first = first or ax
        factor, unit = units[name]
        x = np.asarray(signals[name], dtype=float)
        t = np.arange(x.size) / fs
        ax.plot(t, (x - np.nanmedian(x)) * factor, color='0.75', lw=0.6, label='raw − median')
        filtered[name] = band_pass(x, fs, band)
        y = filtered[name] * factor
        ax.plot(t, y, color='k', lw=0.8, label=f'{band.low_hz:g}-{band.high_hz:g} Hz band-pass')
        inside = (idx >= 0) & (idx < x.size)
        for ok, colour, what in ((True, 'tab:blue', 'valid'), (False, 'tab:red', 'invalid')):
            k = idx[inside & (valid == ok)]
            if k.size:
                ax.plot(
                    k / fs, y[k], '|', color=colour, ms=14, mew=1.5, label=f'{ref_name} ({what})'
                )
        j_t, j_y = [], []
        for b in beats:
            w = getattr(b, name).wave('J')
            if w.found and b.valid:
                j_t.append(b.onset_time + w.time_after_onset)
                j_y.append(w.amplitude)
        if j_t:
            ax.plot(j_t, np.array(j_y) * factor, '.', color='tab:orange', ms=5, label='J wave')
        for s in spans:
            ax.axvspan(s.start / fs, s.stop / fs, color='tab:red', alpha=0.12)
        if spans:
            ax.plot([], [], 's', color='tab:red', alpha=0.3, label='flagged span')
        ax.set_ylabel(f'{DISPLAY[name][0]} ({unit})')
        ax.legend(**_LEGEND)
        if row == 0:
            ax.set_title(title or f'measured BCG: {len(beats)} beats on {ref_name}s')
    ax = fig.add_subplot(grid[len(shown), :], sharex=first)
    rr = np.diff(idx) / fs * 1e3
    if rr.size:
        med = float(np.median(rr))
        ax.plot(idx[1:] / fs, rr, 'o-', ms=3, color='tab:blue', label='interval')
        for f, style, what in (
            (1.0, '-', 'median'),
            (0.5, ':', '½ median'),
            (2.0, ':', '2 × median'),
        ):
            ax.axhline(med * f, color='0.4', ls=style, lw=0.8, label=f'{what} {med * f:.0f} ms')
    ax.set_ylabel('beat interval (ms)')
    ax.set_xlabel('time (s)')
    ax.legend(**_LEGEND)
    n_before, n_after = round(pre_s * fs), round(post_s * fs)
    good = idx[valid]
    for col, name in enumerate(shown):
        ax = fig.add_subplot(grid[n_rows, col])
        factor, unit = units[name]
        windows, used = aligned_beats(filtered[name], good.astype(float), n_before, n_after)
        if windows.shape[1]:
            mean, sd = ensemble_mean_sd(windows[0])
            tt = np.arange(-n_before, n_after) / fs * 1e3
            ax.fill_between(tt, (mean - sd) * factor, (mean + sd) * factor, color='0.85')
            ax.plot(tt, mean * factor, color='k', lw=1.2)
            chosen = [b for b, u in zip((b for b in beats if b.valid), used) if u]
            _mark(ax, _mean_waves(chosen, name), factor)
        ax.axvline(0, color='0.5', lw=0.8, ls='--')
        ax.set_title(
            f'{DISPLAY[name][0]}: mean ± SD of {int(used.sum())} valid beats (dots: median wave)',
            fontsize=9,
        )
        ax.set_xlabel(f'time after the {ref_name} (ms)')
        ax.set_ylabel(f'{unit}')
    fig.tight_layout()
    return _save(fig, path)


class _Wave:
    """A wave's median time and amplitude over beats, in the shape :func:`plots._mark` reads."""

    def __init__(self, label: str, polarity: int, t: float, amp: float) -> None:
        self.label, self.polarity, self.time_after_onset, self.amplitude = label, polarity, t, amp
        self.found = bool(np.isfinite(t))


def _mean_waves(beats: Sequence[BeatRecord], name: str) -> list[_Wave]:
    """Median time and amplitude of each wave over the beats that have it."""
    if not beats:
        return []
    out = []
    for w0 in getattr(beats[0], name).waves:
        found = [getattr(b, name).wave(w0.label) for b in beats]
        found = [w for w in found if w.found]
        t = float(np.median([w.time_after_onset for w in found])) if found else np.nan
        a = float(np.median([w.amplitude for w in found])) if found else np.nan
        out.append(_Wave(w0.label, w0.polarity, t, a))
    return out
