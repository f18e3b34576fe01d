"""A tool's own way into a live graph: a hidden node on a DDS domain, in a context of its own.

:class:`HiddenParticipant` is what ``bcg param`` (:mod:`bcg_nodes.params_client`) and
``bcg up``'s watch (:mod:`bcg_nodes.launch`) stand on: an rclpy context on ``domain_id``
(None: ``$ROS_DOMAIN_ID``; discovery on loopback,
:func:`bcg_nodes.runtime.ensure_local_discovery`) without rclpy's signal handlers, one
node named ``_bcg_<role>_<pid>`` (a leading ``_`` hides it from node lists) and an executor
to spin it. Closing it (or leaving its ``with``)
leaves the graph.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from bcg_nodes.runtime import ensure_local_discovery, shutdown

__all__ = ['HiddenParticipant']


class HiddenParticipant:
    """A hidden node ``_bcg_<role>_<pid>`` on DDS domain ``domain_id``; ``node_options`` go
    to :class:`rclpy.node.Node` (e.g. ``start_parameter_services=False``)."""

    def __init__(self, role: str, domain_id: int | None = None, **node_options: Any) -> None:
        ensure_local_discovery()
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = rclpy.Context()
        rclpy.init(
            args=[],
            context=self.context,
            domain_id=domain_id,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
        self.node = Node(f'_bcg_{role}_{os.getpid()}', context=self.context, **node_options)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> HiddenParticipant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Leave the graph (safe to call twice)."""
        shutdown(self.context, [self.node], self.executor)

    def spin(self, seconds: float, until: Callable[[], bool] = lambda: False) -> bool:
        """Take messages for up to ``seconds`` (wall), or until ``until()`` holds; returns it."""
        deadline = time.monotonic() + seconds
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True
