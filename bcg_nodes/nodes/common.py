"""What every limb-bcg node shares: validated parameters, QoS from parameters, diagnostics.

A node declares its parameters as :class:`Param` s. Each has a type (taken from its
default), a description, and optionally a check that returns a reason when a value is not
acceptable. Values given at start-up are checked too (a bad one stops the node with the
reason); a run-time update that fails a check is refused with the reason and the old value
kept (``ros2 param set`` prints it). Accepted updates reach :meth:`BcgNode.on_parameters`.

Every node has the parameters ``qos_reliability`` (``reliable``, the default, or
``best_effort``) and ``qos_depth``, read by :meth:`BcgNode.qos`, and publishes
``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` once a second of *wall* time (so
that it keeps its pace under simulated time) with the node's health and counters.
``use_sim_time`` is rclpy's own parameter and is honoured by every node clock.
"""

from __future__ import annotations

import difflib
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from bcg_nodes.core.continuity import SampleChunk
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.topics import DIAGNOSTICS

__all__ = [
    'BcgNode',
    'Param',
    'chunk_bytes',
    'chunk_message',
    'sample_chunk_bytes',
    'finite_positive',
    'one_of',
    'non_negative',
]

Check = Callable[[Any], 'str | None']


def finite_positive(value: Any) -> str | None:
    """A check: the value must be a finite number > 0."""
    return (
        None
        if isinstance(value, (int, float)) and math.isfinite(value) and value > 0
        else f'must be a finite number > 0, got {value!r}'
    )


def non_negative(value: Any) -> str | None:
    """A check: the value must be a finite number >= 0."""
    return (
        None
        if isinstance(value, (int, float)) and math.isfinite(value) and value >= 0
        else f'must be a finite number >= 0, got {value!r}'
    )


def one_of(*allowed: str) -> Check:
    """A check: the value must be one of ``allowed``."""

    def check(value: Any) -> str | None:
        return None if value in allowed else f'must be one of {", ".join(allowed)}, got {value!r}'

    return check


@dataclass(frozen=True)
class Param:
    """A node parameter: name, default (its type is the parameter's type), help, check."""

    name: str
    default: Any
    description: str
    check: Check | None = None
    read_only: bool = False


_COMMON = (
    Param(
        'qos_reliability',
        'reliable',
        'QoS reliability of data topics: reliable or '
        'best_effort (a best-effort publisher reaches no reliable subscriber)',
        one_of('reliable', 'best_effort'),
        read_only=True,
    ),
    Param(
        'qos_depth',
        1000,
        'QoS history depth of data topics (messages)',
        lambda v: None if isinstance(v, int) and v > 0 else f'must be an integer > 0, got {v!r}',
        read_only=True,
    ),
)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

DIAGNOSTICS_PERIOD_S = 1.0
"""Wall s between two /diagnostics statuses of a node: its heartbeat (the status carries
``heartbeat``, the statuses published so far, and ``period_s``; a monitor takes a node whose
statuses stopped for a few periods as STALE)."""
INPUT_STALE_S = 5.0
"""A node whose input stream stopped mid-stream (chunks came, then neither chunks nor the
end-of-stream marker for this long, wall s) reports STALE, "no input for X s"."""
REPEATS_LOG_S = 10.0
"""Repeated chunks dropped are logged at their first and then at most once in this long (s)."""


class _StreamCounters(Counter):
    """A node's counters: ``on_count(key, total)`` is called when a stream's ``*_restarts``
    or ``*_repeats`` count goes up (the trackers count there as they judge each chunk)."""

    def __init__(self, on_count: Callable[[str, int], None]) -> None:
        super().__init__()
        self._on_count = on_count

    def __setitem__(self, key: str, value: int) -> None:
        old = self.get(key, 0)
        super().__setitem__(key, value)
        if value > old and key.endswith(('_restarts', '_repeats')):
            self._on_count(key, value)


class BcgNode(Node):
    """Base class of the limb-bcg nodes.

    Parameters
    ----------
    name : str
        Node name.
    params : sequence of Param
        The node's own parameters (``qos_*`` are added).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``,
        ``parameter_overrides``, ``namespace`` ...).

    Raises
    ------
    ParameterError
        A start-up parameter value fails its check or has the wrong type, or a value is
        given for a parameter the node does not have (named with its closest match); the
        message names it and says why. An integer for a float parameter (``m1:=10``) is
        taken as that float: ROS 2 refuses it, but it is the same value (exact below 2**53),
        and a user writing ``m1:=10`` or ``m1: 10`` in YAML means 10 kg.
    """

    def __init__(self, name: str, params: Sequence[Param], **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._param_specs = {p.name: p for p in (*_COMMON, *params)}
        overrides = _overrides(self)
        for p in self._param_specs.values():
            given = overrides.get(p.name)
            if (
                given is not None
                and isinstance(p.default, float)
                and given.type_ == Parameter.Type.INTEGER
            ):  # m1:=10 means 10 kg: an integer for a double parameter is taken as that double
                overrides[p.name] = Parameter(p.name, Parameter.Type.DOUBLE, float(given.value))
            descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only)
            try:
                if p.default == []:
                    # rclpy takes an empty list for a byte array, which refuses strings: a
                    # string array, its empty default set explicitly (none given), then made
                    # read-only if it is
                    writable = ParameterDescriptor(description=p.description)
                    got = self.declare_parameter(p.name, Parameter.Type.STRING_ARRAY, writable)
                    if got.value is None:
                        self.set_parameters([Parameter(p.name, Parameter.Type.STRING_ARRAY, [])])
                    if p.read_only:
                        self.set_descriptor(
                            p.name,
                            ParameterDescriptor(
                                description=p.description,
                                read_only=True,
                                type=ParameterType.PARAMETER_STRING_ARRAY,
                            ),
                        )
                else:
                    self.declare_parameter(p.name, p.default, descriptor)
            except InvalidParameterTypeException:
                got = overrides[p.name].value
                raise ParameterError(
                    f'{name}: parameter {p.name} must be of type '
                    f'{type(p.default).__name__}, got {got!r}'
                ) from None
            reason = self._reason(p, self.get_parameter(p.name).value)
            if reason:
                raise ParameterError(f'{name}: parameter {p.name} {reason}')
        _refuse_unknown(self, name, overrides)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._accepted)
        self.counters: Counter[str] = _StreamCounters(self._stream_event)
        self.health: tuple[int, str] = (OK, 'ok')
        self._heartbeat = 0
        self._repeats_logged: dict[str, float] = {}
        self._inputs: dict[str, tuple[int, int]] = {}  # stream -> (chunks, end markers)
        self._ended: set[str] = set()  # input streams whose last event was their end marker
        self._input_at = time.monotonic()  # when the input last moved (wall s)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._diag_timer = self.create_timer(
            DIAGNOSTICS_PERIOD_S,
            self.publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )

    # -- parameters -----------------------------------------------------------------------

    def param(self, name: str) -> Any:
        """The current value of a parameter."""
        return self.get_parameter(name).value

    @property
    def param_specs(self) -> Mapping[str, Param]:
        """Every parameter the node declares (the common ones and its own), by name, with its
        default, description and check (read-only)."""
        return MappingProxyType(self._param_specs)

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        """Called after an accepted run-time update, with the new values. Override."""

    def _reason(self, p: Param, value: Any) -> str | None:
        want = type(p.default)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            return f'must be of type {want.__name__}, got {value!r}'
        return p.check(value) if p.check else None

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            p = self._param_specs.get(param.name)
            if p is None:
                continue
            reason = self._reason(p, param.value)
            if reason:
                self.counters['parameter_updates_refused'] += 1
                self.get_logger().warning(f'refused {param.name} = {param.value!r}: {reason}')
                return SetParametersResult(successful=False, reason=f'{param.name} {reason}')
        return SetParametersResult(successful=True)

    def _accepted(self, params: list[Parameter]) -> None:
        changed = {p.name: p.value for p in params if p.name in self._param_specs}
        if changed:
            self.counters['parameter_updates'] += 1
            self.on_parameters(changed)

    # -- QoS ------------------------------------------------------------------------------

    def qos(self) -> QoSProfile:
        """The data-topic QoS from ``qos_reliability`` and ``qos_depth``."""
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.param('qos_depth'),
            reliability=ReliabilityPolicy.RELIABLE
            if self.param('qos_reliability') == 'reliable'
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE,
        )

    # -- diagnostics ----------------------------------------------------------------------

    def set_health(self, level: int, message: str) -> None:
        """Set the level (OK, WARN, ERROR) and message reported in diagnostics."""
        self.health = (level, message)

    def diagnostic_values(self) -> dict[str, str]:
        """Key/values reported in diagnostics; override to add more (call super)."""
        return {k: str(v) for k, v in sorted(self.counters.items())}

    def _stream_event(self, key: str, total: int) -> None:
        """Log a stream's restart (a new stream: what depends on the old one starts over) and
        repeated chunks dropped (the first, then at most every :data:`REPEATS_LOG_S`)."""
        stream = key.rsplit('_', 1)[0]
        if key.endswith('_restarts'):
            self.get_logger().warning(
                f'new {stream} stream (its indices started over: a restarted source or another '
                f'bag); starting over on it (restart {total})'
            )
            return
        now = time.monotonic()
        if now - self._repeats_logged.get(key, -math.inf) >= REPEATS_LOG_S:
            self._repeats_logged[key] = now
            self.get_logger().warning(
                f'dropping repeated {stream} chunks: samples already taken ({total} so far; a '
                'duplicate, or a source sending the same stream again without its end marker)'
            )

    def input_status(self) -> tuple[int, str]:
        """``(STALE, 'no input for X s ...')`` once an input stream stopped mid-stream for
        :data:`INPUT_STALE_S`, else :attr:`health`. Input streams are those counted as
        ``<stream>_chunks`` (the trackers' counts)."""
        now = time.monotonic()
        for key, chunks in list(self.counters.items()):
            if not key.endswith('_chunks'):
                continue
            stream = key[: -len('_chunks')]
            seen = (chunks, self.counters[f'{stream}_end_markers'])
            old = self._inputs.get(stream)
            if seen != old:
                self._inputs[stream] = seen
                self._input_at = now
                before = old or (0, 0)
                if seen[1] > before[1]:  # its end marker came (after any chunks since)
                    self._ended.add(stream)
                elif seen[0] > before[0]:
                    self._ended.discard(stream)
        open_streams = sorted(set(self._inputs) - self._ended)
        idle = now - self._input_at
        if open_streams and idle > INPUT_STALE_S:
            return STALE, (
                f'no input for {idle:.0f} s ({", ".join(open_streams)} stopped before its '
                'end-of-stream marker)'
            )
        return self.health

    def publish_diagnostics(self) -> None:
        """Publish this node's status on /diagnostics now (with its heartbeat)."""
        level, message = self.input_status()
        self._heartbeat += 1
        values = {
            **self.diagnostic_values(),
            'heartbeat': str(self._heartbeat),
            'period_s': f'{DIAGNOSTICS_PERIOD_S:g}',
        }
        status = DiagnosticStatus(
            level=bytes([level]) if isinstance(level, int) else level,
            name=f'limb_bcg: {self.get_fully_qualified_name()}',
            message=message,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(msg)


def _overrides(node: Node) -> dict[str, Parameter]:
    """The parameter values given to a node (``-p``, ``--params-file``, ``parameter_overrides``):
    rclpy keeps them, unpublished, in ``Node._parameter_overrides``."""
    got = getattr(node, '_parameter_overrides', None)
    return got if isinstance(got, dict) else {}


def _refuse_unknown(node: Node, name: str, overrides: Mapping[str, Parameter]) -> None:
    """A value given for a parameter the node does not have (rclpy would drop it silently)
    stops the node, naming the closest parameter."""
    unknown = sorted(k for k in overrides if not node.has_parameter(k))
    if not unknown:
        return
    known = [p for p in node._parameters]  # every declared name, rclpy's own included
    hints = []
    for k in unknown:
        close = difflib.get_close_matches(k, known, n=1)
        hints.append(f'{k} (did you mean {close[0]}?)' if close else k)
    raise ParameterError(
        f'{name}: unknown parameter {", ".join(hints)}; its parameters: {", ".join(sorted(known))}'
    )


def chunk_bytes(
    msgtype: str,
    *,
    stamp_ns: int,
    sample_rate: float,
    first_sample_index: int,
    frame_id: str = '',
    **arrays: Any,
) -> bytes:
    """The CDR bytes of a chunk message from numpy arrays (what the nodes publish: rclpy
    takes ``bytes`` and skips building a message; equal to :func:`chunk_message`'s message
    serialized)."""
    import bcg_msgs_py as bm

    return bm.chunk_to_cdr(
        msgtype,
        stamp_ns=max(0, stamp_ns),
        sample_rate=sample_rate,
        first_sample_index=first_sample_index,
        frame_id=frame_id,
        **arrays,
    )


def sample_chunk_bytes(
    msgtype: str, chunk: SampleChunk, frame_id: str | None = None, **arrays: Any
) -> bytes:
    """:func:`chunk_bytes` of a core :class:`SampleChunk`: its index, stamp, rate and arrays
    (or ``arrays`` in their place), with ``frame_id`` (default: the chunk's frame)."""
    return chunk_bytes(
        msgtype,
        stamp_ns=chunk.stamp_ns,
        sample_rate=chunk.rate,
        first_sample_index=chunk.first,
        frame_id=chunk.frame if frame_id is None else frame_id,
        **(arrays or chunk.arrays),
    )


def chunk_message(
    msgtype: str,
    *,
    stamp_ns: int,
    sample_rate: float,
    first_sample_index: int,
    frame_id: str = '',
    **arrays: Any,
) -> Any:
    """An rclpy chunk message from numpy arrays (validated by bcg_msgs_py.make_chunk)."""
    import bcg_msgs_py as bm

    return bm.to_rclpy(
        bm.make_chunk(
            msgtype,
            stamp_ns=max(0, stamp_ns),
            sample_rate=sample_rate,
            first_sample_index=first_sample_index,
            frame_id=frame_id,
            **arrays,
        )
    )
