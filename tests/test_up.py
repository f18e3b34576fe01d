"""``bcg up`` (the graph as one process per node) and ``bcg node`` (one node as a process):
its help, the node list, and ROS arguments refused in one line. Everything through the
``bcg`` command in subprocesses, on real DDS."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT, bcg, one_error_line, start_bcg, wait_until

import bcg_msgs_py as bm
from bcg_nodes.harness import NODES
from bcg_nodes.topics import BEATS, PRESSURE

CLI = pytest.mark.cli
BAG = ROOT / 'bags' / 'representative'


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
    one_error_line(res, 2, "unknown node 'bdy' (did you mean body?)", 'wave_analysis')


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
    line = one_error_line(res, code, says)
    assert '/src/rcl' not in line and '[rcl]' not in res.stderr, res.stderr


@CLI
def test_arguments_before_ros_args_are_refused() -> None:
    res = bcg('node', 'body', 'm1:=3', timeout=60)
    one_error_line(res, 2, 'unrecognized arguments m1:=3', '--ros-args')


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


# --- bcg up -----------------------------------------------------------------------------------


def _beats(bag: Path) -> list[dict[str, object]]:
    """Every beat of a recording as flat name -> value (the header left out)."""

    def flat(prefix: str, value: object, out: dict[str, object]) -> None:
        if dataclasses.is_dataclass(value):
            for f in dataclasses.fields(value):
                if f.name != 'header':
                    flat(f'{prefix}.{f.name}', getattr(value, f.name), out)
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                flat(f'{prefix}[{i}]', item, out)
        else:
            out[prefix] = value

    beats = []
    for m in bm.read_messages(bag, topics=[BEATS]):
        out: dict[str, object] = {}
        flat('', m.msg, out)
        beats.append(out)
    return beats


def _pids(stderr: str) -> dict[str, int]:
    """node -> pid from bcg up's "up: pid N  NODE" lines."""
    return {m[2]: int(m[1]) for m in re.finditer(r'^up: pid (\d+)\s+(\w+)$', stderr, re.M)}


def _gone(pid: int) -> bool:
    """The process has ended (gone, or a zombie nobody reaped yet)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ('Z', 'X')


@CLI
@pytest.mark.slow  # two runs of the 150 s bag: ~35 s, more on a loaded machine
def test_up_records_the_same_beats_as_replay(tmp_path: Path) -> None:
    """The graph as five processes gives the beats of the graph in one process."""
    up = bcg('up', BAG, '--record', tmp_path / 'up', timeout=300)
    assert up.returncode == 0, up.stderr
    pids = _pids(up.stderr)
    assert set(pids) == {'recorder', 'aorta', 'body', 'wave_analysis', 'bp_playback'}, up.stderr
    assert all(_gone(pid) for pid in pids.values())
    assert 'bcg monitor --run ' in up.stderr and up.stdout == ''
    replay = bcg('replay', BAG, '--record', tmp_path / 'replay', timeout=300)
    assert replay.returncode == 0, replay.stderr
    ours, theirs = _beats(tmp_path / 'up' / 'bag'), _beats(tmp_path / 'replay' / 'bag')
    assert len(ours) == len(theirs) > 100
    for a, b in zip(ours, theirs):
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], float):
                assert np.isclose(a[key], b[key], rtol=1e-9, atol=0.0, equal_nan=True), key
            else:
                assert a[key] == b[key], key
    info = bm.bag_info(tmp_path / 'up' / 'bag')
    assert not info.incomplete
    res = bcg('info', tmp_path / 'up' / 'bag', '--json', timeout=60)
    assert json.loads(res.stdout)['complete'] is True, res.stdout
    assert 'marked incomplete' not in up.stderr
    played = {t.topic: t.count for t in bm.bag_info(BAG).topics}
    assert {t.topic: t.count for t in info.topics}[PRESSURE] == played[PRESSURE] + 1  # + end


@CLI
@pytest.mark.slow  # the graph started, played a few s in real time, stopped: ~20 s
def test_sigint_stops_every_node_and_leaves_a_readable_bag(tmp_path: Path) -> None:
    log = tmp_path / 'up.log'
    up = start_bcg('up', BAG, '--record', tmp_path / 'out', '--rate', '1.0', stderr=log.open('w'))
    try:
        wait_until(lambda: f'{PRESSURE}: starting' in log.read_text(), 120, log.read_text())
        time.sleep(3.0)  # 3 s of the bag played in real time
        up.send_signal(signal.SIGINT)
        code = up.wait(timeout=120)
    finally:
        if up.poll() is None:
            up.kill()
    text = log.read_text()
    assert code == 130, text
    assert 'before the end of' in text.splitlines()[-1], text
    pids = _pids(text)
    assert len(pids) == 5 and all(_gone(pid) for pid in pids.values()), pids
    info = bm.bag_info(tmp_path / 'out' / 'bag')
    counts = {t.topic: t.count for t in info.topics}
    assert 0 < counts[PRESSURE] < {t.topic: t.count for t in bm.bag_info(BAG).topics}[PRESSURE]
    ends = [m for m in bm.read_messages(tmp_path / 'out' / 'bag', topics=['/bcg/limb'])]
    assert len(ends[-1].msg.scale_displacement) == 0  # the stream's end reached the recorder
    # the end markers came, yet the run stopped early: the recording says so
    res = bcg('info', tmp_path / 'out' / 'bag', '--json', timeout=60)
    assert res.returncode == 0, res.stderr
    reason = f'bcg up interrupted (Ctrl-C/SIGTERM) before the end of {BAG}'
    assert json.loads(res.stdout)['complete'] is False, res.stdout
    assert json.loads(res.stdout)['incomplete_reason'] == reason
    assert f'up: the recording {tmp_path / "out" / "bag"} closes marked incomplete: ' in text


@CLI
@pytest.mark.slow  # three nodes started, one refuses its parameter: ~11 s
def test_a_node_that_dies_is_named_and_the_others_stopped(tmp_path: Path) -> None:
    res = bcg('up', BAG, '--param', 'body.m1=-3', timeout=180)
    assert res.returncode == 1, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert re.fullmatch(
        r'bcg up: node body \(pid \d+\) exited with code 1; stopped the others', last
    ), res.stderr
    assert 'm1' in res.stderr  # the node's own line says why
    assert all(_gone(pid) for pid in _pids(res.stderr).values())


@CLI
@pytest.mark.parametrize(
    ('param', 'says'),
    [
        ('bdy.m1=3', 'no node bdy in this graph (did you mean body?)'),
        ('m1=3', 'NODE.NAME=VALUE'),
    ],
)
def test_up_refuses_a_param_for_no_node_in_one_line(param: str, says: str) -> None:
    res = bcg('up', BAG, '--param', param, timeout=60)
    one_error_line(res, 1, says)


@CLI
@pytest.mark.slow  # three nodes started and stopped: ~12 s
def test_up_timeout_is_exit_4_and_one_line(tmp_path: Path) -> None:
    res = bcg('up', '--timeout', '3', timeout=180)
    assert res.returncode == 4, res.stderr
    assert res.stderr.strip().splitlines()[-1] == 'bcg up: stopped by --timeout 3 s'
    pids = _pids(res.stderr)
    assert set(pids) == {'aorta', 'body', 'wave_analysis'}
    assert all(_gone(pid) for pid in pids.values())


@CLI
@pytest.mark.slow  # the graph started, played a few s in real time, stopped: ~20 s
def test_a_timeout_keeps_the_old_recording_it_was_to_replace(tmp_path: Path) -> None:
    """``--timeout`` before the bag's end: the new recording is incomplete, so with
    ``--overwrite`` it is dropped and the old bag stays as it was (as ``bcg replay`` does)."""
    old = tmp_path / 'out' / 'bag'
    shutil.copytree(BAG, old)
    before = sorted((p.name, p.read_bytes()) for p in old.iterdir())
    args = ('--record', tmp_path / 'out', '--overwrite', '--rate', '1.0', '--timeout', '8')
    res = bcg('up', BAG, *args, timeout=180)
    assert res.returncode == 4, res.stderr
    assert res.stderr.strip().splitlines()[-1] == 'bcg up: stopped by --timeout 8 s'
    assert (
        f'up: the new recording is incomplete (bcg up stopped by --timeout 8 s): dropped, '
        f'the old {old} kept' in res.stderr
    ), res.stderr
    assert sorted((p.name, p.read_bytes()) for p in old.iterdir()) == before
    assert not bm.bag_info(old).incomplete


@CLI
def test_the_nodes_stop_when_bcg_up_is_killed(tmp_path: Path) -> None:
    """SIGKILL leaves no time to stop the children: each sees its parent gone and stops."""
    log = tmp_path / 'up.log'
    up = start_bcg('up', stderr=log.open('w'))
    try:
        wait_until(lambda: len(_pids(log.read_text())) == 3, 120, log.read_text())
    finally:
        up.kill()
        up.wait(timeout=30)
    pids = _pids(log.read_text())
    assert len(pids) == 3
    wait_until(lambda: all(_gone(pid) for pid in pids.values()), 30, f'left running: {pids}')


@CLI
@pytest.mark.slow  # four processes started, 20 s for them to end: ~25 s
def test_the_recorder_stops_when_bcg_up_is_killed(tmp_path: Path) -> None:
    """``bcg record`` checks its parent as ``bcg node`` does: it closes its bag, marked
    incomplete with the reason, and ends."""
    log = tmp_path / 'up.log'
    up = start_bcg('up', '--record', tmp_path / 'out', stderr=log.open('w'))
    try:
        wait_until(lambda: len(_pids(log.read_text())) == 4, 120, log.read_text())
    finally:
        up.kill()
        up.wait(timeout=30)
    pids = _pids(log.read_text())
    try:
        wait_until(lambda: all(_gone(pid) for pid in pids.values()), 20, f'left: {pids}')
    finally:
        for pid in pids.values():  # what is left of this test's own processes
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)
    info = bm.bag_info(tmp_path / 'out' / 'bag')  # closed: the normal reader opens it
    assert info.incomplete == f'its parent bcg up (pid {up.pid}) ended'
