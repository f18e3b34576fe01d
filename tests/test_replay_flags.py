"""``bcg replay``'s ``ros2 bag play`` flags: ``--start-offset``, ``--duration``, ``--loop``,
``--clock [HZ]``, ``--namespace`` / ``--topic``, and ``--timeout`` with its partial summary.

Each runs the real command (a subprocess, its own DDS domain) on the shipped bags and reads
back what it printed and recorded; the playback's ``duration_s`` also on a real rclpy graph.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

import bcg_msgs_py as bm
from bcg_nodes.harness import Graph
from bcg_nodes.topics import BEATS, CLOCK, PRESSURE
from tests.helpers import ROOT, bcg

SAMPLE = ROOT / 'bags' / 'representative'
COHORT = ROOT / 'bags' / 'cohort'


def _first_chunk(bag: Path, topic: str | None = None) -> bm.Chunk:
    """The first pressure chunk of ``bag`` (its stamp and sample rate)."""
    item = next(iter(bm.read_messages(bag, topics=[topic or PRESSURE])))
    return item.msg


def _stderr_lines(done: subprocess.CompletedProcess) -> list[str]:
    """stderr without the progress lines (``replay: ...``) and the nodes' log."""
    lines = done.stderr.replace('\r', '\n').splitlines()
    return [x for x in lines if x.strip() and not x.startswith(('replay:', '[INFO]', '[WARN]'))]


@pytest.mark.cli
def test_start_offset_and_duration_play_only_that_part(tmp_path):
    """--start-offset 2 --duration 5: the samples are 5 s x fs, stamped in [start+2, start+7)
    s of the bag's data, and every beat recorded lies in that span."""
    first = _first_chunk(SAMPLE)
    fs, t0 = float(first.sample_rate), bm.stamp_to_ns(first.header.stamp) / 1e9
    done = bcg(
        'replay', SAMPLE, '--start-offset', 2, '--duration', 5, '--record', tmp_path, '--json'
    )
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout)
    assert report['complete'] is True and report['played']['samples'] == round(5 * fs)
    stream = bm.read_stream(tmp_path / 'bag', bm.PRESSURE_CHUNK, PRESSURE)
    assert stream.gaps == [] and stream.n_samples == round(5 * fs)
    seg = stream.segments[0]
    start = seg.start_ns / 1e9
    assert start == pytest.approx(t0 + 2.0, abs=0.5 / fs)
    assert start + seg.n_samples / fs == pytest.approx(t0 + 7.0, abs=1.0 / fs)
    beats = [m.msg for m in bm.read_messages(tmp_path / 'bag', topics=[BEATS])]
    assert len(beats) == report['summary']['beats'] >= 3
    for b in beats:
        assert t0 + 2.0 <= b.onset_time and b.onset_time + b.duration <= t0 + 7.0 + 1e-9, b


@pytest.mark.ros
def test_playback_duration_s_ends_the_stream_there(tmp_path):
    """The node's ``duration_s``: 3.3 s of data from 1.5 s in, re-chunked to 100 samples, then
    the end marker (the last chunk partial)."""
    first = _first_chunk(SAMPLE)
    fs = float(first.sample_rate)
    params = {
        'bp_playback': {
            'bag': str(SAMPLE),
            'rate': 0.0,
            'chunk_size': 100,
            'start_offset_s': 1.5,
            'duration_s': 3.3,
            'wait_for_subscribers': 0,
        }
    }
    with Graph(nodes=('bp_playback',), params=params, collect=(PRESSURE,)) as g:
        assert g.spin_until(lambda: g.nodes['bp_playback'].finished, timeout=30)
        g.spin_until(lambda: any(len(m.p0_inlet) == 0 for m in g.messages[PRESSURE]), 5)
    msgs = g.messages[PRESSURE]
    assert len(msgs[-1].p0_inlet) == 0  # the end of the stream
    report = bm.join_chunks(msgs[:-1], msgtype=bm.PRESSURE_CHUNK)
    assert report.gaps == [] and report.n_samples == round(3.3 * fs)
    assert msgs[0].first_sample_index == first.first_sample_index + round(1.5 * fs)
    assert [len(m.p0_inlet) for m in msgs[:-2]] == [100] * (len(msgs) - 2)


@pytest.mark.cli
@pytest.mark.parametrize('hz', [None, 20.0], ids=['per-chunk', '20Hz'])
def test_clock(tmp_path, hz):
    """Without --clock, /clock once per pressure chunk at its stamp; --clock 20 at 20 Hz of
    wall time: over 3 s of data at --rate 1 about 60, the time never going back, within the
    data played."""
    first = _first_chunk(SAMPLE)
    t0 = bm.stamp_to_ns(first.header.stamp) / 1e9
    rate = ['--rate', 1] if hz else []
    clock = ['--clock', hz] if hz else []
    done = bcg('replay', SAMPLE, '--duration', 3, *rate, *clock, '--record', tmp_path, '--json')
    assert done.returncode == 0, done.stderr[-2000:]
    bag = tmp_path / 'bag'
    times = [
        m.msg.clock.sec + m.msg.clock.nanosec * 1e-9 for m in bm.read_messages(bag, topics=[CLOCK])
    ]
    assert times == sorted(times) and t0 <= times[0] and times[-1] <= t0 + 3.0 + 1e-6
    if hz is None:
        chunks = json.loads(done.stdout)['played']['chunks']
        assert len(times) == chunks
    else:
        assert 0.7 * hz * 3.0 <= len(times) <= 1.15 * hz * 3.0, len(times)


@pytest.mark.cli
@pytest.mark.slow
@pytest.mark.parametrize('as_json', [True, False], ids=['json', 'table'])
def test_loop_until_timeout_prints_a_partial_summary(tmp_path, as_json):
    """--loop --duration 2 --timeout 8: the replay plays the 2 s again and again until the
    timeout, then exits 4 with ONE line on stderr and the summary of the beats so far on
    stdout, marked partial (JSON: complete false and why)."""
    fs = float(_first_chunk(SAMPLE).sample_rate)
    args = ['--loop', '--duration', 2, '--timeout', 8, '--record', tmp_path]
    done = bcg('replay', SAMPLE, *args, *(['--json'] if as_json else []), timeout=120)
    assert done.returncode == 4, done.stderr[-2000:]
    lines = _stderr_lines(done)
    assert len(lines) == 1 and 'stopped by --timeout 8 s after' in lines[0], lines
    assert 'passes' in lines[0] and 'marked incomplete' in lines[0]
    assert 'stopped by --timeout' in bm.bag_info(tmp_path / 'bag').incomplete
    recorded = sum(1 for _ in bm.read_messages(tmp_path / 'bag', topics=[BEATS]))
    if as_json:
        report = json.loads(done.stdout)
        assert (
            report['complete'] is False
            and 'stopped by --timeout 8 s' in (report['incomplete_reason'])
        )
        assert report['played']['samples'] > 2 * 2 * fs  # more than two passes
        assert report['summary']['beats'] > 2 * 2  # more than two passes' beats
        assert report['recording']['complete'] is False
        assert report['summary']['beats'] >= recorded
    else:
        out = done.stdout
        assert 'partial: the replay was stopped by --timeout 8 s' in out
        assert 'interval (ms)' in out and 'limb BCG from the ROS graph' in out
        beats = int(out.split('\nbeats: ')[1].split(' ')[0])
        assert beats > 2 * 2 and beats >= recorded


@pytest.mark.cli
def test_namespace_plays_that_subject_as_topic_does():
    """--namespace NS plays NS/bp/aortic, as --topic /NS/bp/aortic does; both at once are a
    usage error; a namespace the bag lacks is one line, exit 1."""
    ns = next(
        t.topic.split('/')[1] for t in bm.bag_info(COHORT).topics if t.topic.endswith(PRESSURE)
    )
    topic = f'/{ns}{PRESSURE}'
    fs = float(_first_chunk(COHORT, topic).sample_rate)
    reports = [
        json.loads(bcg('replay', COHORT, *sel, '--duration', 4, '--json').stdout)
        for sel in (['--namespace', ns], ['--topic', topic])
    ]
    assert reports[0]['played'] == {
        **reports[1]['played'],
        'wall_s': reports[0]['played']['wall_s'],
    }
    assert reports[0]['played']['samples'] == round(4 * fs)
    assert reports[0]['summary']['beats'] == reports[1]['summary']['beats'] >= 2
    both = bcg('replay', COHORT, '--namespace', ns, '--topic', topic)
    assert both.returncode == 2 and 'not allowed with' in both.stderr
    missing = bcg('replay', COHORT, '--namespace', 'nobody', '--duration', 1)
    assert missing.returncode == 1 and '/nobody/bp/aortic' in missing.stderr


@pytest.mark.cli
@pytest.mark.slow
def test_loop_until_ctrl_c_prints_a_partial_summary(tmp_path):
    """--loop until Ctrl-C: exit 130 and one line on stderr, as any Ctrl-C, and the summary of
    the beats so far on stdout first, marked partial."""
    import signal
    import time

    from tests.helpers import start_bcg, stop_processes

    log = tmp_path / 'stderr'
    with open(log, 'w') as err:
        proc = start_bcg(
            'replay', SAMPLE, '--loop', '--duration', 3, stdout=subprocess.PIPE, stderr=err
        )
    try:
        deadline = time.monotonic() + 60
        while not [n for n in re.findall(r'(\d+) beats, ', log.read_text()) if int(n)]:
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        stop_processes([proc])
    done = subprocess.CompletedProcess(proc.args, proc.returncode, out, log.read_text())
    assert done.returncode == 130, done.stderr[-2000:]
    lines = _stderr_lines(done)
    assert len(lines) == 1 and 'interrupted (Ctrl-C)' in lines[0], lines
    assert 'partial: the replay was interrupted (Ctrl-C) after' in out
    assert 'passes)' in out and 'interval (ms)' in out
    assert int(out.split('\nbeats: ')[1].split(' ')[0]) > 0
