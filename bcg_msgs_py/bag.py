"""rosbag2-compatible MCAP bags of bcg_msgs (and any Jazzy) messages, with no ROS runtime.

A bag is a directory holding ``metadata.yaml`` and one ``.mcap`` file, as ``ros2 bag record
-s mcap`` writes it; chunks are zstd-compressed inside the MCAP (rosbag2's "storage"
compression: per-message compression makes bags rosbag2 rejects). Every channel embeds its
``ros2msg`` schema with all dependencies, so ``mcap`` + ``mcap-ros2-support``, Foxglove and
rosbag2 decode it with nothing of this project installed.

Reading accepts such a directory or a bare ``.mcap`` file (through ``rosbags``'
:class:`~rosbags.highlevel.AnyReader`); anything else fails with :class:`BagError`, whose
message says what was wrong.

Note on durability: the writer keeps the current chunk (1 MiB) in memory and writes the MCAP
summary and ``metadata.yaml`` on :meth:`BagWriter.close`. A process killed before that leaves
a bag the normal reader refuses; the recorder node (not this module) deals with that.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError

from bcg_msgs_py.errors import BagError
from bcg_msgs_py.output import StagedOutput
from bcg_msgs_py.typestore import typestore
from bcg_nodes.core.files import regular_file

__all__ = [
    'BagError',
    'BagInfo',
    'BagMessage',
    'BagWriter',
    'TopicInfo',
    'COMPLETE_KEY',
    'INCOMPLETE_REASON_KEY',
    'bag_info',
    'incomplete_marker',
    'incomplete_reason',
    'read_messages',
    'read_raw',
]


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag.

    Attributes
    ----------
    topic : str
    msgtype : str
        e.g. ``'bcg_msgs/msg/PressureChunk'``.
    log_time_ns : int
        Bag (receive / log) time, integer nanoseconds.
    msg : object
        The deserialized rosbags dataclass.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


@dataclass(frozen=True)
class TopicInfo:
    """A topic held in a bag: name, type, number of messages and serialization format."""

    topic: str
    msgtype: str
    count: int
    serialization_format: str = 'cdr'


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds.

    Attributes
    ----------
    path : Path
    topics : tuple of TopicInfo
        Sorted by topic name.
    message_count : int
    start_ns, end_ns : int
        First and last log time, integer nanoseconds (0 for an empty bag).
    incomplete : str
        Empty for a whole bag, else why it is not (see below).
    files : tuple of (Path, int)
        The storage files (the ``.mcap``) and their sizes in bytes.
    storage_id : str
        ``'mcap'`` (the only storage read here).
    custom_data : mapping of str to str
        rosbag2 ``custom_data`` (``metadata.yaml``, or a bare ``.mcap``'s metadata record).
    """

    path: Path
    topics: tuple[TopicInfo, ...]
    message_count: int
    start_ns: int
    end_ns: int
    incomplete: str = ''
    """Why the bag holds only part of its record (its writer was interrupted or stopped
    early: the ``limb_bcg.complete`` marker, :func:`incomplete_reason`); empty if whole."""
    files: tuple[tuple[Path, int], ...] = ()
    storage_id: str = 'mcap'
    custom_data: Mapping[str, str] = field(default_factory=dict)

    @property
    def size_bytes(self) -> int:
        """Bytes of the storage files."""
        return sum(size for _, size in self.files)

    @property
    def duration_s(self) -> float:
        """Seconds from the first to the last message."""
        return (self.end_ns - self.start_ns) / 1e9


class BagWriter:
    """Write a rosbag2 MCAP bag directory.

    >>> with BagWriter('out/demo') as bag:                          # doctest: +SKIP
    ...     bag.write('/bp', make_chunk(PRESSURE_CHUNK, ...), log_time_ns=0)

    Parameters
    ----------
    path : str or Path
        The bag directory to create. It must not exist unless ``overwrite`` is true.
    overwrite : bool
        Replace an existing bag directory at ``path`` (only a bag: see
        :mod:`bcg_msgs_py.output`, the rule every writer follows).
    inputs : iterable of str or Path
        What the bag is made from: ``path`` must not be, hold or be inside any of them.

    The bag is written at a hidden sibling of ``path`` and put in place by :meth:`close`;
    :meth:`abort` (or an exception inside a ``with`` block) discards it and leaves ``path``
    as it was.

    Messages are given as rosbags dataclasses (serialized here) or as CDR ``bytes`` already
    serialized (e.g. from a raw rclpy subscription), in non-decreasing or any log-time order.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        overwrite: bool = False,
        inputs: Iterable[str | Path] = (),
    ) -> None:
        self.path = Path(path)
        self._stage = StagedOutput(self.path, overwrite=overwrite, inputs=inputs)
        self._store = typestore()
        self._writer = Writer(self._stage.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except BaseException:
            self._stage.abort()
            raise
        self._connections: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic and its type (``'pkg/msg/Name'``) before writing to it."""
        if topic in self._connections:
            if self._types[topic] != msgtype:
                raise BagError(f'topic {topic} was added as {self._types[topic]}, not {msgtype}')
            return
        if msgtype not in self._store.types:
            raise BagError(f'unknown message type {msgtype!r} for topic {topic}')
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._store
            )
        except WriterError as exc:
            raise BagError(f'cannot add topic {topic} to {self.path}: {exc}') from exc
        self._types[topic] = msgtype

    def write(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Write one message (rosbags dataclass or CDR bytes) at a log time in nanoseconds.

        The topic is added on first use when ``msg`` is a dataclass; raw bytes need a prior
        :meth:`add_topic`.
        """
        if topic not in self._connections:
            if isinstance(msg, (bytes, bytearray, memoryview)):
                raise BagError(
                    f'topic {topic} has no type yet: call add_topic() before '
                    'writing serialized bytes to it'
                )
            self.add_topic(topic, msg.__msgtype__)
        if not isinstance(msg, (bytes, bytearray, memoryview)):
            if msg.__msgtype__ != self._types[topic]:
                raise BagError(f'topic {topic} holds {self._types[topic]}, got a {msg.__msgtype__}')
            msg = self._store.serialize_cdr(msg, self._types[topic])
        self._writer.write(self._connections[topic], int(log_time_ns), bytes(msg))

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a key/value string in ``metadata.yaml`` (rosbag2 ``custom_data``)."""
        self._writer.set_custom_data(key, value)

    def close(self) -> None:
        """Write the MCAP summary and ``metadata.yaml`` and put the bag in place (replacing
        the old one); the bag is complete after this. If that fails the bag is discarded."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.close()
            self._stage.commit()
        except BaseException:
            self._stage.abort()
            raise

    def abort(self) -> None:
        """Discard the unfinished bag: nothing is left at :attr:`path` but the old bag, if any."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.close()
        except Exception:  # the bag is being discarded: a failure to close it changes nothing
            pass
        finally:
            self._stage.abort()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:  # an error or an interrupt inside the block: no partial bag that looks whole
            self.abort()


COMPLETE_KEY = 'limb_bcg.complete'
"""``custom_data`` key marking a bag that holds only part of its record: ``'false'``."""
INCOMPLETE_REASON_KEY = 'limb_bcg.incomplete_reason'
"""``custom_data`` key saying why a bag marked incomplete is (one line)."""


def incomplete_marker(reason: str) -> dict[str, str]:
    """The ``custom_data`` entries that mark a bag as holding part of its record only."""
    return {COMPLETE_KEY: 'false', INCOMPLETE_REASON_KEY: ' '.join(reason.split())}


def incomplete_reason(path: str | Path) -> str:
    """Why the bag at ``path`` is marked incomplete, or ``''`` when it is whole (unmarked
    bags, e.g. foreign ones, are taken as whole)."""
    reader = _open(path)
    try:
        return _incomplete(path, reader)
    finally:
        reader.close()


def _custom_data(path: str | Path, reader: AnyReader) -> dict[str, str]:
    """rosbag2 ``custom_data`` of an open bag (a bare ``.mcap``: its metadata record)."""
    custom = getattr(reader.readers[0].storage.metadata, 'custom', None) or {}
    if not custom and Path(path).is_file():  # a bare .mcap: its rosbag2 metadata record
        custom = _mcap_custom_data(Path(path))
    return {str(k): str(v) for k, v in custom.items()}


def _incomplete(path: str | Path, reader: AnyReader) -> str:
    custom = _custom_data(path, reader)
    if str(custom.get(COMPLETE_KEY, 'true')).lower() != 'false':
        return ''
    return str(custom.get(INCOMPLETE_REASON_KEY) or 'its writer did not finish it')


def _mcap_custom_data(path: Path) -> dict[str, str]:
    from mcap.reader import make_reader
    from ruamel.yaml import YAML

    try:
        with path.open('rb') as f:
            for record in make_reader(f).iter_metadata():
                if record.name == 'rosbag2':
                    info = YAML(typ='safe').load(record.metadata['serialized_metadata'])
                    return dict(info.get('custom_data') or {})
    except Exception:  # no readable metadata record: nothing marked
        pass
    return {}


class _Rosbag2Path(type(Path())):  # type: ignore[misc]
    """A bag directory's path whose name may end in ``.bag``: rosbags' AnyReader takes any
    path ending in ``.bag`` for a ROS 1 bag file, so a rosbag2 directory named ``x.bag``
    would not open; this path reports no suffix for the ``.bag`` of a directory."""

    @property
    def suffix(self) -> str:
        real = super().suffix
        return '' if real == '.bag' and self.is_dir() else real


def _open(path: str | Path) -> AnyReader:
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (neither a bag directory nor an .mcap file)')
    if not path.is_dir():
        regular_file(path, 'bag')  # a device or FIFO (/dev/zero) has no end: refused
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        raise BagError(f'{path} is a directory without metadata.yaml: not a rosbag2 bag')
    if path.is_file():
        with path.open('rb') as f:
            magic = f.read(8)
        if magic != b'\x89MCAP0\r\n':
            raise BagError(
                f'{path} is not an MCAP file (it starts with {magic[:8]!r}); '
                'give a rosbag2 bag directory or an .mcap file'
            )
    reader = AnyReader([_Rosbag2Path(path)], default_typestore=typestore())
    try:
        reader.open()
    except Exception as exc:  # rosbags raises several error types for unreadable input
        raise BagError(
            f'{path} cannot be read as a bag: {exc}. If a recorder was killed '
            'while writing it, repair it first (bcg bag repair)'
        ) from exc
    try:
        for conn in reader.connections:
            _check_schema(path, conn)
    except BagError:
        reader.close()
        raise
    return reader


def _fields(text: str, msgtype: str) -> list[tuple[str, Any]]:
    """Field names and types of the top-level message of a ros2msg schema text."""
    from rosbags.typesys import get_types_from_msg

    own = text.split('\n' + '=' * 80)[0]
    return list(get_types_from_msg(own, msgtype)[msgtype][1])


def _check_schema(path: Path, conn: Any) -> None:
    """A bag topic that names one of our types must carry our definition of it."""
    from bcg_msgs_py.typestore import MSG_TYPES

    if conn.msgtype not in MSG_TYPES or conn.msgdef is None or not conn.msgdef.data:
        return
    ours = [(name, spec) for name, spec in typestore().fielddefs[conn.msgtype][1]]
    try:
        theirs = _fields(conn.msgdef.data, conn.msgtype)
    except Exception as exc:  # an unparsable schema is as foreign as a different one
        raise BagError(
            f'{path}: topic {conn.topic} declares {conn.msgtype} with a schema that '
            f'does not parse ({exc})'
        ) from exc
    if [n for n, _ in theirs] != [n for n, _ in ours] or [str(t) for _, t in theirs] != [
        str(t) for _, t in ours
    ]:
        raise BagError(
            f'{path}: topic {conn.topic} declares {conn.msgtype} with fields '
            f"{', '.join(n for n, _ in theirs)}, not this project's "
            f'{", ".join(n for n, _ in ours)}: it was written with another '
            'definition of the type and cannot be read as one'
        )


def bag_info(path: str | Path) -> BagInfo:
    """Return the topics, types, counts, formats, time span, files and custom data of a bag."""
    reader = _open(path)
    try:
        counts: dict[tuple[str, str, str], int] = {}
        for conn in reader.connections:
            form = getattr(conn.ext, 'serialization_format', None) or 'cdr'
            key = (conn.topic, conn.msgtype, form)
            counts[key] = counts.get(key, 0) + conn.msgcount
        topics = tuple(TopicInfo(t, m, n, f) for (t, m, f), n in sorted(counts.items()))
        total = sum(counts.values())
        start, end = (
            (reader.start_time, reader.end_time - 1) if total else (0, 0)
        )  # end_time is exclusive
        return BagInfo(
            Path(path),
            topics,
            total,
            start,
            end,
            _incomplete(path, reader),
            _storage_files(Path(path)),
            custom_data=_custom_data(path, reader),
        )
    finally:
        reader.close()


def _storage_files(path: Path) -> tuple[tuple[Path, int], ...]:
    """The ``.mcap`` files of a bag (the file itself for a bare one) and their sizes."""
    if path.is_file():
        return ((path, path.stat().st_size),)
    from ruamel.yaml import YAML

    info = YAML(typ='safe').load((path / 'metadata.yaml').read_text())
    names = (info.get('rosbag2_bagfile_information') or {}).get('relative_file_paths') or []
    files = [path / str(n) for n in names]
    return tuple((f, f.stat().st_size) for f in files if f.is_file())


def _split_namespace(topic: str) -> tuple[str, str]:
    """``'/subject_01/bp/aortic'`` -> ``('/subject_01', '/bp/aortic')``; a topic of one or two
    components has no namespace (``('', '/bp/aortic')``)."""
    parts = topic.strip('/').split('/')
    if len(parts) < 3:
        return '', topic
    return '/' + parts[0], '/' + '/'.join(parts[1:])


def held_listing(held: Iterable[tuple[str, str]]) -> str:
    """What a bag holds, for a one-line message: ``topic (type)``, ``, ``-separated; a topic
    held under three or more namespaces is one entry (``/bp/aortic
    (bcg_msgs/msg/PressureChunk) under 20 namespaces /subject_01 … /subject_20``), so a
    cohort bag's listing stays short."""
    groups: dict[tuple[str, str], list[str]] = {}
    for topic, msgtype in held:
        namespace, rest = _split_namespace(topic)
        groups.setdefault((rest, msgtype), []).append(namespace)
    out = []
    for (rest, kind), spaces in groups.items():
        if len(spaces) >= 3 and all(spaces):
            out.append(f'{rest} ({kind}) under {len(spaces)} namespaces {spaces[0]} … {spaces[-1]}')
        else:
            out.extend(f'{ns}{rest} ({kind})' for ns in spaces)
    return ', '.join(out) or 'no topics'


def _under_namespaces(missing: Sequence[str], held: Sequence[tuple[str, str]]) -> str:
    """`` (it is under namespaces /a, /b: choose one)`` when a missing topic is held only
    under namespaces; else ``''``."""
    spaces = sorted(
        {ns for t, _ in held for ns, rest in [_split_namespace(t)] if ns and rest in missing}
    )
    if not spaces:
        return ''
    shown = ', '.join(spaces) if len(spaces) <= 3 else f'{spaces[0]} … {spaces[-1]}'
    return f' (it is under {len(spaces)} namespaces, {shown}: choose one)'


def read_messages(
    path: str | Path, topics: Sequence[str] | None = None, *, msgtypes: Iterable[str] | None = None
) -> Iterator[BagMessage]:
    """Yield the messages of a bag in log-time order, deserialized to rosbags dataclasses.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory or an ``.mcap`` file.
    topics : sequence of str, optional
        Only these topics; every one must be in the bag.
    msgtypes : iterable of str, optional
        Only topics of these types (e.g. ``[PRESSURE_CHUNK]``); at least one must be in the bag.

    Raises
    ------
    BagError
        The path is not a readable bag, or it lacks the requested topics / types; the message
        lists what the bag holds.
    """
    reader = _open(path)
    try:
        held = sorted({(c.topic, c.msgtype) for c in reader.connections})
        listing = held_listing(held)
        conns = list(reader.connections)
        if topics is not None:
            missing = sorted(set(topics) - {t for t, _ in held})
            if missing:
                raise BagError(
                    f'{path} has no topic {", ".join(missing)}{_under_namespaces(missing, held)}'
                    f'; it holds: {listing}'
                )
            conns = [c for c in conns if c.topic in set(topics)]
        if msgtypes is not None:
            wanted = set(msgtypes)
            conns = [c for c in conns if c.msgtype in wanted]
            if not conns:
                raise BagError(
                    f'{path} has no topic of type {", ".join(sorted(wanted))}; it holds: {listing}'
                )
        for conn, log_time, raw in _guarded(path, reader.messages(connections=conns)):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # a corrupt message: say which, never a bare traceback
                raise BagError(
                    f'{path}: message on {conn.topic} at {log_time} ns does not '
                    f'decode as {conn.msgtype}: {exc}'
                ) from exc
            yield BagMessage(conn.topic, conn.msgtype, log_time, msg)
    finally:
        reader.close()


def read_raw(path: str | Path, topic: str) -> Iterator[tuple[int, bytes]]:
    """Yield ``(log_time_ns, CDR bytes)`` of one topic's messages, lazily, in log-time order.

    For readers that decode the bytes themselves (the playback node); a damaged bag raises
    :class:`BagError` like :func:`read_messages`.
    """
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        for _conn, log_time, raw in _guarded(path, reader.messages(connections=conns)):
            yield log_time, bytes(raw)
    finally:
        reader.close()


def _guarded(path: str | Path, messages: Iterator[Any]) -> Iterator[Any]:
    """A reader's message iterator, with a damaged chunk turned into one clear BagError."""
    count = 0
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except Exception as exc:  # a corrupt chunk: say where, never a bare traceback
            raise BagError(
                f'{path}: cannot read past message {count} ({exc}); the bag is '
                'damaged: bcg bag repair recovers the messages before the '
                'damage'
            ) from exc
        count += 1
        yield item
