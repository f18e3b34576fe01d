"""The recorder: real rclpy nodes on real DDS (loopback), real bags, real signals and kills.

* in-process: every bcg_msgs type (and a foreign type) recorded exactly, read back with three
  independent readers; selection by list / regex; QoS adapted to best-effort and latched
  publishers; a type the store does not know is skipped, not crashed on;
* a recorder process ended by SIGINT or SIGTERM leaves a complete bag with every message;
* a recorder process killed with SIGKILL at random moments loses only its last second (of
  messages received), and ``repair_bag`` makes a bag AnyReader opens;
* invalid run-time parameter updates are refused with a reason and the node keeps recording.
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from helpers import ROOT, spin_until, start_python, wait_until
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from msgsamples import cdr, plain, same
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability

import bcg_msgs_py as bm
from bcg_nodes.nodes.recorder import RecorderNode
from bcg_nodes.recording import RecordingWriter, repair_bag, repair_main

TOPIC = {t: '/rec/' + t.rsplit('/', 1)[1].lower() for t in bm.MSG_TYPES}
BEST_EFFORT_TOPIC = '/rec/best_effort'  # PressureChunk from a best-effort publisher
LATCHED_TOPIC = '/rec/latched'  # ForceChunk, transient local, sent before start
STRING_TOPIC = '/rec/string'  # std_msgs/String: not ours, but known
UNKNOWN_TOPIC = '/rec/goals'  # nav_msgs/Goals: rclpy has it, the store has not
OTHER_TOPIC = '/other/wave'  # outside the regex
COPIES = 3


def _mcap(bag: Path) -> Path:
    (path,) = bag.glob('*.mcap')
    return path


def _recorder(context, output: Path, namespace: str = '', **params) -> RecorderNode:
    overrides = [Parameter('output', value=str(output)), Parameter('discovery_period_s', value=0.2)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return RecorderNode(context=context, namespace=namespace, parameter_overrides=overrides)


# -- (a) in-process: exact content, three readers, selection, QoS, unknown types ----------


@pytest.mark.ros
def test_records_every_type_exactly_and_selects(context, samples, tmp_path):
    from nav_msgs.msg import Goals
    from std_msgs.msg import String

    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    latched = QoSProfile(
        depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    talker = Node('rec_talker', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(talker)
    sent: dict[str, object] = {}  # topic -> the rosbags sample published on it
    pubs = {}
    for msgtype in bm.MSG_TYPES:
        pubs[TOPIC[msgtype]] = talker.create_publisher(
            type(bm.to_rclpy(samples[msgtype])), TOPIC[msgtype], reliable
        )
        sent[TOPIC[msgtype]] = samples[msgtype]
    chunk_cls = type(bm.to_rclpy(samples[bm.PRESSURE_CHUNK]))
    pubs[BEST_EFFORT_TOPIC] = talker.create_publisher(chunk_cls, BEST_EFFORT_TOPIC, best_effort)
    sent[BEST_EFFORT_TOPIC] = samples[bm.PRESSURE_CHUNK]
    pubs[OTHER_TOPIC] = talker.create_publisher(
        type(bm.to_rclpy(samples[bm.WAVE])), OTHER_TOPIC, reliable
    )
    sent[OTHER_TOPIC] = samples[bm.WAVE]
    string_pub = talker.create_publisher(String, STRING_TOPIC, reliable)
    unknown_pub = talker.create_publisher(Goals, UNKNOWN_TOPIC, reliable)
    latched_pub = talker.create_publisher(
        type(bm.to_rclpy(samples[bm.FORCE_CHUNK])), LATCHED_TOPIC, latched
    )
    latched_pub.publish(bm.to_rclpy(samples[bm.FORCE_CHUNK]))  # before any recorder exists

    everything = _recorder(context, tmp_path / 'all', regex='^/rec/')
    chosen = _recorder(
        context, tmp_path / 'chosen', namespace='chosen', topics=[TOPIC[bm.WAVE], OTHER_TOPIC]
    )
    executor.add_node(everything)
    executor.add_node(chosen)
    try:
        want_subs = {t: 1 for t in pubs}
        want_subs[TOPIC[bm.WAVE]] = 2
        assert spin_until(
            executor,
            lambda: (
                all(pubs[t].get_subscription_count() >= n for t, n in want_subs.items())
                and string_pub.get_subscription_count() >= 1
                and latched_pub.get_subscription_count() >= 1
                and UNKNOWN_TOPIC in everything.skipped_topics
            ),
            timeout=15.0,
        ), {t: p.get_subscription_count() for t, p in pubs.items()}
        for k in range(COPIES):
            for topic, pub in pubs.items():
                pub.publish(bm.to_rclpy(sent[topic]))
            string_pub.publish(String(data=f'hello {k}'))
            unknown_pub.publish(Goals())
            executor.spin_once(timeout_sec=0.01)
        expect_all = {t: COPIES for t in pubs if t.startswith('/rec/')}
        expect_all.update({STRING_TOPIC: COPIES, LATCHED_TOPIC: 1})
        expect_chosen = {TOPIC[bm.WAVE]: COPIES, OTHER_TOPIC: COPIES}
        assert spin_until(
            executor,
            lambda: everything.counts == expect_all and chosen.counts == expect_chosen,
            timeout=10.0,
        ), (everything.counts, chosen.counts)
        diag = everything.diagnostic_values()
        assert diag[f'messages {TOPIC[bm.WAVE]}'] == str(COPIES)
        assert int(diag['bytes']) > 0 and diag['topics'] == str(len(expect_all))
        assert 'not in the type store' in everything.skipped_topics[UNKNOWN_TOPIC]
    finally:
        everything.close()
        chosen.close()
        executor.shutdown()
        for node in (everything, chosen, talker):
            node.destroy_node()

    sent[LATCHED_TOPIC] = samples[bm.FORCE_CHUNK]
    bag = tmp_path / 'all'
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    } == expect_all
    assert meta['message_count'] == sum(expect_all.values())
    assert all(
        t['topic_metadata']['type_description_hash'].startswith('RIHS01_')
        for t in meta['topics_with_message_count']
    )

    # 1. the project's reader: every message decodes to exactly what was sent
    got: dict[str, list] = {}
    for m in bm.read_messages(bag):
        got.setdefault(m.topic, []).append(m.msg)
    assert {t: len(v) for t, v in got.items()} == expect_all
    for topic, msgs in got.items():
        if topic == STRING_TOPIC:
            assert [m.data for m in msgs] == [f'hello {k}' for k in range(COPIES)]
            continue
        for msg in msgs:  # re-serialised: rclpy leaves CDR padding uninitialised
            assert cdr(msg) == cdr(sent[topic]), topic

    # 2. rosbags AnyReader, with the QoS the recorder saw offered
    with AnyReader([bag], default_typestore=bm.typestore()) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(expect_all)
        qos = {t: c.ext.offered_qos_profiles for t, c in conns.items()}
        assert qos[BEST_EFFORT_TOPIC][0].reliability == QosReliability.BEST_EFFORT
        assert qos[LATCHED_TOPIC][0].durability == QosDurability.TRANSIENT_LOCAL
        assert qos[TOPIC[bm.WAVE]][0].reliability == QosReliability.RELIABLE
        n = 0
        for conn, _t, raw in reader.messages():
            if conn.topic != STRING_TOPIC:
                assert cdr(reader.deserialize(raw, conn.msgtype)) == cdr(sent[conn.topic])
            n += 1
        assert n == sum(expect_all.values())

    # 3. mcap + mcap-ros2: embedded ros2msg schemas alone decode it; zstd chunks
    with _mcap(bag).open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.chunk_indexes
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        n = 0
        for schema, channel, _msg, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == 'cdr'
            if channel.topic == STRING_TOPIC:
                assert schema.name == 'std_msgs/msg/String'
            else:
                assert schema.name == sent[channel.topic].__msgtype__
                assert same(plain(decoded), bm.as_mapping(sent[channel.topic])), channel.topic
            n += 1
        assert n == sum(expect_all.values())

    # the selective recorder: the listed topics only (one outside the regex of the other)
    assert bm.bag_info(tmp_path / 'chosen').topics == (
        bm.TopicInfo(OTHER_TOPIC, bm.WAVE, COPIES),
        bm.TopicInfo(TOPIC[bm.WAVE], bm.WAVE, COPIES),
    )


# -- (d) run-time parameter updates --------------------------------------------------------


@pytest.mark.ros
def test_invalid_parameter_updates_are_refused_and_recording_goes_on(context, samples, tmp_path):
    recorder = _recorder(context, tmp_path / 'bag', regex='^/par/')
    client_node = Node('rec_param_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    for node in (recorder, client_node):
        executor.add_node(node)
    pub = client_node.create_publisher(type(bm.to_rclpy(samples[bm.WAVE])), '/par/wave', 10)
    client = AsyncParameterClient(client_node, recorder.get_fully_qualified_name())
    try:
        assert spin_until(executor, client.services_are_ready, 10.0)

        def set_one(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            assert spin_until(executor, future.done, 10.0)
            return future.result().results[0]

        for name, value, why in [
            ('discovery_period_s', -1.0, 'finite number > 0'),
            ('flush_interval_s', 0.0, 'finite number > 0'),
            ('regex', '(', 'not a valid regular expression'),
            ('topics', ['relative/name'], 'absolute topic names'),
            ('output', '/tmp/elsewhere', 'read-only'),
        ]:
            result = set_one(name, value)
            assert not result.successful, name
            assert why in result.reason, (name, result.reason)
        assert recorder.param('discovery_period_s') == 0.2
        assert recorder.param('regex') == '^/par/'
        assert recorder.counters['parameter_updates_refused'] == 4  # read-only: rclpy's own
        assert set_one('flush_interval_s', 0.25).successful
        assert recorder.param('flush_interval_s') == 0.25

        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1, 10.0)
        for _ in range(5):
            pub.publish(bm.to_rclpy(samples[bm.WAVE]))
        assert spin_until(executor, lambda: recorder.counts.get('/par/wave') == 5, 10.0)
        # a selection change takes effect at once: the topic is dropped
        assert set_one('regex', '^/nothing/').successful
        assert spin_until(executor, lambda: pub.get_subscription_count() == 0, 5.0)
    finally:
        recorder.close()
        executor.shutdown()
        client_node.destroy_node()
        recorder.destroy_node()
    assert bm.bag_info(tmp_path / 'bag').message_count == 5


@pytest.mark.ros
def test_bag_time_is_the_node_clock_under_sim_time(context, samples, tmp_path):
    from rosgraph_msgs.msg import Clock as ClockMsg

    recorder = _recorder(context, tmp_path / 'bag', regex='^/sim/', use_sim_time=True)
    talker = Node('rec_sim_talker', context=context)
    executor = SingleThreadedExecutor(context=context)
    for node in (recorder, talker):
        executor.add_node(node)
    clock = talker.create_publisher(ClockMsg, '/clock', 10)
    pub = talker.create_publisher(type(bm.to_rclpy(samples[bm.WAVE])), '/sim/wave', 10)
    sim_ns = 4242 * 10**9 + 17
    try:
        assert spin_until(
            executor,
            lambda: clock.get_subscription_count() >= 1 and pub.get_subscription_count() >= 1,
            10.0,
        )
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(sim_ns, 10**9)
        clock.publish(msg)
        assert spin_until(executor, lambda: recorder.get_clock().now().nanoseconds == sim_ns, 10.0)
        pub.publish(bm.to_rclpy(samples[bm.WAVE]))
        assert spin_until(executor, lambda: recorder.counts.get('/sim/wave') == 1, 10.0)
    finally:
        recorder.close()
        executor.shutdown()
        talker.destroy_node()
        recorder.destroy_node()
    (m,) = bm.read_messages(tmp_path / 'bag', ['/sim/wave'])
    assert m.log_time_ns == sim_ns


@pytest.mark.ros
def test_bad_start_parameters_say_what_to_do(context, tmp_path):
    with pytest.raises(ValueError, match='output must name the bag directory'):
        RecorderNode(context=context)
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'notes.txt').write_text('mine')
    with pytest.raises(ValueError, match='already exists'):
        _recorder(context, tmp_path / 'taken')
    with pytest.raises(ValueError, match='not a bag'):
        _recorder(context, tmp_path / 'taken', overwrite=True)


@pytest.mark.ros
def test_incomplete_reason_marks_the_bag_when_it_closes(context, tmp_path):
    """``incomplete_reason`` (at start or set later, as ``bcg up`` sets it) is read when the
    bag closes: not empty, the bag says it is incomplete and why; cleared again, complete."""
    marked = _recorder(context, tmp_path / 'marked')
    cleared = _recorder(context, tmp_path / 'cleared', incomplete_reason='stopped early')
    try:
        reason = 'bcg up stopped by --timeout 3 s'
        assert marked.set_parameters([Parameter('incomplete_reason', value=reason)])[0].successful
        assert cleared.set_parameters([Parameter('incomplete_reason', value='')])[0].successful
        marked.close()
        cleared.close()
    finally:
        marked.destroy_node()
        cleared.destroy_node()
    assert bm.bag_info(tmp_path / 'marked').incomplete == reason
    assert bm.bag_info(tmp_path / 'cleared').incomplete == ''


# -- separate processes: SIGINT / SIGTERM, SIGKILL + repair --------------------------------


RATE_HZ = 200.0


PARAMS_FILE = ROOT / 'ros_ws' / 'src' / 'limb_bcg' / 'config' / 'recorder.yaml'


def _start_recorder(bag: Path, regex: str, entry: str = 'node') -> subprocess.Popen:
    """A recorder process: the node with --ros-args (after the params file) or bcg record."""
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    if entry == 'node':
        argv = [
            '-m',
            'bcg_nodes.nodes.recorder',
            '--ros-args',
            '--params-file',
            str(PARAMS_FILE),
            '-p',
            f'output:={bag}',
            '-p',
            f'regex:={regex}',
            '-p',
            'discovery_period_s:=0.2',
            '--log-level',
            'warn',
        ]
    else:
        argv = [
            '-c',
            'import sys; from bcg_nodes.nodes.recorder import record_main; '
            'sys.exit(record_main(sys.argv[1:]))',
            '--out',
            str(bag),
            '--regex',
            regex,
            '--discovery-period',
            '0.2',
        ]
    return start_python(*argv, cwd=ROOT, stdout=subprocess.PIPE)


def _seq_message(template, seq: int):
    """The template chunk with its first_sample_index set to seq (identifies each message)."""
    return dataclasses.replace(template, first_sample_index=seq)


class _SteadyTalker:
    """Publishes numbered PressureChunks at RATE_HZ; remembers when each was sent."""

    def __init__(self, context, topic: str, template) -> None:
        self.node = Node('rec_steady_talker', context=context)
        self.template = template
        self.msg = bm.to_rclpy(template)
        self.pub = self.node.create_publisher(
            type(self.msg), topic, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.sent_at: list[float] = []  # monotonic send time of seq i

    def wait_for(self, subscribers: int, procs: list[subprocess.Popen]) -> None:
        wait_until(
            lambda: self.pub.get_subscription_count() >= subscribers,
            30.0,
            'recorder processes did not subscribe in 30 s',
            alive=procs,
        )

    def publish_until(self, t_end: float, events: list[tuple[float, object]] = ()) -> None:
        """Publish at RATE_HZ until monotonic t_end, calling each event's function at its time."""
        events = sorted(events, key=lambda e: e[0])
        next_t = time.monotonic()
        while True:
            now = time.monotonic()
            while events and events[0][0] <= now:
                events.pop(0)[1]()
            if now >= t_end and not events:
                return
            if now >= next_t:
                self.msg.first_sample_index = len(self.sent_at)
                self.pub.publish(self.msg)
                self.sent_at.append(time.monotonic())
                next_t += 1.0 / RATE_HZ
            time.sleep(max(0.0, min(next_t, events[0][0] if events else next_t) - time.monotonic()))

    def expected(self, seq: int) -> bytes:
        return cdr(_seq_message(self.template, seq))


def _recorded_seqs(bag: Path, talker: _SteadyTalker, topic: str) -> list[int]:
    seqs = []
    with AnyReader([bag], default_typestore=bm.typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:  # killed before the topic's first chunk was on disk
            return []  # (and no connections would mean *all* to AnyReader)
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            seqs.append(msg.first_sample_index)
            assert cdr(msg) == talker.expected(msg.first_sample_index)
    return seqs


@pytest.mark.ros
@pytest.mark.cli
@pytest.mark.parametrize(
    'sig, entry',
    [(signal.SIGINT, 'node'), (signal.SIGTERM, 'record')],
    ids=['SIGINT-node', 'SIGTERM-bcg-record'],
)
def test_signal_closes_a_complete_bag(context, samples, tmp_path, sig, entry):
    """The node (with the shipped params file) and ``bcg record``, each ended by a signal."""
    topic = '/sig/pressure'
    bag = tmp_path / 'bag'
    proc = _start_recorder(bag, '^/sig/', entry)
    talker = _SteadyTalker(context, topic, samples[bm.PRESSURE_CHUNK])
    try:
        talker.wait_for(1, [proc])
        talker.publish_until(time.monotonic() + 3.0)
        proc.send_signal(sig)
        _out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        talker.node.destroy_node()
    assert proc.returncode == 0, err
    sent = len(talker.sent_at)
    assert sent >= 0.9 * 3.0 * RATE_HZ
    info = bm.bag_info(bag)  # complete: the normal reader opens it
    assert info.incomplete == ''  # no incomplete_reason, no bcg up parent: marked complete
    counts = {t.topic: t.count for t in info.topics}
    assert counts.pop(topic) == sent
    # the params file lists /diagnostics too; bcg record --regex records the regex's only
    assert set(counts) == ({'/diagnostics'} if entry == 'node' else set())
    assert _recorded_seqs(bag, talker, topic) == list(range(sent))
    report = repair_bag(bag)  # nothing to repair
    assert report.complete and not report.rewrote_mcap and not report.rewrote_metadata


KILLS_PER_BATCH = 5
KILL_WINDOW_S = (0.3, 2.5)  # kill moments, s after publishing starts
MAX_LOSS_S = 1.0


@pytest.mark.ros
@pytest.mark.cli
@pytest.mark.parametrize('batch', range(4), ids=lambda b: f'batch{b}')
def test_sigkill_loses_only_the_last_second(context, samples, tmp_path, batch, capsys):
    """Five recorders record the same stream; each is killed at its own random moment.

    Batch 0 alone is the quick check (5 kills); the four batches make 20 kill moments.
    """
    topic = '/kill/pressure'
    rng = random.Random(1000 + batch)
    bags = [tmp_path / f'bag{i}' for i in range(KILLS_PER_BATCH)]
    procs = [_start_recorder(b, '^/kill/') for b in bags]
    talker = _SteadyTalker(context, topic, samples[bm.PRESSURE_CHUNK])
    killed_at: dict[int, float] = {}

    def kill(i: int) -> None:
        procs[i].send_signal(signal.SIGKILL)
        killed_at[i] = time.monotonic()

    try:
        talker.wait_for(KILLS_PER_BATCH, procs)
        start = time.monotonic()
        moments = [start + rng.uniform(*KILL_WINDOW_S) for _ in procs]
        talker.publish_until(
            max(moments) + 0.05, [(t, lambda i=i: kill(i)) for i, t in enumerate(moments)]
        )
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.communicate()
        talker.node.destroy_node()

    losses = []
    for i, bag in enumerate(bags):
        assert procs[i].returncode == -signal.SIGKILL
        with pytest.raises(bm.BagError, match='repair'):
            bm.bag_info(bag)  # a killed recorder's bag needs repair ...
        report = repair_bag(bag)  # ... and then opens
        assert not report.complete and report.rewrote_mcap
        assert report.original is not None and report.original.is_file()
        seqs = _recorded_seqs(bag, talker, topic)
        assert report.counts.get(topic, 0) == len(seqs)
        assert seqs == list(range(len(seqs))), 'lost messages other than the last ones'
        sent_before_kill = sum(1 for t in talker.sent_at if t < killed_at[i])
        lost = sent_before_kill - len(seqs)
        assert lost >= 0
        lost_s = killed_at[i] - talker.sent_at[len(seqs)] if lost else 0.0
        assert lost_s <= MAX_LOSS_S, f'recorder {i} lost the last {lost_s:.2f} s ({lost} msgs)'
        assert bm.bag_info(bag).message_count >= len(seqs)
        losses.append((killed_at[i] - start, len(seqs), lost, lost_s))
    with capsys.disabled():  # the measured loss, for the record
        print(
            f'\n[sigkill batch {batch}] '
            + '; '.join(
                f'kill at {at:.2f} s: kept {kept}, lost {lost} ({lost_s:.2f} s)'
                for at, kept, lost, lost_s in losses
            )
        )


@pytest.mark.unit
def test_repair_cli(tmp_path, samples, capsys):
    bag = tmp_path / 'bag'
    writer = RecordingWriter(bag, fsync=False)
    writer.add_topic('/a', bm.WAVE)
    for i in range(10):
        writer.write('/a', cdr(samples[bm.WAVE]), i)
    writer.flush()
    for i in range(10, 15):  # in the open chunk: lost
        writer.write('/a', cdr(samples[bm.WAVE]), i)
    with _mcap(bag).open('ab') as f:  # a half-written record, as a kill leaves
        f.write(b'\x06\xff\x00\x00\x00\x00\x00\x00\x00partial')
    out = tmp_path / 'fixed'
    assert repair_main([str(bag), '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'recovered 10 messages' in text and '/a' in text
    assert bm.bag_info(out).message_count == 10
    assert repair_main([str(tmp_path / 'nothing')]) == 1
    assert 'no such bag' in capsys.readouterr().err
    (tmp_path / 'plain.txt').write_text('not a bag')
    assert repair_main([str(tmp_path / 'plain.txt')]) == 1
    assert 'not an MCAP file' in capsys.readouterr().err
