"""Run one node as its own process: ``bcg node NAME --ros-args ...`` and the console scripts.

DDS discovery stays on loopback unless the user set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or
``ROS_STATIC_PEERS``. SIGINT and SIGTERM stop the node cleanly: a node with a ``finish()``
method (the recorder closes its bag, the body filter flushes) gets it called first.
Exit codes: 0 clean stop, 1 the node could not start (one line says why).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from bcg_nodes.runtime import ensure_local_discovery, shutdown

__all__ = ['run_node']


def run_node(make: Callable[..., Any], argv: Sequence[str] | None = None) -> int:
    """Create the node from ``make(context=...)`` with ``--ros-args`` from argv and spin it."""
    ensure_local_discovery()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    args = list(sys.argv if argv is None else ['bcg-node', *argv])
    context = rclpy.Context()
    rclpy.init(
        args=args, context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    stop = {'now': False}

    def on_signal(signum: int, frame: Any) -> None:
        stop['now'] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = make(context=context)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        shutdown(context)
        return 1
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while not stop['now'] and context.ok():
            executor.spin_once(timeout_sec=0.1)
            if getattr(node, 'done', False):
                break
    except ExternalShutdownException:
        pass
    finally:
        shutdown(context, [node], executor, finish=True)
    return 0
