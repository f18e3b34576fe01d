"""The layout of a CSV file of samples: delimiter, decimal mark, header, units, columns.

What researchers export -- LabChart, PhysioNet's CSV export, Excel, pandas ``to_csv``,
MATLAB ``writematrix`` / ``writetable``, numpy ``savetxt`` -- differs in ways this module
takes in, so that `bcg_nodes.core.bp_import.stream_csv` reads any of them the same:

* the delimiter: tab, ``;``, ``,`` or runs of blanks, detected from the first lines
  (`CsvText`: a count-based rule), and a decimal comma with any delimiter but ``,``
  (``1,5;80,2``); a UTF-8 BOM (the caller opens the file as ``utf-8-sig``);
* blank lines and ``#`` comment lines anywhere; a header written as the comment right
  before the first row (``savetxt``'s ``# time,p0``);
* LabChart's ``Key=`` lines (``ChannelTitle=``, ``UnitName=``) before the data;
* a header or none (the columns are then named by number, ``1``, ``2``, ...); quoted
  fields (``"time [s]"``, PhysioNet's ``'ABP'``); units in the header as ``name [unit]``,
  ``name (unit)`` or ``name_unit`` (``t_ms``, ``p0_kPa``: a known unit only), or in a row
  of units right under it (PhysioNet's ``'seconds','mmHg'``);
* which column is the time and which the pressure, when the caller does not say
  (`choose_columns`).

Errors are `bcg_nodes.core.errors.InputError`, one line naming the line and the column, and
the ``bcg import csv`` flag that fixes them (``--columns``, ``--unit``, ``--fs``,
``--time-column``).
"""

from __future__ import annotations

import csv
import itertools
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import IO, Any

from bcg_nodes.core.errors import InputError
from bcg_nodes.core.units import PRESSURE_UNITS, UnknownUnitError, pressure_unit

__all__ = [
    'DELIMITERS',
    'MISSING',
    'SNIFF_LINES',
    'TIME_UNITS',
    'Column',
    'CsvText',
    'Layout',
    'choose_columns',
    'column_unit',
    'not_a_number',
    'number',
    'read_layout',
    'time_scale',
]

DELIMITERS: dict[str, str] = {'\t': 'tab', ';': 'semicolon', ',': 'comma', ' ': 'blanks'}
"""The delimiters detected, in the order tried (``' '``: any run of blanks and tabs)."""

SNIFF_LINES = 20
"""Lines (neither blank nor comments) the delimiter and the decimal mark are read from."""

TIME_UNITS: dict[str, float] = {'s': 1.0, 'ms': 1e-3}
"""Time units, s per unit."""

_TIME_ALIASES = {
    's': 's',
    'sec': 's',
    'secs': 's',
    'second': 's',
    'seconds': 's',
    'ms': 'ms',
    'msec': 'ms',
    'millisecond': 'ms',
    'milliseconds': 'ms',
}
_TIME_NAMES = ('time', 't')
MISSING = frozenset({'', 'nan', 'na', 'n/a', 'null', 'none', '-'})
"""Cells that are a missing sample (lower-cased)."""

_HEADER_FIELD = re.compile(
    r'^\s*(?P<name>[^\[\(]*?)\s*(?:[\[\(]\s*(?P<unit>[^\]\)]*?)\s*[\]\)])?\s*$'
)
_SUFFIX_UNIT = re.compile(r'(?P<name>.+?)_(?P<unit>[A-Za-z]+)')
_BLANK_FIELD = re.compile(r'"([^"]*)"|([^\s\[\(]+(?:\s*[\[\(][^\]\)]*[\]\)])?)')
_DECIMAL_COMMA = re.compile(r'[+-]?\d*,\d+(?:[eE][+-]?\d+)?')
_KEY = re.compile(r'\s*[A-Za-z]+=(?:\s|$)')  # LabChart's 'Interval=\t0.001 s' lines
_CLOCK = re.compile(r'\d+:\d\d(?::\d\d)?(?:[.,]\d*)?')


def _unquote(text: str) -> str:
    """`text` stripped, without one pair of enclosing quotes (``'ABP'``, ``"time [s]"``)."""
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in '\'"':
        return t[1:-1].strip()
    return t


def number(cell: str, decimal: str = '.') -> float | None:
    """The cell as a float (a decimal comma read as ``decimal=','``), or None if it is not
    a number; quotes around it are ignored."""
    text = cell.strip()
    if decimal == ',':
        text = text.replace(',', '.')
    try:
        return float(text)
    except ValueError:
        pass
    unquoted = _unquote(text)
    if unquoted == text:
        return None
    return number(unquoted, '.')


def not_a_number(cell: str) -> str:
    """Why `cell` is not a number, as the end of an error message."""
    if _CLOCK.fullmatch(_unquote(cell)):
        return (
            f'{cell!r} is not a number but a clock time: export the elapsed time in seconds, '
            'or leave the time out and pass --fs'
        )
    return f'{cell!r} is not a number'


def _is_unit(text: str) -> bool:
    if text.lower() in _TIME_ALIASES:
        return True
    try:
        pressure_unit(text)
    except UnknownUnitError:
        return False
    return True


def _blank_fields(line: str) -> list[str]:
    """The fields of a blank-separated line: quoted fields whole, ``name [unit]`` as one."""
    return [
        a if a or b == '' else b for a, b in (m.groups('') for m in _BLANK_FIELD.finditer(line))
    ]


def _one_field(line: str) -> list[str]:
    return [line.strip()]


def _count(line: str, delimiter: str) -> int:
    if delimiter == ' ':
        return len(_blank_fields(line))
    try:
        return len(next(csv.reader([line], delimiter=delimiter), []))
    except csv.Error:
        return 0


def _sniff(lines: Sequence[str]) -> str | None:
    """The delimiter of `lines` (the first the header), or None for one column.

    The first of `DELIMITERS` that splits the first line into more than one field and
    into as many as it splits most of the others (all of them, on a tie) into."""
    if not lines:
        return ','
    for d in DELIMITERS:
        counts = [_count(line, d) for line in lines]
        rest = counts[1:] or counts
        most = max(rest.count(c) for c in set(rest))
        if counts[0] > 1 and rest.count(counts[0]) == most:
            return d
    return None


class CsvText:
    """A CSV file's rows as (line number, fields), blank and ``#`` comment lines skipped.

    The delimiter, unless given, is detected by a count-based rule on the first
    `SNIFF_LINES` rows (`DELIMITERS` in order): the first that splits the first row into
    more than one field, and into as many as it splits most of the others. None does: one
    column. The decimal mark is a comma when the delimiter is not one and a cell of those
    rows reads like ``80,2``. Text that is not UTF-8 or not CSV raises naming the line.

    Attributes
    ----------
    delimiter : str or None
        The delimiter (``' '``: runs of blanks; None: one column).
    decimal : str
        ``'.'`` or ``','``.
    comment : tuple of (int, list of str) or None
        The line number and fields of the comment line right before the last row given.
    """

    def __init__(self, fh: IO[str], name: str, delimiter: str | None = None) -> None:
        self.name, self.comment = name, None
        head: list[str] = []
        content: list[str] = []
        while len(content) < SNIFF_LINES:
            try:
                line = fh.readline()
            except UnicodeDecodeError as e:
                raise self._unreadable(len(head) + 1, e) from None
            if not line:
                break
            head.append(line)
            if line.strip() and not line.lstrip().startswith('#') and not _KEY.match(line):
                content.append(line)
        self.delimiter = _sniff(content) if delimiter is None else delimiter
        self.decimal = '.'
        if self.delimiter != ',':
            cells = (c for line in content for c in self._split(line))
            if any(_DECIMAL_COMMA.fullmatch(c.strip()) for c in cells):
                self.decimal = ','
        self._lines = itertools.chain(head, fh)
        self._reader: Any = None  # the csv reader, once reading

    @property
    def described(self) -> str:
        """The delimiter and decimal mark in words, e.g. ``'semicolon-separated, decimal
        comma'``."""
        what = 'one column' if self.delimiter is None else f'{DELIMITERS[self.delimiter]}-separated'
        return what + (', decimal comma' if self.decimal == ',' else '')

    def _split(self, line: str) -> list[str]:
        if self.delimiter is None:
            return _one_field(line)
        if self.delimiter == ' ':
            return _blank_fields(line)
        try:
            return next(csv.reader([line], delimiter=self.delimiter), [])
        except csv.Error:
            return []

    def _unreadable(self, line: int, e: Exception) -> InputError:
        what = 'not UTF-8 text' if isinstance(e, UnicodeDecodeError) else 'not CSV'
        said = ' '.join(str(e).split()) or type(e).__name__
        said = said if len(said) <= 200 else said[:197] + '...'
        return InputError(f'{self.name}: line {line}: {what} ({said}); is it the right file?')

    def _raw(self) -> Iterator[tuple[int, list[str], bool]]:
        """(line number, fields, is a comment) of every line that is not blank."""
        if self.delimiter in (None, ' '):
            for n, line in enumerate(self._lines, 1):
                text = line.strip()
                if not text:
                    continue
                comment = text.startswith('#')
                yield n, self._split(text[1:] if comment else text), comment
            return
        reader = csv.reader(self._lines, delimiter=self.delimiter)
        self._reader = reader
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            comment = row[0].lstrip().startswith('#')
            if comment:
                row[0] = row[0].lstrip()[1:]
            yield reader.line_num, row, comment

    def rows(self) -> Iterator[tuple[int, list[str]]]:
        """(line number, fields) of the lines that are neither blank nor comments."""
        raw, line = self._raw(), 0
        while True:
            try:
                line, row, comment = next(raw)
            except StopIteration:
                return
            except (UnicodeDecodeError, csv.Error) as e:
                at = (self._reader.line_num if self._reader is not None else 0) or line + 1
                raise self._unreadable(at, e) from None
            if comment:
                self.comment = (line, row)
                continue
            yield line, row
            self.comment = None


@dataclass(frozen=True)
class Column:
    """One column of a CSV file.

    Attributes
    ----------
    name : str
        Its name, lower-cased, without the unit (``'p0'`` of ``P0 [mmHg]``; ``'2'`` for the
        second column of a file without a header).
    label : str
        The header field as written (unquoted), matched too by ``--columns``.
    unit : str or None
        The unit its header gives, as written (None: none given).
    """

    name: str
    label: str
    unit: str | None = None

    @property
    def is_time(self) -> bool:
        """Named ``time`` / ``t`` (or with the word ``time``), or in a time unit."""
        unit = (self.unit or '').lower()
        return self.name in _TIME_NAMES or 'time' in self.name.split() or unit in _TIME_ALIASES

    @property
    def may_be_pressure(self) -> bool:
        """Not time, named (not pandas' index), and in a pressure unit or none."""
        return bool(self.label) and not self.is_time and (self.unit is None or _is_unit(self.unit))


@dataclass(frozen=True)
class Layout:
    """A CSV file's columns and where its data starts.

    Attributes
    ----------
    columns : tuple of Column
    header_line : int
        The line of the header (of the first data row if there is none), 1-based.
    headerless : bool
        True when the file has no header (the columns are named ``1``, ``2``, ...).
    """

    columns: tuple[Column, ...]
    header_line: int
    headerless: bool = False

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def index(self, wanted: str, role: str, flag: str) -> int:
        """The index of the column named (or labelled) `wanted` for `role`; else an error
        naming the columns and the `flag` that chose it."""
        key = _unquote(wanted).lower()
        for i, c in enumerate(self.columns):
            if key in (c.name, c.label.lower()):
                return i
        raise InputError(
            f'line {self.header_line}: no column {wanted!r} for {role} ({flag}); the columns '
            f'are {self.names}'
        )


def _header_column(field: str, line: int, k: int) -> Column:
    """The `k`-th column (1-based) by its header `field`; an empty one (pandas' index) is
    named by its number."""
    label = _unquote(field)
    if not label:
        return Column(str(k), '')
    m = _HEADER_FIELD.match(label)
    if m is None or not m['name']:
        raise InputError(f'line {line}: header field {field!r} is not "name" or "name [unit]"')
    name, unit = m['name'], m['unit'] or None
    suffix = _SUFFIX_UNIT.fullmatch(name)
    if unit is None and suffix is not None and _is_unit(suffix['unit']):
        name, unit = suffix['name'], suffix['unit']
    return Column(name.lower(), label, unit)


def _numeric(row: list[str], decimal: str) -> bool:
    """Every field a number or a missing sample."""
    return all(c.strip().lower() in MISSING or number(c, decimal) is not None for c in row)


def _header(row: list[str], line: int) -> list[Column]:
    columns = [_header_column(f, line, k) for k, f in enumerate(row, 1)]
    names = [c.name for c in columns]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f'line {line}: duplicate column name(s) {dup}')
    return columns


def _labchart(
    first: tuple[int, list[str]], rows: Iterator[tuple[int, list[str]]]
) -> tuple[Layout, Iterator[tuple[int, list[str]]]]:
    """The layout of a LabChart text export: ``Key=`` lines (``ChannelTitle=``,
    ``UnitName=``, ``Interval=``), then rows of time (s) and the channels."""
    keys: dict[str, list[str]] = {}
    line, row = first
    item: tuple[int, list[str]] | None = first
    while item is not None and _KEY.match(item[1][0] + ' '):
        keys[item[1][0].strip()[:-1].lower()] = [c.strip() for c in item[1][1:]]
        item = next(rows, None)
    titles = keys.get('channeltitle', [])
    units = keys.get('unitname', [])
    columns = [
        Column(
            t.lower() or f'channel {k}', t or f'channel {k}', (units[k - 1 : k] or [''])[0] or None
        )
        for k, t in enumerate(titles, 1)
    ]
    if item is not None and len(item[1]) == len(columns) + 1:  # the time column first
        columns.insert(0, Column('time', 'time', 's'))
    if not columns:
        raise InputError(
            f'line {line}: "{row[0]}" lines but no ChannelTitle= line naming the channels'
        )
    names = [c.name for c in columns]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f'line {line}: duplicate channel title(s) {dup}')
    rest = itertools.chain([item], rows) if item is not None else rows
    return Layout(tuple(columns), line), rest


def read_layout(text: CsvText) -> tuple[Layout, Iterator[tuple[int, list[str]]]]:
    """The layout of `text` and its data rows (line number, fields), from the first.

    The first row is the header unless every field of it is a number (or missing): then the
    comment line right before it is the header if it has as many fields and none is a
    number (numpy ``savetxt``), else there is none. A row right under the header whose
    fields are none of them numbers, one at least a unit (``'seconds','mmHg'``), gives the
    units of the columns whose header field has none. A LabChart text export's ``Key=``
    lines name the channels (``ChannelTitle=``) and their units (``UnitName=``).
    """
    rows = text.rows()
    first = next(rows, None)
    if first is None:
        raise InputError(f'{text.name}: empty file (no header line)')
    line, row = first
    if _KEY.match(row[0] + ' '):
        return _labchart(first, rows)
    if _numeric(row, text.decimal):
        comment = text.comment
        if (
            comment is not None
            and len(comment[1]) == len(row)
            and not any(number(c) is not None for c in comment[1])
        ):
            layout = Layout(tuple(_header(comment[1], comment[0])), comment[0])
        else:
            names = [Column(str(k), str(k)) for k in range(1, len(row) + 1)]
            layout = Layout(tuple(names), line, headerless=True)
        return layout, itertools.chain([first], rows)
    columns = _header(row, line)
    second = next(rows, None)
    if second is None:
        return Layout(tuple(columns), line), rows
    units = [_unquote(c) for c in second[1]]
    if (
        len(units) == len(columns)
        and all(u and number(u) is None for u in units)
        and any(_is_unit(u) for u in units)
    ):
        columns = [c if c.unit else Column(c.name, c.label, u) for c, u in zip(columns, units)]
        return Layout(tuple(columns), line), rows
    return Layout(tuple(columns), line), itertools.chain([second], rows)


def choose_columns(
    layout: Layout,
    columns: Sequence[str] | None,
    time_column: str | None,
    fs: float | None,
    name: str,
) -> tuple[list[int], int | None]:
    """(indices of the pressure columns, index of the time column or None).

    Parameters
    ----------
    layout : Layout
    columns : sequence of str, optional
        One or three pressure columns by name (``--columns``). None: the one column that
        may be a pressure (not time, a pressure unit or none; if there is none, not time),
        or ``p0, p1, p2`` if those are the candidates; several others are an error listing
        them.
    time_column : str, optional
        The time column (``--time-column``). None: with `fs`, none; else the column named
        ``time`` / ``t`` or in a time unit, or the first of a file without a header and
        more than one column.
    fs : float, optional
        The sample rate given (``--fs``).
    name : str
        The file, for the messages.
    """
    cols = layout.columns
    t_idx = None
    if time_column is not None:
        t_idx = layout.index(time_column, 'time', '--time-column')
    elif fs is None:
        found = [i for i, c in enumerate(cols) if c.is_time]
        if layout.headerless and len(cols) > 1:
            found = [0]
        if not found:
            raise InputError(
                f'{name}: no time column (named time or t, or in s or ms) and no sample '
                'rate: pass --fs or --time-column'
            )
        t_idx = found[0]
    if columns is not None:
        wanted = list(columns)
        if len(wanted) not in (1, 3):
            raise InputError(
                f'--columns: give one name (P0) or three (P0, P1, P2), got {",".join(wanted)}'
            )
        return [layout.index(w, 'pressure', '--columns') for w in wanted], t_idx
    candidates = [i for i, c in enumerate(cols) if i != t_idx and c.may_be_pressure]
    if not candidates:  # then the one column left, to name its unknown unit
        candidates = [i for i, c in enumerate(cols) if i != t_idx and not c.is_time]
    names = [cols[i].name for i in candidates]
    if len(candidates) == 1:
        return candidates, t_idx
    if sorted(names) == ['p0', 'p1', 'p2']:
        return [candidates[names.index(s)] for s in ('p0', 'p1', 'p2')], t_idx
    listed = ', '.join(repr(cols[i].label) for i in candidates)
    if not candidates:
        raise InputError(
            f'{name}: no column that may be a pressure (not time, in a pressure unit or '
            f'none); the columns are {layout.names}'
        )
    numbered = ' (no header: the columns are numbered from 1)' if layout.headerless else ''
    raise InputError(
        f'{name}: {len(candidates)} columns may be the pressure: {listed}{numbered}; pass '
        '--columns with one of them (or three, comma-separated, for P0,P1,P2)'
    )


def column_unit(column: Column, unit: str | None, header_line: int) -> str:
    """The pressure unit of `column`: its header's or `unit` (``--unit``); both must agree."""
    if column.unit is None and unit is None:
        raise InputError(
            f'line {header_line}: column {column.name!r} has no unit: pass --unit or write '
            f'it in the header, e.g. "{column.name} [mmHg]"; allowed units: '
            f'{", ".join(PRESSURE_UNITS)}'
        )
    try:
        col_unit = pressure_unit(column.unit if column.unit is not None else unit)
        if column.unit is not None and unit is not None and pressure_unit(unit) != col_unit:
            raise InputError(
                f'line {header_line}: column {column.name!r} is in {column.unit} by its header '
                f'but --unit {unit} was passed: drop --unit or correct the header'
            )
    except UnknownUnitError as e:
        raise InputError(f'line {header_line}: column {column.name!r}: {e}') from None
    return col_unit


def time_scale(column: Column, header_line: int) -> float:
    """Seconds per unit of the time `column` (s when its header gives no unit)."""
    unit = _TIME_ALIASES.get((column.unit or 's').lower())
    if unit is None:
        raise InputError(
            f'line {header_line}: time unit {column.unit!r} is not one of {", ".join(TIME_UNITS)}'
        )
    return TIME_UNITS[unit]
