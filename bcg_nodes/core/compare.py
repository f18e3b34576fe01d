"""Model against measurement for one person: the paper's Table 2 comparison on one recording.

When a recording holds the aortic BP (P0, P1, P2, Pa) and measured limb BCG (scale
displacement, m; wrist acceleration, m/s^2) on one sample grid, :func:`compare` runs the model
on the BP (:func:`~bcg_nodes.core.pipeline.run_model`) and sets the modelled BCG beside the
measured, beat by beat and on the ensemble average:

* beats: the feet of P0 (the model's own beats, :func:`~bcg_nodes.core.analysis.analyse`);
  the measured waves are searched from the *same* onsets with the model's windows
  (:func:`~bcg_nodes.core.measured_analysis.analyse_measured`, reference ``'bp_onset'``),
  so a beat of the model and a beat of the measurement are paired by onset index;
* waveform correlation: Pearson's r over the beat (onset to next onset), each signal's mean
  over the window removed first (a displacement's offset says nothing of its shape);
* wave timing: measured minus model time after the onset of each wave (s; I/J/K of the
  scale, J/K/L of the wrist), and of each wave-to-wave interval;
* amplitude ratios: measured over model wave-to-wave amplitude of each pair (the scale's
  I-J and J-K, the wrist's J-K and K-L, as in Table 2 of the paper), dimensionless;
* summary over the beats valid in both: median, quartiles and n
  (:func:`~bcg_nodes.core.stats.describe`);
* ensemble: the onset-gated average of the same beats of both
  (:func:`~bcg_nodes.core.ensemble.whole_ensemble`), compared the same way, plus the lag
  (within +-50 ms) at which the cross-correlation of the two mean waveforms peaks (positive:
  the measured waveform comes later).

The comparison follows Yousefian et al., *Physiological association between limb
ballistocardiogram and arterial blood pressure waveforms: a mathematical model-based
analysis*, Scientific Reports 9 (2019), Table 2 (model vs measured wave intervals and
amplitudes); ensemble-averaged BCG as read in Inan et al., *Ballistocardiography and
seismocardiography: a review of recent advances*, IEEE J. Biomed. Health Inform. 19 (2015).

Units: SI throughout (s, m, m/s^2); ratios and correlations are dimensionless.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.bcg_filter import EDGE, BandPass, LinearPhaseFilter, band_pass
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_analysis import BeatReference, analyse_measured, not_measured
from bcg_nodes.core.pipeline import ModelParams, Simulation, run_model
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.stats import Description, describe
from bcg_nodes.core.waves import SCALE, WRIST, SignalResult

DEFAULT_BAND = BandPass()
"""The band-pass of both sides by default: the measured pipeline's (0.5-30 Hz)."""

__all__ = [
    'MAX_LAG_S',
    'SETTLE_S',
    'SIGNALS',
    'BeatComparison',
    'Comparison',
    'EnsembleComparison',
    'PairDelta',
    'SignalComparison',
    'WaveDelta',
    'best_lag',
    'compare',
    'compare_signal',
    'pearson',
]

SIGNALS = {'scale': SCALE, 'wrist': WRIST}
"""The measured signals compared, by BeatRecord field: their wave specs (unit, waves, pairs)."""
MAX_LAG_S = 0.05
"""The cross-correlation lag searched on the ensemble, +- this (s)."""
SETTLE_S = 3.0
"""The model starts at rest, a measured body in its steady state: beats in the model's first
3 s are not compared (its slowest mode, 2.35 Hz with damping 0.12, decays as e^-1.77t: 3.6 %
on amplitudes in the first second, 0.03 % after 3 s; :mod:`bcg_nodes.core.analysis`)."""


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson's r of two equal-length windows, each window's mean removed; NaN when either
    is constant, has a non-finite sample, or has fewer than 3 samples."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size != b.size:
        raise ParameterError(f'correlation of {a.size} and {b.size} samples: need equal lengths')
    if a.size < 3 or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return math.nan
    a, b = a - a.mean(), b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else math.nan


def best_lag(model: np.ndarray, measured: np.ndarray, max_lag: int) -> tuple[float, float]:
    """The lag (samples, refined by a parabola) at which Pearson's r of ``model[t]`` and
    ``measured[t + lag]`` over their overlap peaks, for lags within +-``max_lag``, and r
    there (the sample maximum). Positive: ``measured`` comes later. (NaN, NaN) when no lag
    gives a finite r."""
    n = min(len(model), len(measured))
    lags = np.arange(-max_lag, max_lag + 1)
    r = np.array(
        [
            pearson(model[max(0, -k) : n - max(0, k)], measured[max(0, k) : n + min(0, k)])
            if n - abs(k) >= 3
            else math.nan
            for k in lags
        ]
    )
    if not np.isfinite(r).any():
        return math.nan, math.nan
    i = int(np.nanargmax(r))
    lag = float(lags[i])
    if 0 < i < r.size - 1 and np.isfinite(r[i - 1 : i + 2]).all():
        den = r[i - 1] - 2 * r[i] + r[i + 1]
        if den < 0:
            lag += 0.5 * float(r[i - 1] - r[i + 1]) / float(den)
    return lag, float(r[i])


@dataclass(frozen=True)
class WaveDelta:
    """One wave's time after the onset (s) in the model and in the measurement (NaN when
    missing in that one)."""

    label: str
    model_s: float
    measured_s: float

    @property
    def difference_s(self) -> float:
        """Measured minus model (s)."""
        return self.measured_s - self.model_s

    def as_dict(self) -> dict[str, float | None]:
        return _clean(
            {
                'model_s': self.model_s,
                'measured_s': self.measured_s,
                'difference_s': self.difference_s,
            }
        )


@dataclass(frozen=True)
class PairDelta:
    """One wave-to-wave pair (``key`` e.g. 'I-J'): its interval (s) and amplitude (to-wave
    minus from-wave, signal unit) in the model and in the measurement (NaN when invalid)."""

    key: str
    model_interval_s: float
    measured_interval_s: float
    model_amplitude: float
    measured_amplitude: float

    @property
    def interval_difference_s(self) -> float:
        """Measured minus model interval (s)."""
        return self.measured_interval_s - self.model_interval_s

    @property
    def amplitude_ratio(self) -> float:
        """Measured over model amplitude (dimensionless; NaN when the model's is 0)."""
        if self.model_amplitude == 0 or not math.isfinite(self.model_amplitude):
            return math.nan
        return self.measured_amplitude / self.model_amplitude

    def as_dict(self) -> dict[str, float | None]:
        return _clean(
            {
                'model_interval_s': self.model_interval_s,
                'measured_interval_s': self.measured_interval_s,
                'interval_difference_s': self.interval_difference_s,
                'model_amplitude': self.model_amplitude,
                'measured_amplitude': self.measured_amplitude,
                'amplitude_ratio': self.amplitude_ratio,
            }
        )


@dataclass(frozen=True)
class SignalComparison:
    """Model against measurement on one signal of one beat (or of the ensemble).

    Attributes
    ----------
    signal, unit : str
        E.g. 'scale_displacement', 'm'.
    correlation : float
        Pearson's r of the two waveforms over the window (means removed), NaN if undefined.
    waves : tuple of WaveDelta
        In the spec's order (scale I, J, K; wrist J, K, L).
    pairs : tuple of PairDelta
        Consecutive waves (scale I-J, J-K; wrist J-K, K-L).
    lag_s, lag_correlation : float
        Ensemble only (NaN per beat): the lag (s) of the cross-correlation's peak within
        +- :data:`MAX_LAG_S` (positive: measured later) and r at it.
    """

    signal: str
    unit: str
    correlation: float
    waves: tuple[WaveDelta, ...]
    pairs: tuple[PairDelta, ...]
    lag_s: float = math.nan
    lag_correlation: float = math.nan

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            'signal': self.signal,
            'unit': self.unit,
            'correlation': _num(self.correlation),
            'waves': {w.label: w.as_dict() for w in self.waves},
            'pairs': {p.key: p.as_dict() for p in self.pairs},
        }
        if math.isfinite(self.lag_s):
            out['lag_s'] = self.lag_s
            out['lag_correlation'] = _num(self.lag_correlation)
        return out


def compare_signal(
    model: SignalResult,
    measured: SignalResult,
    correlation: float,
    *,
    offset_s: float = 0.0,
    lag_s: float = math.nan,
    lag_correlation: float = math.nan,
) -> SignalComparison:
    """Wave timings and pair amplitudes of one signal, the model's beside the measured.

    ``offset_s`` is added to the measured wave times: the measured onset minus the model's
    (s), when the two are timed from different instants (the measured reference is the
    model's fractional foot rounded to a sample)."""
    waves = tuple(
        WaveDelta(a.label, _found(a, a.time_after_onset), _found(b, b.time_after_onset + offset_s))
        for a, b in zip(model.waves, measured.waves)
    )
    pairs = tuple(
        PairDelta(
            f'{a.from_label}-{a.to_label}',
            a.interval if a.valid else math.nan,
            b.interval if b.valid else math.nan,
            a.amplitude if a.valid else math.nan,
            b.amplitude if b.valid else math.nan,
        )
        for a, b in zip(model.pairs, measured.pairs)
    )
    return SignalComparison(
        model.signal, model.unit, correlation, waves, pairs, lag_s, lag_correlation
    )


@dataclass(frozen=True)
class BeatComparison:
    """One beat, model beside measurement: onset (stream index and s from sample 0), duration
    (s), whether both analyses found it valid (else the reasons, 'model: ...; measured: ...'),
    and per signal ('scale', 'wrist') the comparison."""

    beat_index: int
    onset_sample_index: int
    onset_time: float
    duration: float
    valid: bool
    invalid_reason: str
    signals: dict[str, SignalComparison]

    def as_dict(self) -> dict[str, object]:
        return {
            'beat_index': self.beat_index,
            'onset_sample_index': self.onset_sample_index,
            'onset_time_s': self.onset_time,
            'duration_s': self.duration,
            'valid': self.valid,
            'invalid_reason': self.invalid_reason,
            'signals': {k: s.as_dict() for k, s in self.signals.items()},
        }


@dataclass(frozen=True)
class EnsembleComparison:
    """The ensemble average of the beats valid in both, model beside measurement.

    Attributes
    ----------
    times : ndarray, shape (n,)
        s after the onset.
    n_beats : int
        Beats averaged (the same beats for both).
    model, measured : dict of str to (mean, sd)
        Per signal ('scale', 'wrist') the ensemble mean and SD, shape (n,), signal unit.
    model_record, measured_record : BeatRecord
        The waves found on each mean waveform (from the onset, the model's windows).
    signals : dict of str to SignalComparison
        Per signal: correlation over the window, timing, ratios, and the best lag.
    """

    times: np.ndarray
    n_beats: int
    model: dict[str, tuple[np.ndarray, np.ndarray]]
    measured: dict[str, tuple[np.ndarray, np.ndarray]]
    model_record: BeatRecord
    measured_record: BeatRecord
    signals: dict[str, SignalComparison]

    def as_dict(self) -> dict[str, object]:
        return {
            'n_beats': self.n_beats,
            'window_s': [float(self.times[0]), float(self.times[-1])],
            'signals': {k: s.as_dict() for k, s in self.signals.items()},
        }


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare` finds (module docstring).

    Attributes
    ----------
    sample_rate : float
        Hz.
    signals : tuple of str
        The signals compared ('scale', 'wrist').
    beats : list of BeatComparison
        Every beat of the model, paired with the measured beat at the same onset.
    summary : dict
        Per signal over the valid beats: ``correlation``, per wave ``time_difference_s``,
        per pair ``interval_difference_s`` and ``amplitude_ratio``, each a
        :class:`~bcg_nodes.core.stats.Description` (median, q1, q3, n, ...).
    ensemble : EnsembleComparison or None
        None when no beat is valid in both.
    simulation : Simulation
        The model's run on the pressures.
    measured : dict of str to ndarray
        The measured signals compared, by field ('scale', 'wrist'), shape (n,).
    spans : list of FlaggedSpan
        The model analysis' flagged spans and the ones given.
    """

    sample_rate: float
    signals: tuple[str, ...]
    beats: list[BeatComparison]
    summary: dict[str, dict[str, object]]
    ensemble: EnsembleComparison | None
    simulation: Simulation = field(repr=False)
    measured: dict[str, np.ndarray] = field(repr=False)
    spans: list[FlaggedSpan] = field(default_factory=list)

    @property
    def valid_beats(self) -> list[BeatComparison]:
        return [b for b in self.beats if b.valid]

    def as_dict(self) -> dict[str, object]:
        """Plain JSON (SI: s, m, m/s^2; ratios and r dimensionless; None for NaN)."""
        return {
            'sample_rate_hz': self.sample_rate,
            'signals': list(self.signals),
            'beats': len(self.beats),
            'valid_beats': len(self.valid_beats),
            'summary': _summary_dict(self.summary),
            'ensemble': None if self.ensemble is None else self.ensemble.as_dict(),
            'per_beat': [b.as_dict() for b in self.beats],
            'flagged_spans': [
                {
                    'start_s': s.start / self.sample_rate,
                    'end_s': s.stop / self.sample_rate,
                    'reason': s.reason,
                }
                for s in self.spans
            ],
        }


def compare(
    fs: float,
    p0: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    *,
    scale: np.ndarray | None = None,
    wrist: np.ndarray | None = None,
    spans: Sequence[FlaggedSpan] = (),
    params: ModelParams = ModelParams(),
    ensemble_window: tuple[float, float] = (0.1, 0.6),
    settle_s: float = SETTLE_S,
    band: BandPass | None = DEFAULT_BAND,
) -> Comparison:
    """Run the model on the pressures and compare it with the measured BCG (module docstring).

    Parameters
    ----------
    fs : float
        Sample rate of every array, Hz.
    p0, p1, p2 : ndarray, shape (n,)
        Aortic root, arch and outlet pressure, Pa.
    scale : ndarray, shape (n,), optional
        Measured scale displacement, m, on the pressures' grid.
    wrist : ndarray, shape (n,), optional
        Measured wrist acceleration (head-to-foot), m/s^2, on the pressures' grid.
    spans : sequence of FlaggedSpan
        Spans of the record not to trust (sample indices of the grid): the beats touching one
        are invalid in the measured analysis.
    params : ModelParams
        The model's body and aorta parameters.
    ensemble_window : (pre_s, post_s)
        The ensemble's window, s before and after the onset.
    settle_s : float
        Beats that start earlier than this (s) after the first sample are invalid: the model
        starts at rest, the measured body does not (:data:`SETTLE_S`).
    band : BandPass or None
        The band-pass both the measured and the model BCG go through before their waves
        are read and compared (:mod:`bcg_nodes.core.bcg_filter`, zero phase: respiration,
        drift and offsets out of the measurement, the same response on both sides; the
        measured pipeline's default). None compares the raw signals; the model's waves are
        then those of its own analysis.

    Raises
    ------
    InputError
        No measured signal, arrays of different lengths, or no beat in the pressure.
    ParameterError
        A bad sample rate or window.
    """
    if not (math.isfinite(fs) and fs > 0):
        raise ParameterError(f'sample rate must be a positive number of Hz, got {fs!r}')
    pre_s, post_s = ensemble_window
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise ParameterError(f'settle_s = {settle_s!r} s: give a time >= 0 (0: no settling)')
    if not (math.isfinite(pre_s) and math.isfinite(post_s) and pre_s >= 0 and post_s > 0):
        raise ParameterError(
            f'ensemble window {pre_s!r} s before, {post_s!r} s after the onset: need '
            'before >= 0 and after > 0'
        )
    given = {k: v for k, v in (('scale', scale), ('wrist', wrist)) if v is not None}
    if not given:
        raise InputError('compare needs a measured BCG: give the scale or the wrist signal')
    n = np.asarray(p0).size
    lengths = {'p0': n, 'p1': np.asarray(p1).size, 'p2': np.asarray(p2).size}
    lengths |= {k: np.asarray(v).size for k, v in given.items()}
    if len(set(lengths.values())) > 1:
        listing = ', '.join(f'{k} {v}' for k, v in lengths.items())
        raise InputError(f'the pressures and measured BCG differ in length ({listing} samples)')
    measured = {k: np.asarray(v, dtype=np.float64) for k, v in given.items()}
    sim = run_model(p0, p1, p2, fs, params)
    model_records, model_spans = sim.features()
    if not model_records:
        raise InputError(f'no beat found in the pressure ({n} samples at {fs:g} Hz)')
    references = {  # the model's feet, rounded to a sample: the measured beats' onsets
        r.onset_sample_index: BeatReference(
            r.onset_sample_index, 'bp_onset', math.nan, r.valid, r.invalid_reason
        )
        for r in model_records
    }
    for r in model_records:  # each beat's end, where no beat follows (the last one)
        end = round((r.onset_time + r.duration) * fs)
        references.setdefault(
            end, BeatReference(end, 'bp_onset', math.nan, False, 'the end of a model beat')
        )
    model_signals = {'scale': sim.scale_displacement, 'wrist': sim.wrist_acceleration}
    refs = [references[k] for k in sorted(references)]
    if band is not None:  # both sides through the same filter, waves read the same way
        measured = {k: band_pass(v, fs, band) for k, v in measured.items()}
        model_signals = {k: band_pass(v, fs, band) for k, v in model_signals.items()}
        edge = LinearPhaseFilter(fs, band).edge
        spans = [
            *spans,
            FlaggedSpan(0, min(edge, n), EDGE, 'bcg', 'filtered on a reflection'),
            FlaggedSpan(max(0, n - edge), n, EDGE, 'bcg', 'filtered on a reflection'),
        ]
        filtered = {
            r.onset_sample_index: r
            for r in analyse_measured(
                fs,
                refs,
                scale=model_signals['scale'],
                wrist=model_signals['wrist'],
                reference='bp_onset',
            )
        }
        model_records = [  # waves timed from the same whole-sample onset as the measured
            replace(r, scale=filtered[k].scale, wrist=filtered[k].wrist, onset_time=k / fs)
            if (k := r.onset_sample_index) in filtered
            else r
            for r in model_records
        ]
    measured_records = analyse_measured(
        fs,
        refs,
        scale=measured.get('scale'),
        wrist=measured.get('wrist'),
        spans=tuple(spans),
        reference='bp_onset',
    )
    by_onset = {r.onset_sample_index: r for r in measured_records}
    beats = []
    for r in model_records:
        m = by_onset.get(r.onset_sample_index)
        settling = r.onset_time < settle_s
        beats.append(_beat(r, m, fs, model_signals, measured, settling, settle_s))
    summary = _summarise(beats, tuple(measured))
    valid_refs = [b.onset_sample_index for b in beats if b.valid]
    ensemble = (
        _ensemble(fs, valid_refs, model_signals, measured, pre_s, post_s) if valid_refs else None
    )
    all_spans = sorted([*model_spans, *spans], key=lambda f: (f.start, f.stop, f.reason))
    return Comparison(
        float(fs), tuple(measured), beats, summary, ensemble, sim, measured, all_spans
    )


def _beat(
    model: BeatRecord,
    measured: BeatRecord | None,
    fs: float,
    model_signals: Mapping[str, np.ndarray],
    measured_signals: Mapping[str, np.ndarray],
    settling: bool,
    settle_s: float,
) -> BeatComparison:
    """One model beat against the measured beat at its onset (None: not analysed there);
    ``settling``: the beat starts within ``settle_s`` of the record's start."""
    reasons = [] if model.valid else [f'model: {model.invalid_reason}']
    if settling:
        reasons.append(f'model: settling from rest (the first {settle_s:g} s)')
    if measured is None:
        reasons.append('measured: no beat analysed at this onset')
    elif not measured.valid:
        reasons.append(f'measured: {measured.invalid_reason}')
    lo = math.ceil(model.onset_time * fs)
    hi = math.floor((model.onset_time + model.duration) * fs) + 1
    signals = {}
    for name, x in measured_signals.items():
        y = model_signals[name]
        r = pearson(y[lo:hi], x[lo:hi]) if 0 <= lo and hi <= x.size else math.nan
        if measured is None:
            signals[name] = compare_signal(getattr(model, name), not_measured(name), r)
        else:
            offset = measured.onset_time - model.onset_time
            signals[name] = compare_signal(
                getattr(model, name), getattr(measured, name), r, offset_s=offset
            )
    return BeatComparison(
        model.beat_index,
        model.onset_sample_index,
        model.onset_time,
        model.duration,
        not reasons,
        '; '.join(reasons),
        signals,
    )


def _summarise(beats: Sequence[BeatComparison], names: Sequence[str]) -> dict[str, dict]:
    """Per signal over the valid beats: Descriptions of r, timing differences and ratios."""
    valid = [b for b in beats if b.valid]
    out: dict[str, dict] = {}
    for name in names:
        per = [b.signals[name] for b in valid]
        spec = SIGNALS[name]
        labels = [w.label for w in spec.waves]
        keys = [f'{a}-{b}' for a, b in zip(labels, labels[1:])]
        out[name] = {
            'signal': spec.signal,
            'unit': spec.unit,
            'correlation': describe(s.correlation for s in per),
            'waves': {
                label: {'time_difference_s': describe(s.waves[i].difference_s for s in per)}
                for i, label in enumerate(labels)
            },
            'pairs': {
                key: {
                    'interval_difference_s': describe(
                        s.pairs[i].interval_difference_s for s in per
                    ),
                    'amplitude_ratio': describe(s.pairs[i].amplitude_ratio for s in per),
                }
                for i, key in enumerate(keys)
            },
        }
    return out


def _ensemble(
    fs: float,
    references: Sequence[int],
    model_signals: Mapping[str, np.ndarray],
    measured_signals: Mapping[str, np.ndarray],
    pre_s: float,
    post_s: float,
) -> EnsembleComparison | None:
    """The gated ensemble of the same beats of model and measurement, compared: the
    measured one first (its windows must be finite), then the model's on the beats it
    used. None when no measured window is whole and finite."""
    from bcg_nodes.core.ensemble import whole_ensemble

    names = list(measured_signals)
    try:
        mea = whole_ensemble(fs, references, dict(measured_signals), pre_s, post_s, 'bp_onset')
    except InputError:
        return None
    used = [references[i] for i in mea.beat_indices]
    mod = whole_ensemble(fs, used, {k: model_signals[k] for k in names}, pre_s, post_s, 'bp_onset')
    start = int(np.searchsorted(mod.times, -1e-12))  # correlate from the onset on
    max_lag = max(1, round(MAX_LAG_S * fs))
    signals = {}
    for k in names:
        a, b = mod.mean[k][start:], mea.mean[k][start:]
        lag, r_lag = best_lag(a, b, max_lag)
        signals[k] = compare_signal(
            getattr(mod.record, k),
            getattr(mea.record, k),
            pearson(a, b),
            lag_s=lag / fs,
            lag_correlation=r_lag,
        )
    return EnsembleComparison(
        np.asarray(mod.times),
        mea.n_beats,
        {k: (mod.mean[k], mod.sd[k]) for k in names},
        {k: (mea.mean[k], mea.sd[k]) for k in names},
        mod.record,
        mea.record,
        signals,
    )


def _found(wave: object, value: float) -> float:
    return float(value) if getattr(wave, 'found', False) else math.nan


def _num(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _clean(d: Mapping[str, float]) -> dict[str, float | None]:
    return {k: _num(v) for k, v in d.items()}


def _summary_dict(summary: Mapping[str, Mapping[str, object]]) -> dict[str, object]:
    """The summary with every Description as its dict (None for NaN)."""

    def plain(v: object) -> object:
        if isinstance(v, Description):
            return v.as_dict()
        if isinstance(v, Mapping):
            return {k: plain(x) for k, x in v.items()}
        return v

    return {k: plain(v) for k, v in summary.items()}
