"""The monitor's screen and its statistics, from real messages: beats the offline core found
in the shipped bag, chunks and statuses made by ``bcg_msgs_py``, fed to the stats classes;
then the real monitor node on a real graph (the playback publishing the bag's stamps)."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_nodes.bags import bag_features
from bcg_nodes.monitoring import (
    HEART_RATE_BEATS,
    LIVE_STAMPS_S,
    RECENT_BEATS,
    STALE_FLOOR_S,
    STALE_PERIODS,
    GraphMonitor,
    TopicStats,
    format_table,
    stale_after_s,
    to_json_line,
)
from bcg_nodes.text_table import WIDTH, short_name
from bcg_nodes.topics import BEATS, CLOCK, DIAGNOSTICS, PRESSURE, TOPIC_TYPES, namespaced

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags/representative'
MS = 1_000_000
S = 1_000_000_000
NOW = 1_797_000_000 * S  # a wall-clock receive time (ns), as the middleware gives
BAG_EPOCH = 0  # the shipped bag's stamps start at 0 s
LONG_NS = '/subject_03/a_rather_long_namespace_for_the_ward'


@pytest.fixture(scope='module')
def beats():
    """The representative bag's beats as the offline core finds them, as BeatFeatures
    messages stamped at their onsets on the bag's time base; beat 9 made invalid."""
    records = bag_features(BAG).records[:20]
    records[9] = dataclasses.replace(records[9], valid=False, invalid_reason='limb BCG settling')
    return [
        bm.to_message(bm.BEAT_FEATURES, r, stamp_ns=BAG_EPOCH + round(r.onset_time * S))
        for r in records
    ]


STORE = bm.typestore()


def _chunk(msgtype: str, first: int, stamp_ns: int, n: int = 50) -> tuple[object, bytes]:
    """A chunk as the monitor node gets it: CDR bytes, and the message decoded from them."""
    names = bm.chunk_signal_names(msgtype)
    data = bm.chunk_to_cdr(
        msgtype,
        stamp_ns=stamp_ns,
        sample_rate=500.0,
        first_sample_index=first,
        **{k: np.zeros(n) for k in names},
    )
    return STORE.deserialize_cdr(data, msgtype), data


def _feed_chunks(monitor, topic, msgtype, start_ns, count, *, first=0, period_ms=100, bag=True):
    """``count`` chunks of 50 samples every ``period_ms`` from receive time ``start_ns``,
    published 0.4 ms before they are received, stamped on the bag's time base (``bag``) or
    live (2 ms before receipt). Returns the last receive time."""
    t = start_ns
    for k in range(count):
        t = start_ns + k * period_ms * MS
        index = first + 50 * k
        stamp = BAG_EPOCH + index * 2 * MS if bag else t - 2 * MS
        msg, data = _chunk(msgtype, index, stamp)
        monitor.add(
            topic,
            t,
            publish_ns=t - 400_000,
            stamp_ns=bm.stamp_to_ns(msg.header.stamp),
            nbytes=len(data),
            first_sample_index=msg.first_sample_index,
            samples=len(getattr(msg, bm.chunk_signal_names(msgtype)[0])),
            sample_rate=msg.sample_rate,
        )
    return t


def _feed_beats(monitor, topic, messages, start_ns):
    """The beats, each received 1.3 s after its onset (on the receive clock from
    ``start_ns``, which stands for bag time 0). Returns the last receive time."""
    t = start_ns
    for msg in messages:
        t = start_ns + bm.stamp_to_ns(msg.header.stamp) + 1300 * MS
        monitor.add_beat(topic, t, msg)
        monitor.add(topic, t, publish_ns=t - MS, stamp_ns=bm.stamp_to_ns(msg.header.stamp))
    return t


def _diagnostics(name: str, message: str, level: int = 0):
    store = bm.typestore().types
    status = store['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=name, message=message, hardware_id=name, values=[]
    )
    return store['diagnostic_msgs/msg/DiagnosticArray'](header=bm.make_header(0), status=[status])


# --- the layout -------------------------------------------------------------------------


@pytest.mark.unit
def test_short_name_keeps_the_namespace_and_the_topic():
    name = namespaced(LONG_NS, '/bcg/force/descending')
    assert short_name('/bcg/limb', 24) == '/bcg/limb'
    assert short_name(name, 30) == '/subject_03/…/force/descending'
    assert short_name(name, 24) == '/subject_03/…/descending'
    assert short_name(name, 16) == '…/descending'
    assert short_name(name, 8) == '…cending'
    spans = namespaced(LONG_NS, '/bp/flagged_spans')
    assert short_name(spans, 27) == '/subject_03/…/flagged_spans'
    assert short_name(spans, 24) == '/subject_03/…/…ged_spans'  # 24 characters
    for width in range(4, len(name) + 1):
        assert len(short_name(name, width)) <= width


@pytest.mark.unit
def test_screen_fits_80_columns_with_long_namespaced_topics(beats):
    monitor = GraphMonitor(5.0)
    names = {}
    for ns in ('', LONG_NS, '/subject_04/a_rather_long_namespace_for_the_ward'):
        for topic, msgtype in TOPIC_TYPES.items():
            if ns and topic in (DIAGNOSTICS, CLOCK):
                continue
            name = namespaced(ns, topic) if ns else topic
            qos = 'best_effort' if topic.endswith('limb') else 'reliable'
            monitor.watch(name, msgtype, chunks=msgtype in bm.CHUNK_TYPES, qos=qos)
            names[name] = msgtype
    start = NOW - 20 * S
    for name, msgtype in names.items():
        if msgtype in bm.CHUNK_TYPES:
            _feed_chunks(monitor, name, msgtype, start, 100)  # 10 s
            if not name.startswith(LONG_NS):  # these stop 10 s before now: STALE
                # the end-of-stream marker, and the stream played again: a restart
                monitor.add(name, start + 9_950 * MS, first_sample_index=5000, samples=0)
                _feed_chunks(monitor, name, msgtype, start + 10 * S, 100)
        elif msgtype == bm.BEAT_FEATURES:
            _feed_beats(monitor, name, beats, NOW - 21 * S)
    monitor.add_diagnostics(
        NOW - S,
        _diagnostics(
            f'limb_bcg: {LONG_NS}/wave_analysis',
            'input stream /subject_03/bcg/limb late by 4.2 s; waiting for the next chunk '
            'before analysing the beats it holds',
            1,
        ),
    )
    snap = monitor.snapshot(NOW)
    text = format_table(snap)
    lines = text.splitlines()
    too_wide = [line for line in lines if len(line) > WIDTH]
    assert not too_wide, too_wide
    assert len(lines) > 40  # every topic and stream is there
    # shortened names stay told apart: subject and topic kept
    assert '/subject_03/…/descending' in text and '/subject_04/…/descending' in text
    assert any(line.startswith('/subject_03/…/limb (BE)') for line in lines)
    assert 'restarted 1×' in text
    assert any(line.startswith('/subject_03/…/') and line.endswith('STALE') for line in lines)
    # units in the column headers
    header = next(line for line in lines if line.startswith('topic '))
    for unit in ('msg/s', 'p50 ms', 'p99 ms', 'stamp ms', 'age s'):
        assert unit in header
    assert any('I µm' in line for line in lines) and any('J mm/s²' in line for line in lines)
    assert format_table(json.loads(to_json_line(snap))) == text  # JSON carries the screen


# --- latency and time bases -------------------------------------------------------------


@pytest.mark.unit
def test_bag_stamps_give_a_warning_not_a_latency():
    monitor = GraphMonitor(5.0)
    for topic in (PRESSURE, '/bcg/limb'):
        monitor.watch(topic, TOPIC_TYPES[topic], chunks=True)
    monitor.watch(DIAGNOSTICS, TOPIC_TYPES[DIAGNOSTICS], chunks=False)
    last = _feed_chunks(monitor, PRESSURE, bm.PRESSURE_CHUNK, NOW - 3 * S, 30)
    _feed_chunks(monitor, '/bcg/limb', bm.LIMB_BCG_CHUNK, NOW - 3 * S, 30)
    monitor.add(DIAGNOSTICS, last, publish_ns=last - MS, stamp_ns=last - 3 * MS)  # live
    snap = monitor.snapshot(last)
    bp = snap['topics'][PRESSURE]
    assert bp['latency_ms_p50'] == pytest.approx(0.4) and bp['latency_ms_p99'] == pytest.approx(0.4)
    assert bp['stamps_live'] is False and math.isnan(bp['stamp_latency_ms_p50'])
    offset = (last - (BAG_EPOCH + 29 * 50 * 2 * MS)) / S
    assert bp['stamp_offset_s'] == pytest.approx(offset, abs=0.01)
    assert snap['topics'][DIAGNOSTICS]['stamp_latency_ms_p50'] == pytest.approx(3.0)
    # no /clock: the stamps' time base is not named the bag's
    assert snap['warnings'] == [
        'stamps are on another time base, 1.8e9 s behind the clock (2 topics)'
    ]
    # with /clock on the bag's time base (the playback's), it is
    monitor.add_clock(last, BAG_EPOCH + 29 * 50 * 2 * MS)
    snap = monitor.snapshot(last)
    assert snap['warnings'] == [
        "stamps are on the bag's time base, 1.8e9 s behind the clock (2 topics)"
    ]
    text = format_table(snap)
    assert "! stamps are on the bag's time base, 1.8e9 s behind the clock (2 topics)" in text
    assert 'e+12' not in text and 'e+09' not in text  # no nonsense latency
    row = next(line for line in text.splitlines() if line.startswith(PRESSURE)).split()
    assert row[1:5] == ['10.0', '0.4', '0.4', '-']


@pytest.mark.unit
def test_live_stamps_within_the_tolerance_show_their_latency():
    stats = TopicStats(BEATS, bm.BEAT_FEATURES, chunks=False)
    late = round((LIVE_STAMPS_S - 1) * S)  # a beat stamped at its onset, arriving 9 s later
    for k in range(10):
        t = NOW + k * S
        stats.add(t, publish_ns=t - MS, stamp_ns=t - late)
    s = stats.snapshot(NOW + 9 * S)
    assert s['stamps_live'] is True
    assert s['stamp_latency_ms_p50'] == pytest.approx(late / MS)
    stats.add(NOW + 10 * S, stamp_ns=NOW + 10 * S + 2 * late)  # one future stamp: median holds
    assert stats.snapshot(NOW + 10 * S)['stamps_live'] is True


# --- STALE ------------------------------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize('period_ms', [25, 100, 1000, 2000])
def test_topic_turns_stale_after_three_periods_or_the_floor(period_ms):
    stats = TopicStats(PRESSURE, bm.PRESSURE_CHUNK, chunks=True)
    monitor = GraphMonitor(5.0)
    monitor.topics[PRESSURE] = stats
    last = _feed_chunks(monitor, PRESSURE, bm.PRESSURE_CHUNK, NOW, 12, period_ms=period_ms)
    after = max(STALE_PERIODS * period_ms / 1e3, STALE_FLOOR_S)
    assert stale_after_s(period_ms / 1e3) == pytest.approx(after)
    fresh = stats.snapshot(last + round((after - 0.01) * S))
    stale = stats.snapshot(last + round((after + 0.01) * S))
    assert fresh['period_s'] == pytest.approx(period_ms / 1e3)
    assert not fresh['stale'] and stale['stale']
    assert stale['age_s'] == pytest.approx(after + 0.01)
    row = next(
        line
        for line in format_table(monitor.snapshot(last + round((after + 0.01) * S))).splitlines()
        if line.startswith(PRESSURE)
    )
    assert row.endswith('STALE') and f'{after + 0.01:.1f}' in row.split()


@pytest.mark.unit
def test_nodes_turn_stale_by_the_same_rule():
    monitor = GraphMonitor(5.0)
    monitor.add_diagnostics(NOW, _diagnostics('limb_bcg: /body', 'ok'))
    after = stale_after_s(1.0)  # no period_s value: 1 s
    fresh = monitor.snapshot(NOW + round((after - 0.01) * S))['diagnostics'][0]
    stale = monitor.snapshot(NOW + round((after + 0.01) * S))['diagnostics'][0]
    assert fresh['level'] == 'OK' and stale['level'] == 'STALE'
    assert stale['message'] == 'no diagnostics for 3 s (last OK: ok)'


# --- heart rate and the last beats ------------------------------------------------------


@pytest.mark.unit
def test_heart_rate_and_the_last_beats_waves(beats):
    monitor = GraphMonitor(5.0)
    monitor.watch(BEATS, bm.BEAT_FEATURES, chunks=False)
    last = _feed_beats(monitor, BEATS, beats[:12], NOW)
    b = monitor.snapshot(last + 100 * MS)['beats'][BEATS]
    valid = [m for m in beats[:12] if m.valid][-HEART_RATE_BEATS:]
    kept = [m for m in beats[12 - HEART_RATE_BEATS : 12] if m.valid]
    assert len(kept) == HEART_RATE_BEATS - 1 and valid  # beat 9 is among the kept, invalid
    assert b['heart_rate_bpm'] == pytest.approx(60 / np.mean([m.duration for m in kept]))
    assert 50 < b['heart_rate_bpm'] < 100
    assert (b['valid_beats'], b['invalid_beats']) == (11, 1)
    assert b['last_invalid'] == {'beat_index': beats[9].beat_index, 'reason': 'limb BCG settling'}
    assert [r['beat_index'] for r in b['recent']] == [m.beat_index for m in beats[9:12]]
    newest = beats[11]
    scale = {w.label: w for w in newest.scale.waves}
    wrist = {w.label: w for w in newest.wrist.waves}
    r = b['recent'][-1]
    for label in 'IJK':
        assert r[f'scale_{label.lower()}_ms'] == pytest.approx(scale[label].time_after_onset * 1e3)
        assert r[f'scale_{label.lower()}_um'] == pytest.approx(scale[label].amplitude * 1e6)
    for label in 'JKL':
        assert r[f'wrist_{label.lower()}_ms'] == pytest.approx(wrist[label].time_after_onset * 1e3)
        assert r[f'wrist_{label.lower()}_mm_s2'] == pytest.approx(wrist[label].amplitude * 1e3)
    lines = format_table(monitor.snapshot(last + 100 * MS)).splitlines()
    head = next(line for line in lines if line.startswith('beats on /bcg/beats'))
    assert f'{b["heart_rate_bpm"]:.1f} bpm over 7 beats' in head
    assert 'valid 11  invalid 1' in head
    assert f'  last invalid: #{beats[9].beat_index} limb BCG settling' in lines
    rows = [line.split() for line in lines if line.startswith(f'  #{newest.beat_index} ')]
    assert len(rows) == 2  # the scale and the wrist table
    assert rows[0][2:] == [
        *(f'{scale[w].time_after_onset * 1e3:.1f}' for w in 'IJK'),
        *(f'{scale[w].amplitude * 1e6:.2f}' for w in 'IJK'),
    ]
    assert rows[1][2:] == [
        *(f'{wrist[w].time_after_onset * 1e3:.1f}' for w in 'JKL'),
        *(f'{wrist[w].amplitude * 1e3:.1f}' for w in 'JKL'),
    ]
    assert rows[0][1] == f'{60 / newest.duration:.0f}'
    assert sum(line.startswith('  #') for line in lines) == 2 * RECENT_BEATS
    assert any(line.startswith(f'  #{beats[9].beat_index} invalid') for line in lines)


# --- restarts ---------------------------------------------------------------------------


@pytest.mark.unit
def test_a_restarted_stream_starts_its_statistics_over():
    monitor = GraphMonitor(5.0)
    monitor.watch(PRESSURE, bm.PRESSURE_CHUNK, chunks=True)
    stats = monitor.topics[PRESSURE]
    stats.publishers(NOW, [b'player-1'])
    end = _feed_chunks(monitor, PRESSURE, bm.PRESSURE_CHUNK, NOW, 20, bag=False)
    monitor.add(PRESSURE, end + 100 * MS, first_sample_index=2000, samples=50)  # a gap
    assert (stats.gaps, stats.messages, stats.restarts) == (1, 21, 0)
    # the source starts again: index 0, its clock gone on (later stamps)
    restart = end + 200 * MS
    _feed_chunks(monitor, PRESSURE, bm.PRESSURE_CHUNK, restart, 5, first=0, bag=False)
    s = monitor.snapshot(restart + 400 * MS)
    assert (s['topics'][PRESSURE]['gaps'], s['topics'][PRESSURE]['missing_samples']) == (0, 0)
    assert s['topics'][PRESSURE]['messages'] == 5
    assert s['topics'][PRESSURE]['restarts'] == 1
    assert s['topics'][PRESSURE]['rate_hz'] == pytest.approx(10.0)  # the new stream's only
    row = next(line for line in format_table(s).splitlines() if line.startswith(PRESSURE))
    assert row.endswith('restarted 1×')
    # a second monitor-like subscriber or publisher joining changes nothing ...
    assert not stats.publishers(restart, [b'player-1', b'recorder'])
    # ... nor one missing from a listing and back in the next ...
    assert not stats.publishers(restart, [b'recorder'])
    assert not stats.publishers(restart, [b'player-1', b'recorder'])
    # ... a publisher replaced (the player process restarted) does
    assert not stats.publishers(restart, [b'recorder'])
    assert stats.publishers(restart + S, [b'recorder', b'player-2'])
    assert (stats.restarts, stats.restart_reason, stats.messages) == (2, 'publisher replaced', 0)
    assert not stats.publishers(restart + 2 * S, [b'recorder', b'player-2'])  # once


@pytest.mark.unit
def test_beat_numbers_going_back_restart_the_beat_counts(beats):
    monitor = GraphMonitor(5.0)
    monitor.watch(BEATS, bm.BEAT_FEATURES, chunks=False)
    last = _feed_beats(monitor, BEATS, beats[:12], NOW)
    assert monitor.snapshot(last)['beats'][BEATS]['invalid_beats'] == 1
    again = _feed_beats(monitor, BEATS, beats[:3], last + S)  # a new run: beats 0, 1, 2
    snap = monitor.snapshot(again)
    b = snap['beats'][BEATS]
    assert (b['valid_beats'], b['invalid_beats'], b['last_invalid']) == (3, 0, None)
    assert snap['topics'][BEATS]['restarts'] == 1
    assert snap['topics'][BEATS]['restart_reason'] == 'beat numbers went back'
    assert snap['topics'][BEATS]['messages'] == 3


# --- the real node on a real graph ------------------------------------------------------


@pytest.mark.ros
def test_monitor_on_a_playing_graph_measures_latency_warns_of_bag_stamps_and_sees_stale():
    from rclpy.parameter import Parameter

    from bcg_nodes.harness import Graph
    from bcg_nodes.nodes.monitor import MonitorNode

    out = io.StringIO()
    nodes = ('bp_playback', 'aorta', 'body', 'wave_analysis')
    params = {
        'bp_playback': {
            'bag': str(BAG),
            'rate': 4.0,
            'start_offset_s': 134.0,  # the last 16 s of the bag: 4 s here
            'wait_for_subscribers': 5,  # collector, aorta, wave_analysis, the 2 monitors
        }
    }
    with Graph(nodes, params) as g:
        monitor = MonitorNode(
            context=g.context,
            output=out,
            parameter_overrides=[Parameter('json', value=True), Parameter('refresh_s', value=0.5)],
        )
        # one more on simulated time (the playback's /clock): the same latencies
        sim = MonitorNode(
            context=g.context,
            namespace='/sim',
            publish_status=False,
            parameter_overrides=[Parameter('use_sim_time', value=True)],
        )
        g.executor.add_node(monitor)
        g.executor.add_node(sim)
        try:
            playing = None

            def beats_flow() -> bool:
                nonlocal playing
                snap = monitor.snapshot()
                if snap['topics'].get(BEATS, {}).get('messages', 0) >= 3:
                    playing = snap, sim.snapshot()
                return playing is not None

            assert g.spin_until(beats_flow, timeout=60.0), monitor.snapshot()['topics'].keys()
            t_end = time.monotonic()
            stopped = None

            def stale() -> bool:
                nonlocal stopped
                snap = monitor.snapshot()
                if snap['topics'][PRESSURE]['stale'] and snap['topics'][BEATS]['stale']:
                    stopped = snap
                return stopped is not None

            assert g.spin_until(stale, timeout=40.0), monitor.snapshot()['topics'][PRESSURE]
            waited = time.monotonic() - t_end
            g.spin_until(lambda: False, timeout=0.8)  # one more refresh (every 0.5 s)
        finally:
            for node in (monitor, sim):
                g.executor.remove_node(node)
                node.destroy_node()

    playing, on_sim_time = playing
    assert on_sim_time['topics'][PRESSURE]['messages'] > 0
    for snap in (playing, on_sim_time):
        for topic in (PRESSURE, '/bcg/force', '/bcg/limb', BEATS):
            s = snap['topics'][topic]
            assert math.isfinite(s['latency_ms_p50']), (topic, s)
            assert 0 <= s['latency_ms_p50'] <= s['latency_ms_p99'] < 1000, (topic, s)
            assert s['stamps_live'] is False and math.isnan(s['stamp_latency_ms_p50'])
        bag_time = [w for w in snap['warnings'] if "the bag's time base" in w]
        assert len(bag_time) == 1 and 'behind the clock' in bag_time[0], snap['warnings']
    # the same messages' latency, not the stamps against a 10 Hz /clock (0 or 8 ms before)
    for topic in (PRESSURE, '/bcg/limb'):
        wall, simulated = (x['topics'][topic]['latency_ms_p50'] for x in (playing, on_sim_time))
        assert abs(wall - simulated) < 5.0, (topic, wall, simulated)
    assert playing['topics'][PRESSURE]['rate_hz'] == pytest.approx(40.0, rel=0.35)
    assert 40 < playing['beats'][BEATS]['heart_rate_bpm'] < 120
    # the playback ended: its topics turn STALE, after the floor (they ran at 40 Hz)
    p = stopped['topics'][PRESSURE]
    assert p['age_s'] > STALE_FLOOR_S and p['stale_after_s'] == STALE_FLOOR_S
    assert waited < 30
    # the --json lines: one per refresh, pure JSON, carrying the screen's fields
    lines = out.getvalue().splitlines()
    assert len(lines) >= 3
    parsed = [json.loads(line, parse_constant=lambda c: pytest.fail(c)) for line in lines]
    keys = {'time_s', 'window_s', 'latency', 'warnings', 'topics', 'beats', 'diagnostics'}
    assert all(keys <= p.keys() for p in parsed)
    last = parsed[-1]
    assert last['latency'] == 'publication to receipt'
    assert {'latency_ms_p50', 'stamp_offset_s', 'stale', 'restarts'} <= last['topics'][
        PRESSURE
    ].keys()
    assert last['topics'][PRESSURE]['stale'] is True
    screen = format_table(last).splitlines()
    assert all(len(line) <= WIDTH for line in screen)
    assert any("stamps are on the bag's time base" in line for line in screen)
    assert any(line.startswith(PRESSURE) and line.endswith('STALE') for line in screen)
