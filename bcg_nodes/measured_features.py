"""A measured bag's beats: its measured streams (and BP) through the measured pipeline offline.

The bag is what ``bcg import csv|wfdb --signal ...`` or ``bcg simulate --measured-like``
writes (:mod:`bcg_msgs_py.measured`): SignalChunk streams under ``/measured/`` on one sample
grid, perhaps ``/bp/aortic`` on the same grid. :func:`measured_features` reads them and runs
:func:`bcg_nodes.core.measured_pipeline.analyse_streams` -- the code the ``measured_analysis``
node runs per chunk -- so a bag analysed offline and replayed live give the same beats.

A scale that measured force (``/measured/scale_force``, N) and no displacement is analysed as
the displacement of its spring, ``x5 = F / k5`` (``k5`` of the body parameters, Table 1 by
default): the I/J/K waves keep their timing, the amplitudes are those of x5 for that k5.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import bcg_msgs_py as bm
from bcg_msgs_py.measured import MeasuredRecording, read_measured
from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.ensemble import Ensemble
from bcg_nodes.core.measured_pipeline import analyse_streams
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.topics import (
    MEASURED_ECG,
    MEASURED_SCALE,
    MEASURED_SCALE_FORCE,
    MEASURED_WRIST,
    PRESSURE,
    namespaced,
)

__all__ = ['MeasuredFeatures', 'measured_features', 'measured_streams']


@dataclass(frozen=True)
class MeasuredFeatures:
    """The beats of a measured recording.

    Attributes
    ----------
    recording : MeasuredRecording
        What was read.
    streams : dict of str to ndarray
        The pipeline's input (``ecg`` V, ``bp`` P0 Pa, ``scale`` m, ``wrist`` m/s^2), one grid.
    reference, reference_stream : str
        The beat reference used and the stream it came from.
    beats : list of BeatRecord
    ensembles : list of Ensemble
        The gated averages of ``ensemble_beats`` valid beats each.
    spans : list of FlaggedSpan
        The bag's (import's and stream gaps).
    notes : list of str
        What was assumed (e.g. the scale force taken as k5 x5).
    """

    recording: MeasuredRecording
    streams: dict[str, np.ndarray]
    reference: str
    reference_stream: str
    beats: list[BeatRecord]
    ensembles: list[Ensemble]
    spans: list[FlaggedSpan]
    notes: list[str]

    @property
    def sample_rate(self) -> float:
        return self.recording.fs


def measured_streams(
    path: str | Path, namespace: str = '', body: BodyParams = BodyParams()
) -> tuple[MeasuredRecording, dict[str, np.ndarray], list[str]]:
    """The measured recording of a bag and the pipeline's streams made from it (module
    docstring), with notes on what was assumed.

    Raises
    ------
    BagError
        No measured stream, or a /bp/aortic that is not on the measured grid.
    """
    rec = read_measured(path, namespace)
    s, notes = rec.signals, []
    streams: dict[str, np.ndarray] = {}
    if MEASURED_ECG in s:
        streams['ecg'] = s[MEASURED_ECG]
    if MEASURED_SCALE in s:
        streams['scale'] = s[MEASURED_SCALE]
    elif MEASURED_SCALE_FORCE in s:
        streams['scale'] = s[MEASURED_SCALE_FORCE] / body.k5
        notes.append(f'scale force taken as k5 x5 with k5 = {body.k5:g} N/m (x5 = F / k5)')
    if MEASURED_WRIST in s:
        streams['wrist'] = s[MEASURED_WRIST]
    topic = namespaced(namespace, PRESSURE)
    if topic in {t.topic for t in bm.bag_info(path).topics}:
        report = bm.read_stream(path, bm.PRESSURE_CHUNK, topic)
        p0 = np.full(rec.n_samples, np.nan)
        for seg in report.segments:
            if seg.sample_rate != rec.fs:
                raise bm.BagError(
                    f'{path}: {topic} runs at {seg.sample_rate:g} Hz, the measured streams at '
                    f'{rec.fs:g} Hz: a measured recording has one grid (re-import it)'
                )
            a = seg.first_sample_index - rec.first_sample_index
            lo, hi = max(a, 0), min(a + seg.n_samples, rec.n_samples)
            if hi > lo:
                p0[lo:hi] = seg.signals['p0_inlet'][lo - a : hi - a]
        streams['bp'] = p0
    return rec, streams, notes


def measured_features(
    path: str | Path,
    namespace: str = '',
    *,
    reference: str = 'auto',
    ensemble_beats: int = 10,
    body: BodyParams = BodyParams(),
) -> MeasuredFeatures:
    """Beats, waves and ensembles of a bag's measured recording (module docstring).

    Beat indices are on the measured grid (``recording.first_sample_index`` is its sample 0).
    """
    rec, streams, notes = measured_streams(path, namespace, body)
    spans = [
        FlaggedSpan(
            f.start - rec.first_sample_index,
            f.stop - rec.first_sample_index,
            f.reason,
            f.channel,
            f.detail,
        )
        for f in rec.flags
    ]
    out = analyse_streams(
        rec.fs, streams, spans=spans, reference=reference, ensemble_beats=ensemble_beats
    )
    from bcg_nodes.core.measured_pipeline import choose_reference

    kind, stream = choose_reference(tuple(streams), reference)
    return MeasuredFeatures(rec, streams, kind, stream, out.beats, out.ensembles, spans, notes)
