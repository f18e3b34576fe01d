"""The nodes' core stages without ROS: whatever the chunking, the offline core's output.

:class:`StreamAnalysis` (wave_analysis), :class:`AortaStage` (aorta) and
:class:`BodyStage` (body) fed a recorded BP stream in random chunks, interleaved at random,
with and without faults, against the one-call offline core (``analyse``, ``run_model``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import StreamAnalysis, WaveAnalyzer, analyse
from bcg_nodes.core.aorta import AortaParams, force_bcg
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.continuity import TimeBase
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.stages import AortaStage, BodyStage, finite_runs

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
FS = 500.0
N = 20_000  # 40 s
START_NS = 3_000_000_000  # stamp of sample 0


@pytest.fixture(scope='module')
def sim():
    seg = bm.read_stream(ROOT / 'bags' / 'representative', bm.PRESSURE_CHUNK).segments[0]
    p = {k: seg.signals[k][:N] for k in ('p0_inlet', 'p1_arch', 'p2_outlet')}
    return run_model(p['p0_inlet'], p['p1_arch'], p['p2_outlet'], FS)


def _streams(sim, lo=0, hi=N):
    return {
        'pressure': {'p0_inlet': sim.p0[lo:hi]},
        'limb': {
            'scale_displacement': sim.scale_displacement[lo:hi],
            'wrist_acceleration': sim.wrist_acceleration[lo:hi],
        },
        'force': {'force': sim.force[lo:hi]},
    }


def _feed(analysis, segments, rng, sizes=(1, 3, 50, 333, 2000), repeat=0.0):
    """Feed ``{stream: [(first index, arrays), ...]}`` in random chunks, the streams
    interleaved at random, each chunk stamped on one time base; sometimes a chunk again."""
    todo = {s: [(f, a, 0) for f, a in segs] for s, segs in segments.items()}
    beats = []
    while any(todo.values()):
        stream = str(rng.choice([s for s, t in todo.items() if t]))
        first, arrays, done = todo[stream][0]
        n = len(next(iter(arrays.values())))
        k = min(int(rng.choice(sizes)), n - done)
        i = first + done
        chunk = {name: x[done : done + k] for name, x in arrays.items()}
        stamp = TimeBase(START_NS, FS).stamp_ns(i)
        beats += analysis.add(stream, i, FS, stamp, chunk)
        if rng.random() < repeat:  # a repeated chunk changes nothing
            beats += analysis.add(stream, i, FS, stamp, chunk)
        if done + k == n:
            todo[stream].pop(0)
        else:
            todo[stream][0] = (first, arrays, done + k)
    for stream in segments:  # the end-of-stream markers
        empty = {name: np.empty(0) for name in segments[stream][0][1]}
        beats += analysis.add(stream, N, FS, TimeBase(START_NS, FS).stamp_ns(N), empty)
    return beats


def test_stream_analysis_in_any_chunks_equals_one_call(sim):
    records, spans = analyse(FS, sim.p0, sim.scale_displacement, sim.wrist_acceleration, sim.force)
    assert spans == [] and len(records) > 40 and all(r.valid for r in records[3:])
    # analyse() is the same object's one call: the analyzer fed whole arrays
    direct = WaveAnalyzer(FS)
    direct.add_limb(0, sim.scale_displacement, sim.wrist_acceleration)
    direct.add_force(0, sim.force)
    assert direct.add_pressure(0, sim.p0) + direct.flush() == records
    rng = np.random.default_rng(2)
    for batch_s in (0.0, 0.1, 1.5):
        analysis = StreamAnalysis(batch_s)
        segments = {s: [(0, a)] for s, a in _streams(sim).items()}
        beats = _feed(analysis, segments, rng, repeat=0.3)
        assert [b.record for b in beats] == records, batch_s
        for b in beats:  # stamped at the onset, on the pressure stream's clock
            assert b.stamp_ns == START_NS + round(b.record.onset_time * 1e9)
        c = analysis.counts
        assert c['beats'] == len(records) and c['ends_of_stream'] == 1
        assert c['pressure_samples'] == c['limb_samples'] == c['force_samples'] == N
        assert c['pressure_repeats'] + c['limb_repeats'] + c['force_repeats'] > 5
        assert not any(k.endswith(('_gaps', '_restarts')) for k in c)


def test_stream_analysis_with_gaps_equals_one_call_per_segment(sim):
    """Gaps in the pressure and the limb stream: the beats and spans of the same object fed
    one call per contiguous segment."""
    cuts = {'pressure': [(0, 9000), (9400, N)], 'limb': [(0, 4000), (4300, N)]}
    cuts['force'] = [(0, N)]

    def segments():
        return {
            s: [(lo, _streams(sim, lo, hi)[s]) for lo, hi in parts] for s, parts in cuts.items()
        }

    whole = StreamAnalysis(keep_spans=True)
    want = []
    for stream, parts in segments().items():
        for first, arrays in parts:
            want += whole.add(stream, first, FS, TimeBase(START_NS, FS).stamp_ns(first), arrays)
    want += whole.finish()
    assert [s.reason for s in whole.spans] == ['gap in the pressure stream']
    assert any(
        'gap in the scale_displacement stream at samples 4000-4300' in b.record.invalid_reason
        for b in want
    )
    assert any(
        'settling after the gap at samples 4000-4300' in b.record.invalid_reason for b in want
    )
    for seed in (3, 4):
        analysis = StreamAnalysis(0.1, keep_spans=True)
        got = _feed(analysis, segments(), np.random.default_rng(seed))
        assert got == want
        assert analysis.spans == whole.spans and analysis.counts['flagged_spans'] == 1
        assert analysis.counts['pressure_gaps'] == analysis.counts['limb_gaps'] == 1
        assert analysis.counts['limb_missing_samples'] == 300


def test_stream_analysis_restart_and_rate_change_keep_true_stamps(sim):
    """Beats finished at a rate change or a restart of the pressure stream are stamped on the
    time base their samples came with; after the change the onset times stay true."""
    half = N // 2
    analysis = StreamAnalysis(0.1)
    base = TimeBase(START_NS, FS)
    beats = []
    for stream, arrays in _streams(sim, 0, half).items():
        for i in range(0, half, 50):
            chunk = {k: v[i : i + 50] for k, v in arrays.items()}
            beats += analysis.add(stream, i, FS, base.stamp_ns(i), chunk)
    # the pressure source starts again (index 0, 100 s later), the BCG streams follow
    later = TimeBase(START_NS + 100 * 10**9, FS)
    n_before = len(beats)
    for stream, arrays in _streams(sim, 0, half).items():
        for i in range(0, half, 50):
            chunk = {k: v[i : i + 50] for k, v in arrays.items()}
            beats += analysis.add(stream, i, FS, later.stamp_ns(i), chunk)
    beats += analysis.finish()
    c = analysis.counts
    assert c['pressure_restarts'] == c['limb_restarts'] == c['force_restarts'] == 1
    old = [b for b in beats if b.stamp_ns < later.origin_ns]
    new = [b for b in beats if b.stamp_ns >= later.origin_ns]
    assert len(old) > n_before and len(new) > 10  # the old stream's last beats finished
    for b in old:
        assert b.stamp_ns == base.stamp_ns(0) + round(b.record.onset_time * 1e9)
    for b in new:
        assert b.stamp_ns == later.stamp_ns(0) + round(b.record.onset_time * 1e9)
    assert [b.record.onset_sample_index for b in new] == [
        b.record.onset_sample_index for b in old[: len(new)]
    ]


def test_aorta_stage_is_eq_1_chunk_by_chunk(sim):
    rng = np.random.default_rng(5)
    p = {'p0_inlet': sim.p0.copy(), 'p1_arch': sim.p1, 'p2_outlet': sim.p2}
    p['p0_inlet'][3000:3010] = np.nan
    stage = AortaStage(AortaParams())
    base = TimeBase(START_NS, FS)
    out, i = [], 0
    while i < N:
        k = int(rng.choice([1, 7, 50, 500]))
        chunk = {name: x[i : i + k] for name, x in p.items()}
        out += stage.process(i, FS, base.stamp_ns(i), chunk)
        out += stage.process(i, FS, base.stamp_ns(i), chunk)  # a repeat: dropped
        i += k
    [end] = stage.process(N, FS, base.stamp_ns(N), {name: np.empty(0) for name in p})
    assert end.n == 0 and end.first == N
    force = np.concatenate([c.arrays['force'] for c in out])
    good = np.r_[0:3000, 3010:N]
    np.testing.assert_array_equal(force, force_bcg(sim.p0, sim.p1, sim.p2)[good])
    np.testing.assert_array_equal(force, sim.force[good])  # the offline model's, bit for bit
    for c in out:
        np.testing.assert_array_equal(
            c.arrays['force'], c.arrays['ascending'] + c.arrays['descending']
        )
        assert c.stamp_ns == base.stamp_ns(c.first) and c.rate == FS
    assert stage.counts['skipped_samples'] == 10 and stage.counts['force_samples'] == N - 10
    assert stage.counts['pressure_repeated_samples'] == N
    assert finite_runs(p['p0_inlet'][2990:3020], sim.p1[2990:3020]) == [(0, 10), (20, 30)]


def test_body_stage_is_the_offline_filter_chunk_by_chunk(sim):
    """Any chunking: the offline filter's output; a gap restarts it at rest (the offline
    filter started after the gap); every output chunk stamped at its first sample."""
    rng = np.random.default_rng(6)
    stage = BodyStage(BodyParams())
    base = TimeBase(START_NS, FS)
    out, i = [], 0
    while i < N:
        k = int(rng.choice([1, 4, 5, 64, 700]))
        k = min(k, next(e for e in (6000, 6500, N) if e > i) - i)  # cut at the gap's edges
        if 6000 <= i < 6500:  # lost
            i += k
            continue
        out += stage.process(i, FS, base.stamp_ns(i), sim.force[i : i + k])
        i += k
    out += stage.process(N, FS, base.stamp_ns(N), np.empty(0))
    assert out[-1].n == 0 and out[-1].first == N
    limb = out[:-1]
    for c in limb:
        assert c.stamp_ns == base.stamp_ns(c.first)
    first = np.concatenate([c.arrays['scale_displacement'] for c in limb if c.first < 6500])
    second = np.concatenate([c.arrays['scale_displacement'] for c in limb if c.first >= 6500])
    before = run_model(sim.p0[:6000], sim.p1[:6000], sim.p2[:6000], FS)
    fresh = run_model(sim.p0[6500:], sim.p1[6500:], sim.p2[6500:], FS)
    scale = np.max(np.abs(sim.scale_displacement))
    np.testing.assert_allclose(first, before.scale_displacement, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(second, fresh.scale_displacement, rtol=0, atol=1e-12 * scale)
    assert stage.counts['force_gaps'] == 1 and stage.counts['limb_samples'] == N - 500
    # a chunk with non-finite force is rejected, said so, and the filter goes on
    said = []
    stage = BodyStage(BodyParams(), report=said.append)
    assert stage.process(0, FS, START_NS, np.r_[1.0, np.nan]) == []
    assert stage.counts['rejected_chunks'] == 1 and 'chunk at 0 rejected' in said[0]
