"""The graph as one process per node (``bcg up``): start ``bcg node NAME`` children, watch
them and the graph, stop them in order.

- :class:`Processes` starts each node as ``bcg node NAME --ros-args ...`` (the recorder as
  ``bcg record``, which waits for the end of the streams in progress when stopped)
  in a process group of its own (a Ctrl-C in the terminal reaches only the parent, which
  stops the children in order), with :data:`PARENT_ENV` set: a child whose parent is gone
  (killed, even by SIGKILL) stops itself (:func:`bcg_nodes.nodes.runner.run_node`).
  :meth:`Processes.stop` ends children with SIGINT, a deadline, then SIGKILL
  (:func:`bcg_nodes.runtime.stop_processes`).
- :class:`GraphWatch` is a hidden, listen-only node on the graph's domain
  (:class:`~bcg_nodes.participant.HiddenParticipant`): the subscriber
  counts of topics (to start the playback once the graph is connected) and the last
  ``/diagnostics`` counters of every node (to see the end of the stream reach
  ``wave_analysis``). It publishes nothing, so nothing of it reaches a recording.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bcg_nodes.nodes.runner import PARENT_ENV
from bcg_nodes.participant import HiddenParticipant
from bcg_nodes.runtime import stop_processes
from bcg_nodes.topics import DIAGNOSTICS, TOPIC_TYPES, message_class

__all__ = ['PARENT_ENV', 'Child', 'GraphWatch', 'Processes', 'node_command']


def node_command(name: str, ros_args: Sequence[str] = ()) -> list[str]:
    """The ``bcg`` arguments that run node ``name`` as its own process (``bcg node NAME``)."""
    return ['node', name, *(['--ros-args', *ros_args] if ros_args else [])]


@dataclass
class Child:
    """A started node process: its graph name and the process."""

    name: str
    proc: subprocess.Popen

    @property
    def pid(self) -> int:
        """The process id."""
        return self.proc.pid


class Processes:
    """Node processes started with ``env`` added to this process's environment."""

    def __init__(self, env: Mapping[str, str]) -> None:
        self._env = {**os.environ, **env, PARENT_ENV: str(os.getpid())}
        self.children: list[Child] = []

    def start(self, name: str, argv: Sequence[str]) -> Child:
        """Start ``bcg argv`` (e.g. :func:`node_command`) as the graph's node ``name``; its
        stdout and stderr are this process's."""
        command = [sys.executable, '-m', 'bcg_nodes.cli', *argv]
        proc = subprocess.Popen(command, env=self._env, process_group=0)
        child = Child(name, proc)
        self.children.append(child)
        return child

    def running(self) -> list[Child]:
        """The children still running."""
        return [c for c in self.children if c.proc.poll() is None]

    def exited(self) -> list[Child]:
        """The children that have ended (their exit code in ``proc.returncode``)."""
        return [c for c in self.children if c.proc.poll() is not None]

    def stop(self, names: Sequence[str] | None = None, timeout: float = 20.0) -> dict[str, int]:
        """SIGINT to the children ``names`` (default: all) still running, up to ``timeout``
        s for each to end, SIGKILL for the rest; their exit codes by name."""
        chosen = [c for c in self.children if names is None or c.name in names]
        codes = stop_processes([c.proc for c in chosen], timeout=timeout)
        return {c.name: code for c, code in zip(chosen, codes)}


class GraphWatch(HiddenParticipant):
    """A hidden, listen-only node on DDS domain ``domain_id``: topic subscriber counts and
    each node's last ``/diagnostics`` values (by fully qualified name). Close it (or use it
    as a context manager) to leave the graph."""

    def __init__(self, domain_id: int) -> None:
        from rclpy.qos import QoSProfile

        super().__init__('up', domain_id, enable_rosout=False, start_parameter_services=False)
        self.values: dict[str, dict[str, str]] = {}
        """The last ``/diagnostics`` values of each node, by its fully qualified name."""
        self.node.create_subscription(
            message_class(TOPIC_TYPES[DIAGNOSTICS]),
            DIAGNOSTICS,
            self._on_status,
            QoSProfile(depth=100),
        )

    def _on_status(self, msg: Any) -> None:
        for status in msg.status:
            self.values[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    def counter(self, node: str, key: str) -> int:
        """Counter ``key`` of ``node`` (fully qualified) as last reported, 0 before."""
        value = self.values.get(node, {}).get(key, '0')
        return int(value) if value.isdigit() else 0

    def subscribers(self, topic: str) -> int:
        """The subscribers of ``topic`` in the graph now (this node has none)."""
        return self.node.count_subscribers(topic)
