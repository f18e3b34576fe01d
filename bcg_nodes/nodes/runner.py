"""Run one node as its own process: ``bcg node NAME --ros-args ...`` and the console scripts.

DDS discovery stays on loopback unless the user set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or
``ROS_STATIC_PEERS``. SIGINT and SIGTERM stop the node cleanly: a node with a ``finish()``
method (the recorder closes its bag, the body filter flushes) gets it called first.
Exit codes: 0 clean stop, 1 the node could not start (one line says why: a bad parameter
value or type, an unknown parameter, a params file that is not YAML or has no section for
the node), 2 ``--ros-args`` rcl cannot parse.
"""

from __future__ import annotations

import difflib
import fnmatch
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.files import read_bounded
from bcg_nodes.runtime import ensure_local_discovery, shutdown

__all__ = ['params_files', 'run_node']


def params_files(args: Sequence[str]) -> dict[str, list[str]]:
    """The ``--params-file`` files of ``--ros-args`` in `args`, read and checked: path ->
    its node sections (names as written).

    Raises:
        ParameterError: a file cannot be read, is not YAML, or is not ``node:
            ros__parameters: {name: value}`` (the message names the file and the line).
    """
    import yaml

    out: dict[str, list[str]] = {}
    ros = False
    for i, a in enumerate(args):
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a == '--params-file' and i + 1 < len(args):
            path = Path(args[i + 1])
            if not path.is_file():
                what = 'no such file' if not path.exists() else 'not a regular file'
                raise ParameterError(f'--params-file {path}: {what}')
            try:
                data = yaml.safe_load(read_bounded(path, 1 << 20))
            except yaml.YAMLError as exc:
                mark = getattr(exc, 'problem_mark', None)
                where = f' (line {mark.line + 1})' if mark is not None else ''
                problem = getattr(exc, 'problem', None) or exc
                raise ParameterError(
                    f'--params-file {path}: not valid YAML{where}: {problem}'
                ) from None
            except (OSError, UnicodeDecodeError) as exc:
                raise ParameterError(f'--params-file {path}: cannot be read: {exc}') from None
            if not isinstance(data, dict) or not all(
                isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict)
                for v in data.values()
            ):
                raise ParameterError(
                    f'--params-file {path}: must map node names to '
                    '"ros__parameters: {name: value, ...}"'
                )
            out[str(path)] = [str(k) for k in data]
    return out


def _bad_override(args: Sequence[str]) -> str | None:
    """The first ``-p`` / ``--param`` value of ``--ros-args`` that is not ``NAME:=VALUE``."""
    ros = False
    for i, a in enumerate(args):
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a in ('-p', '--param'):
            value = args[i + 1] if i + 1 < len(args) else ''
            name, sep, _ = value.partition(':=')
            if not (sep and name):
                return value
    return None


def _check_section(path: str, sections: Sequence[str], name: str, qualified: str) -> None:
    """A params file must hold a section for this node (rcl drops the others silently)."""
    for key in sections:
        pattern = key if key.startswith('/') else '/' + key
        pattern = pattern.replace('/**', '/*')
        if fnmatch.fnmatchcase(qualified, pattern) or key in (name, '**'):
            return
    close = difflib.get_close_matches(name, [k.strip('/') for k in sections], n=1)
    hint = f' (did you mean {close[0]}?)' if close else ''
    raise ParameterError(
        f'--params-file {path}: no section for node {name}: its sections are '
        f'{", ".join(sections) or "none"}{hint}; a section is the node name (or /**)'
    )


def run_node(make: Callable[..., Any], argv: Sequence[str] | None = None) -> int:
    """Create the node from ``make(context=...)`` with ``--ros-args`` from argv and spin it."""
    ensure_local_discovery()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    args = list(sys.argv if argv is None else ['bcg-node', *argv])
    bad = _bad_override(args)
    if bad is not None:  # rcl would log its own error line before refusing it
        print(f'error: bad --ros-args: -p takes NAME:=VALUE, got {bad!r}', file=sys.stderr)
        return 2
    try:
        files = params_files(args)
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    context = rclpy.Context()
    try:
        rclpy.init(
            args=args,
            context=context,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
    except RuntimeError as exc:  # rcl's RCLError: --ros-args it cannot parse
        print(f'error: bad --ros-args: {" ".join(str(exc).split())}', file=sys.stderr)
        return 2
    stop = {'now': False}

    def on_signal(signum: int, frame: Any) -> None:
        stop['now'] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = make(context=context)
        for path, sections in files.items():
            _check_section(path, sections, node.get_name(), node.get_fully_qualified_name())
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
