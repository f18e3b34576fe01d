"""MeasuredPipeline: measured streams -> references -> beats and ensembles, the same in any
chunking as offline, with gaps flagged and the reference chosen from what the recording has."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import MODERATE, make_measured_like
from bcg_nodes.core.measured_pipeline import MeasuredPipeline, analyse_streams, choose_reference

pytestmark = pytest.mark.unit

FS = 500.0


@functools.cache
def recording():
    return make_measured_like(40.0, FS, noise=MODERATE, rng=7)


def streams(rec):
    return {
        'ecg': rec.ecg,
        'bp': rec.p0,
        'scale': rec.scale_displacement,
        'wrist': rec.wrist_acceleration,
    }


def chunked(rec, reference, sizes_seed):
    """Every stream cut into its own random chunks, interleaved at random."""
    rng = np.random.default_rng(sizes_seed)
    s = streams(rec)
    pipe = MeasuredPipeline(FS, tuple(s), reference=reference)
    queues = {}
    for name, x in s.items():
        cuts = np.cumsum(rng.integers(1, 900, x.size // 50))
        cuts = cuts[cuts < x.size]
        queues[name] = list(zip(np.r_[0, cuts], np.split(x, cuts)))
    beats, ensembles = [], []
    while any(queues.values()):
        name = rng.choice([k for k, q in queues.items() if q])
        first, x = queues[name].pop(0)
        out = pipe.add(name, int(first), x)
        beats += out.beats
        ensembles += out.ensembles
    out = pipe.finish()
    return beats + out.beats, ensembles + out.ensembles


@pytest.mark.parametrize('reference', ['ecg_r', 'bp_onset', 'bcg_j'])
def test_any_chunking_gives_the_offline_beats_and_ensembles(reference):
    rec = recording()
    whole = analyse_streams(FS, streams(rec), reference=reference)
    assert len(whole.beats) >= 40
    assert sum(b.valid for b in whole.beats) >= 0.75 * len(whole.beats)  # less the filter edges
    assert len(whole.ensembles) >= 4
    for seed in (1, 2):
        beats, ensembles = chunked(rec, reference, seed)
        assert [repr(b) for b in beats] == [repr(b) for b in whole.beats]
        assert [repr(e.record) for e in ensembles] == [repr(e.record) for e in whole.ensembles]
        for a, b in zip(ensembles, whole.ensembles):
            for name in ('scale', 'wrist'):
                np.testing.assert_array_equal(a.mean[name], b.mean[name])


def test_the_beats_follow_the_true_beats_for_each_reference():
    rec = recording()
    onsets = rec.onset_indices
    for reference, lead in (('ecg_r', rec.pep * FS), ('bp_onset', 0 * rec.pep)):
        out = analyse_streams(FS, streams(rec), reference=reference)
        idx = np.array([b.onset_sample_index for b in out.beats])
        truth = onsets - np.round(lead).astype(int)
        tol = round(0.01 * FS)
        truth = truth[(truth >= idx.min() - tol) & (truth <= idx.max() + tol)]
        err = np.abs(idx[:, None] - truth[None, :]).min(axis=1)
        assert np.median(err) <= 0.005 * FS, reference  # 5 ms
        assert len(idx) == len(truth), reference


def test_auto_takes_ecg_then_bp_then_the_bcg():
    assert choose_reference(['ecg', 'bp', 'scale']) == ('ecg_r', 'ecg')
    assert choose_reference(['bp', 'wrist']) == ('bp_onset', 'bp')
    assert choose_reference(['scale', 'wrist']) == ('bcg_j', 'scale')
    assert choose_reference(['wrist']) == ('bcg_j', 'wrist')
    assert choose_reference(['scale', 'wrist'], 'bcg_j', 'wrist') == ('bcg_j', 'wrist')


@pytest.mark.parametrize(
    'args, match',
    [
        ((['ecg'],), 'no BCG to analyse'),
        ((['scale'], 'ecg_r'), 'needs the ecg stream'),
        ((['scale'], 'bcg_j', 'wrist'), 'reference_signal'),
        ((['scale', 'eeg'],), 'unknown measured stream'),
        ((['scale'], 'r_peak'), 'use one of'),
    ],
)
def test_impossible_choices_say_what_there_is(args, match):
    with pytest.raises(ParameterError, match=match):
        choose_reference(*args)


def test_a_gap_flags_its_beats_and_restarts_the_detector():
    rec = recording()
    s = streams(rec)
    pipe = MeasuredPipeline(FS, ('ecg', 'scale', 'wrist'), reference='ecg_r')
    cut, resume = int(15 * FS), int(17 * FS)
    beats = []
    for name in ('ecg', 'scale', 'wrist'):
        x = s[name]
        beats += pipe.add(name, 0, x[:cut]).beats
        beats += pipe.add(name, resume, x[resume:]).beats
    beats += pipe.finish().beats
    assert pipe.counts['ecg_gaps'] == pipe.counts['scale_gaps'] == 1
    touching = [
        b
        for b in beats
        if b.onset_sample_index < resume and b.onset_sample_index + b.duration * FS > cut
    ]
    assert touching and all(not b.valid and 'gap' in b.invalid_reason for b in touching)
    end = rec.n_samples - 4 * FS  # the filter's end edge left out
    after = [b for b in beats if resume + 4 * FS < b.onset_sample_index < end]
    assert len(after) >= 12 and sum(b.valid for b in after) >= 0.9 * len(after)


def test_bad_chunks_are_refused_clearly():
    pipe = MeasuredPipeline(FS, ('scale',))
    with pytest.raises(InputError, match='not one of'):
        pipe.add('ecg', 0, np.zeros(10))
    with pytest.raises(InputError, match='1-D'):
        pipe.add('scale', 0, np.zeros((2, 3)))
    with pytest.raises(ParameterError, match='> 0'):
        MeasuredPipeline(-1.0, ('scale',))


@pytest.mark.parametrize('reference', ['ecg_r', 'bp_onset'])
def test_movement_in_the_bcg_invalidates_ecg_and_bp_referenced_beats(reference):
    """Beats from the ECG or the BP whose BCG a movement burst spoils are invalid, the
    movement named; the others stay valid."""
    from bcg_nodes.core.measured_like import MOVEMENT

    rec = make_measured_like(60.0, FS, noise=MOVEMENT, rng=3)
    assert rec.movement
    out = analyse_streams(FS, streams(rec), reference=reference)
    hit, clear = [], []
    edge = 3.5 * FS
    for b in out.beats:
        lo, hi = b.onset_sample_index, b.onset_sample_index + round(b.duration * FS)
        if lo < edge or hi > rec.n_samples - edge:
            continue
        inside = any(lo < m.stop and m.start < hi for m in rec.movement)
        (hit if inside else clear).append(b)
    assert hit and all(not b.valid and 'movement' in b.invalid_reason for b in hit)
    assert sum(b.valid for b in clear) >= 0.8 * len(clear)


@pytest.mark.parametrize('reference', ['ecg_r', 'bcg_j'])
def test_memory_stays_flat_however_long_the_stream(reference):
    """Ten minutes streamed in 0.2 s chunks (a 40 s recording over and over, the indices
    going on): every stage together holds about the same samples at the end as after the
    first minute, and never more than ~40 s of the streams."""
    rec = recording()
    s = streams(rec)
    names = ('ecg', 'scale', 'wrist')
    pipe = MeasuredPipeline(FS, names, reference=reference)
    n, chunk, held = rec.n_samples, 100, []
    for lap in range(15):
        for first in range(0, n, chunk):
            for name in names:
                pipe.add(name, lap * n + first, s[name][first : first + chunk])
        held.append(pipe.buffered_samples)
    assert max(held) < 40 * FS * len(names), held
    assert max(held[2:]) <= 1.25 * max(held[:2]), held
