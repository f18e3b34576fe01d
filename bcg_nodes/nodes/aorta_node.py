"""aorta: aortic pressure chunks -> force-BCG chunks (paper eq. 1).

Subscribes ``input_topic`` (PressureChunk, default ``/bp/aortic``), publishes ``output_topic``
(ForceChunk, ``/bcg/force``) and, with ``components``, the ascending and descending
components on ``/bcg/force/ascending`` and ``/bcg/force/descending``. Each output chunk keeps
the input's stamp, rate and sample indices.

Non-finite pressure samples are not passed on: the chunk is split around them and they are
skipped (a gap in the force stream's indices, counted as ``skipped_samples`` in
diagnostics), so no NaN reaches the body filter. An empty chunk (end-of-stream marker) is
forwarded.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.core.aorta import AortaParams
from bcg_nodes.nodes.common import WARN, BcgNode, ChunkInput, Param, chunk_bytes, finite_positive
from bcg_nodes.topics import FORCE, PRESSURE

__all__ = ['AortaNode', 'main']


class AortaNode(BcgNode):
    """Thin adapter: parameters -> :class:`AortaParams` -> eq. 1 per chunk."""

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

        self.areas = AortaParams(self.param('area_ascending'), self.param('area_descending'))
        out = self.param('output_topic')
        qos = self.qos()
        self._pub = self.create_publisher(ForceChunk, out, qos)
        self._parts = {}
        if self.param('components'):
            self._parts = {
                'ascending': self.create_publisher(ForceChunk, out + '/ascending', qos),
                'descending': self.create_publisher(ForceChunk, out + '/descending', qos),
            }
        self._input = ChunkInput(self.counters, 'pressure')
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        self.create_subscription(
            PressureChunk, self.param('input_topic'), self._on_raw, qos, raw=True
        )

    def _on_raw(self, data: bytes) -> None:
        self._on_pressure(bm.chunk_from_cdr(bm.PRESSURE_CHUNK, data))

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        self.areas = AortaParams(self.param('area_ascending'), self.param('area_descending'))

    def _on_pressure(self, msg: Any) -> None:
        """One pressure chunk (a message of either flavour or a decoded Chunk)."""
        first, p, event = self._input.accept(msg)
        if event == 'repeat':
            return
        fs, frame = float(msg.sample_rate), msg.header.frame_id
        if event == 'end':
            end = chunk_bytes(
                bm.FORCE_CHUNK,
                stamp_ns=bm.stamp_to_ns(msg.header.stamp),
                sample_rate=fs,
                first_sample_index=first,
                frame_id=frame,
                force=np.empty(0),
            )
            for pub in (self._pub, *self._parts.values()):
                pub.publish(end)
            return
        p0, p1, p2 = p['p0_inlet'], p['p1_arch'], p['p2_outlet']
        if math.isfinite(p0.sum() + p1.sum() + p2.sum()):  # the usual case, one pass
            runs = [(0, len(p0))]
        else:
            good = np.isfinite(p0) & np.isfinite(p1) & np.isfinite(p2)
            if not good.all():
                self.counters['skipped_samples'] += int((~good).sum())
                self.set_health(
                    WARN, 'non-finite pressure samples skipped (gaps in the force stream)'
                )
            runs = _runs(good)
        a_asc, a_desc = self.areas.area_ascending, self.areas.area_descending
        for lo, hi in runs:
            i = first + lo
            # eq. 1 as in bcg_nodes.core.aorta (same operations: bit-identical), the samples
            # already known finite
            asc = -(a_asc * (p0[lo:hi] - p1[lo:hi]))
            desc = a_desc * (p1[lo:hi] - p2[lo:hi])
            stamp = self._input.stamp_ns(i)
            outputs = [(self._pub, asc + desc)]
            if self._parts:
                outputs += [(self._parts['ascending'], asc), (self._parts['descending'], desc)]
            for pub, force in outputs:
                pub.publish(
                    chunk_bytes(
                        bm.FORCE_CHUNK,
                        stamp_ns=stamp,
                        sample_rate=fs,
                        first_sample_index=i,
                        frame_id=frame,
                        force=force,
                    )
                )
            self.counters['force_samples'] += hi - lo


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of the runs of True."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(AortaNode, argv)


if __name__ == '__main__':
    sys.exit(main())
