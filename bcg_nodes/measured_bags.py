"""Measured-like recordings in bags: what ``bcg import`` leaves, with the truth beside it.

:func:`write_measured_like` writes a :class:`bcg_nodes.core.measured_like.MeasuredLike` the
way an imported measured recording with BP looks (``bcg import csv|wfdb --signal ...``), so
that every tool that reads measured recordings (``bcg compare``, ``bcg fit``, the measured
analysis, ``bcg info`` / ``echo``) takes it as it takes a real one:

=================================  ===========================  ============================
topic                              type                         content
=================================  ===========================  ============================
``/bp/aortic``                     bcg_msgs/PressureChunk       P0, P1, P2 (Pa)
``/measured/scale_displacement``   bcg_msgs/SignalChunk         scale displacement x5 (m)
``/measured/wrist_acceleration``   bcg_msgs/SignalChunk         head-to-foot wrist acc. (m/s^2)
``/measured/ecg``                  bcg_msgs/SignalChunk         ECG (V)
=================================  ===========================  ============================

One sample grid (one rate, ``first_sample_index`` from 0, the same stamps) for every topic;
the descriptions in ``custom_data`` :data:`bcg_msgs_py.measured.MEASURED_KEY` as the import
writes them (a channel the preset quantises is stored as its ADC counts times the gain, SI,
with ``source_unit`` ``'counts'`` and the ``gain``, as an import of raw counts stores it); the
movement bursts as flagged spans (``limb_bcg.flagged_spans``, reason ``'movement'``).

What an import cannot know is in ``custom_data`` :data:`TRUTH_KEY` (JSON, SI, sample indices
of the grid), and ``limb_bcg.source`` says the recording is synthetic::

    {"synthetic": true, "generator": "bcg_nodes.core.measured_like.make_measured_like",
     "preset": "MODERATE", "seed": 0, "fs_hz": 500.0, "n_samples": 20000,
     "body": {all 17 BodyParams}, "body_changed": {"c14": 1320.0, ...},
     "table1": {the Table 1 values of the changed ones},
     "onsets": [...], "r_peaks": [...], "scale_j": [...], "wrist_j": [...],
     "counts": {"onsets": K, "r_peaks": K, "scale_j": ..., "wrist_j": ..., "movement": M},
     "movement": [{"start": a, "stop": b, "reason": "movement"}], "noise": {...},
     "description": {MeasuredLike.describe()}}

(``onsets`` exact feet of P0, ``r_peaks`` the ECG's R peaks, ``scale_j`` / ``wrist_j`` the
J waves of the noise-free BCG: fractional sample indices, null where a beat has none.)
:func:`read_truth` reads it back.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_msgs_py.measured import write_measured
from bcg_msgs_py.spans import FLAGGED_SPANS_KEY, spans_to_json
from bcg_nodes.bags import write_pressure_stream
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.measured_like import MeasuredLike
from bcg_nodes.topics import MEASURED_ECG, MEASURED_SCALE, MEASURED_WRIST, namespaced

__all__ = ['TRUTH_KEY', 'measured_like_streams', 'read_truth', 'write_measured_like']

TRUTH_KEY = 'limb_bcg.truth'
"""The ``custom_data`` key of a synthetic recording's truth (JSON, see the module notes)."""

_CHANNEL_TOPIC = {'scale': MEASURED_SCALE, 'wrist': MEASURED_WRIST}
_SIGNAL = {MEASURED_SCALE: 'scale_displacement', MEASURED_WRIST: 'wrist_acceleration'}
_UNIT = {MEASURED_SCALE: 'm', MEASURED_WRIST: 'm/s^2', MEASURED_ECG: 'V'}


def _finite_list(values: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def measured_like_streams(
    rec: MeasuredLike, source: str
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
    """The measured streams of a recording as an import holds them, and their descriptions.

    Returns ``(streams, info)``: topic (without namespace) -> samples (SI, shape (n,)) and
    topic -> description (:data:`bcg_msgs_py.measured.INFO_FIELDS`). A channel with ADC
    counts is ``(counts - offset_counts) * gain`` (what the sensor delivered), else the
    measured signal as made.
    """
    streams: dict[str, np.ndarray] = {}
    info: dict[str, dict[str, Any]] = {}
    for ch, topic in _CHANNEL_TOPIC.items():
        if ch in rec.counts:
            gain = float(rec.gains[ch])
            offset = rec.noise[ch].offset_counts
            streams[topic] = (rec.counts[ch] - offset).astype(np.float64) * gain
            unit, counted = 'counts', gain
        else:
            streams[topic] = np.asarray(rec.measured(ch), dtype=np.float64)
            unit, counted = _UNIT[topic], None
        info[topic] = {
            'signal': _SIGNAL[topic],
            'unit': _UNIT[topic],
            'source': source,
            'channels': [ch],
            'source_unit': unit,
            'gain': counted,
            'axis': rec.head_to_foot_axis.tolist() if ch == 'wrist' else None,
            'axis_estimated': False,
        }
    streams[MEASURED_ECG] = np.asarray(rec.ecg, dtype=np.float64)
    info[MEASURED_ECG] = {
        'signal': 'ecg',
        'unit': 'V',
        'source': source,
        'channels': ['ecg'],
        'source_unit': 'V',
    }
    return streams, info


def truth_of(rec: MeasuredLike, preset: str, seed: int | None) -> dict[str, Any]:
    """The truth of a recording as stored under :data:`TRUTH_KEY` (JSON-able, SI)."""
    table1 = BodyParams().as_dict()
    body = rec.body.as_dict()
    changed = {k: v for k, v in body.items() if not math.isclose(v, table1[k], rel_tol=1e-12)}
    truth = {
        'onsets': _finite_list(rec.onsets),
        'r_peaks': _finite_list(rec.r_peaks),
        'scale_j': _finite_list(rec.scale_j),
        'wrist_j': _finite_list(rec.wrist_j),
    }
    return {
        'synthetic': True,
        'generator': 'bcg_nodes.core.measured_like.make_measured_like',
        'preset': preset,
        'seed': seed,
        'fs_hz': rec.fs,
        'n_samples': rec.n_samples,
        'body': body,
        'body_changed': changed,
        'table1': {k: table1[k] for k in changed},
        **truth,
        'ecg_r_peak_indices': rec.ecg_r_peak_indices.tolist(),
        'counts': {
            **{k: sum(v is not None for v in vals) for k, vals in truth.items()},
            'movement': len(rec.movement),
        },
        'movement': [
            {'start': s.start, 'stop': s.stop, 'reason': s.reason, 'channel': s.channel}
            for s in rec.movement
        ],
        'noise': {ch: dataclasses.asdict(n) for ch, n in rec.noise.items()},
        'description': rec.describe(),
    }


def write_measured_like(
    writer: bm.BagWriter,
    rec: MeasuredLike,
    *,
    preset: str,
    seed: int | None = None,
    chunk_size: int = 50,
    namespace: str = '',
) -> dict[str, int]:
    """Write a measured-like recording as an imported measured recording with BP, plus its
    truth (module notes). Returns the messages written per full topic name."""
    source = (
        f'synthetic measured-like recording (make_measured_like, preset {preset}, '
        f'seed {seed}): not a measurement'
    )
    streams, info = measured_like_streams(rec, source)
    counts = write_measured(
        writer,
        streams,
        rec.fs,
        chunk_size=chunk_size,
        frame_id='synthetic',
        info=info,
        namespace=namespace,
    )
    counts[namespaced(namespace, '/bp/aortic')] = write_pressure_stream(
        writer,
        [(rec.p0, rec.p1, rec.p2)],
        rec.fs,
        chunk_size=chunk_size,
        namespace=namespace,
        frame_id='synthetic',
    )
    writer.set_custom_data('limb_bcg.source', source)
    writer.set_custom_data('limb_bcg.measurement_site', 'aortic (synthetic: P0, P1, P2 exact)')
    writer.set_custom_data(FLAGGED_SPANS_KEY, spans_to_json(rec.movement))
    writer.set_custom_data(
        TRUTH_KEY, json.dumps(truth_of(rec, preset, seed), separators=(',', ':'))
    )
    return counts


def read_truth(path: str | Path) -> Mapping[str, Any] | None:
    """The truth a synthetic recording's bag stores (:data:`TRUTH_KEY`), None if it has none.

    Raises:
        BagError: not a readable bag, or a truth that is not JSON.
    """
    text = bm.bag_info(Path(path)).custom_data.get(TRUTH_KEY)
    if not text:
        return None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise bm.BagError(f'{path}: custom_data {TRUTH_KEY} is not JSON: {exc}') from exc
