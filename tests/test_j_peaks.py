"""J peaks from a BCG alone: beats found at the true rate (never half or double), timed to a
few ms, movement flagged, the same beats whatever the chunking, on model and real BCG.

Truth is made here: a model subject (``subject.simulate`` with heart-rate variability and
respiratory sinus arrhythmia, ``pipeline.run_model``), its J waves from the model's own wave
analysis (``analysis.analyse``) on the clean scale displacement and wrist acceleration; the
detector sees the signal with what sensors add (respiration, drift, white noise, movement
bursts). The real recording is the BioSPPy example BCG (tests/data/README.md).
"""

from __future__ import annotations

import functools
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.j_peaks import CHANNEL, JPeakConfig, JPeakDetector, detect_j_peaks
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate

BIOSPPY = Path(__file__).parent / 'data' / 'biosppy' / 'bcg.txt'
DURATION = 60.0  # s
MATCH_S = 0.05  # a detection within 50 ms of a true J is that beat
EDGE_S = 0.5  # beats this near the record's ends are not scored
SIGNALS = ('scale', 'wrist')
BURSTS = ((10.0, 12.0), (30.0, 33.0), (47.0, 48.0))  # s: movement bursts of 1-3 s


@functools.cache
def model(heart_rate_bpm: float, fs: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{signal: (clean BCG, true J times in s)} of a 60 s model subject."""
    var = Variability(hr_sd_bpm=2.0, resp_hr_bpm=3.0)
    aw = simulate(Subject(heart_rate_bpm=heart_rate_bpm), fs, DURATION, variability=var, rng=7)
    sim = run_model(aw.p0, aw.p1, aw.p2, fs)
    beats, _ = sim.features()
    out = {}
    for name, x in (('scale', sim.scale_displacement), ('wrist', sim.wrist_acceleration)):
        waves = [(b.onset_time, getattr(b, name).wave('J')) for b in beats]
        out[name] = (x, np.array([t + w.time_after_onset for t, w in waves if w.found]))
    return out


def measured_like(
    x: np.ndarray,
    fs: float,
    seed: int,
    snr_db: float | None = None,
    respiration: float = 0.0,
    drift: float = 0.0,
    bursts: tuple[tuple[float, float], ...] = (),
) -> np.ndarray:
    """``x`` plus white noise at ``snr_db`` (re its RMS), 0.25 Hz respiration and a linear
    drift (amplitudes in multiples of the BCG's largest excursion, the J), and movement bursts
    (3-15 Hz noise, RMS 8 x the BCG's) over the given spans (s)."""
    rng = np.random.default_rng(seed)
    t = np.arange(x.size) / fs
    j_amp = float(np.max(np.abs(x - np.median(x))))
    rms = float(np.std(x))
    y = x + respiration * j_amp * np.sin(2 * np.pi * 0.25 * t + 1.0)
    y = y + drift * j_amp * t / t[-1]
    if snr_db is not None:
        y = y + rng.normal(0.0, rms / 10 ** (snr_db / 20), x.size)
    sos = signal.butter(4, (3.0, 15.0), 'bandpass', fs=fs, output='sos')
    for a, b in bursts:
        i, k = round(a * fs), round(b * fs)
        noise = signal.sosfilt(sos, rng.normal(0.0, 1.0, k - i))
        y[i:k] += noise / noise.std() * 8.0 * rms
    return y


def score(truth: np.ndarray, peaks, spans, fs: float, n: int) -> dict[str, float]:
    """Sensitivity, PPV (valid peaks) and J timing errors (s) of the matched beats; beats in
    a flagged movement span, near the record's ends or outside the truth's first to last J
    excluded from both sides."""
    excluded = [(s.start / fs, s.stop / fs) for s in spans if s.reason == 'movement']

    lo, hi = max(EDGE_S, truth[0] - MATCH_S), min(n / fs - EDGE_S, truth[-1] + MATCH_S)

    def scored(t: float) -> bool:  # the last beat has no J in the truth: it has no end
        return lo <= t <= hi and not any(a <= t < b for a, b in excluded)

    true = np.array([t for t in truth if scored(t)])
    found = np.array([p.index / fs for p in peaks if p.valid and scored(p.index / fs)])
    errors, used = [], set()
    for t in true:
        k = int(np.argmin(np.abs(found - t))) if found.size else -1
        if k >= 0 and k not in used and abs(found[k] - t) <= MATCH_S:
            used.add(k)
            errors.append(found[k] - t)
    err = np.abs(errors)
    return {
        'sensitivity': len(used) / true.size,
        'ppv': len(used) / max(found.size, 1),
        'median_err': float(np.median(err)),
        'p95_err': float(np.percentile(err, 95)),
        'n_true': true.size,
    }


CONDITIONS = {
    'clean': {},
    'snr 20 dB': {'snr_db': 20.0},
    'snr 10 dB + respiration 5x + drift 3x': {'snr_db': 10.0, 'respiration': 5.0, 'drift': 3.0},
}


def _run(hr: float, fs: float, name: str, condition: dict, seed: int = 1):
    x, truth = model(hr, fs)[name]
    y = measured_like(x, fs, seed, **condition) if condition else x
    peaks, spans = detect_j_peaks(y, fs)
    return truth, peaks, spans, y


@pytest.mark.unit
@pytest.mark.parametrize('fs', [1000.0, 500.0])
@pytest.mark.parametrize('name', SIGNALS)
@pytest.mark.parametrize('condition', list(CONDITIONS))
def test_beats_and_timing_clean_to_moderate_noise(condition, name, fs):
    """Sensitivity and PPV >= 99 % clean to noisy; J timing <= 5 ms (median and 95th
    percentile) clean and at 20 dB, median <= 5 ms at 10 dB with respiration and drift."""
    truth, peaks, spans, y = _run(70.0, fs, name, CONDITIONS[condition])
    s = score(truth, peaks, spans, fs, y.size)
    assert s['n_true'] >= 65
    assert s['sensitivity'] >= 0.99, s
    assert s['ppv'] >= 0.99, s
    assert s['median_err'] <= 0.005, s
    if condition != 'snr 10 dB + respiration 5x + drift 3x':
        assert s['p95_err'] <= 0.005, s
    assert not [sp for sp in spans if sp.reason == 'movement'], 'no movement in these'
    assert all(math.isfinite(p.amplitude) and -1.0 <= p.sqi <= 1.0 for p in peaks)


@pytest.mark.unit
@pytest.mark.parametrize('fs', [1000.0, 500.0])
@pytest.mark.parametrize('name', SIGNALS)
def test_movement_bursts_flagged_and_beats_outside_found(name, fs):
    """Bursts of 1-3 s are flagged 'movement' (each covered, none much wider than the burst
    plus the RMS window and margin); outside them sensitivity and PPV >= 95 %."""
    truth, peaks, spans, y = _run(70.0, fs, name, {'snr_db': 20.0, 'bursts': BURSTS})
    moving = [(s.start / fs, s.stop / fs) for s in spans if s.reason == 'movement']
    assert all(s.channel == CHANNEL for s in spans)
    for a, b in BURSTS:
        assert any(lo <= a and b <= hi for lo, hi in moving), (a, b, moving)
    allowance = 2 * (0.25 + 0.3 + 0.3)  # s: half the RMS window + margin + filter, each side
    assert sum(hi - lo for lo, hi in moving) <= sum(b - a + allowance for a, b in BURSTS)
    for p in peaks:
        assert not any(lo * fs <= p.index < hi * fs for lo, hi in moving), 'no beat inside'
    s = score(truth, peaks, spans, fs, y.size)
    assert s['sensitivity'] >= 0.95, s
    assert s['ppv'] >= 0.95, s
    assert s['median_err'] <= 0.005, s


@pytest.mark.unit
@pytest.mark.parametrize('hr', [45.0, 60.0, 100.0, 120.0, 140.0])
@pytest.mark.parametrize('name', SIGNALS)
def test_no_half_or_double_rate(hr, name):
    """45-140 bpm, at 20 dB: every beat found once (sensitivity and PPV >= 99 %) and no
    interval near half or twice the true one."""
    fs = 500.0
    truth, peaks, spans, y = _run(hr, fs, name, CONDITIONS['snr 20 dB'])
    s = score(truth, peaks, spans, fs, y.size)
    assert s['sensitivity'] >= 0.99 and s['ppv'] >= 0.99, s
    assert s['median_err'] <= 0.005, s
    true_iv = np.diff(truth)
    iv = np.array([p.interval_s for p in peaks if math.isfinite(p.interval_s)])
    assert iv.size >= 0.9 * true_iv.size
    assert iv.min() > 0.75 * true_iv.min() and iv.max() < 1.25 * true_iv.max()
    assert abs(np.median(iv) / np.median(true_iv) - 1.0) < 0.02


@pytest.mark.unit
@pytest.mark.parametrize('hr', [45.0, 70.0])
@pytest.mark.parametrize('name', SIGNALS)
def test_secondary_wave_at_half_period_is_not_a_beat(hr, name):
    """A copy of the beat at 60 % half-way between beats (the secondary waves of a bed BCG,
    made strong): the beats are counted once, not at double rate."""
    fs = 500.0
    x, truth = model(hr, fs)[name]
    y = x + 0.6 * np.roll(x, round(0.5 * np.median(np.diff(truth)) * fs))
    peaks, spans = detect_j_peaks(y, fs)
    s = score(truth, peaks, spans, fs, y.size)
    assert s['sensitivity'] >= 0.99 and s['ppv'] >= 0.99, s
    assert abs(len(peaks) - truth.size) <= 2


@pytest.mark.unit
@pytest.mark.parametrize('hr', [60.0, 100.0, 140.0])
def test_every_beat_once_across_block_edges(hr):
    """Clean signals: each true J exactly once, also those on a block edge (the beat's block
    is decided by its detection-band peak, not by its window-dependent J refinement; at
    100 bpm a J at 56.0 s was kept by neither block before)."""
    fs = 500.0
    for name in SIGNALS:
        truth, peaks, spans, y = _run(hr, fs, name, {})
        s = score(truth, peaks, spans, fs, y.size)
        assert s['sensitivity'] == 1.0 and s['ppv'] == 1.0, (name, s)
        index = [p.index for p in peaks]
        assert index == sorted(set(index))


@pytest.mark.unit
def test_chunk_invariance():
    """Random chunkings of a noisy 60 s BCG with a movement burst and a NaN run give exactly
    the beats and spans of the whole signal."""
    fs = 500.0
    x, _ = model(70.0, fs)['wrist']
    y = measured_like(x, fs, 3, snr_db=15.0, bursts=((20.0, 22.0),))
    y[round(40.0 * fs) : round(40.4 * fs)] = np.nan
    whole = detect_j_peaks(y, fs)
    assert len(whole[0]) > 50 and whole[1]
    rng = np.random.default_rng(0)
    for trial in range(3):
        det = JPeakDetector(fs)
        peaks, spans, pos = [], [], 0
        while pos < y.size:
            k = int(rng.integers(1, 6000)) if trial else round(0.02 * fs)  # first: 20 ms
            a, b = det.process(y[pos : pos + k])
            peaks += a
            spans += b
            pos += k
        a, b = det.flush()
        assert (peaks + a, spans + b) == whole


@pytest.mark.unit
def test_memory_is_flat():
    """Ten minutes streamed in 1 s chunks: the detector holds one window, not the stream."""
    fs = 250.0
    x, _ = model(70.0, 500.0)['scale']
    one = x[::2]  # 60 s at 250 Hz
    det = JPeakDetector(fs)
    tracemalloc.start()
    try:
        sizes = []
        for _minute in range(10):
            for k in range(0, one.size, round(fs)):
                det.process(one[k : k + round(fs)])
            sizes.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    assert det.runner.samples_seen == 10 * one.size
    assert max(sizes[2:]) - min(sizes[2:]) < 200_000, sizes  # bytes


@pytest.mark.unit
def test_unit_agnostic():
    """The same beats from counts, metres or micrometres: thresholds are ratios."""
    fs = 500.0
    x, _ = model(70.0, fs)['scale']
    y = measured_like(x, fs, 5, snr_db=20.0)
    base, _ = detect_j_peaks(y, fs)
    for gain, offset in ((1e6, 0.0), (4096 / 3e-6, 2048.0)):
        scaled, _ = detect_j_peaks(gain * y + offset, fs)
        assert [p.index for p in scaled] == [p.index for p in base]
        assert [p.valid for p in scaled] == [p.valid for p in base]
        np.testing.assert_allclose([p.sqi for p in scaled], [p.sqi for p in base], atol=1e-9)
        np.testing.assert_allclose(
            [p.amplitude for p in scaled], [gain * p.amplitude for p in base], rtol=1e-6
        )


@pytest.mark.unit
def test_inverted_sensor_with_polarity():
    """A sensor mounted the other way round: polarity -1 finds the same J peaks."""
    fs = 500.0
    x, _ = model(70.0, fs)['wrist']
    base, _ = detect_j_peaks(x, fs)
    flipped, _ = detect_j_peaks(-x, fs, JPeakConfig(polarity=-1))
    assert [p.index for p in flipped] == [p.index for p in base]


@pytest.mark.unit
def test_non_finite_samples_are_a_span_never_a_crash():
    """NaN and inf runs: one span each, no beat in them, every number out finite."""
    fs = 500.0
    x, truth = model(70.0, fs)['scale']
    y = x.copy()
    y[round(15.0 * fs) : round(16.5 * fs)] = np.nan
    y[round(35.0 * fs) : round(35.01 * fs)] = np.inf
    peaks, spans = detect_j_peaks(y, fs)
    bad = [s for s in spans if s.reason == 'non-finite samples']
    assert [(s.start, s.stop) for s in bad] == [
        (round(15.0 * fs), round(16.5 * fs)),
        (round(35.0 * fs), round(35.01 * fs)),
    ]
    assert not [p for p in peaks if 15.0 * fs <= p.index < 16.5 * fs]
    assert all(math.isfinite(p.amplitude) and math.isfinite(p.sqi) for p in peaks)
    gaps = [(15.0, 16.5), (35.0, 35.01)]  # s

    def near_gap(t: float, by: float) -> bool:
        return any(a - by <= t < b + by for a, b in gaps)

    found = np.array([p.index / fs for p in peaks])
    missed = [t for t in truth if np.min(np.abs(found - t)) > MATCH_S]
    assert missed and all(near_gap(t, 0.0) for t in missed), missed
    invalid = [p for p in peaks if not p.valid]
    assert all(near_gap(p.index / fs, 0.75) for p in invalid), invalid  # template + margin
    assert all('flagged span' in p.invalid_reason for p in invalid)
    assert score(truth, peaks, [], fs, y.size)['ppv'] >= 0.99
    all_nan, all_spans = detect_j_peaks(np.full(round(20 * fs), np.nan), fs)
    assert all_nan == [] and sum(s.n_samples for s in all_spans) == round(20 * fs)


@pytest.mark.unit
def test_saturation_flagged_as_movement():
    """A movement that drives the sensor to its rails: the clipped run is flagged."""
    fs = 500.0
    x, _ = model(70.0, fs)['scale']
    y = measured_like(x, fs, 2, snr_db=30.0, bursts=((25.0, 27.0),))
    rail = float(np.max(np.abs(x))) * 3
    y = np.clip(y, -rail, rail)
    peaks, spans = detect_j_peaks(y, fs)
    sat = [s for s in spans if s.reason == 'movement' and s.detail == 'saturated']
    assert sat and all(24.5 * fs <= s.start and s.stop <= 27.5 * fs for s in sat)
    assert not [p for p in peaks if 25.0 * fs <= p.index < 27.0 * fs]


@pytest.mark.unit
def test_respiration_flagged_only_when_it_dominates():
    """5 x the J amplitude of respiration is removed by the band-pass, not flagged; 500 x
    dominates and is flagged 'respiration', the beats still found."""
    fs = 500.0
    x, truth = model(70.0, fs)['scale']
    for factor, flagged in ((5.0, False), (500.0, True)):
        y = measured_like(x, fs, 4, snr_db=30.0, respiration=factor)
        peaks, spans = detect_j_peaks(y, fs)
        resp = [s for s in spans if s.reason == 'respiration']
        assert bool(resp) == flagged, (factor, resp[:2])
        s = score(truth, peaks, spans, fs, y.size)
        assert s['sensitivity'] >= 0.99 and s['ppv'] >= 0.99, (factor, s)


def biosppy() -> tuple[np.ndarray, float]:
    """The BioSPPy example BCG (raw counts) and its sample rate from the header."""
    lines = BIOSPPY.read_text(encoding='utf-8').splitlines()
    header = [ln for ln in lines if ln.startswith('#')]
    rate = next(ln for ln in header if 'Sampling Rate' in ln).split('=')[-1]
    return np.array([float(ln) for ln in lines if ln and not ln.startswith('#')]), float(rate)


@pytest.mark.unit
def test_real_biosppy_bcg_no_half_or_double_rate():
    """The real BCG: about 18 beats, every interval within 25 % of the median (a naive
    1-20 Hz peak picker finds 0.4 s intervals among the 0.8 s ones), all valid."""
    x, fs = biosppy()
    assert fs == 1000.0 and x.size == 15000
    sos = signal.butter(2, (1.0, 20.0), 'bandpass', fs=fs, output='sos')
    naive = np.diff(signal.find_peaks(signal.sosfiltfilt(sos, x - x.mean()), distance=300)[0])
    assert np.sum(naive < 0.5 * fs) >= 10, 'the naive picker finds 0.4 s intervals'
    peaks, spans = detect_j_peaks(x, fs)
    iv = np.diff([p.index for p in peaks]) / fs
    assert 17 <= len(peaks) <= 19
    assert np.all(np.abs(iv / np.median(iv) - 1.0) <= 0.25), iv
    assert 0.7 <= np.median(iv) <= 0.9
    assert all(p.valid for p in peaks) and min(p.sqi for p in peaks) > 0.7
    assert not spans
    finite = [p.interval_s for p in peaks if math.isfinite(p.interval_s)]
    np.testing.assert_allclose(finite, iv[-len(finite) :])


@pytest.mark.unit
def test_config_checked():
    with pytest.raises(ParameterError, match='heart_rate_bpm'):
        JPeakConfig(heart_rate_bpm=(150.0, 40.0))
    with pytest.raises(ParameterError, match='band_hz'):
        JPeakConfig(band_hz=(5.0, 4.0))
    with pytest.raises(ParameterError, match='polarity'):
        JPeakConfig(polarity=0)
    with pytest.raises(ParameterError, match='sample rate'):
        JPeakDetector(30.0)
    with pytest.raises(InputError, match='1-D'):
        detect_j_peaks(np.zeros((3, 1000)), 500.0)
