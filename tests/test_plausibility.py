"""Physically impossible samples (issue 14, item 4): one absurd value must not poison the rest.

A run of impossible pressure (outside -50..500 mmHg, any magnitude, or inf) is a counted,
flagged gap wherever samples enter the model: the beats after it are analysed as for the
same record with the run made NaN (the non-finite class), no limb value exceeds a physical
bound, and the span is flagged with a reason; offline (the core stages + analysis, and
``bag_features``) and in the graph.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from msgsamples import assert_same_beat

import bcg_msgs_py as bm
from bcg_nodes.bags import bag_features, write_pressure
from bcg_nodes.core import bp_import
from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.core.arteries import ArterialTree
from bcg_nodes.core.beat_shape import generate_p0
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.plausibility import FORCE_LIMIT_N, PRESSURE_RANGE_PA, possible_runs
from bcg_nodes.core.propagation import PressurePropagator
from bcg_nodes.core.stages import AortaStage, BodyStage
from bcg_nodes.core.units import PA_PER_MMHG, mmhg_to_pa, pa_to_mmhg
from bcg_nodes.topics import PRESSURE

DURATION = 24.0
AT_S = 10.0
SETTLE_S = 3.0  # analysis.WaveAnalyzer's default settle_s
LIMB_BOUND_M = 1.0
MAGNITUDES_MMHG = [1e3, 1e6, 1e30, 1e300, -1e300, np.inf]


@functools.cache
def _record(fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = generate_p0(fs, DURATION, heart_rate_bpm=72, sbp=mmhg_to_pa(120), dbp=mmhg_to_pa(70), rng=3)
    p0 = np.array(g.p0, float)
    p1, p2 = PressurePropagator(fs, ArterialTree()).process(p0)
    return p0, np.asarray(p1), np.asarray(p2)


def _with_run(fs: float, n: int, value_mmhg: float) -> list[np.ndarray]:
    out = [p.copy() for p in _record(fs)]
    at = round(AT_S * fs)
    for p in out:
        p[at : at + n] = value_mmhg * PA_PER_MMHG
    return out


def _features(tmp_path, name: str, p: list[np.ndarray], fs: float):
    path = tmp_path / name
    with bm.BagWriter(path) as writer:
        write_pressure(writer, *p, fs)
    return bag_features(path)


def _limb(p: list[np.ndarray], fs: float) -> np.ndarray:
    """The graph's stages on the record in 50-sample chunks: every limb sample out."""
    aorta, body = AortaStage(AortaParams()), BodyStage(BodyParams())
    out = []
    for i in range(0, len(p[0]), 50):
        chunk = {k: a[i : i + 50] for k, a in zip(('p0_inlet', 'p1_arch', 'p2_outlet'), p)}
        for f in aorta.process(i, fs, 0, chunk):
            assert np.all(np.abs(f.arrays['force']) < FORCE_LIMIT_N)
            out += [c.arrays for c in body.process(f.first, fs, 0, f.arrays['force'])]
    out += [c.arrays for c in body.process(len(p[0]), fs, 0, np.empty(0)) if c.n]
    return np.concatenate([np.r_[a['scale_displacement'], a['wrist_displacement']] for a in out])


@pytest.mark.unit
@pytest.mark.parametrize('fs', [125.0, 500.0, 1000.0])
@pytest.mark.parametrize('run_s', [0.0, 0.040])  # one sample; a 40 ms run
@pytest.mark.parametrize('value', MAGNITUDES_MMHG)
def test_an_impossible_run_is_a_flagged_gap_and_the_beats_after_it_are_normal(
    tmp_path, fs, run_s, value
):
    n = max(1, round(run_s * fs))
    feats = _features(tmp_path, 'bad', _with_run(fs, n, value), fs)
    ref = _features(tmp_path, 'nan', _with_run(fs, n, np.nan), fs)
    # the same beats as for the run made NaN (a counted gap), bit for bit but the reason
    assert len(feats.records) == len(ref.records) >= 0.9 * DURATION * 72 / 60 - 5
    for got, want in zip(feats.records, ref.records):
        assert got == want
    at = round(AT_S * fs)
    after = [r for r in feats.records if r.onset_time > AT_S + run_s + SETTLE_S]
    assert len(after) >= (DURATION - AT_S - SETTLE_S - 2) * 72 / 60
    assert all(r.valid for r in after), [r.invalid_reason for r in after if not r.valid]
    # the span is flagged with a reason
    reason = 'non-finite' if np.isinf(value) else 'physically impossible'
    spans = [s for s in feats.spans if s.start <= at < s.stop]
    assert spans and reason in spans[0].reason and spans[0].stop - spans[0].start == n
    # no beat overlapping the run is valid
    for r in feats.records:
        if r.onset_time <= AT_S + run_s and r.onset_time + r.duration >= AT_S:
            assert not r.valid
    limb = _limb(_with_run(fs, n, value), fs)
    assert np.all(np.abs(limb) < LIMB_BOUND_M)


@pytest.mark.unit
def test_beats_after_an_impossible_run_equal_those_after_a_real_gap(tmp_path):
    """The span replaced by a gap in the indices (the detector then learns again): the beats
    from the one after learning on are the same to 1e-6."""
    fs, n = 500.0, 20
    feats = _features(tmp_path, 'bad', _with_run(fs, n, 1e300), fs)
    at = round(AT_S * fs)
    path = tmp_path / 'gap'
    p = _record(fs)
    with bm.BagWriter(path) as writer:
        signals = dict(zip(('p0_inlet', 'p1_arch', 'p2_outlet'), p))
        for lo, hi in ((0, at), (at + n, len(p[0]))):
            bm.write_stream(
                writer,
                PRESSURE,
                bm.PRESSURE_CHUNK,
                sample_rate=fs,
                signals={k: v[lo:hi] for k, v in signals.items()},
                chunk_size=50,
                start_ns=round(lo / fs * 1e9),
                first_sample_index=lo,
            )
    gap = bag_features(path)
    assert gap.stream.gaps
    late = AT_S + 2 * SETTLE_S + 1.0
    want = {r.onset_sample_index: r for r in gap.records if r.onset_time > late}
    got = {r.onset_sample_index: r for r in feats.records if r.onset_time > late}
    common = sorted(set(want) & set(got))
    assert len(common) >= len(want) - 1 >= 6
    for i in common:
        a, b = bm.to_message(bm.BEAT_FEATURES, got[i]), want[i]
        assert got[i].valid and b.valid
        assert_same_beat(a, b, tol=1e-6, skip=('beat_index',))  # numbered on over a gap


@pytest.mark.unit
def test_possible_runs_and_the_bounds():
    lo, hi = PRESSURE_RANGE_PA
    assert pa_to_mmhg(lo) == pytest.approx(-50) and pa_to_mmhg(hi) == pytest.approx(500)
    x = np.full(10, 1e4)
    x[[2, 5, 6]] = [1e300, np.nan, -1e300]
    assert possible_runs(x) == [(0, 2), (3, 5), (7, 10)]
    assert possible_runs(np.full(4, 1e4)) == [(0, 4)] and possible_runs(np.empty(0)) == []


@pytest.mark.unit
@pytest.mark.parametrize('value', [1e3, 1e300, -1e300])
def test_import_makes_impossible_samples_missing_before_the_tree(value):
    fs = 250.0
    p0 = pa_to_mmhg(_record(500.0)[0][::2])
    p0[2500:2510] = value
    rec = bp_import.from_arrays([p0], fs, 'mmHg')
    assert any(
        f.reason == 'impossible_pressure' and f.start == 2500 and f.stop >= 2510 for f in rec.flags
    )
    for p in (rec.p0, rec.p1, rec.p2):  # the tree's propagation never saw the value
        assert np.all(np.abs(pa_to_mmhg(p)) < 500)


@pytest.mark.unit
def test_body_stage_rejects_impossible_force_and_restarts_after_it():
    said: list[str] = []
    stage = BodyStage(BodyParams(), report=said.append)
    fs, f = 500.0, np.full(100, 1.0)
    out = stage.process(0, fs, 0, f)
    out += stage.process(100, fs, 0, np.r_[f[:50], 1e20, f[:49]])
    out += stage.process(200, fs, 0, f)
    out += stage.process(300, fs, 0, np.empty(0))
    assert stage.counts['rejected_chunks'] == 1 and 'physically possible' in said[0]
    firsts = [(c.first, c.n) for c in out if c.n]
    covered = sorted(i for first, k in firsts for i in range(first, first + k))
    assert covered == [*range(0, 100), *range(200, 300)]  # the rejected chunk is a gap


@pytest.mark.ros
def test_in_the_graph_an_impossible_run_is_a_flagged_gap(tmp_path):
    from bcg_nodes.harness import Graph
    from bcg_nodes.topics import BEATS, LIMB

    fs, n = 500.0, 20
    p = _with_run(fs, n, 1e300)
    offline = _features(tmp_path, 'bad', p, fs)
    with Graph(nodes=('aorta', 'body', 'wave_analysis')) as g:
        g.feed(*p, fs)
        result = g.run(timeout=60)
        assert g.nodes['aorta'].counters['impossible_samples'] == n
        assert g.nodes['wave_analysis'].counters['flagged_spans'] >= 1
    limb = result.chunks(LIMB)
    assert limb.gaps == [(round(AT_S * fs), n)]
    for seg in limb.segments:
        assert np.all(np.abs(seg.signals['scale_displacement']) < LIMB_BOUND_M)
        assert np.all(np.abs(seg.signals['wrist_displacement']) < LIMB_BOUND_M)
    beats = result.messages[BEATS]
    assert len(beats) == len(offline.records)
    for msg, rec in zip(beats, offline.records):
        assert_same_beat(msg, rec, tol=1e-9)


@pytest.mark.cli
def test_bcg_simulate_bp_refuses_impossible_pressure_in_one_line(tmp_path):
    """The whole-array chain (eq. 1 on arrays) refuses impossible samples as it refuses NaN:
    exit 1, one line naming the sample; ``bcg features`` on the same bag analyses around it."""
    from helpers import bcg

    fs = 500.0
    path = tmp_path / 'bad'
    with bm.BagWriter(path) as writer:
        write_pressure(writer, *_with_run(fs, 20, 1e300), fs)
    run = bcg('simulate', '--bp', path, '--out', tmp_path / 'sim', '--png', '')
    assert run.returncode == 1, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and 'physically possible' in lines[0] and 'index 5000' in lines[0]
    run = bcg('features', path, '--json')
    assert run.returncode == 0, run.stderr
    assert 'physically impossible' in run.stdout
