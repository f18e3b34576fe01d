"""Tests of the discretisation (bcg_nodes.core.discretisation) and the streaming filter
(bcg_nodes.core.streaming)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import scipy.linalg

from bcg_nodes.core.body import BodyParams, dc_gain, frequency_response, state_space
from bcg_nodes.core.discretisation import EQUALISER_TAPS, LATENCY, discretise
from bcg_nodes.core.streaming import StreamingBodyFilter, StreamOutput, simulate

pytestmark = pytest.mark.unit

P = BodyParams()
NAMES = ('x5', 'x2', 'a2')
RATES = (100.0, 1000.0, 10000.0)


def bcg_force(t: np.ndarray) -> np.ndarray:
    """A smooth BCG-like force (N): I, J, K waves repeating at 72 beats/min."""
    tb = np.mod(t, 1 / 1.2)

    def g(c: float, w: float) -> np.ndarray:
        return np.exp(-0.5 * ((tb - c) / w) ** 2)

    return -1.0 * g(0.08, 0.02) + 1.5 * g(0.15, 0.025) - 0.8 * g(0.25, 0.03)


def joined(*outs: StreamOutput, name: str) -> np.ndarray:
    return np.concatenate([getattr(o, name) for o in outs])


def stream(filt: StreamingBodyFilter, u: np.ndarray, cuts: list[int]) -> list[StreamOutput]:
    outs, start = [], 0
    for size in cuts:
        outs.append(filt.process(u[start : start + size]))
        start += size
    assert start == u.size
    outs.append(filt.flush())
    return outs


# -- discretisation accuracy ----------------------------------------------------------------


def response_errors(fs: float, top: float) -> tuple[np.ndarray, np.ndarray]:
    """Worst magnitude (fraction) and phase (deg) error per output on (0, top*fs]."""
    f = np.linspace(top * fs / 3000, top * fs, 3000)
    ratio = discretise(P, fs).frequency_response(f) / frequency_response(P, f)
    return np.abs(np.abs(ratio) - 1).max(axis=1), np.abs(np.angle(ratio, deg=True)).max(axis=1)


@pytest.mark.parametrize('fs', RATES)
def test_frequency_response_within_1_percent_2_degrees_to_quarter_fs(fs: float) -> None:
    mag, phase = response_errors(fs, 0.25)
    assert np.all(mag < 0.01), dict(zip(NAMES, mag))
    assert np.all(phase < 2.0), dict(zip(NAMES, phase))
    # the bounds measured in the module docstring (0.22 %, 0.07 deg)
    assert mag.max() < 0.0025 and phase.max() < 0.08


@pytest.mark.parametrize('fs', RATES)
def test_frequency_response_bound_above_quarter_fs_as_documented(fs: float) -> None:
    mag, phase = response_errors(fs, 0.30)
    assert mag.max() < 0.02 and phase.max() < 0.25


@pytest.mark.parametrize('fs', [150.0, 441.0, 2000.0, 4800.0])
def test_frequency_response_at_other_rates(fs: float) -> None:
    mag, phase = response_errors(fs, 0.25)
    assert mag.max() < 0.01 and phase.max() < 2.0


def test_discrete_dc_gain_is_exact() -> None:
    for fs in RATES:
        h0 = discretise(P, fs).frequency_response(0.0)
        np.testing.assert_allclose(h0[:2].real, dc_gain(P)[:2], rtol=1e-9)
        assert abs(h0[2]) < 1e-12


def test_equaliser_is_symmetric_with_unit_dc_gain() -> None:
    assert EQUALISER_TAPS.size == 2 * (LATENCY - 1) + 1
    np.testing.assert_array_equal(EQUALISER_TAPS, EQUALISER_TAPS[::-1])
    assert EQUALISER_TAPS.sum() == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize('f0', [3.0, 60.0, 240.0])
def test_streamed_sinusoid_matches_the_discrete_and_continuous_response(f0: float) -> None:
    fs = 1000.0
    n = np.arange(30000)
    out = simulate(np.cos(2 * np.pi * f0 * n / fs), fs)
    hd = discretise(P, fs).frequency_response(f0)
    hc = frequency_response(P, f0)
    keep = slice(25000, 29990)  # transient gone (> 40 time constants), flush tail excluded
    phasor = np.exp(2j * np.pi * f0 * n[keep] / fs)
    for k, name in enumerate(NAMES):
        y = getattr(out, name)[keep]
        ref = (hd[k] * phasor).real
        # (x5 at 240 Hz is 2600x below its DC gain, a cancelling sum of modal terms:
        # rounding there is ~1e-18 m/N, 3e-9 relative)
        assert np.abs(y - ref).max() < 1e-7 * np.abs(ref).max()
        cont = (hc[k] * phasor).real
        assert np.abs(y - cont).max() < 0.01 * np.abs(hc[k])


# -- time-domain behaviour ------------------------------------------------------------------


def test_step_response_settles_to_one_over_k5() -> None:
    fs = 1000.0
    out = simulate(np.ones(int(20 * fs)), fs)
    assert np.abs(out.x5[-500:] / (1.0 / P.k5) - 1).max() < 1e-9
    assert np.abs(out.x2[-500:] / dc_gain(P)[1] - 1).max() < 1e-9
    assert np.abs(out.a2[-500:]).max() < 1e-9 * np.abs(out.a2).max()
    assert out.x5[:100].max() > 0  # a headward push moves the scale headward


def test_undriven_filter_decays_and_follows_the_exact_free_response() -> None:
    fs = 500.0
    z0 = np.r_[1e-4 * np.array([1.0, -2.0, 0.5, 3.0, -1.0]), 1e-3 * np.arange(5)]
    filt = StreamingBodyFilter(fs, state=z0, displacements=True)
    np.testing.assert_allclose(filt.state, z0, rtol=1e-10, atol=1e-12 * np.abs(z0).max())
    out = stream(filt, np.zeros(int(15 * fs)), [int(15 * fs)])
    x = np.concatenate([o.x for o in out])
    a = state_space(P).A
    for k in (0, 10, 333, 2000):  # output k is at t = (k + 1)/fs after the initial state
        z = scipy.linalg.expm(a * (k + 1) / fs) @ z0
        np.testing.assert_allclose(x[k], z[:5], rtol=1e-8, atol=1e-12 * np.abs(z0).max())
    assert np.abs(x[-10:]).max() < 1e-9 * np.abs(z0[:5]).max()
    assert np.linalg.norm(filt.state) < 1e-9 * np.linalg.norm(z0)


def test_state_is_physical_and_matches_the_emitted_outputs() -> None:
    fs = 1000.0
    filt = StreamingBodyFilter(fs, displacements=True)
    out = filt.process(bcg_force(np.arange(3000) / fs))
    z = filt.state
    np.testing.assert_allclose(z[:5], out.x[-1], rtol=1e-12)
    np.testing.assert_allclose(z[[4, 1]], [out.x5[-1], out.x2[-1]], rtol=1e-12)
    # the wrist acceleration is the model's acceleration of that state (no feedthrough)
    np.testing.assert_allclose(state_space(P).C[2] @ z, out.a2[-1], rtol=1e-9)


# -- streaming: chunking, latency, flush ------------------------------------------------------


def random_cuts(rng: np.random.Generator, total: int) -> list[int]:
    """Random chunk sizes summing to ``total``: many 0s and 1s, short and long chunks."""
    cuts: list[int] = [1, 0, 1]
    while sum(cuts) < total:
        kind = rng.integers(4)
        size = [0, 1, int(rng.integers(2, 40)), int(rng.integers(40, 1500))][kind]
        cuts.append(min(size, total - sum(cuts)))
    order = rng.permutation(len(cuts))
    return [cuts[i] for i in order]


@pytest.mark.parametrize('fs', [100.0, 1000.0, 10000.0])
def test_random_chunking_equals_one_shot(fs: float) -> None:
    rng = np.random.default_rng(int(fs))
    u = bcg_force(np.arange(6000) / fs) + 0.1 * rng.standard_normal(6000)
    ref = simulate(u, fs, displacements=True)
    for _ in range(15):
        cuts = random_cuts(rng, u.size)
        assert 0 in cuts and 1 in cuts
        outs = stream(StreamingBodyFilter(fs, displacements=True), u, cuts)
        for name in NAMES:
            y, r = joined(*outs, name=name), getattr(ref, name)
            assert y.size == u.size
            assert np.abs(y - r).max() <= 1e-12 * np.abs(r).max(), name
        x = np.concatenate([o.x for o in outs])
        assert np.abs(x - ref.x).max() <= 1e-12 * np.abs(ref.x).max()


def test_long_one_shot_equals_small_chunks() -> None:
    """Crosses the internal 8192-sample blocks (lfilter) against 50-sample chunks (scan)."""
    fs = 1000.0
    u = bcg_force(np.arange(20000) / fs) + 0.05 * np.random.default_rng(7).standard_normal(20000)
    ref = simulate(u, fs)
    outs = stream(StreamingBodyFilter(fs), u, [50] * 400)
    for name in NAMES:
        y, r = joined(*outs, name=name), getattr(ref, name)
        assert np.abs(y - r).max() <= 1e-12 * np.abs(r).max(), name


def test_sample_by_sample_latency_and_flush() -> None:
    fs = 1000.0
    u = bcg_force(np.arange(50) / fs)
    filt = StreamingBodyFilter(fs)
    sizes = [len(filt.process(u[i : i + 1])) for i in range(u.size)]
    assert sizes == [0] * LATENCY + [1] * (u.size - LATENCY)
    assert filt.pending == LATENCY
    assert len(filt.process(np.zeros(0))) == 0
    tail = filt.flush()
    assert len(tail) == LATENCY and tail.start == u.size - LATENCY
    assert filt.pending == 0 and len(filt.flush()) == 0


def test_flush_then_continue_has_no_spike() -> None:
    fs = 1000.0
    u = bcg_force(np.arange(4000) / fs)
    filt = StreamingBodyFilter(fs)
    outs = [filt.process(u[:2345]), filt.flush(), filt.process(u[2345:]), filt.flush()]
    ref = simulate(u, fs)
    for name in NAMES:
        y, r = joined(*outs, name=name), getattr(ref, name)
        # only the 4 extrapolated samples before the flush differ, slightly
        assert np.abs(y - r).max() < 2e-3 * np.abs(r).max()
        assert np.abs(y - r)[:2340].max() == 0.0


def test_reset_restarts_the_stream() -> None:
    fs = 1000.0
    u = bcg_force(np.arange(2000) / fs)
    filt = StreamingBodyFilter(fs)
    filt.process(u[:777])
    filt.reset()
    np.testing.assert_array_equal(joined(*stream(filt, u, [2000]), name='a2'), simulate(u, fs).a2)


def test_memory_is_flat_for_long_streams() -> None:
    rng = np.random.default_rng(3)
    filt = StreamingBodyFilter(1000.0)
    chunk = rng.standard_normal(50)
    for _ in range(200):
        filt.process(chunk)
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        for _ in range(4000):  # 200 s of signal
            filt.process(chunk)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown < 50_000


# -- mid-stream changes ---------------------------------------------------------------------


def change_metrics(y: np.ndarray, k: int, width: int, skip: int) -> tuple[float, float]:
    """Largest |first| and |second| difference within [k-3, k+width) over the largest
    elsewhere (after the start-up ``skip``)."""
    d1, d2 = np.abs(np.diff(y)), np.abs(np.diff(y, 2))
    lo, hi = k - 3, k + width
    o1 = np.r_[d1[skip:lo], d1[hi:-10]].max()
    o2 = np.r_[d2[skip:lo], d2[hi:-10]].max()
    return d1[lo:hi].max() / o1, d2[lo:hi].max() / o2


CHANGES = [
    dict(k12=0.8),
    dict(m2=1.2),
    dict(c14=1.2, k5=1.2),
    dict(k12=0.5, m2=1.5, c14=2.0, c5=0.7),
]


@pytest.mark.parametrize('fs', RATES)
@pytest.mark.parametrize('change', CHANGES)
def test_parameter_change_mid_stream_has_no_spike(fs: float, change: dict) -> None:
    new = P.replace(**{k: getattr(P, k) * v for k, v in change.items()})
    u = bcg_force(np.arange(int(5 * fs)) / fs)
    for switch_s in (3.2, 4.05):  # mid-beat and in the quiet part of a beat
        n = int(switch_s * fs)
        filt = StreamingBodyFilter(fs)
        before = filt.process(u[:n])
        z = filt.state
        filt.set_params(new)
        np.testing.assert_allclose(filt.state, z, rtol=1e-9, atol=1e-15)
        assert filt.params == new and filt.in_transition
        outs = [before, filt.process(u[n:]), filt.flush()]
        assert not filt.in_transition
        for name in NAMES:
            y = joined(*outs, name=name)
            r1, r2 = change_metrics(y, len(before), int(0.06 * fs) + 3, int(1.5 * fs))
            assert r1 < 1.0 and r2 < 1.0, (name, switch_s, r1, r2)


def test_instant_parameter_switch_is_a_physical_acceleration_step() -> None:
    """transition=0 carries the state only; the wrist acceleration then steps (a kink the
    no-spike metric above detects), which is why the default crossfades."""
    fs = 10000.0
    new = P.replace(k12=0.8 * P.k12)
    u = bcg_force(np.arange(int(5 * fs)) / fs)
    n = int(3.2 * fs)
    filt = StreamingBodyFilter(fs, transition=0.0)
    before = filt.process(u[:n])
    filt.set_params(new)
    assert not filt.in_transition
    outs = [before, filt.process(u[n:]), filt.flush()]
    _, r2 = change_metrics(joined(*outs, name='a2'), len(before), 10, int(1.5 * fs))
    assert r2 > 5.0
    # after its crossfade the default policy gives exactly this trajectory
    smooth = StreamingBodyFilter(fs)
    outs_s = [smooth.process(u[:n])]
    smooth.set_params(new)
    outs_s += [smooth.process(u[n:]), smooth.flush()]
    after = slice(n + int(0.06 * fs), None)
    for name in NAMES:
        a, b = joined(*outs, name=name)[after], joined(*outs_s, name=name)[after]
        assert np.abs(a - b).max() <= 1e-9 * np.abs(a).max()


def test_repeated_parameter_changes_during_a_crossfade() -> None:
    fs = 1000.0
    u = bcg_force(np.arange(6000) / fs)
    filt = StreamingBodyFilter(fs)
    outs = [filt.process(u[:3000])]
    for i, scale in enumerate((0.8, 1.3, 0.9)):
        filt.set_params(P.replace(k12=scale * P.k12, m2=(1 + 0.1 * i) * P.m2))
        outs.append(filt.process(u[3000 + 10 * i : 3010 + 10 * i]))
    assert filt.in_transition
    outs += [filt.process(u[3030:]), filt.flush()]
    assert not filt.in_transition
    for name in NAMES:
        r1, r2 = change_metrics(joined(*outs, name=name), 3000 - LATENCY, 90, 1500)
        assert r1 < 1.0 and r2 < 1.0, name


@pytest.mark.parametrize(
    'fs1, fs2', [(1000.0, 250.0), (1000.0, 10000.0), (100.0, 1000.0), (10000.0, 100.0)]
)
def test_sample_rate_change_mid_stream_is_continuous_and_accurate(fs1: float, fs2: float) -> None:
    fref, t_end, t_switch = 10000.0, 7.0, 4.2
    ref = simulate(bcg_force(np.arange(int(t_end * fref)) / fref), fref)
    t1 = np.arange(int(round(t_switch * fs1)) + 1) / fs1  # last old sample at t_switch
    t2 = t_switch + np.arange(1, int((t_end - t_switch - 0.1) * fs2) + 1) / fs2
    filt = StreamingBodyFilter(fs1)
    first = filt.process(bcg_force(t1))
    tail = filt.set_sample_rate(fs2)
    assert len(first) + len(tail) == t1.size and tail.fs == fs1
    assert filt.fs == fs2
    second = [filt.process(bcg_force(t2)), filt.flush()]
    assert second[0].fs == fs2 and second[0].start == 0
    for name in NAMES:
        y1, y2 = joined(first, tail, name=name), joined(*second, name=name)
        r = getattr(ref, name)
        scale = np.abs(r[int(2 * fref) :]).max()
        i1, i2 = np.round(t1 * fref).astype(int), np.round(t2 * fref).astype(int)
        skip = int(2 * fs1)
        assert np.abs(y1 - r[i1])[skip:].max() < 5e-3 * scale, name
        assert np.abs(y2 - r[i2]).max() < 5e-3 * scale, name
        jump = abs(y2[0] - y1[-1])
        assert jump <= np.abs(np.diff(y2[5:])).max(), name


def test_state_carried_across_sample_rate_change() -> None:
    filt = StreamingBodyFilter(1000.0)
    filt.process(bcg_force(np.arange(1234) / 1000.0))
    filt.flush()
    z = filt.state
    assert len(filt.set_sample_rate(400.0)) == 0
    np.testing.assert_allclose(filt.state, z, rtol=1e-9, atol=1e-15)


# -- input validation -----------------------------------------------------------------------


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_rejected_with_its_index(bad: float) -> None:
    fs = 1000.0
    u = bcg_force(np.arange(3000) / fs)
    filt = StreamingBodyFilter(fs)
    a = filt.process(u[:1000])
    chunk = u[1000:2000].copy()
    chunk[234] = bad
    with pytest.raises(ValueError, match=r'force sample 1234 of the stream \(index 234'):
        filt.process(chunk)
    # nothing was consumed: continuing with the good data gives the one-shot result
    outs = [a, filt.process(u[1000:]), filt.flush()]
    np.testing.assert_array_equal(joined(*outs, name='x5'), simulate(u, fs).x5)


def test_bad_chunks_and_settings_are_rejected() -> None:
    filt = StreamingBodyFilter(1000.0)
    with pytest.raises(ValueError, match='1-D'):
        filt.process(np.zeros((10, 2)))
    with pytest.raises(ValueError, match='1-D'):
        filt.process(3.0)
    with pytest.raises(ValueError, match='complex'):
        filt.process(np.zeros(5, dtype=complex))
    for fs in (0.0, -1000.0, np.nan, np.inf, 'fast'):
        with pytest.raises(ValueError, match='fs = '):
            StreamingBodyFilter(fs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='fs = '):
        filt.set_sample_rate(-5.0)
    with pytest.raises(ValueError, match='transition'):
        StreamingBodyFilter(1000.0, transition=-1.0)
    with pytest.raises(ValueError, match='state must be 10'):
        StreamingBodyFilter(1000.0, state=np.zeros(5))
    with pytest.raises(TypeError, match='BodyParams'):
        filt.set_params({'m1': 3.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r'BodyParams\.m2 = -8\.0'):
        filt.set_params(P.replace(m2=-8.0))
