"""The bcg command as a user runs it: real processes, real bags, exit codes, messages."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import ROOT, bcg
from mcap.reader import make_reader
from msgsamples import cdr

import bcg_msgs_py as bm
from bcg_nodes.core.units import PA_PER_MMHG
from bcg_nodes.samples import shared_record, write_cohort_bag, write_representative_bag

pytestmark = pytest.mark.cli

RECORD = shared_record()


def custom_data(bag: Path) -> dict[str, str]:
    """The bag's rosbag2 ``custom_data``, read from the MCAP file's ``rosbag2`` metadata
    record (what ros2 bag and Foxglove see), checked against metadata.yaml's."""
    (mcap,) = bag.glob('*.mcap')
    with mcap.open('rb') as fh:
        records = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    inside = yaml.safe_load(records['rosbag2']['serialized_metadata'])['custom_data']
    beside = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information'][
        'custom_data'
    ]
    assert inside == beside
    return inside


def test_model_json_and_params():
    done = bcg('model', '--json', '--param', 'k5=900e3')
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out['dc_gain_m_per_n']['scale_displacement'] == pytest.approx(1 / 900e3, rel=1e-9)
    assert len(out['modes']) == 5
    assert all(0 < m['damping_ratio'] < 1 for m in out['modes'])
    assert bcg('model').stdout.count('Hz') >= 1


@pytest.mark.parametrize(
    'args, message',
    [
        (('model', '--param', 'm2=-8'), 'm2'),
        (('model', '--param', 'm9=1'), 'm9'),
        (('model', '--param', 'k5'), 'NAME=VALUE'),
        (('info', '/nonexistent/bag'), 'no such bag'),
        (('features', '/nonexistent/bag'), 'no such bag'),
    ],
)
def test_bad_input_is_one_line_exit_1(args, message):
    done = bcg(*args)
    assert done.returncode == 1
    assert message in done.stderr and 'Traceback' not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_usage_error_exit_2():
    assert bcg('no-such-command').returncode == 2


def test_simulate_writes_every_stream_and_a_figure(tmp_path):
    bag, png = tmp_path / 'sim', tmp_path / 'beat.png'
    done = bcg('simulate', '--duration', '12', '--fs', '500', '--out', bag, '--png', png)
    assert done.returncode == 0, done.stderr
    info = {t.topic: t for t in bm.bag_info(bag).topics}
    assert set(info) == {
        '/bp/aortic',
        '/bcg/force',
        '/bcg/force/ascending',
        '/bcg/force/descending',
        '/bcg/limb',
        '/bcg/beats',
    }
    assert info['/bcg/beats'].count >= 12
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b'\x89PNG'
    asc = bm.read_stream(bag, bm.FORCE_CHUNK, '/bcg/force/ascending').segments[0]
    desc = bm.read_stream(bag, bm.FORCE_CHUNK, '/bcg/force/descending').segments[0]
    force = bm.read_stream(bag, bm.FORCE_CHUNK, '/bcg/force').segments[0]
    np.testing.assert_allclose(
        asc.signals['force'] + desc.signals['force'], force.signals['force'], rtol=0, atol=1e-12
    )
    beats = list(bm.read_messages(bag, topics=['/bcg/beats']))
    assert all(m.msg.scale.waves[1].label == 'J' for m in beats)


def test_simulate_states_stroke_volume_pwv_and_ppa(tmp_path):
    bag = tmp_path / 'sim'
    done = bcg(
        'simulate',
        '--duration',
        '8',
        '--fs',
        '250',
        '--pwv',
        '8',
        '--sv-ml',
        '75',
        '--no-variability',
        '--out',
        bag,
        '--png',
        '',
    )
    assert done.returncode == 0, done.stderr
    (source,) = [line for line in done.stdout.splitlines() if line.startswith('source: ')]
    assert 'stroke volume 75 ml' in source and 'aortic PWV 8 m/s' in source
    assert '120/70 mmHg at the aortic root' in source
    ppa = float(source.split('PPA root -> bifurcation ')[1].split(',')[0])
    # the stated PPA is the one in the bag: PP(P2) / PP(P0) of the (identical) beats
    seg = bm.read_stream(bag, bm.PRESSURE_CHUNK).segments[0]
    late = slice(seg.n_samples // 2, None)
    p0, p2 = seg.signals['p0_inlet'][late], seg.signals['p2_outlet'][late]
    assert 1.0 < ppa < 2.0
    assert np.ptp(p2) / np.ptp(p0) == pytest.approx(ppa, abs=0.03)
    # PPA is the tree's outcome, not an option: the old travel-model option is refused
    done = bcg('simulate', '--duration', '4', '--ppa', '1.2', '--out', tmp_path / 'x')
    assert done.returncode == 2 and 'unrecognized arguments: --ppa' in done.stderr


def test_simulate_unreachable_pressures_are_one_line_exit_1(tmp_path):
    done = bcg(
        'simulate',
        '--duration',
        '4',
        '--fs',
        '250',
        '--sbp-mmhg',
        '250',
        '--dbp-mmhg',
        '60',
        '--sv-ml',
        '40',
        '--out',
        tmp_path / 'sim',
        '--png',
        '',
    )
    assert done.returncode == 1
    assert done.stderr.count('\n') == 1 and 'cannot reach 250/60 mmHg' in done.stderr
    assert 'Traceback' not in done.stderr
    assert not (tmp_path / 'sim').exists()


def test_features_json_of_a_bp_only_bag(tmp_path):
    done = bcg(
        'features',
        ROOT / 'bags' / 'cohort',
        '--namespace',
        'subject_03',
        '--json',
        '--png',
        tmp_path / 'f.png',
    )
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    beats, summary = lines[:-1], lines[-1]['summary']
    assert len(beats) == summary['beats'] >= 20
    assert lines[-1]['simulated'] is True
    b = beats[3]['beat']
    assert [w['label'] for w in b['scale']['waves']] == ['I', 'J', 'K']
    assert [w['label'] for w in b['wrist']['waves']] == ['J', 'K', 'L']
    assert summary['signals']['scale_displacement']['waves']['J']['presence'] == 1.0
    ij = summary['signals']['scale_displacement']['pairs']['I-J']['interval_s']['mean']
    assert 0.03 < ij < 0.12
    assert (tmp_path / 'f.png').exists()


def test_features_over_a_cohort():
    done = bcg('features', ROOT / 'bags' / 'cohort', '--all-namespaces', '--json')
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert len(out['subjects']) == 20 and out['cohort']['subjects'] == 20
    scale = out['cohort']['signals']['scale_displacement']
    assert scale['waves']['J']['present_in'] == 20
    ij = scale['pairs']['I-J']['interval_s']
    assert ij['n'] == 20 and 0 < ij['se'] < ij['mean']
    per_subject = [
        s['signals']['scale_displacement']['pairs']['I-J']['interval_s']['mean']
        for s in out['subjects'].values()
    ]
    assert ij['mean'] == pytest.approx(np.mean(per_subject))


def test_import_csv_to_bag_to_features(tmp_path):
    fs = 250.0
    from bcg_nodes.core.subject import Subject, simulate

    waves = simulate(Subject(), fs, 20.0, first_onset=0.3)
    csv = tmp_path / 'bp.csv'
    t = np.arange(waves.n_samples) / fs
    np.savetxt(
        csv,
        np.c_[t, waves.p0 / PA_PER_MMHG],
        delimiter=',',
        header='t,p0 [mmHg]',
        comments='',
        fmt='%.9g',
    )
    bag = tmp_path / 'bp'
    done = bcg('import', 'csv', csv, '--time-column', 't', '--out', bag)
    assert done.returncode == 0, done.stderr
    # the default site is the aortic root, stated in the output and in the bag
    assert 'measurement site: aortic_root (the default' in done.stdout
    assert 'measured: p0; estimated: p1, p2' in done.stdout
    meta = custom_data(bag)
    assert meta['limb_bcg.measurement_site'] == 'aortic_root'
    assert (meta['limb_bcg.measured'], meta['limb_bcg.estimated']) == ('p0', 'p1,p2')
    assert 'aortic PWV 7.0 m/s' in meta['limb_bcg.estimation_method']
    seg = bm.read_stream(bag, bm.PRESSURE_CHUNK).segments[0]
    np.testing.assert_allclose(seg.signals['p0_inlet'], waves.p0, rtol=1e-8)
    assert seg.sample_rate == pytest.approx(fs)
    done = bcg('features', bag, '--json')
    summary = json.loads(done.stdout.splitlines()[-1])['summary']
    assert summary['valid_beats'] >= 20


def test_import_csv_errors_name_the_line(tmp_path):
    csv = tmp_path / 'bad.csv'
    csv.write_text(
        't,p0\n0.0,80\n0.004,81\n0.002,82\n'
        + ''.join(f'{0.004 * i:.3f},80\n' for i in range(3, 1000))
    )
    done = bcg(
        'import', 'csv', csv, '--time-column', 't', '--unit', 'mmHg', '--out', tmp_path / 'b'
    )
    assert done.returncode == 1 and 'line 4' in done.stderr, done.stderr
    done = bcg(
        'import', 'csv', csv, '--time-column', 't', '--unit', 'furlongs', '--out', tmp_path / 'b'
    )
    assert done.returncode == 1 and 'mmHg' in done.stderr


@pytest.mark.skipif(RECORD is None, reason='shared recording absent')
def test_import_wfdb_real_record(tmp_path):
    bag = tmp_path / 'rec'
    done = bcg('import', 'wfdb', RECORD, '--channel', 'ABP', '--out', bag)
    assert done.returncode == 0, done.stderr
    assert 'flagged:     0.00' in done.stdout
    info = bm.bag_info(bag)
    assert info.topics[0].topic == '/bp/aortic'
    assert info.duration_s == pytest.approx(300, abs=1)
    done = bcg('import', 'wfdb', RECORD, '--channel', 'II', '--out', tmp_path / 'ecg')
    assert done.returncode == 1 and "'II'" in done.stderr and 'mV' in done.stderr
    done = bcg('features', bag, '--json')
    assert done.returncode == 0, done.stderr
    last = json.loads(done.stdout.splitlines()[-1])
    assert any(s['end_s'] > 7.5 and s['start_s'] < 1 for s in last['flagged_spans'])
    assert last['summary']['valid_beats'] > 250


@pytest.mark.skipif(RECORD is None, reason='shared recording absent')
def test_import_wfdb_radial_record_says_what_was_estimated(tmp_path):
    bag = tmp_path / 'radial'
    done = bcg(
        'import', 'wfdb', RECORD, '--channel', 'ABP', '--site', 'radial', '--pwv', '8', '--out', bag
    )
    assert done.returncode == 0, done.stderr
    assert 'measurement site: radial' in done.stdout and '(the default' not in done.stdout
    assert 'measured: none of P0, P1, P2; estimated: p0, p1, p2' in done.stdout
    assert 'P0 estimated' in done.stdout
    meta = custom_data(bag)
    assert meta['limb_bcg.measurement_site'] == 'radial'
    assert meta['limb_bcg.measured'] == ''
    assert meta['limb_bcg.estimated'] == 'p0,p1,p2'
    method = meta['limb_bcg.estimation_method']
    assert 'P0 estimated' in method and 'radial' in method and 'aortic PWV 8.0 m/s' in method
    assert method in meta['limb_bcg.source']
    spans = json.loads(meta['limb_bcg.flagged_spans'])
    edges = sorted((s['start'], s['stop']) for s in spans if s['reason'] == 'central_estimate_edge')
    n = 300 * 125
    assert len(edges) == 2 and edges[0][0] == 0 and edges[1][1] == n
    # three channels are the aortic P0, P1, P2: no measurement site for them
    done = bcg(
        'import',
        'wfdb',
        RECORD,
        '--channel',
        'ABP,ABP,ABP',
        '--site',
        'radial',
        '--out',
        tmp_path / 'three',
    )
    assert done.returncode == 1 and 'one-site records only' in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    done = bcg('import', 'wfdb', RECORD, '--site', 'ankle', '--out', tmp_path / 'x')
    assert done.returncode == 2 and 'radial' in done.stderr


SAMPLE_BAGS = {'representative': write_representative_bag, 'cohort': write_cohort_bag}
SAMPLE_PRESSURES = ('p0_inlet', 'p1_arch', 'p2_outlet')


@pytest.fixture(scope='module')
def regenerated_sample_bags(tmp_path_factory):
    """The shipped sample bags as the command makes them on this machine (written once)."""
    out = tmp_path_factory.mktemp('sample_bags')
    for name, write in SAMPLE_BAGS.items():
        write(out / name)
    return out


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason='known problem (README): the sample bags are reproduced bit for bit only on a CPU '
    'like the one that made them; elsewhere the steady-beat fit (subject.fit_subject, '
    "scipy's least_squares) amplifies numpy's CPU-dependent complex-multiply rounding to "
    'about 1e-6 of the pressure (9.1e-7 measured on the cohort)',
)
def test_shipped_sample_bags_are_what_the_command_makes(regenerated_sample_bags):
    for name in SAMPLE_BAGS:
        ours = list(bm.read_messages(regenerated_sample_bags / name))
        shipped = list(bm.read_messages(ROOT / 'bags' / name))
        assert len(ours) == len(shipped)
        assert all(cdr(a.msg) == cdr(b.msg) and a.topic == b.topic for a, b in zip(ours, shipped))


@pytest.mark.slow
def test_shipped_sample_bags_are_what_the_command_makes_to_rounding(regenerated_sample_bags):
    """On any CPU: the same messages, stamps, indices and rates; the pressures within 1e-5
    of each array's largest value (the cross-CPU spread above, with a margin of 10)."""
    total = sum(f.stat().st_size for f in (ROOT / 'bags').rglob('*') if f.is_file())
    assert total < 5e6
    for name in SAMPLE_BAGS:
        ours = list(bm.read_messages(regenerated_sample_bags / name))
        shipped = list(bm.read_messages(ROOT / 'bags' / name))
        assert len(ours) == len(shipped)
        for a, b in zip(ours, shipped):
            assert (a.topic, a.msgtype, a.log_time_ns) == (b.topic, b.msgtype, b.log_time_ns)
            mine, theirs = bm.as_mapping(a.msg), bm.as_mapping(b.msg)
            assert mine.keys() == theirs.keys()
            for key, value in mine.items():
                if key in SAMPLE_PRESSURES:
                    x, y = np.asarray(value), np.asarray(theirs[key])
                    assert x.shape == y.shape and np.isfinite(x).all()
                    assert np.max(np.abs(x - y)) <= 1e-5 * np.max(np.abs(y)), (name, key)
                else:
                    assert value == theirs[key], (name, key)


def test_demo_runs_on_the_shipped_bag(tmp_path):
    done = bcg('demo', '--out', tmp_path / 'demo')
    assert done.returncode == 0, done.stderr
    assert 'scale_displacement' in done.stdout and 'interval (ms)' in done.stdout
    assert (tmp_path / 'demo' / 'beat.png').exists()
    assert (tmp_path / 'demo' / 'recording.png').stat().st_size > 50_000  # the whole recording
    assert f'wrote {tmp_path / "demo" / "recording.png"}' in done.stdout
    assert bm.bag_info(tmp_path / 'demo' / 'simulated').message_count > 1000


def test_replay_records_every_topic_and_matches_offline(tmp_path):
    """The main job: the graph in one process, every topic recorded, same beats as offline."""
    from bcg_nodes.bags import bag_features

    done = bcg('replay', ROOT / 'bags' / 'representative', '--record', tmp_path / 'out')
    assert done.returncode == 0, done.stderr
    assert 'interval (ms)' in done.stdout and 'limb BCG from the ROS graph' in done.stdout
    bag = tmp_path / 'out' / 'bag'
    topics = {t.topic: t for t in bm.bag_info(bag).topics}
    for topic in (
        '/bp/aortic',
        '/bcg/force',
        '/bcg/force/ascending',
        '/bcg/force/descending',
        '/bcg/limb',
        '/bcg/beats',
        '/diagnostics',
        '/clock',
    ):
        assert topic in topics, sorted(topics)
    offline = bag_features(ROOT / 'bags' / 'representative')
    recorded = [m.msg for m in bm.read_messages(bag, topics=['/bcg/beats'])]
    assert len(recorded) == len(offline.records) == topics['/bcg/beats'].count
    for msg, rec in zip(recorded, offline.records):
        assert msg.beat_index == rec.beat_index and msg.valid == rec.valid
        for sig in ('scale', 'wrist', 'force'):
            for w, r in zip(getattr(msg, sig).pairs, getattr(rec, sig).pairs):
                assert w.interval == pytest.approx(r.interval, rel=1e-9, abs=1e-12)
                assert w.amplitude == pytest.approx(r.amplitude, rel=1e-9, abs=1e-15)
    assert (tmp_path / 'out' / 'beat.png').exists()
    # every pressure sample went through: the recorded limb stream is complete
    limb = bm.read_stream(bag, bm.LIMB_BCG_CHUNK, '/bcg/limb')
    assert limb.gaps == [] and limb.n_samples == 75000
