"""Build any subset of the graph in one process, feed it, run it, get what it published.

For tests and scripts; no launch system::

    with Graph(params={'bp_playback': {'bag': 'bags/representative', 'rate': 0.0}}) as g:
        result = g.run()                      # until the end of the bag
    beats = result.messages['/bcg/beats']

Every node runs on one executor (by default rclpy's ``SingleThreadedExecutor`` made fair,
:func:`fair_executor`; or rclpy's ``EventsExecutor`` with ``executor='events'``; never
rclpy's multi-threaded executor, which is unusable with these wheels, docs/dds.md). A
collector node subscribes to the graph's topics
and keeps every message it receives (rclpy messages, in arrival order). :meth:`Graph.feed`
publishes arrays as pressure chunks when there is no playback node.

With ``bp_playback`` at ``rate`` 0 and no ``pace_topics`` given, the harness paces it on
the last chunk stream of the graph, so nothing is dropped however fast it runs.
"""

from __future__ import annotations

import functools
import importlib
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import bcg_msgs_py as bm
from bcg_nodes import domains
from bcg_nodes.runtime import ensure_local_discovery, shutdown, spin_until
from bcg_nodes.topics import (
    BEATS,
    BP_ESTIMATE,
    FORCE,
    LIMB,
    MEASURED_BEATS,
    MEASURED_BP_ESTIMATE,
    PRESSURE,
    TOPIC_TYPES,
    message_class,
)

__all__ = ['Graph', 'NODES', 'PIPELINE', 'Result', 'fair_executor']

NODES = {
    'bp_playback': 'bcg_nodes.nodes.playback:PlaybackNode',
    'aorta': 'bcg_nodes.nodes.aorta_node:AortaNode',
    'body': 'bcg_nodes.nodes.body_node:BodyNode',
    'wave_analysis': 'bcg_nodes.nodes.wave_analysis_node:WaveAnalysisNode',
    'measured_analysis': 'bcg_nodes.nodes.measured_analysis_node:MeasuredAnalysisNode',
    'bp_estimator': 'bcg_nodes.nodes.bp_estimator_node:BpEstimatorNode',
    'measured_bp_estimator': 'bcg_nodes.nodes.bp_estimator_node:MeasuredBpEstimatorNode',
    'recorder': 'bcg_nodes.nodes.recorder:RecorderNode',
    'monitor': 'bcg_nodes.nodes.monitor:MonitorNode',
}
"""Node name -> 'module:class'."""
PIPELINE = ('bp_playback', 'aorta', 'body', 'wave_analysis')


def fair_executor(context: Any) -> Any:
    """A ``SingleThreadedExecutor`` on ``context`` that runs every entity ready after a wait
    before it waits again, whatever timeouts ``spin_once`` is given.

    rclpy's executor keeps the ready entities of a wait in a generator, one per
    ``spin_once`` call, but starts a new wait (and drops the rest of that list) whenever
    ``spin_once`` gets other arguments than in its previous call. Spinning with alternating
    timeouts (``spin_once(0)`` after each chunk fed, ``spin_once(0.01)`` while waiting for
    the graph, as the harness and tests do) then runs only the first ready entity of each
    wait, in node then subscription order: a subscription behind one that data keeps
    arriving on never runs (the collector's ``/bcg/beats`` got 4 beats of each minute fed;
    the rest queued in DDS, more than the reader holds over hours: the soak's stall). One
    ``TimeoutObject`` holds the timeout, so the arguments stay the same and the wait's list
    is always used up first; the timeout of each new wait is the one given last.
    """
    return _fair_executor_class()(context=context)


@functools.cache
def _fair_executor_class() -> type:
    from rclpy.executors import (
        ConditionReachedException,
        ShutdownException,
        SingleThreadedExecutor,
        TimeoutException,
        TimeoutObject,
    )

    def never() -> bool:
        return False

    class FairSingleThreadedExecutor(SingleThreadedExecutor):
        """:func:`fair_executor`."""

        def __init__(self, *, context: Any = None) -> None:
            super().__init__(context=context)
            self._timeout = TimeoutObject(None)

        def spin_once(self, timeout_sec: float | None = None) -> None:
            """Run one ready callback: the next of the last wait's ready list, or wait (at
            most ``timeout_sec`` s; None: until something is ready) for new ones."""
            self._timeout.timeout = timeout_sec
            try:
                handler, _, _ = self.wait_for_ready_callbacks(self._timeout, None, never)
            except (ShutdownException, TimeoutException, ConditionReachedException):
                return
            handler()
            if handler.exception() is not None:
                raise handler.exception()

    return FairSingleThreadedExecutor


def node_class(name: str) -> type:
    """The class of a graph node by name (see :data:`NODES`)."""
    if name not in NODES:
        raise KeyError(f'unknown node {name!r}; nodes: {", ".join(NODES)}')
    module, cls = NODES[name].split(':')
    return getattr(importlib.import_module(module), cls)


@dataclass
class Result:
    """What a run produced: messages by topic (arrival order), the nodes, wall time (s)."""

    messages: dict[str, list[Any]]
    nodes: dict[str, Any]
    wall_s: float

    def chunks(self, topic: str) -> bm.StreamReport:
        """The chunk stream received on ``topic``, joined by sample index."""
        msgs = [
            m for m in self.messages.get(topic, []) if len(next(iter(bm.chunk_arrays(m).values())))
        ]
        msgtype = {PRESSURE: bm.PRESSURE_CHUNK, FORCE: bm.FORCE_CHUNK, LIMB: bm.LIMB_BCG_CHUNK}.get(
            topic, bm.FORCE_CHUNK
        )
        return bm.join_chunks(msgs, topic=topic, msgtype=msgtype)


class Graph:
    """A graph of limb-bcg nodes in this process.

    Parameters
    ----------
    nodes : sequence of str
        Which nodes (:data:`NODES` names); default the pipeline playback -> aorta -> body ->
        wave_analysis.
    params : mapping
        Per node name, its ROS parameters (``{'body': {'k5': 900e3}}``).
    collect : sequence of str
        Topics the collector keeps (default: pressure, force, limb, beats).
    executor : str
        ``'single'`` (default: :func:`fair_executor`) or ``'events'``.
    domain_id : int, optional
        DDS domain, used as given. Default: the domain this process claimed for its run
        (:func:`bcg_nodes.domains.claim_process_domain`, as a test session does, so the
        processes it starts join the graph), else one of the graph's own, leased until
        :meth:`close` -- no other run's messages reach it (:mod:`bcg_nodes.domains`). It is
        :attr:`domain_id`. Discovery stays on loopback unless the environment says otherwise.
    """

    def __init__(
        self,
        nodes: Sequence[str] = PIPELINE,
        params: Mapping[str, Mapping[str, Any]] | None = None,
        *,
        collect: Sequence[str] = (PRESSURE, FORCE, LIMB, BEATS),
        executor: str = 'single',
        domain_id: int | None = None,
    ) -> None:
        ensure_local_discovery()
        import rclpy
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        params = {k: dict(v) for k, v in (params or {}).items()}
        unknown = sorted(set(params) - set(nodes))
        if unknown:
            from difflib import get_close_matches

            from bcg_nodes.core.errors import ParameterError

            named = [
                f'{u} (did you mean {m[0]}?)' if (m := get_close_matches(u, nodes, 1)) else u
                for u in unknown
            ]
            raise ParameterError(
                f'parameters for nodes not in the graph: {", ".join(named)}; its nodes: '
                f'{", ".join(nodes)}'
            )
        if 'bp_playback' in nodes and params.get('bp_playback', {}).get('rate', 1.0) == 0:
            last = next((t for n, t in (('body', LIMB), ('aorta', FORCE)) if n in nodes), None)
            if last and not params['bp_playback'].get('pace_topics'):
                params['bp_playback']['pace_topics'] = [last]
        if 'bp_playback' in nodes:  # start once the in-process consumers are connected
            consumers = (PRESSURE in collect) + sum(
                n in nodes for n in ('aorta', 'wave_analysis', 'recorder', 'monitor')
            )
            params.setdefault('bp_playback', {}).setdefault('wait_for_subscribers', consumers)
        self._lease: domains.Lease | None = None
        if domain_id is None:
            domain_id = domains.process_domain()
        if domain_id is None:
            self._lease = domains.allocate({'graph': ' '.join(nodes)})
            domain_id = self._lease.domain_id
        self.domain_id: int = domain_id
        """The graph's DDS domain."""
        self.context = rclpy.Context()
        try:
            rclpy.init(context=self.context, domain_id=domain_id)
        except Exception:
            self._release_domain()
            raise
        if executor == 'events':
            from rclpy.experimental import EventsExecutor

            self.executor = EventsExecutor(context=self.context)
        elif executor == 'single':
            self.executor = fair_executor(self.context)
        else:
            raise ValueError(f"executor must be 'single' or 'events', got {executor!r}")
        self.nodes: dict[str, Any] = {}
        try:
            for name in nodes:
                overrides = [Parameter(k, value=v) for k, v in params.get(name, {}).items()]
                self.nodes[name] = node_class(name)(
                    context=self.context, parameter_overrides=overrides
                )
        except Exception:
            self.close()
            raise
        self._collector = Node('bcg_harness', context=self.context)
        self.messages: dict[str, list[Any]] = defaultdict(list)
        self.received: dict[str, int] = defaultdict(int)  # kept when messages are popped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        self._collected = tuple(collect)
        for topic in collect:
            cls = message_class(TOPIC_TYPES.get(topic, bm.PRESSURE_CHUNK))
            self._collector.create_subscription(
                cls, topic, lambda m, t=topic: self._collect(t, m), qos
            )
        self._feeder = self._collector.create_publisher(
            message_class(bm.PRESSURE_CHUNK), PRESSURE, qos
        )
        for node in (*self.nodes.values(), self._collector):
            self.executor.add_node(node)

    def _collect(self, topic: str, message: Any) -> None:
        self.messages[topic].append(message)
        self.received[topic] += 1

    @property
    def collector(self) -> Any:
        """The harness's own rclpy node, on the graph's executor: it collects the topics and
        owns :attr:`feeder`. Count a topic's publishers or subscribers with it, or add a
        publisher or subscription of your own."""
        return self._collector

    @property
    def feeder(self) -> Any:
        """The harness's reliable PressureChunk publisher on ``/bp/aortic``, the one
        :meth:`feed` uses; publish your own chunk messages with it."""
        return self._feeder

    # -- driving --------------------------------------------------------------------------

    def spin_until(self, condition: Callable[[], bool], timeout: float = 60.0) -> bool:
        """Spin until ``condition()`` is true or ``timeout`` s pass; returns the condition."""
        return spin_until(self.executor, condition, timeout)

    def wait_for_connections(self, timeout: float = 10.0) -> bool:
        """Spin until every collected topic with a publisher in the graph is matched."""

        def matched() -> bool:
            return all(self._collector.count_publishers(t) > 0 for t in self._expected())

        return self.spin_until(matched, timeout)

    def _expected(self) -> list[str]:
        produced = {
            'bp_playback': [PRESSURE],
            'aorta': [FORCE],
            'body': [LIMB],
            'wave_analysis': [BEATS],
            'bp_estimator': [BP_ESTIMATE],
            'measured_bp_estimator': [MEASURED_BP_ESTIMATE],
        }
        return [t for n in self.nodes for t in produced.get(n, [])]

    def feed(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        p2: np.ndarray,
        sample_rate: float,
        *,
        chunk_size: int = 50,
        first_sample_index: int = 0,
        start_ns: int = 0,
        end: bool = True,
        ahead_s: float = 5.0,
    ) -> int:
        """Publish pressure arrays (Pa) as chunks on /bp/aortic, paced on the graph's last
        chunk stream so nothing is dropped; ``end`` adds the end-of-stream marker."""
        from bcg_nodes.nodes.common import chunk_message

        self.spin_until(lambda: self._collector.count_subscribers(PRESSURE) > 1, 10.0)
        last = LIMB if 'body' in self.nodes else FORCE if 'aorta' in self.nodes else PRESSURE
        n, sent = len(p0), 0
        for offset in range(0, n, chunk_size):

            def caught_up(offset: int = offset) -> bool:
                got = self.messages.get(last, [])
                done = max(
                    (
                        int(m.first_sample_index) + len(next(iter(bm.chunk_arrays(m).values())))
                        for m in got[-3:]
                    ),
                    default=first_sample_index,
                )
                return offset + first_sample_index - done <= ahead_s * sample_rate

            self.spin_until(caught_up, 30.0)
            self._feeder.publish(
                chunk_message(
                    bm.PRESSURE_CHUNK,
                    stamp_ns=start_ns + round(offset / sample_rate * 1e9),
                    sample_rate=sample_rate,
                    first_sample_index=first_sample_index + offset,
                    p0_inlet=p0[offset : offset + chunk_size],
                    p1_arch=p1[offset : offset + chunk_size],
                    p2_outlet=p2[offset : offset + chunk_size],
                )
            )
            sent += 1
            self.executor.spin_once(timeout_sec=0)
        if end:
            self._feeder.publish(
                chunk_message(
                    bm.PRESSURE_CHUNK,
                    stamp_ns=start_ns + round(n / sample_rate * 1e9),
                    sample_rate=sample_rate,
                    first_sample_index=first_sample_index + n,
                    p0_inlet=np.empty(0),
                    p1_arch=np.empty(0),
                    p2_outlet=np.empty(0),
                )
            )
        return sent

    def ended(self) -> bool:
        """Every node has seen the end of the stream and the collector has its outputs."""
        n = self.nodes
        checks = []
        if 'bp_playback' in n:
            checks.append(n['bp_playback'].finished)
        if 'aorta' in n:
            checks.append(n['aorta'].counters['pressure_end_markers'] > 0)
        if 'body' in n:
            checks.append(n['body'].counters['force_end_markers'] > 0)
            if LIMB in self._collected:
                checks.append(
                    any(len(m.scale_displacement) == 0 for m in self.messages.get(LIMB, [])[-2:])
                )
        if 'wave_analysis' in n:
            w = n['wave_analysis']
            checks.append(
                w.counters['ends_of_stream'] > 0 and self.received[BEATS] >= w.counters['beats']
            )
        if 'measured_analysis' in n:
            m = n['measured_analysis']
            checks.append(m.finished)
            if MEASURED_BEATS in self._collected:
                checks.append(self.received[MEASURED_BEATS] >= m.counters['beats'])
        for name, source in (
            ('bp_estimator', 'wave_analysis'),
            ('measured_bp_estimator', 'measured_analysis'),
        ):
            if name not in n:
                continue
            est = n[name]
            if source in n:  # every beat its source published has been estimated
                checks.append(est.counters['beats'] >= n[source].counters['beats'])
            topic = est.param('output_topic')
            if topic in self._collected:
                checks.append(self.received[topic] >= est.counters['estimates'])
        return all(checks)

    def run(
        self,
        *,
        beats: int | None = None,
        end_of_stream: bool = True,
        timeout: float = 120.0,
        until: Callable[[], bool] | None = None,
    ) -> Result:
        """Spin until ``until()``, ``beats`` beats collected, or the end of the stream."""
        t0 = time.monotonic()
        self.wait_for_connections()

        def done() -> bool:
            if until is not None and until():
                return True
            if beats is not None and self.received[BEATS] >= beats:
                return True
            return end_of_stream and beats is None and until is None and self.ended()

        if not self.spin_until(done, timeout):
            raise TimeoutError(
                f'the graph did not finish within {timeout:g} s; counters: '
                + '; '.join(f'{k}: {dict(v.counters)}' for k, v in self.nodes.items())
            )
        return Result(dict(self.messages), dict(self.nodes), time.monotonic() - t0)

    def close(self) -> None:
        """Destroy the nodes and shut the graph's context down."""
        for node in getattr(self, 'nodes', {}).values():
            finish = getattr(node, 'finish', None)
            if finish is not None and type(node).__name__ == 'RecorderNode':
                finish()
        nodes = (*getattr(self, 'nodes', {}).values(), getattr(self, '_collector', None))
        shutdown(self.context, nodes, getattr(self, 'executor', None))
        self._release_domain()

    def _release_domain(self) -> None:
        lease = getattr(self, '_lease', None)
        if lease is not None:
            lease.release()

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
