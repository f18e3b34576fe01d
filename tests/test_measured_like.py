"""Measured-like recordings: reproducible, with truth that is the clean model's own analysis,
noise at the stated levels, bursts where the spans say, ECG R peaks a PEP before the onsets,
the body asked for, a three-axis signal that projects back, counts that convert back."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy import signal

from bcg_nodes.core.analysis import analyse
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.measured_like import (
    CHANNELS,
    CLEAN,
    GRAVITY,
    MODERATE,
    MOVEMENT,
    NOISELESS,
    NOISY,
    EcgSpec,
    SensorNoise,
    make_measured_like,
    to_csv_columns,
    write_csv,
)
from bcg_nodes.core.pipeline import ModelParams, run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.units import pa_to_mmhg

pytestmark = pytest.mark.unit

FS = 1000.0


@pytest.fixture(scope='module')
def moderate():
    return make_measured_like(30.0, FS, noise=MODERATE, rng=11)


def test_same_seed_same_recording_and_noise_leaves_beats_alone():
    a = make_measured_like(12.0, 500.0, noise=MODERATE, rng=5)
    b = make_measured_like(12.0, 500.0, noise=MODERATE, rng=5)
    c = make_measured_like(12.0, 500.0, noise=MODERATE, rng=6)
    for name in ('scale_displacement', 'wrist_acceleration', 'wrist_acceleration_xyz', 'ecg', 'p0'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.allclose(getattr(a, name), getattr(c, name))
    np.testing.assert_array_equal(a.onsets, b.onsets)
    # another noise on the same seed: the same beats and pressures (independent streams)
    d = make_measured_like(12.0, 500.0, noise=NOISY, rng=5)
    np.testing.assert_array_equal(a.onsets, d.onsets)
    np.testing.assert_array_equal(a.p0, d.p0)


def test_noiseless_is_the_model_and_truth_is_its_analysis():
    body = BodyParams().replace(c14=1.2 * 1056.0, k5=0.85 * 833.0e3)
    rec = make_measured_like(25.0, FS, body=body, noise=NOISELESS, rng=2)
    sim = run_model(rec.p0, rec.p1, rec.p2, FS, ModelParams(body=body))
    # the record starts in steady state: equal to a model run from rest once it has settled
    late = slice(int(8 * FS), None)
    np.testing.assert_allclose(
        rec.scale_displacement[late],
        sim.scale_displacement[late],
        rtol=0,
        atol=1e-3 * rec.bcg_pp['scale'],
    )
    np.testing.assert_array_equal(rec.scale_displacement, rec.clean_scale_displacement)
    np.testing.assert_array_equal(rec.wrist_acceleration, rec.clean_wrist_acceleration)

    beats, _ = analyse(
        FS, rec.p0, rec.clean_scale_displacement, rec.clean_wrist_acceleration, rec.force
    )
    assert len(beats) >= rec.onsets.size - 2
    for channel in CHANNELS:
        truth_j = rec.wave_indices(channel, 'J')
        errors = []
        for b in beats:
            k = int(np.argmin(np.abs(rec.onsets - b.onset_sample_index)))
            assert abs(rec.onsets[k] - b.onset_sample_index) < 3  # the detector's onset
            j = getattr(b, channel).wave('J')
            assert j.found and np.isfinite(truth_j[k])
            errors.append(b.onset_sample_index + j.time_after_onset * FS - truth_j[k])
        assert np.max(np.abs(errors)) < 0.5, (
            f'{channel} J off the truth by {np.max(np.abs(errors)):.2f} samples'
        )


@pytest.mark.parametrize('preset', [CLEAN, MODERATE, NOISY], ids=['clean', 'moderate', 'noisy'])
def test_presets_have_the_stated_snr_and_levels(preset):
    rec = make_measured_like(30.0, FS, noise=preset, rng=3)
    white_only = dataclasses.replace(preset, respiration_pp=0.0, drift_rms=0.0)
    bare = make_measured_like(30.0, FS, noise=white_only, rng=3)
    for ch in CHANNELS:
        # measured on the signals alone: measured - clean is the white noise
        noise = bare.measured(ch) - bare.clean(ch)
        snr = 10 * np.log10(np.var(bare.clean(ch)) / np.var(noise))
        assert snr == pytest.approx(preset.snr_db, abs=0.2)
        # the full preset: what is added besides the white noise is respiration and drift
        pp = rec.bcg_pp[ch]
        comp = rec.components[ch]
        rest = rec.measured(ch) - rec.clean(ch) - comp['respiration'] - comp['drift']
        snr = 10 * np.log10(np.var(rec.clean(ch)) / np.var(rest))
        assert snr == pytest.approx(preset.snr_db, abs=0.2)
        assert np.ptp(comp['respiration']) == pytest.approx(preset.respiration_pp * pp, rel=0.01)
        assert np.sqrt(np.mean(comp['drift'] ** 2)) == pytest.approx(
            preset.drift_rms * pp, rel=1e-6
        )
        # the drift is low-frequency: under 1 % of its power above 1 Hz
        f = np.fft.rfftfreq(rec.n_samples, 1 / FS)
        power = np.abs(np.fft.rfft(comp['drift'])) ** 2
        assert power[f > 1.0].sum() < 0.01 * power.sum()


def test_movement_bursts_are_inside_their_spans():
    rec = make_measured_like(120.0, FS, noise=MOVEMENT, rng=4)
    assert len(rec.movement) >= 1
    band = signal.butter(4, (0.5, 10.0), btype='bandpass', fs=FS, output='sos')
    covered = np.zeros(rec.n_samples, dtype=bool)
    for span in rec.movement:
        assert span.reason == 'movement' and span.channel == 'all'
        assert not covered[span.start : span.stop].any()  # no overlaps
        covered[span.start : span.stop] = True
        lo, hi = MOVEMENT.movement_duration_s
        assert lo * FS - 1 <= span.n_samples <= hi * FS + 1 or span.stop == rec.n_samples
    for ch in CHANNELS:
        move = rec.components[ch]['movement']
        change = np.abs(np.diff(move, prepend=0.0)) > 0
        assert not change[~covered].any()  # nothing moves outside the spans (the step stays)
        # a burst stands out of the recording's other noise in its band (0.5-10 Hz)
        residual = signal.sosfiltfilt(band, rec.measured(ch) - rec.clean(ch))
        outside = np.std(residual[~covered])
        for span in rec.movement:
            assert np.ptp(move[span.start : span.stop]) >= (
                0.8 * MOVEMENT.movement_amplitude * rec.bcg_pp[ch]
            )
            assert np.std(residual[span.start : span.stop]) > 10 * outside


def test_ecg_r_peaks_precede_onsets_by_the_pep(moderate):
    quiet = EcgSpec(noise_sd=0.0, baseline_pp=0.0)
    for rec, tolerance in ((make_measured_like(20.0, FS, ecg=quiet, rng=12), 1), (moderate, 5)):
        half = int(0.05 * FS)  # the tallest sample within 50 ms is the R peak
        found = np.array(
            [
                max(r - half, 0) + int(np.argmax(rec.ecg[max(r - half, 0) : r + half]))
                for r in rec.ecg_r_peak_indices
            ]
        )
        assert np.max(np.abs(found - rec.ecg_r_peak_indices)) <= tolerance
    rec = moderate
    fs = rec.fs
    # each beat's R (inside the record) lies its PEP before its onset
    keep = rec.r_peaks >= 0
    r_of_beat = np.round(rec.r_peaks[keep]).astype(int)
    assert set(r_of_beat) <= set(rec.ecg_r_peak_indices)
    measured_pep = (rec.onsets[keep] - r_of_beat) / fs
    np.testing.assert_allclose(measured_pep, rec.pep[keep], atol=0.6 / fs)
    assert 0.060 <= np.mean(rec.pep) <= 0.110
    assert 0 < np.std(rec.pep) < 0.005
    # R is the ECG's tallest wave, about r_amplitude above the baseline
    assert np.median(rec.ecg[rec.ecg_r_peak_indices]) == pytest.approx(
        rec.ecg_spec.r_amplitude, rel=0.15
    )
    fixed = make_measured_like(
        10.0, FS, noise=NOISELESS, ecg=EcgSpec(pep_s=0.09, pep_sd_s=0.0), rng=1
    )
    np.testing.assert_allclose(fixed.pep, 0.09)


def test_body_params_are_the_ones_asked_for():
    body = BodyParams().replace(c14=0.8 * 1056.0, k5=1.25 * 833.0e3)
    rec = make_measured_like(6.0, FS, body=body, noise=NOISELESS, rng=1)
    assert rec.body == body
    assert rec.gains == {}
    spread = make_measured_like(6.0, FS, body=body, body_spread=0.1, noise=NOISELESS, rng=1)
    again = make_measured_like(6.0, FS, body=body, body_spread=0.1, noise=NOISELESS, rng=1)
    assert spread.body == again.body
    ratio = np.log(np.array(list(spread.body.as_dict().values())) / list(body.as_dict().values()))
    assert np.all(ratio != 0) and 0.04 < np.std(ratio) < 0.2
    # the model ran with that body: the scale's static gain is 1 / k_eff, it differs
    assert not np.allclose(spread.clean_scale_displacement, rec.clean_scale_displacement)
    np.testing.assert_array_equal(spread.p0, rec.p0)


def test_three_axes_project_back_on_the_known_axis(moderate):
    rec = moderate
    u = rec.head_to_foot_axis
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert np.linalg.norm(rec.gravity) == pytest.approx(GRAVITY)
    assert abs(rec.gravity @ u) < 1e-12
    np.testing.assert_allclose(
        rec.wrist_acceleration_xyz @ u, rec.wrist_acceleration, rtol=0, atol=1e-12
    )
    # the cross-axis part is noise at the white level, with gravity on it
    ortho = rec.wrist_acceleration_xyz - np.outer(rec.wrist_acceleration_xyz @ u, u)
    assert np.mean(ortho, axis=0) == pytest.approx(rec.gravity, abs=1e-3)
    white_sd = np.std(rec.components['wrist']['white'])
    assert np.std(ortho - rec.gravity) == pytest.approx(white_sd * np.sqrt(2 / 3), rel=0.05)
    # an axis and a tilted gravity given: the projection carries gravity's part
    g = np.array([0.0, 3.0, -9.3])
    tilted = make_measured_like(5.0, FS, axis=[0, 0, 2.0], gravity=g, rng=1)
    np.testing.assert_array_equal(tilted.head_to_foot_axis, [0, 0, 1.0])
    parts = tilted.clean_wrist_acceleration + sum(tilted.components['wrist'].values())
    np.testing.assert_allclose(tilted.wrist_acceleration, parts + g[2], atol=1e-12)
    np.testing.assert_allclose(tilted.wrist_acceleration_xyz[:, 2], tilted.wrist_acceleration)


def test_counts_times_gain_is_the_signal_within_a_quantum(moderate):
    rec = moderate
    for ch in CHANNELS:
        gain = rec.gains[ch]
        assert gain == pytest.approx(MODERATE.gain * rec.bcg_pp[ch])
        back = (rec.counts[ch] - MODERATE.offset_counts) * gain
        assert np.max(np.abs(back - rec.measured(ch))) <= 0.5 * gain * (1 + 1e-9)
    force_back = rec.counts['scale'] * rec.gains['scale_force']
    assert np.max(np.abs(force_back - rec.scale_force)) <= 0.5 * rec.gains['scale_force'] * (
        1 + 1e-9
    )
    # absolute levels per channel: the gain is the one given, in SI, with an offset and clipping
    absolute = {
        'scale': SensorNoise(white_sd=2e-8, gain=1e-9, bits=12, offset_counts=1000, absolute=True),
        'wrist': SensorNoise(white_sd=1e-3, gain=9.80665 / 16384, bits=16, absolute=True),
    }
    rec = make_measured_like(5.0, FS, noise=absolute, rng=1)
    assert rec.gains['scale'] == 1e-9 and rec.gains['wrist'] == 9.80665 / 16384
    assert np.std(rec.components['scale']['white']) == pytest.approx(2e-8, rel=0.05)
    assert rec.counts['scale'].max() <= 2047 and rec.counts['scale'].min() >= -2048
    ok = (rec.counts['scale'] > -2048) & (rec.counts['scale'] < 2047)
    assert ok.mean() > 0.5 and not ok.all()  # 12 bits at 1 nm clip a 1.5 µm BCG
    back = (rec.counts['scale'][ok] - 1000) * 1e-9
    assert np.max(np.abs(back - rec.scale_displacement[ok])) <= 0.5e-9 * (1 + 1e-9)


def test_amplitude_variability_follows_respiration():
    var = Variability(resp_rate=0.25, resp_phase=0.4)
    wavy = dataclasses.replace(NOISELESS, amplitude_resp=0.05)
    rec = make_measured_like(20.0, FS, noise=wavy, variability=var, rng=8)
    flat = make_measured_like(20.0, FS, noise=NOISELESS, variability=var, rng=8)
    idx = rec.onset_indices
    gain = rec.force[idx] / flat.force[idx]
    t = rec.onsets / FS
    np.testing.assert_allclose(gain, 1 + 0.05 * np.sin(2 * np.pi * 0.25 * t + 0.4), atol=2e-3)
    # the J amplitude of the scale BCG breathes with it
    j = np.array([w.wave('J').amplitude for w in rec.scale_waves])
    j0 = np.array([w.wave('J').amplitude for w in flat.scale_waves])
    ok = np.isfinite(j) & np.isfinite(j0)
    assert np.corrcoef(j[ok] / j0[ok], gain[ok])[0, 1] > 0.9


def test_csv_columns_and_file(tmp_path, moderate):
    rec = moderate
    cols = to_csv_columns(rec, scale='um', wrist='g', xyz=True, ecg='mV', abp='p0')
    assert list(cols) == [
        'time [s]',
        'scale [um]',
        'wrist_acc [g]',
        'wrist_acc_x [g]',
        'wrist_acc_y [g]',
        'wrist_acc_z [g]',
        'ecg [mV]',
        'abp [mmHg]',
    ]
    np.testing.assert_allclose(cols['scale [um]'], rec.scale_displacement * 1e6)
    np.testing.assert_allclose(cols['wrist_acc [g]'], rec.wrist_acceleration / GRAVITY)
    np.testing.assert_allclose(cols['abp [mmHg]'], pa_to_mmhg(rec.p0))
    raw = to_csv_columns(rec, scale='counts', wrist='counts', ecg=None, abp=None)
    assert list(raw) == ['time [s]', 'scale [counts]', 'wrist_acc [counts]']
    path = write_csv(
        tmp_path / 'rec.csv', raw, comments=[f'scale gain {rec.gains["scale"]:.6g} m per count']
    )
    lines = path.read_text().splitlines()
    assert (
        lines[0].startswith('# scale gain')
        and lines[1] == 'time [s],scale [counts],wrist_acc [counts]'
    )
    assert lines[3] == f'0.001000,{rec.counts["scale"][1]},{rec.counts["wrist"][1]}'
    back = np.loadtxt(path, delimiter=',', skiprows=2)
    np.testing.assert_array_equal(back[:, 1], rec.counts['scale'])
    np.testing.assert_allclose(back[:, 0], rec.time, atol=1e-6)
    described = json.loads(json.dumps(rec.describe()))
    assert described['sensors']['scale']['snr_db'] == MODERATE.snr_db
    assert described['sensors']['wrist']['gain_per_count'] == rec.gains['wrist']
    assert described['beats'] == rec.onsets.size and described['body']['k5'] == rec.body.k5
    with pytest.raises(ParameterError, match='use one of'):
        to_csv_columns(rec, scale='inch')
    with pytest.raises(ParameterError, match='no counts'):
        to_csv_columns(make_measured_like(3.0, FS, noise=NOISELESS, rng=1), scale='counts')


def test_bad_settings_are_parameter_errors():
    with pytest.raises(ParameterError, match='not both'):
        SensorNoise(snr_db=10.0, white_sd=0.1)
    with pytest.raises(ParameterError, match='bits'):
        SensorNoise(bits=40)
    with pytest.raises(ParameterError, match='movement_duration_s'):
        SensorNoise(movement_duration_s=(3.0, 1.0))
    with pytest.raises(ParameterError, match='agree'):
        make_measured_like(3.0, FS, noise={'scale': MODERATE, 'wrist': MOVEMENT}, rng=1)
    with pytest.raises(ParameterError, match='axis'):
        make_measured_like(3.0, FS, axis=[0, 0, 0], rng=1)
    with pytest.raises(ParameterError, match='pep_s'):
        EcgSpec(pep_s=0.5)
