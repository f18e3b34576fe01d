"""An offline detector on a stream: fixed blocks on the stream's own sample indices.

Some detectors look at seconds of signal at once (a QRS detector learning its thresholds, a
BCG beat detector estimating the heart rate from an autocorrelation). :class:`BlockRunner`
streams such a detector without changing what it finds when the stream is cut differently:

* the stream is divided into *blocks* of ``block`` samples at absolute sample indices
  (block ``k`` owns the samples ``k*block <= n < (k+1)*block``);
* block ``k`` is run once the samples up to ``(k+1)*block + context`` have arrived, on the
  window ``[k*block - context, (k+1)*block + context)`` (clipped at the stream's start), so
  the detector sees ``context`` samples of signal on both sides of what it owns;
* of the window's detections only those in the block are kept (the others belong to the
  neighbours, which see them with their own full context), and a detection closer than
  ``min_separation`` samples after the last one kept is dropped (the same event seen from
  both sides of a block edge);
* :meth:`BlockRunner.flush` runs the last, partial block on what is there.

A detection near a block edge is seen by two windows; it is kept by the block that owns its
``index``. A detector whose refined positions depend on the window (a template learnt from
it, say) can place one event just inside one block in one window and just inside the next in
the other, and so lose it; such a detector should give ``index`` by a criterion local to the
event (e.g. the detection-band peak, :mod:`bcg_nodes.core.j_peaks`) and refine elsewhere.

The blocks, windows and so the detections depend only on the samples and their indices,
never on the chunk sizes the stream arrived in: a stream fed in any chunks gives exactly the
detections of the whole signal in one call followed by a flush. Memory is one window,
however long the stream. Latency: up to ``block + context`` samples.

Detections are the detector's own objects; each has an ``index`` (int, a stream sample
index). Spans (:class:`~bcg_nodes.core.spans.FlaggedSpan`, stream indices) are clipped to
the block and merged with the previous block's span of the same reason and channel when they
touch, so a span over a block edge comes out as one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Protocol, TypeVar

import numpy as np

from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['BlockRunner', 'Detection', 'Detector']


class Detection(Protocol):
    """What a detector returns per event: at least a stream sample index."""

    @property
    def index(self) -> int: ...


D = TypeVar('D', bound=Detection)

Detector = Callable[[np.ndarray, int], tuple[Sequence[D], Sequence[FlaggedSpan]]]
"""``detect(window, first_index) -> (detections, spans)``: ``window`` is a float64 array of
shape (n,) whose sample 0 is stream index ``first_index``; detections and spans in stream
indices."""


class BlockRunner:
    """Run ``detect`` block by block on a chunked stream (module docstring).

    Parameters
    ----------
    detect : callable
        ``detect(window, first_index) -> (detections, spans)`` (:data:`Detector`).
    block : int
        Samples per block, >= 1.
    context : int
        Samples of context on each side of a block, >= 0.
    min_separation : int
        A detection fewer than this many samples after the last kept one is dropped
        (default 0: none is).
    """

    def __init__(self, detect: Detector, block: int, context: int, min_separation: int = 0) -> None:
        for name, value, low in (
            ('block', block, 1),
            ('context', context, 0),
            ('min_separation', min_separation, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ParameterError(f'{name} = {value!r}: give an integer >= {low} (samples)')
        self.detect = detect
        self.block = int(block)
        self.context = int(context)
        self.min_separation = int(min_separation)
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next sample is stream index 0."""
        self._buf = np.empty(0)
        self._buf_first = 0  # stream index of self._buf[0]
        self._next_block = 0
        self._last_index: int | None = None
        self._open_spans: list[FlaggedSpan] = []  # spans that touch the last block's end

    @property
    def samples_seen(self) -> int:
        """Stream samples received so far."""
        return self._buf_first + self._buf.size

    @property
    def samples_held(self) -> int:
        """Samples in memory now (at most one window plus a chunk)."""
        return int(self._buf.size)

    @property
    def final_until(self) -> int:
        """Stream index up to which every detection and span is out: the end of the blocks
        run, or the start of a span still open across it, whichever is earlier."""
        return min([self._next_block * self.block] + [s.start for s in self._open_spans])

    def process(self, x: np.ndarray) -> tuple[list[D], list[FlaggedSpan]]:
        """Take the next samples (shape (n,)); return the detections and closed spans of the
        blocks that became complete, in stream order."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise InputError(f'samples must be a 1-D array, got shape {x.shape}')
        self._buf = np.concatenate([self._buf, x]) if self._buf.size else x.copy()
        found: list[D] = []
        spans: list[FlaggedSpan] = []
        while (self._next_block + 1) * self.block + self.context <= self.samples_seen:
            self._run(self._next_block, found, spans, final=False)
            self._next_block += 1
            self._trim()
        return found, spans

    def flush(self) -> tuple[list[D], list[FlaggedSpan]]:
        """End of stream: run the blocks not yet run on what arrived; return as
        :meth:`process` does, with every span closed. The runner then starts over."""
        found: list[D] = []
        spans: list[FlaggedSpan] = []
        while self._next_block * self.block < self.samples_seen:
            self._run(self._next_block, found, spans, final=True)
            self._next_block += 1
        spans += self._open_spans
        self.reset()
        return found, spans

    def _run(self, k: int, found: list[D], spans: list[FlaggedSpan], final: bool) -> None:
        lo, hi = k * self.block, (k + 1) * self.block
        w_lo = max(0, lo - self.context)
        w_hi = min(self.samples_seen, hi + self.context)
        window = self._buf[w_lo - self._buf_first : w_hi - self._buf_first]
        detections, block_spans = self.detect(window, w_lo)
        for d in sorted(detections, key=lambda d: d.index):
            if not lo <= d.index < hi:
                continue
            if self._last_index is not None and d.index - self._last_index < self.min_separation:
                continue
            found.append(d)
            self._last_index = int(d.index)
        end = min(hi, self.samples_seen)
        still_open: list[FlaggedSpan] = []
        for s in sorted(block_spans, key=lambda s: (s.start, s.stop)):
            a, b = max(s.start, lo), min(s.stop, end)
            if a >= b:
                continue
            span = replace(s, start=a, stop=b)
            prev = next(
                (
                    o
                    for o in self._open_spans
                    if o.stop == a and (o.reason, o.channel) == (s.reason, s.channel)
                ),
                None,
            )
            if prev is not None:
                self._open_spans.remove(prev)
                span = replace(span, start=prev.start)
            (still_open if b == end and not final else spans).append(span)
        spans.extend(self._open_spans)  # not continued into this block: closed
        self._open_spans = still_open

    def _trim(self) -> None:
        keep_from = max(0, self._next_block * self.block - self.context)
        drop = keep_from - self._buf_first
        if drop > 0:
            self._buf = self._buf[drop:].copy()
            self._buf_first = keep_from
