"""``bcg param list|get|set|dump`` against live nodes: ``bcg node`` processes on real DDS (the
test session's domain), the command in subprocesses. A value set through the command takes
effect in the node (its /diagnostics counts the update; get returns it), a refused one leaves
the old value, a dump loads back with ``--params-file``."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from helpers import bcg, one_error_line, start_bcg, stop_processes, wait_until

from bcg_nodes.core.body import BodyParams

CLI = pytest.mark.cli
DEFAULT_M1 = BodyParams().m1
TIMEOUT = 60


def _param(*args: object) -> subprocess.CompletedProcess:
    return bcg('param', *args, '--timeout', 20, timeout=TIMEOUT)


def _start_body(tmp_path: Path, *ros_args: str) -> subprocess.Popen:
    """A ``bcg node body`` process, once its parameter services answer."""
    log = (tmp_path / 'body.log').open('a')
    proc = start_bcg('node', 'body', '--ros-args', *ros_args, stderr=log)
    ns = next((a.split(':=')[1] for a in ros_args if a.startswith('__ns:=')), '')
    wait_until(
        lambda: _param('get', f'{ns}/body', 'm1').returncode == 0,
        TIMEOUT,
        'body never answered',
        alive=[proc],
        interval=0.2,
    )
    return proc


@pytest.fixture
def body(tmp_path: Path) -> Iterator[subprocess.Popen]:
    proc = _start_body(tmp_path)
    yield proc
    stop_processes([proc])


@CLI
@pytest.mark.slow  # a node process and five commands: ~13 s
def test_set_takes_effect_and_a_refused_value_keeps_the_old_one(body, tmp_path: Path) -> None:
    got = _param('get', 'body', 'm1')
    assert got.returncode == 0 and float(got.stdout) == DEFAULT_M1, got.stderr
    new = DEFAULT_M1 + 3.5
    done = _param('set', '/body', 'm1', f'{new}')
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f'/body m1: {DEFAULT_M1!r} -> {new!r}'
    assert float(_param('get', 'body', 'm1').stdout) == new
    refused = _param('set', 'body', 'm1', '-3')
    one_error_line(refused, 1, '/body refused m1 = -3', '> 0 (kg)', f'm1 stays {new!r}')
    assert float(_param('get', 'body', 'm1').stdout) == new
    log = (tmp_path / 'body.log').read_text()
    assert 'refused m1 = -3.0' in log, log  # the node itself judged it


@CLI
def test_an_integer_for_a_float_parameter_is_that_float(body) -> None:
    res = _param('set', 'body', 'k5', '900000', '--json')
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out['value'] == 900000.0 and isinstance(out['value'], float)
    assert out['old_value'] == BodyParams().k5


@CLI
@pytest.mark.parametrize(
    ('args', 'says'),
    [
        (('set', 'body', 'qos_depth', '5'), ('read-only', 'qos_depth stays 1000')),
        (('set', 'body', 'm11', '5'), ('/body has no parameter m11 (did you mean m1?)',)),
        (('get', 'body', 'mass'), ('/body has no parameter mass',)),
        (('set', 'body', 'm1', 'heavy'), ('refused m1 = heavy', 'type')),
    ],
)
def test_refusals_are_one_line_naming_the_reason(body, args: tuple, says: tuple) -> None:
    one_error_line(_param(*args), 1, *says)


@CLI
def test_an_absent_node_names_the_nodes_there(body) -> None:
    res = bcg('param', 'get', 'bdy', 'm1', '--timeout', '20', timeout=TIMEOUT)
    one_error_line(res, 1, 'no node /bdy', '(did you mean /body?)', 'the nodes there: ', '/body')


@CLI
def test_list_json_is_one_object_with_every_parameter(body) -> None:
    res = _param('list', 'body', '--json')
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out['node'] == '/body'
    by_name = {p['name']: p for p in out['parameters']}
    assert set(BodyParams.names()) <= set(by_name)
    assert by_name['m1'] == {
        'name': 'm1',
        'type': 'float',
        'read_only': False,
        'description': by_name['m1']['description'],
        'value': DEFAULT_M1,
    }
    assert 'kg' in by_name['m1']['description']
    assert by_name['qos_depth']['read_only'] is True
    text = _param('list', 'body')
    assert [line.split()[0] for line in text.stdout.splitlines()] == sorted(by_name)


@CLI
@pytest.mark.slow  # two node processes and seven commands: ~20 s
def test_dump_loads_back_with_params_file(tmp_path: Path) -> None:
    """dump writes the ros2 param dump layout; a new node started from it has the values."""
    proc = _start_body(tmp_path)
    try:
        new = DEFAULT_M1 * 1.25
        assert _param('set', 'body', 'm1', f'{new}').returncode == 0
        listed = {
            p['name']: p['value']
            for p in json.loads(_param('list', 'body', '--json').stdout)['parameters']
        }
        out = tmp_path / 'body.yaml'
        res = _param('dump', 'body', '--out', out)
        assert res.returncode == 0 and res.stdout == '', res.stderr
        again = _param('dump', 'body', '--out', out)
        one_error_line(again, 1, 'already exists', '--overwrite')
        printed = _param('dump', 'body')
        assert printed.stdout == out.read_text()
    finally:
        stop_processes([proc])
    data = yaml.safe_load(out.read_text())
    assert list(data) == ['/body'] and list(data['/body']) == ['ros__parameters']
    assert data['/body']['ros__parameters'] == listed
    proc = _start_body(tmp_path, '--params-file', str(out))
    try:
        assert float(_param('get', 'body', 'm1').stdout) == new
    finally:
        stop_processes([proc])


@CLI
@pytest.mark.slow  # a node process and four commands: ~10 s
def test_a_namespaced_node(tmp_path: Path) -> None:
    proc = _start_body(tmp_path, '-r', '__ns:=/subj01')
    try:
        new = DEFAULT_M1 + 1.0
        assert _param('set', 'body', 'm1', f'{new}', '--namespace', 'subj01').returncode == 0
        got = _param('get', '/subj01/body', 'm1', '--json')
        assert json.loads(got.stdout) == {'node': '/subj01/body', 'name': 'm1', 'value': new}
        res = bcg('param', 'get', 'body', 'm1', '--timeout', '20', timeout=TIMEOUT)
        one_error_line(res, 1, 'no node /body', '(did you mean /subj01/body?)')
    finally:
        stop_processes([proc])


@pytest.mark.ros
def test_a_node_without_parameter_services_is_timeout_exit_4(context) -> None:
    """The node is in the graph but never answers: ``--timeout`` ends it, exit 4, one line."""
    from rclpy.node import Node

    node = Node('mute', context=context, start_parameter_services=False)
    try:  # 10 s: room for the discovery of the node under load (a CI run beside other
        # work found no /mute within 3 s and said so instead)
        res = bcg('param', 'get', 'mute', 'x', '--timeout', '10', timeout=TIMEOUT)
    finally:
        node.destroy_node()
    one_error_line(res, 4, 'stopped by --timeout', '/mute offers no parameter services')


@CLI
def test_no_such_run_is_one_line() -> None:
    res = bcg('param', 'list', 'body', '--run', '9999', timeout=TIMEOUT)
    one_error_line(res, 1, "no live run '9999'")


@pytest.mark.ros
def test_the_node_counts_the_update_it_took_and_the_one_it_refused(body) -> None:
    """The node's own /diagnostics (read by bcg up's listen-only watch): the accepted value
    reached its on_parameters (``parameter_updates``), the refused one its check."""
    import os

    from bcg_nodes.launch import GraphWatch

    with GraphWatch(int(os.environ['ROS_DOMAIN_ID'])) as watch:
        assert watch.spin(TIMEOUT, lambda: '/body' in watch.values)
        assert watch.counter('/body', 'parameter_updates') == 0
        assert _param('set', 'body', 'm1', f'{DEFAULT_M1 * 2}').returncode == 0
        assert watch.spin(TIMEOUT, lambda: watch.counter('/body', 'parameter_updates') == 1)
        assert _param('set', 'body', 'm1', '0').returncode == 1
        assert watch.spin(TIMEOUT, lambda: watch.counter('/body', 'parameter_updates_refused') == 1)
        assert watch.counter('/body', 'parameter_updates') == 1
