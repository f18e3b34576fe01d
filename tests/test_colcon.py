"""ros_ws builds with colcon as a regular Jazzy workspace, and the result imports and runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.cli, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)


def test_colcon_build_of_ros_ws(tmp_path):
    colcon = shutil.which('colcon', path=str(VENV / 'bin'))
    assert colcon, 'colcon is part of requirements.txt; run scripts/setup.sh'
    env = dict(
        os.environ,
        PATH=f'{VENV / "bin"}{os.pathsep}{os.environ["PATH"]}',
        CMAKE_PREFIX_PATH=str(VENV),
        AMENT_PREFIX_PATH=str(VENV),
    )
    base = tmp_path / 'ws'
    done = subprocess.run(
        [
            colcon,
            '--log-base',
            str(base / 'log'),
            'build',
            '--build-base',
            str(base / 'build'),
            '--install-base',
            str(base / 'install'),
            '--event-handlers',
            'console_cohesion-',
            '--cmake-args',
            f'-DPython3_EXECUTABLE={sys.executable}',
            '-DBUILD_TESTING=OFF',
        ],
        cwd=ROOT / 'ros_ws',
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert 'Summary: 2 packages finished' in done.stdout
    install = base / 'install'
    # ros2 run finds console scripts in lib/<package>/
    assert (install / 'limb_bcg' / 'lib' / 'limb_bcg' / 'bcg').is_file()
    # the colcon-built interfaces import and serialize, from the colcon install alone
    site = 'lib/python3.11/site-packages'
    env_run = dict(
        env,
        PYTHONPATH=os.pathsep.join(
            [str(install / 'bcg_msgs' / site), str(install / 'limb_bcg' / site)]
        ),
        LD_LIBRARY_PATH=os.pathsep.join(
            [str(install / 'bcg_msgs' / 'lib'), os.environ.get('LD_LIBRARY_PATH', '')]
        ),
    )
    code = (
        'import bcg_msgs.msg, bcg_nodes, rclpy.serialization as s;'
        'm = bcg_msgs.msg.ForceChunk(sample_rate=1000.0, force=[1.0, 2.0]);'
        'print(bcg_msgs.msg.__file__); print(len(s.serialize_message(m)))'
    )
    run = subprocess.run(
        [sys.executable, '-c', code],
        env=env_run,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    where, size = run.stdout.split()
    assert where.startswith(str(install)), where
    assert int(size) > 0
