"""N-beat gated ensemble averages (core.ensemble) on the model's signals as measured.

The measured chain here: the model's scale and wrist signals plus white noise, low-passed
at 25 Hz (zero phase) as a BCG front end does, beats on R peaks 80 ms before the P0 feet.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal
from test_measured_analysis import FS, LABELS, model_recording, wave_times

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.ensemble import Ensemble, EnsembleAverager, ensemble_average, whole_ensemble
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_analysis import analyse_measured

pytestmark = pytest.mark.unit

PEP = 40  # samples: 80 ms
_LOWPASS = signal.butter(4, 25.0, fs=FS, output='sos')


def front_end(x: np.ndarray) -> np.ndarray:
    return signal.sosfiltfilt(_LOWPASS, x)


@functools.cache
def chain(noise: float = 0.0, seed: int = 0) -> tuple[dict[str, np.ndarray], list[BeatRecord]]:
    """Measured-like signals (white noise of ``noise`` x each signal's peak-to-peak range,
    then the front end) and their beats on R references."""
    sim, _, feet = model_recording()
    rng = np.random.default_rng(seed)
    signals = {}
    for name, x in (('scale', sim.scale_displacement), ('wrist', sim.wrist_acceleration)):
        signals[name] = front_end(x + rng.normal(0.0, noise * np.ptp(x), x.size))
    beats = analyse_measured(FS, feet - PEP, **signals, reference='ecg_r')
    return signals, beats


def averaged(signals, beats, n_beats, **options) -> list[Ensemble]:
    av = EnsembleAverager(FS, n_beats, reference='ecg_r', **options)
    out = av.add_beats(beats)
    for name, x in signals.items():
        out += av.add_signal(name, 0, x)
    return out + av.flush(partial=False)


def timing_errors(ensembles, clean) -> np.ndarray:
    """ms, (n_ensembles, 6): wave times of each ensemble minus the clean one's."""
    return 1e3 * np.array(
        [
            np.concatenate([wave_times(e.record, s) - wave_times(c.record, s) for s in LABELS])
            for e, c in zip(ensembles, clean)
        ]
    )


def test_noisy_ensembles_time_the_waves_and_their_noise_falls_as_1_over_sqrt_n():
    clean_signals, clean_beats = chain()
    noise_rms = {}
    errors = {1: [], 10: []}
    for seed in range(3):
        signals, beats = chain(0.02, seed)
        assert [b.valid for b in beats] == [b.valid for b in clean_beats]
        for n in (1, 4, 10):
            ens = averaged(signals, beats, n)
            clean = averaged(clean_signals, clean_beats, n)
            assert len(ens) == len(clean) == (len(beats) - 1) // n  # beat 0 starts too early
            for name in LABELS:
                residual = np.concatenate([e.mean[name] - c.mean[name] for e, c in zip(ens, clean)])
                noise_rms.setdefault(name, {}).setdefault(n, []).append(residual.std())
            if n in errors:
                errors[n].append(timing_errors(ens, clean))
    for name in LABELS:
        per_beat = np.mean(noise_rms[name][1])
        for n in (4, 10):  # the noise left in the mean: 1/sqrt(N) of one beat's
            assert np.mean(noise_rms[name][n]) * np.sqrt(n) / per_beat == pytest.approx(1, abs=0.15)
    e10, e1 = np.concatenate(errors[10]), np.concatenate(errors[1])
    assert np.abs(e10).max() < 2.0  # ms, every wave of 18 ensembles
    assert np.abs(e1).max() > 2.0  # single beats miss by more
    assert np.sqrt(np.mean(e10**2)) < 0.5 * np.sqrt(np.mean(e1**2))


def test_the_clean_ensemble_has_the_model_wave_times():
    _, model, _ = model_recording()
    signals, beats = chain()
    for e in averaged(signals, beats, 10):
        assert e.n_beats == 10 and e.record.valid
        ms = [model[i] for i in e.beat_indices]
        for s in LABELS:  # the model's own times, + PEP, averaged over the ensemble's beats
            truth = np.mean([wave_times(m, s) for m in ms], axis=0) + PEP / FS
            np.testing.assert_allclose(wave_times(e.record, s), truth, atol=2e-3)


def test_one_beat_ensembles_are_the_beats():
    signals, beats = chain()
    ens = averaged(signals, beats, 1, post_s=1.0)
    valid = [b for b in beats if b.valid]
    assert len(ens) == len(valid)
    for e, b in zip(ens, valid):
        assert (e.first_beat_index, e.reference_index) == (b.beat_index, b.onset_sample_index)
        assert e.record.duration == b.duration and e.record.onset_time == b.onset_time
        for s in LABELS:
            assert not e.sd[s].any()
            np.testing.assert_allclose(wave_times(e.record, s), wave_times(b, s), atol=1e-12)
            i = b.onset_sample_index
            np.testing.assert_array_equal(e.mean[s], signals[s][i - 100 : i + 500])


def test_invalid_beats_and_unfinished_windows_are_skipped():
    signals, beats = chain()
    beats = [replace(b, valid=False) if b.beat_index in (12, 13, 30) else b for b in beats]
    scale = signals['scale'].copy()
    scale[beats[40].onset_sample_index - 30] = np.nan  # in beat 39 and in beat 40's window
    av = EnsembleAverager(FS, 10, reference='ecg_r')
    out = av.add_signal('scale', 0, scale) + av.add_signal('wrist', 0, signals['wrist'])
    out += av.add_beats(beats)
    assert av.skipped == 5
    out += av.flush()
    used = [i for e in out for i in e.beat_indices]
    assert not {0, 12, 13, 30, 40} & set(used)  # 0: its window starts before the record
    assert len(used) == len(set(used)) == len(beats) - 5
    assert [e.record.beat_index for e in out] == list(range(len(out)))
    assert all(e.n_beats == 10 and e.record.valid for e in out[:-1])
    assert out[-1].n_beats == len(used) % 10 and not out[-1].record.valid
    assert out[-1].record.invalid_reason == f'partial ensemble: {len(used) % 10} of 10 beats'
    # groups of consecutive beats, in order, not overlapping
    assert used == sorted(used)


def test_chunk_invariance_and_flat_memory():
    signals, beats = chain(0.02, 1)
    offline = averaged(signals, beats, 5)
    rng = np.random.default_rng(3)
    n = signals['scale'].size
    for _ in range(3):
        av = EnsembleAverager(FS, 5, reference='ecg_r')
        streams = {}
        for name, x in signals.items():
            cuts = np.sort(rng.choice(np.arange(1, n), size=rng.integers(5, 300), replace=False))
            streams[name] = [(a, x[a:b]) for a, b in zip([0, *cuts], [*cuts, n])]
        cuts = np.sort(rng.choice(np.arange(1, len(beats)), size=10, replace=False))
        streams['beats'] = [(0, beats[a:b]) for a, b in zip([0, *cuts], [*cuts, len(beats)])]
        order = [name for name, chunks in streams.items() for _ in chunks]
        rng.shuffle(order)
        out = []
        for name in order:
            first, data = streams[name].pop(0)
            out += av.add_beats(data) if name == 'beats' else av.add_signal(name, first, data)
        out += av.flush(partial=False)
        assert len(out) == len(offline)
        for a, b in zip(out, offline):
            assert repr(a.record) == repr(b.record) and a.beat_indices == b.beat_indices
            for s in LABELS:
                np.testing.assert_array_equal(a.mean[s], b.mean[s])
                np.testing.assert_array_equal(a.sd[s], b.sd[s])
    # beats 1.5 s behind the signals: the buffers hold that, a window and the trim step
    av, held, k = EnsembleAverager(FS, 5, reference='ecg_r'), [], 0
    for a in range(0, n, 50):
        for name, x in signals.items():
            av.add_signal(name, a, x[a : a + 50])
        while k < len(beats) and beats[k].onset_sample_index + 750 < a + 50:
            av.add_beats([beats[k]])
            k += 1
        held.append(max(av.buffered_samples.values()))
    assert max(held) <= 750 + 100 + 450 + 512 and max(held[len(held) // 2 :]) <= max(held) + 50


def test_whole_ensemble_of_a_recording():
    sim, model, feet = model_recording()
    signals = {'scale': sim.scale_displacement, 'wrist': sim.wrist_acceleration}
    whole = whole_ensemble(FS, feet, signals, 0.2, 0.6, 'bp_onset')
    # beat 0 (foot at sample 1) and the last end (0.6 s not left) have no whole window
    assert whole.beat_indices == tuple(range(1, len(feet) - 1))
    assert whole.n_beats == len(feet) - 2 and whole.reference_index == feet[1]
    assert whole.times[0] == -0.2 and whole.times.size == 400
    for s in LABELS:
        truth = np.mean([wave_times(m, s) for m in model[1:]], axis=0)
        np.testing.assert_allclose(wave_times(whole.record, s), truth, atol=2e-3)
        windows = np.stack([signals[s][i - 100 : i + 300] for i in feet[1:-1]])
        np.testing.assert_allclose(whole.mean[s], windows.mean(axis=0), rtol=0, atol=1e-15)
    assert whole.record.duration == pytest.approx(np.median(np.diff(feet)) / FS)


def test_parameters_are_checked():
    with pytest.raises(ParameterError, match='n_beats'):
        EnsembleAverager(FS, 0, reference='ecg_r')
    with pytest.raises(ParameterError, match='pre_s'):
        EnsembleAverager(FS, 10, reference='bcg_j', pre_s=0.1)  # the scale search: 0.12 s
    with pytest.raises(ParameterError, match='signals'):
        EnsembleAverager(FS, 10, reference='ecg_r', signals=('force',))
    with pytest.raises(InputError, match='no beat'):
        whole_ensemble(FS, [5], {'scale': np.zeros(100)}, reference='ecg_r')
    with pytest.raises(InputError, match='one window per beat'):
        ensemble_average(
            FS,
            {'scale': np.zeros((3, 50)), 'wrist': np.zeros((2, 50))},
            10,
            reference='ecg_r',
            duration=0.8,
        )
