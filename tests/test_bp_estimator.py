"""The streaming BP-feature estimator (core/bp_estimator): readings, calibration, chunking,
validity, bundles, and the model-based estimate against a known subject's PWV."""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import numpy as np
import pytest

from bcg_nodes.core import bp_dataset as bd
from bcg_nodes.core import bp_estimator as be
from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.arteries import ArterialParams, ArterialTree
from bcg_nodes.core.bp_inversion import BeatLibrary
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import CLEAN, MODERATE, make_measured_like
from bcg_nodes.core.subject import Subject, fit_subject
from bcg_nodes.core.units import mmhg_to_pa

FS = 250.0
PWV = 7.6  # m/s, off the small library's nodes
SBP, DBP = 112.0, 72.0  # mmHg


@functools.cache
def bundle() -> be.RidgeBundle:
    """Wrist ridge models from a tiny cohort (4 subjects x 1 segment of 12 s)."""
    spec = bd.DatasetSpec(segment_s=12.0, interventions=bd.Interventions(n_segments=1))
    ds = bd.simulate_dataset(spec, 4, rng=3, workers=1)
    return be.train_ridge(ds, 'wrist', about={'seed': 3})


@functools.cache
def subject_beats(noise_name: str = 'clean') -> tuple[tuple[BeatRecord, ...], float, float]:
    """45 s of one Table-1-body subject at PWV 7.6 m/s: (beats, true PWV, true PTT s)."""
    fitted = fit_subject(
        Subject(
            heart_rate_bpm=70.0,
            sbp=mmhg_to_pa(SBP),
            dbp=mmhg_to_pa(DBP),
            arteries=ArterialParams(aortic_pwv=PWV),
        )
    )
    noise = {'clean': CLEAN, 'moderate': MODERATE}[noise_name]
    rec = make_measured_like(45.0, FS, subject=fitted, noise=noise, rng=np.random.default_rng(4))
    beats, _ = analyse(FS, rec.p0, rec.scale_displacement, rec.wrist_acceleration, rec.force)
    tree = ArterialTree(fitted.subject.arteries)
    return tuple(beats), tree.aortic_pwv, tree.aortic_delays[1]


def cuff(t: float, **extra: float) -> be.Reading:
    return be.Reading(t, sbp=mmhg_to_pa(SBP), dbp=mmhg_to_pa(DBP), **extra)


def _same(a: be.BpEstimate, b: be.BpEstimate) -> bool:
    return repr(a) == repr(b)  # NaN-aware field-by-field equality


# --- readings -------------------------------------------------------------------------------


@pytest.mark.unit
def test_parse_reading_converts_at_the_edge_and_refuses_what_is_wrong() -> None:
    r = be.parse_reading('t=30,sbp=120,dbp=80,unit=mmHg')
    assert r.time_s == 30.0 and r.window_s == 20.0
    assert math.isclose(r.sbp, mmhg_to_pa(120.0)) and math.isclose(r.dbp, mmhg_to_pa(80.0))
    assert math.isclose(r.reference('pp'), mmhg_to_pa(40.0)) and math.isnan(r.pwv)
    r = be.parse_reading(' t = 5 , pwv = 7.5 , window = 10 ')
    assert (r.time_s, r.pwv, r.window_s) == (5.0, 7.5, 10.0)
    assert math.isclose(be.parse_reading('t=1,sbp=16,dbp=10,unit=kPa').sbp, 16e3)
    for text, words in (
        ('t=30,sbp=120,dbp=80', 'unit=mmHg'),  # a pressure without its unit
        ('t=30,sbp=120,dbp=80,unit=Pa', 'is the unit right'),  # mmHg numbers said to be Pa
        ('sbp=120,dbp=80,unit=mmHg', 't=SECONDS'),
        ('t=30,sbp=120,unit=mmHg', 'both sbp and dbp'),
        ('t=30,sbp=80,dbp=120,unit=mmHg', 'must exceed'),
        ('t=30,pwv=70', 'outside 2-30 m/s'),
        ('t=30,hr=70', 'unknown key hr'),
        ('t=30,pwv', 'KEY=VALUE'),
        ('t=x,pwv=7', 'not a number'),
        ('t=30', 'needs sbp and dbp, pwv or ptt'),
        ('t=30,pwv=7,unit=mmHg', 'unit= is for sbp'),
        ('t=30,sbp=120,dbp=80,unit=bar', 'unknown pressure unit'),
    ):
        with pytest.raises(InputError if 'pressure unit' in words else ParameterError) as err:
            be.parse_reading(text)
        assert words in str(err.value), (text, str(err.value))
        assert '\n' not in str(err.value)


@pytest.mark.unit
def test_fit_calibration_kinds() -> None:
    assert be.fit_calibration(np.array([7.0]), np.array([8.5]), 'offset') == (1.5, 1.0)
    off, scale = be.fit_calibration(np.array([4000.0]), np.array([5000.0]), 'ratio')
    assert off == 0.0 and math.isclose(scale, 1.25)
    off, scale = be.fit_calibration(np.array([6.0, 8.0]), np.array([7.0, 10.0]), 'offset_scale')
    assert math.isclose(scale, 1.5) and math.isclose(off + scale * 6.0, 7.0)
    with pytest.raises(InputError, match='2 or more'):
        be.fit_calibration(np.array([6.0]), np.array([7.0]), 'offset_scale')
    with pytest.raises(InputError, match='same raw'):
        be.fit_calibration(np.array([6.0, 6.0]), np.array([7.0, 8.0]), 'offset_scale')
    with pytest.raises(InputError, match='finite'):
        be.fit_calibration(np.array([math.nan]), np.array([7.0]), 'offset')
    with pytest.raises(ParameterError, match='kind'):
        be.fit_calibration(np.array([6.0]), np.array([7.0]), 'gain')


@pytest.mark.unit
def test_two_readings_fit_a_scale_only_when_they_span_enough() -> None:
    # one reading: offset (PWV) / ratio (PP)
    assert be.calibration_for('pwv', np.array([7.0]), np.array([8.0]))[2] == 'offset'
    assert be.calibration_for('pp', np.array([4000.0]), np.array([5000.0]))[2] == 'ratio'
    # two close readings (reference span 0.4 m/s < MIN_SPAN): the mean offset, not a scale
    off, scale, kind = be.calibration_for('pwv', np.array([7.0, 7.3]), np.array([8.0, 8.4]))
    assert kind == 'offset' and scale == 1.0 and math.isclose(off, 1.05)
    # spanning 3 m/s: offset and scale
    off, scale, kind = be.calibration_for('pwv', np.array([6.0, 8.0]), np.array([6.5, 9.5]))
    assert kind == 'offset_scale' and math.isclose(scale, 1.5)
    # a scale beyond SCALE_LIMITS is not believed
    off, scale, kind = be.calibration_for('pwv', np.array([7.0, 7.2]), np.array([6.0, 9.0]))
    assert kind == 'offset' and scale == 1.0
    with pytest.raises(ParameterError, match='not calibrated'):
        be.calibration_for('ppa', np.array([1.2]), np.array([1.3]))


# --- the ridge estimator --------------------------------------------------------------------


@pytest.mark.unit
def test_ridge_estimates_are_chunking_invariant_and_calibrate_after_the_window() -> None:
    beats, true_pwv, _ = subject_beats()
    reading = cuff(10.0, pwv=true_pwv)
    whole = be.estimate_beats(beats, readings=[reading], sensor='wrist', bundle=bundle())
    assert len(whole) == len(beats) and [e.beat_index for e in whole] == [
        b.beat_index for b in beats
    ]
    rng = np.random.default_rng(0)
    for _ in range(3):  # random groupings, one estimator
        est = be.BpEstimator('ridge', 'wrist', bundle=bundle(), readings=[reading])
        cuts = np.sort(rng.choice(np.arange(1, len(beats)), size=5, replace=False))
        parts = [est.update(p) for p in np.split(np.array(beats, dtype=object), cuts)]
        got = [e for p in parts for e in p]
        assert all(_same(a, b) for a, b in zip(got, whole, strict=True))
    # calibrated exactly for beats after t + window / 2 = 20 s, uncalibrated before
    end = reading.time_s + reading.window_s / 2
    for e in whole:
        assert e.pwv.calibrated == (e.onset_time > end), (e.onset_time, e.pwv)
        assert e.dbp.valid == e.dbp.calibrated == (e.onset_time > end)
        if not e.dbp.valid:
            assert 'needs a cuff reading' in e.dbp.reason and math.isnan(e.dbp.value)
    cal = [e for e in whole if e.pwv.calibrated and e.valid]
    assert cal, 'no calibrated beat'
    window = [e for e in whole if abs(e.onset_time - reading.time_s) <= 10.0 and e.pwv.valid]
    est = be.BpEstimator('ridge', 'wrist', bundle=bundle(), readings=[reading])
    est.update(beats)
    offset, scale, n = est.calibration['pwv']
    assert (scale, n) == (1.0, 1)
    # the offset makes the window's mean raw estimate equal the reading
    assert math.isclose(np.mean([e.pwv.value for e in window]) + offset, true_pwv, rel_tol=1e-9)
    for e in cal:
        assert e.dbp.value == mmhg_to_pa(DBP)
        assert math.isclose(e.sbp.value, e.dbp.value + e.pp.value)
        f = bundle().form_factor
        assert 0.25 < f < 0.7
        assert math.isclose(e.mbp.value, e.dbp.value + f * e.pp.value)
        assert e.pwv.sd == bundle().models['pwv'].within_sd


@pytest.mark.unit
def test_invalid_beats_and_values_are_nan_exactly_when_invalid() -> None:
    beats, _, _ = subject_beats()
    spoilt = [
        dataclasses.replace(b, valid=False, invalid_reason='overlaps a flagged span (test)')
        if i % 4 == 1
        else b
        for i, b in enumerate(beats)
    ]
    out = be.estimate_beats(spoilt, readings=[cuff(10.0)], bundle=bundle(), sensor='wrist')
    for b, e in zip(spoilt, out, strict=True):
        if not b.valid:
            assert not e.valid and 'overlaps a flagged span (test)' in e.invalid_reason
            for name in be.ESTIMATES:  # the held DBP as well
                assert not getattr(e, name).valid, name
        for name in be.ESTIMATES:
            v = getattr(e, name)
            assert math.isnan(v.value) == (not v.valid), (name, v)
            assert math.isnan(v.sd) == (not v.valid), (name, v)
            assert bool(v.reason) == (not v.valid), (name, v)
    arr = be.as_arrays(out)
    assert arr['valid'].sum() == sum(e.valid for e in out) > 0
    assert np.array_equal(np.isnan(arr['pwv']), ~arr['pwv_valid'])


@pytest.mark.unit
def test_a_reading_without_beats_is_reported_not_fatal() -> None:
    beats, _, _ = subject_beats()
    est = be.BpEstimator('ridge', 'wrist', bundle=bundle(), readings=[be.Reading(500.0, pwv=8.0)])
    est.update(beats)
    est.finish()
    assert est.reading_errors and 'no valid beat' in est.reading_errors[0]
    assert 'pwv' not in est.calibration
    with pytest.raises(InputError, match='onset order'):
        est.update([beats[0]])
    with pytest.raises(InputError, match='BeatRecord'):
        est.update([{'beat_index': 0}])  # type: ignore[list-item]


@pytest.mark.unit
def test_a_late_reading_calibrates_from_the_kept_history_and_memory_stays_bounded() -> None:
    beats, true_pwv, _ = subject_beats()
    est = be.BpEstimator('ridge', 'wrist', bundle=bundle(), history_s=30.0)
    est.update(beats[:40])
    est.add_reading(be.Reading(8.0, pwv=true_pwv))  # its window (-2..18 s) is in the past
    assert est.calibration['pwv'][2] == 1
    after = est.update(beats[40:])
    assert all(e.pwv.calibrated for e in after)
    # a long stream: the kept raw estimates cover history_s only
    period = beats[-1].onset_time - beats[0].onset_time + 1.0
    for k in range(1, 8):
        est.update([dataclasses.replace(b, onset_time=b.onset_time + k * period) for b in beats])
    span = est._history[-1].onset_time - est._history[0].onset_time
    assert span <= 30.0 and len(est._history) < 50


@pytest.mark.unit
def test_bundles_round_trip_and_foreign_files_are_refused(tmp_path) -> None:
    path = tmp_path / 'bp.json'
    be.save_bundles({'wrist': bundle()}, path)
    back = be.load_bundles(path)['wrist']
    assert back.sensor == 'wrist' and back.training['seed'] == 3
    assert back.training['n_subjects'] == 4 and set(back.models) == set(be.RIDGE_ESTIMATES)
    beats, _, _ = subject_beats()
    a = be.estimate_beats(beats, bundle=bundle(), sensor='wrist')
    b = be.estimate_beats(beats, bundle=back, sensor='wrist')
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    with pytest.raises(InputError, match='exists'):
        be.save_bundles({'wrist': bundle()}, path)
    (tmp_path / 'x.json').write_text(json.dumps({'format': 'something else'}))
    with pytest.raises(InputError, match='not a limb-bcg BP model'):
        be.load_bundles(tmp_path / 'x.json')
    (tmp_path / 'y.json').write_text('{not json')
    with pytest.raises(InputError, match='not JSON'):
        be.load_bundles(tmp_path / 'y.json')
    with pytest.raises(ParameterError, match='wrist sensor, not scale'):
        be.BpEstimator('ridge', 'scale', bundle=bundle())
    for kwargs, words in (
        ({'estimator': 'neural'}, 'estimator'),
        ({'sensor': 'ankle'}, 'sensor'),
        ({'ensemble_beats': 0}, 'ensemble_beats'),
        ({'body_prior': 'guess'}, 'body_prior'),
    ):
        with pytest.raises(ParameterError, match=words):
            be.BpEstimator(**{'bundle': bundle(), **kwargs})


# --- the model-based estimator ----------------------------------------------------------------


@functools.cache
def small_library() -> BeatLibrary:
    """6-9.5 m/s x 35, 40, 45 mmHg at 70 bpm (12 nodes)."""
    return BeatLibrary.build(
        pwv=(6.0, 7.0, 8.5, 9.5),
        pp=tuple(mmhg_to_pa(v) for v in (35.0, 40.0, 45.0)),
        heart_rate_bpm=(70.0,),
    )


def _model_pwv(sensor: str) -> float:
    beats, _, _ = subject_beats()
    out = be.BpEstimator('model', sensor, library=small_library()).update(beats)
    return float(np.median([e.pwv.value for e in out if e.valid]))


@pytest.mark.unit
@pytest.mark.slow
def test_model_based_recovers_a_known_bodys_pwv_and_ptt() -> None:
    """Table 1 body (known), clean sensors: the inversion of 10-beat ensembles reads the
    subject's PWV within 8 %: measured 8.05 m/s for 7.60 (both sensors), 7.93 (wrist),
    8.12 (scale); the library's own typical beat at 7.60 m/s reads 7.78 (see the xfail
    below)."""
    beats, true_pwv, true_ptt = subject_beats()
    est = be.BpEstimator('model', 'both', library=small_library(), ensemble_beats=10)
    out = est.update(beats)
    assert [e.n_beats for e in out[:3]] == [1, 2, 3]
    assert not out[0].pwv.valid and 'valid beats an inversion needs' in out[0].pwv.reason
    good = [e for e in out if e.valid]
    assert len(good) >= 0.8 * len(out)
    pwv = np.median([e.pwv.value for e in good])
    assert abs(pwv / true_pwv - 1.0) < 0.08, (pwv, true_pwv)
    assert abs(np.median([e.ptt.value for e in good]) - true_ptt) < 0.1 * true_ptt
    assert abs(np.median([e.pp.value for e in good]) / mmhg_to_pa(SBP - DBP) - 1) < 0.15
    assert all(not e.ppa.valid and 'not separable' in e.ppa.reason for e in out)


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="known bias: the model-based estimator reads a known body's PWV 0.3-0.5 m/s high "
    '(7.60 m/s -> 7.93 wrist, 8.12 scale on clean analysed beats). Two causes measured: the '
    'interpolation between PWV nodes 1.5 m/s apart (the typical beat itself reads 7.78; with '
    'nodes 0.6 m/s apart 7.60 exactly at a node, within 0.06 between), and the analysed beats '
    'against the steady typical beat (with the dense nodes still 7.87 wrist, 7.91 scale: wave '
    "times ~0.5 ms earlier than the typical beat's); not the wave search's resolution",
)
def test_model_based_pwv_bias_with_a_known_body_is_below_0_2_m_s() -> None:
    _, true_pwv, _ = subject_beats()
    assert abs(_model_pwv('wrist') - true_pwv) < 0.2
