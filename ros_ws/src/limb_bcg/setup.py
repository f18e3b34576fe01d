"""colcon / ament_python packaging of limb-bcg for a regular ROS 2 Jazzy install.

The Python packages live at the top of the repository (bcg_nodes/, bcg_msgs_py/); this
package reaches them through symlinks so there is one copy of the code. Outside colcon, the
project installs with the top-level pyproject.toml (scripts/setup.sh).
"""

from glob import glob

from setuptools import find_packages, setup

package_name = 'limb_bcg'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['bcg_nodes', 'bcg_nodes.*', 'bcg_msgs_py', 'bcg_msgs_py.*']),
    package_data={'bcg_nodes.models': ['*.json']},  # the shipped BP model
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='limb-bcg maintainers',
    maintainer_email='maintainers@limb-bcg.example.org',
    description='Aortic blood pressure to limb ballistocardiogram, as ROS 2 nodes',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bcg = bcg_nodes.cli:main',
            'bp_playback = bcg_nodes.nodes.playback:main',
            'aorta = bcg_nodes.nodes.aorta_node:main',
            'body = bcg_nodes.nodes.body_node:main',
            'wave_analysis = bcg_nodes.nodes.wave_analysis_node:main',
            'measured_analysis = bcg_nodes.nodes.measured_analysis_node:main',
            'bp_estimator = bcg_nodes.nodes.bp_estimator_node:main',
            'measured_bp_estimator = bcg_nodes.nodes.bp_estimator_node:measured_main',
            'recorder = bcg_nodes.nodes.recorder:main',
            'monitor = bcg_nodes.nodes.monitor:main',
        ],
    },
)
