"""``bcg bench``: a smoke test of ``--quick`` (JSON structure, nothing lost). The byte-level
fast paths the benchmark relies on (chunk and beat CDR, a chunk's header) are tested in
test_cdr.py."""

from __future__ import annotations

import json

import pytest
from helpers import python_module

from bcg_nodes.bench.common import CHUNKS, PLANS


def _ratio_row(row):
    assert row['samples_per_s'] > 0 and row['floor_samples_per_s'] > 0
    assert row['ratio'] == pytest.approx(row['samples_per_s'] / row['floor_samples_per_s'])


@pytest.mark.cli
@pytest.mark.slow
def test_quick_bench_json(tmp_path):
    proc = python_module('bcg_nodes.bench', '--quick', '--json', '--workdir', tmp_path, timeout=110)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert '[bench' in proc.stderr  # progress on stderr
    report = json.loads(proc.stdout)
    assert report['mode'] == 'quick'
    assert report['machine']['cores'] >= 1 and report['machine']['cpu'] is not None
    core = report['core']
    for key in (
        'filter_one_call',
        'filter_chunks_50',
        'filter_chunks_500',
        'aorta_body_one_call',
        'core_with_waves_one_call',
        'core_with_waves_chunks_50',
        'core_with_waves_chunks_500',
    ):
        _ratio_row(core[key])
    rows = report['graph']['rows']
    assert [r['chunk'] for r in rows] == list(CHUNKS)
    for row in rows:
        assert row['messages_lost'] == 0 and row['passthrough_messages_lost'] == 0
        assert row['real']['finished'] and row['passthrough']['finished']
        assert row['rtf'] > 0 and row['passthrough_rtf'] > 0
        assert row['ratio'] == pytest.approx(row['rtf'] / row['passthrough_rtf'])
        assert row['seconds_of_data'] == pytest.approx(
            PLANS['quick']['graph_s'][row['chunk']], rel=1e-6
        )
        assert row['beats'] > 0
        published = row['real']['messages_published']
        assert (
            published['/bp/aortic'] > 0
            and row['real']['recorded']['/bcg/limb'] == published['/bcg/limb']
        )
    for key in ('latency', 'latency_with_recorder'):
        lat = report[key]
        hops = {**lat['hops_ms'], **lat['end_to_end_ms']}
        for name, hop in hops.items():
            if hop['n'] == 0:  # a quick run may end before a beat is final
                assert name.startswith('beat end')
                continue
            assert 0 <= hop['p50_ms'] <= hop['p99_ms'] <= hop['max_ms']
        assert all(h['n'] > 0 for h in lat['hops_ms'].values())
        assert set(lat['cpu_share_by_node']) >= {'aorta', 'body', 'wave_analysis', 'bp_playback'}
    mem = report['memory']
    assert (
        mem['short']['peak_rss_mb'] > 0
        and mem['long']['seconds_of_data'] > mem['short']['seconds_of_data']
    )
    assert mem['growth_mb'] == pytest.approx(
        mem['long']['peak_rss_mb'] - mem['short']['peak_rss_mb']
    )
    assert mem['graph']['long']['seconds_of_data'] > mem['graph']['short']['seconds_of_data']
    proc_ = report['processes']
    assert proc_['rtf_multi'] > 0 and proc_['rtf_one'] > 0
    assert proc_['multi']['hops_ms']['aorta (pressure -> force published)']['n'] > 0
    verdict = report['verdict']
    assert verdict['messages_lost'] == {'value': 0, 'target': 0, 'met': True}
    for key in (
        'filter_vs_floor',
        'graph_rtf',
        'graph_vs_passthrough',
        'hop_p99_ms',
        'memory_growth_mb',
        'graph_memory_growth_mb',
    ):
        assert isinstance(verdict[key]['met'], bool)
