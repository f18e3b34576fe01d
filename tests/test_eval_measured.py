"""The issue-16 evaluation script (``python -m bcg_nodes.bench.eval_measured``), quick mode.

The script reports the targets; it does not enforce them. These tests check that every
section and every target's figure is in its JSON, finite and of the right kind, and two
figures that must hold: no half- or double-rate interval on the real BioSPPy BCG, and
sensitivity / PPV of the BCG-only beats >= 95 % on the CLEAN preset.
"""

from __future__ import annotations

import json
import math

import pytest
from helpers import python_module

MODULE = 'bcg_nodes.bench.eval_measured'
SIGNALS = ('scale', 'wrist')


@pytest.fixture(scope='module')
def run(tmp_path_factory) -> tuple[dict, str, object]:
    out = tmp_path_factory.mktemp('eval')
    proc = python_module(MODULE, '--quick', '--json', '--png', out, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout), proc.stderr, out


def finite(*values: object) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


@pytest.mark.cli
@pytest.mark.slow
def test_json_has_every_section_and_finite_figures(run) -> None:
    result, stderr, _ = run
    assert result['mode'] == 'quick'
    assert {'plan', 'bcg_beats', 'ecg_beats', 'waves', 'fit', 'biosppy', 'targets'} <= set(result)
    presets = result['plan']['presets']
    assert presets == ['CLEAN', 'MODERATE', 'NOISY', 'MOVEMENT']
    # 1. BCG-only beats: one row per preset x rate x heart rate x sensor, pooled per preset
    rows = result['bcg_beats']['rows']
    assert len(rows) == len(presets) * 2 * len(result['plan']['heart_rates_bpm'])
    for r in rows:
        assert r['reference'] > 20 and r['detected'] > 0
        assert 0.0 <= r['se'] <= 1.0 and 0.0 <= r['ppv'] <= 1.0
        t = r['timing']
        assert finite(t['median_s'], t['p95_s'], t['max_s'])
        assert t['median_s'] <= t['p95_s'] <= t['max_s'] < 0.050
        assert r['rate']['intervals'] > 0
        assert {'half_rate', 'double_rate', 'episodes'} <= set(r['rate'])
    for p in presets:
        for s in SIGNALS:
            pool = result['bcg_beats']['pooled'][f'{p} {s}']
            assert finite(pool['se'], pool['ppv'], pool['timing']['p95_s'])
    for s in SIGNALS:
        assert finite(result['bcg_beats']['timing_pooled'][s]['p95_s'])
    # 2. ECG R peaks
    for r in result['ecg_beats']['rows']:
        assert finite(r['se'], r['ppv'], r['timing']['max_s'])
    # 3. waves: both references, per beat and ensemble, the six waves
    keys = {(w['reference'], w['level'], w['wave']) for w in result['waves']}
    for ref in ('ecg_r', 'bcg_j'):
        for level in ('beat', '10-beat ensemble'):
            for wave in ('scale I', 'scale J', 'scale K', 'wrist J', 'wrist K', 'wrist L'):
                assert (ref, level, wave) in keys
    clean = [w for w in result['waves'] if w['preset'] == 'CLEAN']
    assert clean and all(w['n'] > 0 and finite(w['median_s'], w['p95_s']) for w in clean)
    # 4. fit: the three free parameters with error and identifiability; the residual
    fit = result['fit']
    assert set(fit['params']) == {'c14', 'c5', 'k5'}
    for p in fit['params'].values():
        assert finite(p['estimate'], p['error'], p['truth'])
        assert isinstance(p['identifiable'], bool)
    assert finite(*fit['residual'].values()) and fit['beats'] > 20
    # 5. BioSPPy
    bio = result['biosppy']
    assert bio['beats'] >= 15 and finite(bio['intervals']['median_s'])
    assert 0.6 < bio['intervals']['median_s'] < 1.2
    assert bio['per_beat_waves']['valid'] > 0 and bio['ensemble']['beats'] > 0
    assert finite(*bio['ensemble']['waves'].values())
    # targets: every one present with a finite figure and a verdict
    names = [t['target'] for t in result['targets']]
    for needed in ('SE CLEAN scale', 'PPV MOVEMENT wrist', 'J timing', 'fitted c14', 'fitted k5'):
        assert any(needed in n for n in names), needed
    assert any('BioSPPy' in n for n in names)
    assert all(finite(t['value']) and isinstance(t['met'], bool) for t in result['targets'])
    assert 'wrote' in stderr


@pytest.mark.cli
@pytest.mark.slow
def test_biosppy_has_no_half_or_double_rate_and_clean_is_detected(run) -> None:
    result, _, out = run
    iv = result['biosppy']['intervals']
    assert iv['below_0.7_median'] == 0 and iv['above_1.4_median'] == 0, iv
    assert iv['max_over_min'] < 1.4 / 0.7
    for s in SIGNALS:
        pool = result['bcg_beats']['pooled'][f'CLEAN {s}']
        assert pool['se'] >= 0.95 and pool['ppv'] >= 0.95, (s, pool)
    png = out / 'biosppy_bcg.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert result['biosppy']['figure'].endswith('biosppy_bcg.png')


@pytest.mark.cli
def test_an_existing_figure_is_kept_without_overwrite(tmp_path) -> None:
    png = tmp_path / 'biosppy_bcg.png'
    png.write_bytes(b'old')
    proc = python_module(MODULE, '--quick', '--json', '--png', tmp_path, timeout=60)
    assert proc.returncode == 1
    assert proc.stdout == '' and len(proc.stderr.strip().splitlines()) == 1
    assert 'overwrite' in proc.stderr
    assert png.read_bytes() == b'old'


@pytest.mark.unit
def test_no_r_peak_on_the_last_sample_of_an_ecg() -> None:
    import numpy as np

    from bcg_nodes.core.measured_like import MODERATE, make_measured_like
    from bcg_nodes.core.r_peaks import detect_r_peaks
    from bcg_nodes.core.subject import Subject

    fs = 1000.0
    rec = make_measured_like(
        120.0, fs, subject=Subject(heart_rate_bpm=70.0), noise=MODERATE, rng=2700
    )
    start = rec.ecg.size - 5000  # the last 5 s
    peaks, _ = detect_r_peaks(rec.ecg[start:], fs)
    truth = rec.ecg_r_peak_indices[rec.ecg_r_peak_indices >= start] - start
    assert truth.size >= 4
    for p in peaks:
        assert np.min(np.abs(truth - p.index)) <= 0.05 * fs, p
