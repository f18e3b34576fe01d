"""A message as ``bcg echo`` (a bag) and ``bcg topic echo`` (a live topic) print it.

One form for both, so a message prints the same whether read from a bag or received:
:func:`echo_record` is ``{topic, type, log_time_ns, msg}`` with the message as plain data
(:func:`bcg_msgs_py.as_mapping`), long arrays summarised by :func:`summarise` unless
``full``; :func:`echo_text` renders it as one JSON line or as a ``---`` heading and indented
JSON. Every message type goes through the same conversion: numbers, strings, nested
messages, raw bytes (hex), NaN (``null``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.runtime import jsonable, to_json

__all__ = ['LONG_ARRAY', 'LONG_BYTES', 'echo_record', 'echo_text', 'summarise']

LONG_ARRAY = 8
"""A numeric array longer than this is summarised as ``{n, min, max, first}``."""
LONG_BYTES = 32
"""Raw bytes longer than this are summarised as ``{n, first}`` (the first 16 bytes, hex)."""


def summarise(value: Any, full: bool = False) -> Any:
    """``value`` (plain data from :func:`~bcg_msgs_py.as_mapping`) ready for JSON.

    Unless ``full``: a list of more than :data:`LONG_ARRAY` numbers becomes ``{n, min, max,
    first}`` (``first``: its first 3 values; min/max over the finite values, ``null`` if
    none) and more than :data:`LONG_BYTES` raw bytes ``{n, first}``. Bytes are hex text.
    NaN and inf become ``null`` (valid JSON).
    """
    if isinstance(value, dict):
        return {k: summarise(v, full) for k, v in value.items()}
    if isinstance(value, (bytes, bytearray)):
        if not full and len(value) > LONG_BYTES:
            return {'n': len(value), 'first': bytes(value[:16]).hex()}
        return bytes(value).hex()
    if isinstance(value, list):
        if not full and len(value) > LONG_ARRAY and all(_is_number(v) for v in value):
            a = np.asarray(value, dtype=np.float64)
            finite = a[np.isfinite(a)]
            return {
                'n': a.size,
                'min': float(finite.min()) if finite.size else None,
                'max': float(finite.max()) if finite.size else None,
                'first': jsonable(value[:3]),
            }
        return [summarise(v, full) for v in value]
    return jsonable(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def echo_record(
    topic: str, msgtype: str, log_time_ns: int, msg: Any, *, full: bool = False
) -> dict:
    """``{topic, type, log_time_ns, msg}`` of one message (a rosbags or rclpy message);
    ``log_time_ns`` is the bag's log time or the receive time (ns)."""
    return {
        'topic': topic,
        'type': msgtype,
        'log_time_ns': int(log_time_ns),
        'msg': summarise(bm.as_mapping(msg), full),
    }


def echo_text(record: dict, *, as_json: bool) -> str:
    """One JSON line (``as_json``), or a ``--- topic [type] at T s`` heading and the message
    as indented JSON; no trailing newline."""
    if as_json:
        return to_json(record)
    head = f'--- {record["topic"]} [{record["type"]}] at {record["log_time_ns"] / 1e9:.6f} s'
    return head + '\n' + to_json(record['msg'], indent=2)
