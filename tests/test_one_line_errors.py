"""Bad input of every kind, to every command that takes it: one line on stderr, no traceback,
exit 1 (2 for usage). The classes: a file that is not a regular file or not what the command
reads (each command that takes a file x a character device, a FIFO, a directory, garbage
bytes); node parameters (a params file that is not YAML, has no section for the node or
gives a wrong type; ``-p`` with a wrong type, a misspelt name or no ``:=``; the same names
through ``bcg replay --param``); absurd values (``simulate --duration``, a WFDB header's
sample rate of 0). An integer for a float parameter is taken as that float (not an error)."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.helpers import ROOT, bcg

CLI = pytest.mark.cli
ROS = pytest.mark.ros

BAG = ROOT / 'bags' / 'representative'
INFO = ('replay: DDS domain',)
"""Lines that are not errors: bcg replay names its DDS domain before it builds the graph."""


def one_line(res: subprocess.CompletedProcess, code: int = 1, *says: str) -> str:
    """The one stderr line of a refused command (its exit code `code`, no traceback)."""
    assert 'Traceback' not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    lines = [line for line in lines if not line.startswith(INFO)]
    assert len(lines) == 1, res.stderr
    assert res.returncode == code, (res.returncode, res.stderr)
    for s in says:
        assert s in lines[0], lines[0]
    return lines[0]


# --- a file that is not one the command can read ------------------------------------------------


def _chardev(tmp: Path) -> str:
    return '/dev/zero'


def _fifo(tmp: Path) -> str:
    os.mkfifo(tmp / 'input.hea')  # a FIFO opened for reading would block forever
    os.symlink(tmp / 'input.hea', tmp / 'input')
    return str(tmp / 'input')


def _directory(tmp: Path) -> str:
    (tmp / 'input').mkdir()
    (tmp / 'input.hea').mkdir()
    return str(tmp / 'input')


def _garbage(tmp: Path) -> str:
    data = bytes(range(256)) * 40
    (tmp / 'input').write_bytes(data)
    (tmp / 'input.hea').write_bytes(data)
    return str(tmp / 'input')


KINDS: dict[str, Callable[[Path], str]] = {
    'character device': _chardev,
    'FIFO': _fifo,
    'directory': _directory,
    'garbage': _garbage,
}

COMMANDS: dict[str, Callable[[str, Path], list[str]]] = {
    'info': lambda f, out: ['info', f],
    'echo': lambda f, out: ['echo', f],
    'features': lambda f, out: ['features', f],
    'replay': lambda f, out: ['replay', f],
    'simulate --bp': lambda f, out: ['simulate', '--bp', f, '--out', str(out)],
    'import csv': lambda f, out: [
        'import',
        'csv',
        f,
        '--fs',
        '100',
        '--unit',
        'mmHg',
        '--out',
        str(out),
    ],
    'import wfdb': lambda f, out: ['import', 'wfdb', f, '--out', str(out)],
    'bag repair': lambda f, out: ['bag', 'repair', f, '--out', str(out)],
    'node bp_playback': lambda f, out: ['node', 'bp_playback', '--ros-args', '-p', f'bag:={f}'],
}


def _matrix() -> list:
    cases = []
    for kind in KINDS:
        marks = () if kind == 'character device' else (pytest.mark.slow,)
        cases += [pytest.param(kind, c, marks=marks, id=f'{c}-{kind}') for c in COMMANDS]
    return cases


@CLI
@pytest.mark.parametrize(('kind', 'command'), _matrix())
def test_a_file_that_cannot_be_read_is_one_line(kind: str, command: str, tmp_path: Path) -> None:
    path = KINDS[kind](tmp_path)
    res = bcg(*COMMANDS[command](path, tmp_path / 'out'), timeout=60)
    line = one_line(res, 1)
    assert Path(path).name in line or path in line
    assert not (tmp_path / 'out').exists()  # nothing written


@CLI
def test_wfdb_header_with_a_sample_rate_of_0(tmp_path: Path) -> None:
    (tmp_path / 'rec.hea').write_text('rec 1 0 1000\nrec.dat 16 200/mmHg 12 0 0 0 0 ABP\n')
    (tmp_path / 'rec.dat').write_bytes(bytes(2000))
    res = bcg('import', 'wfdb', tmp_path / 'rec', '--out', tmp_path / 'out')
    one_line(res, 1, 'sample rate of 0 Hz')


@CLI
@pytest.mark.parametrize('duration', ['1e9', 'nan', 'inf', '-1'])
def test_simulate_refuses_absurd_durations_naming_the_limit(duration: str, tmp_path: Path) -> None:
    res = bcg('simulate', '--duration', duration, '--out', tmp_path / 'out')
    line = one_line(res, 1)
    assert duration == '-1' or '3600 s' in line


# --- node parameters ----------------------------------------------------------------------------


def _params_file(tmp: Path, text: str) -> Path:
    path = tmp / 'params.yaml'
    path.write_text(text)
    return path


PARAMS_FILES = {
    'malformed YAML': ('body:\n  ros__parameters:\n    m1: [1, 2\n', 'not valid YAML (line'),
    'wrong node name': ('bdy:\n  ros__parameters:\n    m1: 3.0\n', 'no section for node body'),
    'wrong type': ('body:\n  ros__parameters:\n    m1: heavy\n', 'm1 must be of type float'),
    'misspelt name': ('body:\n  ros__parameters:\n    m11: 3.0\n', 'm11 (did you mean m1?)'),
    'not a mapping': ('- m1\n- 3\n', 'must map node names'),
}


@CLI
@pytest.mark.parametrize('case', list(PARAMS_FILES))
def test_a_bad_params_file_is_one_line(case: str, tmp_path: Path) -> None:
    text, says = PARAMS_FILES[case]
    path = _params_file(tmp_path, text)
    res = bcg('node', 'body', '--ros-args', '--params-file', path, timeout=60)
    one_line(res, 1, says)


OVERRIDES = {
    'm11:=3': (1, 'unknown parameter m11 (did you mean m1?)'),
    'm1:=abc': (1, 'm1 must be of type float'),
    'qos_depth:=2.5': (1, 'qos_depth must be of type int'),
    'm1:=-5.0': (1, 'm1'),
    'm1': (2, "-p takes NAME:=VALUE, got 'm1'"),
}


@CLI
@pytest.mark.parametrize('override', list(OVERRIDES))
def test_a_bad_parameter_override_is_one_line(override: str) -> None:
    code, says = OVERRIDES[override]
    res = bcg('node', 'body', '--ros-args', '-p', override, timeout=60)
    one_line(res, code, says)


@ROS
def test_an_integer_for_a_float_parameter_is_that_float() -> None:
    from bcg_nodes.harness import Graph

    with Graph(nodes=('body',), params={'body': {'m1': 10, 'k5': 900000}}) as g:
        node = g.nodes['body']
        assert node.param('m1') == 10.0 and isinstance(node.param('m1'), float)
        assert node.param('k5') == 900000.0


@CLI
@pytest.mark.parametrize(
    ('param', 'says'),
    [
        ('body.m11=3', 'unknown parameter m11 (did you mean m1?)'),
        ('bdy.m1=3', 'bdy (did you mean body?)'),
        ('body.m1=abc', 'm1 must be of type float'),
        ('m1=3', 'NODE.NAME=VALUE'),
    ],
)
def test_replay_param_refuses_unknown_and_wrong_types(param: str, says: str) -> None:
    res = bcg('replay', BAG, '--param', param, timeout=120)
    one_line(res, 1, says)


@ROS
def test_graph_params_refuse_a_misspelt_name() -> None:
    from bcg_nodes.core.errors import ParameterError
    from bcg_nodes.harness import Graph

    with pytest.raises(ParameterError, match=r'unknown parameter m11 \(did you mean m1\?\)'):
        Graph(nodes=('body',), params={'body': {'m11': 3.0}})
