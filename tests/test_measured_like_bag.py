"""``bcg simulate --measured-like PRESET``: a synthetic recording as an import leaves it.

The bag (bcg_nodes.measured_bags) holds the BP on /bp/aortic and the measured scale, wrist
and ECG on /measured/* on one sample grid, the streams' descriptions, the movement bursts as
flagged spans and the truth (limb_bcg.truth). Checked here: the bag equals the core's
recording made with the same arguments (``make_measured_like``), it opens with an
independent reader (the ``mcap`` package with ``mcap_ros2``'s decoder, which uses only the
schemas stored in the file), ``bcg info`` / ``bcg echo`` read it, and the refusals.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from helpers import bcg, one_error_line

import bcg_msgs_py as bm
from bcg_msgs_py.measured import MEASURED_KEY, read_measured
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.measured_like import MODERATE, MOVEMENT, make_measured_like
from bcg_nodes.core.propagation import EjectionFlow
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject
from bcg_nodes.core.units import mmhg_to_pa
from bcg_nodes.measured_bags import TRUTH_KEY, read_truth, write_measured_like

TABLE1 = BodyParams()
BODY = TABLE1.replace(c14=1.25 * TABLE1.c14, k5=0.8 * TABLE1.k5)
FS, DURATION, SEED = 250.0, 12.0, 3
TOPICS = ('/measured/scale_displacement', '/measured/wrist_acceleration', '/measured/ecg')


@pytest.fixture(scope='module')
def made(tmp_path_factory):
    """The CLI's bag (MODERATE, c14 and k5 off Table 1), and its run."""
    out = tmp_path_factory.mktemp('measured_like') / 'rec'
    done = bcg(
        'simulate',
        '--measured-like',
        'MODERATE',
        '--param',
        f'c14={BODY.c14!r}',
        '--param',
        f'k5={BODY.k5!r}',
        '--duration',
        DURATION,
        '--fs',
        FS,
        '--seed',
        SEED,
        '--out',
        out,
    )
    return out, done


@pytest.mark.cli
@pytest.mark.slow
def test_the_bag_is_the_core_recording_as_an_import_leaves_it(made):
    out, done = made
    assert done.returncode == 0, done.stderr
    assert f'wrote {out}' in done.stdout and 'c14=1320' in done.stdout, done.stdout
    # the same arguments in-process: the generator flags' defaults (72 bpm, 120/70 mmHg,
    # 70 ml, PWV 7 m/s), typical variability, the seed
    rec = make_measured_like(
        DURATION,
        FS,
        subject=Subject(
            heart_rate_bpm=72.0,
            sbp=mmhg_to_pa(120.0),
            dbp=mmhg_to_pa(70.0),
            flow=EjectionFlow(stroke_volume=70e-6),
            arteries=ArterialParams(aortic_pwv=7.0),
        ),
        body=BODY,
        noise=MODERATE,
        variability=Variability.typical(),
        rng=SEED,
    )
    got = read_measured(out)
    assert got.fs == FS and got.first_sample_index == 0
    assert set(got.signals) == set(TOPICS)
    n = rec.n_samples
    for topic, ch in ((TOPICS[0], 'scale'), (TOPICS[1], 'wrist')):
        quantised = rec.counts[ch] * rec.gains[ch]  # offset_counts 0
        np.testing.assert_array_equal(got.signals[topic], quantised)
        # the counts are the measured signal to half a count
        assert np.max(np.abs(quantised - rec.measured(ch))) <= 0.5 * rec.gains[ch] * (1 + 1e-9)
        assert got.info[topic]['source_unit'] == 'counts'
        assert got.info[topic]['gain'] == pytest.approx(rec.gains[ch], rel=1e-12)
        assert 'synthetic' in got.info[topic]['source']
    np.testing.assert_array_equal(got.signals['/measured/ecg'], rec.ecg)
    assert got.info['/measured/wrist_acceleration']['axis'] == pytest.approx(
        rec.head_to_foot_axis.tolist()
    )
    bp = bm.read_stream(out, bm.PRESSURE_CHUNK, '/bp/aortic')
    (seg,) = bp.segments
    assert seg.first_sample_index == 0 and seg.n_samples == n and seg.sample_rate == FS
    for field, p in zip(('p0_inlet', 'p1_arch', 'p2_outlet'), (rec.p0, rec.p1, rec.p2)):
        np.testing.assert_array_equal(seg.signals[field], p)

    truth = read_truth(out)
    assert truth['synthetic'] is True and truth['preset'] == 'MODERATE' and truth['seed'] == SEED
    assert truth['body_changed'] == {'c14': BODY.c14, 'k5': BODY.k5}
    assert truth['table1'] == {'c14': TABLE1.c14, 'k5': TABLE1.k5}
    assert truth['body'] == BODY.as_dict()
    np.testing.assert_allclose(truth['onsets'], rec.onsets, rtol=0, atol=1e-9)
    np.testing.assert_allclose(truth['r_peaks'], rec.r_peaks, rtol=0, atol=1e-9)
    assert truth['counts']['onsets'] == rec.onsets.size >= 12
    assert truth['counts']['scale_j'] == int(np.isfinite(rec.scale_j).sum()) > 0
    assert truth['movement'] == [] and truth['counts']['movement'] == 0
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    assert 'not a measurement' in custom['limb_bcg.source']
    assert set(json.loads(custom[MEASURED_KEY])) == set(TOPICS)
    print(f'{rec.onsets.size} beats, {n} samples; truth {len(custom[TRUTH_KEY])} characters')


@pytest.mark.cli
def test_an_independent_reader_decodes_it(made):
    """mcap + mcap_ros2: the schemas in the file decode every message; one sample grid."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, _ = made
    (mcap_file,) = out.glob('*.mcap')
    grid: dict[str, list[tuple[int, int, float, int]]] = {}
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, msg in reader.iter_decoded_messages():
            if channel.topic == '/bp/aortic':
                assert schema.name == 'bcg_msgs/msg/PressureChunk'
                k = len(msg.p0_inlet)
            else:
                assert schema.name == 'bcg_msgs/msg/SignalChunk', schema.name
                k = len(msg.samples)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            grid.setdefault(channel.topic, []).append(
                (msg.first_sample_index, k, msg.sample_rate, stamp)
            )
    assert set(grid) == {*TOPICS, '/bp/aortic'}
    reference = grid['/bp/aortic']
    assert sum(k for _, k, _, _ in reference) == int(DURATION * FS)
    for topic, chunks in grid.items():
        assert chunks == reference, topic  # same indices, sizes, rate and stamps
    rec = read_measured(out)
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        ecg = np.concatenate(
            [
                np.asarray(m.samples)
                for _, _, _, m in reader.iter_decoded_messages(topics=['/measured/ecg'])
            ]
        )
    np.testing.assert_array_equal(ecg, rec.signals['/measured/ecg'])


@pytest.mark.cli
def test_bcg_info_and_echo_read_it(made, tmp_path):
    out, _ = made
    info = bcg('info', out, '--json', cwd=tmp_path)
    assert info.returncode == 0, info.stderr
    d = json.loads(info.stdout)
    topics = {t['topic']: t for t in d['topics']}
    assert set(topics) == {*TOPICS, '/bp/aortic'}, topics
    echo = bcg('echo', out, '--topic', '/measured/wrist_acceleration', '--json', cwd=tmp_path)
    assert echo.returncode == 0, echo.stderr
    lines = [json.loads(line) for line in echo.stdout.splitlines()]
    assert len(lines) == int(DURATION * FS) // 50
    assert lines[1]['msg']['first_sample_index'] == 50
    assert lines[0]['msg']['header']['frame_id'] == 'synthetic'


@pytest.mark.unit
def test_movement_bursts_are_flagged_spans_and_truth(tmp_path):
    rec = make_measured_like(60.0, FS, body=BODY, noise=MOVEMENT, rng=4)
    assert rec.movement, 'the seed gives no burst: pick another'
    with bm.BagWriter(tmp_path / 'bag') as writer:
        counts = write_measured_like(writer, rec, preset='MOVEMENT', seed=4, namespace='s2')
    assert set(counts) == {f'/s2{t}' for t in (*TOPICS, '/bp/aortic')}
    got = read_measured(tmp_path / 'bag', namespace='s2')
    spans = [(f.start, f.stop) for f in got.flags if f.reason == 'movement']
    assert spans == [(s.start, s.stop) for s in rec.movement]
    truth = read_truth(tmp_path / 'bag')
    assert [(m['start'], m['stop']) for m in truth['movement']] == spans
    assert truth['counts']['movement'] == len(spans)
    assert truth['noise']['scale']['movement_rate_per_min'] == MOVEMENT.movement_rate_per_min


@pytest.mark.cli
@pytest.mark.slow
def test_refusals_are_one_line(made, tmp_path):
    out, _ = made
    again = bcg('simulate', '--measured-like', 'CLEAN', '--duration', 4, '--out', out)
    one_error_line(again, 1, 'overwrite')
    bad = [
        (('--bp', out), '--bp'),
        (('--param', 'area_ascending=6e-4'), 'area_ascending'),
        (('--param', 'k9=1'), 'k9'),
        (('--png', tmp_path / 'x.png'), '--png'),
        (('--duration', 0), '--duration'),
    ]
    for extra, says in bad:
        done = bcg(
            'simulate', '--measured-like', 'CLEAN', '--out', tmp_path / 'x', *extra, cwd=tmp_path
        )
        one_error_line(done, 1, says)
        assert not (tmp_path / 'x').exists()
    usage = bcg('simulate', '--measured-like', 'LOUD', '--out', tmp_path / 'x', cwd=tmp_path)
    assert usage.returncode == 2 and '--measured-like' in usage.stderr, usage.stderr
