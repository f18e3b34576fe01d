"""The tree keeps one lint and format style (ruff, configured in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.cli

ROOT = Path(__file__).resolve().parents[1]
RUFF = [sys.executable, '-m', 'ruff']


@pytest.mark.parametrize('command', [['check', '.'], ['format', '--check', '.']])
def test_ruff(command: list[str]) -> None:
    run = subprocess.run(RUFF + command, cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
