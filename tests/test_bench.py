"""``bcg bench``: a smoke test of ``--quick`` (JSON structure, nothing lost) and the byte-level
fast paths the benchmark relies on (chunk and beat CDR, the pass-through nodes' bytes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_nodes import bench


def test_chunk_cdr_fast_path_equals_rosbags():
    rng = np.random.default_rng(3)
    store = bm.typestore()
    for msgtype in bm.CHUNK_TYPES:
        names = bm.chunk_signal_names(msgtype)
        for frame in ('', 'a', 'abcd', 'subject-12'):
            for n in (0, 1, 7, 50):
                arrays = {k: rng.standard_normal(n) for k in names}
                kw = dict(
                    stamp_ns=1_234_567_890_123 + n,
                    sample_rate=500.0,
                    first_sample_index=77 + n,
                    frame_id=frame,
                )
                ref = bytes(store.serialize_cdr(bm.make_chunk(msgtype, **kw, **arrays), msgtype))
                assert bm.chunk_to_cdr(msgtype, **kw, **arrays) == ref
                chunk = bm.chunk_from_cdr(msgtype, ref)
                assert (
                    chunk.stamp_ns,
                    chunk.first_sample_index,
                    chunk.sample_rate,
                    chunk.header.frame_id,
                ) == (kw['stamp_ns'], kw['first_sample_index'], 500.0, frame)
                assert len(chunk) == n and bm.stamp_to_ns(chunk.header.stamp) == kw['stamp_ns']
                for k in names:
                    np.testing.assert_array_equal(bm.chunk_arrays(chunk)[k], arrays[k])


def test_beat_record_cdr_equals_the_serialized_message():
    from bcg_nodes.core.pipeline import run_model

    w = bench.generate_bp(12.0)
    sim = run_model(w.p0, w.p1, w.p2, bench.FS)
    records, _ = sim.features()
    flat = np.zeros_like(w.p0)  # no BCG: every wave missing, with its reason
    missing, _ = __import__('bcg_nodes.core.analysis', fromlist=['analyse']).analyse(
        bench.FS, w.p0, flat, flat, flat
    )
    assert records and missing
    for rec in records + missing:
        for stamp, frame in ((0, ''), (98_765_432_101, 'subject-3')):
            msg = bm.to_message(bm.BEAT_FEATURES, rec, stamp_ns=stamp, frame_id=frame)
            assert bm.record_to_cdr(bm.BEAT_FEATURES, rec, stamp_ns=stamp, frame_id=frame) == bytes(
                bm.typestore().serialize_cdr(msg, bm.BEAT_FEATURES)
            )


def test_pass_through_bytes_are_messages_of_the_same_sizes():
    """The floor graph's nodes forward bytes: they must be valid messages of the real
    graph's types and sizes."""
    rng = np.random.default_rng(5)
    for n in (0, 1, 50):
        p = {k: rng.standard_normal(n) for k in bm.chunk_signal_names(bm.PRESSURE_CHUNK)}
        data = bm.chunk_to_cdr(
            bm.PRESSURE_CHUNK, stamp_ns=5, sample_rate=1e3, first_sample_index=9, **p
        )
        force = data[: bench._first_array_end(data)]
        assert force == bm.chunk_to_cdr(
            bm.FORCE_CHUNK, stamp_ns=5, sample_rate=1e3, first_sample_index=9, force=p['p0_inlet']
        )
        start = bench._first_array_end(force) - (8 * n + 8 if n else 4)
        limb = force + force[start:] * 2
        assert limb == bm.chunk_to_cdr(
            bm.LIMB_BCG_CHUNK,
            stamp_ns=5,
            sample_rate=1e3,
            first_sample_index=9,
            scale_displacement=p['p0_inlet'],
            wrist_displacement=p['p0_inlet'],
            wrist_acceleration=p['p0_inlet'],
        )
        assert bench._index_of(data) == (5, 9, n)


def _ratio_row(row):
    assert row['samples_per_s'] > 0 and row['floor_samples_per_s'] > 0
    assert row['ratio'] == pytest.approx(row['samples_per_s'] / row['floor_samples_per_s'])


def test_quick_bench_json(tmp_path):
    env = dict(os.environ)
    proc = subprocess.run(
        [sys.executable, '-m', 'bcg_nodes.bench', '--quick', '--json', '--workdir', str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=110,
        env=env,
    )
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
    assert [r['chunk'] for r in rows] == list(bench.CHUNKS)
    for row in rows:
        assert row['messages_lost'] == 0 and row['passthrough_messages_lost'] == 0
        assert row['real']['finished'] and row['passthrough']['finished']
        assert row['rtf'] > 0 and row['passthrough_rtf'] > 0
        assert row['ratio'] == pytest.approx(row['rtf'] / row['passthrough_rtf'])
        assert row['seconds_of_data'] == pytest.approx(
            bench.PLANS['quick']['graph_s'][row['chunk']], rel=1e-6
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
