"""Launch the limb-bcg graph, one process per node, with the params YAML of each.

    ros2 launch limb_bcg limb_bcg.launch.py bag:=/path/to/bp_bag rate:=1.0 record:=/tmp/out

DDS discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the
environment already says otherwise. Without launch (tests, this project's own CLI), the same
graph runs with ``bcg replay`` (one process) or ``bcg node NAME`` (one process per node).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('limb_bcg'), 'config')
    bag = LaunchConfiguration('bag')
    rate = LaunchConfiguration('rate')
    record = LaunchConfiguration('record')

    def node(name: str, extra: dict | None = None, **kwargs) -> Node:
        return Node(
            package='limb_bcg',
            executable=name,
            name=name,
            output='screen',
            parameters=[os.path.join(config, f'{name}.yaml'), extra or {}],
            **kwargs,
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument('bag', description='BP bag to play (rosbag2 directory or .mcap)'),
            DeclareLaunchArgument('rate', default_value='1.0', description='playback rate factor'),
            DeclareLaunchArgument(
                'record',
                default_value='',
                description='bag directory to record every topic into (empty: no recording)',
            ),
            SetEnvironmentVariable(
                'ROS_AUTOMATIC_DISCOVERY_RANGE',
                os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
            ),
            node('bp_playback', {'bag': bag, 'rate': rate}),
            node('aorta'),
            node('body'),
            node('wave_analysis'),
            node(
                'recorder',
                {'output': record},
                condition=IfCondition(PythonExpression(["'", record, "' != ''"])),
            ),
        ]
    )
