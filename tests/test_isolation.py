"""Runs side by side never mix their data: each in-process graph takes a DDS domain of its own.

Two ``bcg replay --record`` started together on one machine with the same environment
(``ROS_DOMAIN_ID=0``, or unset: two ``make demo``) each record and report only their own bag;
two harness Graphs in two processes each receive only their own pressure; ``bcg monitor
--run`` watches the run chosen and nothing else; a run killed with SIGKILL leaves its domain
free. The allocator itself (:mod:`bcg_nodes.domains`) is tested on a lock directory of the
test's own.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import start_bcg, start_python, stop_processes, wait_until

import bcg_msgs_py as bm
from bcg_nodes import domains
from bcg_nodes.bags import write_pressure
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.topics import BEATS, PRESSURE

FS = 500.0
HEART_RATES = (60.0, 100.0)
"""bpm of the two bags: their beats last 1.0 s and 0.6 s."""
SIGNALS = ('p0_inlet', 'p1_arch', 'p2_outlet')
ANNOUNCED = re.compile(r'bcg monitor --run (\d+)')


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> dict[float, Path]:
    """Two 10 s BP bags at 500 Hz, one per heart rate."""
    made = {}
    for hr in HEART_RATES:
        waves = simulate(
            Subject(heart_rate_bpm=hr),
            FS,
            10.0,
            first_onset=0.3,
            variability=Variability.typical(),
            rng=int(hr),
        )
        path = tmp_path_factory.mktemp('bags') / f'hr{hr:g}'
        with bm.BagWriter(path) as writer:
            write_pressure(writer, waves.p0, waves.p1, waves.p2, FS)
        made[hr] = path
    return made


def _user_environment(monkeypatch: pytest.MonkeyPatch, domain: str | None) -> None:
    """The environment of a user's shell: ``ROS_DOMAIN_ID`` as given (or unset), not this
    test session's run domain (the commands started from here inherit it)."""
    monkeypatch.delenv(domains.RUN_DOMAIN_ENV, raising=False)
    if domain is None:
        monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    else:
        monkeypatch.setenv('ROS_DOMAIN_ID', domain)


def _announced(stderr: str) -> int:
    """The domain a replay named on stderr."""
    found = ANNOUNCED.search(stderr)
    assert found, stderr
    return int(found.group(1))


def _announced_by(proc: subprocess.Popen) -> int:
    """The domain a running replay names on stderr (once its graph is built)."""
    lines = []
    while line := proc.stderr.readline():
        lines.append(line)
        if ANNOUNCED.search(line):
            return _announced(line)
    raise AssertionError(f'the replay ended without naming its domain: {"".join(lines)}')


def _domain_of(proc: subprocess.Popen) -> int | None:
    """The domain a running process holds (:func:`bcg_nodes.domains.runs`), if any."""
    return next((r.domain_id for r in domains.runs() if r.pid == proc.pid), None)


def _pressure(path: Path) -> bm.StreamReport:
    return bm.read_stream(path, bm.PRESSURE_CHUNK, PRESSURE)


def _assert_same_pressure(got: bm.StreamReport, bag: Path) -> None:
    """``got`` is exactly the bag's pressure stream: one segment, every sample equal."""
    want = _pressure(bag)
    assert (got.duplicate_chunks, got.overlapping_samples, got.gaps) == (0, 0, []), got
    assert len(got.segments) == 1, got.segments
    seg, ref = got.segments[0], want.segments[0]
    assert seg.first_sample_index == ref.first_sample_index
    for name in SIGNALS:
        np.testing.assert_array_equal(seg.signals[name], ref.signals[name], err_msg=name)


# --- two replays side by side ---------------------------------------------------------------


@pytest.mark.cli
@pytest.mark.slow
@pytest.mark.parametrize('env_domain', ['0', None], ids=['ROS_DOMAIN_ID=0', 'unset'])
def test_replays_side_by_side_record_and_report_only_their_own(
    bags, tmp_path, monkeypatch, env_domain
):
    _user_environment(monkeypatch, env_domain)
    # at twice real time, so that the two 5 s runs overlap however the starts are scheduled
    procs = {
        hr: start_bcg(
            *('replay', bags[hr], '--record', tmp_path / f'hr{hr:g}', '--json', '--rate', '2'),
            stdout=subprocess.PIPE,
        )
        for hr in HEART_RATES
    }
    done = {hr: p.communicate(timeout=180) for hr, p in procs.items()}
    for hr, p in procs.items():
        assert p.returncode == 0, done[hr][1]
    ids = {hr: _announced(err) for hr, (_, err) in done.items()}
    assert len(set(ids.values())) == 2 and int(env_domain or 0) not in ids.values(), ids
    spans = []
    for hr in HEART_RATES:
        recording = tmp_path / f'hr{hr:g}' / 'bag'
        _assert_same_pressure(_pressure(recording), bags[hr])
        info = bm.bag_info(recording)
        want = bm.bag_info(bags[hr])
        count = {t.topic: t.count for t in info.topics}
        assert count[PRESSURE] == next(t.count for t in want.topics) + 1  # + end marker
        spans.append((info.start_ns, info.end_ns))
        beats = [m.msg for m in bm.read_messages(recording, topics=[BEATS])]
        durations = [b.duration for b in beats if b.valid]
        assert durations and np.all(np.abs(np.array(durations) - 60.0 / hr) < 0.1), durations
        summary = json.loads(done[hr][0].splitlines()[-1])['summary']
        assert abs(summary['heart_rate_bpm']['mean'] - hr) < 3.0, summary['heart_rate_bpm']
    (a0, a1), (b0, b1) = spans
    assert a0 < b1 and b0 < a1, f'the two replays did not overlap in time: {spans}'


# --- two harness graphs in two processes ------------------------------------------------------

GRAPH_SCRIPT = """
import hashlib, json, sys
import numpy as np
from bcg_nodes.harness import Graph
from bcg_nodes.topics import BEATS, PRESSURE
with Graph(params={'bp_playback': {'bag': sys.argv[1], 'rate': 0.0}}) as g:
    result = g.run(timeout=120)
    stream = result.chunks(PRESSURE)
    seg = stream.segments[0]
    print(json.dumps({
        'domain': g.domain_id,
        'segments': len(stream.segments),
        'duplicates': stream.duplicate_chunks,
        'first': seg.first_sample_index,
        'sha': {k: hashlib.sha256(np.ascontiguousarray(v, float).tobytes()).hexdigest()
                for k, v in seg.signals.items()},
        'durations': [b.duration for b in result.messages.get(BEATS, []) if b.valid],
    }))
"""


@pytest.mark.cli
def test_two_harness_graphs_side_by_side_each_get_only_their_own(bags, monkeypatch):
    _user_environment(monkeypatch, '0')
    procs = {
        hr: start_python('-c', GRAPH_SCRIPT, bags[hr], stdout=subprocess.PIPE) for hr in HEART_RATES
    }
    done = {hr: p.communicate(timeout=180) for hr, p in procs.items()}
    outs = {}
    for hr, p in procs.items():
        assert p.returncode == 0, done[hr][1]
        outs[hr] = json.loads(done[hr][0].splitlines()[-1])
    assert outs[60.0]['domain'] != outs[100.0]['domain'], outs
    for hr, out in outs.items():
        seg = _pressure(bags[hr]).segments[0]
        want = {
            k: hashlib.sha256(np.ascontiguousarray(seg.signals[k], float).tobytes()).hexdigest()
            for k in SIGNALS
        }
        assert (out['segments'], out['duplicates'], out['first']) == (1, 0, 0), out
        assert {k: out['sha'][k] for k in SIGNALS} == want
        assert out['durations'] and np.all(np.abs(np.array(out['durations']) - 60.0 / hr) < 0.1)


# --- watching one run -----------------------------------------------------------------------


@pytest.mark.cli
@pytest.mark.slow
def test_monitor_run_watches_the_chosen_run_only_and_ends_with_it(bags, tmp_path, monkeypatch):
    _user_environment(monkeypatch, '0')
    slow, other = HEART_RATES
    watched = start_bcg('replay', bags[slow], '--rate', '2', '--record', tmp_path / 'watched')
    beside = start_bcg('replay', bags[other], '--rate', '2')
    monitor = None
    try:
        # the run's lease is taken before its graph is built: watch it from the start
        wait_until(lambda: _domain_of(watched) is not None, 30, alive=[watched])
        domain_id = _domain_of(watched)
        monitor = start_bcg('monitor', '--run', str(domain_id), '--json', stdout=subprocess.PIPE)
        out, err = monitor.communicate(timeout=60)  # it ends when the watched run ends
        assert monitor.returncode == 0, err
        assert f'run {domain_id} ended' in err, err
        assert watched.wait(timeout=30) == 0, watched.stderr.read()
    finally:
        stop_processes([p for p in (watched, beside, monitor) if p is not None])
    snapshots = [json.loads(line) for line in out.splitlines()]
    pressure = [s['topics'][PRESSURE] for s in snapshots if PRESSURE in s['topics']]
    assert pressure and max(p['messages'] for p in pressure) > 0, snapshots[-1]
    assert all(not p['duplicates'] and not p['reordered'] for p in pressure), pressure
    beats = [s['beats'][BEATS] for s in snapshots if BEATS in s['beats']]
    assert beats and all(abs(b['duration_s'] - 60.0 / slow) < 0.1 for b in beats), beats
    # the monitor only listened: nothing of it in the watched run's recording
    statuses = bm.read_messages(tmp_path / 'watched' / 'bag', topics=['/diagnostics'])
    names = {s.name for m in statuses for s in m.msg.status}
    assert names and not any('monitor' in n for n in names), names


# --- the lock of a killed run ---------------------------------------------------------------


@pytest.mark.cli
def test_a_killed_runs_domain_is_free_for_the_next_run(bags, monkeypatch):
    _user_environment(monkeypatch, '0')
    run = start_bcg('replay', bags[60.0], '--rate', '1')
    try:
        domain_id = _announced_by(run)
        holder = domains.holder(domain_id)
        assert holder is not None and holder.pid == run.pid, holder
        assert holder.details['bag'] == str(bags[60.0])
        assert domain_id in [r.domain_id for r in domains.runs()]
        with pytest.raises(ParameterError, match='held by a run'):
            domains.claim(domain_id)
        run.send_signal(signal.SIGKILL)
        assert run.wait(timeout=10) == -signal.SIGKILL
    finally:
        stop_processes([run])
    assert domains.holder(domain_id) is None
    with domains.claim(domain_id, {'test': 'after SIGKILL'}) as lease:
        assert lease.held and domains.holder(domain_id).pid == os.getpid()


@pytest.mark.cli
def test_replay_refuses_a_domain_another_run_holds(bags, tmp_path):
    with domains.allocate({'test': 'holder'}) as lease:
        done = subprocess.run(
            [sys.executable, '-m', 'bcg_nodes.cli', 'replay', str(bags[60.0])]
            + ['--domain', str(lease.domain_id)],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f'domain {lease.domain_id} is held by a run' in lines[0], lines


# --- the allocator --------------------------------------------------------------------------


def _free_candidates(n: int) -> list[int]:
    """``n`` domain ids near the top of the range that no DDS participant uses now."""
    free = [d for d in reversed(domains.RUN_DOMAINS) if not domains.domain_in_use(d)]
    assert len(free) >= n
    return sorted(free[:n])


@pytest.mark.unit
def test_two_allocations_in_one_process_get_different_domains(tmp_path, monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    ids = _free_candidates(3)
    with (
        domains.allocate(candidates=ids, directory=tmp_path) as a,
        domains.allocate(candidates=ids, directory=tmp_path) as b,
    ):
        assert (a.domain_id, b.domain_id) == (ids[0], ids[1])
        assert [r.domain_id for r in domains.runs(directory=tmp_path)] == ids[:2]
        assert domains.holder(a.domain_id, directory=tmp_path).pid == os.getpid()
    assert domains.runs(directory=tmp_path) == []
    with domains.allocate(candidates=ids, directory=tmp_path) as c:  # released: reused
        assert c.domain_id == ids[0]


@pytest.mark.unit
def test_a_stale_lock_file_is_reused_and_rewritten(tmp_path, monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    ids = _free_candidates(2)
    stale = {'domain_id': ids[0], 'pid': 999999, 'command': 'killed', 'started': 1.0}
    (tmp_path / f'{ids[0]}.lock').write_text(json.dumps(stale))
    assert domains.holder(ids[0], directory=tmp_path) is None  # nobody holds its lock
    with domains.allocate({'bag': 'b'}, candidates=ids, directory=tmp_path) as lease:
        assert lease.domain_id == ids[0]
        record = json.loads((tmp_path / f'{ids[0]}.lock').read_text())
        assert record['pid'] == os.getpid() and record['details'] == {'bag': 'b'}


@pytest.mark.unit
def test_the_environment_domain_and_domains_in_use_are_skipped(tmp_path, monkeypatch):
    ids = _free_candidates(3)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(ids[0]))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(('0.0.0.0', 7400 + 250 * ids[1] + 10))  # a participant's discovery port
        assert domains.domain_in_use(ids[1])
        with domains.allocate(candidates=ids, directory=tmp_path) as lease:
            assert lease.domain_id == ids[2]
        with pytest.raises(OSError, match='no free DDS domain'):
            domains.allocate(candidates=ids[:2], directory=tmp_path)


@pytest.mark.unit
def test_claim_takes_a_chosen_domain_unless_a_run_holds_it(tmp_path):
    with domains.claim(7, {'why': 'chosen'}, directory=tmp_path) as lease:
        assert domains.holder(7, directory=tmp_path).details == {'why': 'chosen'}
        with pytest.raises(ParameterError, match='held by a run'):
            domains.claim(7, directory=tmp_path)
    assert not lease.held and domains.holder(7, directory=tmp_path) is None
    with pytest.raises(ParameterError, match='out of range'):
        domains.claim(233, directory=tmp_path)


HOLDER_SCRIPT = """
import sys, time
from pathlib import Path
from bcg_nodes import domains
lease = domains.allocate(candidates=[int(sys.argv[2])], directory=Path(sys.argv[1]))
print(lease.domain_id, flush=True)
time.sleep(60)
"""


@pytest.mark.cli
def test_a_lock_held_by_a_live_process_is_skipped(tmp_path, monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    ids = _free_candidates(2)
    child = start_python('-c', HOLDER_SCRIPT, tmp_path, ids[0], stdout=subprocess.PIPE)
    try:
        assert child.stdout.readline().strip() == str(ids[0]), child.stderr.read()
        assert domains.holder(ids[0], directory=tmp_path).pid == child.pid
        with domains.allocate(candidates=ids, directory=tmp_path) as lease:
            assert lease.domain_id == ids[1]
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        deadline = time.monotonic() + 5
        while domains.holder(ids[0], directory=tmp_path) and time.monotonic() < deadline:
            time.sleep(0.01)
        with domains.allocate(candidates=ids, directory=tmp_path) as lease:
            assert lease.domain_id == ids[0]
    finally:
        stop_processes([child])


@pytest.mark.unit
def test_this_test_session_holds_a_run_domain_of_its_own():
    own = domains.process_domain()
    assert own is not None and str(own) == os.environ['ROS_DOMAIN_ID']
    assert own in domains.RUN_DOMAINS
    assert domains.holder(own).pid == os.getpid()
