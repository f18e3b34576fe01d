"""What every process of the project shares: its DDS environment, JSON output and shutdown.

- :func:`ensure_local_discovery` keeps DDS discovery on this machine
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the user chose a range or static
  peers; see ``docs/dds.md``. Call it before rclpy is initialised.
- :func:`jsonable` turns results (numpy scalars, NaN, tuples) into values ``json.dumps``
  writes as valid JSON; :func:`to_json` is the one JSON writer of the CLI and benchmarks.
- :func:`shutdown` destroys nodes and shuts their context down, never raising on the way out;
  :func:`stop_processes` ends child processes (a signal, then a kill for what stays).
- :func:`spin_until` spins an executor until a condition holds or a timeout passes.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

__all__ = [
    'ensure_local_discovery',
    'jsonable',
    'shutdown',
    'spin_until',
    'stop_processes',
    'to_json',
]


def ensure_local_discovery() -> None:
    """Keep DDS discovery on loopback unless the user set a range or ``ROS_STATIC_PEERS``."""
    if 'ROS_STATIC_PEERS' not in os.environ:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def jsonable(value: Any) -> Any:
    """``value`` with NaN/inf as ``None``, numpy scalars and arrays as Python numbers/lists,
    tuples as lists and mapping keys as strings, so that the JSON output is valid."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    return value


def to_json(value: Any, *, indent: int | None = None) -> str:
    """Valid JSON text of ``value`` (via :func:`jsonable`); one line unless ``indent``."""
    separators = (',', ':') if indent is None else None
    return json.dumps(
        jsonable(value), allow_nan=False, ensure_ascii=False, indent=indent, separators=separators
    )


def shutdown(
    context: Any, nodes: Iterable[Any] = (), executor: Any = None, *, finish: bool = False
) -> None:
    """End a process's graph: optionally ``finish()`` the nodes, then destroy them and shut
    ``executor`` and the rclpy ``context`` down.

    With ``finish``, every node that has a ``finish()`` method (the recorder closes its bag,
    the body filter flushes its tail) gets it called, and ``executor`` spins for ~0.2 s so
    the last messages go out. Safe to call twice and on a context a signal already shut
    down: the end of a process must not raise over the error (or Ctrl-C) that ended it.
    """
    nodes = [n for n in nodes if n is not None]
    if finish:
        for node in nodes:
            if hasattr(node, 'finish'):
                node.finish()
        if executor is not None and context.ok():
            for _ in range(20):
                executor.spin_once(timeout_sec=0.01)
    if executor is not None:
        executor.shutdown()
    for node in nodes:
        try:
            node.destroy_node()
        except Exception:  # a node half-built or already destroyed
            pass
    context.try_shutdown()


def stop_processes(
    procs: Iterable[subprocess.Popen], sig: int = signal.SIGINT, timeout: float = 10.0
) -> list[int]:
    """Send ``sig`` to every process still running, wait up to ``timeout`` s for each and kill
    what is left; returns the exit codes."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append(p.wait(timeout=timeout))
    return codes


def spin_until(
    executor: Any, condition: Callable[[], bool], timeout: float, *, step: float = 0.01
) -> bool:
    """Spin ``executor`` (``spin_once`` of at most ``step`` s) until ``condition()`` holds or
    ``timeout`` s pass; returns the condition."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=step)
    return condition()
