"""wave_analysis: pressure + limb BCG + force -> per-beat features (BeatFeatures).

Subscribes ``/bp/aortic`` (beats from P0), ``/bcg/limb`` (scale and wrist BCG) and
``/bcg/force``; publishes ``/bcg/beats``, one message per beat as soon as the beat is final
and every stream covers it (:class:`~bcg_nodes.core.analysis.WaveAnalyzer`). Streams are
aligned by sample index, never by arrival order. Each message is stamped at the beat's onset
(the pressure stream's time of its sample 0 plus the onset time).

Gaps in any stream, repeated samples, flagged artefact spans: see the analyzer; counted in
diagnostics (``flagged_spans``, ``invalid_beats``). A sample-rate change restarts the
analysis. When all three streams have sent their end-of-stream marker (an empty chunk), the
last beats are finished and published.

Batching: chunks are held per stream and analysed together once every stream has brought
``batch_s`` of new samples (or one stream 2 s, so a silent stream cannot stall the others),
and before any gap, rate change, restart or end. The analysis is the same however the
streams are cut (the analyzer works by sample index), so batching changes when beats come,
not what they are: a feature message is at most ``batch_s`` later (the beat is final 0.40 s
after its end anyway), and the per-call cost of the analysis is paid once per batch instead of
once per chunk (at 10-sample chunks that is most of it). ``batch_s`` 0 analyses as soon as
the three streams have each brought new samples. In one process the analysis then runs after
the limb chunk of the cycle is published, never ahead of it.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import BeatRecord, WaveAnalyzer
from bcg_nodes.nodes.common import BcgNode, ChunkInput, Param, non_negative
from bcg_nodes.topics import BEATS, FORCE, LIMB, PRESSURE

__all__ = ['WaveAnalysisNode', 'main']


class WaveAnalysisNode(BcgNode):
    """Thin adapter: three chunk streams -> :class:`WaveAnalyzer` -> BeatFeatures."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(
            'wave_analysis',
            [
                Param('pressure_topic', PRESSURE, 'PressureChunk topic', read_only=True),
                Param('limb_topic', LIMB, 'LimbBcgChunk topic', read_only=True),
                Param('force_topic', FORCE, 'ForceChunk topic', read_only=True),
                Param('output_topic', BEATS, 'BeatFeatures topic', read_only=True),
                Param(
                    'batch_s',
                    0.1,
                    'analyse once every stream has this much new data (s; 0: '
                    'as soon as each has some); delays features by at most this',
                    non_negative,
                ),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import BeatFeatures, ForceChunk, LimbBcgChunk, PressureChunk

        self._analyzer: WaveAnalyzer | None = None
        self._inputs = {
            name: ChunkInput(self.counters, name) for name in ('pressure', 'limb', 'force')
        }
        self._ended: set[str] = set()
        self._stream_start_ns: int | None = None  # stamp of the stream's sample index 0
        # chunks not yet analysed, per stream (contiguous: an event drains them first)
        self._pending: dict[str, list[tuple[int, dict[str, Any]]]] = {
            name: [] for name in self._inputs
        }
        self._pending_n = dict.fromkeys(self._inputs, 0)
        self._batch_n = 1  # samples (batch_s at the stream's rate)
        self._hold_max = 2000  # samples (2 s at the stream's rate)
        self._frame = ''
        qos = self.qos()
        self._pub = self.create_publisher(BeatFeatures, self.param('output_topic'), qos)
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        for stream, cls, msgtype, topic in (
            ('pressure', PressureChunk, bm.PRESSURE_CHUNK, 'pressure_topic'),
            ('limb', LimbBcgChunk, bm.LIMB_BCG_CHUNK, 'limb_topic'),
            ('force', ForceChunk, bm.FORCE_CHUNK, 'force_topic'),
        ):
            self.create_subscription(
                cls,
                self.param(topic),
                lambda data, s=stream, t=msgtype: self._on_chunk(s, bm.chunk_from_cdr(t, data)),
                qos,
                raw=True,
            )

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        if 'batch_s' in changed and self._analyzer is not None:
            self._set_batch(self._analyzer.sample_rate)

    def _set_batch(self, fs: float) -> None:
        self._batch_n = max(1, round(self.param('batch_s') * fs))
        self._hold_max = max(self._batch_n, round(2.0 * fs))

    def _on_chunk(self, stream: str, msg: Any) -> None:
        """One chunk of ``stream`` (a message of either flavour or a decoded Chunk)."""
        first, arrays, event = self._inputs[stream].accept(msg)
        if event == 'repeat':
            return
        if event:  # gap, rate, restart, end: what came before
            self._publish(self._drain())  # it is analysed first
        if event == 'end':
            self._ended.add(stream)
            if self._ended == set(self._inputs):
                if self._analyzer is not None:
                    self._publish(self._analyzer.flush())
                self._ended.clear()
                self.counters['ends_of_stream'] += 1
            return
        self._ended.discard(stream)
        if stream == 'pressure':
            self._frame = msg.header.frame_id
        if stream == 'pressure' and (self._stream_start_ns is None or event == 'restart'):
            self._stream_start_ns = self._inputs['pressure'].stamp_ns(0)  # time of index 0
        if self._analyzer is None or (event in ('rate', 'restart') and stream == 'pressure'):
            if self._analyzer is not None:
                self._publish(self._analyzer.flush())
            self._analyzer = WaveAnalyzer(float(msg.sample_rate))
            self._set_batch(float(msg.sample_rate))
        if event == 'restart' and stream != 'pressure':
            self._analyzer.restart_signal(stream)  # its old samples belong to the old stream
        self._pending[stream].append((first, arrays))
        self._pending_n[stream] += len(next(iter(arrays.values())))
        n = self._pending_n.values()
        if min(n) >= self._batch_n or max(n) >= self._hold_max:
            self._publish(self._drain())

    def _drain(self) -> list[BeatRecord]:
        """Feed the held chunks to the analyzer, one call per stream; the beats done."""
        beats: list[BeatRecord] = []
        a = self._analyzer
        for stream, held in self._pending.items():
            if not held:
                continue
            first = held[0][0]
            joined = {
                k: held[0][1][k]
                if len(held) == 1
                else np.concatenate([arrays[k] for _, arrays in held])
                for k in held[0][1]
            }
            if stream == 'pressure':
                beats += a.add_pressure(first, joined['p0_inlet'])
            elif stream == 'limb':
                beats += a.add_limb(
                    first, joined['scale_displacement'], joined['wrist_acceleration']
                )
            else:
                beats += a.add_force(first, joined['force'])
            held.clear()
            self._pending_n[stream] = 0
        return beats

    def _publish(self, beats: list[BeatRecord]) -> None:
        if self._analyzer is not None:  # count the flagged spans, keep memory flat
            self.counters['flagged_spans'] += len(self._analyzer.spans)
            self._analyzer.spans.clear()
        origin = self._inputs['pressure'].stamp_ns(0)
        start = self._stream_start_ns if self._stream_start_ns is not None else origin
        for beat in beats:
            self.counters['beats'] += 1
            self.counters['invalid_beats'] += not beat.valid
            stamp = max(0, origin + round(beat.onset_time * 1e9))
            if origin != start:  # after a rate change the analyzer's clock restarted
                beat = dataclasses.replace(beat, onset_time=(stamp - start) / 1e9)
            # straight to CDR bytes (equal to serializing bm.to_message(...)), published raw
            self._pub.publish(
                bm.record_to_cdr(bm.BEAT_FEATURES, beat, stamp_ns=stamp, frame_id=self._frame)
            )

    def finish(self) -> None:
        """Publish the beats the analyzer can still finish (the node is stopping)."""
        if self._analyzer is not None:
            self._publish(self._drain() + self._analyzer.flush())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(WaveAnalysisNode, argv)


if __name__ == '__main__':
    sys.exit(main())
