"""Reliability: a node of the pipeline restarted in the middle of a stream (issue 8, item 3).

The pipeline aorta -> body -> wave_analysis on real rclpy nodes over real DDS (discovery on
loopback, the test run's own domain). In each case one node runs as its own OS process
(``python -m bcg_nodes.cli node NAME``, as ``bcg node`` does), the rest in this process
(:class:`bcg_nodes.harness.Graph`). The test plays 72 s of generated 500 Hz BP in 50-sample
chunks (stamps and indices of one stream, as ``bp_playback`` does), and at 20 s, with chunks
still in flight, SIGKILLs the node's process. While it is down the pressure keeps coming at
real time (a live source does not wait); a new process is started, and once it is connected
the rest of the stream is played as fast as the graph takes it.

What is expected, and checked:

* the samples the node missed are **one counted gap** downstream (the body's or the wave
  analysis' ``*_gaps`` / ``*_missing_samples`` counters equal the gap in the limb stream);
* **nothing after the restart is lost**: the limb stream's indices are complete from the
  restart point (the first sample the new node handled) to the end, and that point is no
  later than the first chunk published after the new node was connected;
* no NaN anywhere; the output after the restart is the core's output of a stream that
  restarts there: limb BCG equal to the offline filter started at rest at the restart point
  (1e-12 of full scale), beats equal to the offline analyzer fed the same interrupted
  streams (1e-9);
* beats whose span overlaps the missing samples are invalid, the gap named; every beat that
  starts after the restart is valid; once the body filter's start-up transient has decayed
  (3 s) they match the **uninterrupted** offline run: wave times within 0.1 ms (1/20 of a
  sample at 500 Hz), wave-to-wave amplitudes within 0.1 %. Why these bounds: the restarted
  filter differs from the uninterrupted one only by the free response to the state it did
  not have, which decays with the slowest mode's envelope exp(-zeta*omega*t), 2.352 Hz and
  zeta 0.120: e^-1.77t, 5e-3 at 3 s of the initial state error (which is of the order of one
  beat's motion). Measured offline on this data over 350 restart points 10 samples apart
  (samples 10500-14000, every phase of eight beats; the live restarts land in 11000-12700):
  beats starting 0-1 s after the restart 1.6 ms / 3.6 % at worst, 1-2 s 0.45 ms / 0.86 %,
  2-3 s 0.089 ms / 0.17 %, after 3 s 0.015 ms / 0.028 %, so the bounds hold with a margin
  of 3.5-7; the beats inside the transient are checked against 3 ms / 5 %, and the limb
  samples from 3 s after the restart against 1e-3 of full scale (worst 5.1e-4);
* wave_analysis restarted starts a fresh analysis: its first beats come after its streams
  start (a beat that began before one of them is invalid, the reason says so), each beat's
  ``onset_sample_index``, ``onset_time`` and stamp still refer to the stream's sample index
  and time, while ``beat_index`` counts from 0 again (beats since the analysis began).

DDS: a new process is "connected" when (1) its /diagnostics have reached this process (its
writers have matched our readers: Fast DDS announces endpoints in creation order, reliably,
and our /diagnostics reader is the last one created), (2) every writer here on a topic it
reads has matched all the readers the graph shows, its new one included; no fixed sleeps.
A killed process' endpoints stay in the graph until their lease expires; they are not
waited for and do not block the writers here (KEEP_LAST history).
"""

from __future__ import annotations

import math
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import start_bcg, stop_processes
from msgsamples import assert_same_beat

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import WaveAnalyzer
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.harness import Graph
from bcg_nodes.topics import BEATS, FORCE, LIMB, PRESSURE

pytestmark = [pytest.mark.ros, pytest.mark.cli, pytest.mark.slow]

FS = 500.0
SECONDS = 72.0
CHUNK = 50
START_NS = 1_000_000_000  # stamp of sample 0
KILL_AT = round(20.0 * FS)  # samples confirmed downstream before the kill
IN_FLIGHT = round(0.5 * FS)  # published without waiting, just before the kill
SETTLE_S = 3.0  # the body filter's start-up transient (see above)
TIME_TOL_S = 1e-4
AMPLITUDE_TOL = 1e-3
TRANSIENT_TIME_TOL_S = 3e-3  # beats in the first SETTLE_S s after the restart
TRANSIENT_AMPLITUDE_TOL = 0.05
TIMEOUT = 60.0

INPUTS = {'aorta': (PRESSURE,), 'body': (FORCE,), 'wave_analysis': (PRESSURE, LIMB, FORCE)}
OUTPUTS = {'aorta': (FORCE,), 'body': (LIMB,), 'wave_analysis': (BEATS,)}


# --- data and references -------------------------------------------------------------------


@pytest.fixture(scope='module')
def waves():
    return simulate(
        Subject(), FS, SECONDS, first_onset=0.3, variability=Variability.typical(), rng=3
    )


@pytest.fixture(scope='module')
def offline(waves):
    """The uninterrupted run of the same data through the core."""
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    records, spans = sim.features()
    assert spans == [] and all(r.valid for r in records) and len(records) >= 80
    return sim, records


def analyse_streams(p0_segments, limb_segments, force_segments, fs=FS):
    """The core analyzer fed pressure, limb and force segments ``{first index: arrays}``,
    in 50-sample chunks, BCG first (the order does not matter: aligned by index)."""
    a = WaveAnalyzer(fs)
    records = []
    for lo, (x5, a2) in sorted(limb_segments.items()):
        records += a.add_limb(lo, x5, a2)
    for lo, f in sorted(force_segments.items()):
        records += a.add_force(lo, f)
    for lo, p0 in sorted(p0_segments.items()):
        for i in range(0, p0.size, CHUNK):
            records += a.add_pressure(lo + i, p0[i : i + CHUNK])
    return records + a.flush()


def deviation(msg, record):
    """Largest wave-time difference (s) and relative wave-to-wave amplitude difference of a
    received beat against a core record, over the scale, wrist and force signals."""
    dt = da = 0.0
    for name in ('scale', 'wrist', 'force'):
        got, want = getattr(msg, name), getattr(record, name)
        for g, w in zip(got.waves, want.waves):
            assert g.found == w.found, (msg.onset_sample_index, name, g.label)
            if w.found:
                dt = max(dt, abs(g.time_after_onset - w.time_after_onset))
        for g, w in zip(got.pairs, want.pairs):
            assert g.valid == w.valid, (msg.onset_sample_index, name)
            if w.valid:
                dt = max(dt, abs(g.interval - w.interval))
                da = max(da, abs(g.amplitude - w.amplitude) / abs(w.amplitude))
    return dt, da


def span(beat):
    """[lo, hi) of the samples the analyzer reads for a beat: its fractional onset to its
    next onset (onset_time and duration on the stream's time base), 2 samples each side
    (WaveAnalyzer._emit)."""
    onset = beat.onset_time * FS
    return math.floor(onset) - 2, math.ceil(onset + beat.duration * FS) + 3


# --- the rig: a graph here, one node as a process ------------------------------------------


@dataclass
class NodeProcess:
    name: str
    proc: subprocess.Popen
    log: Path
    started_ns: int
    old_gids: dict[str, set[tuple[int, ...]]] = field(default_factory=dict)

    def text(self) -> str:
        return self.log.read_text(errors='replace')[-3000:]


class Rig:
    """The in-process part of a graph, a pressure source, and node processes to kill."""

    def __init__(self, graph: Graph, waves, tmp_path: Path) -> None:
        from bcg_msgs.msg import PressureChunk
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.g, self.w, self.tmp = graph, waves, tmp_path
        self.n = waves.n_samples
        self.probe = Node('restart_probe', context=graph.context)
        self.feeder = self.probe.create_publisher(
            PressureChunk, PRESSURE, QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.diagnostics: list[tuple[str, int, dict[str, str]]] = []
        # created last: once a new process' diagnostics arrive, it has matched every reader
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        graph.executor.add_node(self.probe)
        self.next = 0  # index of the next pressure sample to publish
        self.procs: list[NodeProcess] = []

    def _on_diag(self, msg) -> None:
        stamp = bm.stamp_to_ns(msg.header.stamp)
        for s in msg.status:
            self.diagnostics.append((s.hardware_id, stamp, {v.key: v.value for v in s.values}))

    def close(self) -> None:
        stop_processes([p.proc for p in self.procs], signal.SIGINT)
        self.g.executor.remove_node(self.probe)
        self.probe.destroy_node()

    # -- streams --------------------------------------------------------------------------

    def end_of(self, topic: str) -> int:
        """One past the last sample index received on a chunk topic (0 before any)."""
        got = [m for m in self.g.messages.get(topic, [])[-4:] if _size(m)]
        return max((int(m.first_sample_index) + _size(m) for m in got), default=0)

    def _publish_next(self) -> None:
        from bcg_nodes.nodes.common import chunk_message

        i, w = self.next, self.w
        self.feeder.publish(
            chunk_message(
                bm.PRESSURE_CHUNK,
                stamp_ns=START_NS + round(i / FS * 1e9),
                sample_rate=FS,
                first_sample_index=i,
                p0_inlet=w.p0[i : i + CHUNK],
                p1_arch=w.p1[i : i + CHUNK],
                p2_outlet=w.p2[i : i + CHUNK],
            )
        )
        self.next = min(i + CHUNK, self.n)

    def play(self, upto: int, pace: str | None = None, ahead_s: float = 2.0) -> None:
        """Publish up to sample ``upto``, at most ``ahead_s`` ahead of what ``pace`` got."""
        while self.next < min(upto, self.n):
            target = self.next - ahead_s * FS
            if pace is not None:
                assert self.g.spin_until(lambda t=target: self.end_of(pace) >= t, TIMEOUT), (
                    f'{pace} stuck at {self.end_of(pace)}, want {target}'
                )
            self._publish_next()
            self.g.executor.spin_once(timeout_sec=0)

    def play_live_until(self, condition, timeout: float = TIMEOUT) -> None:
        """Publish at real time (a chunk every CHUNK / FS s) until ``condition()``."""
        period = CHUNK / FS
        due = time.monotonic()
        deadline = due + timeout
        while not condition():
            now = time.monotonic()
            assert now < deadline, 'timed out'
            if now >= due and self.next < self.n:
                self._publish_next()
                due += period
            self.g.executor.spin_once(timeout_sec=0.005)

    def end(self) -> None:
        from bcg_nodes.nodes.common import chunk_message

        empty = np.empty(0)
        self.feeder.publish(
            chunk_message(
                bm.PRESSURE_CHUNK,
                stamp_ns=START_NS + round(self.n / FS * 1e9),
                sample_rate=FS,
                first_sample_index=self.n,
                p0_inlet=empty,
                p1_arch=empty,
                p2_outlet=empty,
            )
        )

    # -- node processes -------------------------------------------------------------------

    def writers(self, topic: str) -> list[Any]:
        """The publishers in this process on a topic (the pressure source, graph nodes)."""
        if topic == PRESSURE:
            return [self.feeder]
        return [
            p for node in self.g.nodes.values() for p in node.publishers if p.topic_name == topic
        ]

    def _gids(self, topic: str, readers: bool) -> set[tuple[int, ...]]:
        get = (
            self.probe.get_subscriptions_info_by_topic
            if readers
            else self.probe.get_publishers_info_by_topic
        )
        return {tuple(i.endpoint_gid) for i in get(topic)}

    def start(self, name: str) -> NodeProcess:
        old = {t: self._gids(t, True) for t in INPUTS[name]}
        old.update({'out:' + t: self._gids(t, False) for t in OUTPUTS[name]})
        log = self.tmp / f'{name}-{len(self.procs)}.log'
        with log.open('w') as out:
            proc = start_bcg(
                'node',
                name,
                '--ros-args',
                '-p',
                'qos_depth:=2000',
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        node = NodeProcess(name, proc, log, time.time_ns(), old)
        self.procs.append(node)
        return node

    def connected(self, node: NodeProcess) -> bool:
        """The new process' endpoints are matched both ways (see the module docstring)."""
        if node.proc.poll() is not None:
            raise AssertionError(f'{node.name} exited with {node.proc.returncode}: {node.text()}')
        if not any(
            h == '/' + node.name and stamp >= node.started_ns for h, stamp, _ in self.diagnostics
        ):
            return False
        for topic in OUTPUTS[node.name]:
            if not self._gids(topic, False) - node.old_gids['out:' + topic]:
                return False
        for topic in INPUTS[node.name]:
            infos = self.probe.get_subscriptions_info_by_topic(topic)
            if not {tuple(i.endpoint_gid) for i in infos} - node.old_gids[topic]:
                return False
            if any(w.get_subscription_count() < len(infos) for w in self.writers(topic)):
                return False
        return True

    def wait_connected(self, node: NodeProcess, live: bool) -> float:
        """Wait (publishing at real time when ``live``) until connected; returns wall s."""
        t0 = time.monotonic()
        if live:
            self.play_live_until(lambda: self.connected(node))
        else:
            assert self.g.spin_until(lambda: self.connected(node), TIMEOUT), node.text()
        return time.monotonic() - t0

    def kill(self, node: NodeProcess) -> None:
        node.proc.send_signal(signal.SIGKILL)
        node.proc.wait(timeout=10)
        assert node.proc.returncode == -signal.SIGKILL

    def last_diagnostics(self, node: NodeProcess) -> dict[str, str]:
        mine = [
            v
            for h, stamp, v in self.diagnostics
            if h == '/' + node.name and stamp >= node.started_ns
        ]
        return mine[-1] if mine else {}

    def restart_mid_stream(
        self,
        name: str,
        *,
        pace_before: str,
        pace_after: str,
        confirm: str,
        ready: Callable[[], bool] = lambda: True,
    ) -> dict[str, Any]:
        """Start ``name`` as a process, play to KILL_AT, SIGKILL it with chunks in flight,
        keep the pressure coming at real time, start a new one, play the rest. ``ready``:
        what must also hold before the kill (the first process' own output, which on a
        loaded machine can lag behind ``confirm``)."""
        first = self.start(name)
        t_up = self.wait_connected(first, live=False)
        self.play(KILL_AT, pace=pace_before)
        assert self.g.spin_until(lambda: self.end_of(confirm) >= KILL_AT - 4, TIMEOUT)
        assert self.g.spin_until(ready, TIMEOUT)
        self.play(KILL_AT + IN_FLIGHT)  # no waiting: in flight at the kill
        self.kill(first)
        killed_at = self.next
        t0 = time.monotonic()
        self.play_live_until(lambda: time.monotonic() - t0 > 0.3)  # the stream goes on
        beats_at_restart = len(self.g.messages.get(BEATS, []))
        second = self.start(name)
        t_restart = self.wait_connected(second, live=True)
        restart = self.next  # first sample after it was connected
        self.play(self.n, pace=pace_after)
        self.end()
        return dict(
            first=first,
            second=second,
            killed_at=killed_at,
            restart=restart,
            beats_at_restart=beats_at_restart,
            t_up=t_up,
            t_restart=t_restart,
            down_s=time.monotonic() - t0,
        )

    def wait_ended(self, extra=lambda: True) -> None:
        """Until the limb stream's end marker and the last beats have come."""

        def done() -> bool:
            limb = self.g.messages.get(LIMB, [])
            if not any(_size(m) == 0 for m in limb[-2:]):
                return False
            w = self.g.nodes.get('wave_analysis')
            if w is not None and not (
                w.counters['ends_of_stream'] > 0
                and len(self.g.messages.get(BEATS, [])) >= w.counters['beats']
            ):
                return False
            return extra()

        assert self.g.spin_until(done, TIMEOUT), {
            k: dict(v.counters) for k, v in self.g.nodes.items()
        }


def _size(msg) -> int:
    return len(next(iter(bm.chunk_arrays(msg).values())))


def _join(rig, topic):
    """The chunk stream received on a topic, joined by sample index."""
    msgs = [m for m in rig.g.messages.get(topic, []) if _size(m)]
    msgtype = {PRESSURE: bm.PRESSURE_CHUNK, FORCE: bm.FORCE_CHUNK, LIMB: bm.LIMB_BCG_CHUNK}[topic]
    return bm.join_chunks(msgs, topic=topic, msgtype=msgtype)


@pytest.fixture
def rig_for(waves, tmp_path):
    made = []

    def make(nodes, collect):
        graph = Graph(nodes=nodes, collect=collect)
        rig = Rig(graph, waves, tmp_path)
        made.append(rig)
        return rig

    yield make
    for rig in made:
        try:
            rig.close()
        finally:
            rig.g.close()


def _report(name, **values):
    print(f'\n[{name}] ' + ', '.join(f'{k}={v}' for k, v in values.items()))


# --- the common checks of a restarted aorta or body ----------------------------------------


def check_bcg_restart(rig, waves, offline, limb, force_segments, gap, ctx, *, flushed):
    """Limb stream, beats and their match with the uninterrupted run, for a restart of the
    node that makes the limb stream (directly or through its force input)."""
    sim, records = offline
    s, f = gap
    n = waves.n_samples
    # every sample after the restart point, once; no NaN
    assert limb.duplicate_chunks == 0 and limb.overlapping_samples == 0
    assert limb.gaps == [(s, f - s)], limb.gaps
    seg_a, seg_b = limb.segments
    assert seg_a.first_sample_index == 0 and seg_a.n_samples == s
    assert seg_b.first_sample_index == f and seg_b.first_sample_index + seg_b.n_samples == n
    assert KILL_AT - 4 <= s <= ctx['killed_at'] and s < f <= ctx['restart']
    for seg in limb.segments:
        for name in ('scale_displacement', 'wrist_displacement', 'wrist_acceleration'):
            assert np.isfinite(seg.signals[name]).all()
    # every chunk, before and after, stamped at its first sample on the stream's time base
    for m in (*rig.g.messages[LIMB], *rig.g.messages.get(FORCE, [])):
        assert bm.stamp_to_ns(m.header.stamp) == START_NS + round(
            int(m.first_sample_index) / FS * 1e9
        )
    # before the gap: the uninterrupted run; when the body saw the gap (aorta restart) it
    # flushed its 4-sample look-ahead, holding the last force (the core's flush)
    before = run_model(waves.p0[:s], waves.p1[:s], waves.p2[:s], FS) if flushed else sim
    # after the restart: the body filter started at rest at f (the core's own output)
    fresh = run_model(waves.p0[f:], waves.p1[f:], waves.p2[f:], FS)
    for name in ('scale_displacement', 'wrist_acceleration'):
        full = np.max(np.abs(getattr(sim, name)))
        np.testing.assert_allclose(
            seg_a.signals[name], getattr(before, name)[:s], rtol=0, atol=1e-12 * full
        )
        np.testing.assert_allclose(
            seg_b.signals[name], getattr(fresh, name), rtol=0, atol=1e-12 * full
        )
        # and converged to the uninterrupted run once the start-up transient has decayed
        settled = round(SETTLE_S * FS)
        err = np.max(np.abs(seg_b.signals[name][settled:] - getattr(sim, name)[f + settled :]))
        assert err <= 1e-3 * full, (name, err / full)
        ctx[f'{name}_err_after_settle'] = f'{err / full:.1e}'
    # beats: the core's analyzer on the same interrupted streams gives the same beats
    limb_segments = {
        seg.first_sample_index: (
            seg.signals['scale_displacement'],
            seg.signals['wrist_acceleration'],
        )
        for seg in limb.segments
    }
    expected = analyse_streams({0: waves.p0}, limb_segments, force_segments)
    beats = rig.g.messages[BEATS]
    assert len(beats) == len(expected) == len(records)  # the pressure never stopped
    for msg, rec in zip(beats, expected):
        assert_same_beat(msg, rec)
    # beats over the missing samples are invalid, the gap named; those starting within
    # SETTLE_S after it are invalid as 'settling' (the body filter restarted at rest: the
    # analyzer's settle_s); all others valid
    touching = [b for b in beats if span(b)[0] < f and span(b)[1] > s]
    assert touching and all(not b.valid and 'gap in the' in b.invalid_reason for b in touching), [
        (b.onset_sample_index, b.invalid_reason) for b in touching
    ]
    settling = [
        b for b in beats if b not in touching and f <= b.onset_sample_index < f + SETTLE_S * FS
    ]
    assert settling and all(
        not b.valid and 'limb BCG settling after the gap' in b.invalid_reason for b in settling
    )
    assert all(b.valid for b in beats if b not in touching and b not in settling)
    # before the gap: the uninterrupted run's beats exactly (those not reading the flushed
    # 4-sample look-ahead of a stopped filter)
    for msg, rec in zip(beats, records):
        assert msg.beat_index == rec.beat_index
        assert msg.onset_sample_index == rec.onset_sample_index
        if span(msg)[1] <= s - 4:
            assert_same_beat(msg, rec)
    # after the restart: invalid while settling, then valid; the numbers after the transient
    # within the tolerances of the docstring (and bounded within it)
    after = [(m, r) for m, r in zip(beats, records) if m.onset_sample_index >= f]
    assert len(after) >= 40
    first_dev = deviation(*after[0])
    transient = [deviation(m, r) for m, r in after if m.onset_sample_index < f + SETTLE_S * FS]
    settled = [deviation(m, r) for m, r in after if m.onset_sample_index >= f + SETTLE_S * FS]
    assert max(dt for dt, _ in settled) <= TIME_TOL_S
    assert max(da for _, da in settled) <= AMPLITUDE_TOL
    # even in the transient (flagged invalid) the beats stay close
    assert max(dt for dt, _ in transient) <= TRANSIENT_TIME_TOL_S
    assert max(da for _, da in transient) <= TRANSIENT_AMPLITUDE_TOL
    ctx.update(
        beats=len(beats),
        invalid=len(touching),
        settling=len(settling),
        valid=sum(b.valid for b in beats),
        valid_after_restart=len(after),
        first_beat_after_restart=f'{first_dev[0] * 1e3:.3f} ms / {first_dev[1]:.2%}',
        transient_max=f'{max(dt for dt, _ in transient) * 1e3:.3f} ms / '
        f'{max(da for _, da in transient):.2%}',
        settled_max=f'{max(dt for dt, _ in settled) * 1e3:.2e} ms / '
        f'{max(da for _, da in settled):.1e}',
    )
    return beats


# --- the cases -----------------------------------------------------------------------------


def test_aorta_process_killed_and_restarted(rig_for, waves, offline):
    """SIGKILL of the aorta process mid-stream: one counted force gap at the body and the wave
    analysis, the limb stream complete from the restart on, beats over the gap invalid,
    beats after it valid and equal to the uninterrupted run's once the filter has settled."""
    rig = rig_for(('body', 'wave_analysis'), (FORCE, LIMB, BEATS))
    ctx = rig.restart_mid_stream('aorta', pace_before=LIMB, pace_after=LIMB, confirm=LIMB)
    rig.wait_ended()
    limb = _join(rig, LIMB)
    force = _join(rig, FORCE)
    [(s, missing)] = limb.gaps
    f = s + missing
    # the force stream has the same gap: nothing but the aorta's downtime is missing
    assert force.gaps == [(s, missing)] and force.duplicate_chunks == 0
    body, wave = rig.g.nodes['body'].counters, rig.g.nodes['wave_analysis'].counters
    assert body['force_gaps'] == 1 and body['force_missing_samples'] == missing
    assert body['force_restarts'] == 0 and body['force_repeated_samples'] == 0
    assert body['limb_samples'] == waves.n_samples - missing
    assert wave['force_gaps'] == 1 and wave['force_missing_samples'] == missing
    assert wave['limb_gaps'] == 1 and wave['limb_missing_samples'] == missing
    assert wave['pressure_gaps'] == 0 and wave['pressure_missing_samples'] == 0
    force_segments = {seg.first_sample_index: seg.signals['force'] for seg in force.segments}
    check_bcg_restart(rig, waves, offline, limb, force_segments, (s, f), ctx, flushed=True)
    # the new aorta is a fresh stream to itself: no gap of its own
    assert rig.g.spin_until(
        lambda: int(rig.last_diagnostics(ctx['second']).get('pressure_end_markers', 0)) >= 1,
        TIMEOUT,
    )
    new = rig.last_diagnostics(ctx['second'])
    assert 'pressure_gaps' not in new and int(new['force_samples']) == waves.n_samples - f
    _report(
        'aorta',
        gap=f'{s}-{f} ({missing} samples, {missing / FS:.2f} s)',
        body_force_gaps=body['force_gaps'],
        wave_force_gaps=wave['force_gaps'],
        wave_limb_gaps=wave['limb_gaps'],
        restart_index=f,
        connected_at=ctx['restart'],
        **{k: v for k, v in ctx.items() if k not in ('first', 'second')},
    )


def test_body_process_killed_and_restarted(rig_for, waves, offline):
    """SIGKILL of the body process mid-stream: the force stream is whole, the wave analysis
    counts one limb gap, the new body starts at rest at the first force chunk it gets and
    its limb stream is complete from there; beats as for the aorta."""
    sim, _ = offline
    rig = rig_for(('aorta', 'wave_analysis'), (FORCE, LIMB, BEATS))
    ctx = rig.restart_mid_stream('body', pace_before=LIMB, pace_after=LIMB, confirm=LIMB)
    rig.wait_ended()
    limb, force = _join(rig, LIMB), _join(rig, FORCE)
    [(s, missing)] = limb.gaps
    f = s + missing
    assert force.gaps == [] and force.n_samples == waves.n_samples
    np.testing.assert_array_equal(force.segments[0].signals['force'], sim.force)
    wave = rig.g.nodes['wave_analysis'].counters
    assert wave['limb_gaps'] == 1 and wave['limb_missing_samples'] == missing
    assert wave['limb_restarts'] == 0 and wave['limb_repeated_samples'] == 0
    assert wave['force_gaps'] == 0 and wave['pressure_gaps'] == 0
    check_bcg_restart(rig, waves, offline, limb, {0: sim.force}, (s, f), ctx, flushed=False)
    # the new body: a fresh stream from its first force chunk, no gap of its own
    assert rig.g.spin_until(
        lambda: int(rig.last_diagnostics(ctx['second']).get('force_end_markers', 0)) >= 1, TIMEOUT
    )
    new = rig.last_diagnostics(ctx['second'])
    assert 'force_gaps' not in new and int(new['limb_samples']) == waves.n_samples - f
    assert int(new['force_samples']) == waves.n_samples - f
    _report(
        'body',
        gap=f'{s}-{f} ({missing} samples, {missing / FS:.2f} s)',
        wave_limb_gaps=wave['limb_gaps'],
        wave_force_gaps=wave['force_gaps'],
        restart_index=f,
        **{k: v for k, v in ctx.items() if k not in ('first', 'second')},
    )


def test_wave_analysis_process_killed_and_restarted(rig_for, waves, offline):
    """SIGKILL of the wave_analysis process mid-stream: the beats it held are lost, the new
    one starts a fresh analysis at the first chunks it gets. Its beats are the core's for
    streams that start there: onset index, time and stamp on the stream's time base,
    beat_index from 0 again; valid and equal to the uninterrupted run's except beat_index;
    every beat that starts after it was connected is there."""
    sim, records = offline
    n = waves.n_samples
    rig = rig_for(('aorta', 'body'), (LIMB, BEATS))
    # before the kill, the first process' beats up to KILL_AT (it lagged 6 beats behind the
    # limb stream once, in a CI run on a loaded machine)
    ctx = rig.restart_mid_stream(
        'wave_analysis',
        pace_before=LIMB,
        pace_after=LIMB,
        confirm=LIMB,
        ready=lambda: len(rig.g.messages.get(BEATS, [])) >= 10,
    )
    second = ctx['second']
    k = ctx['beats_at_restart']

    def new_done() -> bool:
        d = rig.last_diagnostics(second)
        return int(d.get('ends_of_stream', 0)) >= 1 and len(
            rig.g.messages.get(BEATS, [])
        ) - k >= int(d['beats'])

    rig.wait_ended(new_done)
    limb = _join(rig, LIMB)
    assert limb.gaps == [] and limb.n_samples == n  # upstream never noticed
    beats = rig.g.messages[BEATS]
    old, new = beats[:k], beats[k:]
    by_onset = {r.onset_sample_index: r for r in records}
    # before the kill: the uninterrupted run's beats, beat_index included
    assert len(old) >= 10
    for i, msg in enumerate(old):
        assert msg.beat_index == i
        assert_same_beat(msg, by_onset[msg.onset_sample_index])
    # the new analysis: where each of its streams started (its counters), no gaps
    d = rig.last_diagnostics(second)
    assert not any(key.endswith(('_gaps', '_restarts')) for key in d), d
    starts = {s: n - int(d[f'{s}_samples']) for s in ('pressure', 'limb', 'force')}
    assert all(KILL_AT < v <= ctx['restart'] for v in starts.values()), (starts, ctx)
    expected = analyse_streams(
        {starts['pressure']: waves.p0[starts['pressure'] :]},
        {
            starts['limb']: (
                sim.scale_displacement[starts['limb'] :],
                sim.wrist_acceleration[starts['limb'] :],
            )
        },
        {starts['force']: sim.force[starts['force'] :]},
    )
    assert len(new) == len(expected) == int(d['beats'])
    for msg, rec in zip(new, expected):
        assert_same_beat(msg, rec)
    # beat_index counts from the new analysis' start; onsets stay on the stream's index
    assert [b.beat_index for b in new] == list(range(len(new)))
    assert new[0].onset_sample_index >= starts['pressure']
    invalid = [b for b in new if not b.valid]
    assert all('starts after this beat begins' in b.invalid_reason for b in invalid), [
        b.invalid_reason for b in invalid
    ]
    assert all(span(b)[0] < max(starts.values()) for b in invalid)
    valid = [b for b in new if b.valid]
    offset = by_onset[valid[0].onset_sample_index].beat_index - valid[0].beat_index
    for msg in valid:
        ref = by_onset[msg.onset_sample_index]
        assert_same_beat(msg, ref, skip=('beat_index',))
        assert msg.beat_index + offset == ref.beat_index
        assert bm.stamp_to_ns(msg.header.stamp) == pytest.approx(
            START_NS + ref.onset_time * 1e9, abs=2
        )
    # nothing that starts after the new node was connected is lost
    got = {b.onset_sample_index for b in beats}
    late = [r for r in records if r.onset_sample_index >= ctx['restart']]
    assert late and all(r.onset_sample_index in got for r in late)
    lost = [r.onset_sample_index for r in records if r.onset_sample_index not in got]
    assert all(old[-1].onset_sample_index < i < ctx['restart'] for i in lost)
    _report(
        'wave_analysis',
        beats_old=len(old),
        beats_new=len(new),
        invalid_new=len(invalid),
        valid_new=len(valid),
        lost_beats=len(lost),
        lost_span=f'{lost[0] / FS:.2f}-{lost[-1] / FS:.2f} s' if lost else '-',
        starts=starts,
        first_new_beat_index=new[0].beat_index,
        first_new_onset=new[0].onset_sample_index,
        offset=offset,
        **{k_: v for k_, v in ctx.items() if k_ not in ('first', 'second')},
    )
