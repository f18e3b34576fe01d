"""Measured BCG from a bag made elsewhere: numeric message fields -> a measured import.

A ROS 2 user's own recording -- a rosbag2 directory (MCAP or sqlite3 storage) or a bare
``.mcap`` file -- holds the BCG as ordinary messages: ``sensor_msgs/msg/Imu`` on ``/imu``
(fields ``linear_acceleration.x``, ``.y``, ``.z``), ``std_msgs/msg/Float64`` (``data``),
``geometry_msgs/msg/Vector3Stamped`` (``vector.x``, ...), or any message with numeric scalar
fields, named by dotted path. :func:`read_fields` reads such fields of one topic, one sample
per message, with rosbags' :class:`~rosbags.highlevel.AnyReader` (the message definitions
stored in the bag; the ROS 2 Jazzy store for sqlite3 bags written without them). A
message's time is its ``header.stamp`` when the type has a header and no stamp is zero, else
the time it was logged.

:func:`read_bag` makes the measured import of such a recording: the BCG topic's times must
increase strictly and be regular by the CSV import's rule (`bcg_nodes.core.bp_import`: every
sample within a quarter interval of the least-squares grid, or, when intervals spread, none
more than 50 % off the median interval); irregular timing is refused unless ``resample``,
which interpolates linearly onto a uniform grid at the median interval and leaves holes
longer than 1.5 intervals as missing samples (flagged). An ECG or BP topic (another rate) is
put on a uniform grid by the same rule and then onto the BCG's grid as the CSV import's
second file is (low-passed at 0.45 of the BCG's rate when faster, linear interpolation, NaN
-- filled and flagged -- outside its own time range). Units, gain, axis projection and the
BP import are those of every measured import (`bcg_nodes.core.measured_import.from_arrays`).

Errors are one line (:class:`~bcg_msgs_py.errors.BagError` for a file that is no readable
bag, `bcg_nodes.core.errors.InputError` / `ParameterError` otherwise) and say what the bag
holds: a missing topic lists the topics with their types; a missing field lists the
message's fields; an array or non-numeric field is named as such.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bcg_msgs_py.bag import _guarded, _open
from bcg_nodes.core import bp_import
from bcg_nodes.core import measured_import as mi
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.units import UnknownUnitError, pressure_unit

__all__ = ['HEADER_STAMP', 'LOG_TIME', 'FieldSeries', 'read_bag', 'read_fields', 'uniform']

HEADER_STAMP = 'header.stamp'
LOG_TIME = 'log time'
_NUMERIC = {
    'bool',
    'byte',
    'char',
    'int8',
    'uint8',
    'int16',
    'uint16',
    'int32',
    'uint32',
    'int64',
    'uint64',
    'float32',
    'float64',
}
"""ROS 2 base types read as numbers (a sample each)."""
_NAME, _BASE = 2, 1
"""rosbags' ``Nodetype`` of a nested message and of a base type (the others are arrays)."""


@dataclass(frozen=True)
class FieldSeries:
    """Numeric fields of one topic's messages, one sample per message.

    Attributes
    ----------
    times_s : ndarray, shape (n,)
        Each message's time, s (since the epoch of the bag's clock), in log-time order.
    values : ndarray, shape (n, k)
        The `fields` of each message, float64, as written (no unit applied).
    msgtype : str
        The topic's message type, e.g. ``'sensor_msgs/msg/Imu'``.
    time_source : str
        :data:`HEADER_STAMP` or :data:`LOG_TIME`.
    topic : str
    fields : tuple of str
        The dotted field paths, e.g. ``('linear_acceleration.x', ...)``.
    path : Path
        The bag.
    """

    times_s: np.ndarray
    values: np.ndarray
    msgtype: str
    time_source: str
    topic: str = ''
    fields: tuple[str, ...] = ()
    path: Path = Path()

    @property
    def described(self) -> str:
        """Where the samples come from: bag, topic, type and time source (the metadata's
        ``source``)."""
        return f'bag {self.path}: {self.topic} ({self.msgtype}; time from {self.time_source})'


def _field_list(fielddefs: dict[str, Any], msgtype: str) -> str:
    return ', '.join(name for name, _ in fielddefs[msgtype][1])


def _resolve(fielddefs: dict[str, Any], msgtype: str, field: str, topic: str) -> None:
    """Check that `field` names a numeric scalar of `msgtype` (one-line error if not)."""
    current, walked = msgtype, []
    parts = field.split('.')
    for i, part in enumerate(parts):
        fields = dict(fielddefs[current][1])
        if part not in fields:
            at = f' in {".".join(walked)} ({current})' if walked else ''
            raise InputError(
                f'{topic} ({msgtype}) has no field {field!r}: no {part!r}{at}; its fields: '
                f'{_field_list(fielddefs, current)}'
            )
        walked.append(part)
        kind, spec = fields[part]
        last = i == len(parts) - 1
        if int(kind) == _NAME:
            if last:
                inner = ', '.join(f'{field}.{n}' for n, _ in fielddefs[spec][1])
                raise InputError(
                    f'{topic} ({msgtype}): field {field!r} is a message ({spec}), not a number; '
                    f'name one of its fields: {inner}'
                )
            current = spec
        elif int(kind) == _BASE:
            if spec[0] not in _NUMERIC:
                raise InputError(
                    f'{topic} ({msgtype}): field {".".join(walked)!r} is a {spec[0]}, not numeric'
                )
            if not last:
                raise InputError(
                    f'{topic} ({msgtype}): field {".".join(walked)!r} is a {spec[0]}, it has no '
                    f'field {parts[i + 1]!r}'
                )
        else:
            raise InputError(
                f'{topic} ({msgtype}): field {".".join(walked)!r} is an array, not a scalar: '
                'give scalar fields (one sample per message)'
            )


def _has_header(fielddefs: dict[str, Any], msgtype: str) -> bool:
    spec = dict(fielddefs[msgtype][1]).get('header')
    return spec is not None and int(spec[0]) == _NAME and spec[1] == 'std_msgs/msg/Header'


def read_fields(path: str | Path, topic: str, fields: Sequence[str]) -> FieldSeries:
    """Read numeric scalar fields of every message of one topic of a bag made elsewhere.

    Parameters
    ----------
    path : str or Path
        A rosbag2 directory (MCAP or sqlite3) or an ``.mcap`` file.
    topic : str
        The topic, in full (``'/imu'``).
    fields : sequence of str
        Dotted paths of numeric scalar fields (``'linear_acceleration.x'``, ``'data'``).

    Returns
    -------
    FieldSeries
        Times (header stamp when every message has a nonzero one, else log time) and values
        of shape (n, len(fields)).

    Raises
    ------
    BagError
        Not a readable bag.
    InputError
        No such topic (the message lists the bag's topics and types), no such field (lists
        the message's fields), an array or non-numeric field, or no message on the topic.
    """
    path = Path(path)
    fields = [f.strip() for f in fields]
    if not fields or not all(fields):
        raise ParameterError(f'give the field(s) to read of {topic}, e.g. --field data')
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            held = sorted({(c.topic, c.msgtype) for c in reader.connections})
            listing = ', '.join(f'{t} ({m})' for t, m in held) or 'none'
            raise InputError(f'{path}: no topic {topic}; its topics: {listing}')
        msgtype = conns[0].msgtype
        defs = reader.typestore.fielddefs
        if msgtype not in defs:
            raise InputError(f'{path}: {topic} holds {msgtype}, whose definition is not known')
        for f in fields:
            _resolve(defs, msgtype, f, f'{path}: {topic}')
        header = _has_header(defs, msgtype)
        getters = [f.split('.') for f in fields]
        log, stamps, rows = [], [], []
        for conn, log_ns, raw in _guarded(path, reader.messages(connections=conns)):
            msg = reader.deserialize(raw, conn.msgtype)
            log.append(log_ns)
            if header:
                stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            row = []
            for parts in getters:
                v: Any = msg
                for p in parts:
                    v = getattr(v, p)
                row.append(float(v))
            rows.append(row)
    finally:
        reader.close()
    if not rows:
        raise InputError(f'{path}: {topic} ({msgtype}) holds no message')
    use_stamps = header and all(s != 0 for s in stamps)
    ns = np.array(stamps if use_stamps else log, dtype=np.int64)
    return FieldSeries(
        times_s=ns / 1e9,
        values=np.array(rows, dtype=float).reshape(len(rows), len(fields)),
        msgtype=msgtype,
        time_source=HEADER_STAMP if use_stamps else LOG_TIME,
        topic=topic,
        fields=tuple(fields),
        path=path,
    )


def uniform(series: FieldSeries, resample: bool = False) -> tuple[float, float, np.ndarray]:
    """(fs Hz, start time s, values (m, k)) of `series` on a uniform grid, by the CSV
    import's timing rule (`bcg_nodes.core.bp_import`): regular times as they are, irregular
    ones refused, or with `resample` interpolated onto the median interval (holes -> NaN).

    Raises
    ------
    InputError
        Times that do not increase strictly (naming the message), too few messages, or
        irregular timing without `resample`.
    """
    t, where = series.times_s, f'{series.path}: {series.topic}'
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(
            f'{where}: message {i} at {t[i] - t[0]:.6f} s ({series.time_source}, from the '
            f'first message) is not after message {i - 1} at {t[i - 1] - t[0]:.6f} s: times '
            'must increase strictly'
        )
    if t.size < 2:
        raise InputError(f'{where}: too few messages ({t.size}) to read a sample rate')
    block = np.column_stack([np.arange(t.size), t - t[0], series.values])  # s after the first
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always', bp_import.IrregularSamplingWarning)
        try:
            timing = bp_import._Timing(Path(where), None, resample, iter([block]))
            parts = list(timing.blocks())
        except bp_import.BPImportError as e:
            raise InputError(_messages(str(e), where)) from None
    for w in caught:
        warnings.warn(_messages(str(w.message), where), w.category, stacklevel=2)
    data = np.concatenate(parts)
    return float(timing.fs), float(t[0] + timing.start_time), data[:, 2:]


def _messages(text: str, where: str) -> str:
    """The CSV timing's message (``line N: time T s ...``, ``Fix the file``) in a topic's
    words (``message N at T s ...``, T from the first message), starting with `where`."""
    text = text.removeprefix(f'{where}: ').replace('Fix the file', 'Fix the recording')
    return f'{where}: ' + re.sub(r'^line (\d+): time (\S+) s', r'message \1 at \2 s', text)


def _unit(text: str | None, flag: str, canon: Any) -> str:
    if text is None:
        raise ParameterError(f'a bag has no units: pass {flag}')
    try:
        return canon(text)
    except UnknownUnitError as e:
        raise ParameterError(f'{flag} {text}: {e}') from None


def _split(fields: str | Sequence[str]) -> list[str]:
    return fields.split(',') if isinstance(fields, str) else list(fields)


def read_bag(
    path: str | Path,
    signal: str,
    *,
    topic: str,
    fields: str | Sequence[str],
    unit: str | None,
    gain: float | None = None,
    axis: Sequence[float] | str | None = None,
    ecg_topic: str | None = None,
    ecg_field: str | None = None,
    ecg_unit: str | None = None,
    ecg_gain: float | None = None,
    bp_topic: str | None = None,
    bp_field: str | None = None,
    bp_unit: str | None = None,
    resample: bool = False,
    unit_check: bool = True,
    site: str = 'aortic_root',
    arteries: ArterialParams = bp_import.DEFAULT_ARTERIES,
) -> mi.MeasuredImport:
    """Import a measured BCG (and ECG, BP) from topics of a bag made elsewhere.

    Parameters
    ----------
    path : str or Path
        The bag (directory or ``.mcap``).
    signal : str
        One of `bcg_nodes.core.measured_import.BCG_SIGNALS`.
    topic, fields
        The BCG topic and one field, or three (x, y, z of a wrist accelerometer), as
        :func:`read_fields` takes them (a comma-separated string or a sequence).
    unit, gain
        The BCG unit (`bcg_nodes.core.measured_import.UNITS`, or counts with `gain` SI per
        count): a bag does not say it.
    axis : sequence of 3 float or ``'estimate'``, optional
        Three axes: the head-to-foot axis in the sensor frame (headward), or estimated.
    ecg_topic, ecg_field, ecg_unit, ecg_gain
        An ECG topic, its field, unit (V, mV, µV, counts) and gain.
    bp_topic, bp_field, bp_unit
        A BP topic, its field and unit (mmHg, kPa, Pa), measured at `site`.
    resample : bool
        Interpolate irregular timing onto a uniform grid (default: refuse it).
    unit_check, site, arteries
        As in `bcg_nodes.core.measured_import.from_arrays`.
    """
    canon = lambda u: mi.measured_unit(signal, u)  # noqa: E731
    bcg_unit = _unit(unit, '--unit', canon)
    main = read_fields(path, topic, _split(fields))
    fs, start, values = uniform(main, resample)
    n = values.shape[0]
    others: dict[str, mi.Channels] = {}
    for role, t, f, u, flag, canon_ in (
        ('ecg', ecg_topic, ecg_field, ecg_unit, '--ecg', lambda u: mi.measured_unit(mi.ECG, u)),
        ('bp', bp_topic, bp_field, bp_unit, '--bp', pressure_unit),
    ):
        if t is None and f is None:
            continue
        if t is None or f is None:
            raise ParameterError(f'{flag}-topic and {flag}-field go together')
        unit_ = _unit(u, f'{flag}-unit', canon_)
        series = read_fields(path, t, [f])
        fs2, start2, v2 = uniform(series, resample)
        grid = mi._onto_grid(v2, fs2, start2, fs, start, n)
        others[role] = mi.Channels(
            grid[:, 0], series.fields, unit_, f'{flag}-unit', f'{flag}-unit', series.described
        )
    bcg = mi.Channels(values, main.fields, bcg_unit, '--unit', '--unit', main.described)
    return mi.from_arrays(
        signal,
        bcg,
        fs,
        gain=gain,
        axis=axis,
        ecg=others.get('ecg'),
        ecg_gain=ecg_gain,
        bp=others.get('bp'),
        start_time=start,
        site=site,
        arteries=arteries,
        unit_check=unit_check,
        where='field',
    )
