"""Group averages of aortic waves and the paper's BP standardisation.

`representative_waves` is the onset-aligned ensemble average: one periodic beat of P0, P1,
P2, time-normalised beat by beat and averaged with equal weight per recording (the paper's
group average over subjects), with the field-wise mean of the subjects' trees
(`mean_arteries`). `aligned_beats` and `ensemble_mean_sd` are the plain onset-aligned
ensemble of any signals over a common window in real time (not time-normalised): the
representative beat ± SD of a recording's figures. `fit_standardisation` is the paper's
affine scaling of BP (`Standardisation`, ``P -> gain P + offset``) so that the group mean
and diastolic levels hit targets (paper, Methods).

Conventions: pressures in Pa, times in s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import interpolate

from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.units import pa_to_mmhg

__all__ = [
    'Standardisation',
    'aligned_beats',
    'ensemble_mean_sd',
    'fit_standardisation',
    'mean_arteries',
    'representative_waves',
]


def mean_arteries(params: Sequence[ArterialParams]) -> ArterialParams:
    """Field-wise mean of subjects' trees (``aortic_pwv`` None counts as the baseline's)."""
    if not params:
        raise InputError('no ArterialParams to average')
    values = {}
    for f in dataclasses.fields(ArterialParams):
        xs = [
            getattr(p, f.name) if getattr(p, f.name) is not None else ArterialTree(p).aortic_pwv
            for p in params
        ]
        values[f.name] = float(np.mean(xs))
    return ArterialParams(**values)


def aligned_beats(
    signals: np.ndarray, onsets: Sequence[float] | np.ndarray, n_before: int, n_after: int
) -> tuple[np.ndarray, np.ndarray]:
    """Windows of every signal around each onset, on a common grid: the onset-aligned ensemble.

    Window ``k`` of a beat is the signal at fractional index ``onset + j`` for
    ``j = -n_before .. n_after - 1`` (linear interpolation between samples), so beats are
    aligned at their onsets to a fraction of a sample. A beat is used only when its whole
    window lies inside the signals and every signal is finite over it.

    Parameters
    ----------
    signals : ndarray, shape (n_signals, n)
        Signals on one time base (any unit; samples at one rate).
    onsets : sequence of float, shape (n_beats,)
        Beat onsets as fractional sample indices into ``signals``.
    n_before, n_after : int
        Samples of the window before and from the onset (>= 0, n_before + n_after >= 2).

    Returns
    -------
    windows : ndarray, shape (n_signals, n_used, n_before + n_after)
        The used beats' windows, in the order of ``onsets``.
    used : ndarray of bool, shape (n_beats,)
        Which onsets gave a window.
    """
    x = np.atleast_2d(np.asarray(signals, dtype=float))
    on = np.asarray(onsets, dtype=float).reshape(-1)
    if n_before < 0 or n_after < 0 or n_before + n_after < 2:
        raise ParameterError(
            f'window of {n_before} + {n_after} samples: need n_before, n_after >= 0 and >= 2 in all'
        )
    offsets = np.arange(-n_before, n_after, dtype=float)
    grid = on[:, None] + offsets[None, :]  # (n_beats, n_window)
    inside = np.isfinite(on) & (grid[:, 0] >= 0) & (grid[:, -1] <= x.shape[1] - 1)
    g = grid[inside]
    i0 = np.minimum(np.floor(g).astype(int), x.shape[1] - 2) if g.size else g.astype(int)
    frac = g - i0  # in [0, 1]: the weight of the next sample
    windows = x[:, i0] * (1.0 - frac) + x[:, np.minimum(i0 + 1, x.shape[1] - 1)] * frac
    finite = np.all(np.isfinite(windows), axis=(0, 2))
    used = inside.copy()
    used[inside] = finite
    return windows[:, finite, :], used


def ensemble_mean_sd(windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample SD (``ddof=1``; 0 for a single beat) over the beats of
    :func:`aligned_beats`'s windows, shape (..., n_beats, n_window) -> two of (..., n_window),
    in the windows' unit."""
    w = np.asarray(windows, dtype=float)
    if w.shape[-2] == 0:
        raise InputError('no beats to average')
    sd = w.std(axis=-2, ddof=1) if w.shape[-2] > 1 else np.zeros_like(w[..., 0, :])
    return w.mean(axis=-2), sd


def _beat_windows(waves: AorticWaves) -> tuple[np.ndarray, np.ndarray]:
    """Whole beats of one recording: (onsets of each beat, periods), s, shape (n_beats,)."""
    if waves.periodic:
        return np.array([waves.start_time]), np.array([waves.duration])
    if waves.onset_times is None:
        raise InputError(
            'the waves have no onset_times: detect the beat onsets first and '
            'pass them with waves.replace(onset_times=...)'
        )
    t = waves.time
    on = waves.onset_times[(waves.onset_times >= t[0]) & (waves.onset_times <= t[-1])]
    if on.size < 2:
        raise InputError(f'need >= 2 onsets inside the signal for one whole beat, got {on.size}')
    return on[:-1], np.diff(on)


def _beats(waves: AorticWaves, n_out: int) -> np.ndarray:
    """Beats of one recording resampled to `n_out` samples each, shape (n_beats, 3, n_out)
    for (p0, p1, p2): a cubic spline of the samples, evaluated on each beat's own grid."""
    data = np.stack([waves.p0, waves.p1, waves.p2])
    t = waves.time
    if waves.periodic:  # close the period so the spline wraps smoothly
        t = np.append(t, t[0] + waves.duration)
        spline = interpolate.CubicSpline(
            t, np.concatenate([data, data[:, :1]], axis=1), axis=1, bc_type='periodic'
        )
    else:
        spline = interpolate.CubicSpline(t, data, axis=1)
    onsets, periods = _beat_windows(waves)
    grid = onsets[:, None] + periods[:, None] * (np.arange(n_out) / n_out)[None, :]
    return np.moveaxis(spline(grid), 0, 1)


def representative_waves(
    recordings: AorticWaves | Sequence[AorticWaves], *, n_samples: int | None = None
) -> AorticWaves:
    """Onset-aligned ensemble average: one representative (periodic) beat of P0, P1, P2.

    Every beat (from one P0 foot to the next, the same window for all three sites) is
    resampled to `n_samples` points spanning its own period (time-normalised: cubic spline
    of the samples) and the beats are averaged, first within each recording, then over
    recordings with equal weight per recording (the paper's group average over subjects).
    The result's period is the mean of the recordings' mean periods and its sample rate is
    ``n_samples / period``. Time normalisation scales each beat's P0 -> P1 / P2 delays by
    ``period / beat period``; the result's `delays` are the mean of the inputs' delays so
    scaled (None if any input has none), and its `arteries` the field-wise mean of the
    inputs' trees (`mean_arteries`; None if any has none): the tree
    `bcg_nodes.core.perturbation.perturb` changes.

    Parameters
    ----------
    recordings : AorticWaves or sequence of AorticWaves
        Multi-beat waves with `onset_times`, or periodic one-beat waves (e.g. earlier
        results of this function).
    n_samples : int, optional
        Samples in the representative beat. Default: mean period x the first recording's
        sample rate.

    Returns
    -------
    AorticWaves
        ``periodic=True``, ``start_time=0``, ``onset_times=[0.]`` (P0's foot at sample 0).
    """
    recs = [recordings] if isinstance(recordings, AorticWaves) else list(recordings)
    if not recs:
        raise InputError('no recordings to average')
    periods = np.array([_beat_windows(rec)[1].mean() for rec in recs])
    period = float(periods.mean())
    n_out = int(round(period * recs[0].fs)) if n_samples is None else n_samples
    if n_out < 16:
        raise ParameterError(f'n_samples = {n_out} is too small; use >= 16')
    means = [_beats(rec, n_out).mean(axis=0) for rec in recs]
    delays = [
        np.asarray(rec.delays) / per for rec, per in zip(recs, periods) if rec.delays is not None
    ]  # as fractions of a beat
    avg = np.mean(means, axis=0)
    rep_delays = (
        tuple(float(d) for d in np.mean(delays, axis=0) * period)
        if len(delays) == len(recs)
        else None
    )
    arteries = (
        mean_arteries([rec.arteries for rec in recs])
        if all(rec.arteries is not None for rec in recs)
        else None
    )
    return AorticWaves(
        fs=n_out / period,
        p0=avg[0],
        p1=avg[1],
        p2=avg[2],
        start_time=0.0,
        onset_times=np.array([0.0]),
        delays=rep_delays,
        periodic=True,
        arteries=arteries,
    )


@dataclass(frozen=True)
class Standardisation:
    """An affine pressure scaling ``P -> gain P + offset`` applied to all three sites.

    Attributes
    ----------
    gain : float
        Dimensionless, > 0.
    offset : float
        Pa.
    """

    gain: float
    offset: float

    def apply(self, waves: AorticWaves) -> AorticWaves:
        """The waves with every site scaled (onsets, delays unchanged; PPA preserved)."""
        return waves.replace(
            **{site: self.gain * getattr(waves, site) + self.offset for site in ('p0', 'p1', 'p2')}
        )


def fit_standardisation(
    reference: AorticWaves, *, target_mean: float, target_diastolic: float, site: str = 'p0'
) -> Standardisation:
    """The paper's standardisation: match the group-average mean and diastolic levels.

    With ``M`` the mean and ``D`` the minimum (diastolic level) of `site` in the
    group-average representative beat, ``gain = (target_mean - target_diastolic) / (M - D)``
    and ``offset = target_diastolic - gain D``. Applied to every subject's waves (all three
    sites), the group average of the results has exactly the target levels.

    Parameters
    ----------
    reference : AorticWaves
        The group-average representative waves (`representative_waves`, periodic).
    target_mean, target_diastolic : float
        Target mean and diastolic pressure, Pa (e.g. of another group's brachial BP).
    site : {'p0', 'p1', 'p2'}
        The site whose levels are matched.

    Returns
    -------
    Standardisation
    """
    if not reference.periodic:
        raise InputError(
            'reference must be the group-average representative beat '
            '(representative_waves(...)), not a multi-beat recording'
        )
    if site not in ('p0', 'p1', 'p2'):
        raise ParameterError(f"site must be 'p0', 'p1' or 'p2', got {site!r}")
    if target_mean <= target_diastolic:
        raise ParameterError(
            f'target_mean ({pa_to_mmhg(target_mean):.1f} mmHg) must exceed '
            f'target_diastolic ({pa_to_mmhg(target_diastolic):.1f} mmHg)'
        )
    p = getattr(reference, site)
    mean, dia = float(p.mean()), float(p.min())
    gain = (target_mean - target_diastolic) / (mean - dia)
    return Standardisation(gain=gain, offset=target_diastolic - gain * dia)
