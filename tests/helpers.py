"""What the tests share: running the project's commands, spinning, stopping processes.

Pressures in tests are in Pa; for mmHg use :mod:`bcg_nodes.core.units`
(``PA_PER_MMHG``, ``mmhg_to_pa``, ``pa_to_mmhg``), never a literal.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from bcg_nodes import runtime
from bcg_nodes.runtime import stop_processes as stop_processes  # re-exported for the tests

ROOT = Path(__file__).resolve().parents[1]
"""The repository's root."""


def python(
    *args: object, timeout: float = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """Run this interpreter with ``args`` in this environment (DDS on loopback, this run's
    domain); stdout and stderr captured as text."""
    return subprocess.run(
        [sys.executable, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=dict(os.environ),
    )


def python_module(
    module: str, *args: object, timeout: float = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """Run ``python -m module args...`` (see :func:`python`)."""
    return python('-m', module, *args, timeout=timeout, cwd=cwd)


def bcg(
    *args: object, timeout: float = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """Run the ``bcg`` command (``python -m bcg_nodes.cli``) as a user would."""
    return python_module('bcg_nodes.cli', *args, timeout=timeout, cwd=cwd)


def start_python(
    *args: object, stdout=None, stderr=subprocess.PIPE, cwd: Path | None = None
) -> subprocess.Popen:
    """Start this interpreter with ``args`` in this environment, without waiting (text
    streams); end it with :func:`stop_processes`."""
    return subprocess.Popen(
        [sys.executable, *map(str, args)],
        cwd=cwd,
        env=dict(os.environ),
        stdout=stdout,
        stderr=stderr,
        text=True,
    )


def start_bcg(*args: object, **streams) -> subprocess.Popen:
    """Start the ``bcg`` command without waiting, e.g. a node as its own process:
    ``start_bcg('node', 'body', '--ros-args', '-p', 'qos_depth:=2000')``."""
    return start_python('-m', 'bcg_nodes.cli', *args, **streams)


def spin_until(executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s pass; returns it."""
    return runtime.spin_until(executor, condition, timeout, step=0.02)


def spin_to(executor, deadline: float) -> None:
    """Spin ``executor`` until the monotonic time ``deadline`` (s)."""
    while (left := deadline - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=left)


def wait_until(
    condition: Callable[[], bool],
    timeout: float,
    message: str = 'timed out',
    *,
    alive: Sequence[subprocess.Popen] = (),
    interval: float = 0.02,
) -> None:
    """Poll ``condition()`` (no spinning) until it holds; fail after ``timeout`` s, or at
    once when a process of ``alive`` has exited (with its stderr)."""
    deadline = time.monotonic() + timeout
    while not condition():
        for p in alive:
            assert p.poll() is None, p.communicate()[1]
        assert time.monotonic() < deadline, message
        time.sleep(interval)


def one_error_line(res: subprocess.CompletedProcess, code: int, *says: str) -> str:
    """The one stderr line of a refused command: exit ``code``, no traceback, no other line
    (no rcl log either), and every text of ``says`` in it."""
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'Traceback' not in res.stderr, res.stderr
    assert res.returncode == code, (res.returncode, res.stderr)
    for s in says:
        assert s in lines[0], lines[0]
    return lines[0]
