"""The per-beat table (core/beat_table.py): one row per beat, fixed columns, empty cells for
missing waves, read back by the csv module and numpy; the same rows from BeatRecords and from
the BeatFeatures messages of a bag."""

from __future__ import annotations

import csv
import dataclasses
import io
import math

import numpy as np
import pytest

import bcg_msgs_py as bm
from bcg_nodes.bags import write_features
from bcg_nodes.core.analysis import BeatRecord, analyse
from bcg_nodes.core.beat_table import (
    DISPLAY_UNITS,
    SIGNAL_FIELDS,
    beat_row,
    beat_rows,
    columns,
    table_csv,
)
from bcg_nodes.core.pipeline import run_model
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.core.waves import SCALE, SIGNALS, detect_waves
from bcg_nodes.topics import BEATS

pytestmark = pytest.mark.unit

FS = 250.0
# printed precision of each kind of column (half a unit in the last printed place, or
# relative for the 6 significant digits of the amplitudes)
_ABS = {'onset_s': 5e-7, 'duration_s': 5e-7, 'heart_rate_bpm': 5e-4}


@pytest.fixture(scope='module')
def records() -> list[BeatRecord]:
    """Real beats of the model (20 s at 250 Hz), a NaN run in the scale displacement
    (invalid beats, with the reason), and one beat whose scale K is missing."""
    waves = simulate(Subject(), FS, 20.0, first_onset=0.3)
    sim = run_model(waves.p0, waves.p1, waves.p2, FS)
    scale = sim.scale_displacement.copy()
    scale[int(8.0 * FS) : int(8.3 * FS)] = np.nan
    beats, _ = analyse(FS, sim.p0, scale, sim.wrist_acceleration, sim.force)
    # a beat of the analysis with its scale signal replaced by one that has no K valley
    t = (np.arange(800) - 50) / FS
    two = -1e-6 * np.exp(-0.5 * ((t - 0.04) / 0.012) ** 2)
    two += 2e-6 * np.exp(-0.5 * ((t - 0.12) / 0.012) ** 2)
    no_k = dataclasses.replace(beats[2], scale=detect_waves(two, FS, 50, SCALE))
    assert not no_k.scale.waves[2].found
    return [*beats[:2], no_k, *beats[3:]]


def _expected(record: BeatRecord, column: str) -> float | None:
    """The value a column should hold, computed here from the record's own fields."""
    simple = {
        'beat_index': record.beat_index,
        'onset_s': record.onset_time,
        'duration_s': record.duration,
        'heart_rate_bpm': 60.0 / record.duration,
        'valid': 1 if record.valid else 0,
    }
    if column in simple:
        return simple[column]
    field, label, kind, *_ = column.split('_')
    result = getattr(record, field)
    wave = next(w for w in result.waves if w.label == label)
    if not wave.found:
        return None
    if kind == 'time':
        return wave.time_after_onset * 1e3
    return wave.amplitude * DISPLAY_UNITS[result.unit].factor


def _close(column: str, got: float, want: float) -> bool:
    if column.endswith('_time_ms'):
        return abs(got - want) <= 5e-4
    if column in _ABS:
        return abs(got - want) <= _ABS[column]
    if column in ('beat_index', 'valid'):
        return got == want
    return math.isclose(got, want, rel_tol=5e-6, abs_tol=0.0)  # 6 significant digits


def test_columns_are_in_the_documented_order():
    names = columns()
    assert names[:4] == ('beat_index', 'onset_s', 'duration_s', 'heart_rate_bpm')
    assert names[-2:] == ('valid', 'reason')
    assert columns(subject=True) == ('subject', *names)
    assert SIGNAL_FIELDS == ('scale', 'wrist', 'force')
    waves = [c for c in names[4:-2]]
    assert waves[:6] == [
        'scale_I_time_ms',
        'scale_I_amplitude_um',
        'scale_J_time_ms',
        'scale_J_amplitude_um',
        'scale_K_time_ms',
        'scale_K_amplitude_um',
    ]
    assert [c for c in waves if c.startswith('wrist_')][::2] == [
        'wrist_J_time_ms',
        'wrist_K_time_ms',
        'wrist_L_time_ms',
    ]
    assert waves[-2:] == ['force_K_time_ms', 'force_K_amplitude_N']
    assert 'wrist_L_amplitude_mm_s2' in waves
    assert all(c.isascii() for c in names)
    assert len(waves) == 2 * sum(len(SIGNALS[f].waves) for f in SIGNAL_FIELDS)


def test_csv_read_back_by_the_csv_module_equals_the_beats(records, tmp_path):
    path = tmp_path / 'beats.csv'
    path.write_text(table_csv(beat_rows(records)), encoding='utf-8')
    with open(path, newline='', encoding='utf-8') as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == columns()
        rows = list(reader)
    assert len(rows) == len(records)
    invalid = [r for r in records if not r.valid]
    assert invalid, 'the NaN run makes beats invalid'
    empties = 0
    for row, record in zip(rows, records):
        for column in columns()[:-1]:
            want = _expected(record, column)
            if want is None:
                assert row[column] == '', (record.beat_index, column)
                empties += 1
            else:
                assert row[column] not in ('', 'nan'), (record.beat_index, column)
                assert _close(column, float(row[column]), want), (column, row[column], want)
        assert row['reason'] == ('' if record.valid else record.invalid_reason)
        if not record.valid:
            assert 'non-finite scale_displacement samples' in row['reason']
    assert empties >= 2  # the scale K time and amplitude of the beat without K


def test_csv_read_by_numpy_genfromtxt_with_names(records):
    text = table_csv(beat_rows(records))
    table = np.genfromtxt(
        io.StringIO(text), delimiter=',', names=True, dtype=None, encoding='utf-8'
    )
    assert table.dtype.names == columns()
    assert table.shape == (len(records),)
    np.testing.assert_array_equal(table['beat_index'], [r.beat_index for r in records])
    np.testing.assert_array_equal(table['valid'], [int(r.valid) for r in records])
    k = table['scale_K_time_ms']
    found = [r.scale.waves[2].found for r in records]
    assert np.isnan(k[~np.asarray(found)]).all() and np.isfinite(k[np.asarray(found)]).all()
    np.testing.assert_allclose(
        table['wrist_J_amplitude_mm_s2'],
        [r.wrist.waves[0].amplitude * 1e3 for r in records],
        rtol=5e-6,
    )


def test_one_conversion_for_records_and_the_beat_messages_of_a_bag(records, tmp_path):
    bag = tmp_path / 'beats'
    with bm.BagWriter(bag) as writer:
        write_features(writer, records, namespace='/subject_07')
    messages = [m.msg for m in bm.read_messages(bag, ['/subject_07' + BEATS])]
    assert len(messages) == len(records)
    from_messages = table_csv(beat_rows(messages, 'subject_07'), subject=True)
    from_records = table_csv(beat_rows(records, 'subject_07'), subject=True)
    assert from_messages == from_records
    assert from_records.splitlines()[1].startswith('subject_07,')


def test_a_signal_in_another_unit_or_with_unknown_waves_is_refused(records):
    beat = records[0]
    other_unit = dataclasses.replace(beat, wrist=dataclasses.replace(beat.wrist, unit='m'))
    with pytest.raises(ValueError, match="wrist is in 'm'"):
        beat_row(other_unit)
    waves = (dataclasses.replace(beat.scale.waves[0], label='Q'), *beat.scale.waves[1:])
    renamed = dataclasses.replace(beat, scale=dataclasses.replace(beat.scale, waves=waves))
    with pytest.raises(ValueError, match=r"scale waves \['Q'\]"):
        beat_row(renamed)
