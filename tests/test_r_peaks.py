"""ECG R peaks (bcg_nodes.core.r_peaks): a synthetic ECG with known R times, the real
MIMIC-III record beside its arterial pressure, artefacts and bad input, streaming."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
import pytest

from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.onsets import detect_onsets
from bcg_nodes.core.r_peaks import RPeak, RPeakConfig, RPeakDetector, detect_r_peaks
from bcg_nodes.core.units import PA_PER_MMHG

pytestmark = pytest.mark.unit

MIMIC = Path(__file__).parent / 'data' / 'physionet' / '3975656_0015'

# McSharry, Clifford, Tarassenko and Smith, IEEE Trans. Biomed. Eng. 50(3):289-294 (2003),
# Table 1: P, Q, R, S, T as (angle theta_i (rad), a_i, b_i (rad)). A wave of the model's
# z(t) is a Gaussian of height a_i b_i^2 and width b_i / omega about theta_i / omega after R.
WAVES = (
    (-np.pi / 3, 1.2, 0.25),
    (-np.pi / 12, -5.0, 0.1),
    (0.0, 30.0, 0.1),
    (np.pi / 12, -7.5, 0.1),
    (np.pi / 2, 0.75, 0.4),
)


def _synthetic_ecg(
    fs: float, duration: float = 120.0, seed: int = 0, noise_v: float = 60e-6
) -> tuple[np.ndarray, np.ndarray]:
    """(ECG (V, shape (n,)), true R times (s)): 1 mV R waves, RR 0.85 s with respiratory
    (0.25 Hz) and Mayer-wave (0.1 Hz) variability and random jitter, wave timing and widths
    scaled by sqrt(RR) (QT after Bazett), 0.3 mV respiratory and 0.5 mV slow baseline
    wander, white noise and 10 µV of 50 Hz mains."""
    rng = np.random.default_rng(seed)
    n = int(duration * fs)
    t = np.arange(n) / fs
    r_times = [1.0]
    while True:
        tk = r_times[-1]
        rr = 0.85 + 0.04 * np.sin(2 * np.pi * 0.25 * tk) + 0.03 * np.sin(2 * np.pi * 0.1 * tk)
        if tk + rr + rng.normal(0.0, 0.015) > duration - 1.0:
            break
        r_times.append(tk + rr + rng.normal(0.0, 0.015))
    r = np.array(r_times)
    x = np.zeros(n)
    scale = 1e-3 / (30.0 * 0.1**2)  # R wave 1 mV
    for tr, rr in zip(r, np.diff(r, prepend=r[0] - 0.85)):
        for theta, a, b in WAVES:
            centre, width = tr + theta / (2 * np.pi) * np.sqrt(rr), b / (2 * np.pi) * np.sqrt(rr)
            i0, i1 = max(0, int((centre - 6 * width) * fs)), min(n, int((centre + 6 * width) * fs))
            x[i0:i1] += scale * a * b**2 * np.exp(-0.5 * ((t[i0:i1] - centre) / width) ** 2)
    x += 0.3e-3 * np.sin(2 * np.pi * 0.25 * t + 1.0) + 0.5e-3 * np.sin(2 * np.pi * 0.03 * t)
    x += rng.normal(0.0, noise_v, n) + 10e-6 * np.sin(2 * np.pi * 50.0 * t)
    return x, r


def _score(peaks: list[RPeak], truth: np.ndarray, fs: float) -> tuple[float, float, float]:
    """(sensitivity, PPV, largest timing error (s)): a true R matches the nearest peak
    within 50 ms, each peak at most once."""
    found = np.array([p.index for p in peaks]) / fs
    used: set[int] = set()
    errors = []
    for tr in truth:
        if found.size:
            k = int(np.argmin(np.abs(found - tr)))
            if abs(found[k] - tr) <= 0.05 and k not in used:
                used.add(k)
                errors.append(abs(found[k] - tr))
    return len(used) / truth.size, len(used) / max(1, found.size), max(errors, default=np.inf)


@pytest.mark.parametrize('fs', [500.0, 1000.0])
def test_synthetic_r_peaks_are_all_found_within_5_ms(fs: float) -> None:
    x, truth = _synthetic_ecg(fs)
    peaks, spans = detect_r_peaks(x, fs)
    sensitivity, ppv, worst = _score(peaks, truth, fs)
    assert sensitivity >= 0.99 and ppv >= 0.99
    assert worst <= 0.005
    assert spans == []
    assert all(0.5e-3 < p.amplitude < 1.5e-3 for p in peaks)  # upright R of 1 mV
    rr = [p.rr_s for p in peaks]
    assert rr[0] is None
    assert rr[1:] == pytest.approx(np.diff([p.index for p in peaks]) / fs)


def test_an_inverted_lead_is_found_with_negative_amplitudes() -> None:
    fs = 500.0
    x, truth = _synthetic_ecg(fs, seed=1)
    peaks, _ = detect_r_peaks(-x, fs)
    sensitivity, ppv, worst = _score(peaks, truth, fs)
    assert sensitivity >= 0.99 and ppv >= 0.99 and worst <= 0.005
    assert all(p.amplitude < -0.5e-3 for p in peaks)


@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_a_gap_is_flagged_with_no_peak_inside_and_the_others_kept(bad: float) -> None:
    fs = 500.0
    x, truth = _synthetic_ecg(fs, seed=2)
    a, b = int(20.0 * fs), int(25.0 * fs)
    x[a:b] = bad
    peaks, spans = detect_r_peaks(x, fs)
    assert [(s.start, s.stop, s.reason, s.channel) for s in spans] == [
        (a, b, 'non-finite samples', 'ecg')
    ]
    index = np.array([p.index for p in peaks])
    assert not np.any((index >= a) & (index < b))
    assert all(np.isfinite(p.amplitude) for p in peaks)
    outside = truth[(truth < 20.0 - 0.2) | (truth > 25.0 + 0.2)]
    sensitivity, _, worst = _score(peaks, outside, fs)
    assert sensitivity == 1.0 and worst <= 0.005
    after = next(p for p in peaks if p.index >= b)
    assert after.rr_s is None  # the interval spans the gap


def test_a_lead_off_and_a_clipped_stretch_are_flagged() -> None:
    fs = 500.0
    x, truth = _synthetic_ecg(fs, seed=3)
    off = slice(int(30.0 * fs), int(33.0 * fs))
    x[off] = 0.0  # lead off: a flat line
    clip = slice(int(10.0 * fs), int(15.0 * fs))
    rail = float(np.max(np.delete(x, np.r_[clip]))) + 0.1e-3
    x[clip] += 1.0e-3 * np.hanning(clip.stop - clip.start) ** 0.1  # a movement, 5 s
    x = np.minimum(x, rail)  # ... lifts the R waves into the amplifier's rail
    peaks, spans = detect_r_peaks(x, fs)
    flat = [s for s in spans if s.reason == 'flat line']
    assert len(flat) == 1 and flat[0].start <= off.start + 1 and flat[0].stop >= off.stop - 1
    saturated = [s for s in spans if s.reason == 'saturation']
    assert saturated and all(clip.start <= s.start and s.stop <= clip.stop for s in saturated)
    assert {s.reason for s in spans} == {'flat line', 'saturation'}
    assert all(s.channel == 'ecg' for s in spans)
    clean = truth[(np.abs(truth - 12.5) > 3.0) & (np.abs(truth - 31.5) > 2.0)]
    sensitivity, _, worst = _score(peaks, clean, fs)
    assert sensitivity == 1.0 and worst <= 0.005
    index = np.array([p.index for p in peaks])
    assert not np.any((index >= off.start) & (index < off.stop))


def test_bad_input_and_impossible_parameters_raise_one_clear_error() -> None:
    x, _ = _synthetic_ecg(500.0, duration=10.0)
    with pytest.raises(ParameterError, match='resample the ECG to at least 100 Hz'):
        detect_r_peaks(x, 50.0)
    with pytest.raises(ParameterError, match='resample'):
        RPeakDetector(80.0)
    with pytest.raises(ParameterError, match='fs'):
        detect_r_peaks(x, float('nan'))
    with pytest.raises(InputError, match='too short .* give at least 2 s'):
        detect_r_peaks(x[:500], 500.0)
    with pytest.raises(InputError, match='1-D'):
        detect_r_peaks(np.stack([x, x]), 500.0)
    with pytest.raises(ParameterError, match='lowpass_hz'):
        detect_r_peaks(x[::5], 100.0, config=RPeakConfig(lowpass_hz=60.0))
    for bad in (
        {'hr_min_bpm': 100.0},
        {'refractory_s': -0.2},
        {'highpass_hz': 50.0},
        {'search_s': 0.5},
        {'min_run_s': 0.5},
        {'context_s': 1.0},
        {'clip_s': 2.0},
        {'flat_tolerance_v': float('nan')},
    ):
        with pytest.raises(ParameterError):
            RPeakConfig(**bad)


def test_an_all_missing_or_flat_ecg_gives_spans_and_no_peaks() -> None:
    fs = 250.0
    peaks, spans = detect_r_peaks(np.full(2500, np.nan), fs)
    assert peaks == [] and [(s.start, s.stop, s.reason) for s in spans] == [
        (0, 2500, 'non-finite samples')
    ]
    peaks, spans = detect_r_peaks(np.full(2500, 1e-4), fs)
    assert peaks == [] and [(s.start, s.stop, s.reason) for s in spans] == [(0, 2500, 'flat line')]
    x = np.full(2500, np.nan)
    x[1000:1200] = 0.0  # 0.8 s of signal between gaps: too short to search
    peaks, spans = detect_r_peaks(x, fs)
    assert peaks == [] and ('too short for QRS detection', 1000, 1200) in {
        (s.reason, s.start, s.stop) for s in spans
    }


def _stream(detector: RPeakDetector, x: np.ndarray, cuts: np.ndarray) -> tuple[list, list]:
    peaks, spans = [], []
    for chunk in np.split(x, cuts):
        p, s = detector.process(chunk)
        peaks += p
        spans += s
    p, s = detector.flush()
    return peaks + p, spans + s


def test_streaming_gives_the_same_peaks_however_the_stream_is_cut() -> None:
    fs = 250.0
    x, truth = _synthetic_ecg(fs, seed=4)
    gap = slice(int(9.5 * fs), int(10.5 * fs))  # over the first block edge (10 s)
    x[gap] = np.nan
    detector = RPeakDetector(fs)
    whole = _stream(detector, x, np.array([], dtype=int))
    assert [(s.start, s.stop, s.reason) for s in whole[1]] == [
        (gap.start, gap.stop, 'non-finite samples')
    ]
    outside = truth[np.abs(truth - 10.0) > 0.7]
    sensitivity, ppv, worst = _score(whole[0], outside, fs)
    assert sensitivity == 1.0 and worst <= 0.005
    assert _score(whole[0], truth, fs)[1] == 1.0  # no extra peak, none twice at a block edge
    rng = np.random.default_rng(5)
    for _ in range(3):
        cuts = np.cumsum(rng.integers(1, 3000, size=40))
        assert _stream(detector, x, cuts[cuts < x.size]) == whole
    one_by_one = np.arange(1, int(12.0 * fs))  # sample by sample over the first block
    assert _stream(detector, x, one_by_one) == whole
    detector.process(x[:1234])
    detector.reset()
    assert _stream(detector, x, np.array([777])) == whole


def test_streaming_memory_stays_flat_on_a_long_stream() -> None:
    fs, minutes = 125.0, 10
    x, truth = _synthetic_ecg(fs, duration=60.0 * minutes, seed=6)
    detector = RPeakDetector(fs)
    chunk = int(fs)
    window = int((detector.config.block_s + 2 * detector.config.context_s) * fs)
    buffered, objects, found = [], [], 0
    for k in range(0, x.size, chunk):
        found += len(detector.process(x[k : k + chunk])[0])
        buffered.append(detector.runner.samples_held)  # the samples the stream holds
        if k % (60 * chunk) == 0:
            gc.collect()
            objects.append(len(gc.get_objects()))
    found += len(detector.flush()[0])
    assert found == pytest.approx(truth.size, abs=2)
    assert max(buffered) <= window + chunk  # one block and its context, however long
    assert max(objects[2:]) - min(objects[2:]) < 100  # no list of peaks or spans grows


def _mimic() -> tuple[np.ndarray, np.ndarray, float]:
    import wfdb

    record = wfdb.rdrecord(str(MIMIC))
    names = record.sig_name
    assert record.units[names.index('II')] == 'mV' and record.units[names.index('ABP')] == 'mmHg'
    ecg = record.p_signal[:, names.index('II')] * 1e-3  # mV -> V
    abp = record.p_signal[:, names.index('ABP')] * PA_PER_MMHG
    return ecg, abp, float(record.fs)


def _valid(t: np.ndarray) -> np.ndarray:
    """Times clear of the record's first 12 s (the pressure line's flush) and of the
    pressure disturbance at 248-254 s."""
    return (t > 12.0) & ~((t > 245.0) & (t < 257.0)) & (t < 299.0)


def test_mimic_every_bp_beat_is_preceded_by_exactly_one_r_peak() -> None:
    ecg, abp, fs = _mimic()
    peaks, spans = detect_r_peaks(ecg, fs)
    assert spans == []
    r = np.array([p.index for p in peaks]) / fs
    feet = np.array([o.time for o in detect_onsets(abp, fs)[0]])
    feet = feet[_valid(feet)]
    assert feet.size > 250
    before = [r[(r >= f - 0.35) & (r <= f - 0.04)] for f in feet]
    assert [m.size for m in before] == [1] * feet.size  # sensitivity 100 %
    delay = np.array([f - m[0] for f, m in zip(feet, before)])
    q25, q50, q75 = np.percentile(delay, [25, 50, 75])
    assert 0.04 < q50 < 0.35 and q75 - q25 < 0.02
    inside = r[_valid(r) & _valid(r + 0.35)]
    matched = [np.any((feet >= t + 0.04) & (feet <= t + 0.35)) for t in inside]
    assert np.mean(matched) >= 0.99  # PPV against the BP beats (a PVC has no pulse)


def test_mimic_streamed_in_chunks_agrees_with_the_whole_record() -> None:
    ecg, _, fs = _mimic()
    offline = {p.index for p in detect_r_peaks(ecg, fs)[0]}
    rng = np.random.default_rng(7)
    cuts = np.cumsum(rng.integers(1, 400, size=200))
    peaks, spans = _stream(RPeakDetector(fs), ecg, cuts[cuts < ecg.size])
    streamed = {p.index for p in peaks}
    assert spans == []
    assert len(offline & streamed) >= 0.99 * max(len(offline), len(streamed))


def test_stages_finite_runs_leaves_out_inf() -> None:
    from bcg_nodes.core.stages import finite_runs

    assert finite_runs(np.array([1.0, np.inf, 2.0])) == [(0, 1), (2, 3)]
