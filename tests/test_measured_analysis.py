"""The wave analysis of measured beats (core.measured_analysis), with the model as truth.

The model (a 70 bpm subject with typical variability, 60 s at 500 Hz) gives its own beats,
timed from the P0 foot; the same signals analysed on other references (the foot itself, R
peaks a PEP before it, the scale or wrist J) must give back the same waves, moved by the
reference's offset.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pytest

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_analysis import (
    PEP_RANGE_S,
    REFERENCES,
    BeatReference,
    MeasuredAnalyzer,
    analyse_measured,
    default_specs,
    search_offsets,
)
from bcg_nodes.core.pipeline import Simulation, run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.subject import Subject, simulate

pytestmark = pytest.mark.unit

FS = 500.0
LABELS = {'scale': 'IJK', 'wrist': 'JKL'}


@functools.cache
def model_recording() -> tuple[Simulation, tuple[BeatRecord, ...], np.ndarray]:
    """The model's signals, its own beats (P0-foot onsets) and the foot indices of every
    beat and of the last beat's end (rounded to samples)."""
    waves = simulate(Subject(heart_rate_bpm=70), FS, 60.0, variability=Variability.typical(), rng=1)
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    beats = tuple(sim.features()[0])
    feet = [b.onset_time for b in beats] + [beats[-1].onset_time + beats[-1].duration]
    return sim, beats, np.round(np.array(feet) * FS).astype(int)


def wave_times(record: BeatRecord, signal: str) -> np.ndarray:
    """Times (s after the record's onset) of a signal's waves, NaN when missing."""
    return np.array([getattr(record, signal).wave(L).time_after_onset for L in LABELS[signal]])


def amplitudes(record: BeatRecord, signal: str) -> np.ndarray:
    return np.array([getattr(record, signal).wave(L).amplitude for L in LABELS[signal]])


def measured(refs, reference, **options) -> list[BeatRecord]:
    sim, _, _ = model_recording()
    return analyse_measured(
        FS,
        refs,
        scale=sim.scale_displacement,
        wrist=sim.wrist_acceleration,
        reference=reference,
        **options,
    )


def shift_from_model(ours: BeatRecord, model: BeatRecord) -> float:
    """s from the model's (fractional) foot to our reference."""
    return ours.onset_time - model.onset_time


def test_bp_foot_references_give_the_model_waves():
    sim, model, feet = model_recording()
    ours = measured(feet, 'bp_onset')
    assert len(ours) == len(model) == 70
    worst_t = worst_a = 0.0
    for o, m in zip(ours, model):
        assert (o.beat_index, o.onset_sample_index) == (m.beat_index, m.onset_sample_index)
        assert o.valid == m.valid and o.invalid_reason == ''
        assert o.duration == pytest.approx(m.duration, abs=1 / FS)
        for s in LABELS:
            # our onset is the foot rounded to a sample: the same instants, times moved by it
            t = wave_times(o, s) + shift_from_model(o, m)
            worst_t = max(worst_t, np.max(np.abs(t - wave_times(m, s))))
            worst_a = max(worst_a, np.max(np.abs(amplitudes(o, s) - amplitudes(m, s))))
    assert worst_t < 1e-9  # s: the same samples, the same parabola
    assert worst_a == 0.0


@pytest.mark.parametrize('pep', [0.06, 0.08, 0.11])
def test_r_references_give_the_waves_a_pep_later(pep):
    _, model, feet = model_recording()
    r = feet - round(pep * FS)
    ours = measured(r, 'ecg_r')
    assert len(ours) == len(model)
    assert all(o.valid for o in ours[1:])
    for o, m in zip(ours, model):
        moved = shift_from_model(o, m)  # -PEP, up to the foot's rounding
        assert abs(moved + pep) <= 0.5 / FS + 1e-12
        for s in LABELS:
            np.testing.assert_allclose(wave_times(o, s), wave_times(m, s) - moved, atol=1e-9)
            np.testing.assert_array_equal(amplitudes(o, s), amplitudes(m, s))


@pytest.mark.parametrize('source', ['scale', 'wrist'])
def test_j_references_put_j_at_the_reference(source):
    _, model, _ = model_recording()
    j = [round((m.onset_time + getattr(m, source).wave('J').time_after_onset) * FS) for m in model]
    ours = measured(j, 'bcg_j')
    assert len(ours) == len(model) - 1  # the last J has no next one
    # the first beat's search starts before the record (its J is < 0.1 s in)
    assert 'stream starts after this beat begins' in ours[0].invalid_reason
    assert all(o.valid for o in ours[1:])
    for o, m in zip(ours, model):
        assert abs(getattr(o, source).wave('J').time_after_onset) <= 1 / FS
        for s in LABELS:  # both signals: every wave found, at the model's instants
            moved = shift_from_model(o, m)
            np.testing.assert_allclose(wave_times(o, s), wave_times(m, s) - moved, atol=1e-9)
            for a, b in zip(getattr(o, s).pairs, getattr(m, s).pairs):
                assert a.valid and a.interval == pytest.approx(b.interval, abs=1e-12)
    # scale I before a J reference: a negative time
    assert max(o.scale.wave('I').time_after_onset for o in ours) < 0


def test_signals_not_measured_and_the_force():
    _, _, feet = model_recording()
    sim, _, _ = model_recording()
    ours = analyse_measured(FS, feet, wrist=sim.wrist_acceleration, reference='bp_onset')
    b = ours[5]
    assert b.valid and all(w.found for w in b.wrist.waves)
    for res, (signal, unit) in (
        (b.scale, ('scale_displacement', 'm')),
        (b.force, ('force', 'N')),
    ):
        assert (res.signal, res.unit) == (signal, unit)
        assert all(not w.found and w.missing_reason == 'not measured' for w in res.waves)
        assert all(not p.valid for p in res.pairs) and len(res.pairs) == 2


def test_invalid_beats_name_why():
    sim, model, feet = model_recording()
    refs = [BeatReference(int(i), 'ecg_r') for i in feet]
    refs[10] = replace(refs[10], valid=False, invalid_reason='low R-peak SQI 0.2', quality=0.2)
    del refs[31:33]  # beat 30 then lasts three beats (> 2 s)
    scale = sim.scale_displacement.copy()
    scale[feet[20] + 40] = np.nan
    span = FlaggedSpan(int(feet[25]) + 100, int(feet[25]) + 110, 'movement', 'scale')
    analyzer = MeasuredAnalyzer(FS, 'ecg_r')
    analyzer.add_spans([span])
    beats = analyzer.add_references(refs)
    cut = int(feet[40]) + 50  # a gap of 30 samples in the wrist stream
    beats += analyzer.add_signal('scale', 0, scale)
    beats += analyzer.add_signal('wrist', 0, sim.wrist_acceleration[:cut])
    beats += analyzer.add_signal('wrist', cut + 30, sim.wrist_acceleration[cut + 30 :])
    beats += analyzer.flush()
    by_ref = {b.onset_sample_index: b for b in beats}
    why = {i: by_ref[int(feet[i])].invalid_reason for i in (10, 20, 25, 30, 40)}
    assert why[10] == 'low R-peak SQI 0.2'
    assert why[20] == 'non-finite scale samples'
    assert why[25] == f'movement at samples {span.start}-{span.stop} (flagged in the record)'
    assert why[30].startswith('beat of 2.') and 'longer than 2 s' in why[30]
    assert why[40] == f'gap in the wrist stream at samples {cut}-{cut + 30}'
    invalid = {b.onset_sample_index for b in beats if not b.valid}
    assert invalid == {int(feet[i]) for i in (10, 20, 25, 30, 40)}
    assert len(beats) == len(refs) - 1


def test_chunk_and_arrival_order_invariance():
    sim, _, feet = model_recording()
    refs = [BeatReference(int(i), 'bcg_j') for i in feet]
    offline = measured(refs, 'bcg_j')
    rng = np.random.default_rng(7)
    n = sim.n_samples
    for _ in range(4):
        analyzer = MeasuredAnalyzer(FS, 'bcg_j')
        streams = {}  # per stream its chunks in order: (first index, data)
        for name, x in (('scale', sim.scale_displacement), ('wrist', sim.wrist_acceleration)):
            cuts = np.sort(rng.choice(np.arange(1, n), size=rng.integers(5, 400), replace=False))
            streams[name] = [(a, x[a:b]) for a, b in zip([0, *cuts], [*cuts, n])]
        cuts = np.sort(rng.choice(np.arange(1, len(refs)), size=12, replace=False))
        streams['refs'] = [(0, refs[a:b]) for a, b in zip([0, *cuts], [*cuts, len(refs)])]
        # the streams interleaved at random, each in its own order
        order = [name for name, chunks in streams.items() for _ in chunks]
        rng.shuffle(order)
        out = []
        for name in order:
            first, data = streams[name].pop(0)
            if name == 'refs':
                out += analyzer.add_references(data)
            else:
                out += analyzer.add_signal(name, first, data)
        out += analyzer.flush()
        assert repr(out) == repr(offline)


def test_memory_stays_flat():
    sim, _, feet = model_recording()
    analyzer = MeasuredAnalyzer(FS, 'bcg_j')
    held, beats, given = [], [], 0
    lag = round(1.5 * FS)  # the references come 1.5 s behind the signals
    for a in range(0, sim.n_samples, 37):
        beats += analyzer.add_signal('scale', a, sim.scale_displacement[a : a + 37])
        beats += analyzer.add_signal('wrist', a, sim.wrist_acceleration[a : a + 37])
        new = [BeatReference(int(i), 'bcg_j') for i in feet if a - lag <= i < a + 37 - lag]
        beats += analyzer.add_references(new)
        given += len(new)
        held.append(max(analyzer.buffered_samples.values()))
    assert len(beats) == given - 1 > 60  # each beat as soon as its next reference came
    half = len(held) // 2
    # lag + one beat + the search start before J + the trim step (512 samples)
    bound = lag + round((0.9 + 0.12) * FS) + 512
    assert max(held) <= bound < sim.n_samples / 10
    assert max(held[half:]) <= max(held[:half]) + 37


def test_references_any_order_once():
    _, _, feet = model_recording()
    analyzer_refs = [int(i) for i in feet[::-1]]
    once = measured(feet, 'ecg_r')
    assert repr(measured(analyzer_refs, 'ecg_r')) == repr(once)
    a = MeasuredAnalyzer(FS, 'ecg_r', signals=('scale',))
    a.add_references([BeatReference(int(i), 'ecg_r') for i in feet[:10]])
    a.add_references([BeatReference(int(i), 'ecg_r') for i in feet[5:12]])
    assert a.dropped_references == 5


def test_parameters_are_checked():
    with pytest.raises(ParameterError, match='reference'):
        MeasuredAnalyzer(FS, 'ppg_foot')
    with pytest.raises(ParameterError, match='signals'):
        MeasuredAnalyzer(FS, 'ecg_r', signals=('force',))
    with pytest.raises(ParameterError, match='specs'):
        MeasuredAnalyzer(FS, 'ecg_r', specs={'ecg': default_specs('ecg_r')['scale']})
    with pytest.raises(ParameterError, match='max_beat_s'):
        MeasuredAnalyzer(FS, 'ecg_r', max_beat_s=0)
    a = MeasuredAnalyzer(FS, 'ecg_r')
    with pytest.raises(InputError, match="'bcg_j' reference"):
        a.add_references([BeatReference(100, 'bcg_j')])
    with pytest.raises(InputError, match='wrist'):
        MeasuredAnalyzer(FS, 'ecg_r', signals=('scale',)).add_signal('wrist', 0, np.zeros(3))
    with pytest.raises(InputError, match='no signal'):
        analyse_measured(FS, [1, 2], reference='ecg_r')


def test_default_windows_per_reference():
    assert set(REFERENCES) == {'bp_onset', 'ecg_r', 'bcg_j'}
    for ref in REFERENCES:
        specs, offsets = default_specs(ref), search_offsets(ref)
        assert set(specs) == set(offsets) == {'scale', 'wrist'}
        assert all(-0.2 < o <= 0 for o in offsets.values())
    r = default_specs('ecg_r')
    # the first windows start after the shortest PEP
    assert r['scale'].waves[0].start_s >= 0.05 and r['wrist'].waves[0].start_s >= 0.05
    j, off = default_specs('bcg_j'), search_offsets('bcg_j')
    # scale I is sought before the reference only
    assert off['scale'] + j['scale'].waves[0].end_s < 0
    assert math.isclose(off['scale'], -0.12)


@pytest.mark.parametrize(('hr', 'pwv'), [(50, 6.0), (120, 11.0)])
def test_default_windows_hold_across_heart_rate_pwv_and_pep(hr, pwv):
    waves = simulate(
        Subject(heart_rate_bpm=hr, arteries=ArterialParams(aortic_pwv=pwv)),
        FS,
        20.0,
        variability=Variability.typical(),
        rng=2,
    )
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    model = sim.features()[0]
    feet = np.round(
        FS * np.array([m.onset_time for m in model] + [model[-1].onset_time + model[-1].duration])
    )
    cases = [('bp_onset', feet)] + [('ecg_r', feet - round(pep * FS)) for pep in PEP_RANGE_S]
    cases += [
        (
            'bcg_j',
            [round(FS * (m.onset_time + getattr(m, s).wave('J').time_after_onset)) for m in model],
        )
        for s in LABELS
    ]
    for reference, refs in cases:
        ours = analyse_measured(
            FS,
            [int(i) for i in refs],
            scale=sim.scale_displacement,
            wrist=sim.wrist_acceleration,
            reference=reference,
        )
        for o, m in zip(ours[1:], model[1:]):  # every wave at the model's instant
            for s in LABELS:
                at = wave_times(o, s) + shift_from_model(o, m)
                np.testing.assert_allclose(at, wave_times(m, s), atol=1e-9, err_msg=reference)
