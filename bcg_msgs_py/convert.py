"""numpy arrays ⇄ bcg_msgs messages, for rosbags dataclasses and rclpy message classes.

Two message flavours meet here:

* **rosbags dataclasses** (``typestore().types[...]``): what bags are written from and read
  into, with no ROS runtime. Sequence fields hold numpy arrays. This is the neutral form the
  rest of the project builds with :func:`make_chunk` and reads with :func:`chunk_arrays`.
* **rclpy message classes** (``bcg_msgs.msg.*``): what nodes publish. Sequence fields hold
  :class:`array.array`.

:func:`to_rclpy` and :func:`from_rclpy` convert between the two for any type in the
typestore, walking the field definitions parsed from the ``.msg`` files once per type. Numeric
sequences take a fast path (one buffer copy, no per-element Python loop): filling an rclpy
``float64[]`` from ``array.array('d', a.tobytes())`` costs about a microsecond where
assigning a numpy array costs 8-40 µs (docs/dds.md).
"""

from __future__ import annotations

import array
import dataclasses
import functools
import importlib
import math
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from rosbags.interfaces import Nodetype

from bcg_msgs_py.typestore import CHUNK_TYPES, typestore
from bcg_nodes.core.errors import InputError, ParameterError

__all__ = [
    'Chunk',
    'as_mapping',
    'chunk_arrays',
    'chunk_from_cdr',
    'chunk_header',
    'chunk_to_cdr',
    'chunk_signal_names',
    'clock_to_cdr',
    'from_rclpy',
    'make_chunk',
    'make_header',
    'record_to_cdr',
    'stamp_to_ns',
    'to_message',
    'to_rclpy',
]

_NS = 1_000_000_000

# ROS numeric base type -> (array.array typecode, numpy dtype)
_NUMERIC = {
    'float64': ('d', np.float64),
    'float32': ('f', np.float32),
    'int8': ('b', np.int8),
    'uint8': ('B', np.uint8),
    'int16': ('h', np.int16),
    'uint16': ('H', np.uint16),
    'int32': ('i', np.int32),
    'uint32': ('I', np.uint32),
    'int64': ('q', np.int64),
    'uint64': ('Q', np.uint64),
}
_BYTES = ('byte', 'octet')
"""The ROS byte types: an int8 in rosbags, a 1-byte ``bytes`` in rclpy (``byte[]``: an int8
array, a list of 1-byte ``bytes``)."""
_RAW = ('uint8', 'char', *_BYTES)
"""Element types whose sequences are raw bytes (images, ids, blobs): ``bytes`` in
:func:`as_mapping`."""


def _byte_int(value: Any) -> int:
    """A ROS ``byte`` of either flavour (int, or 1-byte ``bytes``) as its value 0-255."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value)[0] if len(value) else 0
    return int(value) & 0xFF


def _rosbags_byte(value: Any) -> int:
    """A ROS ``byte`` as rosbags holds it: a signed int, -128-127."""
    value = _byte_int(value)
    return value - 256 if value > 127 else value


def _rclpy_byte(value: Any) -> bytes:
    """A ROS ``byte`` as rclpy holds it: ``bytes`` of length 1."""
    return bytes([_byte_int(value)])


def _raw_bytes(value: Any) -> bytes:
    """A ``uint8[]`` / ``byte[]`` / ``char[]`` field of either flavour as ``bytes``."""
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    if isinstance(value, list):  # rclpy byte[]: 1-byte bytes each
        return bytes(_byte_int(v) for v in value)
    return np.asarray(value).astype(np.uint8).tobytes()


_SCALAR = {name: (float if name.startswith('float') else int) for name in _NUMERIC}
_SCALAR.update(
    {
        'bool': bool,
        'string': str,
        'wstring': str,
        'char': int,
        'byte': _rosbags_byte,
        'octet': _rosbags_byte,
    }
)
"""ROS base type -> the Python value rosbags holds for it."""


# --- headers and stamps -------------------------------------------------------------------


def stamp_to_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` (either flavour) as integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def make_header(stamp_ns: int, frame_id: str = '') -> Any:
    """Return a rosbags ``std_msgs/msg/Header`` for a stamp in integer nanoseconds (>= 0)."""
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)) or stamp_ns < 0:
        raise ParameterError(
            f'stamp_ns must be a non-negative integer number of nanoseconds, got {stamp_ns!r}'
        )
    types = typestore().types
    sec, nanosec = divmod(int(stamp_ns), _NS)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=str(frame_id)
    )


# --- sampled-signal chunks ----------------------------------------------------------------


@functools.cache
def chunk_signal_names(msgtype: str) -> tuple[str, ...]:
    """Return the sample-array field names of a chunk type, in definition order.

    >>> chunk_signal_names('bcg_msgs/msg/PressureChunk')
    ('p0_inlet', 'p1_arch', 'p2_outlet')
    """
    if msgtype not in CHUNK_TYPES:
        raise KeyError(f'{msgtype!r} is not a chunk type; chunk types: {", ".join(CHUNK_TYPES)}')
    fields = typestore().fielddefs[msgtype][1]
    return tuple(
        name
        for name, (kind, spec) in fields
        if kind == Nodetype.SEQUENCE and spec[0] == (Nodetype.BASE, ('float64', 0))
    )


def make_chunk(
    msgtype: str,
    *,
    stamp_ns: int,
    sample_rate: float,
    first_sample_index: int,
    frame_id: str = '',
    **signals: ArrayLike,
) -> Any:
    """Build a chunk message (rosbags dataclass) from numpy arrays.

    Parameters
    ----------
    msgtype : str
        One of :data:`~bcg_msgs_py.typestore.CHUNK_TYPES`.
    stamp_ns : int
        Time of the first sample, integer nanoseconds.
    sample_rate : float
        Samples per second (Hz), finite and > 0.
    first_sample_index : int
        Index of the first sample since the stream began, >= 0.
    frame_id : str, optional
        Subject / source id carried in the header.
    **signals : array_like, shape (n,)
        One 1-D array per sample field of the type (e.g. ``p0_inlet``, ``p1_arch``,
        ``p2_outlet`` in Pa), all of the same length ``n``; converted to float64.

    Raises
    ------
    ValueError
        A field is missing or unknown, arrays differ in length or are not 1-D, or the rate or
        index is out of range. The message names the field.
    """
    names = chunk_signal_names(msgtype)
    missing = [n for n in names if n not in signals]
    unknown = [n for n in signals if n not in names]
    if missing or unknown:
        raise ParameterError(
            f'{msgtype} takes the sample fields {", ".join(names)}; '
            f'missing: {", ".join(missing) or "none"}, '
            f'unknown: {", ".join(unknown) or "none"}'
        )
    if not (
        isinstance(sample_rate, (int, float, np.number))
        and math.isfinite(sample_rate)
        and sample_rate > 0
    ):
        raise ParameterError(f'sample_rate must be a finite number > 0 Hz, got {sample_rate!r}')
    if (
        isinstance(first_sample_index, bool)
        or not isinstance(first_sample_index, (int, np.integer))
        or first_sample_index < 0
    ):
        raise ParameterError(
            f'first_sample_index must be an integer >= 0, got {first_sample_index!r}'
        )
    arrays = {}
    for name in names:
        a = np.ascontiguousarray(signals[name], dtype=np.float64)
        if a.ndim != 1:
            raise InputError(f'{name} must be a 1-D array of samples, got shape {a.shape}')
        arrays[name] = a
    lengths = {name: a.size for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise InputError(f'{msgtype} sample arrays must have equal lengths, got {lengths}')
    return typestore().types[msgtype](
        header=make_header(stamp_ns, frame_id),
        sample_rate=float(sample_rate),
        first_sample_index=int(first_sample_index),
        **arrays,
    )


def chunk_arrays(msg: Any) -> dict[str, np.ndarray]:
    """Return the sample arrays of a chunk message of either flavour as float64 numpy arrays.

    For rclpy messages the arrays are views of the message's buffers (no copy); for rosbags
    dataclasses they are the message's own arrays. Copy before modifying.
    """
    if type(msg) is Chunk:
        return dict(msg.arrays)
    msgtype = _msgtype_of(msg)
    return {
        name: np.frombuffer(getattr(msg, name), dtype=np.float64)
        if isinstance(getattr(msg, name), array.array)
        else np.asarray(getattr(msg, name), dtype=np.float64)
        for name in chunk_signal_names(msgtype)
    }


# --- chunks <-> CDR bytes, directly (the nodes' fast path) ---------------------------------


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class Chunk:
    """A chunk message decoded from CDR bytes by :func:`chunk_from_cdr`.

    Reads like a message of either flavour (``header.stamp.sec``, ``header.frame_id``,
    ``sample_rate``, ``first_sample_index``, one attribute per sample field) and has
    ``msgtype``, ``stamp_ns`` and ``arrays`` (field name -> float64 array, read-only views of
    the bytes). :func:`chunk_arrays` accepts it.
    """

    __slots__ = ('__msgtype__', 'header', 'stamp_ns', 'sample_rate', 'first_sample_index', 'arrays')

    def __init__(
        self,
        msgtype: str,
        stamp_ns: int,
        frame_id: str,
        sample_rate: float,
        first_sample_index: int,
        arrays: dict[str, np.ndarray],
    ) -> None:
        self.__msgtype__ = msgtype
        self.stamp_ns = stamp_ns
        self.header = _Header(_Stamp(*divmod(stamp_ns, _NS)), frame_id)
        self.sample_rate = sample_rate
        self.first_sample_index = first_sample_index
        self.arrays = arrays

    @property
    def msgtype(self) -> str:
        return self.__msgtype__

    def __len__(self) -> int:
        return len(next(iter(self.arrays.values())))

    def __getattr__(self, name: str) -> Any:
        try:
            return object.__getattribute__(self, 'arrays')[name]
        except KeyError:
            raise AttributeError(name) from None


_HEAD = struct.Struct('<4siII')  # encapsulation, stamp sec, nanosec, frame_id length
_RATE_INDEX = struct.Struct('<dQ')
_CLOCK = struct.Struct('<4siI')  # encapsulation, sec, nanosec
_CHUNK_HEAD = {
    order: (struct.Struct(order + 'iII'), struct.Struct(order + 'dQ'), struct.Struct(order + 'I'))
    for order in '<>'
}  # per byte order: stamp and frame_id length; sample_rate, first_sample_index; array length
_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian


def chunk_to_cdr(
    msgtype: str,
    *,
    stamp_ns: int,
    sample_rate: float,
    first_sample_index: int,
    frame_id: str = '',
    **signals: np.ndarray,
) -> bytes:
    """The CDR bytes of a chunk message (what ``Publisher.publish`` accepts and a raw
    subscription delivers), straight from float64 arrays: byte for byte what rosbags'
    ``serialize_cdr`` gives for the same message (padding zero). For the nodes' hot path:
    ``stamp_ns``, ``sample_rate`` and ``first_sample_index`` are trusted (see
    :func:`make_chunk` for the checked way); the arrays must be the type's sample fields,
    of equal length."""
    names = chunk_signal_names(msgtype)
    if len(signals) != len(names):
        raise ParameterError(
            f'{msgtype} takes the sample fields {", ".join(names)}, got {", ".join(signals)}'
        )
    frame = frame_id.encode() + b'\x00'
    sec, nanosec = divmod(int(stamp_ns), _NS)
    parts = [_HEAD.pack(_ENCAPSULATION, sec, nanosec, len(frame)), frame]
    offset = 12 + len(frame)  # CDR offsets count from after the 4 bytes
    pad = -offset % 8
    parts.append(b'\x00' * pad + _RATE_INDEX.pack(float(sample_rate), int(first_sample_index)))
    offset += pad + 16
    n = None
    for name in names:
        a = signals[name]
        if type(a) is not np.ndarray or a.dtype != np.float64:
            a = np.asarray(a, dtype=np.float64)
        if n is None:
            n = a.size
        elif a.size != n:
            raise InputError(
                f'{msgtype} sample arrays must have equal lengths, got '
                f'{ {k: np.size(v) for k, v in signals.items()} }'
            )
        if n:
            pad = -(offset + 4) % 8
            parts.append(struct.pack('<I', n) + b'\x00' * pad)
            parts.append(a.tobytes())
            offset += 4 + pad + 8 * n
        else:
            parts.append(b'\x00\x00\x00\x00')
            offset += 4
    return b''.join(parts)


def chunk_from_cdr(msgtype: str, data: bytes) -> Chunk:
    """Decode the CDR bytes of a chunk message (e.g. from a raw subscription) into a
    :class:`Chunk`; the arrays are read-only views of ``data``."""
    if data[1] != 1:  # not little-endian CDR: the general way
        msg = typestore().deserialize_cdr(data, msgtype)
        return Chunk(
            msgtype,
            stamp_to_ns(msg.header.stamp),
            msg.header.frame_id,
            float(msg.sample_rate),
            int(msg.first_sample_index),
            {k: np.asarray(getattr(msg, k), dtype=np.float64) for k in chunk_signal_names(msgtype)},
        )
    stamp_ns, length, rate, first, offset = _chunk_head(data, '<')
    frame = data[16 : 15 + length].decode() if length > 1 else ''
    arrays = {}
    for name in chunk_signal_names(msgtype):
        (n,) = struct.unpack_from('<I', data, 4 + offset)
        offset += 4
        if n:
            offset += -offset % 8
            arrays[name] = np.frombuffer(data, np.float64, n, 4 + offset)
            offset += 8 * n
        else:
            arrays[name] = np.empty(0)
    return Chunk(msgtype, stamp_ns, frame, rate, first, arrays)


def chunk_header(data: bytes) -> tuple[int, int, int]:
    """``(stamp_ns, first_sample_index, n_samples)`` of the CDR bytes of a chunk message of
    any chunk type, without decoding its arrays.

    For code that only needs where a chunk sits in its stream (pacing on a stream, spotting
    the empty end-of-stream chunk, matching chunks by index), on a raw subscription's bytes
    or a bag's: a few struct reads, the same whatever the chunk's size. Either CDR byte order.
    """
    order = '<' if data[1] == 1 else '>'
    stamp_ns, _, _, first, offset = _chunk_head(data, order)
    (n,) = _CHUNK_HEAD[order][2].unpack_from(data, 4 + offset)
    return stamp_ns, first, n


def _chunk_head(data: bytes, order: str) -> tuple[int, int, float, int, int]:
    """The fields every chunk type starts with, from its CDR bytes in byte ``order``
    (``'<'`` or ``'>'``): ``(stamp_ns, frame_id length with its NUL, sample_rate,
    first_sample_index, CDR offset of the first sample array's length)``. CDR offsets count
    from after the 4-byte encapsulation header."""
    stamp, rate_index, _ = _CHUNK_HEAD[order]
    sec, nanosec, length = stamp.unpack_from(data, 4)
    offset = 12 + length
    offset += -offset % 8
    rate, first = rate_index.unpack_from(data, 4 + offset)
    return sec * _NS + nanosec, length, rate, first, offset + 16


def clock_to_cdr(stamp_ns: int) -> bytes:
    """The CDR bytes of a ``rosgraph_msgs/msg/Clock`` at ``stamp_ns`` (what ``/clock``
    carries), byte for byte what rosbags' ``serialize_cdr`` gives."""
    return _CLOCK.pack(_ENCAPSULATION, *divmod(int(stamp_ns), _NS))


# --- any record with the fields' names -> message ------------------------------------------


def to_message(msgtype: str, value: Any, *, stamp_ns: int = 0, frame_id: str = '') -> Any:
    """Build a rosbags message from any object whose attributes are named as its fields.

    The model core's result records (e.g. ``bcg_nodes.core.analysis.BeatRecord``) mirror the
    messages field by field, so one converter serves all of them. Nested messages and
    sequences of messages are converted recursively; a ``std_msgs/Header`` field is filled
    from ``stamp_ns`` and ``frame_id`` rather than read from ``value``.

    Raises
    ------
    AttributeError
        ``value`` lacks a field of ``msgtype``; the message names the field.
    """
    store = typestore()
    kwargs = {}
    for name, (kind, spec) in store.fielddefs[msgtype][1]:
        if kind == Nodetype.NAME and spec == 'std_msgs/msg/Header':
            kwargs[name] = make_header(stamp_ns, frame_id)
            continue
        if not hasattr(value, name):
            raise AttributeError(f'{type(value).__name__} has no field {name!r} of {msgtype}')
        item = getattr(value, name)
        if kind == Nodetype.BASE:
            kwargs[name] = _SCALAR[spec[0]](item)
        elif kind == Nodetype.NAME:
            kwargs[name] = to_message(spec, item, stamp_ns=stamp_ns, frame_id=frame_id)
        elif spec[0][0] == Nodetype.NAME:
            kwargs[name] = [
                to_message(spec[0][1], v, stamp_ns=stamp_ns, frame_id=frame_id) for v in item
            ]
        elif spec[0][1][0] in _NUMERIC:
            kwargs[name] = np.asarray(item, dtype=_NUMERIC[spec[0][1][0]][1])
        else:
            kwargs[name] = [_SCALAR[spec[0][1][0]](v) for v in item]
    return store.types[msgtype](**kwargs)


# --- any record with the fields' names -> CDR bytes, directly ----------------------------------

_CDR_BASE = {
    'bool': ('<?', 1, bool),
    'int8': ('<b', 1, int),
    'uint8': ('<B', 1, int),
    'char': ('<B', 1, int),
    'byte': ('<B', 1, int),
    'octet': ('<B', 1, int),
    'int16': ('<h', 2, int),
    'uint16': ('<H', 2, int),
    'int32': ('<i', 4, int),
    'uint32': ('<I', 4, int),
    'int64': ('<q', 8, int),
    'uint64': ('<Q', 8, int),
    'float32': ('<f', 4, float),
    'float64': ('<d', 8, float),
}


def record_to_cdr(msgtype: str, value: Any, *, stamp_ns: int = 0, frame_id: str = '') -> bytes:
    """The CDR bytes of ``to_message(msgtype, value, stamp_ns=..., frame_id=...)`` (as
    rosbags' ``serialize_cdr`` writes them, padding zero), without building the message: one
    pass over the record with a writer compiled once per type. For publishing per-beat
    records from a node (``Publisher.publish`` takes bytes)."""
    out = bytearray(b'\x00\x01\x00\x00')
    sec, nanosec = divmod(int(stamp_ns), _NS)
    _cdr_writer(msgtype)(out, value, (sec, nanosec, str(frame_id)))
    return bytes(out)


def _align(out: bytearray, size: int) -> None:
    pad = -(len(out) - 4) % size
    if pad:
        out += b'\x00' * pad


def _write_string(out: bytearray, text: str) -> None:
    data = text.encode() + b'\x00'
    _align(out, 4)
    out += struct.pack('<I', len(data))
    out += data


@functools.cache
def _cdr_writer(msgtype: str) -> Callable[[bytearray, Any, tuple[int, int, str]], None]:
    store = typestore()
    steps = []
    for name, (kind, spec) in store.fielddefs[msgtype][1]:
        if kind == Nodetype.NAME and spec == 'std_msgs/msg/Header':

            def header(out: bytearray, value: Any, stamp: tuple[int, int, str]) -> None:
                _align(out, 4)
                out += struct.pack('<iI', stamp[0], stamp[1])
                _write_string(out, stamp[2])

            steps.append((name, header, True))
        elif kind == Nodetype.BASE and spec[0] in ('string', 'wstring'):
            steps.append((name, lambda out, v, st: _write_string(out, str(v)), False))
        elif kind == Nodetype.BASE:
            fmt, size, cast = _CDR_BASE[spec[0]]

            def base(out: bytearray, v: Any, st: Any, fmt=fmt, size=size, cast=cast) -> None:
                _align(out, size)
                out += struct.pack(fmt, cast(v))

            steps.append((name, base, False))
        elif kind == Nodetype.NAME:
            steps.append((name, lambda out, v, st, t=spec: _cdr_writer(t)(out, v, st), False))
        elif kind == Nodetype.SEQUENCE and spec[0][0] == Nodetype.NAME:

            def seq(out: bytearray, v: Any, st: Any, t=spec[0][1]) -> None:
                items = list(v)
                _align(out, 4)
                out += struct.pack('<I', len(items))
                write = _cdr_writer(t)
                for item in items:
                    write(out, item, st)

            steps.append((name, seq, False))
        else:  # sequences of numbers / strings: the general way
            steps = None
            break
    if steps is None:

        def general(out: bytearray, value: Any, stamp: tuple[int, int, str]) -> None:
            raise TypeError(
                f'{msgtype}: record_to_cdr handles headers, scalars, strings, '
                'nested messages and sequences of messages'
            )

        return general

    def write(out: bytearray, value: Any, stamp: tuple[int, int, str]) -> None:
        for name, step, is_header in steps:
            if is_header:
                step(out, None, stamp)
                continue
            if not hasattr(value, name):
                raise AttributeError(f'{type(value).__name__} has no field {name!r} of {msgtype}')
            step(out, getattr(value, name), stamp)

    return write


# --- rosbags dataclass <-> rclpy message --------------------------------------------------


def to_rclpy(msg: Any) -> Any:
    """Convert a rosbags dataclass of any registered type to the equal rclpy message.

    Requires the built ``bcg_msgs`` (and the ROS 2 message packages) to be importable.
    """
    return _converter(msg.__msgtype__, 'rclpy')(msg)


def from_rclpy(msg: Any, msgtype: str | None = None) -> Any:
    """Convert an rclpy message to the equal rosbags dataclass.

    ``msgtype`` (e.g. ``'bcg_msgs/msg/Wave'``) is derived from the message class when not
    given.
    """
    return _converter(msgtype or _msgtype_of(msg), 'rosbags')(msg)


def _msgtype_of(msg: Any) -> str:
    """Return 'pkg/msg/Name' for a message of either flavour."""
    name = getattr(msg, '__msgtype__', None)
    if name:
        return name
    module = type(msg).__module__.split('.')  # rclpy: pkg.msg._name
    if len(module) >= 2 and module[1] == 'msg':
        return f'{module[0]}/msg/{type(msg).__name__}'
    raise TypeError(f'{type(msg).__qualname__} is neither a rosbags nor an rclpy message')


def _rclpy_class(msgtype: str) -> type:
    pkg, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except ImportError as exc:
        raise ImportError(
            f'rclpy message package {pkg!r} is not importable ({exc}); '
            'run scripts/setup.sh to build bcg_msgs into the venv'
        ) from exc


@functools.cache
def _converter(msgtype: str, target: str) -> Callable[[Any], Any]:
    """Compile a converter for one type into ``target`` ('rclpy' or 'rosbags')."""
    store = typestore()
    if msgtype not in store.fielddefs:
        raise KeyError(f'{msgtype!r} is not in the typestore')
    make = _rclpy_class(msgtype) if target == 'rclpy' else store.types[msgtype]
    steps = [
        (name, _field_converter(kind, spec, target))
        for name, (kind, spec) in store.fielddefs[msgtype][1]
    ]

    if target == 'rclpy':

        def convert(value: Any) -> Any:
            out = make()
            for name, conv in steps:
                setattr(out, name, conv(getattr(value, name)))
            return out
    else:

        def convert(value: Any) -> Any:
            return make(**{name: conv(getattr(value, name)) for name, conv in steps})

    return convert


def _field_converter(kind: Nodetype, spec: Any, target: str) -> Callable[[Any], Any]:
    if kind == Nodetype.BASE:
        return _rclpy_byte if target == 'rclpy' and spec[0] in _BYTES else _SCALAR[spec[0]]
    if kind == Nodetype.NAME:
        return lambda v, t=spec: _converter(t, target)(v)
    (elem_kind, elem_spec), _length = spec
    if elem_kind == Nodetype.NAME:
        return lambda seq, t=elem_spec: [_converter(t, target)(v) for v in seq]
    base = elem_spec[0]
    if base in _BYTES:
        if target == 'rclpy':
            return lambda seq: [_rclpy_byte(v) for v in seq]
        return lambda seq: np.frombuffer(_raw_bytes(seq), dtype=np.int8).copy()
    if base not in _NUMERIC:  # strings, bools: plain lists on both sides
        return lambda seq, f=_SCALAR[base]: [f(v) for v in seq]
    typecode, dtype = _NUMERIC[base]
    if target == 'rosbags':
        return lambda seq, d=dtype: np.array(seq, dtype=d)  # one buffer copy
    if kind == Nodetype.ARRAY:  # rclpy holds fixed-size numeric arrays as numpy
        return lambda seq, d=dtype: np.asarray(seq, dtype=d)
    return lambda seq, c=typecode, d=dtype: array.array(
        c, np.ascontiguousarray(seq, dtype=d).tobytes()
    )


def as_mapping(msg: Any) -> dict[str, Any]:
    """Return a message of either flavour as nested plain Python data (for JSON output).

    Numeric arrays become lists, raw-byte arrays (``uint8[]``, ``byte[]``, ``char[]``:
    images, ids) ``bytes``, a ``byte`` its value 0-255 (a diagnostic ``level``: 0-3), nested
    messages dicts; NaN stays NaN. The same for both flavours of a message. A rosbags
    message of a type outside the project's typestore (a foreign bag's own type) is walked
    by its dataclass fields.
    """
    msgtype = _msgtype_of(msg)
    fields = typestore().fielddefs.get(msgtype)
    if fields is None:
        return _plain_fields(msg)
    out: dict[str, Any] = {}
    for name, (kind, spec) in fields[1]:
        value = getattr(msg, name)
        if kind == Nodetype.NAME:
            out[name] = as_mapping(value)
        elif kind == Nodetype.BASE:
            out[name] = _byte_int(value) if spec[0] in _BYTES else _SCALAR[spec[0]](value)
        elif spec[0][0] == Nodetype.NAME:
            out[name] = [as_mapping(v) for v in value]
        elif spec[0][1][0] in _RAW:
            out[name] = _raw_bytes(value)
        else:
            out[name] = np.asarray(value).tolist()
    return out


def _plain_fields(msg: Any) -> dict[str, Any]:
    """A rosbags dataclass of a type the typestore lacks, as :func:`as_mapping` gives it."""
    if not dataclasses.is_dataclass(msg):
        raise TypeError(f'{type(msg).__qualname__}: no field definitions for {_msgtype_of(msg)}')
    return {
        f.name: _plain_value(getattr(msg, f.name))
        for f in dataclasses.fields(msg)
        if f.name != '__msgtype__'
    }


def _plain_value(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return _plain_fields(value)
    if isinstance(value, np.ndarray):
        return value.tobytes() if value.dtype == np.uint8 else value.tolist()
    if isinstance(value, list):
        return [_plain_value(v) for v in value]
    return value
