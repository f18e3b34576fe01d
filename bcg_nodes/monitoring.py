"""Live statistics of the graph's topics, and their table / JSON rendering (no ROS here).

The ``monitor`` node (:mod:`bcg_nodes.nodes.monitor`) is a thin adapter: it decodes each
message it receives and hands the fields to a :class:`GraphMonitor`, which keeps

* per topic a :class:`TopicStats`: message and sample rate over a sliding window, latency
  percentiles over the same window -- *publication to receipt* (the middleware's source and
  receive timestamps), and *header stamp to receipt* only while the stamps are live (within
  :data:`LIVE_STAMPS_S` of the receive clock) -- its age and STALE (silent for longer than
  :func:`stale_after_s` of its typical period), and the continuity of the
  ``first_sample_index`` of chunk streams (gaps, missing samples, duplicates, reordered
  chunks, rate changes: :mod:`bcg_nodes.core.continuity`). When a stream restarts (a
  continuity RESTART, a publisher replaced, beat numbers going back) its statistics start
  over and the restart is counted;
* the last beats of each ``BeatFeatures`` topic (:func:`beat_summary`): the heart rate over
  the last valid beats, the valid / invalid counts and the last invalid reason;
* the last estimate of each ``BpEstimate`` topic (:meth:`GraphMonitor.add_estimate`): its
  line (``bp_summary.estimate_line``: PWV m/s, PP / DBP / SBP mmHg, calibrated marked), its
  values (SI) and the valid / invalid counts;
* the last status of each ``/diagnostics`` name (:func:`diagnostic_statuses`), STALE by the
  same rule once its statuses stopped (the node stopped);
* the last ``/clock`` time, to tell a bag's time base when the stamps are not live
  (:meth:`GraphMonitor.warnings`: one line per time base, e.g. ``stamps are on the bag's
  time base, 1.8e9 s behind the clock (6 topics)``).

:meth:`GraphMonitor.snapshot` returns all of it as plain data whose keys carry their units
(``rate_hz``, ``latency_ms_p50`` ...); :func:`format_table` renders it for a terminal in at
most :data:`~bcg_nodes.text_table.WIDTH` (80) columns, long topic names shortened by
:func:`~bcg_nodes.text_table.short_name`, and
:func:`to_json_line` as one line of valid JSON (NaN and inf become ``null``) that
:func:`format_table` renders the same.

Times are integer nanoseconds of one clock, the receive clock: the middleware's receive
timestamps (the system clock), not the node clock, so that nothing depends on
``use_sim_time`` or on the header stamps' time base. Memory is bounded: at most
``max_messages`` entries per topic window, ``max_holes`` remembered gaps per stream,
:data:`HEART_RATE_BEATS` beats per beat topic and ``max_statuses`` diagnostic names.
"""

from __future__ import annotations

import json
import math
import time
from collections import OrderedDict, deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from bcg_nodes.core.continuity import Event, StreamTracker
from bcg_nodes.text_table import WIDTH, clip, short_name, text_table

__all__ = [
    'GraphMonitor',
    'TopicStats',
    'beat_summary',
    'diagnostic_statuses',
    'format_table',
    'percentile',
    'stale_after_s',
    'to_json_line',
]

_NS = 1_000_000_000
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
"""diagnostic_msgs/DiagnosticStatus levels by value."""


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0-100) of ``values`` with linear interpolation (numpy's default).

    Returns NaN for an empty sequence. ``values`` need not be sorted.
    """
    if not 0 <= q <= 100:
        raise ValueError(f'q must be within 0-100, got {q!r}')
    if not values:
        return math.nan
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100
    lo = math.floor(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


class _Entry(NamedTuple):
    receive_ns: int
    latency_ns: int | None  # publication to receipt
    offset_ns: int | None  # header stamp to receipt
    samples: int
    nbytes: int


STALE_PERIODS = 3
"""A topic without a message, or a node without /diagnostics, for more than this many of its
periods (and at least :data:`STALE_FLOOR_S`) is STALE: its source stopped, or cannot reach
the monitor."""
STALE_FLOOR_S = 2.0
"""The shortest silence (s) called STALE, however fast the topic."""
LIVE_STAMPS_S = 10.0
"""Header stamps within this many seconds (median, either way) of the receive clock are
*live*: their stamp-to-receipt latency is shown. Further off, they are on another time base
(a bag's) and only the offset is reported."""
PERIODS_KEPT = 16
"""Inter-arrival times remembered per topic for its typical period (their median)."""


def stale_after_s(period_s: float | None) -> float:
    """The silence (s) after which a source of period ``period_s`` (s; None: unknown, 1 s) is
    STALE: ``max(STALE_PERIODS * period_s, STALE_FLOOR_S)``; one rule for topics and nodes."""
    period = 1.0 if period_s is None or not math.isfinite(period_s) else period_s
    return max(STALE_PERIODS * period, STALE_FLOOR_S)


class TopicStats:
    """Windowed rate and latency of one topic, and the index continuity of a chunk stream.

    Parameters
    ----------
    topic, msgtype : str
        The topic name and its type (``'bcg_msgs/msg/PressureChunk'``), reported as given.
    chunks : bool
        True for a sampled-signal chunk stream: messages carry ``first_sample_index`` and a
        sample count, and their continuity is tracked.
    window_s : float
        Length of the sliding window of rates and latencies (s), > 0.
    max_messages : int
        At most this many messages are kept in the window; at higher rates the window is
        effectively shorter (the rates stay right: they are measured over what is kept).
    max_holes : int
        The most recent gaps remembered, so that a late chunk filling one counts as
        reordered (and its samples no longer as missing) rather than as a duplicate.

    Notes
    -----
    Times are integer nanoseconds of the receive clock: the middleware's receive timestamps
    (the system clock), whatever the node clock is, so rates and latencies are right with or
    without ``use_sim_time``.

    Latency: *publication to receipt* (the publisher's source timestamp to the receive
    timestamp, both from the middleware), for every message that has them; and *stamp to
    receipt* (header stamp to receive timestamp) only while the stamps are live (median
    within :data:`LIVE_STAMPS_S` of the receive clock); otherwise ``stamp_offset_s`` says
    how far off their time base is.

    Rates: with ``n`` messages in the window, the oldest received at ``t0`` and the newest at
    ``t1``, ``rate = (n - 1) / max(t1 - t0, now - t0 - (t1 - t0) / (n - 1))``: exact for a
    periodic stream, and decaying towards 0 once a stream stops (instead of freezing at its
    last value). The sample and byte rates count the samples / bytes of the newest ``n - 1``
    messages over the same time. One message in the window gives no estimate (NaN), none 0.

    STALE: no message for more than :func:`stale_after_s` of the typical period (the median
    of the last :data:`PERIODS_KEPT` inter-arrival times); a topic with one message so far
    (a latched one, such as ``/bp/flagged_spans``) has no period and is never STALE.

    Continuity (chunk streams): the rules of :mod:`bcg_nodes.core.continuity`, with the
    last ``max_holes`` gaps remembered. A chunk beyond the next expected index is a *gap*
    (``missing_samples`` += the jump); a late chunk filling a remembered gap is *reordered*
    (its samples are no longer missing); a chunk carrying samples received before, whole or
    in part, is a *duplicate* (a repeat or an overlap).

    Restarts: when the stream starts again (a continuity RESTART: index 0 with later stamps,
    or any chunk behind an ended stream), or :meth:`publishers` sees a publisher replaced,
    every statistic of the topic starts over (:meth:`reset`: window, periods, continuity
    counters); ``restarts`` counts the times and ``restart_reason`` says the last why.
    """

    def __init__(
        self,
        topic: str,
        msgtype: str,
        *,
        chunks: bool,
        window_s: float = 5.0,
        max_messages: int = 10_000,
        max_holes: int = 64,
    ) -> None:
        if max_messages < 2 or max_holes < 1:
            raise ValueError('max_messages must be >= 2 and max_holes >= 1')
        self.topic = topic
        self.msgtype = msgtype
        self.chunks = chunks
        self.window_s = window_s
        self.qos = ''
        self._max_holes = max_holes
        self.messages = 0
        """Messages received since monitoring began, or since the last restart."""
        self.sample_rate: float = math.nan
        """The ``sample_rate`` of the last chunk (Hz)."""
        self.stream = StreamTracker(max_holes=max_holes)
        """The chunk stream's continuity (its ``counts`` are the continuity counters)."""
        self.restarts = 0
        """Times the stream started again (its statistics with it)."""
        self.restart_reason = ''
        """Why it last did."""
        self._restart_ns: int | None = None
        self._window: deque[_Entry] = deque(maxlen=max_messages)
        self._periods: deque[int] = deque(maxlen=PERIODS_KEPT)
        self._last_ns: int | None = None
        self._seen: set[bytes] = set()  # publisher GIDs seen since the last restart

    @property
    def gaps(self) -> int:
        """Forward jumps of ``first_sample_index``."""
        return self.stream.count('gaps')

    @property
    def missing_samples(self) -> int:
        """Samples skipped by the gaps and not delivered later."""
        return self.stream.count('missing_samples')

    @property
    def duplicates(self) -> int:
        """Chunks carrying samples already received (repeats and overlaps)."""
        return self.stream.count('repeats') + self.stream.count('overlaps')

    @property
    def reordered(self) -> int:
        """Chunks that arrived after a later chunk, filling a gap."""
        return self.stream.count('late_chunks')

    @property
    def rate_changes(self) -> int:
        """Changes of ``sample_rate``."""
        return self.stream.count('rate_changes')

    @property
    def window_s(self) -> float:
        """Length of the sliding window (s)."""
        return self._window_ns / _NS

    @window_s.setter
    def window_s(self, value: float) -> None:
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'window_s must be a finite number > 0, got {value!r}')
        self._window_ns = round(value * _NS)

    def reset(self, now_ns: int, reason: str) -> None:
        """Start every statistic over (the stream restarted at ``now_ns``, ns): window,
        periods, message count and continuity; count the restart and remember ``reason``."""
        self.restarts += 1
        self.restart_reason = reason
        self._restart_ns = now_ns
        self.messages = 0
        self.sample_rate = math.nan
        self.stream = StreamTracker(max_holes=self._max_holes)
        self._window.clear()
        self._periods.clear()

    def publishers(self, now_ns: int, gids: Iterable[bytes]) -> bool:
        """The topic's publishers now (their endpoint GIDs, as the graph lists them).

        A publisher not seen before that appears while one seen before is gone replaced it:
        the stream restarts (:meth:`reset`). A publisher joining others, the first ones, or
        one missing from a listing and back in the next, change nothing. Returns whether it
        restarted.
        """
        now = frozenset(gids)
        new, gone = now - self._seen, self._seen - now
        self._seen |= now
        if new and gone:
            self.reset(now_ns, 'publisher replaced')
            self._seen = set(now)
            return True
        return False

    def add(
        self,
        receive_ns: int,
        *,
        publish_ns: int | None = None,
        stamp_ns: int | None = None,
        nbytes: int = 0,
        first_sample_index: int | None = None,
        samples: int = 0,
        sample_rate: float | None = None,
    ) -> None:
        """Account one received message.

        Parameters
        ----------
        receive_ns : int
            Receive time (ns, receive clock: the middleware's receive timestamp).
        publish_ns : int, optional
            Publication time (ns, the same clock: the publisher's source timestamp);
            latency = ``receive_ns - publish_ns``. None: not known.
        stamp_ns : int, optional
            Header stamp (ns, any time base); stamp latency = ``receive_ns - stamp_ns`` when
            the stamps are live. None: no header.
        nbytes : int
            Serialized size (bytes).
        first_sample_index, samples, sample_rate
            Chunk streams: the chunk's first sample index, its number of samples and its
            sample rate (Hz). Ignored unless ``chunks``.
        """
        if self.chunks and first_sample_index is not None:
            chunk = (
                int(first_sample_index),
                int(samples),
                None if sample_rate is None else float(sample_rate),
                stamp_ns,
            )
            if self.stream.accept(*chunk).event is Event.RESTART:
                self.reset(receive_ns, 'stream restarted')
                self.stream.accept(*chunk)
            if sample_rate is not None:
                self.sample_rate = float(sample_rate)
        self.messages += 1
        if self._window and receive_ns < self._window[-1].receive_ns:
            self._window.clear()  # the clock went back
            self._periods.clear()
        if self._last_ns is not None and receive_ns >= self._last_ns and self._window:
            self._periods.append(receive_ns - self._last_ns)
        self._last_ns = receive_ns
        self._window.append(
            _Entry(
                receive_ns,
                None if publish_ns is None else receive_ns - publish_ns,
                None if stamp_ns is None else receive_ns - stamp_ns,
                samples if self.chunks else 0,
                nbytes,
            )
        )
        self._prune(receive_ns)

    def _prune(self, now_ns: int) -> None:
        start = now_ns - self._window_ns
        while self._window and self._window[0].receive_ns <= start:
            self._window.popleft()

    def period_s(self) -> float:
        """The topic's typical period (s): the median of its last inter-arrival times; NaN
        before two messages."""
        return percentile(self._periods, 50) / _NS

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        """The topic's statistics at ``now_ns`` (ns, receive clock) as plain data.

        Keys: ``type``, ``qos``, ``messages``, ``rate_hz``, ``samples_per_s``,
        ``bytes_per_s``, ``sample_rate_hz``; ``latency_ms_p50``, ``latency_ms_p99``,
        ``latency_ms_max`` (publication to receipt); ``stamps_live`` (None without stamps),
        ``stamp_offset_s`` (median receipt - stamp, s), ``stamp_latency_ms_p50``,
        ``stamp_latency_ms_p99`` (NaN unless the stamps are live); ``age_s`` (since the last
        message; None before the first), ``period_s`` (typical), ``stale_after_s``,
        ``stale``; ``restarts``, ``restart_reason``, ``restarted_s_ago`` (None if never);
        ``gaps``, ``missing_samples``, ``duplicates``, ``reordered``, ``rate_changes``.
        Values that do not apply (sample counts of a non-chunk topic) are None; values
        without data are NaN.
        """
        self._prune(now_ns)
        w = self._window
        n = len(w)
        rate = sample_rate = byte_rate = math.nan
        if n == 0:
            rate = sample_rate = byte_rate = 0.0
        elif n >= 2:
            span = w[-1].receive_ns - w[0].receive_ns
            denom = max(span, now_ns - w[0].receive_ns - span / (n - 1)) / _NS
            if denom > 0:
                it = iter(w)
                next(it)
                samples = nbytes = 0
                for e in it:
                    samples += e.samples
                    nbytes += e.nbytes
                rate, sample_rate, byte_rate = (n - 1) / denom, samples / denom, nbytes / denom
        latencies = [e.latency_ns / 1e6 for e in w if e.latency_ns is not None]
        offsets = [e.offset_ns / 1e6 for e in w if e.offset_ns is not None]
        offset_ms = percentile(offsets, 50)
        live = None if not offsets else abs(offset_ms) <= LIVE_STAMPS_S * 1e3
        age = None if self._last_ns is None else (now_ns - self._last_ns) / _NS
        period = self.period_s()
        periodic = math.isfinite(period)  # one message (a latched topic) is never STALE
        stale_after = stale_after_s(period if periodic else None)
        chunk = self.chunks
        return {
            'type': self.msgtype,
            'qos': self.qos,
            'messages': self.messages,
            'rate_hz': rate,
            'samples_per_s': sample_rate if chunk else None,
            'bytes_per_s': byte_rate,
            'sample_rate_hz': self.sample_rate if chunk else None,
            'latency_ms_p50': percentile(latencies, 50),
            'latency_ms_p99': percentile(latencies, 99),
            'latency_ms_max': max(latencies) if latencies else math.nan,
            'stamps_live': live,
            'stamp_offset_s': offset_ms / 1e3,
            'stamp_latency_ms_p50': offset_ms if live else math.nan,
            'stamp_latency_ms_p99': percentile(offsets, 99) if live else math.nan,
            'age_s': age,
            'period_s': period,
            'stale_after_s': stale_after,
            'stale': periodic and age is not None and age > stale_after,
            'restarts': self.restarts,
            'restart_reason': self.restart_reason,
            'restarted_s_ago': (
                None if self._restart_ns is None else (now_ns - self._restart_ns) / _NS
            ),
            'gaps': self.gaps if chunk else None,
            'missing_samples': self.missing_samples if chunk else None,
            'duplicates': self.duplicates if chunk else None,
            'reordered': self.reordered if chunk else None,
            'rate_changes': self.rate_changes if chunk else None,
        }


# --- beats and diagnostics ---------------------------------------------------------------

# (signal attribute, waves, pairs to report, amplitude key suffix, unit the message must use,
# factor to the display unit)
_BEAT_SIGNALS = (
    ('scale', 'IJK', ('IJ', 'JK'), 'um', 'm', 1e6),
    ('wrist', 'JKL', ('JK', 'KL'), 'mm_s2', 'm/s^2', 1e3),
)


def beat_summary(msg: Any) -> dict[str, Any]:
    """The display features of a ``bcg_msgs/BeatFeatures`` message (either flavour).

    Keys: ``beat_index``, ``onset_sample_index``, ``onset_time_s``, ``duration_s``,
    ``heart_rate_bpm`` (60 / duration), ``valid``, ``invalid_reason``, ``missing_waves``
    (e.g. ``['wrist L']``), ``frame_id``; per wave its time after the onset in ms and its
    value: ``scale_i_ms``, ``scale_i_um`` ... ``scale_k_um`` (scale displacement x5, µm),
    ``wrist_j_ms``, ``wrist_j_mm_s2`` ... ``wrist_l_mm_s2`` (wrist acceleration ẍ2, mm/s²);
    and per pair the interval in ms and the wave-to-wave amplitude: ``scale_ij_ms``,
    ``scale_jk_ms``, ``scale_ij_um``, ``scale_jk_um``, ``wrist_jk_ms``, ``wrist_kl_ms``,
    ``wrist_jk_mm_s2``, ``wrist_kl_mm_s2``. A wave not found, a pair that is not valid, or a
    signal in an unexpected unit, gives NaN.
    """
    out: dict[str, Any] = {
        'beat_index': int(msg.beat_index),
        'onset_sample_index': int(msg.onset_sample_index),
        'onset_time_s': float(msg.onset_time),
        'duration_s': float(msg.duration),
        'heart_rate_bpm': 60.0 / msg.duration if msg.duration > 0 else math.nan,
        'valid': bool(msg.valid),
        'invalid_reason': str(msg.invalid_reason),
        'frame_id': str(msg.header.frame_id),
        'missing_waves': [],
    }
    for attr, labels, pairs, suffix, unit, factor in _BEAT_SIGNALS:
        signal = getattr(msg, attr)
        out['missing_waves'] += [f'{attr} {w.label}' for w in signal.waves if not w.found]
        waves = {w.label: w for w in signal.waves if w.found}
        for label in labels:
            wave = waves.get(label)
            key = f'{attr}_{label.lower()}'
            out[f'{key}_ms'] = math.nan if wave is None else float(wave.time_after_onset) * 1e3
            out[f'{key}_{suffix}'] = (
                float(wave.amplitude) * factor
                if wave is not None and signal.unit == unit
                else math.nan
            )
        by_label = {f'{p.from_label}{p.to_label}': p for p in signal.pairs}
        for label in pairs:
            pair = by_label.get(label)
            ok = pair is not None and bool(pair.valid)
            key = f'{attr}_{label.lower()}'
            out[f'{key}_ms'] = float(pair.interval) * 1e3 if ok else math.nan
            out[f'{key}_{suffix}'] = (
                float(pair.amplitude) * factor if ok and signal.unit == unit else math.nan
            )
    return out


def _level(value: Any) -> int:
    """A DiagnosticStatus level as int: rclpy holds ``byte`` as bytes, rosbags as int."""
    return value[0] if isinstance(value, (bytes, bytearray)) else int(value)


def diagnostic_statuses(msg: Any) -> list[dict[str, Any]]:
    """The statuses of a ``diagnostic_msgs/DiagnosticArray`` (either flavour) as plain data.

    Each: ``name``, ``level`` (``OK``, ``WARN``, ``ERROR``, ``STALE`` or the number),
    ``message``, ``hardware_id``, ``values`` (dict of the key/values).
    """
    return [
        {
            'name': str(s.name),
            'level': LEVELS.get(_level(s.level), str(_level(s.level))),
            'message': str(s.message),
            'hardware_id': str(s.hardware_id),
            'values': {str(kv.key): str(kv.value) for kv in s.values},
        }
        for s in msg.status
    ]


RECENT_BEATS = 3
"""The last beats of each BeatFeatures topic kept in the snapshot (and on the screen)."""
HEART_RATE_BEATS = 8
"""The heart rate is 60 / the mean duration of up to this many of the last valid beats."""


class _BeatTrack:
    """The recent beats of one BeatFeatures topic and its valid / invalid counts."""

    def __init__(self, restarts: int) -> None:
        self.restarts = restarts  # of the topic's TopicStats when this track began
        self.recent: deque[dict[str, Any]] = deque(maxlen=HEART_RATE_BEATS)
        self.valid = 0
        self.invalid = 0
        self.last_invalid: dict[str, Any] | None = None
        self.at_ns = 0

    def add(self, receive_ns: int, beat: dict[str, Any]) -> None:
        self.recent.append(beat)
        self.at_ns = receive_ns
        if beat['valid']:
            self.valid += 1
        else:
            self.invalid += 1
            self.last_invalid = {'beat_index': beat['beat_index'], 'reason': beat['invalid_reason']}

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        durations = [b['duration_s'] for b in self.recent if b['valid'] and b['duration_s'] > 0]
        return {
            **self.recent[-1],
            'age_s': (now_ns - self.at_ns) / _NS,
            'heart_rate_bpm': 60.0 * len(durations) / sum(durations) if durations else math.nan,
            'heart_rate_beats': len(durations),
            'valid_beats': self.valid,
            'invalid_beats': self.invalid,
            'last_invalid': self.last_invalid,
            'recent': list(self.recent)[-RECENT_BEATS:],
        }


class _EstimateTrack:
    """The last estimate of one BpEstimate topic and its valid / invalid counts."""

    def __init__(self, restarts: int) -> None:
        self.restarts = restarts  # of the topic's TopicStats when this track began
        self.last: dict[str, Any] = {}
        self.valid = 0
        self.invalid = 0
        self.at_ns = 0

    def add(self, receive_ns: int, msg: Any) -> None:
        from bcg_nodes.bp_summary import estimate_line
        from bcg_nodes.core.bp_estimator import ESTIMATES

        self.at_ns = receive_ns
        self.valid += bool(msg.valid)
        self.invalid += not msg.valid
        self.last = {
            'beat_index': int(msg.beat_index),
            'onset_time_s': float(msg.onset_time),
            'estimator': str(msg.estimator),
            'sensor': str(msg.sensor),
            'valid': bool(msg.valid),
            'invalid_reason': str(msg.invalid_reason),
            'line': estimate_line(msg),
            'values': {
                name: {
                    'value': float(getattr(msg, name).value),
                    'unit': unit,
                    'valid': bool(getattr(msg, name).valid),
                    'calibrated': bool(getattr(msg, name).calibrated),
                }
                for name, unit in ESTIMATES.items()
            },
        }

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        return {
            **self.last,
            'age_s': (now_ns - self.at_ns) / _NS,
            'valid_estimates': self.valid,
            'invalid_estimates': self.invalid,
        }


class GraphMonitor:
    """The statistics of every watched topic, the last beats and the node statuses.

    Parameters
    ----------
    window_s : float
        Sliding window of rates and latencies (s).
    max_messages : int
        Per-topic window bound (see :class:`TopicStats`).
    max_statuses : int
        Diagnostic names remembered (the least recently updated are dropped first).

    Times are integer nanoseconds of the receive clock (:class:`TopicStats`).
    """

    def __init__(
        self, window_s: float = 5.0, *, max_messages: int = 10_000, max_statuses: int = 256
    ) -> None:
        self._window_s = window_s
        self._max_messages = max_messages
        self._max_statuses = max_statuses
        self.topics: dict[str, TopicStats] = {}
        self._beats: dict[str, _BeatTrack] = {}
        self._estimates: dict[str, _EstimateTrack] = {}
        self._statuses: OrderedDict[str, tuple[int, dict[str, Any]]] = OrderedDict()
        self._clock: tuple[int, int] | None = None  # (receive_ns, /clock time ns)

    @property
    def window_s(self) -> float:
        """Sliding window of rates and latencies (s); setting it applies to every topic."""
        return self._window_s

    @window_s.setter
    def window_s(self, value: float) -> None:
        for stats in self.topics.values():
            stats.window_s = value
        self._window_s = value

    def watch(self, topic: str, msgtype: str, *, chunks: bool, qos: str = '') -> TopicStats:
        """Start (or keep) the statistics of a topic; ``qos`` is reported as given."""
        stats = self.topics.get(topic)
        if stats is None:
            stats = self.topics[topic] = TopicStats(
                topic,
                msgtype,
                chunks=chunks,
                window_s=self._window_s,
                max_messages=self._max_messages,
            )
        stats.qos = qos
        return stats

    def add(self, topic: str, receive_ns: int, **fields: Any) -> None:
        """Account one message of a watched topic (``fields`` as :meth:`TopicStats.add`)."""
        self.topics[topic].add(receive_ns, **fields)

    def publishers(self, topic: str, now_ns: int, gids: Iterable[bytes]) -> None:
        """The publishers of a watched topic now (:meth:`TopicStats.publishers`)."""
        self.topics[topic].publishers(now_ns, gids)

    def add_beat(self, topic: str, receive_ns: int, msg: Any) -> None:
        """Remember a BeatFeatures message among the topic's last beats.

        Call it before :meth:`add` of the same message: a beat numbered below the last one
        begins a new stream, which restarts the topic's statistics (the beat counts too).
        """
        beat = beat_summary(msg)
        stats = self.topics[topic]
        track = self._beats.get(topic)
        if track is not None and beat['beat_index'] < track.recent[-1]['beat_index']:
            stats.reset(receive_ns, 'beat numbers went back')
        if track is None or track.restarts != stats.restarts:
            track = self._beats[topic] = _BeatTrack(stats.restarts)
        track.add(receive_ns, beat)

    def add_estimate(self, topic: str, receive_ns: int, msg: Any) -> None:
        """Remember a BpEstimate message (either flavour) as the topic's latest; call it
        before :meth:`add` of the same message (a beat numbered below the last one begins a
        new stream, as in :meth:`add_beat`)."""
        stats = self.topics[topic]
        track = self._estimates.get(topic)
        if track is not None and int(msg.beat_index) < track.last['beat_index']:
            stats.reset(receive_ns, 'beat numbers went back')
        if track is None or track.restarts != stats.restarts:
            track = self._estimates[topic] = _EstimateTrack(stats.restarts)
        track.add(receive_ns, msg)

    def add_clock(self, receive_ns: int, clock_ns: int) -> None:
        """Remember the last ``/clock`` time (ns, simulated) and when it came (ns)."""
        self._clock = (receive_ns, clock_ns)

    def add_diagnostics(self, receive_ns: int, msg: Any) -> None:
        """Remember the statuses of a DiagnosticArray, by status name."""
        for status in diagnostic_statuses(msg):
            self._statuses.pop(status['name'], None)
            self._statuses[status['name']] = (receive_ns, status)
        while len(self._statuses) > self._max_statuses:
            self._statuses.popitem(last=False)

    def warnings(self, topics: Mapping[str, Mapping[str, Any]]) -> list[str]:
        """One line per time base of the topics whose header stamps are not live
        (``topics``: :meth:`TopicStats.snapshot` by name), e.g. ``stamps are on the bag's
        time base, 1.8e9 s behind the clock (6 topics)``: the bag's when the last ``/clock``
        is on the same time base (within :data:`LIVE_STAMPS_S`), else 'another'."""
        offsets = sorted(
            (s['stamp_offset_s'], t) for t, s in topics.items() if s['stamps_live'] is False
        )
        groups: list[list[tuple[float, str]]] = []
        for offset, topic in offsets:
            if groups and offset - groups[-1][0][0] <= LIVE_STAMPS_S:
                groups[-1].append((offset, topic))
            else:
                groups.append([(offset, topic)])
        clock = None if self._clock is None else (self._clock[0] - self._clock[1]) / _NS
        lines = []
        for group in groups:
            offset = percentile([o for o, _ in group], 50)
            bag = clock is not None and abs(offset - clock) <= LIVE_STAMPS_S
            where = "the bag's time base" if bag else 'another time base'
            side = 'behind' if offset > 0 else 'ahead of'
            names = group[0][1] if len(group) == 1 else f'{len(group)} topics'
            lines.append(
                f'stamps are on {where}, {_seconds(abs(offset))} {side} the clock ({names})'
            )
        return lines

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        """Everything at ``now_ns`` (ns, receive clock) as plain data.

        ``{'time_s', 'window_s', 'latency', 'stamp_latency', 'warnings': [str],
        'topics': {topic: TopicStats.snapshot()}, 'beats': {topic: the last beat's
        beat_summary() + age_s, heart_rate_bpm (over the last valid beats),
        heart_rate_beats, valid_beats, invalid_beats, last_invalid ({beat_index, reason} or
        None), recent (the last beats' summaries, oldest first)}, 'estimates': {topic: the
        last BpEstimate's beat_index, onset_time_s, estimator, sensor, valid, invalid_reason,
        line, values (per estimate value (SI), unit, valid, calibrated) + age_s,
        valid_estimates, invalid_estimates}, 'diagnostics': [status + age_s]}``; topics and
        statuses sorted by name.
        """
        topics = {t: self.topics[t].snapshot(now_ns) for t in sorted(self.topics)}
        return {
            'time_s': now_ns / _NS,
            'window_s': self._window_s,
            'latency': LATENCY,
            'stamp_latency': STAMP_LATENCY,
            'warnings': self.warnings(topics),
            'topics': topics,
            'beats': {  # a track of a stream since restarted is not shown
                t: track.snapshot(now_ns)
                for t, track in sorted(self._beats.items())
                if track.restarts == self.topics[t].restarts
            },
            'estimates': {
                t: track.snapshot(now_ns)
                for t, track in sorted(self._estimates.items())
                if track.restarts == self.topics[t].restarts
            },
            'diagnostics': [
                _staled(status, (now_ns - at) / _NS)
                for _, (at, status) in sorted(self._statuses.items())
            ],
        }


LATENCY = 'publication to receipt'
"""What ``latency_ms_*`` measure (the snapshot's ``latency``)."""
STAMP_LATENCY = f'header stamp to receipt, live stamps only (within {LIVE_STAMPS_S:g} s)'
"""What ``stamp_latency_ms_*`` measure (the snapshot's ``stamp_latency``)."""


def _seconds(value: float) -> str:
    """A duration for a sentence: ``12 s``, ``3600 s``, ``1.8e9 s``."""
    if value < 1e5:
        return f'{value:.3g} s' if value < 100 else f'{value:.0f} s'
    mantissa, exponent = f'{value:.1e}'.split('e')
    return f'{mantissa}e{int(exponent)} s'


def _staled(status: dict[str, Any], age_s: float) -> dict[str, Any]:
    """A remembered status with its age; STALE, saying since when, once it is overdue
    (:func:`stale_after_s` of its ``period_s`` value, else of 1 s)."""
    try:
        period: float | None = float(status['values'].get('period_s', 1.0))
    except ValueError:
        period = None
    if age_s <= stale_after_s(period):
        return {**status, 'age_s': age_s}
    last = f'{status["level"]}: {status["message"]}'
    return {
        **status,
        'level': 'STALE',
        'message': f'no diagnostics for {age_s:.0f} s (last {last})',
        'age_s': age_s,
    }


# --- rendering ---------------------------------------------------------------------------


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json_line(snapshot: Mapping[str, Any]) -> str:
    """One line of valid JSON (no newline) for a snapshot: NaN and inf become null."""
    return json.dumps(
        _jsonable(snapshot), allow_nan=False, ensure_ascii=False, separators=(',', ':')
    )


def _num(value: Any, fmt: str) -> str:
    """A table cell: '-' for None / NaN; magnitudes of 1e5 and more in 3-digit e-notation."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    if isinstance(value, float) and abs(value) >= 1e5:
        return format(value, '.3g')
    return format(value, fmt)


_BE = ' (BE)'


def _short_topic(cell: str, width: int) -> str:
    """:func:`short_name` of a topic cell, keeping its ``(BE)`` mark."""
    if cell.endswith(_BE):
        return short_name(cell[: -len(_BE)], width - len(_BE)) + _BE
    return short_name(cell, width)


def _short_node(cell: str, width: int) -> str:
    """A diagnostic name (``limb_bcg: /ns/node``) shortened in its node name."""
    head, sep, node = cell.rpartition(' ')
    if not sep or len(head) + 1 >= width:
        return clip(cell, width)
    return f'{head} {short_name(node, width - len(head) - 1)}'


_TOPIC_COLUMNS = (  # header, key, format
    ('msg/s', 'rate_hz', '.1f'),
    ('p50 ms', 'latency_ms_p50', '.1f'),
    ('p99 ms', 'latency_ms_p99', '.1f'),
    ('stamp ms', 'stamp_latency_ms_p50', '.1f'),
    ('age s', 'age_s', '.1f'),
)
_STREAM_COLUMNS = (
    ('samples/s', 'samples_per_s', '.0f'),
    ('fs Hz', 'sample_rate_hz', '.0f'),
    ('gaps', 'gaps', 'd'),
    ('missing', 'missing_samples', 'd'),
    ('dup', 'duplicates', 'd'),
    ('reord', 'reordered', 'd'),
    ('restarts', 'restarts', 'd'),
)
# (signal, what, its waves, amplitude key suffix, display unit, amplitude format)
_WAVE_TABLES = (
    ('scale', 'scale x5', 'IJK', 'um', 'µm', '.2f'),
    ('wrist', 'wrist ẍ2', 'JKL', 'mm_s2', 'mm/s²', '.1f'),
)


def _state(s: Mapping[str, Any]) -> str:
    """The state cell of a topic: STALE (no message for too long), restarted N×."""
    out = ['STALE'] if s['stale'] else []
    if s['restarts']:
        out.append(f'restarted {s["restarts"]}×')
    return ' '.join(out)


def _topic_cell(name: str, s: Mapping[str, Any]) -> str:
    return name + (_BE if s['qos'] == 'best_effort' else '')


def _topic_lines(topics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    rows = [
        [_topic_cell(name, s), *(_num(s[k], f) for _, k, f in _TOPIC_COLUMNS), _state(s)]
        for name, s in topics.items()
    ]
    header = ['topic', *(c[0] for c in _TOPIC_COLUMNS), '']
    align = 'l' + 'r' * len(_TOPIC_COLUMNS) + 'l'
    lines = text_table(header, rows, align=align, fit=[(0, _short_topic, 16)])
    streams = [
        [_topic_cell(name, s), *(_num(s[k], f) for _, k, f in _STREAM_COLUMNS)]
        for name, s in topics.items()
        if s['gaps'] is not None
    ]
    if streams:
        header = ['stream', *(c[0] for c in _STREAM_COLUMNS)]
        lines += ['', *text_table(header, streams, fit=[(0, _short_topic, 16)])]
    return lines


def _beat_lines(topic: str, b: Mapping[str, Any]) -> list[str]:
    """The heart rate, the counts and the last beats' waves of one BeatFeatures topic."""
    hr = (
        f'{b["heart_rate_bpm"]:.1f} bpm over {b["heart_rate_beats"]} beat'
        + ('s' * (b['heart_rate_beats'] > 1))
        if b['heart_rate_beats']
        else 'no valid beat for a heart rate'
    )
    counts = f'valid {b["valid_beats"]}  invalid {b["invalid_beats"]}'
    head = f'beats on {short_name(topic, 24)}: {hr}   {counts}'
    lines = ['', head]
    last = b['last_invalid']
    if last is not None:
        lines.append(clip(f'  last invalid: #{last["beat_index"]} {last["reason"]}', WIDTH))
    recent = b['recent']
    for attr, what, waves, suffix, unit, fmt in _WAVE_TABLES:
        header = [
            what,
            'bpm',
            *(f'{w} ms' for w in waves),
            *(f'{w} {unit}' for w in waves),
        ]
        rows = [
            [
                f'#{r["beat_index"]}' + ('' if r['valid'] else ' invalid'),
                _num(r['heart_rate_bpm'], '.0f'),
                *(_num(r[f'{attr}_{w.lower()}_ms'], '.1f') for w in waves),
                *(_num(r[f'{attr}_{w.lower()}_{suffix}'], fmt) for w in waves),
            ]
            for r in recent
        ]
        lines += text_table(header, rows, indent='  ')
    missing = recent[-1]['missing_waves']
    lines.append(
        f'  last beat {b["age_s"]:.1f} s ago'
        + (clip(f', missing: {", ".join(missing)}', WIDTH - 30) if missing else '')
    )
    return lines


def format_table(snapshot: Mapping[str, Any]) -> str:
    """The terminal view of a snapshot (several lines, no trailing newline, no ANSI codes),
    every line at most :data:`WIDTH` characters.

    The header says which latencies are shown (publication to receipt; header stamp to
    receipt only where the stamps are live) and warns once per other time base of the
    stamps; then per topic the rate, the latencies, the age and its state (STALE,
    restarted); per chunk stream its sample rates and continuity; per BeatFeatures topic
    the heart rate, the valid / invalid counts and the last beats' waves; per BpEstimate
    topic the counts and the latest estimate's line; the node statuses.
    """
    clock = time.strftime('%H:%M:%S', time.localtime(snapshot['time_s']))
    lines = [
        f'limb-bcg monitor  {clock}  window {snapshot["window_s"]:g} s  '
        f'latency: {snapshot["latency"]}',
        f'stamp ms: {snapshot["stamp_latency"]}',
        *(clip(f'! {w}', WIDTH) for w in snapshot['warnings']),
        '',
    ]
    topics = snapshot['topics']
    lines += _topic_lines(topics) if topics else ['no topics yet']
    for topic, b in snapshot['beats'].items():
        lines += _beat_lines(topic, b)
    for topic, e in snapshot.get('estimates', {}).items():
        lines += [
            '',
            f'BP estimates on {short_name(topic, 24)} ({e["estimator"]}, {e["sensor"]}): '
            f'valid {e["valid_estimates"]}  invalid {e["invalid_estimates"]}',
            clip(f'  {e["line"]}   ({e["age_s"]:.1f} s ago; * calibrated)', WIDTH),
        ]
    if snapshot['diagnostics']:
        lines += ['', 'nodes (/diagnostics)']
        lines += text_table(
            ['level', 'name', 'message', 'age s'],
            [
                [d['level'], d['name'], d['message'], _num(d['age_s'], '.1f')]
                for d in snapshot['diagnostics']
            ],
            left=3,
            indent='  ',
            fit=[(1, _short_node, 24), (2, clip, 24), (1, _short_node, 12)],
        )
    return '\n'.join(clip(line, WIDTH) for line in lines)
