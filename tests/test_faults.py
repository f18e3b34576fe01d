"""Reliability: bad bags, bad samples and stream faults, each tried and checked.

Every case states what it expects. Bad bags give one line on stderr and exit code 1 (never a
traceback, never a hang) or are read with the bad part skipped and counted.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import bcg_msgs_py as bm
from bcg_nodes.core import bp
from bcg_nodes.core.analysis import analyse
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.units import PA_PER_MMHG as MMHG

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / 'bags' / 'representative'
COMMANDS = (('info',), ('features',), ('replay',))


def bcg(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'bcg_nodes.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def one_line_error(done: subprocess.CompletedProcess, *needles: str) -> None:
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])
    assert 'Traceback' not in done.stderr, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]


def copy_with(tmp: Path, name: str, payload: bytes) -> Path:
    mcap = next(SAMPLE.glob('*.mcap'))
    bag = tmp / name
    bag.mkdir()
    shutil.copy(SAMPLE / 'metadata.yaml', bag / 'metadata.yaml')
    (bag / mcap.name).write_bytes(payload)
    return bag


# --- bad bags ------------------------------------------------------------------------------

@pytest.mark.parametrize('command', COMMANDS)
def test_empty_file_and_empty_bag(tmp_path, command):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    one_line_error(bcg(*command, empty), 'not an MCAP file')
    with bm.BagWriter(tmp_path / 'nothing'):
        pass
    done = bcg(*command, tmp_path / 'nothing')
    if command == ('info',):
        assert done.returncode == 0 and 'messages:  0' in done.stdout
    else:
        one_line_error(done, 'nothing' if command == ('replay',) else 'no topics')


def test_truncated_at_random_bytes_then_repaired(tmp_path):
    """Refused with a hint; repair recovers exactly the messages of the complete chunks."""
    from mcap.reader import make_reader
    mcap = next(SAMPLE.glob('*.mcap'))
    data = mcap.read_bytes()
    with mcap.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    rng = random.Random(8)
    cuts = [rng.randrange(2000, len(data) - 100) for _ in range(4)]
    cuts.append(chunks[0].chunk_start_offset + chunks[0].chunk_length + 50)  # after chunk 1
    for i, cut in enumerate(cuts):
        bag = copy_with(tmp_path, f't{i}', data[:cut])
        for command in COMMANDS:
            one_line_error(bcg(*command, bag), 'cannot be read as a bag', 'bcg bag repair')
        fixed = bcg('bag', 'repair', bag)
        assert fixed.returncode == 0, fixed.stderr
        complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        info = bm.bag_info(bag)
        with (bag / mcap.name).open('rb') as f:
            counts = make_reader(f).get_summary().statistics.message_count
        assert info.message_count == counts
        if complete:
            assert info.message_count > 0
            seg = bm.read_stream(bag, bm.PRESSURE_CHUNK)
            assert seg.gaps == [] and seg.segments[0].first_sample_index == 0
        else:
            assert info.message_count == 0


def test_corrupt_chunk(tmp_path):
    data = bytearray(next(SAMPLE.glob('*.mcap')).read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)
    bag = copy_with(tmp_path, 'corrupt', bytes(data))
    for command in (('features',), ('replay',)):
        one_line_error(bcg(*command, bag), 'damaged', 'bcg bag repair')


@pytest.mark.parametrize('command', (('features',), ('replay',)))
def test_foreign_types_and_missing_topics(tmp_path, command):
    with bm.BagWriter(tmp_path / 'foreign') as writer:
        writer.write('/chatter', bm.typestore().types['std_msgs/msg/String'](data='hi'), 1)
    one_line_error(bcg(*command, tmp_path / 'foreign'), '/chatter')
    one_line_error(bcg('echo', SAMPLE, '--topic', '/nope'), 'has no topic /nope',
                   '/bp/aortic')


def test_wrong_schema_under_our_type_name(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('float32[] p0_inlet\nstring note',
                                      'bcg_msgs/msg/PressureChunk'))
    writer = Writer(tmp_path / 'wrong', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/bp/aortic', 'bcg_msgs/msg/PressureChunk', typestore=store)
    cls = store.types['bcg_msgs/msg/PressureChunk']
    for k in range(5):
        writer.write(conn, k, bytes(store.serialize_cdr(
            cls(p0_inlet=np.zeros(10, np.float32), note='x'), 'bcg_msgs/msg/PressureChunk')))
    writer.close()
    for command in COMMANDS:
        one_line_error(bcg(*command, tmp_path / 'wrong'), 'another definition', 'p0_inlet, note')


def test_duplicates_and_out_of_order_stamps_offline(tmp_path):
    """Offline tools join by sample index: duplicates dropped and counted, order restored."""
    msgs = list(bm.read_messages(SAMPLE))
    with bm.BagWriter(tmp_path / 'dups') as writer:
        for k, m in enumerate(msgs[:600]):
            writer.write('/bp/aortic', m.msg, 10**12 - m.log_time_ns)   # stamps run backwards
            if k % 50 == 0:
                writer.write('/bp/aortic', m.msg, 10**12 - m.log_time_ns + 1)
    report = bm.read_stream(tmp_path / 'dups', bm.PRESSURE_CHUNK)
    assert report.duplicate_chunks == 12 and report.gaps == []
    assert report.segments[0].n_samples == 600 * 50
    done = bcg('features', tmp_path / 'dups', '--json')
    assert done.returncode == 0, done.stderr
    import json
    last = json.loads(done.stdout.splitlines()[-1])
    assert last['stream']['duplicate_chunks'] == 12
    assert last['summary']['valid_beats'] >= 60


# --- bad samples ---------------------------------------------------------------------------

FS = 500.0


@pytest.fixture(scope='module')
def clean_waves():
    return bp.simulate(bp.Subject(), FS, 60.0, first_onset=0.3,
                       variability=bp.Variability.typical(), rng=3)


def _corrupt(waves, kind: str):
    p = [waves.p0.copy(), waves.p1.copy(), waves.p2.copy()]
    a, b = int(20 * FS), int(22 * FS)
    for x in p:
        if kind == 'nan':
            x[a:b] = np.nan
        elif kind == 'inf':
            x[a:b:7] = np.inf
        elif kind == 'flat':
            x[a:b] = x[a]
        elif kind == 'clipping':
            x[a:b] = np.minimum(x[a:b], 90 * MMHG)
        elif kind == 'spike':
            x[a + 100:a + 103] += 200 * MMHG
        elif kind == 'negative':
            x[a:b] = -5 * MMHG
        elif kind == 'implausible':
            x[a:b] = 320 * MMHG
        elif kind == 'unit_mistake':     # mmHg numbers stored as Pa
            x[a:b] = x[a:b] / MMHG
    return p, ((a + 100, a + 103) if kind == 'spike' else (a, b))


@pytest.mark.parametrize('kind', ['nan', 'inf', 'flat', 'clipping', 'spike', 'negative',
                                  'implausible', 'unit_mistake'])
def test_bad_samples_flagged_and_recovered(clean_waves, kind):
    """The span is flagged or its beats invalid, nothing counts inside it, and beats after it
    are analysed normally (no NaN propagating)."""
    (p0, p1, p2), (a, b) = _corrupt(clean_waves, kind)
    good = np.isfinite(p0) & np.isfinite(p1) & np.isfinite(p2)
    # the aorta node's policy: non-finite samples are skipped, so the filter never sees them
    force_parts, records, spans = [], [], []
    from bcg_nodes.core.analysis import WaveAnalyzer
    analyzer = WaveAnalyzer(FS)
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    for lo, hi in zip(edges[::2], edges[1::2]):
        sim = run_model(p0[lo:hi], p1[lo:hi], p2[lo:hi], FS)
        assert np.isfinite(sim.scale_displacement).all()
        records += analyzer.add_limb(int(lo), sim.scale_displacement, sim.wrist_acceleration)
        records += analyzer.add_force(int(lo), sim.force)
        records += analyzer.add_pressure(int(lo), p0[lo:hi])
        force_parts.append(sim.force)
    records += analyzer.flush()
    spans = analyzer.spans
    counted = [r for r in records if r.valid]
    inside = [r for r in counted                    # beats that overlap the bad span
              if r.onset_sample_index < b and r.onset_sample_index + r.duration * FS > a]
    assert not inside, [(r.onset_time, r.invalid_reason) for r in inside]
    flagged = spans or [r for r in records if not r.valid]
    assert flagged, f'{kind}: nothing flagged'
    after = [r for r in counted if r.onset_sample_index > b + 4 * FS]
    assert len(after) >= 25
    for r in after:
        assert all(w.found for w in r.scale.waves) and np.isfinite(r.scale.pairs[0].interval)


def test_clean_reference_counts(clean_waves):
    """The reference for the cases above: the clean signal's beats are all counted."""
    sim = run_model(clean_waves.p0, clean_waves.p1, clean_waves.p2, FS)
    records, spans = analyse(FS, sim.p0, sim.scale_displacement, sim.wrist_acceleration,
                             sim.force)
    assert spans == [] and all(r.valid for r in records) and len(records) >= 68
