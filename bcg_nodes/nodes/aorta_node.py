"""aorta: aortic pressure chunks -> force-BCG chunks (paper eq. 1).

Subscribes ``input_topic`` (PressureChunk, default ``/bp/aortic``), publishes ``output_topic``
(ForceChunk, ``/bcg/force``) and, with ``components``, the ascending and descending
components on ``/bcg/force/ascending`` and ``/bcg/force/descending``. A thin adapter: each
chunk is decoded and handed to an :class:`~bcg_nodes.core.stages.AortaStage`, whose chunks
are published. Each output chunk keeps the input's stamp, rate and sample indices.

Non-finite pressure samples are not passed on: the chunk is split around them and they are
skipped (a gap in the force stream's indices, counted as ``skipped_samples`` in
diagnostics, health WARN), so no NaN reaches the body filter. Repeated samples are dropped;
an empty chunk (end-of-stream marker) is forwarded.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.core.stages import AortaStage
from bcg_nodes.nodes.common import WARN, BcgNode, Param, finite_positive, sample_chunk_bytes
from bcg_nodes.topics import FORCE, PRESSURE

__all__ = ['AortaNode', 'main']


class AortaNode(BcgNode):
    """Aortic pressures P0, P1, P2 -> the force BCG of the aorta (eq. 1).

    Thin adapter: parameters -> :class:`AortaParams`; chunks -> :class:`AortaStage`.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(
            'aorta',
            [
                Param('input_topic', PRESSURE, 'PressureChunk topic to read', read_only=True),
                Param('output_topic', FORCE, 'ForceChunk topic to write', read_only=True),
                Param(
                    'components',
                    True,
                    'also publish the ascending / descending components',
                    read_only=True,
                ),
                Param(
                    'area_ascending',
                    AortaParams().area_ascending,
                    'ascending aortic cross-sectional area A_A (m^2)',
                    finite_positive,
                ),
                Param(
                    'area_descending',
                    AortaParams().area_descending,
                    'descending aortic cross-sectional area A_D (m^2)',
                    finite_positive,
                ),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import ForceChunk, PressureChunk

        self._stage = AortaStage(
            AortaParams(self.param('area_ascending'), self.param('area_descending')),
            counts=self.counters,
            report=lambda reason: self.set_health(WARN, reason),
        )
        out = self.param('output_topic')
        qos = self.qos()
        # (publisher, the stage's array it publishes)
        self._pubs = [(self.create_publisher(ForceChunk, out, qos), 'force')]
        if self.param('components'):
            self._pubs += [
                (self.create_publisher(ForceChunk, f'{out}/{name}', qos), name)
                for name in ('ascending', 'descending')
            ]
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        self.create_subscription(
            PressureChunk, self.param('input_topic'), self._on_raw, qos, raw=True
        )

    def _on_raw(self, data: bytes) -> None:
        self._on_pressure(bm.chunk_from_cdr(bm.PRESSURE_CHUNK, data))

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        self._stage.params = AortaParams(
            self.param('area_ascending'), self.param('area_descending')
        )

    def _on_pressure(self, chunk: bm.Chunk) -> None:
        """One decoded pressure chunk: eq. 1 on its new, finite samples, published."""
        outputs = self._stage.process(
            chunk.first_sample_index, chunk.sample_rate, chunk.stamp_ns, chunk.arrays
        )
        frame = chunk.header.frame_id
        for out in outputs:
            for pub, name in self._pubs:
                pub.publish(sample_chunk_bytes(bm.FORCE_CHUNK, out, frame, force=out.arrays[name]))


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(AortaNode, argv)


if __name__ == '__main__':
    sys.exit(main())
