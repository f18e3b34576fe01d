"""Model data in bags: the graph's topic names, and writing / reading its streams.

Topics (the same names the nodes publish on):

=========================  =========================  =====================================
topic                      type                       content
=========================  =========================  =====================================
``/bp/aortic``             bcg_msgs/PressureChunk     P0 inlet, P1 arch, P2 outlet (Pa)
``/bcg/force``             bcg_msgs/ForceChunk        force BCG (N)
``/bcg/force/ascending``   bcg_msgs/ForceChunk        ascending component −A_A(P0−P1) (N)
``/bcg/force/descending``  bcg_msgs/ForceChunk        descending component A_D(P1−P2) (N)
``/bcg/limb``              bcg_msgs/LimbBcgChunk      x5 (m), x2 (m), ẍ2 (m/s²)
``/bcg/beats``             bcg_msgs/BeatFeatures      per-beat waves, intervals, amplitudes
=========================  =========================  =====================================

A bag may hold several subjects under namespaces (``/subject_01/bp/aortic`` ...); every
function here takes the ``namespace``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import bcg_msgs_py as bm
from bcg_msgs_py.spans import read_flagged_spans
from bcg_nodes.core.analysis import BeatRecord, StampedBeat, StreamAnalysis
from bcg_nodes.core.continuity import SampleChunk
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.pipeline import ModelParams, Simulation, run_model
from bcg_nodes.core.plausibility import possible_runs
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.stages import AortaStage, BodyStage
from bcg_nodes.topics import (
    BEATS,
    FORCE,
    FORCE_ASCENDING,
    FORCE_DESCENDING,
    LIMB,
    PRESSURE,
)
from bcg_nodes.topics import namespaced as _ns

__all__ = [
    'BagFeatures',
    'bag_features',
    'namespaces',
    'write_features',
    'write_pressure',
    'write_pressure_stream',
    'write_simulation',
]


def namespaces(path: str | Path) -> list[str]:
    """The subject namespaces of a bag that hold a pressure stream ('' for the root)."""
    out = []
    for t in bm.bag_info(path).topics:
        if t.msgtype == bm.PRESSURE_CHUNK and t.topic.endswith(PRESSURE):
            out.append(t.topic[: -len(PRESSURE)].strip('/'))
    return sorted(out)


def write_pressure(
    writer: bm.BagWriter,
    p0: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    sample_rate: float,
    *,
    chunk_size: int = 50,
    start_ns: int = 0,
    namespace: str = '',
    frame_id: str = '',
) -> int:
    """Write P0, P1, P2 (Pa) as a PressureChunk stream; returns the message count."""
    return write_pressure_stream(
        writer,
        [(p0, p1, p2)],
        sample_rate,
        chunk_size=chunk_size,
        start_ns=start_ns,
        namespace=namespace,
        frame_id=frame_id,
    )


def write_pressure_stream(
    writer: bm.BagWriter,
    chunks: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
    sample_rate: float,
    *,
    chunk_size: int = 50,
    start_ns: int = 0,
    namespace: str = '',
    frame_id: str = '',
) -> int:
    """Write (P0, P1, P2) pieces (Pa, any sizes, in order) as one PressureChunk stream of
    `chunk_size`-sample messages, holding at most one message's samples; the messages and
    stamps are those of the joined arrays. Returns the message count."""
    if chunk_size < 1:
        raise ParameterError(f'chunk_size must be >= 1 sample, got {chunk_size}')
    topic, names = _ns(namespace, PRESSURE), ('p0_inlet', 'p1_arch', 'p2_outlet')
    held: list[np.ndarray] = [np.empty(0)] * 3
    index = count = 0

    def emit(arrays: list[np.ndarray]) -> None:
        nonlocal index, count
        stamp = start_ns + round(index / sample_rate * 1e9)
        msg = bm.make_chunk(
            bm.PRESSURE_CHUNK,
            stamp_ns=stamp,
            sample_rate=sample_rate,
            first_sample_index=index,
            frame_id=frame_id or namespace,
            **dict(zip(names, arrays)),
        )
        writer.write(topic, msg, stamp)
        index, count = index + arrays[0].size, count + 1

    for piece in chunks:
        held = [np.concatenate([h, np.asarray(p, dtype=np.float64)]) for h, p in zip(held, piece)]
        whole = held[0].size - held[0].size % chunk_size
        for a in range(0, whole, chunk_size):
            emit([h[a : a + chunk_size] for h in held])
        held = [h[whole:] for h in held]
    if held[0].size:
        emit(held)
    return count


def write_simulation(
    writer: bm.BagWriter,
    sim: Simulation,
    *,
    chunk_size: int = 50,
    start_ns: int = 0,
    namespace: str = '',
    frame_id: str = '',
    components: bool = True,
) -> int:
    """Write every stream of a simulation (pressure, force and its components, limb BCG)."""
    common = dict(
        sample_rate=sim.sample_rate,
        chunk_size=chunk_size,
        start_ns=start_ns,
        frame_id=frame_id or namespace,
    )
    n = write_pressure(
        writer,
        sim.p0,
        sim.p1,
        sim.p2,
        sim.sample_rate,
        chunk_size=chunk_size,
        start_ns=start_ns,
        namespace=namespace,
        frame_id=frame_id,
    )
    forces = [(FORCE, sim.force)]
    if components:
        forces += [(FORCE_ASCENDING, sim.force_ascending), (FORCE_DESCENDING, sim.force_descending)]
    for topic, force in forces:
        n += bm.write_stream(
            writer, _ns(namespace, topic), bm.FORCE_CHUNK, signals={'force': force}, **common
        )
    n += bm.write_stream(
        writer,
        _ns(namespace, LIMB),
        bm.LIMB_BCG_CHUNK,
        signals={
            'scale_displacement': sim.scale_displacement,
            'wrist_displacement': sim.wrist_displacement,
            'wrist_acceleration': sim.wrist_acceleration,
        },
        **common,
    )
    return n


def write_features(
    writer: bm.BagWriter,
    records: Sequence[BeatRecord],
    *,
    start_ns: int = 0,
    namespace: str = '',
    frame_id: str = '',
) -> int:
    """Write per-beat features as BeatFeatures, stamped at each beat's onset."""
    for r in records:
        stamp = start_ns + round(r.onset_time * 1e9)
        writer.write(
            _ns(namespace, BEATS),
            bm.to_message(bm.BEAT_FEATURES, r, stamp_ns=stamp, frame_id=frame_id or namespace),
            stamp,
        )
    return len(records)


@dataclass(frozen=True)
class BagFeatures:
    """Features of one subject's streams in a bag.

    Attributes
    ----------
    namespace : str
    sample_rate : float
    records : list of BeatRecord
    spans : list of FlaggedSpan
        Flagged spans (stream sample indices), including gaps between stream segments.
    simulated : bool
        True when the limb BCG was computed here because the bag held only pressure.
    stream : bcg_msgs_py.StreamReport
        How the pressure stream was read (gaps, duplicates, rate changes).
    segments : list of Simulation
        The model run per contiguous pressure segment (when simulated), for plotting.
    """

    namespace: str
    sample_rate: float
    records: list[BeatRecord]
    spans: list[FlaggedSpan]
    simulated: bool
    stream: bm.StreamReport
    segments: list[Simulation]
    start_ns: int


def bag_features(
    path: str | Path, namespace: str = '', params: ModelParams = ModelParams()
) -> BagFeatures:
    """Per-beat features of the streams in a bag.

    With a limb-BCG (and force) stream in the bag, those are analysed as recorded; with
    pressure only, the model is run on each contiguous pressure segment first. Streams are
    aligned by sample index. The spans flagged at import (the bag's ``metadata.yaml``,
    :func:`bcg_msgs_py.spans.read_flagged_spans`) make the beats they touch invalid, their
    reason named, as in the graph (the playback publishes them); they are in ``spans`` with
    the analysis' own. Pressure-only bags go through the graph's stages
    (:class:`~bcg_nodes.core.stages.AortaStage`, :class:`~bcg_nodes.core.stages.BodyStage`),
    so non-finite and physically impossible samples are the graph's counted gaps.
    """
    pressure = bm.read_stream(path, bm.PRESSURE_CHUNK, _ns(namespace, PRESSURE))
    topics = {t.topic for t in bm.bag_info(path).topics}
    recorded = _ns(namespace, LIMB) in topics and _ns(namespace, FORCE) in topics
    rates = {s.sample_rate for s in pressure.segments}
    if len(rates) > 1:
        raise bm.BagError(
            f'{path}: the pressure stream changes sample rate '
            f'({", ".join(f"{r:g}" for r in sorted(rates))} Hz); analyse each '
            'part separately'
        )
    fs = rates.pop()
    analysis = StreamAnalysis(keep_spans=True)  # what the wave_analysis node runs
    flagged = read_flagged_spans(path) if not namespace else []  # the import's (one record)
    analysis.add_spans(flagged)
    beats: list[StampedBeat] = []
    sims: list[Simulation] = []
    if recorded:
        for name, stream, msgtype in (
            (LIMB, 'limb', bm.LIMB_BCG_CHUNK),
            (FORCE, 'force', bm.FORCE_CHUNK),
        ):
            for seg in bm.read_stream(path, msgtype, _ns(namespace, name)).segments:
                beats += analysis.add(stream, seg.first_sample_index, fs, seg.start_ns, seg.signals)
        for seg in pressure.segments:
            beats += analysis.add('pressure', seg.first_sample_index, fs, seg.start_ns, seg.signals)
    else:  # the graph's stages: impossible / non-finite samples are the same counted gaps
        aorta, body = AortaStage(params.aorta), BodyStage(params.body)
        for seg in pressure.segments:
            p = seg.signals
            if possible_runs(p['p0_inlet'], p['p1_arch'], p['p2_outlet']) == [(0, seg.n_samples)]:
                sims.append(run_model(p['p0_inlet'], p['p1_arch'], p['p2_outlet'], fs, params))
            i, at = seg.first_sample_index, seg.start_ns
            for f in aorta.process(i, fs, at, p):
                beats += analysis.add(
                    'force', f.first, fs, f.stamp_ns, {'force': f.arrays['force']}
                )
                beats += _add_limb(
                    analysis, body.process(f.first, fs, f.stamp_ns, f.arrays['force'])
                )
            beats += analysis.add('pressure', i, fs, at, {'p0_inlet': p['p0_inlet']})
        last = pressure.segments[-1]
        end = last.first_sample_index + last.n_samples
        beats += _add_limb(analysis, body.process(end, fs, 0, np.empty(0)))
    records = [b.record for b in beats + analysis.finish()]
    start = pressure.segments[0]
    start_ns = start.start_ns - round(start.first_sample_index / fs * 1e9)
    spans = sorted([*flagged, *analysis.spans], key=lambda f: (f.start, f.stop, f.reason))
    return BagFeatures(namespace, fs, records, spans, not recorded, pressure, sims, start_ns)


def _add_limb(analysis: StreamAnalysis, chunks: list[SampleChunk]) -> list[StampedBeat]:
    """The body stage's limb chunks (an end marker left out) into the analysis."""
    beats: list[StampedBeat] = []
    for c in chunks:
        if c.n:
            beats += analysis.add('limb', c.first, c.rate, c.stamp_ns, c.arrays)
    return beats
