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
        self._frame = ''
        qos = self.qos()
        self._pub = self.create_publisher(BeatFeatures, self.param('output_topic'), qos)
        self.create_subscription(PressureChunk, self.param('pressure_topic'),
                                 lambda m: self._on_chunk('pressure', m), qos)
        self.create_subscription(LimbBcgChunk, self.param('limb_topic'),
                                 lambda m: self._on_chunk('limb', m), qos)
        self.create_subscription(ForceChunk, self.param('force_topic'),
                                 lambda m: self._on_chunk('force', m), qos)

    def _on_chunk(self, stream: str, msg: Any) -> None:
        first, arrays, event = self._inputs[stream].accept(msg)
        if event == 'repeat':
            return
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
        if self._analyzer is None or (event == 'rate' and stream == 'pressure'):
            if self._analyzer is not None:
                self._publish(self._analyzer.flush())
            self._analyzer = WaveAnalyzer(float(msg.sample_rate))
        a = self._analyzer
        if stream == 'pressure':
            beats = a.add_pressure(first, arrays['p0_inlet'])
        elif stream == 'limb':
            beats = a.add_limb(first, arrays['scale_displacement'], arrays['wrist_acceleration'])
        else:
            beats = a.add_force(first, arrays['force'])
        self._publish(beats)

    def _publish(self, beats: list[BeatRecord]) -> None:
        if self._analyzer is not None:      # count the flagged spans, keep memory flat
            self.counters['flagged_spans'] += len(self._analyzer.spans)
            self._analyzer.spans.clear()
        origin = self._inputs['pressure'].stamp_ns(0)
        for beat in beats:
            self.counters['beats'] += 1
            self.counters['invalid_beats'] += not beat.valid
            self._pub.publish(bm.to_rclpy(bm.to_message(
                bm.BEAT_FEATURES, beat, stamp_ns=max(0, origin + round(beat.onset_time * 1e9)),
                frame_id=self._frame)))

    def finish(self) -> None:
        """Publish the beats the analyzer can still finish (the node is stopping)."""
        if self._analyzer is not None:
            self._publish(self._analyzer.flush())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node
    return run_node(WaveAnalysisNode, argv)


if __name__ == '__main__':
    sys.exit(main())
