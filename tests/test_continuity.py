"""Stream continuity (bcg_nodes.core.continuity) on its own, without DDS: every event, its
counts, the restart rule, and that any chunking of a stream gives the same events; then the
four consumers (nodes' stages, monitor, bag joining, analyzer buffers) reading one stream."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import _IndexedBuffer
from bcg_nodes.core.continuity import (
    COUNTS,
    Event,
    SampleChunk,
    StreamTracker,
    TimeBase,
    rechunk,
)
from bcg_nodes.monitoring import TopicStats

pytestmark = pytest.mark.unit

RATE = 100.0
T0 = 5_000_000_000  # stamp of index 0 (ns)
MS = 1_000_000


def stamp(index: int, rate: float = RATE, origin: int = T0) -> int:
    return origin + round(index / rate * 1e9)


# --- each event ----------------------------------------------------------------------------


def test_each_event_is_triggered_and_counted():
    t = StreamTracker(max_holes=4)
    later = stamp(10_000)
    script = [  # (first, n, rate, stamp) -> (event, first taken, skip, take, missing, filled)
        ((0, 10, RATE, stamp(0)), (Event.START, 0, 0, 10, 0, 0)),
        ((10, 10, RATE, stamp(10)), (Event.CONTINUE, 10, 0, 10, 0, 0)),
        ((30, 10, RATE, stamp(30)), (Event.GAP, 30, 0, 10, 10, 0)),
        ((20, 10, RATE, stamp(20)), (Event.LATE, 20, 10, 0, 0, 10)),
        ((35, 10, RATE, stamp(35)), (Event.OVERLAP, 40, 5, 5, 0, 0)),
        ((0, 10, RATE, stamp(0)), (Event.REPEAT, 0, 10, 0, 0, 0)),  # chunk 0 again: a copy
        ((45, 10, 200.0, stamp(45)), (Event.RATE_CHANGE, 45, 0, 10, 0, 0)),
        ((55, 0, 200.0, stamp(55)), (Event.END, 55, 0, 0, 0, 0)),
        ((0, 10, RATE, later), (Event.RESTART, 0, 0, 10, 0, 0)),
    ]
    for (first, n, rate, at), want in script:
        v = t.accept(first, n, rate, at)
        assert (v.event, v.first, v.skip, v.take, v.missing, v.filled) == want, (first, v)
    assert dict(t.counts) == {
        'chunks': 8,
        'samples': 10 + 10 + 10 + 10 + 5 + 10 + 10,  # the late chunk's 10 filled the hole
        'end_markers': 1,
        'gaps': 1,
        'missing_samples': 0,  # 10 missing, then filled
        'late_chunks': 1,
        'overlaps': 1,
        'repeats': 1,
        'repeated_samples': 5 + 10,
        'restarts': 1,
        'rate_changes': 1,
    }
    assert set(t.counts) == set(COUNTS)
    assert t.position == 10 and t.time_base == TimeBase(later, RATE)


def test_counts_are_prefixed_and_only_what_happened():
    counts: Counter[str] = Counter({'other': 3})
    t = StreamTracker(counts=counts, prefix='force_')
    for i in range(0, 100, 10):
        assert t.accept(i, 10, RATE, stamp(i)).event in (Event.START, Event.CONTINUE)
    t.accept(100, 0, RATE, stamp(100))
    assert counts == {'other': 3, 'force_chunks': 10, 'force_samples': 100, 'force_end_markers': 1}
    assert t.count('samples') == 100 and t.count('gaps') == 0 and 'force_gaps' not in counts


def test_verdict_slices_the_new_samples():
    t = StreamTracker()
    t.accept(0, 10)
    v = t.accept(6, 8)  # 6..9 seen, 10..13 new
    x = {'a': np.arange(6.0, 14.0), 'b': -np.arange(6.0, 14.0)}
    assert v.event is Event.OVERLAP and v.new == slice(4, 8)
    np.testing.assert_array_equal(v.part(x)['a'], [10.0, 11.0, 12.0, 13.0])
    np.testing.assert_array_equal(v.part(x)['b'], [-10.0, -11.0, -12.0, -13.0])


# --- the restart rule --------------------------------------------------------------------


def test_a_restart_is_index_0_stamped_later_than_anything_seen():
    def stream(**options) -> StreamTracker:
        t = StreamTracker(**options)
        for i in range(0, 500, 50):
            t.accept(i, 50, RATE, stamp(i))
        return t

    t = stream()
    # behind the position at another index, however late its stamp: late or repeated
    assert t.accept(50, 50, RATE, stamp(10**6)).event is Event.REPEAT
    assert t.accept(450, 100, RATE, stamp(10**6)).event is Event.OVERLAP
    # index 0 with a stamp not later than the newest seen (that 10**6 one): a copy of chunk 0
    assert t.accept(0, 50, RATE, stamp(10**6)).event is Event.REPEAT
    assert t.accept(0, 50, RATE, stamp(0)).event is Event.REPEAT
    # index 0, stamped later than anything seen: the source began again
    v = t.accept(0, 50, RATE, stamp(10**6) + 1)
    assert v.event is Event.RESTART and v.before == TimeBase(T0, RATE)
    assert t.time_base == TimeBase(stamp(10**6) + 1, RATE) and t.position == 50
    assert t.accept(50, 50, RATE, stamp(50, origin=stamp(10**6) + 1)).event is Event.CONTINUE
    assert t.count('restarts') == 1 and t.count('repeated_samples') == 50 + 50 + 50 + 50
    # no stamps, or restarts turned off: never a restart
    t = stream()
    assert t.accept(0, 50, RATE, None).event is Event.REPEAT
    t = stream(detect_restarts=False)
    assert t.accept(0, 50, RATE, stamp(10**7)).event is Event.REPEAT
    assert t.count('restarts') == 0


def test_after_the_end_marker_a_chunk_behind_is_a_new_stream_whatever_its_stamp():
    """A second bag played into running nodes: its indices start over (at 0, or where its
    offset puts them) and its stamps may be earlier than the first bag's; after the first
    stream's end marker it is a new stream (RESTART), not repeats dropped."""
    t = StreamTracker()
    for i in range(0, 500, 50):
        t.accept(i, 50, RATE, stamp(i))
    assert t.accept(500, 0, RATE, stamp(500)).event is Event.END
    v = t.accept(0, 50, RATE, stamp(0, origin=T0 - 10**9))  # stamped before the first bag
    assert v.event is Event.RESTART and v.take == 50 and t.position == 50
    assert t.accept(50, 50, RATE, stamp(50, origin=T0 - 10**9)).event is Event.CONTINUE
    assert t.accept(100, 0, RATE, None).event is Event.END
    assert t.accept(30, 50, RATE, stamp(30)).event is Event.RESTART  # any index behind
    # without an end marker a chunk behind is a repeat; after one, a chunk at or past the
    # position goes on with the same stream
    t = StreamTracker()
    t.accept(0, 50, RATE, stamp(0))
    assert t.accept(0, 50, RATE, stamp(0)).event is Event.REPEAT
    t.accept(50, 0, RATE, stamp(50))
    assert t.accept(50, 50, RATE, stamp(50)).event is Event.CONTINUE
    assert t.accept(0, 50, RATE, stamp(0)).event is Event.REPEAT  # samples came since
    assert t.count('restarts') == 0
    t = StreamTracker(detect_restarts=False)
    t.accept(0, 50, RATE, stamp(0))
    t.accept(50, 0, RATE, stamp(50))
    assert t.accept(0, 50, RATE, stamp(0)).event is Event.REPEAT


@pytest.mark.xfail(
    strict=True,
    reason='known problem (README): a source restarted without its end marker and stamped '
    'earlier than the old stream looks like repeats; the chunks carry no source identity',
)
def test_a_source_restarted_without_end_marker_and_earlier_stamps_is_a_new_stream():
    t = StreamTracker()
    for i in range(0, 500, 50):
        t.accept(i, 50, RATE, stamp(i))
    assert t.accept(0, 50, RATE, stamp(0, origin=T0 - 10**9)).event is Event.RESTART


def test_a_restart_starts_tracking_over_but_keeps_the_counts():
    t = StreamTracker(max_holes=8)
    t.accept(0, 10, RATE, stamp(0))
    t.accept(20, 10, RATE, stamp(20))  # a gap: hole [10, 20)
    assert t.accept(0, 10, RATE, stamp(1000)).event is Event.RESTART
    assert t.accept(20, 10, RATE, stamp(1020)).event is Event.GAP  # from the new position
    assert t.accept(10, 10, RATE, stamp(10)).event is Event.LATE  # the new hole, not the old
    assert (t.count('gaps'), t.count('missing_samples'), t.count('late_chunks')) == (2, 10, 1)


# --- late chunks: holes ------------------------------------------------------------------


def test_late_chunks_fill_holes_only_when_holes_are_kept():
    chunks = [(0, 10), (20, 10), (40, 10), (60, 10), (10, 10), (30, 5), (50, 20)]
    events = {}
    for max_holes in (0, 2, 8):
        t = StreamTracker(max_holes=max_holes)
        events[max_holes] = [t.accept(f, n).event for f, n in chunks]
        if max_holes == 0:  # a consumer that cannot go back: late = repeated, still missing
            assert t.count('missing_samples') == 30 and t.count('repeated_samples') == 10 + 5 + 20
        if max_holes == 8:  # [50, 60) filled, [60, 70) repeated
            assert t.count('missing_samples') == 30 - 10 - 5 - 10
            assert t.count('repeated_samples') == 10 and t.count('late_chunks') == 3
    E = Event
    assert events[0][4:] == [E.REPEAT] * 3
    assert events[2][4:] == [E.REPEAT, E.LATE, E.LATE]  # the oldest hole was forgotten
    assert events[8][4:] == [E.LATE] * 3


# --- any chunking, the same events -------------------------------------------------------


def _script(rng: np.random.Generator) -> list[tuple[int, int, float, TimeBase]]:
    """A random stream as runs ``(first, n, rate, time base)``: steps, gaps, re-sent samples,
    overlaps, rate changes, restarts, end markers (n = 0)."""
    runs, pos, rate = [], int(rng.integers(0, 50)), RATE
    base = TimeBase(T0, rate)
    newest = 0
    for _ in range(int(rng.integers(3, 12))):
        kind = rng.choice(['next', 'gap', 'resend', 'rate', 'restart', 'end'])
        n = int(rng.integers(1, 200))
        first = pos
        if kind == 'gap':
            first = pos + int(rng.integers(1, 100))
        elif kind == 'resend':
            first = max(0, pos - int(rng.integers(1, 300)))
        elif kind == 'rate':
            rate = float(rng.choice([50.0, 100.0, 250.0, 1000.0]))
            base = TimeBase.anchored(base.stamp_ns(pos), pos, rate)
        elif kind == 'restart':
            first = 0
            base = TimeBase(newest + 10**9, rate)
        elif kind == 'end':
            n = 0
        runs.append((first, n, rate, base))
        newest = max(newest, base.stamp_ns(first + n))
        if kind != 'restart':
            pos = max(pos, first + n)
        else:
            pos = n
    return runs


def _cut(runs, rng: np.random.Generator) -> list[tuple[int, int, float, int]]:
    """The runs cut at random into chunks ``(first, n, rate, stamp)``."""
    chunks = []
    for first, n, rate, base in runs:
        edges = sorted({0, n, *rng.integers(0, n + 1, int(rng.integers(0, 6))).tolist()})
        for lo, hi in zip(edges[:-1], edges[1:]) if n else [(0, 0)]:
            chunks.append((first + lo, hi - lo, rate, base.stamp_ns(first + lo)))
    return chunks


def _summary(chunks, max_holes: int = 0):
    """What a tracker made of a chunk stream, sample by sample: the runs of samples taken,
    the gaps, the restarts / rate changes / end markers, the sample counts."""
    t = StreamTracker(max_holes=max_holes)
    taken, gaps, events = [], [], []
    for first, n, rate, at in chunks:
        v = t.accept(first, n, rate, at)
        goes_on = v.event in (Event.CONTINUE, Event.OVERLAP, Event.LATE)
        if v.take and taken and taken[-1][1] == v.first and goes_on:
            taken[-1][1] += v.take  # one run of samples, however it was cut
        elif v.take:
            taken.append([v.first, v.first + v.take])
        if v.event is Event.GAP:
            gaps.append((v.first - v.missing, v.missing))
        if v.event in (Event.RESTART, Event.RATE_CHANGE, Event.END):
            events.append((v.event, v.first, rate))
    names = ('samples', 'missing_samples', 'repeated_samples', 'gaps', 'restarts')
    names += ('rate_changes', 'end_markers')
    return taken, gaps, events, {k: t.count(k) for k in names}


@pytest.mark.parametrize('max_holes', [0, 64])
def test_any_chunking_gives_the_same_events(max_holes):
    rng = np.random.default_rng(13)
    kinds = Counter()
    for trial in range(300):  # noqa: B007 - named in the failure message
        runs = _script(rng)
        one = _summary(_cut(runs, rng), max_holes)
        for _ in range(2):
            assert _summary(_cut(runs, rng), max_holes) == one, (trial, runs)
        kinds.update(e for e, *_ in one[2])
        kinds['gap'] += bool(one[1])
    assert all(kinds[k] > 20 for k in (Event.RESTART, Event.RATE_CHANGE, Event.END, 'gap'))


# --- the consumers -----------------------------------------------------------------------


def _faulty_chunks():
    """(first, n): 0..300 in 50s, then 350 (a gap of 50), 400 twice (a repeat), 425+50 (an
    overlap of 25), 100 again late (a repeat in index order)."""
    return [(i, 50) for i in range(0, 300, 50)] + [
        (350, 50),
        (400, 50),
        (400, 50),
        (425, 50),
        (100, 50),
    ]


def test_the_consumers_read_one_stream_alike():
    chunks = _faulty_chunks()
    nodes = StreamTracker()  # what the stages and the analysis keep per stream
    for first, n in chunks:
        nodes.accept(first, n, RATE, stamp(first))
    assert (nodes.count('gaps'), nodes.count('missing_samples')) == (1, 50)
    assert (nodes.count('repeats'), nodes.count('overlaps')) == (2, 1)  # the late one too
    assert nodes.count('repeated_samples') == 50 + 25 + 50
    # bags: index order, so the late chunk is a duplicate as well
    msgs = [
        bm.make_chunk(
            bm.FORCE_CHUNK,
            stamp_ns=stamp(first),
            sample_rate=RATE,
            first_sample_index=first,
            force=np.arange(first, first + n, dtype=float),
        )
        for first, n in chunks
    ]
    report = bm.join_chunks(msgs)
    assert report.gaps == [(300, 50)] and report.duplicate_chunks == 2
    assert report.overlapping_samples == 25
    np.testing.assert_array_equal(report.segments[1].signals['force'], np.arange(350.0, 475.0))
    # the monitor: the same gap and duplicates
    stats = TopicStats('/bcg/force', bm.FORCE_CHUNK, chunks=True)
    for k, (first, n) in enumerate(chunks):
        stats.add(T0 + k * 500 * MS, stamp_ns=stamp(first), first_sample_index=first, samples=n)
    s = stats.snapshot(T0 + len(chunks) * 500 * MS)
    assert (s['gaps'], s['missing_samples'], s['duplicates'], s['reordered'], s['restarts']) == (
        1,
        50,
        3,
        0,
        0,
    )
    # the analyzer's buffers: the gap kept (NaN inside, never filled), repeats dropped
    buf = _IndexedBuffer()
    for first, n in chunks:
        buf.add(first, np.arange(first, first + n, dtype=float))
    assert buf.gaps == [(300, 350)] and buf.stream.position == 475
    held = buf.window(0, 475)
    assert np.isnan(held[300:350]).all()
    np.testing.assert_array_equal(np.delete(held, np.s_[300:350]), np.r_[0:300, 350:475])


def test_trimming_the_analyzer_buffer_never_hides_a_gap():
    """A buffer trimmed past its end (the other streams ahead) still sees the next gap where
    it is (before, the trim moved the buffer's end and the gap started at the trim point)."""
    buf = _IndexedBuffer()
    buf.add(0, np.zeros(1000))
    buf.trim(3000)  # nothing before 3000 is needed any more
    buf.add(1500, np.ones(2000))  # samples 1000-1500 never came
    assert buf.gaps == [(1000, 1500)]
    assert buf.base == 3000 and buf.covers(3500)
    np.testing.assert_array_equal(buf.window(3000, 3500), np.ones(500))


def test_rechunk_keeps_gaps_repeats_and_rate_changes():
    rng = np.random.default_rng(4)
    pieces = [(0, 300, RATE), (300, 170, RATE), (520, 90, RATE), (560, 100, RATE)]
    pieces += [(660, 333, 200.0), (993, 7, 200.0)]
    chunks = []
    for first, n, rate in pieces:
        base = TimeBase.anchored(stamp(660), 660, rate) if rate != RATE else TimeBase(T0, RATE)
        x = rng.normal(size=n)
        chunks.append(SampleChunk(first, base.stamp_ns(first), rate, {'x': x, 'y': 2 * x}, 'f'))

    def summary(stream):
        return _summary([(c.first, c.n, c.rate, c.stamp_ns) for c in stream])

    for size in (0, 1, 7, 50, 1000):
        out = list(rechunk(iter(chunks), size))
        if size:
            assert all(c.n <= size for c in out)
        for c in out:  # each stamped at its first sample, the frame kept
            rate = c.rate
            base = TimeBase.anchored(stamp(660), 660, rate) if rate != RATE else TimeBase(T0, RATE)
            assert c.stamp_ns == base.stamp_ns(c.first) and c.frame == 'f'
            np.testing.assert_array_equal(c.arrays['y'], 2 * c.arrays['x'])
        assert summary(out) == summary(chunks), size
        joined = np.concatenate([c.arrays['x'] for c in out])
        np.testing.assert_array_equal(joined, np.concatenate([c.arrays['x'] for c in chunks]))
