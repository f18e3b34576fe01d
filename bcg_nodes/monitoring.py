"""Live statistics of the graph's topics, and their table / JSON rendering (no ROS here).

The ``monitor`` node (:mod:`bcg_nodes.nodes.monitor`) is a thin adapter: it decodes each
message it receives and hands the fields to a :class:`GraphMonitor`, which keeps

* per topic a :class:`TopicStats`: message and sample rate over a sliding window, latency
  (header stamp to receive time) percentiles over the same window, and the continuity of the
  ``first_sample_index`` of chunk streams (gaps, missing samples, duplicates, reordered
  chunks, restarts, rate changes: :mod:`bcg_nodes.core.continuity`) since monitoring began;
* the features of the last beat of each ``BeatFeatures`` topic (:func:`beat_summary`);
* the last status of each ``/diagnostics`` name (:func:`diagnostic_statuses`), STALE once
  its statuses stopped for :data:`STALE_PERIODS` periods (the node stopped).

:meth:`GraphMonitor.snapshot` returns all of it as plain data whose keys carry their units
(``rate_hz``, ``latency_ms_p50`` ...); :func:`format_table` renders it for a terminal and
:func:`to_json_line` as one line of valid JSON (NaN and inf become ``null``).

Times are integer nanoseconds of one clock (the node clock: ROS time, or simulated time under
``use_sim_time``). Memory is bounded: at most ``max_messages`` entries per topic window,
``max_holes`` remembered gaps per stream and ``max_statuses`` diagnostic names.
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict, deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from bcg_nodes.core.continuity import StreamTracker

__all__ = [
    'GraphMonitor',
    'TopicStats',
    'beat_summary',
    'diagnostic_statuses',
    'format_table',
    'percentile',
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
    latency_ns: int | None
    samples: int
    nbytes: int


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
    Rates: with ``n`` messages in the window, the oldest received at ``t0`` and the newest at
    ``t1``, ``rate = (n - 1) / max(t1 - t0, now - t0 - (t1 - t0) / (n - 1))``: exact for a
    periodic stream, and decaying towards 0 once a stream stops (instead of freezing at its
    last value). The sample and byte rates count the samples / bytes of the newest ``n - 1``
    messages over the same time. One message in the window gives no estimate (NaN), none 0.

    Continuity (chunk streams): the rules of :mod:`bcg_nodes.core.continuity`, with the
    last ``max_holes`` gaps remembered. A chunk beyond the next expected index is a *gap*
    (``missing_samples`` += the jump); a late chunk filling a remembered gap is *reordered*
    (its samples are no longer missing); a chunk carrying samples received before, whole or
    in part, is a *duplicate* (a repeat or an overlap); a chunk at index 0 stamped later than
    anything seen is a *restart* (the source began again: tracking starts over; the counters
    keep their totals).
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
        self.messages = 0
        """Messages received since monitoring began."""
        self.sample_rate: float = math.nan
        """The ``sample_rate`` of the last chunk (Hz)."""
        self.stream = StreamTracker(max_holes=max_holes)
        """The chunk stream's continuity (its ``counts`` are the continuity counters)."""
        self._window: deque[_Entry] = deque(maxlen=max_messages)
        self._last_ns: int | None = None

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
    def restarts(self) -> int:
        """Times the source began again at index 0."""
        return self.stream.count('restarts')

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

    def add(
        self,
        receive_ns: int,
        *,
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
            Receive time (ns, node clock).
        stamp_ns : int, optional
            Header stamp (ns); latency = ``receive_ns - stamp_ns``. None: no header.
        nbytes : int
            Serialized size (bytes).
        first_sample_index, samples, sample_rate
            Chunk streams: the chunk's first sample index, its number of samples and its
            sample rate (Hz). Ignored unless ``chunks``.
        """
        self.messages += 1
        if self._window and receive_ns < self._window[-1].receive_ns:
            self._window.clear()  # the clock went back (simulated time restarted)
        self._last_ns = receive_ns
        latency = None if stamp_ns is None else receive_ns - stamp_ns
        self._window.append(_Entry(receive_ns, latency, samples if self.chunks else 0, nbytes))
        self._prune(receive_ns)
        if self.chunks and first_sample_index is not None:
            if sample_rate is not None:
                self.sample_rate = float(sample_rate)
            self.stream.accept(
                int(first_sample_index),
                int(samples),
                None if sample_rate is None else float(sample_rate),
                stamp_ns,
            )

    def _prune(self, now_ns: int) -> None:
        start = now_ns - self._window_ns
        while self._window and self._window[0].receive_ns <= start:
            self._window.popleft()

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        """The topic's statistics at ``now_ns`` (ns, node clock) as plain data.

        Keys: ``type``, ``qos``, ``messages``, ``rate_hz``, ``samples_per_s``,
        ``bytes_per_s``, ``sample_rate_hz``, ``latency_ms_p50``, ``latency_ms_p99``,
        ``latency_ms_max``, ``age_s`` (since the last message; None before the first),
        ``gaps``, ``missing_samples``, ``duplicates``, ``reordered``, ``restarts``,
        ``rate_changes``. Values
        that do not apply (sample counts of a non-chunk topic) are None; values without
        data are NaN.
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
            'age_s': None if self._last_ns is None else (now_ns - self._last_ns) / _NS,
            'gaps': self.gaps if chunk else None,
            'missing_samples': self.missing_samples if chunk else None,
            'duplicates': self.duplicates if chunk else None,
            'reordered': self.reordered if chunk else None,
            'restarts': self.restarts if chunk else None,
            'rate_changes': self.rate_changes if chunk else None,
        }


# --- beats and diagnostics ---------------------------------------------------------------

# (signal attribute, pairs to report, amplitude key suffix, unit the message must use, factor)
_BEAT_SIGNALS = (
    ('scale', ('IJ', 'JK'), 'um', 'm', 1e6),
    ('wrist', ('JK', 'KL'), 'mm_s2', 'm/s^2', 1e3),
)


def beat_summary(msg: Any) -> dict[str, Any]:
    """The display features of a ``bcg_msgs/BeatFeatures`` message (either flavour).

    Keys: ``beat_index``, ``onset_sample_index``, ``onset_time_s``, ``duration_s``,
    ``valid``, ``invalid_reason``, ``missing_waves`` (e.g. ``['wrist L']``), ``frame_id``,
    and per pair the interval in ms and the wave-to-wave amplitude: ``scale_ij_ms``,
    ``scale_jk_ms``, ``scale_ij_um``, ``scale_jk_um`` (scale displacement, µm),
    ``wrist_jk_ms``, ``wrist_kl_ms``, ``wrist_jk_mm_s2``, ``wrist_kl_mm_s2`` (wrist
    acceleration, mm/s²). A pair that is not valid, or a signal in an unexpected unit, gives NaN.
    """
    out: dict[str, Any] = {
        'beat_index': int(msg.beat_index),
        'onset_sample_index': int(msg.onset_sample_index),
        'onset_time_s': float(msg.onset_time),
        'duration_s': float(msg.duration),
        'valid': bool(msg.valid),
        'invalid_reason': str(msg.invalid_reason),
        'frame_id': str(msg.header.frame_id),
        'missing_waves': [],
    }
    for attr, pairs, suffix, unit, factor in _BEAT_SIGNALS:
        signal = getattr(msg, attr)
        out['missing_waves'] += [f'{attr} {w.label}' for w in signal.waves if not w.found]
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
    """

    def __init__(
        self, window_s: float = 5.0, *, max_messages: int = 10_000, max_statuses: int = 256
    ) -> None:
        self._window_s = window_s
        self._max_messages = max_messages
        self._max_statuses = max_statuses
        self.topics: dict[str, TopicStats] = {}
        self._beats: dict[str, tuple[int, dict[str, Any]]] = {}
        self._statuses: OrderedDict[str, tuple[int, dict[str, Any]]] = OrderedDict()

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

    def add_beat(self, topic: str, receive_ns: int, msg: Any) -> None:
        """Remember a BeatFeatures message as the topic's last beat."""
        self._beats[topic] = (receive_ns, beat_summary(msg))

    def add_diagnostics(self, receive_ns: int, msg: Any) -> None:
        """Remember the statuses of a DiagnosticArray, by status name."""
        for status in diagnostic_statuses(msg):
            self._statuses.pop(status['name'], None)
            self._statuses[status['name']] = (receive_ns, status)
        while len(self._statuses) > self._max_statuses:
            self._statuses.popitem(last=False)

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        """Everything at ``now_ns`` (ns, node clock) as plain data.

        ``{'time_s', 'window_s', 'topics': {topic: TopicStats.snapshot()},
        'beats': {topic: beat_summary() + 'age_s'}, 'diagnostics': [status + 'age_s']}``;
        topics and statuses sorted by name.
        """
        return {
            'time_s': now_ns / _NS,
            'window_s': self._window_s,
            'topics': {t: self.topics[t].snapshot(now_ns) for t in sorted(self.topics)},
            'beats': {
                t: {**beat, 'age_s': (now_ns - at) / _NS}
                for t, (at, beat) in sorted(self._beats.items())
            },
            'diagnostics': [
                _staled(status, (now_ns - at) / _NS)
                for _, (at, status) in sorted(self._statuses.items())
            ],
        }


STALE_PERIODS = 3
"""A node whose /diagnostics statuses stopped for more than this many of its periods (its
status's ``period_s``, else 1 s) is STALE in the monitor: it stopped, or cannot reach it."""


def _staled(status: dict[str, Any], age_s: float) -> dict[str, Any]:
    """A remembered status with its age; STALE, saying since when, once it is overdue."""
    try:
        period = float(status['values'].get('period_s', 1.0))
    except ValueError:
        period = 1.0
    if age_s <= STALE_PERIODS * period:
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
    """A table cell: '-' for None / NaN; magnitudes of 1e5 and more in 3-digit e-notation
    (a latency against a clock from another epoch stays readable)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    if isinstance(value, float) and abs(value) >= 1e5:
        return format(value, '.3g')
    return format(value, fmt)


def _table(
    header: Sequence[str] | None, rows: Iterable[Sequence[str]], left: int = 1, align: str = ''
) -> list[str]:
    """Columns sized to their content: the first ``left`` columns left-aligned, the others
    right-aligned, unless ``align`` gives one ``l`` / ``r`` per column."""
    table = ([] if header is None else [list(header)]) + [list(r) for r in rows]
    if not table:
        return []
    ncol = len(table[0])
    align = align or 'l' * left + 'r' * (ncol - left)
    widths = [max(len(r[i]) for r in table) for i in range(ncol)]
    return [
        '  '.join(
            c.ljust(w) if a == 'l' else c.rjust(w) for c, w, a in zip(r, widths, align)
        ).rstrip()
        for r in table
    ]


_TOPIC_COLUMNS = (  # header, key, format
    ('msg/s', 'rate_hz', '.1f'),
    ('samples/s', 'samples_per_s', '.0f'),
    ('kB/s', 'bytes_per_s', '.1f'),
    ('lat p50 ms', 'latency_ms_p50', '.1f'),
    ('p99 ms', 'latency_ms_p99', '.1f'),
    ('gaps', 'gaps', 'd'),
    ('missing', 'missing_samples', 'd'),
    ('dup', 'duplicates', 'd'),
    ('reord', 'reordered', 'd'),
    ('age s', 'age_s', '.1f'),
)


def format_table(snapshot: Mapping[str, Any]) -> str:
    """The terminal view of a snapshot (several lines, no trailing newline, no ANSI codes)."""
    lines = [
        f'limb-bcg monitor   t = {snapshot["time_s"]:.1f} s   window {snapshot["window_s"]:g} s',
        '',
    ]
    topics = snapshot['topics']
    if topics:
        rows = []
        for name, s in topics.items():
            row = [
                name,
                s['type'].rsplit('/', 1)[-1] + ('' if s['qos'] != 'best_effort' else ' (BE)'),
            ]
            for _, key, fmt in _TOPIC_COLUMNS:
                value = s[key]
                if key == 'bytes_per_s' and value is not None:
                    value = value / 1e3
                row.append(_num(value, fmt))
            rows.append(row)
        lines += _table(['topic', 'type', *(c[0] for c in _TOPIC_COLUMNS)], rows, left=2)
    else:
        lines.append('no topics yet')
    for topic, b in snapshot['beats'].items():
        state = 'valid' if b['valid'] else f'INVALID: {b["invalid_reason"]}'
        missing = f'   missing: {", ".join(b["missing_waves"])}' if b['missing_waves'] else ''
        lines += [
            '',
            f'last beat on {topic}: #{b["beat_index"]}   onset '
            f'{b["onset_time_s"]:.3f} s   duration {_num(b["duration_s"], ".3f")} s'
            f'   {state}{missing}   ({b["age_s"]:.1f} s ago)',
        ]
        rows = []
        for attr, (a, b2), unit, key in (
            ('scale', ('I-J', 'J-K'), 'µm', 'um'),
            ('wrist', ('J-K', 'K-L'), 'mm/s²', 'mm_s2'),
        ):
            ka, kb = (f'{attr}_{p.replace("-", "").lower()}' for p in (a, b2))
            rows.append(
                [
                    attr,
                    a,
                    _num(b[f'{ka}_ms'], '.1f'),
                    'ms',
                    b2,
                    _num(b[f'{kb}_ms'], '.1f'),
                    'ms',
                    a,
                    _num(b[f'{ka}_{key}'], '.2f'),
                    unit,
                    b2,
                    _num(b[f'{kb}_{key}'], '.2f'),
                    unit,
                ]
            )
        lines += ['  ' + r for r in _table(None, rows, left=2, align='llrllrllrllrl')]
    if snapshot['diagnostics']:
        lines += ['', 'nodes (/diagnostics)']
        lines += [
            '  ' + r
            for r in _table(
                ['level', 'name', 'message', 'age s'],
                [
                    [d['level'], d['name'], d['message'], _num(d['age_s'], '.1f')]
                    for d in snapshot['diagnostics']
                ],
                left=3,
            )
        ]
    return '\n'.join(lines)
