"""bcg paper: every analysis runs and the report puts each result beside the paper's."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from bcg_nodes import paper


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('paper')
    done = subprocess.run([sys.executable, '-m', 'bcg_nodes.cli', 'paper', '--out', str(out),
                           '--subjects', '4', '--duration', '12'], capture_output=True,
                          text=True, timeout=600, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    return out, done


def test_outputs_and_progress(run):
    out, done = run
    for name in ('report.md', 'results.json', 'sensitivity.png', 'time_domain.png',
                 'calibration.png', 'decomposition.png', 'pwv_ppa.png'):
        assert (out / name).stat().st_size > 1000, name
    assert all(f'[{i}/8]' in done.stderr for i in range(1, 9))


def test_results_cover_every_analysis(run):
    out, _ = run
    r = json.loads((out / 'results.json').read_text())
    for key in ('presence', 'sensitivity', 'time_domain', 'calibration', 'table2',
                'decomposition', 'pwv_ppa', 'table3', 'bp_source', 'parameters'):
        assert key in r, key
    assert r['presence']['subjects'] == 4
    assert set(r['time_domain']['percent_change']) == set(
        paper.BodyParams.names())
    assert r['calibration']['j_after'] <= r['calibration']['j_before']
    assert max(r['decomposition']['superposition_max_relative_error'].values()) < 1e-12
    for which in ('pwv', 'ppa'):
        stated = {n: v for n, v in r['pwv_ppa'][which]['slopes'].items()
                  if v['paper'] is not None}
        assert set(stated) == set(paper.PAPER[which])
        assert all(isinstance(v['agrees'], bool) for v in stated.values())
    assert len(r['table3']['pairs']) == 6
    t2 = r['table2']['after_calibration']
    assert 0.03 < t2['scale I-J ms']['mean'] / 1e3 < 0.12


def test_report_names_paper_values_and_differences(run):
    out, _ = run
    text = (out / 'report.md').read_text()
    for heading in ('## 1. Pre-calibration presence', '## 2. Sensitivity', '## 3. Time-domain',
                    '## 4. Calibration', '## 5. Table 2', '## 6. Decomposition',
                    '## 7. PWV and PPA', '## 8. Table 3'):
        assert heading in text
    assert 'paper: 95 %' in text and '88 ± 2' in text and '70 ± 3' in text
    assert 'Differences from the paper' in text and 'generated' in text
    assert '| scale x5 | mass | m2 |' in text
