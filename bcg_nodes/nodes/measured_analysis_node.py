"""measured_analysis: measured BCG (+ ECG or BP) -> per-beat waves and ensemble averages.

Subscribes the measured streams (``/measured/ecg``, ``/measured/scale_displacement``,
``/measured/wrist_acceleration``: ``bcg_msgs/SignalChunk``; ``/bp/aortic``: P0 of a
``PressureChunk``), publishes ``/measured/beats`` (one ``BeatFeatures`` per beat, waves
timed from the beat reference) and ``/measured/ensemble`` (one ``BeatFeatures`` per
``ensemble_beats`` valid beats: the waves of their gated average). A thin adapter: chunks
are decoded and handed to one :class:`~bcg_nodes.core.measured_pipeline.MeasuredPipeline`,
the core's, which the offline analysis runs too (``bcg features BAG --measured``).

``streams`` names the streams the recording has (so the reference is known before any data
comes); ``reference`` is ``auto`` (ECG R peaks, else BP feet, else BCG J peaks) or one of
them. A beat is stamped at its reference on the reference stream's clock (its first chunk's
stamp and rate). An empty chunk on every stream that is read marks the end: the last beats
and the partial ensemble are published.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core.continuity import TimeBase
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.measured_pipeline import (
    REFERENCE_CHOICES,
    STREAMS,
    MeasuredOutput,
    MeasuredPipeline,
    choose_reference,
)
from bcg_nodes.nodes.common import BcgNode, Param, one_of
from bcg_nodes.topics import (
    MEASURED_BEATS,
    MEASURED_ECG,
    MEASURED_ENSEMBLE,
    MEASURED_SCALE,
    MEASURED_WRIST,
    PRESSURE,
)

__all__ = ['MeasuredAnalysisNode', 'main']

_TOPIC_PARAMS = {
    'ecg': ('ecg_topic', MEASURED_ECG, bm.SIGNAL_CHUNK, 'samples'),
    'bp': ('bp_topic', PRESSURE, bm.PRESSURE_CHUNK, 'p0_inlet'),
    'scale': ('scale_topic', MEASURED_SCALE, bm.SIGNAL_CHUNK, 'samples'),
    'wrist': ('wrist_topic', MEASURED_WRIST, bm.SIGNAL_CHUNK, 'samples'),
}


def _streams_check(value: Any) -> str | None:
    bad = [v for v in value if v not in STREAMS]
    if bad or not value:
        return f'must list streams among {", ".join(STREAMS)}, got {list(value)!r}'
    return None


class MeasuredAnalysisNode(BcgNode):
    """Beats and waves of a measured BCG: chunk streams -> MeasuredPipeline -> BeatFeatures."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(
            'measured_analysis',
            [
                Param(
                    'streams',
                    ['ecg', 'scale', 'wrist'],
                    f'streams the recording has ({", ".join(STREAMS)})',
                    _streams_check,
                    read_only=True,
                ),
                Param(
                    'reference',
                    'auto',
                    'beat reference: auto (ECG R, else BP foot, else BCG J), ecg_r, bp_onset '
                    'or bcg_j',
                    one_of(*REFERENCE_CHOICES),
                    read_only=True,
                ),
                Param(
                    'reference_signal',
                    '',
                    'bcg_j: the BCG the J peaks are found on (scale or wrist; default scale '
                    'when there is one)',
                    one_of('', 'scale', 'wrist'),
                    read_only=True,
                ),
                Param(
                    'ensemble_beats',
                    10,
                    'valid beats per gated ensemble average',
                    lambda v: None if v >= 1 else f'must be >= 1, got {v}',
                    read_only=True,
                ),
                *(
                    Param(p, topic, f'{msgtype.rsplit("/", 1)[1]} topic', read_only=True)
                    for p, topic, msgtype, _ in _TOPIC_PARAMS.values()
                ),
                Param('output_topic', MEASURED_BEATS, 'per-beat BeatFeatures', read_only=True),
                Param('ensemble_topic', MEASURED_ENSEMBLE, 'ensemble BeatFeatures', read_only=True),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import BeatFeatures, PressureChunk, SignalChunk

        try:  # checked now; the pipeline is made at the first chunk, at its rate
            self._reference, self._reference_stream = choose_reference(
                self.param('streams'),
                self.param('reference'),
                self.param('reference_signal') or None,
            )
        except ParameterError as exc:
            raise ParameterError(f'measured_analysis: {exc}') from exc
        self._streams = tuple(s for s in STREAMS if s in self.param('streams'))
        self._pipeline: MeasuredPipeline | None = None
        self._rate: float | None = None
        self._time_base: TimeBase | None = None
        self._frame = ''
        self._ended: set[str] = set()
        self.finished = False
        """Whether the streams have ended (every stream's end marker) and the last beats are
        out."""
        qos = self.qos()
        self._pub = self.create_publisher(BeatFeatures, self.param('output_topic'), qos)
        self._ens_pub = self.create_publisher(BeatFeatures, self.param('ensemble_topic'), qos)
        classes = {bm.SIGNAL_CHUNK: SignalChunk, bm.PRESSURE_CHUNK: PressureChunk}
        for stream in self._streams:
            param, _, msgtype, field = _TOPIC_PARAMS[stream]
            self.create_subscription(
                classes[msgtype],
                self.param(param),
                lambda data, s=stream, t=msgtype, f=field: self._on_chunk(
                    s, f, bm.chunk_from_cdr(t, data)
                ),
                qos,
                raw=True,
            )

    def _on_chunk(self, stream: str, field: str, chunk: bm.Chunk) -> None:
        if not len(chunk):
            self._ended.add(stream)
            if self._ended >= set(self._streams):
                self.finish()
            return
        if self._pipeline is None:  # the first chunk sets the rate the streams share
            self._rate = chunk.sample_rate
            self._pipeline = MeasuredPipeline(
                chunk.sample_rate,
                self._streams,
                reference=self._reference,
                reference_signal=self._reference_stream if self._reference == 'bcg_j' else None,
                ensemble_beats=self.param('ensemble_beats'),
                counts=self.counters,
            )
        elif chunk.sample_rate != self._rate:
            self.counters[f'{stream}_rate_mismatches'] += 1
            self.get_logger().warning(
                f'{stream}: chunk at {chunk.sample_rate:g} Hz, the streams run at '
                f'{self._rate:g} Hz: dropped (the measured streams share one grid)'
            )
            return
        if stream == self._reference_stream and self._time_base is None:
            self._time_base = TimeBase.anchored(
                chunk.stamp_ns, chunk.first_sample_index, chunk.sample_rate
            )
            self._frame = chunk.header.frame_id
        self._publish(self._pipeline.add(stream, chunk.first_sample_index, chunk.arrays[field]))

    def _publish(self, out: MeasuredOutput) -> None:
        base = self._time_base or TimeBase(0, self._rate or 1.0)
        for beat in out.beats:
            self._pub.publish(
                bm.record_to_cdr(
                    bm.BEAT_FEATURES,
                    beat,
                    stamp_ns=base.stamp_ns(beat.onset_sample_index),
                    frame_id=self._frame,
                )
            )
        for ens in out.ensembles:
            self._ens_pub.publish(
                bm.record_to_cdr(
                    bm.BEAT_FEATURES,
                    ens.record,
                    stamp_ns=base.stamp_ns(ens.record.onset_sample_index),
                    frame_id=self._frame,
                )
            )

    def finish(self) -> None:
        """Publish the beats and the ensemble the pipeline can still finish."""
        if self._pipeline is not None and not self.finished:
            self.finished = True
            self.counters['ends_of_stream'] += 1
            self._publish(self._pipeline.finish())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(MeasuredAnalysisNode, argv)


if __name__ == '__main__':
    sys.exit(main())
