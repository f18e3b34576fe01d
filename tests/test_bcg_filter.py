"""The measured-BCG band-pass: zero phase (no wave moves), respiration and offset removed,
chunk-invariant bit for bit, non-finite samples and edges flagged."""

from __future__ import annotations

import numpy as np
import pytest

from bcg_nodes.core.bcg_filter import ACROSS, EDGE, BandPass, LinearPhaseFilter, band_pass
from bcg_nodes.core.errors import ParameterError

pytestmark = pytest.mark.unit

FS = 500.0


def test_a_beat_band_sinusoid_passes_unmoved_and_respiration_goes():
    t = np.arange(int(40 * FS)) / FS
    beat = np.sin(2 * np.pi * 6.0 * t)
    breath = 5.0 * np.sin(2 * np.pi * 0.2 * t) + 3.0 + 0.01 * t  # 5x, an offset and drift
    y = band_pass(beat + breath, FS)
    mid = slice(int(8 * FS), int(32 * FS))
    assert np.max(np.abs(y[mid] - beat[mid])) < 0.02  # gain ~1, no phase shift
    lags = np.arange(-20, 21)
    xc = [np.dot(beat[mid], np.roll(y, -k)[mid]) for k in lags]
    assert lags[int(np.argmax(xc))] == 0  # not moved by a sample
    f = LinearPhaseFilter(FS)
    g = f.gain(np.array([0.1, 0.2, 1.0, 6.0, 20.0, 45.0]))
    assert abs(g[0]) < 0.01 and abs(g[1]) < 0.01  # respiration at 12 breaths/min and below
    assert np.all(np.abs(g[2:5] - 1) < 0.01) and abs(g[5]) < 0.01


def test_any_chunking_gives_the_whole_signal_bit_for_bit():
    rng = np.random.default_rng(4)
    x = np.cumsum(rng.standard_normal(int(30 * FS)))
    whole = band_pass(x, FS)
    for seed in (1, 2):
        f = LinearPhaseFilter(FS)
        parts, pos, sizes = [], 0, np.random.default_rng(seed).integers(1, 2000, 400)
        for n in sizes:
            if pos >= x.size:
                break
            first, y, _ = f.process(x[pos : pos + n])
            assert first == sum(p.size for p in parts)
            parts.append(y)
            pos += n
        parts.append(f.flush()[1])
        np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_missing_samples_and_edges_are_flagged_not_spread_silently():
    x = np.sin(2 * np.pi * 5 * np.arange(int(30 * FS)) / FS)
    x[5000:5100] = np.nan
    f = LinearPhaseFilter(FS)
    first, y, spans = f.process(x)
    last, y2, end = f.flush()
    out = np.concatenate([y, y2])
    assert np.isfinite(out).all() and out.size == x.size
    d, e = f.delay, f.edge
    assert e == round(0.6 * d)
    assert [(s.start, s.stop, s.reason) for s in spans + end] == [
        (0, e, EDGE),
        (5000 - d, 5100 + d, ACROSS),
        (x.size - e, x.size, EDGE),
    ]
    clean = slice(d, 5000 - d)
    assert np.max(np.abs(out[clean] - x[clean])) < 0.02


@pytest.mark.parametrize(
    'kw, match',
    [
        ({'low_hz': 0.1, 'low_width_hz': 0.5}, 'below 0 Hz'),
        ({'low_hz': 10.0, 'high_hz': 12.0}, 'closed'),
        ({'low_hz': -1.0}, 'low_hz'),
    ],
)
def test_impossible_bands_are_refused(kw, match):
    with pytest.raises(ParameterError, match=match):
        BandPass(**kw)


def test_a_band_past_nyquist_is_refused():
    with pytest.raises(ParameterError, match='Nyquist'):
        LinearPhaseFilter(60.0)


def test_past_the_flagged_edges_a_record_filters_as_inside_a_longer_one():
    """The odd reflection beyond the ends: a 25 s cut of a measured-like recording (breathing
    2-3 x the BCG) filtered alone matches the same samples filtered in the whole 60 s to
    < 1.5 % of the BCG's peak-to-peak outside the flagged edges."""
    from bcg_nodes.core.measured_like import MODERATE, make_measured_like

    rec = make_measured_like(60.0, FS, noise=MODERATE, rng=2)
    a, b = int(15 * FS), int(40 * FS)
    edge = LinearPhaseFilter(FS).edge
    for x in (rec.scale_displacement, rec.wrist_acceleration):
        ref = band_pass(x, FS)[a:b]
        alone = band_pass(x[a:b], FS)
        pp = np.percentile(ref, 99) - np.percentile(ref, 1)
        err = np.abs(alone - ref)[edge:-edge] / pp
        assert err.max() < 0.015, err.max()
