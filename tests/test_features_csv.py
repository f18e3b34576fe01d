"""``bcg features --csv``: the per-beat table through the command, beside its JSON beats; the
output rule for the table file; the text summary's labels, reason tally and signal order."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from bcg_nodes.core.beat_table import columns
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.core.units import PA_PER_MMHG
from tests.helpers import ROOT, bcg

pytestmark = pytest.mark.cli

FS = 250.0
COHORT = ROOT / 'bags' / 'cohort'


@pytest.fixture(scope='module')
def nan_bag(tmp_path_factory):
    """A 20 s BP bag imported from CSV with a 0.4 s NaN run at 9 s: a flagged span, so the
    beat over it is invalid with the import's reason."""
    root = tmp_path_factory.mktemp('nan_bag')
    waves = simulate(Subject(), FS, 20.0, first_onset=0.3)
    p = waves.p0 / PA_PER_MMHG
    p[int(9.0 * FS) : int(9.4 * FS)] = np.nan
    t = np.arange(p.size) / FS
    np.savetxt(
        root / 'bp.csv', np.c_[t, p], delimiter=',', header='t,p0 [mmHg]', comments='', fmt='%.9g'
    )
    done = bcg('import', 'csv', root / 'bp.csv', '--time-column', 't', '--out', root / 'bag')
    assert done.returncode == 0, done.stderr
    return root / 'bag'


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_csv_rows_are_the_json_beats(nan_bag, tmp_path):
    out = tmp_path / 'beats.csv'
    done = bcg('features', nan_bag, '--csv', out, '--json')
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]  # JSON and nothing else
    beats, summary = [x['beat'] for x in lines[:-1]], lines[-1]['summary']
    assert f'wrote {out} ({len(beats)} beats)' in done.stderr
    text = out.read_text(encoding='utf-8')
    assert text.splitlines()[0] == ','.join(columns())
    rows = _rows(text)
    assert len(rows) == len(beats) == summary['beats']
    invalid = 0
    for row, beat in zip(rows, beats):
        assert int(row['beat_index']) == beat['beat_index']
        assert float(row['onset_s']) == pytest.approx(beat['onset_time'], abs=5e-7)
        assert float(row['heart_rate_bpm']) == pytest.approx(60 / beat['duration'], abs=5e-4)
        assert row['valid'] == ('1' if beat['valid'] else '0')
        assert row['reason'] == beat['invalid_reason']
        invalid += not beat['valid']
        for field, unit, factor in (
            ('scale', 'um', 1e6),
            ('wrist', 'mm_s2', 1e3),
            ('force', 'N', 1),
        ):
            for wave in beat[field]['waves']:
                time = row[f'{field}_{wave["label"]}_time_ms']
                amp = row[f'{field}_{wave["label"]}_amplitude_{unit}']
                if not wave['found']:
                    assert time == amp == ''
                    continue
                assert float(time) == pytest.approx(wave['time_after_onset'] * 1e3, abs=5e-4)
                assert math.isclose(float(amp), wave['amplitude'] * factor, rel_tol=5e-6)
    assert invalid == summary['beats'] - summary['valid_beats'] >= 1
    assert any('nan_gap' in r['reason'] for r in rows)
    assert summary['invalid_reasons']['nan_gap at samples #-# (flagged in the record)'] == 1
    hr = summary['heart_rate_bpm']
    assert set(hr) == {'mean', 'sd', 'se', 'median', 'q1', 'q3', 'n'}
    assert hr['n'] == summary['valid_beats'] and hr['q1'] <= hr['median'] <= hr['q3']


def test_csv_to_stdout_is_the_table_only():
    done = bcg('features', COHORT, '--namespace', 'subject_03', '--csv', '-')
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == ','.join(columns(subject=True))  # the table only
    rows = _rows(done.stdout)
    assert rows and {r['subject'] for r in rows} == {'subject_03'}
    assert [int(r['beat_index']) for r in rows] == list(range(len(rows)))

    both = bcg('features', COHORT, '--csv', '-', '--json')
    assert both.returncode == 2 and both.stdout == ''
    assert '--csv - and --json' in both.stderr


@pytest.mark.slow  # four runs of the command; the rule itself: tests/test_file_output.py
def test_the_csv_file_follows_the_output_rule(tmp_path):
    out = tmp_path / 'beats.csv'
    out.write_text('keep me\n', encoding='utf-8')
    refused = bcg('features', COHORT, '--namespace', 'subject_03', '--csv', out)
    assert refused.returncode == 1 and '--overwrite' in refused.stderr
    assert out.read_text(encoding='utf-8') == 'keep me\n'
    replaced = bcg('features', COHORT, '--namespace', 'subject_03', '--csv', out, '--overwrite')
    assert replaced.returncode == 0, replaced.stderr
    rows = _rows(out.read_text(encoding='utf-8'))
    assert rows and {r['subject'] for r in rows} == {'subject_03'}
    assert f'wrote {out} ({len(rows)} beats)' in replaced.stdout
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.')]  # no staged leftovers
    inside = bcg('features', COHORT, '--csv', COHORT / 'beats.csv')
    assert inside.returncode == 1 and 'is inside the input' in inside.stderr
    assert not (COHORT / 'beats.csv').exists()


def test_text_summary_labels_its_statistics_and_tallies_reasons(nan_bag):
    done = bcg('features', nan_bag)
    assert done.returncode == 0, done.stderr
    text = done.stdout
    assert 'mean ± SD' in text and 'SE' in text and 'median [q1, q3]' in text
    assert 'invalid beats, by reason' in text
    assert '1  nan_gap at samples #-# (flagged in the record)' in text
    assert 'I-J interval (ms)' in text and 'heart rate (bpm)' in text
    where = [text.index(f'\n{s} (') for s in ('scale_displacement', 'wrist_acceleration', 'force')]
    assert where == sorted(where)


@pytest.mark.slow
def test_cohort_csv_has_every_subject_and_the_table_says_mean_se(tmp_path):
    out = tmp_path / 'cohort.csv'
    done = bcg('features', COHORT, '--all-namespaces', '--csv', out)
    assert done.returncode == 0, done.stderr
    rows = _rows(out.read_text(encoding='utf-8'))
    subjects = sorted({r['subject'] for r in rows})
    assert len(subjects) == 20 and subjects[0] == 'subject_01'
    counts = {s: sum(r['subject'] == s for r in rows) for s in subjects}
    for line in done.stderr.splitlines():  # '<subject>: <n> valid beats', one per subject
        if line.endswith('valid beats'):
            name, n = line.split(': ')[0], int(line.split(': ')[1].split()[0])
            valid = sum(r['valid'] == '1' for r in rows if r['subject'] == name)
            assert valid == n <= counts[name]
    assert 'mean ± SE over subjects' in done.stdout
    assert 'mean ± SE' in done.stdout.split('scale_displacement')[1]
    where = [done.stdout.index(f'\n{s} (') for s in ('scale_displacement', 'wrist_acceleration')]
    assert where == sorted(where) and done.stdout.index('\nforce (') > where[-1]
