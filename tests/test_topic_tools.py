"""``bcg topic list / echo / hz`` against a real graph: ``bcg replay --rate 1`` on its own
domain, joined with ``--run ID`` and ``--domain N``."""

from __future__ import annotations

import json
import re
import signal
import subprocess

import pytest
from helpers import ROOT, bcg, start_bcg, stop_processes, wait_until

import bcg_msgs_py as bm
from bcg_nodes.echo import echo_record

pytestmark = [pytest.mark.cli, pytest.mark.slow]

SAMPLE = ROOT / 'bags' / 'representative'


@pytest.fixture(scope='module')
def replay():
    """A replay in real time (150 s of bag: longer than these tests) and its domain."""
    proc = start_bcg('replay', SAMPLE, '--rate', '1')
    line = proc.stderr.readline()
    found = re.search(r'DDS domain (\d+)', line)
    assert found, line
    yield found.group(1)
    stop_processes([proc])


def _bag_chunks() -> dict[int, object]:
    """The bag's pressure chunks by first sample index."""
    return {m.msg.first_sample_index: m.msg for m in bm.read_messages(SAMPLE)}


def test_list_shows_the_graph_topics_with_types(replay):
    done = bcg('topic', 'list', '--json', '--run', replay, timeout=60)
    assert done.returncode == 0, done.stderr
    topics = {t['topic']: t['types'] for t in json.loads(done.stdout)['topics']}
    assert topics['/bp/aortic'] == [bm.PRESSURE_CHUNK]
    assert topics['/bcg/force'] == [bm.FORCE_CHUNK]
    assert topics['/bcg/limb'] == [bm.LIMB_BCG_CHUNK]
    assert topics['/bcg/beats'] == [bm.BEAT_FEATURES]
    plain = bcg('topic', 'list', '-t', '--domain', replay, timeout=60)
    assert plain.returncode == 0 and plain.stderr == '', plain.stderr
    assert f'/bp/aortic [{bm.PRESSURE_CHUNK}]' in plain.stdout.splitlines()
    names = bcg('topic', 'list', '--domain', replay, timeout=60).stdout.splitlines()
    assert '/bcg/limb' in names and '[' not in ''.join(names)


def test_echo_prints_what_bcg_echo_prints_for_the_same_chunks(replay):
    done = bcg('topic', 'echo', '/bp/aortic', '--count', '2', '--json', '--run', replay, timeout=60)
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(lines) == 2
    chunks = _bag_chunks()
    for line in lines:
        assert line['topic'] == '/bp/aortic' and line['type'] == bm.PRESSURE_CHUNK
        sent = chunks[line['msg']['first_sample_index']]
        want = echo_record('/bp/aortic', bm.PRESSURE_CHUNK, 0, sent)['msg']
        assert line['msg'] == json.loads(json.dumps(want))
    first, second = (line['msg'] for line in lines)
    assert second['first_sample_index'] == first['first_sample_index'] + first['p0_inlet']['n']


def test_hz_is_the_true_rate(replay):
    """The bag: 50-sample chunks at 500 Hz, played in real time: 10 msg/s, 500 samples/s."""
    chunk = next(iter(_bag_chunks().values()))
    n = len(chunk.p0_inlet)
    # 8 s: room for discovery on a loaded machine before the 20 messages of the window
    done = bcg('topic', 'hz', '/bp/aortic', '--json', '--timeout', '8', '--domain', replay)
    assert done.returncode == 4, done.stderr
    assert done.stderr.strip().count('\n') == 0 and '--timeout' in done.stderr
    last = json.loads(done.stdout.splitlines()[-1])
    assert last['rate_hz'] == pytest.approx(chunk.sample_rate / n, rel=0.2)
    assert last['samples_per_s'] == pytest.approx(chunk.sample_rate, rel=0.2)
    assert 0 < last['period_min_s'] <= n / chunk.sample_rate <= last['period_max_s']
    assert last['window'] >= 20


def test_nothing_received_is_exit_4_and_one_line(replay):
    for tool in ('echo', 'hz'):
        done = bcg('topic', tool, '/no/such', '--timeout', '1', '--json', '--domain', replay)
        assert done.returncode == 4 and done.stdout == ''
        assert len(done.stderr.strip().splitlines()) == 1 and '/no/such' in done.stderr


def test_ctrl_c_is_exit_0(replay):
    proc = start_bcg('topic', 'hz', '/bp/aortic', '--domain', replay, stdout=subprocess.PIPE)
    try:
        assert 'average rate' in proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        wait_until(lambda: proc.poll() is not None, 10, 'hz did not stop on Ctrl-C')
        assert proc.returncode == 0, proc.stderr.read()
    finally:
        stop_processes([proc])
