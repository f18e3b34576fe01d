"""The per-chunk work of the graph's model nodes, ROS-free: pressure -> force -> limb BCG.

:class:`AortaStage` (the ``aorta`` node) turns a pressure chunk stream into force-BCG
chunks with eq. 1 (:mod:`bcg_nodes.core.aorta`); :class:`BodyStage` (the ``body`` node)
turns a force chunk stream into limb-BCG chunks with the streaming 5-DOF filter
(:class:`~bcg_nodes.core.streaming.StreamingBodyFilter`). Each follows its input's
continuity (:mod:`bcg_nodes.core.continuity`, counted under the input stream's name) and
returns the :class:`~bcg_nodes.core.continuity.SampleChunk` s to publish, stamped on the
input stream's time base, so that the node only decodes, calls :meth:`process` and
publishes. The offline model (:func:`bcg_nodes.core.pipeline.run_model`) calls the same
functions on whole arrays. (The wave analysis' stage is
:class:`bcg_nodes.core.analysis.StreamAnalysis`.)
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping

import numpy as np

from bcg_nodes.core.aorta import AortaParams, ascending_component, descending_component
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.continuity import Event, SampleChunk, StreamTracker, TimeBase
from bcg_nodes.core.plausibility import FORCE_LIMIT_N, possible_runs
from bcg_nodes.core.streaming import StreamingBodyFilter, StreamOutput

__all__ = ['AortaStage', 'BodyStage', 'finite_runs']

Report = Callable[[str], None]
"""Told, in one line, why samples or a chunk were dropped as unusable."""


def finite_runs(*signals: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` of the runs of samples finite in every signal (equal shapes (n,)):
    NaN and +-inf are left out."""
    n = len(signals[0])
    if not n:
        return []
    good = np.logical_and.reduce([np.isfinite(s) for s in signals])
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


class AortaStage:
    """Pressure chunks (``p0_inlet``, ``p1_arch``, ``p2_outlet``, Pa) -> force chunks (N).

    Each output chunk has ``force`` and its ``ascending`` and ``descending`` components
    (eq. 1) and keeps the input's rate, indices and time base. Repeated samples are dropped
    (continuity counted as ``pressure_*``). Non-finite pressure samples, and physically
    impossible ones (outside :data:`~bcg_nodes.core.plausibility.PRESSURE_RANGE_PA`,
    whatever their magnitude), are not passed on: the chunk is split around them and they
    are skipped (a gap in the force stream's indices, counted as ``skipped_samples``, the
    impossible ones also as ``impossible_samples``, reported), so neither NaN nor an
    impossible force reaches the body filter.
    The end-of-stream marker is passed on. ``force_samples`` counts the force samples.

    Parameters
    ----------
    params : AortaParams
        The areas; :attr:`params` may be replaced at any time.
    counts : Counter, optional
        Where to count (default a new one, :attr:`counts`).
    report : callable, optional
        Told when samples are skipped.
    """

    def __init__(
        self,
        params: AortaParams,
        *,
        counts: Counter[str] | None = None,
        report: Report | None = None,
    ) -> None:
        self.params = params
        self.counts: Counter[str] = Counter() if counts is None else counts
        self._input = StreamTracker(counts=self.counts, prefix='pressure_')
        self._report = report

    def process(
        self, first: int, rate: float, stamp_ns: int, arrays: Mapping[str, np.ndarray]
    ) -> list[SampleChunk]:
        """One pressure chunk (first sample's index and stamp (ns), rate (Hz), arrays)."""
        verdict = self._input.accept(first, len(arrays['p0_inlet']), rate, stamp_ns)
        if verdict.event is Event.REPEAT:
            return []
        if verdict.event is Event.END:
            empty = np.empty(0)
            return [SampleChunk(first, stamp_ns, rate, dict.fromkeys(_FORCES, empty))]
        p = verdict.part(arrays)
        p0, p1, p2 = p['p0_inlet'], p['p1_arch'], p['p2_outlet']
        runs = possible_runs(p0, p1, p2)
        skipped = len(p0) - sum(hi - lo for lo, hi in runs)
        if skipped:
            self.counts['skipped_samples'] += skipped
            finite = np.isfinite(p0) & np.isfinite(p1) & np.isfinite(p2)
            impossible = int(np.count_nonzero(finite)) - (len(p0) - skipped)
            self.counts['impossible_samples'] += impossible
            if self._report is not None:
                what = 'non-finite or physically impossible' if impossible else 'non-finite'
                self._report(f'{what} pressure samples skipped (gaps in the force stream)')
        time_base = self._input.time_base
        out = []
        for lo, hi in runs:
            asc = ascending_component(p0[lo:hi], p1[lo:hi], self.params)
            desc = descending_component(p1[lo:hi], p2[lo:hi], self.params)
            i = verdict.first + lo
            out.append(
                SampleChunk(
                    i,
                    time_base.stamp_ns(i),
                    rate,
                    {'force': asc + desc, 'ascending': asc, 'descending': desc},
                )
            )
            self.counts['force_samples'] += hi - lo
        return out


_FORCES = ('force', 'ascending', 'descending')


class BodyStage:
    """Force chunks (``force``, N) -> limb-BCG chunks: ``scale_displacement`` x5 (m),
    ``wrist_displacement`` x2 (m), ``wrist_acceleration`` ẍ2 (m/s^2).

    The filter looks 4 samples ahead, so each output chunk covers the samples it could
    complete, stamped at its own first sample on the input's time base; together the output
    chunks cover every input sample exactly once. By the input's continuity (counted as
    ``force_*``):

    * START: the filter starts at rest at the chunk's first sample;
    * GAP, RESTART: what the filter holds is flushed (stamped on the stream's time base
      before the chunk), then the filter restarts at rest at the chunk's first sample (at
      the chunk's rate); the gap stays a gap downstream;
    * RATE_CHANGE: the filter is re-discretised at the new rate carrying the physical state
      (:meth:`StreamingBodyFilter.set_sample_rate`); the old-rate outputs still pending come
      first, stamped on the old time base;
    * REPEAT: dropped; END: the filter is flushed and the marker passed on.

    A chunk with non-finite force, or force beyond
    :data:`~bcg_nodes.core.plausibility.FORCE_LIMIT_N` (physically impossible), is rejected
    (counted as ``rejected_chunks``, reported): the filter is flushed and starts again at
    rest after it, so the rejected samples are a gap in the limb stream's indices.
    ``limb_samples`` counts the output samples.

    Parameters
    ----------
    params : BodyParams
        The body (Table 1); see :meth:`set_params`.
    counts : Counter, optional
        Where to count (default a new one, :attr:`counts`).
    report : callable, optional
        Told when a chunk is rejected.
    """

    def __init__(
        self,
        params: BodyParams,
        *,
        counts: Counter[str] | None = None,
        report: Report | None = None,
    ) -> None:
        self._params = params
        self.counts: Counter[str] = Counter() if counts is None else counts
        self._input = StreamTracker(counts=self.counts, prefix='force_')
        self._report = report
        self._filter: StreamingBodyFilter | None = None
        self._next_out = 0  # stream index of the next output sample

    def set_params(self, params: BodyParams) -> None:
        """New body parameters, applied mid-stream with the state carried and a 50 ms
        crossfade."""
        self._params = params
        if self._filter is not None:
            self._filter.set_params(params)

    def process(
        self, first: int, rate: float, stamp_ns: int, force: np.ndarray
    ) -> list[SampleChunk]:
        """One force chunk (first sample's index and stamp (ns), rate (Hz), force (N))."""
        verdict = self._input.accept(first, len(force), rate, stamp_ns)
        event, before = verdict.event, verdict.before
        out: list[SampleChunk] = []
        if event is Event.REPEAT:
            return out
        if event is Event.END:
            if self._filter is not None:
                out += self._chunks(self._filter.flush(), before)
            return [*out, SampleChunk(first, stamp_ns, rate, dict.fromkeys(_LIMB, np.empty(0)))]
        if self._filter is None:
            self._filter = StreamingBodyFilter(rate, self._params)
            self._next_out = verdict.first
        elif event in (Event.GAP, Event.RESTART):
            out += self._chunks(self._filter.flush(), before)
            if rate == self._filter.fs:
                self._filter.reset()
            else:
                self._filter = StreamingBodyFilter(rate, self._params)
            self._next_out = verdict.first
        elif event is Event.RATE_CHANGE:
            out += self._chunks(self._filter.set_sample_rate(rate), before)
        new = force[verdict.new]
        try:
            if new.size and possible_runs(new, low=-FORCE_LIMIT_N, high=FORCE_LIMIT_N) != [
                (0, new.size)
            ]:
                raise ValueError(
                    f'force must be finite and within +-{FORCE_LIMIT_N:g} N (physically possible)'
                )
            limb = self._filter.process(new)
        except ValueError as exc:  # non-finite or impossible force: say so, keep running
            self.counts['rejected_chunks'] += 1
            if self._report is not None:
                self._report(f'chunk at {verdict.first} rejected: {exc}')
            # what the filter holds goes out; it starts again at rest after the chunk
            out += self._chunks(self._filter.flush(), self._input.time_base)
            self._filter = None
            return out
        return out + self._chunks(limb, self._input.time_base)

    def flush(self) -> list[SampleChunk]:
        """What the filter still holds (the stream stops)."""
        if self._filter is None:
            return []
        return self._chunks(self._filter.flush(), self._input.time_base)

    def _chunks(self, limb: StreamOutput, time_base: TimeBase | None) -> list[SampleChunk]:
        """Filter output as a chunk (none if empty), at the next output index, stamped on
        ``time_base`` (the stream's when the samples came)."""
        if len(limb) == 0:
            return []
        first = self._next_out
        self._next_out += len(limb)
        self.counts['limb_samples'] += len(limb)
        base = TimeBase(0, limb.fs) if time_base is None else time_base
        arrays = {'scale_displacement': limb.x5, 'wrist_displacement': limb.x2}
        arrays['wrist_acceleration'] = limb.a2
        return [SampleChunk(first, base.stamp_ns(first), limb.fs, arrays)]


_LIMB = ('scale_displacement', 'wrist_displacement', 'wrist_acceleration')
