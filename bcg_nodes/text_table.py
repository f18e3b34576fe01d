"""Text tables for a terminal of :data:`WIDTH` columns: what ``bcg monitor``'s screen and
the bag tools' tables (``bcg info``) are laid out with.

:func:`text_table` sizes columns to their content and narrows the columns it may shorten
(with :func:`short_name` for topic and node names) until every line fits; :func:`clip`
cuts a free-text line with ``…``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

__all__ = ['WIDTH', 'Shorten', 'clip', 'short_name', 'text_table']

WIDTH = 80
"""Columns of the terminal view: every line of :func:`format_table` fits."""


def short_name(name: str, width: int) -> str:
    """A topic (or node) name in at most ``width`` characters, readably.

    Kept whole if it fits; else its first and last components with ``…`` for the middle
    (``/subject_03/…/force/descending``: the namespace and what the topic is), as many
    last components as fit, or the end of the last one (``/subject_03/…/…ed_spans``, at
    least 6 characters of it); else ``…`` and the last components; else its tail.
    """
    if len(name) <= width:
        return name
    lead = '/' if name.startswith('/') else ''
    parts = name.strip('/').split('/')
    for k in range(len(parts) - 2, 0, -1):
        cand = f'{lead}{parts[0]}/…/{"/".join(parts[-k:])}'
        if len(cand) <= width:
            return cand
    head = f'{lead}{parts[0]}/…/…'
    if len(parts) > 2 and width - len(head) >= 6:
        return head + parts[-1][len(head) - width :]
    for k in range(len(parts) - 1, 0, -1):
        cand = f'…/{"/".join(parts[-k:])}'
        if len(cand) <= width:
            return cand
    return '…' + name[len(name) - width + 1 :] if width > 1 else name[:width]


def clip(text: str, width: int) -> str:
    """``text`` in at most ``width`` characters, ``…`` marking a cut."""
    return text if len(text) <= width else text[: max(width - 1, 0)] + '…'


Shorten = Callable[[str, int], str]


def text_table(
    header: Sequence[str] | None,
    rows: Iterable[Sequence[str]],
    left: int = 1,
    align: str = '',
    *,
    indent: str = '',
    fit: Sequence[tuple[int, Shorten, int]] = (),
) -> list[str]:
    """Columns sized to their content: the first ``left`` columns left-aligned, the others
    right-aligned, unless ``align`` gives one ``l`` / ``r`` per column. Lines are
    ``indent`` + the cells two spaces apart; when wider than :data:`WIDTH`, the columns of
    ``fit`` (index, shortener, narrowest width), in turn, are narrowed to make them fit."""
    table = ([] if header is None else [list(header)]) + [list(r) for r in rows]
    if not table:
        return []
    ncol = len(table[0])
    align = align or 'l' * left + 'r' * (ncol - left)

    def widths() -> list[int]:
        return [max(len(r[i]) for r in table) for i in range(ncol)]

    for col, shorten, narrowest in fit:
        w = widths()
        excess = len(indent) + sum(w) + 2 * (ncol - 1) - WIDTH
        if excess <= 0:
            break
        target = max(w[col] - excess, narrowest)
        for r in table[1 if header is not None else 0 :]:
            r[col] = shorten(r[col], target)
    w = widths()
    return [
        indent
        + '  '.join(c.ljust(n) if a == 'l' else c.rjust(n) for c, n, a in zip(r, w, align)).rstrip()
        for r in table
    ]
