"""wave_analysis: pressure + limb BCG + force -> per-beat features (BeatFeatures).

Subscribes ``/bp/aortic`` (beats from P0), ``/bcg/limb`` (scale and wrist BCG) and
``/bcg/force``; publishes ``/bcg/beats``, one message per beat as soon as the beat is final
and every stream covers it. A thin adapter: each chunk is decoded and handed to one
:class:`~bcg_nodes.core.analysis.StreamAnalysis` (the core's, the one the offline analysis
runs), whose beats are published, stamped at their onsets (on the pressure stream's clock).

What the analysis does with gaps, repeated samples, rate changes, restarts and the
end-of-stream markers (an empty chunk), and how it batches (``batch_s``: beats come at most
this much later; 0 analyses as soon as the three streams have each brought new samples):
see :class:`~bcg_nodes.core.analysis.StreamAnalysis`. Its counts are the diagnostics
(``flagged_spans``, ``invalid_beats``, ``pressure_gaps`` ...). In one process the analysis
runs after the limb chunk of the cycle is published, never ahead of it.

The record's flagged spans (the import's, published by the playback on
``/bp/flagged_spans``, transient local) are handed to the analysis
(:meth:`~bcg_nodes.core.analysis.StreamAnalysis.add_spans`): the beats touching one are
invalid with its reason, as offline (:func:`bcg_nodes.bags.bag_features`).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core.analysis import StampedBeat, StreamAnalysis
from bcg_nodes.nodes.common import BcgNode, Param, non_negative
from bcg_nodes.topics import BEATS, FLAGGED_SPANS, FORCE, LIMB, PRESSURE

__all__ = ['WaveAnalysisNode', 'main']


class WaveAnalysisNode(BcgNode):
    """Per-beat I/J/K (scale) and J/K/L (wrist) waves from the pressure, force and limb BCG.

    Thin adapter: three chunk streams -> :class:`StreamAnalysis` -> BeatFeatures.
    """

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

        self._analysis = StreamAnalysis(self.param('batch_s'), counts=self.counters)
        self._frame = ''  # of the pressure stream
        qos = self.qos()
        self._subscribe_spans()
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

    def _subscribe_spans(self) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from bcg_msgs_py.spans import spans_from_json

        qos = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.create_subscription(
            String,
            FLAGGED_SPANS,
            lambda m: self._analysis.add_spans(spans_from_json(m.data, FLAGGED_SPANS)),
            qos,
        )

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        if 'batch_s' in changed:
            self._analysis.batch_s = changed['batch_s']

    def _on_chunk(self, stream: str, chunk: bm.Chunk) -> None:
        """One decoded chunk of ``stream``: analysed, the beats it completes published."""
        if stream == 'pressure' and len(chunk):
            self._frame = chunk.header.frame_id
        self._publish(
            self._analysis.add(
                stream, chunk.first_sample_index, chunk.sample_rate, chunk.stamp_ns, chunk.arrays
            )
        )

    def _publish(self, beats: list[StampedBeat]) -> None:
        for beat in beats:  # straight to CDR bytes (equal to serializing bm.to_message(...))
            self._pub.publish(
                bm.record_to_cdr(
                    bm.BEAT_FEATURES, beat.record, stamp_ns=beat.stamp_ns, frame_id=self._frame
                )
            )

    def finish(self) -> None:
        """Publish the beats the analysis can still finish (the node is stopping)."""
        self._publish(self._analysis.finish())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(WaveAnalysisNode, argv)


if __name__ == '__main__':
    sys.exit(main())
