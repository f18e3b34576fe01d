"""The figures of a recording (bcg_nodes.plots): the representative beat as mean ± SD of
the valid beats, waves and missing waves, the whole-recording view, and the figures the
commands write (bcg features --png / --recording-png, one file per subject of a cohort)."""

from __future__ import annotations

import dataclasses
import json
import struct

import numpy as np
import pytest
from helpers import ROOT, bcg
from matplotlib.collections import PolyCollection
from matplotlib.patches import Rectangle

import bcg_msgs_py as bm
from bcg_nodes.bags import write_simulation
from bcg_nodes.core.averaging import aligned_beats, ensemble_mean_sd
from bcg_nodes.core.errors import InputError
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.subject import Subject, fit_subject, simulate
from bcg_nodes.core.units import pa_to_mmhg
from bcg_nodes.plots import (
    beat_figure,
    plot_beat,
    plot_recording,
    recording_figure,
    segments_from_streams,
)

FS = 500.0


@pytest.fixture(scope='module')
def run():
    """20 s of a simulated subject through the model, and its beats."""
    waves = simulate(
        fit_subject(Subject()),
        FS,
        20.0,
        first_onset=0.3,
        variability=Variability.typical(),
        rng=7,
    )
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    records, _ = sim.features()
    assert sum(r.valid for r in records) >= 15
    return sim, records


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and data[12:16] == b'IHDR'
    return struct.unpack('>II', data[16:24])


def _gid(ax, gid: str) -> list:
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _averaged(sim, records, attr: str = 'p0') -> tuple[np.ndarray, list]:
    """The test's own onset-aligned windows (np.interp), 50 ms before to the median duration,
    shape (n_beats, n), and the valid beats whose window lies inside the signal."""
    valid = [r for r in records if r.valid]
    n_before = round(0.05 * FS)
    n_after = round(np.median([r.duration for r in valid]) * FS)
    x = getattr(sim, attr)
    rows, used = [], []
    for r in valid:
        grid = r.onset_time * FS + np.arange(-n_before, n_after)
        if grid[0] >= 0 and grid[-1] <= x.size - 1:
            rows.append(np.interp(grid, np.arange(x.size), x))
            used.append(r)
    return np.array(rows), used


def _expected_windows(sim, records, attr: str) -> np.ndarray:
    return _averaged(sim, records, attr)[0]


@pytest.mark.unit
def test_aligned_beats_interpolate_at_fractional_onsets_and_drop_partial_windows():
    x = np.sin(np.arange(200) / 7.0)
    windows, used = aligned_beats(np.stack([x, 2 * x]), [10.25, 100.5, 195.0, -1.0], 3, 20)
    assert used.tolist() == [True, True, False, False]
    assert windows.shape == (2, 2, 23)
    np.testing.assert_allclose(
        windows[0, 0], np.interp(10.25 + np.arange(-3, 20), np.arange(200), x)
    )
    np.testing.assert_allclose(windows[1], 2 * windows[0])
    mean, sd = ensemble_mean_sd(windows)
    np.testing.assert_allclose(mean, windows.mean(axis=1))
    np.testing.assert_allclose(sd, windows.std(axis=1, ddof=1))
    with pytest.raises(InputError):
        ensemble_mean_sd(windows[:, :0])


@pytest.mark.unit
def test_beat_band_is_mean_and_sd_of_the_valid_beats(run):
    sim, records = run
    fig = beat_figure(sim, records, subject='subject_07', bag='bags/somewhere')
    axes = fig.axes
    panels = {
        1: ('force', 1.0),
        2: ('scale_displacement', 1e6),
        4: ('wrist_acceleration', 1e3),
    }
    for k, (attr, scale) in panels.items():
        expected = _expected_windows(sim, records, attr) * scale
        (line,) = _gid(axes[k], 'mean')
        np.testing.assert_allclose(line.get_ydata(), expected.mean(axis=0), rtol=1e-9, atol=1e-12)
        (band,) = [c for c in _gid(axes[k], 'band') if isinstance(c, PolyCollection)]
        verts = band.get_paths()[0].vertices
        sd = expected.std(axis=0, ddof=1)
        assert verts[:, 1].max() == pytest.approx((expected.mean(axis=0) + sd).max(), rel=1e-9)
        assert verts[:, 1].min() == pytest.approx((expected.mean(axis=0) - sd).min(), rel=1e-9)
        n = expected.shape[0]
        assert f'mean of {n} beats' in [t.get_text() for t in axes[k].get_legend().get_texts()]
    p0 = _expected_windows(sim, records, 'p0')
    lines = _gid(axes[0], 'mean')
    np.testing.assert_allclose(lines[0].get_ydata(), pa_to_mmhg(p0.mean(axis=0)), rtol=1e-9)
    title = fig._suptitle.get_text()
    n_valid = sum(r.valid for r in records)
    assert 'subject_07' in title and 'somewhere' in title
    assert f'({n_valid} valid of {len(records)})' in title


@pytest.mark.unit
def test_beat_figure_marks_waves_at_their_mean_time(run):
    sim, records = run
    fig = beat_figure(sim, records)
    scale_ax = fig.axes[2]
    _, used = _averaged(sim, records)
    for label in ('I', 'J', 'K'):
        (bar,) = [c for c in _gid(scale_ax, f'wave:{label}') if hasattr(c, 'get_segments')]
        (seg,) = bar.get_segments()
        t = np.array([r.scale.wave(label).time_after_onset for r in used]) * 1e3
        assert seg[:, 0] == pytest.approx([t.mean() - t.std(ddof=1), t.mean() + t.std(ddof=1)])
    assert not _gid(scale_ax, 'missing-note')


def _without(records, label: str, n_missing: int):
    """The records with wave ``label`` of the scale BCG not found in the first n valid beats."""
    out, done = [], 0
    for r in records:
        if r.valid and done < n_missing:
            waves = tuple(
                dataclasses.replace(w, found=False, time_after_onset=np.nan, amplitude=np.nan)
                if w.label == label
                else w
                for w in r.scale.waves
            )
            r = dataclasses.replace(r, scale=dataclasses.replace(r.scale, waves=waves))
            done += 1
        out.append(r)
    return out


@pytest.mark.unit
@pytest.mark.parametrize('share', ['some', 'most', 'all'])
def test_a_wave_missing_is_marked_missing(run, share):
    sim, records = run
    n = _expected_windows(sim, records, 'p0').shape[0]
    missing = {'some': 3, 'most': n - 2, 'all': n}[share]
    fig = beat_figure(sim, _without(records, 'K', missing))
    ax = fig.axes[2]
    (note,) = _gid(ax, 'missing-note')
    assert f'K: not found in {missing} of {n} beats' in note.get_text()
    assert bool(_gid(ax, 'wave:K')) == (share == 'some')
    assert bool(_gid(ax, 'missing:K')) == (share == 'most')
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert ('wave missing in most beats' in legend) == (share != 'some')
    assert _gid(ax, 'wave:J') and not _gid(fig.axes[4], 'missing-note')  # the rest untouched


@pytest.mark.unit
def test_axis_labels_spell_the_units_one_way(run):
    sim, records = run
    spans = [FlaggedSpan(1000, 1500, 'flat line')]
    labels = [a.get_ylabel() for a in beat_figure(sim, records).axes]
    labels += [a.get_ylabel() for a in recording_figure(sim, records, spans).axes]
    joined = ' '.join(labels)
    assert '(µm)' in joined and '(mm/s²)' in joined and '(mmHg)' in joined and '(bpm)' in joined
    for wrong in ('um)', 'mm/s^2', 'mm/s2', 'micro'):
        assert wrong not in joined.replace('µm)', ''), wrong
    for fig in (beat_figure(sim, records), recording_figure(sim, records, spans)):
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is not None:
                assert min(t.get_fontsize() for t in legend.get_texts()) >= 8


@pytest.mark.unit
def test_recording_shades_each_flagged_span_and_draws_heart_rate(run):
    sim, records = run
    spans = [
        FlaggedSpan(1000, 1500, 'flat line'),
        FlaggedSpan(4000, 4200, 'non-finite samples'),
        FlaggedSpan(7000, 7300, 'flat line'),
    ]
    fig = recording_figure(sim, records, spans, subject='subject_02', bag='bags/cohort')
    assert 'subject_02' in fig._suptitle.get_text()
    for ax in fig.axes:
        for reason in ('flat line', 'non-finite samples'):
            shaded = [p for p in _gid(ax, f'span:{reason}') if isinstance(p, Rectangle)]
            want = sorted((s.start / FS, s.stop / FS) for s in spans if s.reason == reason)
            got = sorted((p.get_x(), p.get_x() + p.get_width()) for p in shaded)
            assert len(got) == len(want)
            np.testing.assert_allclose(np.array(got), np.array(want))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert 'flagged: flat line' in legend and 'flagged: non-finite samples' in legend
    (hr,) = _gid(fig.axes[3], 'hr')
    valid = [r for r in records if r.valid]
    y = np.asarray(hr.get_ydata(), float)
    np.testing.assert_allclose(y[np.isfinite(y)], [60.0 / r.duration for r in valid])
    # one break in the line per run of invalid beats between valid ones
    flags = [r.valid for r in records]
    runs = sum(1 for a, b in zip(flags, flags[1:]) if a and not b) - (not flags[-1])
    assert np.isnan(y).sum() == runs
    (onsets,) = _gid(fig.axes[0], 'onsets')
    assert len(onsets.get_segments()) == len(records)
    (j,) = _gid(fig.axes[1], 'J')
    found = [r for r in records if r.scale.wave('J').found]
    np.testing.assert_allclose(
        j.get_xdata(), [r.onset_time + r.scale.wave('J').time_after_onset for r in found]
    )


@pytest.mark.unit
def test_heart_rate_line_breaks_at_invalid_beats(run):
    sim, records = run
    k = len(records) // 2
    marked = [
        dataclasses.replace(r, valid=False) if i in (k, k + 1) else r for i, r in enumerate(records)
    ]
    (hr,) = _gid(recording_figure(sim, marked).axes[3], 'hr')
    y = np.asarray(hr.get_ydata(), float)
    assert np.isnan(y).sum() == 1 and np.isfinite(y).sum() == sum(r.valid for r in marked)
    (bad,) = _gid(recording_figure(sim, marked).axes[3], 'hr-invalid')
    np.testing.assert_allclose(bad.get_xdata(), [records[k].onset_time, records[k + 1].onset_time])


@pytest.mark.unit
def test_recording_envelope_keeps_the_peaks_when_decimated(run):
    sim, records = run
    fig = recording_figure(sim, records, max_points=800)
    for ax, (attr, scale) in zip(fig.axes, (('p0', None), ('scale_displacement', 1e6))):
        (line,) = _gid(ax, 'signal')
        y = line.get_ydata()
        x = getattr(sim, attr)
        x = pa_to_mmhg(x) if scale is None else x * scale
        assert y.size <= 800 < x.size
        assert y.max() == pytest.approx(x.max()) and y.min() == pytest.approx(x.min())
    (line,) = _gid(recording_figure(sim, records, max_points=20_000).axes[1], 'signal')
    assert line.get_ydata().size == sim.n_samples  # short: drawn as is


@pytest.mark.unit
def test_figures_write_legible_pngs(run, tmp_path):
    sim, records = run
    beat = plot_beat(sim, records, tmp_path / 'beat.png', subject='s')
    rec = plot_recording(sim, records, tmp_path / 'rec.png', [FlaggedSpan(10, 900, 'flat line')])
    for path in (beat, rec):
        w, h = _png_size(path)
        assert w >= 900 and h >= 900 and path.stat().st_size > 50_000


@pytest.mark.unit
def test_segments_from_a_bags_streams_line_up_with_the_beats(run, tmp_path):
    sim, records = run
    with bm.BagWriter(tmp_path / 'bag') as writer:
        write_simulation(writer, sim, chunk_size=100)
    read = lambda t, topic: bm.read_stream(tmp_path / 'bag', t, topic)  # noqa: E731
    (segment,) = segments_from_streams(
        read(bm.PRESSURE_CHUNK, '/bp/aortic'),
        read(bm.FORCE_CHUNK, '/bcg/force'),
        read(bm.LIMB_BCG_CHUNK, '/bcg/limb'),
    )
    first, got = segment
    assert first == 0 and got.n_samples == sim.n_samples
    np.testing.assert_array_equal(got.wrist_acceleration, sim.wrist_acceleration)
    a = beat_figure([segment], records).axes[2]
    b = beat_figure(sim, records).axes[2]
    np.testing.assert_allclose(_gid(a, 'mean')[0].get_ydata(), _gid(b, 'mean')[0].get_ydata())


@pytest.mark.unit
def test_no_valid_beat_is_an_input_error(run):
    sim, records = run
    with pytest.raises(InputError, match='no valid beat'):
        beat_figure(sim, [dataclasses.replace(r, valid=False) for r in records])


@pytest.mark.cli
def test_features_writes_both_figures_and_says_so_on_stderr_with_json(tmp_path):
    beat, rec = tmp_path / 'beat.png', tmp_path / 'rec.png'
    done = bcg(
        'features',
        ROOT / 'bags' / 'cohort',
        '--namespace',
        'subject_04',
        '--json',
        '--png',
        beat,
        '--recording-png',
        rec,
    )
    assert done.returncode == 0, done.stderr
    [json.loads(line) for line in done.stdout.splitlines()]  # stdout is JSON only
    assert f'wrote {beat}' in done.stderr and f'wrote {rec}' in done.stderr
    assert _png_size(beat)[0] >= 900 and _png_size(rec)[0] >= 900


@pytest.mark.cli
@pytest.mark.slow
def test_features_all_namespaces_writes_one_figure_per_subject(tmp_path):
    bag = ROOT / 'bags' / 'cohort'
    subjects = sorted(
        t.topic.split('/')[1] for t in bm.bag_info(bag).topics if t.topic.endswith('/bp/aortic')
    )
    assert len(subjects) == 20
    done = bcg('features', bag, '--all-namespaces', '--png', tmp_path / 'cohort.png')
    assert done.returncode == 0, done.stderr
    wrote = [line for line in done.stdout.splitlines() if line.startswith('wrote ')]
    assert wrote == [f'wrote {tmp_path / f"cohort_{s}.png"}' for s in subjects]
    for s in subjects:
        assert _png_size(tmp_path / f'cohort_{s}.png')[1] >= 900
    assert not (tmp_path / 'cohort.png').exists()


@pytest.mark.unit
def test_paper_figures_label_feature_names_in_display_units():
    from bcg_nodes.paper.figures import feature_label
    from bcg_nodes.paper.reference import FEATURES

    labels = [feature_label(n) for n in FEATURES]
    assert all(label.endswith(('(ms)', '(µm)', '(mm/s²)')) for label in labels), labels
    assert {'scale I-J (µm)', 'wrist K-L (mm/s²)'} <= set(labels)
