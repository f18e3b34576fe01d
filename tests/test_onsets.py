"""Beat onsets and beat segmentation: synthetic BP with exact feet, noise, artefacts, real data."""

from __future__ import annotations

import numpy as np
import pytest

from bcg_nodes.bench.eval_onsets import TOL as TOLERANCE_S
from bcg_nodes.bench.eval_onsets import match, noisy_bp
from bcg_nodes.core.beats import BeatConfig, BeatSegmenter, segment_beats
from bcg_nodes.core.onsets import OnsetConfig, OnsetDetector, detect_onsets
from bcg_nodes.core.units import PA_PER_MMHG as MMHG
from bcg_nodes.samples import shared_record

pytestmark = pytest.mark.unit

RECORD = shared_record()


def synthetic(
    hr: float,
    duration: float = 60.0,
    fs: float = 250.0,
    seed: int = 0,
    noise_mmhg: float = 0.0,
    wander_mmhg: float = 0.0,
):
    rng = np.random.default_rng(seed)
    return noisy_bp(
        fs,
        duration,
        hr,
        rng,
        noise_mmhg=noise_mmhg,
        wander_mmhg=wander_mmhg,
        first_onset=0.37,
        wander_phase=1.0,
    )


@pytest.mark.parametrize('hr', [40, 60, 90, 120, 150, 180])
def test_clean_synthetic_every_heart_rate(hr):
    p, gen = synthetic(hr)
    onsets, spans = detect_onsets(p, gen.fs)
    ref = gen.onset_times[gen.onset_times > 3.5]  # after the learning window
    got = np.array([o.time for o in onsets])
    se, ppv, err = match(got[got > 3.4], ref)
    assert spans == []
    assert se == 1.0 and ppv == 1.0, (se, ppv)
    assert np.abs(err).max() < TOLERANCE_S
    assert abs(np.mean(err)) < 0.012


@pytest.mark.parametrize('fs', [100.0, 125.0, 1000.0])
def test_noise_and_baseline_wander(fs):
    p, gen = synthetic(75, duration=120.0, fs=fs, seed=4, noise_mmhg=2.0, wander_mmhg=8.0)
    onsets, _ = detect_onsets(p, fs)
    ref = gen.onset_times[gen.onset_times > 3.5]
    got = np.array([o.time for o in onsets])
    se, ppv, err = match(got[got > 3.4], ref)
    assert se >= 0.99 and ppv >= 0.99, (se, ppv)
    assert np.sqrt(np.mean(err**2)) < 0.012


def test_chunking_does_not_change_anything():
    p, gen = synthetic(80, duration=40.0, seed=2, noise_mmhg=1.0)
    p = p.copy()
    p[4000:4100] = np.nan  # and a flagged span
    p[6000:6200] = 400 * MMHG
    whole, whole_spans = detect_onsets(p, gen.fs)
    rng = np.random.default_rng(9)
    det = OnsetDetector(gen.fs)
    got, spans, i = [], [], 0
    while i < p.size:
        k = int(rng.choice([0, 1, 2, 17, 250, 999]))
        o, s = det.process(p[i : i + k])
        got += o
        spans += s
        i += k
    o, s = det.flush()
    assert got + o == whole and spans + s == whole_spans
    assert len(whole) > 40


def test_artefacts_are_flagged_not_counted():
    fs = 250.0
    p, gen = synthetic(70, duration=60.0, fs=fs, seed=5)
    p = p.copy()
    p[int(20 * fs) : int(21.5 * fs)] = np.nan  # NaN run
    p[int(30 * fs) : int(32 * fs)] = p[int(30 * fs)]  # flat line (transducer stuck)
    p[int(40 * fs) : int(41 * fs)] = 310 * MMHG  # saturated
    p[int(50 * fs) : int(50.2 * fs)] = np.inf
    onsets, spans = detect_onsets(p, fs)
    reasons = {(round(s.start / fs, 1), s.reason) for s in spans}
    assert (20.0, 'non-finite samples') in reasons
    assert (30.0, 'flat line') in reasons
    assert (40.0, 'pressure outside the physiological range') in reasons
    assert (50.0, 'non-finite samples') in reasons
    for s in spans:
        assert not any(s.start - 0.2 * fs <= o.index <= s.stop for o in onsets), s
    # beats elsewhere are all found
    got = np.array([o.time for o in onsets])
    clean = [
        t
        for t in gen.onset_times
        if t > 3.5 and not any(s.start / fs - 1.2 <= t <= s.stop / fs + 0.2 for s in spans)
    ]
    se, _, _ = match(got, np.array(clean))
    assert se == 1.0


def test_memory_stays_flat():
    fs = 500.0
    p, _ = synthetic(72, duration=600.0, fs=fs, seed=1)
    det = OnsetDetector(fs)
    sizes = []
    for i in range(0, p.size, 500):
        det.process(p[i : i + 500])
        sizes.append(det.buffered_samples)
    assert max(sizes[20:]) <= det.config.buffer_s * fs + 500
    assert max(sizes[-100:]) == max(sizes[20:120])


def test_all_bad_stream_and_empty_chunks():
    det = OnsetDetector(125.0)
    assert det.process(np.array([])) == ([], [])
    onsets, spans = det.process(np.full(1000, np.nan))
    o2, s2 = det.flush()
    assert onsets + o2 == []
    assert [(s.start, s.stop, s.reason) for s in spans + s2] == [(0, 1000, 'non-finite samples')]


def test_config_is_validated():
    with pytest.raises(
        ValueError,
        match='OnsetConfig.threshold_fraction = -1.0 is not allowed: it must be finite and > 0',
    ):
        OnsetConfig(threshold_fraction=-1.0)
    with pytest.raises(ValueError, match='sample_rate must be finite and >= 64'):
        OnsetDetector(50.0)
    with pytest.raises(ValueError, match='minimum must be below its maximum'):
        BeatConfig(min_period_s=3.0)


def test_beats_reject_ectopic_and_noisy_beats():
    fs = 250.0
    p, gen = synthetic(60, duration=40.0, fs=fs, seed=3)
    p = p.copy()
    k = int(20.2 * fs)  # an oscillation on one beat
    p[k : k + int(0.5 * fs)] += 15 * MMHG * np.sin(2 * np.pi * 9 * np.arange(int(0.5 * fs)) / fs)
    beats, spans = segment_beats(p, fs)
    assert spans == []
    bad = [b for b in beats if not b.valid]
    assert len(bad) == 1 and 'peaks in one beat' in bad[0].reason
    assert bad[0].onset.time < 20.3 < bad[0].end_index / fs
    for b in beats:  # each beat's pressures are those the generator drew for it
        if b.end_index >= bad[0].onset.index - 0.1 * fs and b.onset.index <= bad[0].end_index:
            continue  # the noisy beat, and the one whose end is its (moved) foot
        k = int(np.argmin(np.abs(gen.onset_times - b.onset.time)))
        assert b.duration_s == pytest.approx(np.diff(gen.onset_times)[k], abs=0.01), b
        assert b.systolic_pa == pytest.approx(gen.beat_sbp[k], abs=1.5 * MMHG)
        assert b.diastolic_pa == pytest.approx(gen.beat_dbp[k], abs=1.5 * MMHG)
    assert [b.number for b in beats] == list(range(len(beats)))
    # streaming gives the same beats
    seg = BeatSegmenter(fs)
    got = []
    for i in range(0, p.size, 37):
        got += seg.process(p[i : i + 37])[0]
    assert got + seg.flush()[0] == beats


@pytest.mark.skipif(RECORD is None, reason='shared recording absent')
def test_real_recording():
    import wfdb
    from wfdb import processing

    rec = wfdb.rdrecord(str(RECORD))
    fs = rec.fs
    abp = rec.p_signal[:, rec.sig_name.index('ABP')] * MMHG
    beats, spans = segment_beats(abp, fs)
    # the flush / zeroing artefact of the first ~8.6 s is flagged, and nothing counted there
    flagged = sum(s.n_samples for s in spans if s.stop <= 9 * fs)
    assert flagged >= 8.0 * fs
    assert all(b.onset.time > 8.6 for b in beats)
    # the disturbance near 250 s: its beats are flagged invalid
    assert sum(1 for b in beats if 247 <= b.onset.time <= 255 and not b.valid) >= 4
    beats = [b for b in beats if b.valid]
    # every beat is paced by an ECG R peak, with a steady R-to-foot delay
    r = processing.xqrs_detect(rec.p_signal[:, rec.sig_name.index('II')], fs=fs, verbose=False) / fs
    pat = np.array([min((b.onset.time - r)[(b.onset.time - r) > 0.03]) for b in beats])
    assert np.all(pat < 0.4)
    assert np.std(pat) < 0.010
    assert len(beats) >= 0.9 * np.sum(r > 9)
