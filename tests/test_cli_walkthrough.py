"""What a new user of ``bcg`` meets first: help texts, refusals and tables, as typed."""

from __future__ import annotations

import json
import re

import pytest
from helpers import ROOT, bcg

from bcg_nodes.paper.study import TARGET_DIASTOLIC_MMHG, TARGET_MEAN_MMHG

pytestmark = pytest.mark.cli


def _subcommands() -> list[str]:
    """The subcommands ``bcg --help`` lists (each with its one-line description)."""
    done = bcg('--help')
    assert done.returncode == 0, done.stderr
    names = re.findall(r'^ {4}([a-z][a-z-]+)(?: |$)', done.stdout, flags=re.M)
    assert {'topic', 'param', 'up', 'features', 'bench'} <= set(names)
    return names


@pytest.mark.slow
def test_help_texts_name_flags_not_internals():
    for name in _subcommands():
        done = bcg(name, '--help')
        assert done.returncode == 0, (name, done.stderr)
        for internal in ('bcg_nodes.', 'paper.study', '``'):
            assert internal not in done.stdout, (name, internal)


def test_bench_help_is_one_whole_sentence_and_says_what_sections_are():
    done = bcg('bench', '--help')
    assert done.returncode == 0, done.stderr
    text = ' '.join(done.stdout.split())
    assert 'each figure against a floor measured in the same run' in text
    assert '--sections SECTION [SECTION ...] run only these sections (core, graph' in text


def test_paper_help_defaults_are_the_study_targets():
    text = ' '.join(bcg('paper', '--help').stdout.split())
    assert f'mean pressure, mmHg (default: {TARGET_MEAN_MMHG:g},' in text
    assert f'diastolic pressure, mmHg (default: {TARGET_DIASTOLIC_MMHG:g})' in text


def test_cohort_table_headers_stand_over_their_columns():
    done = bcg('features', ROOT / 'bags' / 'cohort', '--all-namespaces')
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    headers = [i for i, line in enumerate(lines) if line.split() == ['mean', '±', 'SE'] * 2]
    assert len(headers) == 3  # scale, wrist, force
    for i in headers:
        signs = [m.start() for m in re.finditer('±', lines[i])]
        rows = lines[i + 1 : lines.index('', i) if '' in lines[i:] else len(lines)]
        assert rows, lines[i]
        for row in rows:
            assert [m.start() for m in re.finditer('±', row)] == signs, (lines[i], row)


def test_replay_into_a_pipe_writes_whole_progress_lines():
    done = bcg('replay', ROOT / 'bags' / 'representative', '--duration', '5', '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['played']['chunks'] == 50
    assert '\r' not in done.stderr  # in a pipe: whole progress lines, none run into a log line
    progress = [line for line in done.stderr.splitlines() if ' played, ' in line]
    assert all(
        re.fullmatch(r'replay: \d+ of 50 pressure chunks played, \d+ beats, \d+ s', x)
        for x in progress
    )
    assert 'replay: replayed' in done.stderr


@pytest.mark.parametrize(
    'flags, says, field',
    [
        (('--hr', '300'), '--hr = 300 bpm is outside [30, 200] bpm', 'heart_rate_bpm'),
        (('--fs', '10'), '--fs = 10 Hz is outside', 'fs ='),
        (('--pwv', '0'), '--pwv = 0 m/s is outside [3, 25] m/s', 'ArterialParams'),
        (('--sv-ml', '0'), '--sv-ml = 0 ml is outside [10, 200] ml', 'EjectionFlow'),
        (
            ('--sbp-mmhg', '60', '--dbp-mmhg', '80'),
            '--sbp-mmhg 60 must exceed --dbp-mmhg 80',
            'sbp 6',
        ),
        (('--chunk', '0'), '--chunk 0: give at least 1 sample', 'chunk_size'),
    ],
)
def test_simulate_refusals_name_the_flag(tmp_path, flags, says, field):
    done = bcg('simulate', '--duration', '3', '--out', tmp_path / 'sim', '--png', '', *flags)
    assert done.returncode == 1
    assert says in done.stderr and field not in done.stderr.replace(says, '')
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'sim').exists()


def test_model_unknown_parameter_names_no_class():
    done = bcg('model', '--param', 'k99=1')
    assert done.returncode == 1
    assert "unknown body model parameter(s) 'k99'; valid names are: m1" in done.stderr
    assert 'BodyParams' not in done.stderr
