"""``bcg up`` (the graph as one process per node) and ``bcg node`` (one node as a process):
its help, the node list, and ROS arguments refused in one line. Everything through the
``bcg`` command in subprocesses, on real DDS."""

from __future__ import annotations

import subprocess

import pytest
from helpers import bcg

from bcg_nodes.harness import NODES

CLI = pytest.mark.cli


def _one_error_line(res: subprocess.CompletedProcess, code: int, *says: str) -> str:
    """The one stderr line of a refused command (exit ``code``, no traceback, no rcl log)."""
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'Traceback' not in res.stderr, res.stderr
    assert res.returncode == code, (res.returncode, res.stderr)
    for s in says:
        assert s in lines[0], lines[0]
    return lines[0]


# --- bcg node ---------------------------------------------------------------------------------


@CLI
@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_node_help_lists_the_parameters_with_defaults_and_descriptions(flag: str) -> None:
    """``bcg node body --help`` prints the node's parameters and exits 0 at once (it ran the
    node, which waited for data until stopped)."""
    res = bcg('node', 'body', flag, timeout=60)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith('usage: bcg node body'), res.stdout
    m1 = next(i for i, line in enumerate(lines) if line.strip().startswith('m1 '))
    assert lines[m1].strip() == 'm1 (float) = 9.0', lines[m1]
    assert 'kg' in lines[m1 + 1], lines[m1 + 1]
    assert 'qos_depth (int, read-only) = 1000' in res.stdout


@CLI
def test_node_help_of_a_node_with_a_required_parameter() -> None:
    """The recorder cannot start without ``output``; its help still lists every parameter."""
    res = bcg('node', 'recorder', '--help', timeout=60)
    assert res.returncode == 0, res.stderr
    for name in ('output', 'topics', 'regex', 'end_wait_s', 'qos_reliability'):
        assert f'\n  {name} (' in res.stdout, res.stdout


@CLI
def test_node_without_a_name_lists_the_nodes() -> None:
    res = bcg('node', timeout=60)
    assert res.returncode == 0, res.stderr
    listed = [line.split()[0] for line in res.stdout.splitlines() if line.startswith('  ')]
    assert listed == list(NODES)


@CLI
def test_an_unknown_node_is_a_usage_error_naming_the_closest() -> None:
    res = bcg('node', 'bdy', timeout=60)
    _one_error_line(res, 2, "unknown node 'bdy' (did you mean body?)", 'wave_analysis')


ROS_ARG_ERRORS = {
    '-p foo': (2, "-p takes NAME:=VALUE, got 'foo'"),
    '-p': (2, '-p takes NAME:=VALUE, got nothing'),
    '-r foo': (2, "-r takes FROM:=TO (or NODE:FROM:=TO), got 'foo'"),
    '-r a:=b:=c': (2, "-r takes FROM:=TO (or NODE:FROM:=TO), got 'a:=b:=c'"),
    '--log-level loud': (2, "Couldn't parse log level"),
    '--params-file': (2, '--params-file takes a value, got nothing'),
    '--params-file /nonexistent/params.yaml': (1, 'no such file'),
}


@CLI
@pytest.mark.parametrize('ros_args', list(ROS_ARG_ERRORS))
def test_bad_ros_args_are_one_line_without_rcl_log(ros_args: str) -> None:
    """rcl logged "[ERROR] ... Failed to parse global arguments" and its source paths before
    the one line; a malformed remap rule or log level is now one line, exit 2."""
    code, says = ROS_ARG_ERRORS[ros_args]
    res = bcg('node', 'body', '--ros-args', *ros_args.split(), timeout=60)
    line = _one_error_line(res, code, says)
    assert '/src/rcl' not in line and '[rcl]' not in res.stderr, res.stderr


@CLI
def test_arguments_before_ros_args_are_refused() -> None:
    res = bcg('node', 'body', 'm1:=3', timeout=60)
    _one_error_line(res, 2, 'unrecognized arguments m1:=3', '--ros-args')


@pytest.mark.unit
def test_ros_options_walks_only_the_ros_args_sections() -> None:
    """One walk of ``--ros-args`` for every check (params files, -p and -r rules)."""
    from bcg_nodes.nodes.runner import ros_options

    args = ['bcg-node', '-p', 'x', '--ros-args', '-p', 'a:=1', '--enable-rosout-logs', '-r']
    args += ['b:=c', '--', '-p', 'y', '--ros-args', '--params-file', 'f.yaml', '-p']
    assert list(ros_options(args)) == [
        ('-p', 'a:=1'),
        ('--enable-rosout-logs', None),
        ('-r', 'b:=c'),
        ('--params-file', 'f.yaml'),
        ('-p', None),
    ]
