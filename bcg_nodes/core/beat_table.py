"""The per-beat table: one row per beat, in fixed columns and display units.

What ``bcg features --csv`` writes, for tools that read tables (pandas, numpy, R,
spreadsheets), as NeuroKit2 and BioSPPy give their per-beat results. One conversion,
:func:`beat_row`, serves the beats of the offline core
(:class:`~bcg_nodes.core.analysis.BeatRecord`) and the ``bcg_msgs/BeatFeatures`` messages
the graph publishes on ``/bcg/beats`` (read back from a bag or received live): both have
the same field names.

Columns, in this order (:func:`columns`):

========================================  ==================================================
column                                    value
========================================  ==================================================
``subject``                               the namespace (only in a table of several subjects,
                                          or when one is named)
``beat_index``                            the beat's number in its analysis (integer)
``onset_s``                               onset, s since the stream's first sample
``duration_s``                            onset to next onset (s)
``heart_rate_bpm``                        60 / duration_s
``<signal>_<wave>_time_ms``               the wave's time after the onset (ms)
``<signal>_<wave>_amplitude_<unit>``      the signal's value at the wave: ``um`` (µm, scale
                                          displacement), ``mm_s2`` (mm/s², wrist
                                          acceleration), ``N`` (force)
``valid``                                 1 for a valid beat, 0 for an invalid one
``reason``                                why the beat is invalid; empty when valid
========================================  ==================================================

Signals in :data:`SIGNAL_FIELDS` order (scale, wrist, force), waves in their detection
order: scale I, J, K; wrist J, K, L; force I, J, K (:data:`~bcg_nodes.core.waves.SIGNALS`).
A wave that was not found is an empty cell (None in a row), never 0 or ``nan``. Column names
are ASCII, so the first line of the CSV is a plain header (``numpy.genfromtxt(names=True)``,
``pandas.read_csv``). Printed precision (:func:`format_cell`): ``onset_s`` and
``duration_s`` 1 µs, ``heart_rate_bpm`` 0.001 bpm, times 0.001 ms, amplitudes 6 significant
digits.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from bcg_nodes.core.waves import SIGNALS

__all__ = [
    'DISPLAY_UNITS',
    'SIGNAL_FIELDS',
    'DisplayUnit',
    'beat_row',
    'beat_rows',
    'columns',
    'format_cell',
    'table_csv',
]

SIGNAL_FIELDS: tuple[str, ...] = tuple(SIGNALS)
"""The one order of the signals (beat fields), everywhere: ``('scale', 'wrist', 'force')``."""

Cell = float | int | str | None
"""One value of a row: a number in the column's unit, the reason text, or None (empty)."""


@dataclass(frozen=True)
class DisplayUnit:
    """How a table shows an SI unit: value_shown = ``factor`` * SI value, labelled ``label``
    in text tables and ``ascii`` in column names."""

    factor: float
    label: str
    ascii: str


DISPLAY_UNITS: Mapping[str, DisplayUnit] = {
    'm': DisplayUnit(1e6, 'µm', 'um'),
    'm/s^2': DisplayUnit(1e3, 'mm/s²', 'mm_s2'),
    'N': DisplayUnit(1.0, 'N', 'N'),
}
"""SI unit of a signal (``SignalWaves.unit``) -> its unit in tables."""

_HEAD = ('beat_index', 'onset_s', 'duration_s', 'heart_rate_bpm')
_TAIL = ('valid', 'reason')


def _wave_columns(field: str, label: str) -> tuple[str, str]:
    unit = DISPLAY_UNITS[SIGNALS[field].unit].ascii
    return f'{field}_{label}_time_ms', f'{field}_{label}_amplitude_{unit}'


_WAVES: tuple[tuple[str, str, str, str], ...] = tuple(
    (field, w.label, *_wave_columns(field, w.label))
    for field in SIGNAL_FIELDS
    for w in SIGNALS[field].waves
)
"""(signal field, wave label, time column, amplitude column), in column order."""


def columns(subject: bool = False) -> tuple[str, ...]:
    """The column names in order; ``subject`` first when ``subject`` is true."""
    return (
        *(('subject',) if subject else ()),
        *_HEAD,
        *(c for _, _, t, a in _WAVES for c in (t, a)),
        *_TAIL,
    )


def _finite(value: float, factor: float = 1.0) -> float | None:
    value = float(value)
    return value * factor if math.isfinite(value) else None


def beat_row(beat: Any, subject: str | None = None) -> dict[str, Cell]:
    """One beat as a row: column name -> value in the column's unit (None: empty).

    Parameters
    ----------
    beat : BeatRecord or bcg_msgs/BeatFeatures message
        Anything with ``beat_index``, ``onset_time`` (s), ``duration`` (s), ``valid``,
        ``invalid_reason`` and per signal field a ``unit`` and ``waves`` (``label``,
        ``found``, ``time_after_onset`` s, ``amplitude`` in the signal's SI unit).
    subject : str, optional
        The ``subject`` column's value; no such column when None.

    Raises
    ------
    ValueError
        A signal is in another unit than its column's, or has a wave the table has no
        column for (a changed detector specification).
    """
    duration = float(beat.duration)
    row: dict[str, Cell] = {} if subject is None else {'subject': subject}
    row.update(
        beat_index=int(beat.beat_index),
        onset_s=_finite(beat.onset_time),
        duration_s=_finite(duration),
        heart_rate_bpm=60.0 / duration if math.isfinite(duration) and duration > 0 else None,
    )
    for field in SIGNAL_FIELDS:
        result = getattr(beat, field)
        if result.unit != SIGNALS[field].unit:
            raise ValueError(
                f'beat {row["beat_index"]}: {field} is in {result.unit!r}, '
                f'the table in {SIGNALS[field].unit!r}'
            )
        unknown = {w.label for w in result.waves} - {w.label for w in SIGNALS[field].waves}
        if unknown:
            raise ValueError(f'the table has no columns for {field} waves {sorted(unknown)}')
    for field, label, time_col, amp_col in _WAVES:
        wave = next((w for w in getattr(beat, field).waves if w.label == label), None)
        found = wave is not None and bool(wave.found)
        factor = DISPLAY_UNITS[SIGNALS[field].unit].factor
        row[time_col] = _finite(wave.time_after_onset, 1e3) if found else None
        row[amp_col] = _finite(wave.amplitude, factor) if found else None
    row['valid'] = 1 if beat.valid else 0
    row['reason'] = '' if beat.valid else str(beat.invalid_reason)
    return row


def beat_rows(beats: Iterable[Any], subject: str | None = None) -> list[dict[str, Cell]]:
    """:func:`beat_row` of each beat, in the given order."""
    return [beat_row(b, subject) for b in beats]


def format_cell(column: str, value: Cell) -> str:
    """A cell as the CSV prints it (precision in the module docstring; None -> '')."""
    if value is None:
        return ''
    if column in ('subject', 'reason'):
        return str(value)
    if column in ('beat_index', 'valid'):
        return str(int(value))
    if column in ('onset_s', 'duration_s'):
        return f'{float(value):.6f}'
    if column == 'heart_rate_bpm' or column.endswith('_time_ms'):
        return f'{float(value):.3f}'
    return f'{float(value):.6g}'


def table_csv(rows: Iterable[Mapping[str, Cell]], subject: bool = False) -> str:
    """The rows as CSV text: a header line of :func:`columns`, then one line per row
    (``\\n`` line ends; a reason holding a comma or quote is quoted, RFC 4180)."""
    names = columns(subject)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(names)
    for row in rows:
        writer.writerow([format_cell(c, row.get(c)) for c in names])
    return out.getvalue()
