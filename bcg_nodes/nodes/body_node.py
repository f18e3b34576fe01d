"""body: force-BCG chunks -> limb-BCG chunks through the discretised 5-DOF model.

Subscribes ``input_topic`` (ForceChunk, ``/bcg/force``), publishes ``output_topic``
(LimbBcgChunk, ``/bcg/limb``): scale displacement x5, wrist displacement x2 and wrist
acceleration ẍ2. A thin adapter: each chunk is decoded and handed to a
:class:`~bcg_nodes.core.stages.BodyStage` (the streaming filter, its policies for gaps,
repeated samples, publisher restarts, sample-rate changes and the end-of-stream marker, and
the output chunks' indices and stamps), whose chunks are published; a rejected chunk
(non-finite force) is logged.

**Parameter update** (any of the 17 body parameters, SI): validated as a whole
:class:`BodyParams` (a bad value is refused with the reason); applied mid-stream with the
state carried and a 50 ms crossfade.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core.body import BodyParams, describe_param
from bcg_nodes.core.continuity import SampleChunk
from bcg_nodes.core.stages import BodyStage
from bcg_nodes.nodes.common import BcgNode, Param, sample_chunk_bytes
from bcg_nodes.topics import FORCE, LIMB

__all__ = ['BodyNode', 'main']


def _body_check(name: str):
    def check(value: Any) -> str | None:
        try:
            BodyParams().replace(**{name: value})
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    return check


class BodyNode(BcgNode):
    """Force BCG -> scale and wrist BCG through the 5-DOF body + scale model (eq. 2).

    Thin adapter: parameters -> :class:`BodyParams`; chunks -> :class:`BodyStage`.
    """

    def __init__(self, **kwargs: Any) -> None:
        defaults = BodyParams().as_dict()
        super().__init__(
            'body',
            [
                Param('input_topic', FORCE, 'ForceChunk topic to read', read_only=True),
                Param('output_topic', LIMB, 'LimbBcgChunk topic to write', read_only=True),
                *(
                    Param(
                        name,
                        float(value),
                        describe_param(name),
                        _body_check(name),
                    )
                    for name, value in defaults.items()
                ),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import ForceChunk, LimbBcgChunk

        self._body = BodyParams.from_mapping({k: self.param(k) for k in defaults})
        self._stage = BodyStage(
            self._body,
            counts=self.counters,
            report=lambda reason: self.get_logger().error(reason),
        )
        self._frame = ''
        self._pub = self.create_publisher(LimbBcgChunk, self.param('output_topic'), self.qos())
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        self.create_subscription(
            ForceChunk, self.param('input_topic'), self._on_raw, self.qos(), raw=True
        )

    def _on_raw(self, data: bytes) -> None:
        self._on_force(bm.chunk_from_cdr(bm.FORCE_CHUNK, data))

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        body = {k: v for k, v in changed.items() if k in BodyParams.names()}
        if body:
            self._body = self._body.replace(**body)
            self._stage.set_params(self._body)

    def _on_force(self, chunk: bm.Chunk) -> None:
        """One decoded force chunk: filtered, the limb samples it completes published."""
        self._frame = chunk.header.frame_id
        self._publish(
            self._stage.process(
                chunk.first_sample_index, chunk.sample_rate, chunk.stamp_ns, chunk.arrays['force']
            )
        )

    def _publish(self, outputs: list[SampleChunk]) -> None:
        for out in outputs:
            self._pub.publish(sample_chunk_bytes(bm.LIMB_BCG_CHUNK, out, self._frame))

    def finish(self) -> None:
        """Publish what the filter still holds (the node is stopping)."""
        self._publish(self._stage.flush())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(BodyNode, argv)


if __name__ == '__main__':
    sys.exit(main())
