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

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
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
    ValueError
        A start-up parameter value fails its check; the message names it and says why.
    """

    def __init__(self, name: str, params: Sequence[Param], **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._param_specs = {p.name: p for p in (*_COMMON, *params)}
        for p in self._param_specs.values():
            self.declare_parameter(
                p.name,
                p.default,
                ParameterDescriptor(description=p.description, read_only=p.read_only),
            )
            reason = self._reason(p, self.get_parameter(p.name).value)
            if reason:
                raise ParameterError(f'{name}: parameter {p.name} {reason}')
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._accepted)
        self.counters: Counter[str] = Counter()
        self.health: tuple[int, str] = (OK, 'ok')
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._diag_timer = self.create_timer(
            1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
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

    def publish_diagnostics(self) -> None:
        """Publish this node's status on /diagnostics now."""
        level, message = self.health
        status = DiagnosticStatus(
            level=bytes([level]) if isinstance(level, int) else level,
            name=f'limb_bcg: {self.get_fully_qualified_name()}',
            message=message,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in self.diagnostic_values().items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(msg)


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
