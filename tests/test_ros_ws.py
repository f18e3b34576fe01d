"""What a regular Jazzy user expects in ros_ws: params YAML per node, launch file, scripts."""

from __future__ import annotations

import ast

import pytest
import rclpy
import yaml
from helpers import ROOT, python
from rclpy.parameter import Parameter

from bcg_nodes.harness import node_class

pytestmark = pytest.mark.ros

PKG = ROOT / 'ros_ws' / 'src' / 'limb_bcg'
OURS = (
    'bp_playback',
    'aorta',
    'body',
    'wave_analysis',
    'measured_analysis',
    'bp_estimator',
    'measured_bp_estimator',
)


@pytest.mark.parametrize('name', OURS)
def test_params_yaml_matches_the_node(name):
    """Every parameter the node declares is in its YAML, with the node's default."""
    data = yaml.safe_load((PKG / 'config' / f'{name}.yaml').read_text())
    params = data[name]['ros__parameters']
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        overrides = (
            [Parameter('bag', value=str(ROOT / 'bags' / 'representative'))]
            if name == 'bp_playback'
            else []
        )
        node = node_class(name)(context=ctx, parameter_overrides=overrides)
        declared = set(node.param_specs)
        assert set(params) == declared, set(params) ^ declared
        for key, value in params.items():
            if key == 'bag':
                continue
            default = node.param_specs[key].default
            assert value == default or (isinstance(default, list) and key == 'pace_topics'), (
                key,
                value,
                default,
            )
        node.destroy_node()
    finally:
        ctx.try_shutdown()


@pytest.mark.cli
def test_node_process_reads_params_file_and_overrides(tmp_path):
    """bcg node NAME --ros-args --params-file ... -p ...: the node starts with those values."""
    probe = tmp_path / 'probe.py'
    probe.write_text(
        'import sys, rclpy\n'
        'from bcg_nodes.nodes.body_node import BodyNode\n'
        'rclpy.init(args=sys.argv)\n'
        'n = BodyNode()\n'
        "print(n.param('k5'), n.param('m2'), n.param('qos_depth'))\n"
    )
    done = python(
        probe,
        '--ros-args',
        '--params-file',
        PKG / 'config' / 'body.yaml',
        '-p',
        'k5:=900000.0',
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['900000.0', '8.0', '1000']


def test_launch_file_and_entry_points():
    tree = ast.parse((PKG / 'launch' / 'limb_bcg.launch.py').read_text())
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
        for n in tree.body
    )
    setup = (PKG / 'setup.py').read_text()
    for name in (*OURS, 'recorder', 'monitor'):
        assert f"'{name} = bcg_nodes.nodes." in setup
        module, func = setup.split(f"'{name} = ")[1].split("'")[0].split(':')
        assert callable(getattr(__import__(module, fromlist=[func]), func))
