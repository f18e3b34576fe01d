"""Crash-safe rosbag2 MCAP recording, and repair of a bag left by a killed recorder. No ROS.

:class:`RecordingWriter` writes a rosbag2 bag directory (``metadata.yaml`` + one ``.mcap``)
that rosbag2, rosbags' ``AnyReader``, :func:`bcg_msgs_py.read_messages` and ``mcap`` +
``mcap-ros2-support`` read: zstd-compressed chunks, every channel with its ``ros2msg`` schema
(``pkg/msg/Type``, all dependencies, from :func:`bcg_msgs_py.typestore`), ``cdr`` message
encoding, rosbag2's channel metadata (``offered_qos_profiles``, ``topic_type_hash``) and a
``rosbag2`` metadata record, and ``metadata.yaml`` in rosbag2 format version 9 exactly as
``rosbags``' ``Writer`` writes it.

Durability (what survives ``kill -9``)
--------------------------------------
The MCAP is written with the ``mcap`` library's ``Writer`` with its own chunk-size trigger
disabled; this class decides when a chunk ends:

* a chunk is closed once its oldest message has waited ``flush_interval_s`` (default 0.5 s)
  of *wall* (monotonic) time, or once it holds ``chunk_bytes`` (default 1 MiB) of messages.
  The check runs on every :meth:`~RecordingWriter.write` and on
  :meth:`~RecordingWriter.maybe_flush`, which a caller with quiet topics must call
  periodically (the recorder node does so on a steady timer of ``flush_interval_s / 2``);
* closing a chunk writes the compressed chunk record and its message indexes, flushes
  Python's buffer to the OS and ``fsync`` s the file, so every completed chunk is on disk
  (it survives a killed process, and with ``fsync`` a power cut too);
* ``metadata.yaml`` is written when the bag is opened and whenever a topic is added (so the
  directory is a recognisable bag that names its topics from the start), and rewritten with
  the final counts on :meth:`~RecordingWriter.close`, which also writes the MCAP summary and
  footer.

A killed writer therefore loses only the messages of the open chunk, i.e. those received in
the last ``flush_interval_s`` + polling period (≤ 0.75 s with the node's defaults), plus
whatever the OS had not yet handed to the process. The file it leaves has no summary or
footer, which normal readers refuse: :func:`repair_bag` reads it record by record (a
non-seeking scan that stops cleanly at the first incomplete or corrupt record, every chunk
CRC-checked) and writes a complete bag with a correct ``metadata.yaml``.

Command line (wired into ``bcg`` as ``bcg bag repair``): :func:`repair_main`.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import struct
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap import __version__ as _mcap_version
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos  # rosbags' own v9 QoS format
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from bcg_msgs_py.bag import BagError, incomplete_marker
from bcg_msgs_py.output import StagedOutput, check_output, fsync_dir
from bcg_msgs_py.typestore import typestore
from bcg_nodes.core.errors import ParameterError

__all__ = [
    'DEFAULT_CHUNK_BYTES',
    'DEFAULT_FLUSH_INTERVAL_S',
    'RecordingWriter',
    'RepairReport',
    'repair_bag',
    'repair_main',
]

DEFAULT_FLUSH_INTERVAL_S = 0.5
"""Default longest time (s, wall) a received message waits in memory before it is on disk."""
DEFAULT_CHUNK_BYTES = 1 << 20
"""Default size bound (bytes of uncompressed message records) at which a chunk is closed."""

_MAGIC = b'\x89MCAP0\r\n'
_PROFILE = 'ros2'
_LIBRARY = f'limb-bcg recorder (mcap-python {_mcap_version})'
_META = 'metadata.yaml'
_NO_AUTO_CHUNK = 1 << 62  # the mcap Writer's own size trigger, disabled: we close chunks
_RECORD_OVERHEAD = 9 + 22  # opcode + length + message header, per message in a chunk


def _yaml() -> YAML:
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False  # the settings rosbags' Writer uses
    return yaml


def _dump_yaml(data: Any) -> str:
    out = io.StringIO()
    _yaml().dump(data, out)
    return out.getvalue()


def _atomic_write(path: Path, text: str, *, sync: bool = True) -> None:
    """Write a file via a temporary and a rename, so a reader never sees half of it."""
    tmp = path.with_name(path.name + '.tmp')
    with tmp.open('w', encoding='utf8') as f:
        f.write(text)
        if sync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)
    if sync:
        fsync_dir(path.parent)


@dataclass
class _Topic:
    """One topic of a bag, as metadata.yaml and the MCAP channel describe it."""

    name: str
    msgtype: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    count: int = 0


def _qos_text(profiles: list[dict[str, Any]]) -> str:
    """The ``offered_qos_profiles`` MCAP channel metadata value, as rosbags writes it."""
    return _dump_yaml(profiles).strip()


def _bag_metadata(
    file_name: str,
    topics: Sequence[_Topic],
    start_ns: int,
    end_ns: int,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (format version 9)."""
    count = sum(t.count for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.msgtype,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': t.offered_qos_profiles,
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.count,
            }
            for t in topics
        ],
        'compression_format': '',  # chunk ("storage") compression is inside the MCAP
        'compression_mode': '',
        'files': [
            {
                'path': file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': count,
            }
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy',
    }


def _write_metadata(bag_dir: Path, info: Mapping[str, Any]) -> None:
    _atomic_write(bag_dir / _META, _dump_yaml({'rosbag2_bagfile_information': dict(info)}))


def _finish_mcap(writer: Writer, info: Mapping[str, Any]) -> None:
    """Write rosbag2's ``rosbag2`` metadata record, the summary and the footer."""
    writer.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(dict(info)).strip()})
    writer.finish()


def _new_mcap_writer(stream: io.BufferedWriter) -> Writer:
    writer = Writer(stream, chunk_size=_NO_AUTO_CHUNK, compression=CompressionType.ZSTD)
    writer.start(profile=_PROFILE, library=_LIBRARY)
    return writer


_RECORDING = incomplete_marker(
    'it is being recorded, or its recorder was stopped before closing it (bcg bag repair '
    'recovers what reached the disk)'
)
"""The marker of a bag while it is recorded (``metadata.yaml``), replaced on close."""


class RecordingWriter:
    """Write a rosbag2 MCAP bag so that a killed process loses at most its last chunk.

    Parameters
    ----------
    path : str or Path
        The bag directory to create; the MCAP inside is ``<name>.mcap``.
    flush_interval_s : float
        Longest wall time (s, > 0) a message stays in memory before its chunk is written,
        flushed and fsync'ed. Smaller is safer and compresses less well.
    chunk_bytes : int
        A chunk is also closed when its messages reach this many bytes (> 0).
    overwrite : bool
        Replace an existing bag at ``path`` (only a bag: :mod:`bcg_msgs_py.output`, the rule
        of every writer). A new bag is written in place, marked incomplete in its
        ``metadata.yaml`` until :meth:`close` (a killed recorder's bag says so, and
        ``bcg bag repair`` recovers it there); a bag that replaces an old one is written at a
        hidden sibling and put in place by :meth:`close`, so the old one stays until then.
    fsync : bool
        ``fsync`` the file on every chunk (durable across power loss, not only process
        death). Without it a closed chunk is still handed to the OS at once.
    store : Typestore, optional
        The type store whose ``ros2msg`` definitions are embedded; default
        :func:`bcg_msgs_py.typestore` (ROS 2 Jazzy + bcg_msgs).

    Raises
    ------
    BagError
        ``path`` exists (without ``overwrite``), is not a bag, or cannot be created.
    ValueError
        ``flush_interval_s`` or ``chunk_bytes`` is not positive.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        overwrite: bool = False,
        fsync: bool = True,
        store: Typestore | None = None,
    ) -> None:
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        if not isinstance(chunk_bytes, int) or chunk_bytes <= 0:
            raise ParameterError(f'chunk_bytes must be an integer > 0, got {chunk_bytes!r}')
        self.chunk_bytes = chunk_bytes
        self._fsync = fsync
        self._store = store if store is not None else typestore()
        self._stage: StagedOutput | None = None
        self._custom: dict[str, str] = dict(_RECORDING)
        try:
            if check_output(self.path, overwrite=overwrite):
                self._stage = StagedOutput(self.path, overwrite=overwrite)
                self._stage.path.mkdir()
            else:
                self.path.mkdir(parents=True, exist_ok=True)  # new, or an empty directory
        except OSError as exc:
            raise BagError(f'cannot create bag directory {self.path}: {exc.strerror}') from exc
        self._dir = self._stage.path if self._stage is not None else self.path
        self.mcap_path = self._dir / f'{self.path.name}.mcap'
        self._file = self.mcap_path.open('xb')
        self._writer = _new_mcap_writer(self._file)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns = 2**63 - 1
        self._end_ns = 0
        self._pending_bytes = 0
        self._pending_since: float | None = None
        self.bytes_written = 0
        """Payload (CDR) bytes of all messages written so far."""
        self.chunks_written = 0
        """Chunks closed (and flushed to disk) so far."""
        self.closed = False
        self._sync()
        self._write_metadata()

    # -- public ---------------------------------------------------------------------------

    @property
    def flush_interval_s(self) -> float:
        """Longest wall time (s) a message waits in memory before it is on disk."""
        return self._flush_interval_s

    @flush_interval_s.setter
    def flush_interval_s(self, value: float) -> None:
        if not isinstance(value, (int, float)) or not value > 0 or value == float('inf'):
            raise ParameterError(f'flush_interval_s must be a finite number > 0 (s), got {value!r}')
        self._flush_interval_s = float(value)

    @property
    def replaces_old(self) -> bool:
        """Whether this bag is to replace an old one (written aside until :meth:`close`)."""
        return self._stage is not None

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every topic added."""
        return {name: t.msgtype for name, t in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Topic name -> number of messages written."""
        return {name: t.count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written in all."""
        return sum(t.count for t in self._topics.values())

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Declare a topic (name, ``'pkg/msg/Type'``, publishers' QoS) before writing to it.

        Adding a topic again with the same type does nothing.

        Raises
        ------
        BagError
            The type is not in the type store, or the topic was added with another type.
        """
        self._check_open()
        if topic in self._topics:
            if self._topics[topic].msgtype != msgtype:
                raise BagError(
                    f'topic {topic} was added as {self._topics[topic].msgtype}, '
                    f'not {msgtype}; one topic holds one type'
                )
            return
        if msgtype not in self._store.types:
            raise BagError(
                f'unknown message type {msgtype!r} for topic {topic}: its '
                'definition is not in the type store, so the bag could not '
                'describe it'
            )
        if msgtype not in self._schemas:
            text, _ = self._store.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._writer.register_schema(msgtype, 'ros2msg', text.encode())
        info = _Topic(
            topic, msgtype, 'cdr', dump_qos_v9(list(offered_qos)), self._store.hash_rihs01(msgtype)
        )
        self._channels[topic] = self._writer.register_channel(
            topic,
            'cdr',
            self._schemas[msgtype],
            {
                'offered_qos_profiles': _qos_text(info.offered_qos_profiles),
                'topic_type_hash': info.type_description_hash,
            },
        )
        self._topics[topic] = info
        self._write_metadata()

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Write one message: CDR bytes (e.g. from a raw subscription) at a log time (ns).

        Raises
        ------
        BagError
            The topic was not added, or the writer is closed.
        """
        self._check_open()
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f'topic {topic} was not added: call add_topic() first')
        log_time_ns = int(log_time_ns)
        self._writer.add_message(channel, log_time_ns, bytes(data), log_time_ns)
        self._topics[topic].count += 1
        self._start_ns = min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        self.bytes_written += len(data)
        self._pending_bytes += len(data) + _RECORD_OVERHEAD
        if self._pending_since is None:
            self._pending_since = time.monotonic()
        self.maybe_flush()

    def maybe_flush(self) -> bool:
        """Close the open chunk if its oldest message is ``flush_interval_s`` old or it is full.

        Call this periodically when messages may stop arriving. Returns True if it flushed.
        """
        if self.closed or self._pending_since is None:
            return False
        if (
            self._pending_bytes >= self.chunk_bytes
            or time.monotonic() - self._pending_since >= self._flush_interval_s
        ):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk now and put everything written so far on disk."""
        self._check_open()
        if self._pending_since is not None:
            self.chunks_written += 1
        self._writer.flush()
        self._sync()
        self._pending_bytes = 0
        self._pending_since = None

    def mark_incomplete(self, reason: str) -> None:
        """Say in the bag that it holds part of its record only (e.g. the run that fed it was
        stopped early): :meth:`close` then writes ``limb_bcg.complete: false`` and ``reason``
        (one line), which every reader reports. A bag that was to replace an old one is
        discarded instead, and the old one kept (an old bag is replaced by a whole one only)."""
        self._custom = incomplete_marker(reason)

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and footer, and the final metadata.yaml.

        The bag is complete after this (unless :meth:`mark_incomplete`). Closing twice does
        nothing. If it fails (e.g. the disk is full), a bag that was to replace an old one is
        discarded and the old one kept; a new one stays marked incomplete.
        """
        if self.closed:
            return
        if self._custom == _RECORDING:
            self._custom = {}
        try:
            self.flush()
            _finish_mcap(self._writer, self._info())
            self._sync()
            self._file.close()
            self.closed = True
            self._write_metadata()
        except BaseException:
            self.closed = True
            self._file.close()
            if self._stage is not None:
                self._stage.abort()
            raise
        if self._stage is not None:
            if self._custom:
                self._stage.abort()  # incomplete: the old bag stays
            else:
                self._stage.commit()
                self.mcap_path = self.path / self.mcap_path.name

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f'bag {self.path} is closed; open a new RecordingWriter to write')

    def _sync(self) -> None:
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

    def _info(self) -> dict[str, Any]:
        return _bag_metadata(
            self.mcap_path.name,
            list(self._topics.values()),
            self._start_ns,
            self._end_ns,
            self._custom,
        )

    def _write_metadata(self) -> None:
        _write_metadata(self._dir, self._info())


# -- repair -------------------------------------------------------------------------------


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` found and wrote.

    Attributes
    ----------
    source : Path
        The MCAP file that was read.
    output : Path
        The bag directory (or, for a bare ``.mcap`` repaired in place, the file) written.
    counts : dict of str to int
        Messages recovered per topic (topics with a channel but no message count 0).
    complete : bool
        The source already had its data-end record and footer: nothing was lost.
    stopped : str
        Why reading stopped, e.g. ``'footer'`` or ``'incomplete record at byte 123456'``.
    dropped_bytes : int
        Bytes after the last complete record, not recovered.
    original : Path or None
        Where the original MCAP was kept (``<name>.mcap.orig``) by an in-place repair that
        rewrote it.
    rewrote_mcap, rewrote_metadata : bool
        Which files were written.
    start_ns, end_ns : int
        First and last log time recovered (ns; 0 when nothing was recovered).
    """

    source: Path
    output: Path
    counts: dict[str, int]
    complete: bool
    stopped: str
    dropped_bytes: int
    original: Path | None
    rewrote_mcap: bool
    rewrote_metadata: bool
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        """Messages recovered in all."""
        return sum(self.counts.values())


@dataclass
class _Scan:
    topics: dict[int, _Topic] = field(default_factory=dict)  # by source channel id
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    complete: bool = False
    stopped: str = ''
    good_end: int = 0
    size: int = 0


def _locate(path: Path) -> tuple[Path, Path | None]:
    """The MCAP file of a bag, and its bag directory (None for a bare file)."""
    if not path.exists():
        raise BagError(f'{path}: no such bag (neither a bag directory nor an .mcap file)')
    if path.is_file():
        return path, None
    candidates: list[Path] = []
    meta = path / _META
    if meta.is_file():
        try:
            info = _yaml().load(meta.read_text())['rosbag2_bagfile_information']
            if info.get('storage_identifier', 'mcap') != 'mcap':
                raise BagError(
                    f'{path} is a {info["storage_identifier"]} bag; only MCAP bags can be repaired'
                )
            candidates = [path / Path(p).name for p in info['relative_file_paths']]
        except BagError:
            raise
        except Exception:  # unreadable metadata: fall back to the directory listing
            candidates = []
    candidates = [c for c in candidates if c.is_file()] or sorted(path.glob('*.mcap'))
    if len(candidates) != 1:
        found = ', '.join(c.name for c in candidates) or 'none'
        raise BagError(
            f'{path} is not a repairable bag: it must hold exactly one .mcap file (found {found})'
        )
    return candidates[0], path


def _topic_from_channel(channel: Channel, schema: Schema | None, store: Typestore) -> _Topic:
    msgtype = schema.name if schema is not None else ''
    meta = channel.metadata
    try:
        qos = dump_qos_v9(parse_qos(meta.get('offered_qos_profiles', '')))
    except Exception:  # a foreign writer's unparsable QoS: rosbag2 treats it as none offered
        qos = []
    digest = meta.get('topic_type_hash', '')
    if not digest and msgtype in store.types:
        digest = store.hash_rihs01(msgtype)
    return _Topic(channel.topic, msgtype, channel.message_encoding or 'cdr', qos, digest)


def _scan(source: Path, writer: Writer | None, store: Typestore) -> _Scan:
    """Read ``source`` record by record, copying what is complete to ``writer``."""
    scan = _Scan(size=source.stat().st_size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out_schema: dict[int, int] = {}
    out_channel: dict[int, int] = {}

    def on_schema(schema: Schema) -> None:
        schemas.setdefault(schema.id, schema)

    def on_channel(channel: Channel) -> None:
        if channel.id in channels:
            return
        channels[channel.id] = channel
        schema = schemas.get(channel.schema_id)
        scan.topics[channel.id] = _topic_from_channel(channel, schema, store)
        if writer is None:
            return
        sid = 0
        if schema is not None:
            if schema.id not in out_schema:
                out_schema[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            sid = out_schema[schema.id]
        out_channel[channel.id] = writer.register_channel(
            channel.topic, channel.message_encoding, sid, dict(channel.metadata)
        )

    def on_message(msg: Message) -> None:
        topic = scan.topics.get(msg.channel_id)
        if topic is None:
            raise BagError(f'message on undeclared channel {msg.channel_id}')
        topic.count += 1
        scan.start_ns = min(scan.start_ns, msg.log_time)
        scan.end_ns = max(scan.end_ns, msg.log_time)
        if writer is not None:
            writer.add_message(
                out_channel[msg.channel_id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )

    with source.open('rb') as f:
        magic = f.read(8)
        if magic != _MAGIC:
            raise BagError(f'{source} is not an MCAP file (it starts with {magic!r})')
        scan.good_end = 8
        while True:
            pos = f.tell()
            head = f.read(9)
            if not head:
                scan.stopped = f'end of file at byte {pos} without a footer'
                break
            if len(head) < 9:
                scan.stopped = f'incomplete record header at byte {pos}'
                break
            opcode, length = struct.unpack('<BQ', head)
            if length > scan.size - pos - 9:
                scan.stopped = f'incomplete record at byte {pos}'
                break
            body = f.read(length)
            try:
                stream = ReadDataStream(io.BytesIO(body))
                if opcode == Opcode.HEADER:
                    pass
                elif opcode == Opcode.SCHEMA:
                    on_schema(Schema.read(stream))
                elif opcode == Opcode.CHANNEL:
                    on_channel(Channel.read(stream))
                elif opcode == Opcode.MESSAGE:
                    on_message(Message.read(stream, length))
                elif opcode == Opcode.CHUNK:
                    # CRC-checked and decoded whole before any of it is copied
                    records = breakup_chunk(Chunk.read(stream), validate_crc=True)
                    for record in records:
                        if isinstance(record, Schema):
                            on_schema(record)
                        elif isinstance(record, Channel):
                            on_channel(record)
                        elif isinstance(record, Message):
                            on_message(record)
                elif opcode == Opcode.METADATA:
                    meta = Metadata.read(stream)
                    if writer is not None and meta.name != 'rosbag2':  # rewritten at the end
                        writer.add_metadata(meta.name, meta.metadata)
                elif opcode == Opcode.ATTACHMENT:
                    att = Attachment.read(stream)
                    if writer is not None:
                        writer.add_attachment(
                            att.create_time, att.log_time, att.name, att.media_type, att.data
                        )
                elif opcode == Opcode.DATA_END:
                    scan.good_end = pos + 9 + length
                    f.seek(-8, os.SEEK_END)
                    scan.complete = f.read(8) == _MAGIC and scan.size >= pos + 9 + length + 8
                    scan.stopped = 'footer' if scan.complete else 'data end without a footer'
                    break
                # indexes, statistics and summary records are rebuilt by the writer
            except Exception as exc:  # a corrupt record: keep everything before it
                scan.stopped = f'corrupt {_opcode_name(opcode)} record at byte {pos} ({exc})'
                break
            scan.good_end = pos + 9 + length
    return scan


def _ends_with_footer(source: Path) -> bool:
    """A quick look: does the file end with a footer record and the closing magic?"""
    with source.open('rb') as f:
        f.seek(0, os.SEEK_END)
        if f.tell() < 8 + 37:
            return False
        f.seek(-37, os.SEEK_END)
        tail = f.read(37)
    return tail[:9] == struct.pack('<BQ', Opcode.FOOTER, 20) and tail[-8:] == _MAGIC


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f'opcode 0x{opcode:02x}'


def _read_custom_data(bag_dir: Path | None) -> dict[str, str] | None:
    if bag_dir is None or not (bag_dir / _META).is_file():
        return None
    try:
        info = _yaml().load((bag_dir / _META).read_text())['rosbag2_bagfile_information']
        custom = info.get('custom_data')
        return dict(custom) if isinstance(custom, dict) else None
    except Exception:
        return None


def _metadata_matches(bag_dir: Path, info: Mapping[str, Any]) -> bool:
    try:
        old = _yaml().load((bag_dir / _META).read_text())['rosbag2_bagfile_information']
        return (
            old['message_count'] == info['message_count']
            and [x['message_count'] for x in old['topics_with_message_count']]
            == [x['message_count'] for x in info['topics_with_message_count']]
            and [x['topic_metadata']['name'] for x in old['topics_with_message_count']]
            == [x['topic_metadata']['name'] for x in info['topics_with_message_count']]
            and list(old['relative_file_paths']) == list(info['relative_file_paths'])
        )
    except Exception:
        return False


def repair_bag(
    path: str | Path, output: str | Path | None = None, *, overwrite: bool = False
) -> RepairReport:
    """Make a complete bag of one whose writer was killed (truncated MCAP, stale metadata).

    Every complete record is recovered, up to the first incomplete or corrupt one (a chunk
    is recovered whole or not at all). Schemas, channels (with their QoS metadata), messages
    (log and publish times, sequence), attachments and metadata records are copied; indexes,
    statistics, summary, footer and ``metadata.yaml`` are written anew.

    Parameters
    ----------
    path : str or Path
        A bag directory (one ``.mcap`` inside) or a bare ``.mcap`` file.
    output : str or Path, optional
        Write the repaired bag to this directory and leave ``path`` untouched (by the
        output rule of :mod:`bcg_msgs_py.output`: never the input nor inside it; written at
        a hidden sibling and put in place when complete). Without it the bag is repaired in
        place: the new MCAP is written to a temporary file and renamed over the old one,
        which is kept as ``<name>.mcap.orig``; a bag that is already complete keeps its MCAP
        and only gets its ``metadata.yaml`` rewritten if that disagrees with the MCAP.
    overwrite : bool
        With ``output``: replace an existing bag there (``--overwrite``); else it is refused.

    Never run it on a bag that is still being recorded.

    Raises
    ------
    BagError
        ``path`` is not an MCAP bag, ``output`` is refused by the output rule (it exists and
        ``overwrite`` is false, it is or is inside the input, it is not a bag), or a previous
        in-place repair left a ``.mcap.orig`` (move it away to repair again).
    """
    store = typestore()
    source, bag_dir = _locate(Path(path))
    custom = _read_custom_data(bag_dir)
    stage = None
    if output is not None:
        out_dir = Path(output)
        stage = StagedOutput(out_dir, overwrite=overwrite, inputs=[path])
        stage.path.mkdir()
        target = stage.path / f'{out_dir.name}.mcap'
        tmp = target
    else:
        out_dir = bag_dir
        target = source
        tmp = source.with_name(source.name + '.repair-tmp')
        if _ends_with_footer(source):
            scan = _scan(source, None, store)
            if scan.complete:
                return _finish_complete(source, bag_dir, scan, custom)
        orig = source.with_name(source.name + '.orig')
        if orig.exists():
            raise BagError(
                f'{orig} exists: this bag was repaired before. Move {orig.name} '
                'away to repair it again'
            )
        tmp.unlink(missing_ok=True)  # a previous repair that was itself interrupted
    try:
        with tmp.open('xb') as f:
            writer = _new_mcap_writer(f)
            scan = _scan(source, writer, store)
            topics = list(scan.topics.values())
            if not scan.complete:  # what the writer did not finish is lost: say so in the bag
                custom = {
                    **(custom or {}),
                    **incomplete_marker(
                        f'recovered by bcg bag repair from a bag its writer did not close '
                        f'({scan.stopped}); what it was writing after that is lost'
                    ),
                }
            info = _bag_metadata(target.name, topics, scan.start_ns, scan.end_ns, custom)
            _finish_mcap(writer, info)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        if stage is None:
            tmp.unlink(missing_ok=True)
        else:
            stage.abort()
        raise
    original = None
    if output is None:
        original = source.with_name(source.name + '.orig')
        try:
            os.link(source, original)
        except OSError:
            shutil.copy2(source, original)
        os.replace(tmp, target)
        fsync_dir(target.parent)
    if stage is not None:
        try:
            _write_metadata(stage.path, info)
            stage.commit()
        except BaseException:
            stage.abort()
            raise
    elif out_dir is not None:
        _write_metadata(out_dir, info)
    return RepairReport(
        source=source,
        output=out_dir if out_dir is not None else target,
        counts={t.name: t.count for t in topics},
        complete=scan.complete,
        stopped=scan.stopped,
        dropped_bytes=scan.size - scan.good_end,
        original=original,
        rewrote_mcap=True,
        rewrote_metadata=out_dir is not None,
        start_ns=scan.start_ns if scan.end_ns else 0,
        end_ns=scan.end_ns,
    )


def _finish_complete(
    source: Path, bag_dir: Path | None, scan: _Scan, custom: dict[str, str] | None
) -> RepairReport:
    topics = list(scan.topics.values())
    info = _bag_metadata(source.name, topics, scan.start_ns, scan.end_ns, custom)
    rewrite = bag_dir is not None and not _metadata_matches(bag_dir, info)
    if rewrite:
        _write_metadata(bag_dir, info)
    return RepairReport(
        source=source,
        output=bag_dir if bag_dir is not None else source,
        counts={t.name: t.count for t in topics},
        complete=True,
        stopped=scan.stopped,
        dropped_bytes=0,
        original=None,
        rewrote_mcap=False,
        rewrote_metadata=rewrite,
        start_ns=scan.start_ns if scan.end_ns else 0,
        end_ns=scan.end_ns,
    )


def repair_main(argv: Sequence[str] | None = None) -> int:
    """``bcg bag repair BAG [--out OUT [--overwrite]]``: repair a bag and print what was
    recovered.

    Exit codes: 0 repaired (or already complete); 1 not a repairable bag, or ``--out``
    refused by the output rule (one line on stderr says why); 2 wrong usage.
    """
    parser = argparse.ArgumentParser(
        prog='bcg bag repair',
        description='Recover the messages of a bag whose recorder was killed (truncated '
        'MCAP) into a complete bag, in place (the original is kept as '
        '.mcap.orig) or in a new directory.',
    )
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument(
        '--out', help='write the repaired bag to this directory instead of repairing in place'
    )
    parser.add_argument(
        '--overwrite',
        action='store_true',
        help='replace an existing bag at --out (never the input; the new one is swapped in '
        'only once complete)',
    )
    args = parser.parse_args(argv)
    if args.overwrite and args.out is None:
        parser.error('--overwrite goes with --out (an in-place repair keeps the original)')
    try:
        report = repair_bag(args.bag, args.out, overwrite=args.overwrite)
    except (BagError, OSError) as exc:
        print(f'bcg bag repair: {exc}', file=sys.stderr)
        return 1
    if not report.rewrote_mcap:
        what = f'already complete ({report.message_count} messages); metadata.yaml ' + (
            'rewritten' if report.rewrote_metadata else 'already right'
        )
    elif report.complete:
        what = f'copied {report.message_count} messages (the source was complete)'
    else:
        what = (
            f'recovered {report.message_count} messages; dropped {report.dropped_bytes} '
            f'bytes after the last complete record ({report.stopped})'
        )
    print(f'{report.output}: {what}')
    width = max((len(t) for t in report.counts), default=0)
    for topic, count in sorted(report.counts.items()):
        print(f'  {topic:<{width}}  {count}')
    if report.original is not None:
        print(f'original kept as {report.original}')
    return 0


if __name__ == '__main__':
    sys.exit(repair_main())
