"""Run one node as its own process: ``bcg node NAME --ros-args ...`` and the console scripts.

DDS discovery stays on loopback unless the user set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or
``ROS_STATIC_PEERS``. SIGINT and SIGTERM stop the node cleanly: a node with a ``finish()``
method (the recorder closes its bag, the body filter flushes) gets it called first, and a
node started with :data:`PARENT_ENV` (by ``bcg up``) stops once that parent is gone.
``--ros-args`` is walked once (:func:`ros_options`): its params files are read and checked,
``-p`` / ``-r`` rules and options without their value refused before rcl sees them (rcl
would log its own error line with its source paths first); what rcl still refuses is one
line too. :func:`node_help` is ``bcg node NAME --help``: the parameters a node declares
(:func:`declared_params`), with type, default and description. Exit codes: 0 clean stop,
1 the node could not start (one line says why: a bad parameter value or type, an unknown
parameter, a params file that is missing, not YAML or has no section for the node), 2
``--ros-args`` that cannot be parsed.
"""

from __future__ import annotations

import contextlib
import difflib
import fnmatch
import os
import re
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bcg_nodes.core.errors import LimbBcgError, ParameterError
from bcg_nodes.core.files import read_bounded
from bcg_nodes.runtime import ensure_local_discovery, shutdown

if TYPE_CHECKING:
    from bcg_nodes.nodes.common import Param

__all__ = [
    'PARENT_ENV',
    'declared_params',
    'node_help',
    'node_summary',
    'params_files',
    'parent_gone',
    'ros_options',
    'run_node',
]


PARENT_ENV = 'LIMB_BCG_PARENT_PID'
"""Set by a process that starts nodes (``bcg up``, :mod:`bcg_nodes.launch`) to its pid: the
node stops, as on SIGINT, once its parent is no longer that process (killed, even by
SIGKILL), so that no node outlives the graph it was started for (:func:`parent_gone`)."""


def parent_gone() -> str:
    """The pid :data:`PARENT_ENV` names when that process is no longer this one's parent (it
    ended, even by SIGKILL: this process was handed to another), else ``''`` (also without
    :data:`PARENT_ENV`). A node started by ``bcg up`` checks it as it spins and stops."""
    parent = os.environ.get(PARENT_ENV, '')
    return parent if parent and str(os.getppid()) != parent else ''


_PARAM = ('-p', '--param')
_RULES = {
    **dict.fromkeys(_PARAM, 'NAME:=VALUE'),
    **dict.fromkeys(('-r', '--remap'), 'FROM:=TO (or NODE:FROM:=TO)'),
}
_WITH_VALUE = frozenset(
    {*_RULES, '--params-file', '--log-level', '--log-config-file', '-e', '--enclave'}
)
"""The ``--ros-args`` options that take a value (the next argument)."""


def ros_options(args: Sequence[str]) -> Iterator[tuple[str, str | None]]:
    """The options of the ``--ros-args`` sections of ``args`` (each up to ``--``), in order:
    ``(option, value)``, the value None for a flag or an option missing its value at the end."""
    words = iter(args)
    ros = False
    for a in words:
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros:
            yield a, next(words, None) if a in _WITH_VALUE else None


def params_files(args: Sequence[str]) -> dict[str, list[str]]:
    """The ``--params-file`` files of ``--ros-args`` in `args`, read and checked: path ->
    its node sections (names as written).

    Raises:
        ParameterError: a file cannot be read, is not YAML, or is not ``node:
            ros__parameters: {name: value}`` (the message names the file and the line).
    """
    import yaml

    out: dict[str, list[str]] = {}
    for option, value in ros_options(args):
        if option == '--params-file' and value is not None:
            path = Path(value)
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


def _bad_rule(args: Sequence[str]) -> str | None:
    """What is wrong with the first ``-p`` / ``-r`` of ``--ros-args`` that is not
    ``NAME:=VALUE`` / ``FROM:=TO`` (or an option missing its value), else None: rcl would log
    its own error line, with its source paths, before refusing it."""
    for option, value in ros_options(args):
        if option in _RULES:
            name, sep, rest = (value or '').partition(':=')
            if not (sep and name and (option in _PARAM or (rest and ':=' not in rest))):
                got = 'nothing' if value is None else repr(value)
                return f'{option} takes {_RULES[option]}, got {got}'
        elif option in _WITH_VALUE and value is None:
            return f'{option} takes a value, got nothing'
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


@contextlib.contextmanager
def _rcl_log_held() -> Iterator[None]:
    """Hold what rcl writes to stderr (fd 2) while it parses the arguments: on success it
    is written out, on an error dropped (rcl logs "Failed to parse global arguments" before
    it raises; the caller prints the one line)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        sys.stderr.write(held.read().decode(errors='replace'))


def _rcl_reason(exc: BaseException) -> str:
    """rcl's refusal of an argument on one line, without its source locations."""
    text = ' '.join(str(exc).split()).removeprefix('failed to initialize rcl: ')
    return re.split(r'\. Error: |, at /', text, maxsplit=1)[0]


def declared_params(cls: type) -> list[Param]:
    """The parameters node class ``cls`` declares (the common ``qos_*`` and its own), in
    order, read from a node built in a context that discovers nothing (a node whose required
    parameters are left at their defaults stops after declaring them: that is enough)."""
    import rclpy
    from rclpy.node import Node

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'  # this process only prints the help
    context = rclpy.Context()
    rclpy.init(
        args=[], context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    node = cls.__new__(cls)
    try:
        cls.__init__(node, context=context)
    except (LimbBcgError, ValueError, OSError):
        pass  # a required parameter without a value (bp_playback's bag, recorder's output)
    specs = list(getattr(node, '_param_specs', {}).values())
    try:
        Node.destroy_node(node)
    finally:
        context.try_shutdown()
    return specs


def node_summary(cls: type) -> str:
    """The first line of a node class's docstring, as plain text (no reST roles or quotes)."""
    lines = (cls.__doc__ or '').strip().splitlines()
    text = re.sub(r':\w+:`~?([^`]*)`', r'\1', lines[0] if lines else '')
    return text.replace('``', '')


def node_help(name: str, cls: type) -> str:
    """``bcg node NAME --help``: what the node is, how to run it and each parameter with its
    type, default and description (units there, SI)."""
    about = node_summary(cls)
    lines = [
        f'usage: bcg node {name} [--ros-args -p NAME:=VALUE ... --params-file FILE -r FROM:=TO]',
        '',
        f'{name}: {about}',
        '',
        'parameters (name, type, default; SI units; run-time updates checked, read-only ones '
        'fixed at start):',
    ]
    for p in declared_params(cls):
        flag = ', read-only' if p.read_only else ''
        lines.append(f'  {p.name} ({type(p.default).__name__}{flag}) = {p.default!r}')
        lines.append(f'      {p.description}')
    lines.append("  use_sim_time (bool) = False\n      rclpy's: the node clock follows /clock")
    return '\n'.join(lines)


def run_node(make: Callable[..., Any], argv: Sequence[str] | None = None) -> int:
    """Create the node from ``make(context=...)`` with ``--ros-args`` from argv and spin it."""
    ensure_local_discovery()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    args = list(sys.argv if argv is None else ['bcg-node', *argv])
    bad = _bad_rule(args)
    if bad is not None:
        print(f'error: bad --ros-args: {bad}', file=sys.stderr)
        return 2
    try:
        files = params_files(args)
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    context = rclpy.Context()
    try:
        with _rcl_log_held():
            rclpy.init(
                args=args,
                context=context,
                signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
            )
    except RuntimeError as exc:  # rcl's RCLError: --ros-args it cannot parse
        print(f'error: bad --ros-args: {_rcl_reason(exc)}', file=sys.stderr)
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
            if getattr(node, 'done', False) or parent_gone():
                break
    except ExternalShutdownException:
        pass
    finally:
        shutdown(context, [node], executor, finish=True)
    return 0
