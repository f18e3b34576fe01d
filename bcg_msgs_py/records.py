"""bcg_msgs messages -> the model core's result records (the way back from :func:`to_message`).

The core's records (imported when first needed) mirror the messages field by field
(``analysis.BeatRecord`` is a ``BeatFeatures`` without its header; ``waves.SignalResult`` /
``WaveResult`` / ``PairResult`` are ``SignalWaves`` / ``Wave`` / ``WavePair``;
``bp_estimator.BpEstimate`` / ``Estimate`` are ``BpEstimate`` / ``BpValue``).
:func:`to_record` builds any of them from a message of either flavour (rosbags dataclass,
rclpy message) or from its CDR bytes, walking the record's dataclass fields: a nested record
from a nested message, a tuple of records from a sequence of messages, scalars cast to the
field's Python type (an ``int8`` polarity, a ``uint64`` index: ``int``). The header is not
part of a record.

``record_to_cdr(BEAT_FEATURES, to_record(BeatRecord, msg))`` gives ``msg``'s bytes back
(header aside); the round trip is exact, NaN included.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from bcg_msgs_py.typestore import BEAT_FEATURES, BP_ESTIMATE, typestore
from bcg_nodes.core.errors import InputError

if TYPE_CHECKING:
    from bcg_nodes.core.analysis import BeatRecord
    from bcg_nodes.core.bp_estimator import BpEstimate

__all__ = ['beat_record', 'bp_estimate', 'read_bp_estimates', 'to_record']

R = TypeVar('R')

_SCALARS = (bool, int, float, str)


def to_record(cls: type[R], msg: Any, msgtype: str | None = None) -> R:
    """The core record ``cls`` (a dataclass mirroring a message) from ``msg``.

    Parameters
    ----------
    cls : type
        A frozen dataclass whose fields are named as the message's (header aside): scalars
        (bool, int, float, str), nested such dataclasses, or ``tuple[Record, ...]``.
    msg : rosbags dataclass, rclpy message, or bytes
        The message; bytes are CDR (what a raw subscription or a bag gives) and need
        ``msgtype`` (e.g. ``'bcg_msgs/msg/BeatFeatures'``).

    Raises
    ------
    InputError
        Bytes without ``msgtype`` or that do not decode as it, or a message lacking a field
        of the record (the message names it).
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        if msgtype is None:
            raise InputError(f'CDR bytes need their message type to become a {cls.__name__}')
        try:
            msg = typestore().deserialize_cdr(bytes(msg), msgtype)
        except Exception as exc:  # corrupt or of another type: one line, naming it
            raise InputError(f'{len(msg)} bytes do not decode as {msgtype}: {exc}') from exc
    return _builder(cls)(msg)


def beat_record(msg: Any) -> BeatRecord:
    """A ``BeatFeatures`` message (either flavour, or its CDR bytes) as an
    ``analysis.BeatRecord`` (what the core's beat consumers take)."""
    from bcg_nodes.core.analysis import BeatRecord

    return to_record(BeatRecord, msg, BEAT_FEATURES)


def bp_estimate(msg: Any) -> BpEstimate:
    """A ``BpEstimate`` message (either flavour, or its CDR bytes) as a
    ``bp_estimator.BpEstimate``."""
    from bcg_nodes.core.bp_estimator import BpEstimate

    return to_record(BpEstimate, msg, BP_ESTIMATE)


def read_bp_estimates(path: str | Path, topic: str) -> Iterator[tuple[int, BpEstimate]]:
    """``(stamp_ns, bp_estimator.BpEstimate)`` of each message on a ``BpEstimate`` topic of
    a bag, in log-time order; ``bp_estimator.as_arrays`` of the estimates gives its columns.

    Raises
    ------
    BagError
        Not a readable bag, or no such topic (the message lists what the bag holds).
    """
    from bcg_msgs_py.bag import read_messages
    from bcg_msgs_py.convert import stamp_to_ns

    for m in read_messages(path, [topic]):
        if m.msgtype != BP_ESTIMATE:
            raise InputError(f'{path}: {topic} carries {m.msgtype}, not {BP_ESTIMATE}')
        yield stamp_to_ns(m.msg.header.stamp), bp_estimate(m.msg)


@functools.cache
def _builder(cls: type) -> Callable[[Any], Any]:
    """A function message -> ``cls``, compiled once per record class."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass record')
    hints = typing.get_type_hints(cls)
    steps: list[tuple[str, Callable[[Any], Any]]] = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        steps.append((f.name, _field(cls, f.name, hints[f.name])))
    name = cls.__name__

    def build(msg: Any) -> Any:
        kwargs = {}
        for field, convert in steps:
            try:
                value = getattr(msg, field)
            except AttributeError:
                raise InputError(
                    f'{type(msg).__name__} has no field {field!r} of a {name}'
                ) from None
            kwargs[field] = convert(value)
        return cls(**kwargs)

    return build


def _field(cls: type, name: str, hint: Any) -> Callable[[Any], Any]:
    if hint in _SCALARS:
        return hint
    if dataclasses.is_dataclass(hint):
        return lambda v, h=hint: _builder(h)(v)
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = _field(cls, name, args[0])
        return lambda seq, f=item: tuple(f(v) for v in seq)
    raise TypeError(f'{cls.__name__}.{name}: a {hint!r} field has no message counterpart')
