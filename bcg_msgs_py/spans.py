"""Flagged spans of a record in a bag: the one JSON form, stored and read back.

The import (``bcg import``) stores its spans (:class:`~bcg_nodes.core.spans.FlaggedSpan`,
pressure-stream sample indices) in the bag's ``metadata.yaml`` under ``custom_data`` key
:data:`FLAGGED_SPANS_KEY`, as a JSON list of ``{start, stop, reason, channel, detail}``;
the playback publishes the same JSON on ``/bp/flagged_spans`` (``std_msgs/msg/String``,
transient local) for the wave analysis. A bare ``.mcap`` file has no ``metadata.yaml``:
no spans.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from bcg_msgs_py.bag import BagError
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['FLAGGED_SPANS_KEY', 'read_flagged_spans', 'spans_from_json', 'spans_to_json']

FLAGGED_SPANS_KEY = 'limb_bcg.flagged_spans'
"""The ``custom_data`` key of the spans in ``metadata.yaml``."""


def spans_to_json(spans: Iterable[FlaggedSpan]) -> str:
    """The spans as a JSON list of objects (``start``, ``stop`` sample indices, ...)."""
    items = [
        {'start': int(f.start), 'stop': int(f.stop), 'reason': f.reason}
        | {'channel': f.channel, 'detail': f.detail}
        for f in spans
    ]
    return json.dumps(items, separators=(',', ':'))


def spans_from_json(text: str, where: str = 'flagged spans') -> list[FlaggedSpan]:
    """Spans from :func:`spans_to_json`'s form.

    Raises
    ------
    BagError
        The text is not such a list (``where`` names it).
    """
    try:
        items = json.loads(text)
        return [
            FlaggedSpan(
                int(i['start']),
                int(i['stop']),
                str(i['reason']),
                str(i.get('channel', 'p0')),
                str(i.get('detail', '')),
            )
            for i in items
        ]
    except (ValueError, TypeError, KeyError) as exc:
        raise BagError(f'{where} is not a JSON list of flagged spans: {exc}') from exc


def read_flagged_spans(path: str | Path) -> list[FlaggedSpan]:
    """The spans stored in a bag's ``metadata.yaml`` (none if it has none, or for a bare
    ``.mcap`` file without one beside it)."""
    from ruamel.yaml import YAML

    path = Path(path)
    meta = (path if path.is_dir() else path.parent) / 'metadata.yaml'
    if not meta.is_file():
        return []
    try:
        info = YAML(typ='safe').load(meta.read_text())['rosbag2_bagfile_information']
        custom = info.get('custom_data') or {}
        text = custom.get(FLAGGED_SPANS_KEY)
    except Exception as exc:  # a YAML error, or not rosbag2's layout
        raise BagError(f'{meta} cannot be read as rosbag2 metadata: {exc}') from exc
    if not text:
        return []
    return spans_from_json(str(text), f'{meta}: custom_data {FLAGGED_SPANS_KEY}')
