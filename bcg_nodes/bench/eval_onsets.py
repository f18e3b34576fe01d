"""Judge the beat-onset detector as arterial-pressure onset detectors are judged.

Sensitivity (Se) and positive predictivity (PPV) of onsets within 20 ms of the reference
foot (Zong et al. 2003 report 99.3 % for theirs), and the timing error, on

1. generated BP with exactly known feet, over heart rates 40-180 bpm, with white noise and
   baseline wander, at 125 and 500 Hz;
2. the real recording in tests/data/physionet (radial ABP + ECG, 125 Hz): the reference foot of
   each beat is its ECG R peak (wfdb's XQRS detector) plus the recording's median
   R-to-foot delay; the delay's spread is the timing error. Beats in flagged spans are
   left out of both counts.

Usage: python -m bcg_nodes.bench.eval_onsets [--json]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from bcg_nodes.core.beat_shape import BeatShape, GeneratedP0, generate_p0
from bcg_nodes.core.beats import segment_beats
from bcg_nodes.core.onsets import detect_onsets
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.units import PA_PER_MMHG as MMHG
from bcg_nodes.runtime import to_json
from bcg_nodes.samples import shared_record

RECORD = shared_record()
TOL = 0.020


def match(
    detected: np.ndarray, reference: np.ndarray, tol: float = TOL
) -> tuple[float, float, np.ndarray]:
    """Greedy one-to-one matching of onset times (s) within ``tol`` (s).

    Returns Se (matched / reference), PPV (matched / detected) and the matched onsets'
    timing errors, detected - reference (s).
    """
    used = np.zeros(detected.size, bool)
    errors = []
    for r in reference:
        if not detected.size:
            break
        k = int(np.argmin(np.abs(detected - r)))
        if abs(detected[k] - r) <= tol and not used[k]:
            used[k] = True
            errors.append(detected[k] - r)
    se = used.sum() / max(reference.size, 1)
    ppv = used.sum() / max(detected.size, 1)
    return float(se), float(ppv), np.asarray(errors)


def score(detected: np.ndarray, reference: np.ndarray, tol: float = TOL) -> dict:
    """:func:`match` as a table row: counts, Se, PPV, error mean / SD / max (ms)."""
    se, ppv, errors = match(detected, reference, tol)
    e = errors * 1e3
    return {
        'reference': int(reference.size),
        'detected': int(detected.size),
        'matched': int(e.size),
        'se': se,
        'ppv': ppv,
        'error_mean_ms': float(e.mean()) if e.size else None,
        'error_sd_ms': float(e.std()) if e.size else None,
        'error_max_ms': float(np.abs(e).max()) if e.size else None,
    }


def noisy_bp(
    fs: float,
    duration: float,
    heart_rate_bpm: float,
    rng: np.random.Generator,
    *,
    noise_mmhg: float = 0.0,
    wander_mmhg: float = 0.0,
    first_onset: float = 0.41,
    wander_phase: float = 0.0,
) -> tuple[np.ndarray, GeneratedP0]:
    """Generated root pressure (Pa, 125/75 mmHg, typical variability) with exactly known
    feet, plus white noise (SD ``noise_mmhg``) and a 0.2 Hz baseline wander (amplitude
    ``wander_mmhg``). Hearts above 150 bpm eject briefly: a shorter upstroke and ejection,
    as physiology does. Returns the noisy samples and the clean generated record."""
    shape = (
        BeatShape()
        if heart_rate_bpm <= 150
        else BeatShape(foot_to_peak=0.06, ejection_duration=0.17)
    )
    gen = generate_p0(
        fs,
        duration,
        heart_rate_bpm=heart_rate_bpm,
        sbp=125 * MMHG,
        dbp=75 * MMHG,
        shape=shape,
        variability=Variability.typical(),
        rng=rng,
        first_onset=first_onset,
    )
    t = gen.time
    p = (
        gen.p0
        + noise_mmhg * MMHG * rng.standard_normal(t.size)
        + wander_mmhg * MMHG * np.sin(2 * np.pi * 0.2 * t + wander_phase)
    )
    return p, gen


def synthetic_cases() -> list[dict]:
    rows = []
    for fs in (125.0, 500.0):
        for hr in (40, 60, 90, 120, 150, 180):
            for noise, wander in ((0.0, 0.0), (2.0, 8.0), (4.0, 15.0)):
                rng = np.random.default_rng(hr + int(fs))
                p, gen = noisy_bp(fs, 120.0, hr, rng, noise_mmhg=noise, wander_mmhg=wander)
                onsets, _ = detect_onsets(p, fs)
                got = np.array([o.time for o in onsets])
                row = score(got, gen.onset_times)
                rows.append(
                    {'fs_hz': fs, 'hr_bpm': hr, 'noise_mmhg': noise, 'wander_mmhg': wander, **row}
                )
    return rows


def real_record() -> dict | None:
    if RECORD is None:
        return None
    import wfdb
    from wfdb import processing

    rec = wfdb.rdrecord(str(RECORD))
    fs = float(rec.fs)
    abp = rec.p_signal[:, rec.sig_name.index('ABP')] * MMHG
    onsets, spans = detect_onsets(abp, fs)
    beats, _ = segment_beats(abp, fs)
    r = processing.xqrs_detect(rec.p_signal[:, rec.sig_name.index('II')], fs=fs, verbose=False) / fs
    got = np.array([o.time for o in onsets])
    pat = np.array([np.min((t - r)[(t - r) > 0.03]) for t in got if np.any((t - r) > 0.03)])
    delay = float(np.median(pat))
    bad = [(s.start / fs - 0.5, s.stop / fs + 0.5) for s in spans]

    def clean(t: float) -> bool:
        return not any(a <= t <= b for a, b in bad)

    ref = np.array([x + delay for x in r if clean(x + delay)])
    det = np.array([t for t in got if clean(t)])
    row = score(det, ref)
    counted = score(np.array([b.onset.time for b in beats if b.valid and clean(b.onset.time)]), ref)
    return {
        'counted_beats': counted,
        'record': RECORD.name,
        'r_peaks': int(r.size),
        'r_to_foot_median_ms': delay * 1e3,
        'r_to_foot_sd_ms': float(np.std(pat[np.abs(pat - delay) < TOL]) * 1e3),
        'flagged_spans_s': [
            (round(s.start / fs, 2), round(s.stop / fs, 2), s.reason) for s in spans
        ],
        'beats': len(beats),
        'valid_beats': sum(b.valid for b in beats),
        'invalid_beats': [(round(b.onset.time, 2), b.reason) for b in beats if not b.valid],
        **row,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    rows, real = synthetic_cases(), real_record()
    if args.json:
        print(to_json({'synthetic': rows, 'real': real}))
        return 0
    print('synthetic BP, exact feet; Se / PPV within 20 ms; error = detected - true foot (ms)')
    print(
        f'{"fs":>5} {"HR":>4} {"noise":>5} {"wander":>6} {"ref":>5} {"Se":>7} {"PPV":>7} '
        f'{"mean":>6} {"sd":>5} {"max":>5}'
    )
    for r in rows:
        print(
            f'{r["fs_hz"]:>5.0f} {r["hr_bpm"]:>4} {r["noise_mmhg"]:>5.1f} '
            f'{r["wander_mmhg"]:>6.1f} {r["reference"]:>5} {r["se"]:>7.2%} {r["ppv"]:>7.2%} '
            f'{r["error_mean_ms"]:>6.1f} {r["error_sd_ms"]:>5.1f} {r["error_max_ms"]:>5.1f}'
        )
    ref = sum(r['reference'] for r in rows)
    print(
        f'all synthetic: Se {sum(r["matched"] for r in rows) / ref:.2%}, PPV '
        f'{sum(r["matched"] for r in rows) / sum(r["detected"] for r in rows):.2%} '
        f'({ref} reference beats)'
    )
    if real:
        print(
            f'\nreal record {real["record"]} (ECG-paced reference, R-to-foot '
            f'{real["r_to_foot_median_ms"]:.1f} ms, spread {real["r_to_foot_sd_ms"]:.1f} ms):'
        )
        print(
            f'  Se {real["se"]:.2%}, PPV {real["ppv"]:.2%} ({real["reference"]} reference, '
            f'{real["detected"]} detected outside flagged spans)'
        )
        c = real['counted_beats']
        print(
            f'  counted (valid) beats only: PPV {c["ppv"]:.2%} ({c["detected"]} beats), '
            f'Se {c["se"]:.2%} (ectopic and noisy beats are left out on purpose)'
        )
        print(f'  beats {real["beats"]}, valid {real["valid_beats"]}; flagged spans:')
        for a, b, why in real['flagged_spans_s']:
            print(f'    {a:7.2f}-{b:7.2f} s  {why}')
        for t, why in real['invalid_beats']:
            print(f'    beat at {t:7.2f} s invalid: {why}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
