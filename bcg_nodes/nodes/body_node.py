"""body: force-BCG chunks -> limb-BCG chunks through the discretised 5-DOF model.

Subscribes ``input_topic`` (ForceChunk, ``/bcg/force``), publishes ``output_topic``
(LimbBcgChunk, ``/bcg/limb``): scale displacement x5, wrist displacement x2 and wrist
acceleration ẍ2 (:class:`~bcg_nodes.core.streaming.StreamingBodyFilter`). The filter looks
4 samples ahead, so each output chunk covers the samples it could complete, stamped at its
own first sample; together the output chunks cover every input sample exactly once.

Policies (documented, tested):

* **gap** (a jump in ``first_sample_index``): what the filter holds is flushed and
  published, then the filter restarts at rest at the first sample after the gap. The gap
  stays a gap downstream (the limb stream's indices jump the same way); counted in
  diagnostics. The first ~0.5 s after a gap carry the start-up transient.
* **repeated samples** (duplicate or overlapping chunks, late chunks): dropped, counted.
* **publisher restart** (indices back behind the stream position with later stamps): like a
  gap — flushed, restarted at rest, counted as ``force_restarts``.
* **sample-rate change**: the filter is re-discretised at the new rate carrying the
  physical state (:meth:`StreamingBodyFilter.set_sample_rate`); the old-rate outputs still
  pending are published first.
* **parameter update** (any of the 17 body parameters, SI): validated as a whole
  :class:`BodyParams` (a bad value is refused with the reason); applied mid-stream with the
  state carried and a 50 ms crossfade.
* **end-of-stream marker** (an empty chunk): the filter is flushed, the outputs published,
  and an empty limb chunk forwarded.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.streaming import StreamingBodyFilter, StreamOutput
from bcg_nodes.nodes.common import BcgNode, ChunkInput, Param, chunk_bytes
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
    """Thin adapter: parameters -> :class:`BodyParams` -> streaming filter per chunk."""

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
                        f'body model parameter {name} (SI: kg, N*s/m, N/m; paper Table 1)',
                        _body_check(name),
                    )
                    for name, value in defaults.items()
                ),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import ForceChunk, LimbBcgChunk

        self._body = BodyParams.from_mapping({k: self.param(k) for k in defaults})
        self._filter: StreamingBodyFilter | None = None
        self._input = ChunkInput(self.counters, 'force')
        self._next_out = 0  # stream index of the next output sample
        self._frame = ''
        self._pub = self.create_publisher(LimbBcgChunk, self.param('output_topic'), self.qos())
        # raw: the CDR bytes are decoded straight to numpy views (no rclpy message built)
        self.create_subscription(
            ForceChunk, self.param('input_topic'), self._on_raw, self.qos(), raw=True
        )
        self._empty = {k: np.empty(0) for k in bm.chunk_signal_names(bm.LIMB_BCG_CHUNK)}

    def _on_raw(self, data: bytes) -> None:
        self._on_force(bm.chunk_from_cdr(bm.FORCE_CHUNK, data))

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        body = {k: v for k, v in changed.items() if k in BodyParams.names()}
        if body:
            self._body = self._body.replace(**body)
            if self._filter is not None:
                self._filter.set_params(self._body)

    def _on_force(self, msg: Any) -> None:
        """One force chunk (a message of either flavour or a decoded Chunk)."""
        before = (self._input.origin_ns, self._input.sample_rate)  # the stream so far
        first, arrays, event = self._input.accept(msg)
        fs = float(msg.sample_rate)
        self._frame = msg.header.frame_id
        if event == 'repeat':
            return
        if event == 'end':
            if self._filter is not None:
                self._publish(self._filter.flush())
            self._pub.publish(
                chunk_bytes(
                    bm.LIMB_BCG_CHUNK,
                    stamp_ns=bm.stamp_to_ns(msg.header.stamp),
                    sample_rate=fs,
                    first_sample_index=first,
                    frame_id=self._frame,
                    **self._empty,
                )
            )
            return
        if self._filter is None:
            self._filter = StreamingBodyFilter(fs, self._body)
            self._next_out = first
        elif event in ('gap', 'restart'):
            self._publish(self._filter.flush(), before)
            self._filter.reset()
            self._next_out = first
        elif event == 'rate':
            self._publish(self._filter.set_sample_rate(fs), before)
        try:
            out = self._filter.process(arrays['force'])
        except ValueError as exc:  # non-finite force: say so, keep running
            self.counters['rejected_chunks'] += 1
            self.get_logger().error(f'chunk at {first} rejected: {exc}')
            return
        self._publish(out)

    def _publish(
        self, out: StreamOutput, stream: tuple[int | None, float | None] | None = None
    ) -> None:
        """Publish filter output; ``stream`` = (origin stamp, rate) of the samples when they
        belong to the stream before a restart or rate change (default: the current one)."""
        if len(out) == 0:
            return
        first = self._next_out
        self._next_out += len(out)
        self.counters['limb_samples'] += len(out)
        if stream is None or stream[0] is None:
            stamp = self._input.stamp_ns(first)
        else:
            stamp = stream[0] + round(first / (stream[1] or out.fs) * 1e9)
        self._pub.publish(
            chunk_bytes(
                bm.LIMB_BCG_CHUNK,
                stamp_ns=stamp,
                sample_rate=out.fs,
                first_sample_index=first,
                frame_id=self._frame,
                scale_displacement=out.x5,
                wrist_displacement=out.x2,
                wrist_acceleration=out.a2,
            )
        )

    def finish(self) -> None:
        """Publish what the filter still holds (the node is stopping)."""
        if self._filter is not None:
            self._publish(self._filter.flush())


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(BodyNode, argv)


if __name__ == '__main__':
    sys.exit(main())
