"""The layers of the code base: imports go down only (README, Layout).

core (numpy/scipy, no ROS, no bags) <- bcg_msgs_py (messages and bags, no ROS runtime)
<- topics / runtime <- nodes, harness, bags, recording <- cli, bench, paper. Read from the
source with ``ast``, so a lazy import inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
ROS = ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'diagnostic_msgs', 'rosgraph_msgs')
BAGS = ('rosbags', 'mcap', 'mcap_ros2', 'bcg_msgs_py', 'bcg_msgs')


def _modules() -> dict[str, set[str]]:
    """Module name -> the absolute module names it imports (anywhere in its source)."""
    found: dict[str, set[str]] = {}
    for package in ('bcg_nodes', 'bcg_msgs_py'):
        for path in sorted((ROOT / package).rglob('*.py')):
            parts = path.relative_to(ROOT).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            imports: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    imports.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    imports.add(node.module)
            found[name] = imports
    return found


MODULES = _modules()


def _offences(prefix: str, allowed: tuple[str, ...], forbidden: tuple[str, ...]) -> list[str]:
    out = []
    for name, imports in MODULES.items():
        if not (name == prefix or name.startswith(prefix + '.')):
            continue
        for imp in sorted(imports):
            top = imp.split('.')[0]
            project = top in ('bcg_nodes', 'bcg_msgs_py')
            if (project and not imp.startswith(allowed)) or top in forbidden:
                out.append(f'{name} imports {imp}')
    return out


def test_the_sources_are_found() -> None:
    assert {'bcg_nodes.core.aorta', 'bcg_msgs_py.bag', 'bcg_nodes.cli'} <= set(MODULES)


def test_core_imports_only_the_core_and_no_ros_or_bags() -> None:
    assert _offences('bcg_nodes.core', ('bcg_nodes.core',), ROS + BAGS + ('matplotlib',)) == []


def test_messages_import_only_themselves_and_the_core_and_no_ros_runtime() -> None:
    allowed = ('bcg_msgs_py', 'bcg_nodes.core')
    assert _offences('bcg_msgs_py', allowed, ROS) == []


def test_shared_runtime_modules_import_no_node_or_command() -> None:
    for name in ('bcg_nodes.topics', 'bcg_nodes.runtime', 'bcg_nodes.domains'):
        assert _offences(name, ('bcg_nodes.core', 'bcg_msgs_py'), ()) == []


def test_nodes_import_no_command_bench_or_paper() -> None:
    allowed = (
        'bcg_nodes.core',
        'bcg_nodes.nodes',
        'bcg_nodes.topics',
        'bcg_nodes.runtime',
        'bcg_nodes.domains',
        'bcg_nodes.recording',
        'bcg_nodes.monitoring',
        'bcg_msgs_py',
    )
    assert _offences('bcg_nodes.nodes', allowed, ()) == []


def test_nothing_imports_the_command_line() -> None:
    users = [
        f'{name} imports {imp}'
        for name, imports in MODULES.items()
        if not name.startswith('bcg_nodes.cli')
        for imp in imports
        if imp.startswith('bcg_nodes.cli')
    ]
    assert users == []
