"""``bcg replay BAG --measured``: a measured recording's /measured/* streams played beside its
BP into the measured_analysis node on real DDS; the live measured beats equal the offline
analysis of the same bag (``bcg features --measured``), and the recording holds them beside
the model's."""

from __future__ import annotations

import json

import pytest
from helpers import bcg, one_error_line
from rosbags.highlevel import AnyReader

pytestmark = [pytest.mark.cli, pytest.mark.slow]


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('measured_replay') / 'rec'
    made = bcg(
        'simulate',
        '--measured-like',
        'MODERATE',
        '--duration',
        '24',
        '--fs',
        '250',
        '--seed',
        '4',
        '--out',
        out,
    )
    assert made.returncode == 0, made.stderr
    return out


def test_live_measured_beats_equal_the_offline_analysis(bag, tmp_path):
    live = bcg('replay', bag, '--measured', '--json', '--record', tmp_path / 'run', timeout=300)
    assert live.returncode == 0, live.stderr
    report = json.loads(live.stdout)
    offline = bcg('features', bag, '--measured', '--json')
    assert offline.returncode == 0, offline.stderr
    lines = [json.loads(line) for line in offline.stdout.splitlines()]
    beats = [d['beat'] for d in lines if 'beat' in d]
    ensembles = [d['ensemble'] for d in lines if 'ensemble' in d]
    summary = lines[-1]['summary']
    measured = report['measured']
    assert measured['summary']['beats'] == summary['beats'] == len(beats) >= 20
    assert measured['summary']['valid_beats'] == summary['valid_beats'] >= 12
    assert measured['ensembles'] == len(ensembles) >= 1
    live_j = measured['summary']['signals']['scale_displacement']['waves']['J']['time_s']
    assert live_j == summary['signals']['scale_displacement']['waves']['J']['time_s']
    assert report['summary']['valid_beats'] >= 15  # the model's beats on the same BP
    with AnyReader([tmp_path / 'run' / 'bag']) as reader:  # rosbags: an independent reader
        counts = {c.topic: c.msgcount for c in reader.connections}
        got = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == '/measured/beats']
            )
        ]
    assert counts['/measured/beats'] == len(beats) and counts['/measured/ensemble'] == len(
        ensembles
    )
    assert [m.onset_sample_index for m in got] == [b['onset_sample_index'] for b in beats]
    for topic in ('/measured/ecg', '/measured/scale_displacement', '/bcg/beats', '/bp/aortic'):
        assert counts.get(topic, 0) > 0, topic


def test_a_bag_without_measured_streams_is_refused_in_one_line(tmp_path):
    res = bcg('replay', 'bags/representative', '--measured')
    one_error_line(res, 1, '--measured', 'no measured scale displacement or wrist acceleration')
