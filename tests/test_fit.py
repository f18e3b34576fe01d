"""Fit to one person (core.fit): recovery of known body parameters from measured-like
ensembles, residual against the noise, identifiability, the paper's form, bad input.

Truth: one subject (``cohort.generate_cohort(1, rng=2019)``) simulated 45 s at 500 Hz; the
model (``pipeline.run_model``, the streaming discrete filter, not the fit's own frequency-
domain evaluation) with a body off Table 1 gives scale and wrist; the beats after the first
10 s are cut at their onsets (``averaging.aligned_beats``, 50 samples before the onset, 0.8 s
after; 35 beats), sensor noise is added per beat, and ``MeasuredEnsemble.from_beats`` averages
them. Noise: per beat 30 % of the signal's SD (single-beat SNR 10.5 dB), so the ensemble of 35
beats has a noise of about 5 % of its SD (SNR 26 dB). The typical beat is the recording's
``representative_waves``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal

from bcg_nodes.core.aortic_waves import AorticWaves
from bcg_nodes.core.averaging import aligned_beats, representative_waves
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.cohort import generate_cohort
from bcg_nodes.core.ensemble import whole_ensemble
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.fit import FitResult, MeasuredEnsemble, fit_body
from bcg_nodes.core.pipeline import ModelParams, run_model
from bcg_nodes.core.subject import simulate

pytestmark = pytest.mark.unit

P = BodyParams()
TRUTHS = {
    'c14x1.2,k5x0.85': P.replace(c14=1.2 * P.c14, k5=0.85 * P.k5),
    'c14x1.2,c5x1.3,k5x0.85': P.replace(c14=1.2 * P.c14, c5=1.3 * P.c5, k5=0.85 * P.k5),
}
N_BEFORE, AFTER = 50, 0.8  # samples before the onset, s after it
NOISE = 0.3  # per-beat noise SD / signal SD


@pytest.fixture(scope='module')
def recording() -> AorticWaves:
    (subject,) = generate_cohort(1, rng=2019)
    return simulate(subject, 500.0, 45.0, first_onset=0.3, rng=3)


@pytest.fixture(scope='module')
def typical(recording) -> AorticWaves:
    return representative_waves(recording)


def beats(recording: AorticWaves, body: BodyParams, onset_shift: float = 0.0) -> np.ndarray:
    """The model's beats, shape (2, n_beats, n): scale (m), wrist (m/s^2)."""
    sim = run_model(recording.p0, recording.p1, recording.p2, recording.fs, ModelParams(body=body))
    fs = recording.fs
    on = (recording.onset_times - recording.start_time) * fs
    on = on[on > 10 * fs] + onset_shift
    win, _ = aligned_beats(
        np.stack([sim.scale_displacement, sim.wrist_acceleration]), on, N_BEFORE, int(AFTER * fs)
    )
    return win


def noisy(win: np.ndarray, seed: int, lowpass: float | None = None) -> np.ndarray:
    """Per-beat sensor noise, ``NOISE`` x each signal's SD; white or low-passed (Hz)."""
    rng = np.random.default_rng(seed)
    out = win.copy()
    for k in range(win.shape[0]):
        noise = rng.standard_normal(win[k].shape)
        if lowpass is not None:
            sos = signal.butter(2, lowpass, fs=500.0, output='sos')
            noise = signal.sosfiltfilt(sos, noise, axis=-1)
            noise /= noise.std()
        out[k] += NOISE * win[k].std() * noise
    return out


def ensemble(recording: AorticWaves, win: np.ndarray) -> MeasuredEnsemble:
    return MeasuredEnsemble.from_beats(recording.fs, scale=win[0], wrist=win[1], n_before=N_BEFORE)


def errors(result: FitResult, truth: BodyParams) -> dict[str, float]:
    return {n: getattr(result.params, n) / getattr(truth, n) - 1.0 for n in result.free}


# -- recovery -------------------------------------------------------------------------------


@pytest.mark.parametrize('case', list(TRUTHS))
def test_waveform_fit_recovers_c14_and_k5_within_10_percent(recording, typical, case):
    truth = TRUTHS[case]
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    result = fit_body(typical, measured, free=('c14', 'c5', 'k5'))
    err = errors(result, truth)
    print(f'{case}: errors {err}; residual {result.residual}; noise {result.noise}')
    print(result.summary())
    assert result.weighting == 'sd' and result.success
    for name in ('c14', 'k5'):
        assert abs(err[name]) < 0.10, (name, err)
        ident = result.identifiability[name]
        assert ident['identifiable'], ident
        assert ident['ci_low'] <= getattr(truth, name) <= ident['ci_high'], (name, ident)
    # the residual is the noise: a perfect model leaves the ensemble's standard error
    for s in ('scale', 'wrist'):
        assert 0.85 * result.noise[s] < result.residual[s] < 1.25 * result.noise[s], s
    assert result.on_bound == ()
    assert abs(result.shift) < 1e-3
    assert result.cost < 0.2 * result.cost_start


def test_correlated_noise_widens_the_intervals(recording, typical):
    """Noise low-passed at 25 Hz: the residual's autocorrelation inflates the noise
    variance, so the profile intervals widen; c14 and k5 still within 10 %."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    win = beats(recording, truth)
    white = fit_body(typical, ensemble(recording, noisy(win, seed=5)))
    smooth = fit_body(typical, ensemble(recording, noisy(win, seed=5, lowpass=25.0)))
    err = errors(smooth, truth)
    print(f'low-passed noise: errors {err}, inflation {smooth.inflation:.2f}')
    print(smooth.summary())
    assert white.inflation < 1.5 < 4.0 < smooth.inflation
    for name in ('c14', 'k5'):
        assert abs(err[name]) < 0.10, (name, err)
        w, s = white.identifiability[name], smooth.identifiability[name]
        width = {k: math.log(v['ci_high'] / v['ci_low']) for k, v in (('w', w), ('s', s))}
        assert width['s'] > 2.0 * width['w'], width
        assert s['identifiable'], s


def test_noise_free_offsets_and_variance_weighting(recording, typical):
    """One noise-free beat (no SD: variance weighting): the fit returns the truth; a scale
    offset of 1 mm and gravity on the wrist change only the fitted offsets, by those."""
    truth = TRUTHS['c14x1.2,c5x1.3,k5x0.85']
    win = beats(recording, truth)[:, -1, :]
    plain = MeasuredEnsemble(recording.fs, scale=win[0], wrist=win[1], n_before=N_BEFORE)
    moved = MeasuredEnsemble(
        recording.fs, scale=win[0] + 1e-3, wrist=win[1] + 9.81, n_before=N_BEFORE
    )
    result = fit_body(typical, moved, identifiability='none')
    base = fit_body(typical, plain, identifiability='none')
    err = errors(result, truth)
    print(f'noise-free: errors {err}; residual {result.residual}')
    assert result.weighting == 'variance' and result.identifiability == {}
    assert abs(err['c14']) < 0.01 and abs(err['k5']) < 0.01 and abs(err['c5']) < 0.05, err
    assert result.residual['combined'] < 2e-3
    for s, added, data in (('scale', 1e-3, moved.scale), ('wrist', 9.81, moved.wrist)):
        assert result.offsets[s] - base.offsets[s] == pytest.approx(added, rel=1e-6)
        spread = data.std()
        # the fit's model drops the Nyquist bin the streaming filter's output holds a little of
        assert np.abs(result.fitted[s] - data).max() < 3e-2 * spread, s


def test_time_shift_is_a_nuisance_the_fit_finds(recording, typical):
    """The measured windows start 1.5 samples (3 ms) late: the model fits 3 ms earlier."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth, onset_shift=1.5), seed=7))
    result = fit_body(typical, measured, identifiability='none')
    unshifted = fit_body(typical, measured, identifiability='none', max_shift=0.0)
    print(
        f'shift {1e3 * result.shift:.3f} ms; errors {errors(result, truth)}, '
        f'without the shift {errors(unshifted, truth)}'
    )
    assert result.shift == pytest.approx(-1.5 / recording.fs, abs=0.3e-3)
    assert unshifted.shift == 0.0 and unshifted.cost > 2 * result.cost
    assert all(abs(e) < 0.10 for n, e in errors(result, truth).items() if n != 'c5')


# -- identifiability ----------------------------------------------------------------------


def test_a_parameter_the_signals_barely_see_is_not_identifiable(recording, typical):
    """m5 (the scale platform's 2.5 kg) moves the waveforms by < 0.1 % for +10 %."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    result = fit_body(typical, measured, free=('c14', 'k5', 'm5'))
    print(result.summary())
    m5 = result.identifiability['m5']
    assert not m5['identifiable'], m5
    assert m5['ci_high'] / m5['ci_low'] > 1.5, m5
    for name in ('c14', 'k5'):
        assert result.identifiability[name]['identifiable']
        assert m5['se_log'] > 10 * result.identifiability[name]['se_log']
    assert result.correlation.shape == (4, 4) and result.correlation_names[-1] == 'shift'
    values, delta = result.profiles['m5']
    assert np.all(np.diff(values) > 0) and delta.min() == 0.0


def test_one_signal_alone(recording, typical):
    """The scale alone determines k5 (the scale spring) and c14 too; residual for it only."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    result = fit_body(typical, measured, signals=('scale',), identifiability='none')
    err = errors(result, truth)
    print(f'scale only: errors {err}; residual {result.residual}')
    assert result.signals == ('scale',) and set(result.residual) == {'scale', 'combined'}
    assert abs(err['k5']) < 0.10 and abs(err['c14']) < 0.10


def test_bootstrap_over_beats_agrees_with_the_profile(recording, typical):
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    prof = fit_body(typical, measured)
    boot = fit_body(typical, measured, identifiability='bootstrap', n_bootstrap=30, rng=1)
    print(boot.summary())
    for name in ('c14', 'k5'):
        p, b = prof.identifiability[name], boot.identifiability[name]
        assert b['identifiable'], b
        assert b['ci_low'] < p['ci_high'] and p['ci_low'] < b['ci_high']  # the intervals overlap
        width_p, width_b = (
            math.log(p['ci_high'] / p['ci_low']),
            math.log(b['ci_high'] / b['ci_low']),
        )
        assert 0.33 < width_b / width_p < 3.0


@pytest.mark.slow
def test_paper_form_runs_and_reports(recording, typical):
    """Eq. 4 on the ensemble's four amplitudes (calibration.calibrate, differential evolution)."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    result = fit_body(typical, measured, form='paper')
    err = errors(result, truth)
    print(f'paper form: errors {err}; on bound {result.on_bound}; residual {result.residual}')
    print(result.summary())
    assert result.form == 'paper'
    assert set(result.amplitudes) == {'scale_ij', 'scale_jk', 'wrist_jk', 'wrist_kl'}
    for term, a in result.amplitudes.items():
        assert a['model'] == pytest.approx(a['measured'], rel=0.05), term
    for name in ('c14', 'k5'):
        assert abs(err[name]) < 0.10, (name, err)
    for name in result.on_bound:
        assert not result.identifiability[name]['identifiable']
        assert any(name in note for note in result.notes)
    json.dumps(result.as_dict(), allow_nan=False)


def test_as_dict_is_plain_json_in_si_units(recording, typical):
    truth = TRUTHS['c14x1.2,k5x0.85']
    measured = ensemble(recording, noisy(beats(recording, truth), seed=5))
    result = fit_body(typical, measured, free=('c14', 'k5', 'm5'))
    d = json.loads(json.dumps(result.as_dict(), allow_nan=False))
    assert d['params']['k5'] == pytest.approx(result.params.k5)  # N/m
    assert d['bounds']['c14'] == [P.c14 / 4, P.c14 * 4]
    assert set(d['identifiability']) == {'c14', 'k5', 'm5'}
    assert {'estimate', 'ci_low', 'ci_high', 'identifiable', 'reason'} <= set(
        d['identifiability']['m5']
    )
    assert len(d['correlation']['matrix']) == 4
    assert d['residual']['combined'] == pytest.approx(result.residual['combined'])


# -- bad input ----------------------------------------------------------------------------


@pytest.fixture(scope='module')
def clean(recording) -> MeasuredEnsemble:
    win = beats(recording, P)
    return ensemble(recording, win)


@pytest.mark.parametrize(
    'kwargs, error, match',
    [
        ({'bounds': {'c14': (-1.0, 2000.0)}}, ParameterError, r'bounds for c14 .* 0 < low'),
        ({'bounds': {'k5': (1e6, 2e6)}}, ParameterError, 'outside its bounds'),
        ({'free': ('c14', 'spine')}, ParameterError, r"unknown free parameter\(s\) \['spine'\]"),
        ({'free': ()}, ParameterError, 'free is empty'),
        ({'form': 'amplitudes'}, ParameterError, "form = 'amplitudes' is not supported"),
        ({'identifiability': 'fisher'}, ParameterError, 'identifiability'),
        ({'signals': ('scale', 'ecg')}, ParameterError, "signal = 'ecg'"),
        ({'max_shift': 1.0}, ParameterError, 'max_shift'),
        ({'confidence': 1.5}, ParameterError, 'confidence'),
    ],
)
def test_bad_options_are_refused(typical, clean, kwargs, error, match):
    with pytest.raises(error, match=match):
        fit_body(typical, clean, **kwargs)


def test_bad_ensembles_are_refused(recording, typical, clean):
    n = clean.n_samples
    with pytest.raises(InputError, match='is empty'):
        MeasuredEnsemble(500.0, scale=np.array([]))
    with pytest.raises(InputError, match='no signal'):
        MeasuredEnsemble(500.0)
    with pytest.raises(InputError, match=f'wrist has {n - 1} samples, the other signals {n}'):
        MeasuredEnsemble(500.0, scale=clean.scale, wrist=clean.wrist[:-1])
    with pytest.raises(InputError, match='sd_scale has'):
        MeasuredEnsemble(500.0, scale=clean.scale, sd_scale=np.ones(n + 3))
    bad = clean.scale.copy()
    bad[7] = np.nan
    with pytest.raises(InputError, match='non-finite value at sample 7'):
        MeasuredEnsemble(500.0, scale=bad)
    with pytest.raises(ParameterError, match='sample_rate = 0.0 Hz'):
        MeasuredEnsemble(0.0, scale=clean.scale)
    with pytest.raises(ParameterError, match='n_before'):
        MeasuredEnsemble(500.0, scale=clean.scale, n_before=n)
    with pytest.raises(InputError, match='shape'):
        MeasuredEnsemble.from_beats(500.0, scale=np.zeros((3, 100)), wrist=np.zeros((3, 90)))
    # the ensemble recorded at 5 kHz labelled 500 Hz: ten times the beat's length
    long = MeasuredEnsemble(500.0, scale=np.repeat(clean.scale, 10))
    with pytest.raises(InputError, match='check the sample rates'):
        fit_body(typical, long)
    only_scale = MeasuredEnsemble(500.0, scale=clean.scale)
    with pytest.raises(InputError, match='no wrist signal'):
        fit_body(typical, only_scale, signals=('wrist',))
    with pytest.raises(ParameterError, match='needs the beats'):
        fit_body(typical, only_scale, identifiability='bootstrap')
    with pytest.raises(InputError, match='constant'):
        fit_body(typical, MeasuredEnsemble(500.0, scale=np.ones(n)))


def test_from_a_whole_ensemble_on_the_bp_onset(recording, typical):
    """core.ensemble.whole_ensemble (reference = the BP onset) -> MeasuredEnsemble -> fit."""
    truth = TRUTHS['c14x1.2,k5x0.85']
    sim = run_model(recording.p0, recording.p1, recording.p2, recording.fs, ModelParams(body=truth))
    fs = recording.fs
    on = np.round((recording.onset_times - recording.start_time) * fs).astype(int)
    rng = np.random.default_rng(11)
    signals = {
        'scale': sim.scale_displacement
        + 0.05e-6 * rng.standard_normal(sim.scale_displacement.size),
        'wrist': sim.wrist_acceleration + 2e-3 * rng.standard_normal(sim.wrist_acceleration.size),
    }
    ens = whole_ensemble(fs, on[on > 10 * fs], signals, 0.1, 0.7, 'bp_onset')
    measured = MeasuredEnsemble.from_ensemble(ens)
    assert measured.sample_rate == pytest.approx(fs, rel=1e-9)
    assert measured.time[measured.n_before] == pytest.approx(0.0, abs=1e-9)
    assert measured.n_beats == ens.n_beats and measured.sd_wrist is not None
    result = fit_body(typical, measured, identifiability='none')
    err = errors(result, truth)
    print(f'whole_ensemble: {ens.n_beats} beats; errors {err}; residual {result.residual}')
    assert abs(err['c14']) < 0.10 and abs(err['k5']) < 0.10, err
