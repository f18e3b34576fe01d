"""Flags travel with the data (issue 14, item 9): the spans ``bcg import`` flags reach every
consumer. A CSV with NaN runs and an artefact is imported with ``bcg import csv``; ``bcg
features`` (offline) and the graph (the playback publishes the bag's spans on
``/bp/flagged_spans``) make every beat touching an import span invalid with the import's
reason, and agree beat for beat.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import bcg
from msgsamples import assert_same_beat

from bcg_msgs_py.spans import read_flagged_spans
from bcg_nodes.bags import bag_features
from bcg_nodes.core.beat_shape import generate_p0
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

FS = 250.0
RUNS_S = {'nan_interpolated': (8.0, 8.1), 'nan_gap': (14.0, 14.6)}  # NaN runs
SPIKE_S = (20.0, 20.04)  # 1e6 mmHg: impossible_pressure


@pytest.fixture(scope='module')
def imported(tmp_path_factory):
    """The CSV imported by ``bcg import csv``: (bag path, its spans)."""
    tmp = tmp_path_factory.mktemp('flags')
    g = generate_p0(FS, 30.0, heart_rate_bpm=70, sbp=mmhg_to_pa(125), dbp=mmhg_to_pa(75), rng=5)
    p = pa_to_mmhg(np.array(g.p0, float))
    for a, b in RUNS_S.values():
        p[round(a * FS) : round(b * FS)] = np.nan
    p[round(SPIKE_S[0] * FS) : round(SPIKE_S[1] * FS)] = 1e6
    csv = tmp / 'bp.csv'
    rows = ['t,p0'] + [
        f'{i / FS:.6f},{"" if np.isnan(v) else repr(float(v))}' for i, v in enumerate(p)
    ]
    csv.write_text('\n'.join(rows) + '\n')
    bag = tmp / 'bag'
    run = bcg('import', 'csv', csv, '--unit', 'mmHg', '--time-column', 't', '--out', bag)
    assert run.returncode == 0, run.stderr
    return bag, read_flagged_spans(bag)


def _touching(record, spans, fs=FS):
    lo = record.onset_sample_index
    hi = lo + record.duration * fs
    return [s for s in spans if s.start < hi and s.stop > lo]


@pytest.mark.unit
def test_the_import_spans_are_stored_and_read_back(imported):
    bag, spans = imported
    reasons = {s.reason for s in spans}
    assert {'nan_interpolated', 'nan_gap', 'impossible_pressure'} <= reasons
    for reason, (a, _) in RUNS_S.items():
        assert any(s.reason == reason and s.start == round(a * FS) for s in spans)


@pytest.mark.unit
def test_offline_every_beat_touching_an_import_span_is_invalid_with_its_reason(imported):
    bag, spans = imported
    feats = bag_features(bag)
    touched = [(r, _touching(r, spans)) for r in feats.records]
    hit = [(r, s) for r, s in touched if s]
    assert len(hit) >= 4
    for r, s in hit:
        assert not r.valid
        for span in s:
            assert f'{span.reason} at samples {span.start}-{span.stop}' in r.invalid_reason
    assert sum(r.valid for r, s in touched if not s) >= 0.6 * len(feats.records)
    for span in spans:  # the import's spans are among the reported ones
        assert span in feats.spans


@pytest.mark.cli
def test_bcg_features_reports_the_import_spans_and_invalid_beats(imported):
    bag, spans = imported
    run = bcg('features', bag, '--json')
    assert run.returncode == 0, run.stderr
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    beats = [x['beat'] for x in lines if 'beat' in x]
    summary = next(x for x in lines if 'summary' in x)
    assert {'nan_gap', 'impossible_pressure'} <= {s['reason'] for s in summary['flagged_spans']}
    gap = next(s for s in spans if s.reason == 'nan_gap')
    over = [b for b in beats if b['onset_sample_index'] < gap.stop and b['valid'] is False]
    assert any('nan_gap' in b['invalid_reason'] for b in over)


@pytest.mark.ros
def test_the_graph_applies_the_import_spans_beat_for_beat_as_offline(imported):
    from bcg_nodes.harness import Graph
    from bcg_nodes.topics import BEATS

    bag, spans = imported
    offline = bag_features(bag).records
    with Graph(params={'bp_playback': {'bag': str(bag), 'rate': 0.0}}) as g:
        result = g.run(timeout=90)
        assert g.nodes['bp_playback'].counters['flagged_spans'] == len(spans)
        assert g.nodes['wave_analysis'].counters['record_spans'] == len(spans)
    beats = result.messages[BEATS]
    assert len(beats) == len(offline)
    for msg, rec in zip(beats, offline):
        assert_same_beat(msg, rec, tol=1e-9)
        if _touching(rec, spans):
            assert not msg.valid and 'flagged in the record' in msg.invalid_reason
