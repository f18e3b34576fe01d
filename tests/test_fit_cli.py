"""``bcg fit BAG``: body parameters back from a measured-like recording with known ones.

The recording is ``bcg simulate --measured-like MODERATE`` (40 s at 500 Hz: respiration twice
the BCG, drift, 15 dB white noise, beat-to-beat amplitude variability, ADC counts) with c14
25 % above and k5 20 % below Table 1; ``bcg fit`` starts from Table 1 and has only the bag
(BP feet detected, not the truth's onsets). The truth comes from the bag's own
``limb_bcg.truth``. Target of issue 16: c14 and k5 within 10 %.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from helpers import ROOT, bcg, one_error_line

import bcg_msgs_py as bm
from bcg_msgs_py.measured import write_measured
from bcg_nodes.core.body import BodyParams
from bcg_nodes.measured_bags import read_truth

TABLE1 = BodyParams()
TRUTH = {'c14': 1.25 * TABLE1.c14, 'k5': 0.8 * TABLE1.k5}


def _simulate(out, *extra) -> None:
    done = bcg(
        'simulate',
        '--measured-like',
        'MODERATE',
        *(a for k, v in TRUTH.items() for a in ('--param', f'{k}={v!r}')),
        '--fs',
        500,
        '--out',
        out,
        *extra,
    )
    assert done.returncode == 0, done.stderr


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp('fit') / 'person'
    _simulate(out, '--duration', 40, '--seed', 2)
    return out


def _errors(params: dict) -> dict[str, float]:
    return {k: params[k] / v - 1.0 for k, v in TRUTH.items()}


@pytest.mark.cli
def test_fit_json_recovers_c14_and_k5_within_10_percent(recording, tmp_path):
    truth = read_truth(recording)
    assert truth['body_changed'] == TRUTH
    t0 = time.monotonic()
    done = bcg('fit', recording, '--free', 'c14,c5,k5', '--json', cwd=tmp_path)
    took = time.monotonic() - t0
    assert done.returncode == 0, done.stderr
    d = json.loads(done.stdout)  # the whole of stdout is one JSON object
    err = _errors(d['params'])
    ident = d['identifiability']
    print(f'fit errors {err}; residual {d["residual"]}; {took:.1f} s')
    print(
        {k: (v['identifiable'], v['ci_low'], v['ci_high'], v['reason']) for k, v in ident.items()}
    )
    for name in TRUTH:
        assert abs(err[name]) < 0.10, (name, err)
        assert ident[name]['identifiable'], ident[name]
        assert ident[name]['ci_low'] < TRUTH[name] < ident[name]['ci_high'], ident[name]
    assert d['free'] == ['c14', 'c5', 'k5'] and d['start']['c14'] == TABLE1.c14
    assert d['identifiability_method'] == 'profile' and d['success']
    assert d['table1'] == {n: getattr(TABLE1, n) for n in d['free']}
    # the ensemble holds the beats of the record whose window is inside it
    assert d['beats']['used'] == d['n_beats'] >= truth['counts']['onsets'] - 3
    assert d['beats']['found'] >= d['beats']['valid'] >= d['n_beats']
    assert 0 < d['residual']['scale'] < 0.3 and 0 < d['residual']['wrist'] < 0.3
    assert 'identifiability: profile likelihood' in done.stderr  # progress on stderr


@pytest.mark.cli
@pytest.mark.slow
def test_table_and_png(recording, tmp_path):
    png = tmp_path / 'fit.png'
    done = bcg('fit', recording, '--free', 'c14', '--free', 'k5', '--png', png, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    out = done.stdout
    assert f'wrote {png}' in out and 'residual (relative RMS): scale' in out, out
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith('  c14 ')}
    rows |= {line.split()[0]: line for line in out.splitlines() if line.startswith('  k5 ')}
    for name, value in TRUTH.items():
        cells = rows[name].split()
        start, fitted, ratio = (float(c) for c in cells[1:4])
        assert start == pytest.approx(getattr(TABLE1, name), rel=1e-4)
        assert abs(fitted / value - 1) < 0.10 and ratio == pytest.approx(fitted / start, rel=2e-3)
        assert ' yes: ' in rows[name], rows[name]
    assert 'n beats: ' in out
    again = bcg('fit', recording, '--png', png, '--identifiability', 'none', cwd=tmp_path)
    one_error_line(again, 1, 'overwrite')
    over = bcg(
        'fit', recording, '--png', png, '--identifiability', 'none', '--overwrite', cwd=tmp_path
    )
    assert over.returncode == 0, over.stderr


@pytest.mark.cli
@pytest.mark.slow
def test_bootstrap_and_paper_form(recording, tmp_path):
    boot = bcg('fit', recording, '--free', 'c14,k5', '--identifiability', 'bootstrap', '--json')
    assert boot.returncode == 0, boot.stderr
    d = json.loads(boot.stdout)
    assert d['identifiability_method'] == 'bootstrap'
    print(f'bootstrap: errors {_errors(d["params"])}; {d["identifiability"]}')
    for name in TRUTH:
        assert 'bootstrap' in d['identifiability'][name]['reason']
        assert abs(_errors(d['params'])[name]) < 0.10
    paper = bcg('fit', recording, '--form', 'paper', '--identifiability', 'none', '--json')
    assert paper.returncode == 0, paper.stderr
    p = json.loads(paper.stdout)
    assert p['form'] == 'paper'
    assert set(p['amplitudes']) == {'scale_ij', 'scale_jk', 'wrist_jk', 'wrist_kl'}
    for term, a in p['amplitudes'].items():  # the fitted model near the measured amplitudes
        assert abs(a['model'] / a['measured'] - 1) < 0.15, (term, a)
    print(f'paper form: errors {_errors(p["params"])}; on bound {p["on_bound"]}')


@pytest.mark.cli
@pytest.mark.slow
def test_errors_are_one_line(recording, tmp_path):
    no_bcg = bcg('fit', ROOT / 'bags' / 'representative', cwd=tmp_path)
    one_error_line(no_bcg, 1, 'needs a measured BCG', '/measured/scale_displacement', '/bp/aortic')
    no_bp = tmp_path / 'no_bp'
    with bm.BagWriter(no_bp) as writer:
        write_measured(
            writer,
            {'/measured/scale_displacement': np.zeros(5000)},
            500.0,
            info={'/measured/scale_displacement': {'signal': 'scale_displacement', 'unit': 'm'}},
        )
    one_error_line(
        bcg('fit', no_bp, cwd=tmp_path),
        1,
        'needs the BP of the same recording (/bp/aortic)',
        'holds: /measured/scale_displacement',
    )
    unknown = bcg('fit', recording, '--free', 'c14,q7', cwd=tmp_path)
    one_error_line(unknown, 1, "--free: unknown free parameter(s) ['q7']", 'valid names: m1')
    bad_param = bcg('fit', recording, '--param', 'k9=1', cwd=tmp_path)
    one_error_line(bad_param, 1, 'k9')
    short = tmp_path / 'short'
    _simulate(short, '--duration', 4)
    few = bcg('fit', short, cwd=tmp_path)
    one_error_line(few, 1, 'too few valid beats', 'at least 5')
    usage = bcg('fit', recording, '--form', 'amplitudes', cwd=tmp_path)
    assert usage.returncode == 2 and '--form' in usage.stderr


@pytest.mark.cli
@pytest.mark.slow
def test_namespace_and_movement_spans_left_out(tmp_path):
    """A MOVEMENT recording under a namespace: its bursts' beats are left out, the fit
    still recovers c14 and k5."""
    bag = tmp_path / 'moving'
    done = bcg(
        'simulate',
        '--measured-like',
        'MOVEMENT',
        *(a for k, v in TRUTH.items() for a in ('--param', f'{k}={v!r}')),
        '--duration',
        60,
        '--fs',
        250,
        '--seed',
        4,
        '--namespace',
        'subject_02',
        '--out',
        bag,
    )
    assert done.returncode == 0, done.stderr
    truth = read_truth(bag)
    assert truth['counts']['movement'] >= 1, 'pick a seed with a burst'
    plain = bcg('fit', bag, cwd=tmp_path)
    one_error_line(plain, 1, 'needs the BP', '/subject_02/bp/aortic')
    fit = bcg(
        'fit', bag, '--namespace', 'subject_02', '--identifiability', 'none', '--json', cwd=tmp_path
    )
    assert fit.returncode == 0, fit.stderr
    d = json.loads(fit.stdout)
    print(f'movement: beats {d["beats"]}; errors {_errors(d["params"])}')
    assert d['beats']['excluded'].get('flagged: movement', 0) >= 1, d['beats']
    for name in TRUTH:
        assert abs(_errors(d['params'])[name]) < 0.10
