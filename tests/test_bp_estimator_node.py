"""The bp_estimator node on real DDS: BeatFeatures in, one BpEstimate per beat out, equal to
the core's offline estimator on the same beats; live readings by parameter; refusals.

The ridge model is a tiny one trained here (4 simulated subjects of 10 s, about 3 s) and
handed to the node as ``model_file``: what the node computes is compared with the core on the
same model, whatever its accuracy.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from helpers import bcg, one_error_line, start_bcg, stop_processes

import bcg_msgs_py as bm
from bcg_nodes.bags import bag_features
from bcg_nodes.core import bp_estimator as core
from bcg_nodes.core.bp_dataset import DatasetSpec, Interventions, simulate_dataset
from bcg_nodes.harness import PIPELINE, Graph
from bcg_nodes.topics import BEATS, BP_ESTIMATE

READING = 't=20,sbp=120,dbp=80,unit=mmHg'


@pytest.fixture(scope='module')
def model_file(tmp_path_factory):
    """A ridge model of the wrist and scale sensors, trained on 4 tiny simulated subjects."""
    spec = DatasetSpec(
        segment_s=10.0, interventions=dataclasses.replace(Interventions(), n_segments=1)
    )
    ds = simulate_dataset(spec, 4, rng=3, workers=1)
    bundles = {s: core.train_ridge(ds, s) for s in ('wrist', 'scale')}
    return core.save_bundles(bundles, tmp_path_factory.mktemp('bp') / 'model.json')


@pytest.fixture(scope='module')
def beats():
    """The representative bag's beats by the offline analysis: (BeatRecord, stamp ns)."""
    feats = bag_features('bags/representative')
    return [(r, feats.start_ns + round(r.onset_time * 1e9)) for r in feats.records]


def _offline_per_beat(records, model_file, sensor='wrist', readings=()):
    """The core estimator fed one beat per call, as the node feeds it."""
    est = core.BpEstimator(
        'ridge',
        sensor,
        bundle=core.load_bundles(model_file)[sensor],
        readings=[core.parse_reading(r) for r in readings],
    )
    return [e for r in records for e in est.update([r])]


def _publish(graph, records_and_stamps, frame='subject_b'):
    from bcg_msgs.msg import BeatFeatures
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    pub = graph.collector.create_publisher(
        BeatFeatures, BEATS, QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    )
    assert graph.spin_until(lambda: pub.get_subscription_count() >= 1, 20.0)
    graph.spin_until(lambda: False, 0.3)  # the node's side of the connection settles
    for rec, stamp in records_and_stamps:
        pub.publish(bm.record_to_cdr(bm.BEAT_FEATURES, rec, stamp_ns=stamp, frame_id=frame))
        graph.executor.spin_once(timeout_sec=0)
    return pub


def _valid_means_finite(estimates):
    for e in estimates:
        for name in core.ESTIMATES:
            v = getattr(e, name)
            assert v.valid == math.isfinite(v.value) == math.isfinite(v.sd), (name, v)
            assert v.valid or v.reason, (name, v)
        assert e.valid == (not e.invalid_reason)


@pytest.mark.ros
def test_node_in_the_graph_gives_the_offline_estimates(model_file):
    """playback -> aorta -> body -> wave_analysis -> bp_estimator in one process: one
    BpEstimate per beat, stamped as the beat, equal (exactly) to the core fed the same beats;
    the cuff reading at 20 s calibrates the beats after 30 s (DBP valid from there only)."""
    params = {
        'bp_playback': {'bag': 'bags/representative', 'rate': 0.0},
        'bp_estimator': {'model_file': str(model_file), 'readings': [READING]},
    }
    with Graph([*PIPELINE, 'bp_estimator'], params, collect=(BEATS, BP_ESTIMATE)) as g:
        result = g.run(timeout=120)
        counters = dict(g.nodes['bp_estimator'].counters)
    beats, live = result.messages[BEATS], result.messages[BP_ESTIMATE]
    assert len(live) == len(beats) == counters['estimates'] > 100
    records = [bm.beat_record(b) for b in beats]
    want = _offline_per_beat(records, model_file, readings=[READING])
    got = [bm.bp_estimate(m) for m in live]
    assert [repr(e) for e in got] == [repr(e) for e in want]  # exact: floats, NaN, reasons
    for m, b in zip(live, beats):
        assert bm.stamp_to_ns(m.header.stamp) == bm.stamp_to_ns(b.header.stamp)
    _valid_means_finite(got)
    calibrated = [e.onset_time > 30.0 for e in got]
    assert [e.dbp.valid for e in got] == calibrated and any(calibrated) and not all(calibrated)
    first = next(e for e in got if e.dbp.valid)
    assert first.dbp.value == pytest.approx(80 * 133.322387415, rel=1e-9)
    assert first.sbp.value == pytest.approx(first.dbp.value + first.pp.value, rel=1e-12)
    assert counters['valid_estimates'] == sum(e.valid for e in got)


@pytest.mark.unit
def test_estimates_do_not_depend_on_the_grouping(model_file, beats):
    records = [r for r, _ in beats]
    bundle = core.load_bundles(model_file)['wrist']
    together = core.estimate_beats(records, bundle=bundle, sensor='wrist')
    assert [repr(e) for e in together] == [repr(e) for e in _offline_per_beat(records, model_file)]


@pytest.mark.ros
def test_invalid_beats_give_invalid_estimates_with_reasons(model_file, beats):
    """An invalid beat (flagged span) and a beat with no wave found: invalid estimates whose
    reasons say why, NaN exactly where not valid; a beat the core refuses (a NaN onset) is
    dropped and counted; the node keeps going."""
    rec, stamp = beats[3]
    flagged = dataclasses.replace(rec, valid=False, invalid_reason='overlaps a gap')
    no_waves = dataclasses.replace(
        rec,
        wrist=dataclasses.replace(
            rec.wrist,
            waves=tuple(
                dataclasses.replace(
                    w,
                    found=False,
                    missing_reason='x',
                    time_after_onset=math.nan,
                    amplitude=math.nan,
                )
                for w in rec.wrist.waves
            ),
            pairs=tuple(
                dataclasses.replace(p, valid=False, interval=math.nan, amplitude=math.nan)
                for p in rec.wrist.pairs
            ),
        ),
    )
    sent = [(rec, stamp), (flagged, stamp + 1), (no_waves, stamp + 2), beats[4]]
    no_onset = dataclasses.replace(rec, onset_time=math.nan)  # refused by the core: dropped
    with Graph(['bp_estimator'], {'bp_estimator': {'model_file': str(model_file)}},
               collect=(BP_ESTIMATE,)) as g:  # fmt: skip
        _publish(g, [*sent[:3], (no_onset, stamp + 3), sent[3]])
        assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= len(sent), 20.0)
        g.spin_until(lambda: False, 0.2)  # nothing more comes
        counters = g.nodes['bp_estimator'].counters
        assert (counters['beats'], counters['beats_refused']) == (len(sent) + 1, 1)
    assert len(g.messages[BP_ESTIMATE]) == len(sent)
    got = [bm.bp_estimate(m) for m in g.messages[BP_ESTIMATE]]
    _valid_means_finite(got)
    assert [e.valid for e in got] == [True, False, False, True]
    assert got[1].invalid_reason == 'beat invalid: overlaps a gap'
    assert all(not getattr(got[1], n).valid for n in core.ESTIMATES)
    assert got[2].invalid_reason and not got[2].pwv.valid and got[2].pwv.reason
    assert [repr(e) for e in got] == [
        repr(e) for e in _offline_per_beat([r for r, _ in sent], model_file)
    ]


@pytest.mark.ros
def test_a_reading_added_at_run_time_by_parameter(model_file, beats):
    """readings set at run time: a new reading is applied as offline with it from the start
    would (its window passed later); a malformed one, or a list dropping a reading, is
    refused with the reason and the old list kept."""
    from rclpy.parameter import Parameter

    half = len(beats) // 3  # about 50 s: before the reading's window (40 +- 10 s) ends
    later = 't=40,sbp=118,dbp=78,unit=mmHg'
    with Graph(['bp_estimator'], {'bp_estimator': {'model_file': str(model_file)}},
               collect=(BP_ESTIMATE,)) as g:  # fmt: skip
        node = g.nodes['bp_estimator']
        pub = _publish(g, beats[:half])
        assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= half, 20.0)
        ok = node.set_parameters([Parameter('readings', value=[later])])[0]
        assert ok.successful, ok.reason
        bad = node.set_parameters([Parameter('readings', value=[later, 't=50,sbp=120'])])[0]
        assert not bad.successful and 'unit' in bad.reason
        dropped = node.set_parameters([Parameter('readings', value=[READING])])[0]
        assert not dropped.successful and 'can only be added' in dropped.reason
        assert node.param('readings') == [later]
        for rec, stamp in beats[half:]:
            pub.publish(bm.record_to_cdr(bm.BEAT_FEATURES, rec, stamp_ns=stamp))
            g.executor.spin_once(timeout_sec=0)
        assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= len(beats), 20.0)
        assert node.estimator.calibration['dbp'][2] == 1
    got = [bm.bp_estimate(m) for m in g.messages[BP_ESTIMATE]]
    want = _offline_per_beat([r for r, _ in beats], model_file, readings=[later])
    assert [repr(e) for e in got] == [repr(e) for e in want]
    assert any(e.dbp.valid for e in got) and not got[half - 1].dbp.valid


@pytest.mark.cli
@pytest.mark.parametrize(
    'param, says',
    [
        ("readings:=['t=30,sbp=120']", 'give the pressure unit'),
        ('sensor:=elbow', 'sensor must be one of scale, wrist, both'),
        ('model_file:=/nonexistent/model.json', 'model_file'),
        ('ensemble_beats:=0', 'ensemble_beats must be within 1-100'),
        ("body:=['k5=-1']", 'k5'),
        ("body:=['k5 900e3']", 'body item takes NAME=VALUE'),
    ],
)
def test_bad_parameters_are_one_line(param, says):
    done = bcg('node', 'bp_estimator', '--ros-args', '-p', param, timeout=60)
    one_error_line(done, 1, 'bp_estimator', says)


@pytest.mark.cli
def test_the_node_runs_as_its_own_process(tmp_path, model_file, beats):
    """``bcg node bp_estimator`` as an OS process (real DDS between processes): the estimates
    of the test's beats are the core's."""
    log = tmp_path / 'node.log'
    sent = beats[:40]
    with Graph(nodes=(), collect=(BP_ESTIMATE,)) as g:
        proc = start_bcg(
            'node', 'bp_estimator', '--ros-args', '-p', f'model_file:={model_file}',
            '-p', f'readings:=["{READING}"]', stderr=log.open('w'),
        )  # fmt: skip
        try:
            assert g.spin_until(lambda: g.collector.count_publishers(BP_ESTIMATE) == 1, 40.0), (
                log.read_text()
            )
            _publish(g, sent)
            assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= len(sent), 30.0), (
                len(g.messages[BP_ESTIMATE]),
                log.read_text(),
            )
        finally:
            stop_processes([proc])
    got = [bm.bp_estimate(m) for m in g.messages[BP_ESTIMATE]]
    want = _offline_per_beat([r for r, _ in sent], model_file, readings=[READING])
    assert [repr(e) for e in got] == [repr(e) for e in want]
    assert all(m.header.frame_id == 'subject_b' for m in g.messages[BP_ESTIMATE])


@pytest.mark.cli
@pytest.mark.slow
def test_a_reading_set_by_bcg_param_reaches_the_node_process(tmp_path, model_file, beats):
    """``bcg param set bp_estimator readings [...]`` on the node as its own process: the
    added reading (a PWV at 8 s) calibrates the beats past its window, as the core given it
    at that point; a list dropping a reading is refused in one line."""
    log = tmp_path / 'node.log'
    later = 't=8,pwv=7.5'
    first, rest = beats[:20], beats[20:60]
    with Graph(nodes=(), collect=(BP_ESTIMATE,)) as g:
        proc = start_bcg(
            'node', 'bp_estimator', '--ros-args', '-p', f'model_file:={model_file}',
            '-p', f'readings:=["{READING}"]', stderr=log.open('w'),
        )  # fmt: skip
        try:
            assert g.spin_until(lambda: g.collector.count_publishers(BP_ESTIMATE) == 1, 40.0), (
                log.read_text()
            )
            pub = _publish(g, first)
            assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= len(first), 30.0)
            done = bcg('param', 'set', 'bp_estimator', 'readings', f"['{READING}', '{later}']",
                       '--timeout', 20, timeout=60)  # fmt: skip
            assert done.returncode == 0, done.stderr
            refused = bcg('param', 'set', 'bp_estimator', 'readings', f"['{later}']",
                          '--timeout', 20, timeout=60)  # fmt: skip
            one_error_line(refused, 1, 'refused readings', 'can only be added')
            for rec, stamp in rest:
                pub.publish(bm.record_to_cdr(bm.BEAT_FEATURES, rec, stamp_ns=stamp))
                g.executor.spin_once(timeout_sec=0)
            n = len(first) + len(rest)
            assert g.spin_until(lambda: len(g.messages[BP_ESTIMATE]) >= n, 30.0), log.read_text()
        finally:
            stop_processes([proc])
    assert 'reading added: t=8,pwv=7.5' in log.read_text()
    est = core.BpEstimator(
        'ridge',
        'wrist',
        bundle=core.load_bundles(model_file)['wrist'],
        readings=[core.parse_reading(READING)],
    )
    want = [e for r, _ in first for e in est.update([r])]
    est.add_reading(core.parse_reading(later))
    want += [e for r, _ in rest for e in est.update([r])]
    got = [bm.bp_estimate(m) for m in g.messages[BP_ESTIMATE]]
    assert [repr(e) for e in got] == [repr(e) for e in want]
    # applied once the beats passed its window (8 +- 10 s), which beat 20 had not reached
    assert first[-1][0].onset_time < 18.0
    assert [e.pwv.calibrated for e in got] == [e.onset_time > 18.0 for e in got]
    assert sum(e.pwv.calibrated for e in got) > 20


@pytest.mark.cli
@pytest.mark.slow
def test_replay_estimate_records_the_estimates(tmp_path, model_file):
    """``bcg replay --estimate --record``: /bcg/bp_estimate recorded, one per recorded beat,
    read back by rosbags (bcg_msgs_py) and by the mcap reader alone, equal to the core on the
    recorded beats; the JSON summary counts them; the estimates' figure is written."""
    import json

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from msgsamples import plain, same

    out = tmp_path / 'run'
    done = bcg(
        'replay', 'bags/representative', '--record', out, '--estimate', '--reading', READING,
        '--param', f'bp_estimator.model_file={model_file}', '--json', timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    facts = json.loads(done.stdout)
    bag = out / 'bag'
    beats = [bm.beat_record(m.msg) for m in bm.read_messages(bag, [BEATS])]
    stamped = list(bm.read_bp_estimates(bag, BP_ESTIMATE))
    recorded = [e for _, e in stamped]
    assert len(recorded) == len(beats) == facts['summary']['beats'] > 100
    want = _offline_per_beat(beats, model_file, readings=[READING])
    assert [repr(e) for e in recorded] == [repr(e) for e in want]
    summary = facts['estimates']['topics'][BP_ESTIMATE]['summary']
    assert summary['beats'] == len(recorded)
    assert summary['valid_beats'] == sum(e.valid for e in recorded)
    assert summary['estimates']['dbp']['valid'] == sum(e.dbp.valid for e in recorded) > 0
    assert summary['estimates']['pwv']['mean'] == pytest.approx(
        sum(e.pwv.value for e in recorded) / len(recorded), rel=1e-12
    )
    assert facts['estimates']['figure'] == str(out / 'bp_estimate.png')
    assert (out / 'bp_estimate.png').stat().st_size > 10_000
    (mcap_file,) = bag.glob('*.mcap')
    with mcap_file.open('rb') as f:
        decoded = [
            plain(m)
            for _s, channel, _m, m in make_reader(
                f, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
            if channel.topic == BP_ESTIMATE
        ]
    raw = [m.msg for m in bm.read_messages(bag, [BP_ESTIMATE])]
    assert len(decoded) == len(raw)
    assert all(same(d, bm.as_mapping(r)) for d, r in zip(decoded, raw))
    info = bcg('info', bag, '--json')
    assert info.returncode == 0, info.stderr
    topics = {t['topic']: t for t in json.loads(info.stdout)['topics']}
    assert topics[BP_ESTIMATE]['type'] == bm.BP_ESTIMATE
    assert topics[BP_ESTIMATE]['count'] == len(recorded)
    echo = bcg('echo', bag, '--topic', BP_ESTIMATE, '--json')
    assert echo.returncode == 0, echo.stderr
    lines = [json.loads(line) for line in echo.stdout.splitlines()]
    assert len(lines) == len(recorded)
    assert lines[-1]['msg']['dbp']['value'] == recorded[-1].dbp.value


@pytest.mark.cli
def test_replay_estimate_flags_are_checked_first():
    one_error_line(
        bcg('replay', 'bags/representative', '--reading', READING), 2, '--reading needs --estimate'
    )
    one_error_line(
        bcg('replay', 'bags/representative', '--estimate', '--reading', 't=3,pwv=90'),
        1,
        '--reading',
        'outside 2-30 m/s',
    )


@pytest.mark.unit
def test_monitor_shows_the_latest_estimate(samples):
    """The monitor's view of a BpEstimate topic: the counts and the last estimate's line in
    display units (PWV m/s, PP mmHg, calibrated marked *), its values in SI in the snapshot."""
    from bcg_nodes.core.units import pa_to_mmhg
    from bcg_nodes.monitoring import GraphMonitor, format_table, to_json_line

    msg = samples[bm.BP_ESTIMATE]
    invalid = dataclasses.replace(msg, beat_index=43, valid=False, invalid_reason='beat invalid: x')
    mon = GraphMonitor()
    mon.watch(BP_ESTIMATE, bm.BP_ESTIMATE, chunks=False)
    for i, m in enumerate((invalid, msg)):
        m = dataclasses.replace(m, beat_index=42 + i)
        mon.add_estimate(BP_ESTIMATE, 10**9 * (i + 1), m)
        mon.add(BP_ESTIMATE, 10**9 * (i + 1))
    snap = mon.snapshot(3 * 10**9)
    e = snap['estimates'][BP_ESTIMATE]
    assert (e['valid_estimates'], e['invalid_estimates'], e['beat_index']) == (1, 1, 43)
    assert e['values']['pp'] == {
        'value': msg.pp.value, 'unit': 'Pa', 'valid': True, 'calibrated': True
    }  # fmt: skip
    table = format_table(snap)
    assert f'BP estimates on {BP_ESTIMATE} (ridge, wrist): valid 1  invalid 1' in table
    assert f'beat 43: PWV {msg.pwv.value:.2f} m/s, PP {pa_to_mmhg(msg.pp.value):.2f} mmHg*' in table
    assert 'DBP' not in table.split('BP estimates on')[1]  # not valid: left out
    assert '"estimates"' in to_json_line(snap)


@pytest.mark.cli
@pytest.mark.slow
def test_replay_measured_estimate_runs_a_second_estimator(tmp_path, model_file):
    """``--measured --estimate``: a second estimator on /measured/beats, its estimates on
    /measured/bp_estimate, one per measured beat, equal to the core on them."""
    import json

    from bcg_nodes.topics import MEASURED_BEATS, MEASURED_BP_ESTIMATE

    rec = tmp_path / 'rec'
    made = bcg('simulate', '--measured-like', 'MODERATE', '--duration', '24', '--fs', '250',
               '--seed', '4', '--out', rec)  # fmt: skip
    assert made.returncode == 0, made.stderr
    out = tmp_path / 'run'
    done = bcg(
        'replay', rec, '--measured', '--estimate', '--sensor', 'scale', '--record', out,
        '--param', f'bp_estimator.model_file={model_file}',
        '--param', f'measured_bp_estimator.model_file={model_file}', '--json', timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    topics = json.loads(done.stdout)['estimates']['topics']
    assert set(topics) == {BP_ESTIMATE, MEASURED_BP_ESTIMATE}
    assert {t['sensor'] for t in topics.values()} == {'scale'}
    beats = [bm.beat_record(m.msg) for m in bm.read_messages(out / 'bag', [MEASURED_BEATS])]
    got = [e for _, e in bm.read_bp_estimates(out / 'bag', MEASURED_BP_ESTIMATE)]
    assert len(got) == len(beats) == topics[MEASURED_BP_ESTIMATE]['summary']['beats'] >= 20
    want = _offline_per_beat(beats, model_file, sensor='scale')
    assert [repr(e) for e in got] == [repr(e) for e in want]
    _valid_means_finite(got)
