"""Model against measurement (:mod:`bcg_nodes.core.compare`, ``bcg compare BAG``).

Truth comes from the model itself: a "measurement" made by the model on the same BP with the
same parameters must match it exactly (r = 1, timing differences 0, ratios 1); one made with
both aortic areas doubled (eq. 1 is linear in them, the body is linear) has every amplitude
ratio exactly 2; a stiffer scale spring k5 shrinks the scale displacement (about as 1/k5, the
spring's static deflection) far more than the wrist acceleration; noise lowers the per-beat
correlation and the ensemble average recovers most of it. The measured-like recordings
(:mod:`bcg_nodes.core.measured_like`) give the same on a body other than Table 1's.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_msgs_py.measured import write_measured
from bcg_nodes.bags import write_pressure
from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.compare import best_lag, compare, pearson
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import SensorNoise, make_measured_like
from bcg_nodes.core.pipeline import ModelParams, run_model
from bcg_nodes.core.spans import FlaggedSpan
from tests.helpers import ROOT, bcg

FS = 500.0
TABLE1 = BodyParams()
OTHER_BODY = dataclasses.replace(TABLE1, k5=1.3 * TABLE1.k5, c14=0.8 * TABLE1.c14)
"""A person whose scale spring is 30 % stiffer and c14 20 % lower than Table 1's."""


@pytest.fixture(scope='module')
def recording():
    """20 s of a measured-like recording at 500 Hz, no sensor noise (its BP and clean BCG)."""
    return make_measured_like(20.0, FS, body=OTHER_BODY, noise=SensorNoise(), rng=7)


def _run(rec, params: ModelParams = ModelParams()):
    return run_model(rec.p0, rec.p1, rec.p2, FS, params)


def _against(rec, sim, **options):
    """The model (default parameters unless given) on ``rec``'s BP against ``sim``'s BCG."""
    return compare(
        FS,
        rec.p0,
        rec.p1,
        rec.p2,
        scale=sim.scale_displacement,
        wrist=sim.wrist_acceleration,
        **options,
    )


def _medians(c, name: str) -> dict[str, float]:
    s = c.summary[name]
    out = {'r': s['correlation'].median}
    out |= {f'{k} time': v['time_difference_s'].median for k, v in s['waves'].items()}
    out |= {f'{k} ratio': v['amplitude_ratio'].median for k, v in s['pairs'].items()}
    return out


@pytest.mark.unit
def test_model_against_itself_matches_exactly(recording):
    sim = _run(recording)
    c = _against(recording, sim, band=None)  # the raw signals (the band-pass: below)
    valid = c.valid_beats
    early = [b for b in c.beats if b.onset_time < 3.0]
    assert len(valid) == len(c.beats) - len(early) >= 15  # the last beat too
    for b in valid:
        for s in b.signals.values():
            assert s.correlation == pytest.approx(1.0, abs=1e-12)
            for w in s.waves:  # the measured beat is timed from the rounded foot: corrected
                assert abs(w.difference_s) < 1e-9, (b.beat_index, w)
            for p in s.pairs:
                assert p.amplitude_ratio == pytest.approx(1.0, abs=1e-9)
                assert abs(p.interval_difference_s) < 1e-9
    assert c.ensemble is not None and c.ensemble.n_beats == len(valid)
    for s in c.ensemble.signals.values():
        assert s.correlation == pytest.approx(1.0, abs=1e-12)
        assert abs(s.lag_s) < 1e-4
        assert all(abs(w.difference_s) < 1e-9 for w in s.waves)
        assert all(p.amplitude_ratio == pytest.approx(1.0, abs=1e-9) for p in s.pairs)
    # the beats in the model's first 3 s are left out: it starts at rest
    assert early and all(not b.valid and 'settling' in b.invalid_reason for b in early)


@pytest.mark.unit
def test_band_passed_model_against_itself_matches_inside_the_filter_edges(recording):
    """The default: both sides through the same band-pass; the beats within its delay of the
    record's ends are flagged (filtered against zeros), the others match exactly."""
    sim = _run(recording)
    c = _against(recording, sim)
    delay_s = 2.0  # the flagged edge: 0.6 of the 3.3 s delay
    inner = [b for b in c.beats if 3.0 <= b.onset_time and b.onset_time + b.duration < 20 - delay_s]
    assert len(inner) >= 10 and all(b.valid for b in inner)
    edge = [b for b in c.beats if b.onset_time + b.duration > 20 - delay_s + 0.05]
    assert edge and all(not b.valid and 'filter edge' in b.invalid_reason for b in edge)
    for b in c.valid_beats:
        for s in b.signals.values():
            assert s.correlation == pytest.approx(1.0, abs=1e-12)
            assert all(abs(w.difference_s) < 1e-9 for w in s.waves)
            assert all(p.amplitude_ratio == pytest.approx(1.0, abs=1e-9) for p in s.pairs)


@pytest.mark.unit
def test_the_band_pass_keeps_respiration_and_drift_out_of_the_comparison():
    """A measured-like recording (respiration 2-3x the BCG, drift, 15 dB noise) against the
    model with the person's own body: raw, the per-beat correlation is low; band-passed, the
    breathing is gone and the correlation is high."""
    from bcg_nodes.core.measured_like import MODERATE

    rec = make_measured_like(30.0, FS, body=OTHER_BODY, noise=MODERATE, rng=5)
    own = ModelParams(body=OTHER_BODY)
    r = {}
    for band in (None, 'default'):
        options = {'band': None} if band is None else {}
        c = compare(
            FS,
            rec.p0,
            rec.p1,
            rec.p2,
            scale=rec.scale_displacement,
            wrist=rec.wrist_acceleration,
            params=own,
            **options,
        )
        r[band] = [c.summary[k]['correlation'].median for k in ('scale', 'wrist')]
    assert r[None][0] < 0.8 and min(r['default']) > 0.85, r


@pytest.mark.unit
def test_doubled_aortic_areas_double_every_amplitude(recording):
    a = AortaParams()
    twice = AortaParams(area_ascending=2 * a.area_ascending, area_descending=2 * a.area_descending)
    sim = _run(recording, ModelParams(aorta=twice))
    c = _against(recording, sim)
    for name in ('scale', 'wrist'):
        m = _medians(c, name)
        assert m['r'] == pytest.approx(1.0, abs=1e-12)
        for key, value in m.items():
            if key.endswith('ratio'):
                assert value == pytest.approx(2.0, rel=1e-9), (name, key)
            elif key.endswith('time'):
                assert abs(value) < 1e-9, (name, key)
    for s in c.ensemble.signals.values():
        assert all(p.amplitude_ratio == pytest.approx(2.0, rel=1e-9) for p in s.pairs)


@pytest.mark.unit
def test_stiffer_scale_spring_shrinks_the_scale_not_the_wrist(recording):
    stiff = dataclasses.replace(TABLE1, k5=2 * TABLE1.k5)
    sim = _run(recording, ModelParams(body=stiff))
    c = _against(recording, sim)
    scale, wrist = _medians(c, 'scale'), _medians(c, 'wrist')
    for key in ('I-J ratio', 'J-K ratio'):  # about the static deflection's 1/2
        assert 0.4 < scale[key] < 0.6, scale
    for key in ('J-K ratio', 'K-L ratio'):
        assert abs(math.log(wrist[key])) < 0.25 * abs(math.log(scale['I-J ratio'])), wrist
    assert scale['r'] > 0.98 and wrist['r'] > 0.98  # the shape barely changes


@pytest.mark.unit
def test_noise_lowers_the_correlation_and_the_ensemble_recovers_it(recording):
    sim = _run(recording)
    rng = np.random.default_rng(3)
    per_beat, ensemble = [], []
    for level in (0.0, 0.3, 1.0):  # noise SD / signal SD
        noisy = {
            k: x + rng.normal(0.0, level * np.std(x), x.size)
            for k, x in (('scale', sim.scale_displacement), ('wrist', sim.wrist_acceleration))
        }
        c = compare(FS, recording.p0, recording.p1, recording.p2, band=None, **noisy)
        per_beat.append([c.summary[k]['correlation'].median for k in ('scale', 'wrist')])
        ensemble.append([c.ensemble.signals[k].correlation for k in ('scale', 'wrist')])
    per_beat, ensemble = np.array(per_beat), np.array(ensemble)
    assert np.all(np.diff(per_beat, axis=0) < 0), per_beat
    assert np.all(per_beat[2] < 0.9), per_beat
    assert np.all(ensemble[1:] > per_beat[1:]), (ensemble, per_beat)


@pytest.mark.unit
def test_measured_like_body_shows_in_the_ratios(recording):
    """Against the person's own body the model matches; against Table 1 the scale's
    amplitudes come out about 1/1.3 (that person's stiffer scale spring)."""
    measured = {
        'scale': recording.clean_scale_displacement,
        'wrist': recording.clean_wrist_acceleration,
    }
    args = (FS, recording.p0, recording.p1, recording.p2)
    own = compare(*args, **measured, params=ModelParams(body=recording.body))
    table1 = compare(*args, **measured)
    for name in ('scale', 'wrist'):
        m = _medians(own, name)
        assert m['r'] > 0.9999, m
        for key, value in m.items():
            if key.endswith('ratio'):
                assert value == pytest.approx(1.0, abs=2e-3), (name, key, value)
            elif key.endswith('time'):
                assert abs(value) < 2e-4, (name, key, value)
    scale = _medians(table1, 'scale')
    for key in ('I-J ratio', 'J-K ratio'):
        assert 0.7 < scale[key] < 0.85, scale
    assert scale['r'] < _medians(own, 'scale')['r']


@pytest.mark.unit
def test_a_flagged_span_invalidates_the_beats_it_touches(recording):
    sim = _run(recording)
    beats = compare(
        FS, recording.p0, recording.p1, recording.p2, scale=sim.scale_displacement
    ).beats
    target = beats[len(beats) // 2]
    at = target.onset_sample_index + 50
    c = compare(
        FS,
        recording.p0,
        recording.p1,
        recording.p2,
        scale=sim.scale_displacement,
        spans=[FlaggedSpan(at, at + 10, 'movement', 'all')],
    )
    bad = [b for b in c.beats if not b.valid and 'movement' in b.invalid_reason]
    assert [b.onset_sample_index for b in bad] == [target.onset_sample_index]
    assert c.summary['scale']['correlation'].n == len(c.valid_beats)
    assert list(c.summary) == ['scale'] and list(c.ensemble.signals) == ['scale']


@pytest.mark.unit
def test_as_dict_is_plain_json(recording):
    sim = _run(recording)
    c = compare(FS, recording.p0, recording.p1, recording.p2, wrist=sim.wrist_acceleration)
    d = json.loads(json.dumps(c.as_dict(), allow_nan=False))
    assert d['signals'] == ['wrist'] and d['beats'] == len(d['per_beat']) == len(c.beats)
    pairs = d['summary']['wrist']['pairs']
    assert set(pairs) == {'J-K', 'K-L'} and pairs['J-K']['amplitude_ratio']['n'] > 0
    assert d['ensemble']['signals']['wrist']['lag_s'] is not None


@pytest.mark.unit
def test_best_lag_finds_a_known_shift():
    t = np.arange(400) / FS
    x = np.sin(2 * np.pi * 3 * t) * np.exp(-((t - 0.4) ** 2) / 0.01)
    for shift in (-7, 0, 4):
        lag, r = best_lag(x, np.roll(x, shift), 25)
        assert lag == pytest.approx(shift, abs=0.05) and r > 0.999
    assert pearson(x, 3 * x + 1) == pytest.approx(1.0)
    assert math.isnan(pearson(np.ones(10), x[:10]))


@pytest.mark.unit
def test_errors_say_what_is_wrong(recording):
    p = (recording.p0, recording.p1, recording.p2)
    with pytest.raises(InputError, match='measured BCG'):
        compare(FS, *p)
    with pytest.raises(InputError, match='differ in length'):
        compare(FS, *p, scale=recording.scale_displacement[:-5])
    with pytest.raises(ParameterError, match='settle_s'):
        compare(FS, *p, scale=recording.scale_displacement, settle_s=-1.0)
    with pytest.raises(ParameterError, match='ensemble window'):
        compare(FS, *p, scale=recording.scale_displacement, ensemble_window=(0.1, 0.0))


# --- bcg compare BAG ------------------------------------------------------------------------

_INFO = {
    '/measured/scale_displacement': {'signal': 'scale_displacement', 'unit': 'm'},
    '/measured/wrist_acceleration': {'signal': 'wrist_acceleration', 'unit': 'm/s^2'},
}


def write_compare_bag(path, rec) -> None:
    """A bag as ``bcg import`` leaves it: BP on /bp/aortic and the measured scale and wrist
    BCG on /measured/*, one sample grid."""
    with bm.BagWriter(path) as writer:
        write_pressure(writer, rec.p0, rec.p1, rec.p2, rec.fs)
        write_measured(
            writer,
            {
                '/measured/scale_displacement': rec.scale_displacement,
                '/measured/wrist_acceleration': rec.wrist_acceleration,
            },
            rec.fs,
            info=_INFO,
        )


@pytest.fixture(scope='module')
def noisy_bag(tmp_path_factory):
    """A measured-like recording with the default sensor noise (respiration, drift, 15 dB
    white noise, amplitude variability) in a bag, and the recording."""
    rec = make_measured_like(20.0, FS, body=OTHER_BODY, rng=11)
    path = tmp_path_factory.mktemp('compare') / 'bag'
    write_compare_bag(path, rec)
    return path, rec


@pytest.mark.cli
def test_cli_json_is_the_core_comparison(noisy_bag, tmp_path):
    path, rec = noisy_bag
    done = bcg('compare', path, '--json', '--param', f'k5={OTHER_BODY.k5}', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    d = json.loads(done.stdout)  # the whole of stdout is one JSON object
    params = ModelParams(body=dataclasses.replace(TABLE1, k5=OTHER_BODY.k5))
    core = compare(
        FS,
        rec.p0,
        rec.p1,
        rec.p2,
        scale=rec.scale_displacement,
        wrist=rec.wrist_acceleration,
        params=params,
    ).as_dict()
    assert d['valid_beats'] == core['valid_beats'] > 10
    assert d['summary'] == json.loads(json.dumps(core['summary']))
    assert d['params']['body']['k5'] == OTHER_BODY.k5
    # with the person's k5 the scale's amplitudes match better than with Table 1's
    table1 = json.loads(bcg('compare', path, '--json', cwd=tmp_path).stdout)
    ratio = {
        k: x['summary']['scale']['pairs']['I-J']['amplitude_ratio']['median']
        for k, x in (('own', d), ('table1', table1))
    }
    assert abs(math.log(ratio['own'])) < abs(math.log(ratio['table1'])), ratio


@pytest.mark.cli
@pytest.mark.slow
def test_cli_table_png_and_csv(noisy_bag, tmp_path):
    path, rec = noisy_bag
    png, table = tmp_path / 'compare.png', tmp_path / 'beats.csv'
    done = bcg('compare', path, '--png', png, '--csv', table, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    assert 'I-J amplitude, measured / model' in done.stdout and 'ensemble of' in done.stdout
    assert f'wrote {png}' in done.stdout
    rows = table.read_text().splitlines()
    assert rows[0].startswith('beat_index,onset_time_s,valid,invalid_reason,scale_correlation')
    assert 'scale_I_J_amplitude_ratio' in rows[0] and 'wrist_K_L_amplitude_ratio' in rows[0]
    assert len(rows) - 1 == int(done.stdout.split('beats: ')[1].split()[0])
    again = bcg('compare', path, '--png', png, cwd=tmp_path)
    assert again.returncode == 1 and 'overwrite' in again.stderr, again.stderr
    assert bcg('compare', path, '--png', png, '--overwrite', cwd=tmp_path).returncode == 0
    piped = bcg('compare', path, '--csv', '-', cwd=tmp_path)
    assert piped.returncode == 0 and piped.stdout.splitlines()[0] == rows[0]


@pytest.mark.cli
@pytest.mark.slow
def test_cli_errors_name_what_the_bag_holds(tmp_path):
    bp_only = bcg('compare', ROOT / 'bags' / 'representative', cwd=tmp_path)
    assert bp_only.returncode == 1
    assert 'compare needs a measured BCG' in bp_only.stderr and '/bp/aortic' in bp_only.stderr
    assert len(bp_only.stderr.strip().splitlines()) == 1
    no_bp = tmp_path / 'no_bp'
    with bm.BagWriter(no_bp) as writer:
        write_measured(
            writer,
            {'/measured/scale_displacement': np.zeros(1000)},
            FS,
            info=_INFO,
        )
    done = bcg('compare', no_bp, cwd=tmp_path)
    assert done.returncode == 1 and 'compare needs BP' in done.stderr, done.stderr
    assert '/measured/scale_displacement' in done.stderr
    rates = tmp_path / 'rates'
    with bm.BagWriter(rates) as writer:
        write_pressure(writer, *(np.full(1000, 1.2e4),) * 3, FS)
        write_measured(writer, {'/measured/scale_displacement': np.zeros(2000)}, 2 * FS, info=_INFO)
    done = bcg('compare', rates, cwd=tmp_path)
    assert done.returncode == 1 and '500 Hz' in done.stderr and '1000 Hz' in done.stderr
