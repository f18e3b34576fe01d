"""Judge the measured-BCG analysis (issue 16) against measured-like recordings' truth.

Printed figures, not timed tests. Truth comes from
:func:`bcg_nodes.core.measured_like.make_measured_like` (the model's BCG with respiration,
drift, white noise, amplitude variability, ADC counts and movement bursts; an ECG whose R
peaks precede the onsets by a PEP), for the noise presets CLEAN, MODERATE, NOISY and
MOVEMENT, heart rates 50-130 bpm, 500 and 1000 Hz. Beats are matched one to one within
:data:`TOL` (:func:`bcg_nodes.bench.eval_onsets.match`, greedy); beats inside a recording's
movement bursts (its truth spans) are left out of both counts, as eval_onsets leaves out the
flagged spans.

1. **Beats from the BCG alone** (:func:`bcg_nodes.core.j_peaks.detect_j_peaks` on the raw
   ADC counts of the scale and of the wrist, separately): sensitivity (Se) and positive
   predictivity (PPV) of the valid J peaks against the noise-free BCG's J (the truth's
   waves), the J timing error (|detected - true|: median, 95th percentile, max), and the
   half- / double-rate intervals: consecutive valid beats whose interval is 1.6-2.4 or
   0.35-0.65 times the true local J-J interval (an *episode* is a run of them).
2. **Beats from the ECG** (:func:`bcg_nodes.core.r_peaks.detect_r_peaks`): Se, PPV and timing
   against the truth's R peaks.
3. **Waves on measured beats** (:func:`bcg_nodes.core.measured_pipeline.analyse_streams`,
   references ``ecg_r`` and ``bcg_j`` on the scale): the time after the beat's reference
   of each I/J/K (scale) and J/K/L (wrist) wave of each valid beat against the noise-free
   BCG analysed on the true references of the same kind
   (:func:`bcg_nodes.core.measured_analysis.analyse_measured`), so the reference's own
   error is included; and the waves of each 10-beat ensemble against the noise-free
   ensemble of the same beats on their true references
   (:func:`bcg_nodes.core.ensemble.whole_ensemble`). 70 bpm, 500 Hz.
4. **Fit**: a MODERATE recording of a body with c14 x1.2 and k5 x0.85 of Table 1; the beats
   gated on the feet of its BP (:func:`bcg_nodes.core.onsets.detect_onsets`), their
   ensemble (:class:`bcg_nodes.core.fit.MeasuredEnsemble`) fitted with c14, c5, k5 free
   (:func:`bcg_nodes.core.fit.fit_body`): % error, profile-likelihood identifiability,
   residual.
5. **The real BioSPPy BCG** (``tests/data/biosppy/bcg.txt``: 15 s at 1 kHz, raw 12-bit
   counts, the example record of Carreiras et al., *BioSPPy: Biosignal Processing in
   Python*, 2015-): its J peaks over the whole record and their intervals (half / double
   rate: an interval below 0.7 or above 1.4 times the median); the per-beat I/J/K through
   the measured pipeline (reference ``bcg_j``; the BCG band-passed first, so the filter's
   edges, 3.3 s at each end, are flagged and their beats invalid) and the ensemble of the
   valid beats; ``--png DIR`` draws them with :func:`bcg_nodes.measured_plots.plot_measured`
   (``DIR/biosppy_bcg.png``: raw and band-passed signal, J references and waves, intervals,
   ensemble mean +- SD with the median waves).

Targets (issue 16): BCG-only Se and PPV >= 99 % on CLEAN and MODERATE, >= 95 % with
movement (pooled over heart rates and rates, each sensor); the J timing error's 95th
percentile <= 5 ms (CLEAN, MODERATE and MOVEMENT pooled); fitted c14 and k5 within 10 %;
no half- or double-rate interval on the BioSPPy BCG. JSON in SI units (s); tables in ms.

Usage: python -m bcg_nodes.bench.eval_measured [--json] [--quick] [--png DIR] [--overwrite]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bcg_nodes.bench.eval_onsets import match
from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import aligned_beats, representative_waves
from bcg_nodes.core.bcg_filter import band_pass
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.ensemble import whole_ensemble
from bcg_nodes.core.fit import MeasuredEnsemble, fit_body
from bcg_nodes.core.j_peaks import detect_j_peaks
from bcg_nodes.core.measured_analysis import analyse_measured
from bcg_nodes.core.measured_like import (
    CLEAN,
    MODERATE,
    MOVEMENT,
    NOISY,
    MeasuredLike,
    SensorNoise,
    make_measured_like,
)
from bcg_nodes.core.measured_pipeline import analyse_streams
from bcg_nodes.core.onsets import detect_onsets
from bcg_nodes.core.r_peaks import detect_r_peaks
from bcg_nodes.core.subject import Subject
from bcg_nodes.runtime import to_json

TOL = 0.050
"""Matching tolerance, s."""

PRESETS: dict[str, SensorNoise] = {
    'CLEAN': CLEAN,
    'MODERATE': MODERATE,
    'NOISY': NOISY,
    'MOVEMENT': MOVEMENT,
}
HALF_RATE = (1.6, 2.4)
"""Detected / true interval ratios counted as half rate (a skipped beat)."""
DOUBLE_RATE = (0.35, 0.65)
"""... and as double rate (a secondary wave taken for a beat)."""
BIOSPPY_BOUNDS = (0.7, 1.4)
"""On the BioSPPy BCG, intervals outside these multiples of the median are half / double rate."""
BIOSPPY = Path(__file__).resolve().parents[2] / 'tests' / 'data' / 'biosppy' / 'bcg.txt'
WAVES = {'scale': ('I', 'J', 'K'), 'wrist': ('J', 'K', 'L')}
REFERENCES = ('ecg_r', 'bcg_j')
ENSEMBLE_BEATS = 10
FIT_FREE = ('c14', 'c5', 'k5')
FIT_FACTORS = {'c14': 1.2, 'k5': 0.85}
FIT_WINDOW_S = (0.1, 0.8)  # before / after the onset


@dataclass(frozen=True)
class Plan:
    """What runs: recordings of ``duration_s`` for every preset x heart rate x rate."""

    duration_s: float
    heart_rates_bpm: tuple[float, ...]
    rates_hz: tuple[float, ...]
    presets: tuple[str, ...]
    wave_case: tuple[float, float]  # (bpm, Hz) of the wave section's recordings
    fit_duration_s: float

    @classmethod
    def full(cls) -> Plan:
        return cls(
            120.0, (50.0, 70.0, 100.0, 130.0), (500.0, 1000.0), tuple(PRESETS), (70.0, 500.0), 90.0
        )

    @classmethod
    def quick(cls) -> Plan:
        return cls(40.0, (70.0,), (500.0,), tuple(PRESETS), (70.0, 500.0), 60.0)


# -- small helpers ------------------------------------------------------------------------


def timing(errors_s: Iterable[float]) -> dict[str, Any]:
    """Timing errors (s) as n, bias (signed median), median / 95th percentile / max of |e|."""
    e = np.asarray(list(errors_s), dtype=float)
    e = e[np.isfinite(e)]
    if not e.size:
        return {'n': 0, 'bias_s': None, 'median_s': None, 'p95_s': None, 'max_s': None}
    a = np.abs(e)
    return {
        'n': int(e.size),
        'bias_s': float(np.median(e)),
        'median_s': float(np.median(a)),
        'p95_s': float(np.percentile(a, 95)),
        'max_s': float(a.max()),
    }


def _outside(times_s: np.ndarray, spans_s: Sequence[tuple[float, float]]) -> np.ndarray:
    """True where a time (s) lies in none of the spans ``(start, stop)`` (s)."""
    keep = np.ones(np.shape(times_s), bool)
    for a, b in spans_s:
        keep &= ~((times_s >= a) & (times_s <= b))
    return keep


def _near(times_s: np.ndarray, t: float) -> bool:
    """Whether any of ``times_s`` lies within TOL of ``t`` (s)."""
    return bool(times_s.size) and float(np.min(np.abs(times_s - t))) <= TOL


def _movement_s(rec: MeasuredLike) -> list[tuple[float, float]]:
    return [(s.start / rec.fs, s.stop / rec.fs) for s in rec.movement]


def truth_j(rec: MeasuredLike, signal: str) -> np.ndarray:
    """The noise-free BCG's J peaks of ``signal`` (``'scale'`` / ``'wrist'``) inside the
    record, s (the last beat's J may fall after its end)."""
    waves = rec.scale_waves if signal == 'scale' else rec.wrist_waves
    end = rec.scale_displacement.size / rec.fs
    j = [o / rec.fs + w.wave('J').time_after_onset for o, w in zip(rec.onsets, waves)]
    return np.array([t for t, w in zip(j, waves) if w.wave('J').found and 0.0 <= t < end])


def _score(detected: np.ndarray, reference: np.ndarray) -> dict[str, Any]:
    se, ppv, errors = match(detected, reference, TOL)
    return {
        'reference': int(reference.size),
        'detected': int(detected.size),
        'matched': int(errors.size),
        'se': se,
        'ppv': ppv,
        'timing': timing(errors),
        '_errors': errors,
    }


def rate_errors(times_s: np.ndarray, intervals_s: np.ndarray, true_s: np.ndarray) -> dict[str, int]:
    """Half- and double-rate intervals and episodes among consecutive beats.

    ``times_s`` are beats (s) and ``intervals_s`` the detector's interval to the previous
    beat of the same sequence (NaN at a sequence start); ``true_s`` the true beats (s).
    Each finite interval is divided by the true local interval (the true J-J intervals
    interpolated at its midpoint)."""
    out = {'intervals': 0, 'half_rate': 0, 'double_rate': 0, 'episodes': 0}
    if true_s.size < 2 or times_s.size < 2:
        return out
    mid = 0.5 * (true_s[1:] + true_s[:-1])
    flag_prev = False
    for t, dt in zip(times_s, intervals_s):
        if not math.isfinite(dt):
            flag_prev = False
            continue
        ratio = dt / float(np.interp(t - 0.5 * dt, mid, np.diff(true_s)))
        half = HALF_RATE[0] <= ratio <= HALF_RATE[1]
        double = DOUBLE_RATE[0] <= ratio <= DOUBLE_RATE[1]
        out['intervals'] += 1
        out['half_rate'] += half
        out['double_rate'] += double
        out['episodes'] += (half or double) and not flag_prev
        flag_prev = half or double
    return out


def _pool(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Rows of one group pooled: counts, Se, PPV, timing of all matched beats."""
    ref = sum(r['reference'] for r in rows)
    det = sum(r['detected'] for r in rows)
    hit = sum(r['matched'] for r in rows)
    out = {
        'rows': len(rows),
        'reference': ref,
        'detected': det,
        'matched': hit,
        'se': hit / max(ref, 1),
        'ppv': hit / max(det, 1),
        'timing': timing(np.concatenate([r['_errors'] for r in rows]) if rows else []),
        'se_min': min((r['se'] for r in rows), default=math.nan),
        'ppv_min': min((r['ppv'] for r in rows), default=math.nan),
    }
    if rows and 'rate' in rows[0]:
        out['rate'] = {k: sum(r['rate'][k] for r in rows) for k in rows[0]['rate']}
        out['rejected'] = sum(r['rejected'] for r in rows)
    return out


def _strip(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if not k.startswith('_')} for r in rows]


# -- sections 1 and 2: beats ----------------------------------------------------------------


def recordings(plan: Plan, progress) -> list[tuple[dict[str, Any], MeasuredLike]]:
    """The measured-like recordings of the plan, with their case keys."""
    out = []
    for p_index, preset in enumerate(plan.presets):
        for hr in plan.heart_rates_bpm:
            for fs in plan.rates_hz:
                progress(f'recording {preset} {hr:g} bpm {fs:g} Hz')
                seed = 1000 * p_index + 10 * int(hr) + int(fs)
                rec = make_measured_like(
                    plan.duration_s,
                    fs,
                    subject=Subject(heart_rate_bpm=hr),
                    noise=PRESETS[preset],
                    rng=seed,
                )
                out.append(({'preset': preset, 'hr_bpm': hr, 'fs_hz': fs, 'seed': seed}, rec))
    return out


def bcg_beats(case: Mapping[str, Any], rec: MeasuredLike, signal: str) -> dict[str, Any]:
    """Section 1 for one recording and sensor: J peaks of its raw counts."""
    fs = rec.fs
    peaks, spans = detect_j_peaks(np.asarray(rec.counts[signal], float), fs)
    moving = _movement_s(rec)
    ref = truth_j(rec, signal)
    ref = ref[_outside(ref, moving)]
    valid = [p for p in peaks if p.valid]
    t = np.array([p.index / fs for p in valid])
    keep = _outside(t, moving)
    row = _score(t[keep], ref)
    # true beats with no valid J near them but an invalid one: found and refused
    bad = np.array([p.index / fs for p in peaks if not p.valid])
    row['rejected'] = sum(_near(bad, r) and not _near(t[keep], r) for r in ref)
    iv = np.array([p.interval_s for p in valid])
    iv[~keep] = math.nan
    # an interval reaching back into a movement burst is not judged either
    starts = t - np.nan_to_num(iv, nan=0.0)
    iv[~_outside(starts, moving)] = math.nan
    row['rate'] = rate_errors(t, iv, truth_j(rec, signal))
    row['invalid'] = len(peaks) - len(valid)
    row['flagged_s'] = sum(s.stop - s.start for s in spans) / fs
    row['movement_s'] = sum(b - a for a, b in moving)
    return {**case, 'signal': signal, **row}


def ecg_beats(case: Mapping[str, Any], rec: MeasuredLike) -> dict[str, Any]:
    """Section 2 for one recording: R peaks against the truth's."""
    peaks, spans = detect_r_peaks(rec.ecg, rec.fs)
    got = np.array([p.index for p in peaks]) / rec.fs
    row = _score(got, np.asarray(rec.ecg_r_peak_indices, float) / rec.fs)
    return {**case, 'flagged_s': sum(s.stop - s.start for s in spans) / rec.fs, **row}


# -- section 3: waves on measured beats ----------------------------------------------------


def _wave_errors(
    measured: Sequence[Any], truth: Sequence[Any], fs: float, keep: Any
) -> dict[str, list[float]]:
    """Wave-time errors (s after each beat's own reference: what a beat record reports) of
    valid measured beats matched to truth beats by their references (within TOL), so a
    reference's own timing error is in them; ``keep(index)`` says whether a reference
    counts."""
    tref = np.array([b.onset_sample_index for b in truth])
    errs: dict[str, list[float]] = {f'{s} {w}': [] for s, ws in WAVES.items() for w in ws}
    for b in measured:
        if not b.valid or not keep(b.onset_sample_index) or not tref.size:
            continue
        k = int(np.argmin(np.abs(tref - b.onset_sample_index)))
        if abs(tref[k] - b.onset_sample_index) > TOL * fs:
            continue
        for sig, labels in WAVES.items():
            for label in labels:
                w, wt = getattr(b, sig).wave(label), getattr(truth[k], sig).wave(label)
                if w.found and wt.found:
                    errs[f'{sig} {label}'].append(w.time_after_onset - wt.time_after_onset)
    return errs


def waves_section(preset: str, rec: MeasuredLike) -> list[dict[str, Any]]:
    """Section 3 for one recording: per-beat and ensemble wave timing, per reference."""
    fs = rec.fs
    clean = {'scale': rec.clean_scale_displacement, 'wrist': rec.clean_wrist_acceleration}
    streams = {'ecg': rec.ecg, 'scale': rec.scale_displacement, 'wrist': rec.wrist_acceleration}
    moving = [(s.start, s.stop) for s in rec.movement]

    def keep(index: float) -> bool:
        return all(not (a - TOL * fs <= index <= b + TOL * fs) for a, b in moving)

    truths = {
        'ecg_r': np.asarray(rec.ecg_r_peak_indices, np.int64),
        'bcg_j': np.round(truth_j(rec, 'scale') * fs).astype(np.int64),
    }
    rows = []
    for kind in REFERENCES:
        out = analyse_streams(fs, streams, reference=kind, ensemble_beats=ENSEMBLE_BEATS)
        truth = analyse_measured(fs, [int(i) for i in truths[kind]], reference=kind, **clean)
        per_beat = _wave_errors(out.beats, truth, fs, keep)
        by_index = {b.beat_index: b.onset_sample_index for b in out.beats}
        tref = truths[kind]
        ens: dict[str, list[float]] = {k: [] for k in per_beat}
        n_ens = 0
        for e in out.ensembles:
            refs = np.array([by_index[i] for i in e.beat_indices])
            near = tref[np.argmin(np.abs(tref[None, :] - refs[:, None]), axis=1)]
            if np.any(np.abs(near - refs) > TOL * fs) or not all(keep(r) for r in refs):
                continue
            t_ens = whole_ensemble(fs, near, clean, reference=kind)
            n_ens += 1
            for sig, labels in WAVES.items():
                for label in labels:
                    w = getattr(e.record, sig).wave(label)
                    wt = getattr(t_ens.record, sig).wave(label)
                    if w.found and wt.found:
                        ens[f'{sig} {label}'].append(w.time_after_onset - wt.time_after_onset)
        valid = sum(b.valid for b in out.beats)
        for level, errs, n in (
            ('beat', per_beat, valid),
            (f'{ENSEMBLE_BEATS}-beat ensemble', ens, n_ens),
        ):
            for wave, e in errs.items():
                rows.append(
                    {
                        'preset': preset,
                        'reference': kind,
                        'level': level,
                        'units': n,
                        'wave': wave,
                        **timing(e),
                    }
                )
    return rows


# -- section 4: fit -------------------------------------------------------------------------


def fit_section(plan: Plan, progress) -> dict[str, Any]:
    """Section 4: known body parameters recovered from a MODERATE measured-like recording."""
    fs = plan.wave_case[1]
    table = BodyParams()
    truth = table.replace(**{k: f * getattr(table, k) for k, f in FIT_FACTORS.items()})
    progress(f'fit: recording {plan.fit_duration_s:g} s, MODERATE, body {FIT_FACTORS}')
    rec = make_measured_like(plan.fit_duration_s, fs, body=truth, noise=MODERATE, rng=2016)
    onsets, _ = detect_onsets(rec.p0, fs)
    idx = np.array([o.time * fs for o in onsets])
    onset_error = match(idx / fs, np.asarray(rec.onsets) / fs, TOL)[2]
    before, after = round(FIT_WINDOW_S[0] * fs), round(FIT_WINDOW_S[1] * fs)
    windows, used = aligned_beats(
        np.stack([rec.scale_displacement, rec.wrist_acceleration]), idx, before, after
    )
    measured = MeasuredEnsemble.from_beats(fs, scale=windows[0], wrist=windows[1], n_before=before)
    typical = representative_waves(AorticWaves(fs, rec.p0, rec.p1, rec.p2, onset_times=idx / fs))
    progress(f'fit: {int(used.sum())} beats, free {",".join(FIT_FREE)}')
    t0 = time.perf_counter()
    result = fit_body(typical, measured, free=FIT_FREE, progress=None)
    params = {}
    for name in FIT_FREE:
        ident = result.identifiability.get(name, {})
        est, true = getattr(result.params, name), getattr(truth, name)
        params[name] = {
            'truth': true,
            'table1': getattr(table, name),
            'estimate': est,
            'error': est / true - 1.0,
            'identifiable': bool(ident.get('identifiable', False)),
            'ci_low': ident.get('ci_low'),
            'ci_high': ident.get('ci_high'),
            'reason': ident.get('reason', ''),
        }
    return {
        'duration_s': plan.fit_duration_s,
        'fs_hz': fs,
        'noise': 'MODERATE',
        'factors': dict(FIT_FACTORS),
        'beats': int(used.sum()),
        'onset_timing': timing(onset_error),
        'params': params,
        'residual': dict(result.residual),
        'noise_rel': dict(result.noise),
        'shift_s': result.shift,
        'on_bound': list(result.on_bound),
        'success': bool(result.success),
        'weighting': result.weighting,
        'seconds': time.perf_counter() - t0,
    }


# -- section 5: the BioSPPy BCG -------------------------------------------------------------


def read_biosppy(path: Path = BIOSPPY) -> tuple[np.ndarray, float]:
    """BioSPPy's 'Simple Text Format': ``#`` header lines (``# Sampling Rate (Hz):= 1000.00``)
    then one value a line. Returns the samples (counts) and the rate (Hz)."""
    fs = math.nan
    with open(path, encoding='utf-8') as f:
        for line in f:
            if not line.startswith('#'):
                break
            if 'Sampling Rate' in line:
                fs = float(line.split('=')[-1])
    return np.loadtxt(path, comments='#', dtype=float), fs


def _wave_stats(records: Sequence[Any]) -> dict[str, Any]:
    out = {}
    for label in WAVES['scale']:
        t = [r.scale.wave(label).time_after_onset for r in records if r.scale.wave(label).found]
        out[label] = {
            'found': len(t),
            'mean_s': float(np.mean(t)) if t else None,
            'sd_s': float(np.std(t, ddof=1)) if len(t) > 1 else None,
        }
    return out


def biosppy_section(png: Path | None, progress) -> dict[str, Any] | None:
    """Section 5: J peaks and intervals (the detector on the whole record), the per-beat
    I/J/K and their ensemble through the measured pipeline (reference ``bcg_j``: the BCG
    band-passed first, its filter edges flagged), of the real BCG."""
    if not BIOSPPY.is_file():
        return None
    x, fs = read_biosppy()
    progress(f'BioSPPy BCG: {x.size} samples at {fs:g} Hz')
    peaks, spans = detect_j_peaks(x, fs)
    valid = [p for p in peaks if p.valid]
    iv = np.array([p.interval_s for p in valid if math.isfinite(p.interval_s)])
    med = float(np.median(iv)) if iv.size else math.nan
    beats = analyse_streams(fs, {'scale': x}, reference='bcg_j').beats
    good = [b for b in beats if b.valid]
    ens = whole_ensemble(
        fs, [b.onset_sample_index for b in good], {'scale': band_pass(x, fs)}, reference='bcg_j'
    )
    reasons: dict[str, int] = {}
    for b in beats:
        if not b.valid:
            why = b.invalid_reason.split(' at ')[0]
            reasons[why] = reasons.get(why, 0) + 1
    out = {
        'file': 'tests/data/biosppy/bcg.txt',
        'fs_hz': fs,
        'duration_s': x.size / fs,
        'beats': len(peaks),
        'valid_beats': len(valid),
        'invalid': [(p.index / fs, p.invalid_reason) for p in peaks if not p.valid],
        'flagged_spans_s': [(s.start / fs, s.stop / fs, s.reason) for s in spans],
        'sqi_median': float(np.median([p.sqi for p in valid])) if valid else None,
        'intervals': {
            'n': int(iv.size),
            'median_s': med,
            'min_s': float(iv.min()) if iv.size else None,
            'max_s': float(iv.max()) if iv.size else None,
            'max_over_min': float(iv.max() / iv.min()) if iv.size else None,
            'below_0.7_median': int(np.sum(iv < BIOSPPY_BOUNDS[0] * med)),
            'above_1.4_median': int(np.sum(iv > BIOSPPY_BOUNDS[1] * med)),
        },
        'heart_rate_bpm': 60.0 / med if iv.size else None,
        'per_beat_waves': {
            'beats': len(beats),
            'valid': len(good),
            'invalid_reasons': reasons,
            **_wave_stats(good),
        },
        'ensemble': {
            'beats': ens.n_beats,
            'waves': {
                label: ens.record.scale.wave(label).time_after_onset for label in WAVES['scale']
            },
            'amplitudes_counts': {
                label: ens.record.scale.wave(label).amplitude for label in WAVES['scale']
            },
        },
    }
    if png is not None:
        from bcg_nodes.measured_plots import plot_measured

        out['figure'] = str(
            plot_measured(
                fs,
                {'scale': x},
                beats,
                png,
                spans=spans,
                reference='bcg_j',
                units={'scale': (1.0, 'counts')},
                title=f'BioSPPy example BCG ({x.size / fs:g} s at {fs:g} Hz, raw counts): '
                f'{len(beats)} beats on J peaks, {len(good)} valid',
            )
        )
    return out


# -- the whole evaluation --------------------------------------------------------------------


def targets(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each issue-16 target with its figure and whether it is met."""
    out = []
    pools = results['bcg_beats']['pooled']
    for preset, goal in (('CLEAN', 0.99), ('MODERATE', 0.99), ('MOVEMENT', 0.95)):
        for sig in ('scale', 'wrist'):
            p = pools.get(f'{preset} {sig}')
            if p is None:
                continue
            for k in ('se', 'ppv'):
                out.append(
                    {
                        'target': f'BCG-only {k.upper()} {preset} {sig}',
                        'value': p[k],
                        'goal': f'>= {goal:.0%}',
                        'met': p[k] >= goal,
                    }
                )
    for sig in ('scale', 'wrist'):
        p = results['bcg_beats']['timing_pooled'].get(sig)
        if p and p['p95_s'] is not None:
            out.append(
                {
                    'target': f'J timing error p95 {sig} (CLEAN, MODERATE, MOVEMENT)',
                    'value': p['p95_s'],
                    'goal': '<= 5 ms',
                    'met': p['p95_s'] <= 0.005,
                }
            )
    for name in FIT_FACTORS:
        e = results['fit']['params'][name]['error']
        out.append(
            {
                'target': f'fitted {name} error',
                'value': e,
                'goal': 'within 10 %',
                'met': abs(e) <= 0.10,
            }
        )
    b = results['biosppy']
    if b is not None:
        n = b['intervals']['below_0.7_median'] + b['intervals']['above_1.4_median']
        out.append(
            {'target': 'BioSPPy half/double-rate intervals', 'value': n, 'goal': '0', 'met': n == 0}
        )
    return out


def evaluate(plan: Plan, png_dir: Path | None = None, progress=None) -> dict[str, Any]:
    """Run every section of the plan; the results (JSON-ready but for NaN)."""
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    recs = recordings(plan, say)
    bcg_rows, ecg_rows, wave_rows = [], [], []
    for case, rec in recs:
        say(f'beats {case["preset"]} {case["hr_bpm"]:g} bpm {case["fs_hz"]:g} Hz')
        for sig in ('scale', 'wrist'):
            bcg_rows.append(bcg_beats(case, rec, sig))
        ecg_rows.append(ecg_beats(case, rec))
        if (case['hr_bpm'], case['fs_hz']) == plan.wave_case:
            say(f'waves {case["preset"]}')
            wave_rows.extend(waves_section(case['preset'], rec))
    pooled = {
        f'{p} {s}': _pool([r for r in bcg_rows if r['preset'] == p and r['signal'] == s])
        for p in plan.presets
        for s in ('scale', 'wrist')
    }
    timed = {
        s: timing(
            np.concatenate(
                [r['_errors'] for r in bcg_rows if r['signal'] == s and r['preset'] != 'NOISY']
            )
        )
        for s in ('scale', 'wrist')
    }
    ecg_pooled = {
        f'{fs:g} Hz': _pool([r for r in ecg_rows if r['fs_hz'] == fs]) for fs in plan.rates_hz
    }
    for p in (*pooled.values(), *ecg_pooled.values()):
        p.pop('_errors', None)
    fit = fit_section(plan, say)
    png = None if png_dir is None else png_dir / 'biosppy_bcg.png'
    bio = biosppy_section(png, say)
    results = {
        'plan': {
            'duration_s': plan.duration_s,
            'heart_rates_bpm': list(plan.heart_rates_bpm),
            'rates_hz': list(plan.rates_hz),
            'presets': list(plan.presets),
            'tolerance_s': TOL,
            'wave_case': {'hr_bpm': plan.wave_case[0], 'fs_hz': plan.wave_case[1]},
        },
        'bcg_beats': {'rows': _strip(bcg_rows), 'pooled': pooled, 'timing_pooled': timed},
        'ecg_beats': {'rows': _strip(ecg_rows), 'pooled': ecg_pooled},
        'waves': wave_rows,
        'fit': fit,
        'biosppy': bio,
    }
    results['targets'] = targets(results)
    results['seconds'] = time.perf_counter() - t0
    return results


# -- text ------------------------------------------------------------------------------------


def _ms(v: float | None, width: int = 5, digits: int = 1) -> str:
    return f'{v * 1e3:>{width}.{digits}f}' if v is not None else f'{"-":>{width}}'


def _pct(v: float | None, width: int = 7) -> str:
    return f'{v:>{width}.2%}' if v is not None and math.isfinite(v) else f'{"-":>{width}}'


def render(results: Mapping[str, Any]) -> str:
    """The results as the printed tables (display units: ms, bpm, Hz, %)."""
    lines: list[str] = []
    add = lines.append
    plan = results['plan']
    add(
        f'Measured-BCG evaluation (issue 16): {plan["duration_s"]:g} s per recording, '
        f'matching within {plan["tolerance_s"] * 1e3:.0f} ms; beats in movement bursts left out'
    )
    add('')
    add('1. Beats from the BCG alone (J peaks of the raw counts; valid beats) vs the true J')
    add('   timing |error| in ms; half/double: intervals 1.6-2.4x / 0.35-0.65x the true one;')
    add(
        '   rej: true beats missed because the detector marked their J invalid (SQI, flagged span);'
    )
    add("   flag s: the detector's flagged spans (movement, ...), s")
    head = (
        f'{"preset":<9}{"sensor":<7}{"HR bpm":>7}{"fs Hz":>7}{"ref":>6}{"det":>6}{"Se":>8}'
        f'{"PPV":>8}{"med":>6}{"p95":>6}{"max":>6}{"half":>5}{"dbl":>4}{"rej":>4}{"flag s":>7}'
    )
    add(head)
    for r in results['bcg_beats']['rows']:
        t = r['timing']
        add(
            f'{r["preset"]:<9}{r["signal"]:<7}{r["hr_bpm"]:>7.0f}{r["fs_hz"]:>7.0f}'
            f'{r["reference"]:>6}{r["detected"]:>6}{_pct(r["se"], 8)}{_pct(r["ppv"], 8)}'
            f'{_ms(t["median_s"], 6, 2)}{_ms(t["p95_s"], 6, 2)}{_ms(t["max_s"], 6, 2)}'
            f'{r["rate"]["half_rate"]:>5}{r["rate"]["double_rate"]:>4}{r["rejected"]:>4}'
            f'{r["flagged_s"]:>7.1f}'
        )
    add('pooled over heart rates and rates:')
    add(
        f'{"preset":<9}{"sensor":<7}{"ref":>7}{"Se":>8}{"PPV":>8}{"min Se":>8}{"min PPV":>8}'
        f'{"med ms":>7}{"p95 ms":>7}{"max ms":>7}{"half":>5}{"dbl":>4}{"episodes":>9}{"rej":>5}'
    )
    for key, p in results['bcg_beats']['pooled'].items():
        preset, sig = key.split()
        t = p['timing']
        add(
            f'{preset:<9}{sig:<7}{p["reference"]:>7}{_pct(p["se"], 8)}{_pct(p["ppv"], 8)}'
            f'{_pct(p["se_min"], 8)}{_pct(p["ppv_min"], 8)}{_ms(t["median_s"], 7, 2)}'
            f'{_ms(t["p95_s"], 7, 2)}{_ms(t["max_s"], 7, 2)}{p["rate"]["half_rate"]:>5}'
            f'{p["rate"]["double_rate"]:>4}{p["rate"]["episodes"]:>9}{p["rejected"]:>5}'
        )
    for sig, t in results['bcg_beats']['timing_pooled'].items():
        add(
            f'J timing, {sig}, CLEAN+MODERATE+MOVEMENT: median {_ms(t["median_s"], 0, 2)} ms, '
            f'p95 {_ms(t["p95_s"], 0, 2)} ms, max {_ms(t["max_s"], 0, 2)} ms, '
            f'bias {_ms(t["bias_s"], 0, 2)} ms ({t["n"]} beats)'
        )
    add('')
    add('2. Beats from the ECG (R peaks, wfdb XQRS) vs the true R peaks (in samples); |error| ms')
    add(
        f'{"preset":<9}{"HR bpm":>7}{"fs Hz":>7}{"ref":>6}{"det":>6}{"Se":>8}{"PPV":>8}'
        f'{"med":>6}{"p95":>6}{"max":>6}'
    )
    for r in results['ecg_beats']['rows']:
        t = r['timing']
        add(
            f'{r["preset"]:<9}{r["hr_bpm"]:>7.0f}{r["fs_hz"]:>7.0f}{r["reference"]:>6}'
            f'{r["detected"]:>6}{_pct(r["se"], 8)}{_pct(r["ppv"], 8)}{_ms(t["median_s"], 6, 2)}'
            f'{_ms(t["p95_s"], 6, 2)}{_ms(t["max_s"], 6, 2)}'
        )
    for key, p in results['ecg_beats']['pooled'].items():
        t = p['timing']
        add(
            f'pooled {key}: Se {_pct(p["se"], 0)}, PPV {_pct(p["ppv"], 0)} ({p["reference"]} '
            f'beats), |error| median {_ms(t["median_s"], 0, 2)} ms, p95 {_ms(t["p95_s"], 0, 2)} '
            f'ms, max {_ms(t["max_s"], 0, 2)} ms'
        )
    add('')
    wc = plan['wave_case']
    add(
        f'3. Waves on measured beats ({wc["hr_bpm"]:g} bpm, {wc["fs_hz"]:g} Hz) vs the noise-free '
        'BCG on the true references of the same kind;'
    )
    add(
        '   wave time after the reference (per beat, and of each ensemble); error in ms '
        '(bias = signed median; n = beats or ensembles with the wave)'
    )
    add(
        f'{"preset":<9}{"reference":<10}{"level":<19}{"wave":<9}{"n":>5}{"bias":>7}{"med":>7}'
        f'{"p95":>7}{"max":>7}'
    )
    for r in results['waves']:
        add(
            f'{r["preset"]:<9}{r["reference"]:<10}{r["level"]:<19}{r["wave"]:<9}{r["n"]:>5}'
            f'{_ms(r["bias_s"], 7)}{_ms(r["median_s"], 7)}{_ms(r["p95_s"], 7)}'
            f'{_ms(r["max_s"], 7)}'
        )
    add('')
    f = results['fit']
    add(
        f'4. Fit: {f["noise"]} recording, {f["duration_s"]:g} s at {f["fs_hz"]:g} Hz, body '
        + ', '.join(f'{k} x{v:g}' for k, v in f['factors'].items())
        + f' of Table 1; {f["beats"]} beats gated on the BP feet (foot |error| median '
        f'{_ms(f["onset_timing"]["median_s"], 0, 2)} ms)'
    )
    add(
        f'{"param":<6}{"truth":>12}{"estimate":>12}{"error":>9}{"95 % interval":>26}'
        f'{"identifiable":>14}'
    )
    for name, p in f['params'].items():
        ci = (
            f'{p["ci_low"]:.4g} .. {p["ci_high"]:.4g}'
            if p['ci_low'] is not None and p['ci_high'] is not None
            else '-'
        )
        add(
            f'{name:<6}{p["truth"]:>12.4g}{p["estimate"]:>12.4g}{p["error"]:>+9.1%}{ci:>26}'
            f'{"yes" if p["identifiable"] else "no":>14}'
        )
    add(
        '   units: c14, c5 N*s/m; k5 N/m. residual (relative RMS): '
        + ', '.join(f'{k} {v:.3f}' for k, v in f['residual'].items())
        + '; ensemble noise (relative): '
        + ', '.join(f'{k} {v:.3f}' for k, v in f['noise_rel'].items())
        + f'; time shift {f["shift_s"] * 1e3:.2f} ms; on bound: {f["on_bound"] or "none"}'
    )
    for name, p in f['params'].items():
        if not p['identifiable']:
            add(f'   {name}: {p["reason"]}')
    add('')
    b = results['biosppy']
    if b is None:
        add('5. BioSPPy BCG: not found')
    else:
        iv = b['intervals']
        add(
            f'5. The real BioSPPy BCG ({b["file"]}, {b["duration_s"]:g} s at {b["fs_hz"]:g} Hz, '
            'raw counts)'
        )
        add(
            f'   J peaks {b["beats"]} ({b["valid_beats"]} valid, median SQI '
            f'{b["sqi_median"]:.2f}); heart rate {b["heart_rate_bpm"]:.1f} bpm; flagged spans '
            f'{len(b["flagged_spans_s"])}'
        )
        add(
            f'   intervals ({iv["n"]}): median {_ms(iv["median_s"], 0, 0)} ms, min '
            f'{_ms(iv["min_s"], 0, 0)} ms, max {_ms(iv["max_s"], 0, 0)} ms, max/min '
            f'{iv["max_over_min"]:.2f}; < 0.7x median: {iv["below_0.7_median"]}, > 1.4x '
            f'median: {iv["above_1.4_median"]}'
        )
        pb = b['per_beat_waves']
        add(
            f'   measured pipeline (BCG band-passed, reference J): {pb["beats"]} beats, '
            f'{pb["valid"]} valid; invalid: '
            + (', '.join(f'{k} {v}' for k, v in pb['invalid_reasons'].items()) or 'none')
        )
        add(
            '   per beat, after the reference: '
            + ', '.join(
                f'{k} {_ms(pb[k]["mean_s"], 0)} ± {_ms(pb[k]["sd_s"], 0)} ms '
                f'({pb[k]["found"]} found)'
                for k in WAVES['scale']
            )
        )
        e = b['ensemble']
        add(
            f'   ensemble of the {e["beats"]} valid beats (band-passed): '
            + ', '.join(f'{k} {_ms(v, 0)} ms' for k, v in e['waves'].items())
            + ' after J; amplitudes '
            + ', '.join(f'{k} {v:.0f}' for k, v in e['amplitudes_counts'].items() if v is not None)
            + ' counts'
        )
        if 'figure' in b:
            add(f'   figure: {Path(b["figure"]).name}')
    add('')
    add('Targets')
    for t in results['targets']:
        v = t['value']
        shown = (
            f'{v * 1e3:.2f} ms'
            if 'timing' in t['target']
            else f'{v:+.1%}'
            if 'fitted' in t['target']
            else f'{v}'
            if isinstance(v, int)
            else f'{v:.2%}'
        )
        add(f'  {"met    " if t["met"] else "NOT MET"}  {t["target"]}: {shown} (goal {t["goal"]})')
    add(f'({results["seconds"]:.0f} s)')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print JSON (and nothing else)')
    parser.add_argument('--quick', action='store_true', help='one heart rate and rate, 40 s')
    parser.add_argument('--png', metavar='DIR', type=Path, help='write DIR/biosppy_bcg.png')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing figure')
    args = parser.parse_args(argv)
    if args.png is not None:
        from bcg_msgs_py.output import check_file_output

        try:
            check_file_output(args.png / 'biosppy_bcg.png', overwrite=args.overwrite)
        except Exception as exc:  # one line, exit 1 (the project's error convention)
            print(f'error: {exc}', file=sys.stderr)
            return 1

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    results = evaluate(Plan.quick() if args.quick else Plan.full(), args.png, progress)
    results['mode'] = 'quick' if args.quick else 'full'
    if args.png is not None and results['biosppy'] and 'figure' in results['biosppy']:
        progress(f'wrote {results["biosppy"]["figure"]}')
    print(to_json(results, indent=1) if args.json else render(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
