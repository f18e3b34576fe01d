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
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import BeatRecord, WaveAnalyzer
from bcg_nodes.nodes.common import BcgNode, ChunkInput, Param

__all__ = ['WaveAnalysisNode', 'main']


class WaveAnalysisNode(BcgNode):
    """Thin adapter: three chunk streams -> :class:`WaveAnalyzer` -> BeatFeatures."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('wave_analysis', [
            Param('pressure_topic', '/bp/aortic', 'PressureChunk topic', read_only=True),
            Param('limb_topic', '/bcg/limb', 'LimbBcgChunk topic', read_only=True),
            Param('force_topic', '/bcg/force', 'ForceChunk topic', read_only=True),
            Param('output_topic', '/bcg/beats', 'BeatFeatures topic', read_only=True),
        ], **kwargs)
        from bcg_msgs.msg import BeatFeatures, ForceChunk, LimbBcgChunk, PressureChunk
        self._analyzer: WaveAnalyzer | None = None
        self._inputs = {name: ChunkInput(self.counters, name)
                        for name in ('pressure', 'limb', 'force')}
        self._ended: set[str] = set()
        self._stream_start_ns: int | None = None    # stamp of the stream's sample index 0
        self._deferred: list[tuple[int, Any]] = []   # pressure chunks not yet analysed
        self._deferred_n = 0
        self._defer_max = 2000                       # samples (2 s at the stream's rate)
        self._frame = ''
        qos = self.qos()
        self._pub = self.create_publisher(BeatFeatures, self.param('output_topic'), qos)
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        for stream, cls, msgtype, topic in (
                ('pressure', PressureChunk, bm.PRESSURE_CHUNK, 'pressure_topic'),
                ('limb', LimbBcgChunk, bm.LIMB_BCG_CHUNK, 'limb_topic'),
                ('force', ForceChunk, bm.FORCE_CHUNK, 'force_topic')):
            self.create_subscription(
                cls, self.param(topic),
                lambda data, s=stream, t=msgtype: self._on_chunk(s, bm.chunk_from_cdr(t, data)),
                qos, raw=True)

    def _on_chunk(self, stream: str, msg: Any) -> None:
        """One chunk of ``stream`` (a message of either flavour or a decoded Chunk)."""
        first, arrays, event = self._inputs[stream].accept(msg)
        if event == 'repeat':
            return
        if event == 'end':
            self._ended.add(stream)
            if self._ended == set(self._inputs):
                if self._analyzer is not None:
                    self._publish(self._drain() + self._analyzer.flush())
                self._ended.clear()
                self.counters['ends_of_stream'] += 1
            return
        self._ended.discard(stream)
        if stream == 'pressure':
            self._frame = msg.header.frame_id
        if stream == 'pressure' and (self._stream_start_ns is None or event == 'restart'):
            self._stream_start_ns = self._inputs['pressure'].stamp_ns(0)   # time of index 0
        if self._analyzer is None or (event in ('rate', 'restart') and stream == 'pressure'):
            if self._analyzer is not None:
                self._publish(self._drain() + self._analyzer.flush())
            self._analyzer = WaveAnalyzer(float(msg.sample_rate))
            self._defer_max = max(1, round(2.0 * float(msg.sample_rate)))
        a = self._analyzer
        if event == 'restart' and stream != 'pressure':
            a.restart_signal(stream)            # its old samples belong to the old stream
        if stream == 'pressure':
            # The beat analysis of a pressure chunk runs when the limb / force samples of it
            # come (they follow it down the graph, and no beat can be finished before they
            # cover it): so in one process the body's chunk is never queued behind a beat's
            # analysis. Results are the same (the analyzer aligns streams by index).
            p0 = arrays['p0_inlet']
            self._deferred.append((first, p0))
            self._deferred_n += len(p0)
            behind = min(self._inputs['limb'].next_index or 0,
                         self._inputs['force'].next_index or 0)
            if behind < first + len(p0) and self._deferred_n < self._defer_max:
                return
            beats = self._drain()
        elif stream == 'limb':
            beats = self._drain()
            beats += a.add_limb(first, arrays['scale_displacement'], arrays['wrist_acceleration'])
        else:
            beats = self._drain()
            beats += a.add_force(first, arrays['force'])
        self._publish(beats)

    def _drain(self) -> list[BeatRecord]:
        """Feed the deferred pressure chunks to the analyzer, in order."""
        beats: list[BeatRecord] = []
        for first, p0 in self._deferred:
            beats += self._analyzer.add_pressure(first, p0)
        self._deferred.clear()
        self._deferred_n = 0
        return beats

    def _publish(self, beats: list[BeatRecord]) -> None:
        if self._analyzer is not None:      # count the flagged spans, keep memory flat
            self.counters['flagged_spans'] += len(self._analyzer.spans)
            self._analyzer.spans.clear()
        origin = self._inputs['pressure'].stamp_ns(0)
        start = self._stream_start_ns if self._stream_start_ns is not None else origin
        for beat in beats:
            self.counters['beats'] += 1
            self.counters['invalid_beats'] += not beat.valid
            stamp = max(0, origin + round(beat.onset_time * 1e9))
            if origin != start:   # after a rate change the analyzer's clock restarted
                beat = dataclasses.replace(beat, onset_time=(stamp - start) / 1e9)
            # straight to CDR bytes (equal to serializing bm.to_message(...)), published raw
            self._pub.publish(bm.record_to_cdr(bm.BEAT_FEATURES, beat, stamp_ns=stamp,
                                               frame_id=self._frame))

    def finish(self) -> None:
        """Publish the beats the analyzer can still finish (the node is stopping)."""
        if self._analyzer is not None:
            self._publish(self._drain() + self._analyzer.flush())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node
    return run_node(WaveAnalysisNode, argv)


if __name__ == '__main__':
    sys.exit(main())
