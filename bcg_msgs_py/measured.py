"""Measured signals in bags: SignalChunk streams under ``/measured/`` and what they are.

A measured recording (``bcg import csv|wfdb --signal ...``) is one or more sample streams of
type ``bcg_msgs/msg/SignalChunk`` on topics under ``/measured/`` (optionally under a
namespace: ``/subject_03/measured/ecg``), every one on the same sample grid: one rate, one
start, one ``first_sample_index`` counting from 0, so one index names the same instant on
every topic (and on ``/bp/aortic`` when the import brought BP along). Samples are SI on the
wire: m (scale displacement), N (scale force), m/s^2 (wrist acceleration along the
head-to-foot axis), V (ECG).

What each topic holds is in the bag's ``metadata.yaml`` under ``custom_data`` key
:data:`MEASURED_KEY`, a JSON object by full topic name::

    {"/measured/wrist_acceleration": {"signal": "wrist_acceleration", "unit": "m/s^2",
      "source": "CSV rec.csv ...", "channels": ["ax", "ay", "az"], "source_unit": "g",
      "gain": null, "axis": [0.0, 0.995, 0.1], "axis_estimated": true}}

``unit`` is the unit on the wire (SI), ``source_unit`` the file's, ``gain`` the SI value of
one raw count (null unless the source was in counts), ``axis`` the unit vector the file's
three axes were projected on (null for one axis) and ``axis_estimated`` whether it was
estimated from the data. The spans not to be trusted are stored as every import stores them
(:mod:`bcg_msgs_py.spans`, sample indices of the common grid).

:func:`write_measured` writes the streams (whole arrays, or iterators of blocks: memory flat
in the record's length) and the metadata; :func:`read_measured` reads them back into a
:class:`MeasuredRecording`, with gaps in a stream turned into NaN samples and flagged spans
(``stream_gap``), and errors that say what the bag holds when it is not such a recording.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bcg_msgs_py.bag import BagError, BagWriter, bag_info, held_listing
from bcg_msgs_py.spans import FLAGGED_SPANS_KEY, spans_from_json
from bcg_msgs_py.stream import read_stream, write_stream
from bcg_msgs_py.typestore import SIGNAL_CHUNK
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.spans import FlaggedSpan

__all__ = [
    'INFO_FIELDS',
    'MEASURED_KEY',
    'MEASURED_PREFIX',
    'STREAM_GAP',
    'MeasuredRecording',
    'read_measured',
    'write_measured',
]

MEASURED_KEY = 'limb_bcg.measured_streams'
"""The ``custom_data`` key of the measured streams' description (JSON, by full topic name)."""
MEASURED_PREFIX = '/measured/'
"""Where measured sample topics live (after any namespace)."""
STREAM_GAP = 'stream_gap'
"""The reason of a span of samples missing from a measured stream in the bag (NaN there)."""
INFO_FIELDS: dict[str, Any] = {
    'signal': '',
    'unit': '',
    'source': '',
    'channels': [],
    'source_unit': '',
    'gain': None,
    'axis': None,
    'axis_estimated': False,
}
"""The fields of a topic's description and their defaults (``signal`` and ``unit`` required)."""


def _full(namespace: str, topic: str) -> str:
    ns = namespace.strip('/')
    return f'/{ns}{topic}' if ns else topic


def _blocks(stream: np.ndarray | Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """A stream given as one array or as blocks, block by block (float64, 1-D)."""
    if isinstance(stream, np.ndarray):
        yield np.asarray(stream, dtype=np.float64).ravel()
        return
    for block in stream:
        yield np.asarray(block, dtype=np.float64).ravel()


def _described(topic: str, info: Mapping[str, Any]) -> dict[str, Any]:
    """`info` checked and completed with the defaults of :data:`INFO_FIELDS`."""
    unknown = sorted(set(info) - set(INFO_FIELDS))
    missing = [k for k in ('signal', 'unit') if not info.get(k)]
    if unknown or missing:
        raise ParameterError(
            f'the description of {topic}: unknown fields {unknown}, missing {missing}; '
            f'fields: {", ".join(INFO_FIELDS)}'
        )
    out = {k: info.get(k, v) for k, v in INFO_FIELDS.items()}
    if out['axis'] is not None:
        out['axis'] = [float(a) for a in out['axis']]
    out['channels'] = [str(c) for c in out['channels']]
    out['axis_estimated'] = bool(out['axis_estimated'])
    return out


def write_measured(
    writer: BagWriter,
    streams: Mapping[str, np.ndarray | Iterable[np.ndarray]],
    fs: float,
    *,
    start_ns: int = 0,
    chunk_size: int = 50,
    frame_id: str = '',
    info: Mapping[str, Mapping[str, Any]],
    namespace: str = '',
) -> dict[str, int]:
    """Write measured streams on one sample grid as SignalChunk messages, and their metadata.

    Parameters
    ----------
    writer : BagWriter
    streams : mapping of topic to ndarray (n,) or iterable of ndarray
        By topic under :data:`MEASURED_PREFIX` (without the namespace), in the topic's SI
        unit; each a whole array or blocks of any sizes (read one block of every stream at a
        time, so memory holds a block and a chunk per stream, not the record). Every stream
        must have the same number of samples.
    fs : float
        Sample rate, Hz.
    start_ns : int
        Stamp of sample 0, integer ns.
    chunk_size : int
        Samples per message.
    frame_id : str
        The header's frame id (source / subject).
    info : mapping of topic to dict
        Each stream's description (:data:`INFO_FIELDS`; ``signal`` and ``unit`` required).
    namespace : str
        The subject's namespace ('' for none).

    Returns
    -------
    dict of str to int
        Messages written per full topic name.

    Raises
    ------
    ParameterError
        A topic not under ``/measured/``, a stream without description, streams of
        different lengths, a bad chunk size or rate.
    """
    if chunk_size < 1:
        raise ParameterError(f'chunk_size must be >= 1 sample, got {chunk_size}')
    if not (np.isfinite(fs) and fs > 0):
        raise ParameterError(f'sample rate must be a positive number of Hz, got {fs!r}')
    if not streams:
        raise ParameterError('no measured stream to write')
    for topic in streams:
        if not topic.startswith(MEASURED_PREFIX):
            raise ParameterError(f'measured topic {topic!r} is not under {MEASURED_PREFIX}')
        if topic not in info:
            raise ParameterError(f'no description (info) for the measured topic {topic}')
    described = {_full(namespace, t): _described(t, info[t]) for t in streams}
    sources = {t: _blocks(s) for t, s in streams.items()}
    held = {t: np.empty(0) for t in streams}
    written = {t: 0 for t in streams}  # samples
    counts = {_full(namespace, t): 0 for t in streams}

    def emit(topic: str, samples: np.ndarray) -> None:
        counts[_full(namespace, topic)] += write_stream(
            writer,
            _full(namespace, topic),
            SIGNAL_CHUNK,
            sample_rate=float(fs),
            signals={'samples': samples},
            chunk_size=chunk_size,
            start_ns=start_ns + round(written[topic] / fs * 1e9),
            first_sample_index=written[topic],
            frame_id=frame_id or namespace,
        )
        written[topic] += samples.size

    live = dict(sources)
    while live:
        for topic, blocks in list(live.items()):
            block = next(blocks, None)
            if block is None:
                del live[topic]
                continue
            joined = np.concatenate([held[topic], block]) if held[topic].size else block
            whole = joined.size - joined.size % chunk_size
            if whole:
                emit(topic, joined[:whole])
            held[topic] = joined[whole:]
    for topic, rest in held.items():
        if rest.size:
            emit(topic, rest)
    lengths = sorted(set(written.values()))
    if len(lengths) > 1:
        listing = ', '.join(f'{t} {n}' for t, n in written.items())
        raise ParameterError(f'measured streams differ in length ({listing} samples)')
    writer.set_custom_data(MEASURED_KEY, json.dumps(described, separators=(',', ':')))
    return counts


@dataclass(frozen=True)
class MeasuredRecording:
    """A measured recording read back from a bag.

    Attributes
    ----------
    path : Path
    fs : float
        Sample rate, Hz (one for every stream).
    start_ns : int
        Stamp of the grid's first sample, integer ns.
    first_sample_index : int
        The stream index of ``signals[topic][0]`` (0 for an import's bag).
    signals : dict of str to ndarray, shape (n,)
        By topic without namespace (``'/measured/ecg'``), float64 in its SI unit, all of
        one length; NaN where the bag lacks samples (see `flags`).
    info : dict of str to dict
        The description of each topic (:data:`INFO_FIELDS`; by topic without namespace).
    flags : tuple of FlaggedSpan
        The stored spans (the import's) and one ``stream_gap`` span per run of samples a
        stream lacks, sorted by start.
    """

    path: Path
    fs: float
    start_ns: int
    first_sample_index: int
    signals: dict[str, np.ndarray]
    info: dict[str, dict[str, Any]]
    flags: tuple[FlaggedSpan, ...] = field(default_factory=tuple)

    @property
    def n_samples(self) -> int:
        return next(iter(self.signals.values())).size

    @property
    def time(self) -> np.ndarray:
        """Sample times, s since the epoch of the stamps (shape (n,))."""
        return self.start_ns / 1e9 + np.arange(self.n_samples) / self.fs


def read_measured(path: str | Path, namespace: str = '') -> MeasuredRecording:
    """Read the measured streams of a bag onto their common grid.

    Parameters
    ----------
    path : str or Path
        A bag directory or ``.mcap`` file.
    namespace : str
        The subject's namespace ('' for none).

    Raises
    ------
    BagError
        Not a readable bag; no SignalChunk topic under ``/measured/`` (the message lists
        what the bag holds); a stream whose rate changes (names the topic and the sample
        index); streams at different rates; a description in the metadata that is not
        JSON of the documented form.
    """
    path = Path(path)
    info = bag_info(path)
    prefix = _full(namespace, MEASURED_PREFIX)
    topics = [
        t.topic for t in info.topics if t.msgtype == SIGNAL_CHUNK and t.topic.startswith(prefix)
    ]
    if not topics:
        held = held_listing(sorted({(t.topic, t.msgtype) for t in info.topics}))
        raise BagError(
            f'{path} holds no measured stream ({SIGNAL_CHUNK} under {prefix}); it holds: '
            f'{held or "no topics"}'
        )
    reports = {t: read_stream(path, SIGNAL_CHUNK, t) for t in topics}
    for topic, r in reports.items():
        if r.rate_changes:
            index, old, new = r.rate_changes[0]
            raise BagError(
                f'{path}: {topic} changes its sample rate from {old:g} to {new:g} Hz at sample '
                f'{index}: a measured recording has one rate'
            )
    rates = {t: r.segments[0].sample_rate for t, r in reports.items()}
    if len(set(rates.values())) > 1:
        listing = ', '.join(f'{t} {f:g} Hz' for t, f in rates.items())
        raise BagError(f'{path}: the measured streams differ in sample rate ({listing})')
    fs = next(iter(rates.values()))
    first = min(r.segments[0].first_sample_index for r in reports.values())
    end = max(r.segments[-1].end_sample_index for r in reports.values())
    first_seg = min((r.segments[0] for r in reports.values()), key=lambda s: s.first_sample_index)
    signals, flags = {}, []
    for topic, r in reports.items():
        x = np.full(end - first, np.nan)
        have = np.zeros(end - first, dtype=bool)
        for seg in r.segments:
            a = seg.first_sample_index - first
            x[a : a + seg.n_samples] = seg.signals['samples']
            have[a : a + seg.n_samples] = True
        name = topic[len(prefix) - len(MEASURED_PREFIX) :]
        signals[name] = x
        flags += _gap_spans(have, first, name, fs)
    flags += _stored_spans(info.custom_data, path)
    return MeasuredRecording(
        path,
        float(fs),
        int(first_seg.start_ns),
        int(first),
        signals,
        _descriptions(info.custom_data, path, namespace, list(signals)),
        tuple(sorted(flags, key=lambda f: (f.start, f.stop, f.reason))),
    )


def _gap_spans(have: np.ndarray, first: int, topic: str, fs: float) -> list[FlaggedSpan]:
    """One ``stream_gap`` span per run of missing samples (grid indices from `first`)."""
    edges = np.flatnonzero(np.diff(np.r_[1, have.astype(np.int8), 1]))
    out = []
    for a, b in zip(edges[::2].tolist(), edges[1::2].tolist()):
        out.append(
            FlaggedSpan(
                first + a,
                first + b,
                STREAM_GAP,
                topic.removeprefix(MEASURED_PREFIX),
                f'{b - a} samples ({(b - a) / fs:.3f} s) missing from {topic} in the bag: NaN',
            )
        )
    return out


def _stored_spans(custom: Mapping[str, str], path: Path) -> list[FlaggedSpan]:
    text = custom.get(FLAGGED_SPANS_KEY)
    if not text:
        return []
    return spans_from_json(text, f'{path}: custom_data {FLAGGED_SPANS_KEY}')


def _descriptions(
    custom: Mapping[str, str], path: Path, namespace: str, topics: list[str]
) -> dict[str, dict[str, Any]]:
    """The stored descriptions of `topics` (without namespace); a topic not described gets
    the defaults (signal from its name, no unit known)."""
    where = f'{path}: custom_data {MEASURED_KEY}'
    text = custom.get(MEASURED_KEY)
    stored: Any = {}
    if text:
        try:
            stored = json.loads(text)
        except ValueError as exc:
            raise BagError(f'{where} is not JSON: {exc}') from exc
        if not isinstance(stored, dict) or not all(isinstance(v, dict) for v in stored.values()):
            raise BagError(f'{where} is not a JSON object of topic descriptions')
    out = {}
    for topic in topics:
        item = stored.get(_full(namespace, topic), {})
        signal = topic.removeprefix(MEASURED_PREFIX)
        out[topic] = {**INFO_FIELDS, 'signal': signal, 'unit': '', **item}
    return out
