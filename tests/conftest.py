"""Shared test set-up: DDS on loopback with a domain of its own, sample messages, and the
test layers (markers registered in pyproject.toml; helpers in helpers.py)."""

from __future__ import annotations

import os

# Every process the project starts keeps DDS discovery on this machine (docs/dds.md), and each
# test run gets a domain of its own, leased for the session from bcg_nodes.domains (a lock no
# other run can hold while this one lives), so that test runs side by side -- or beside a
# `bcg replay` -- never see each other's topics. The processes the tests start inherit it, and
# the harness's Graph joins it. This must happen before rclpy is initialised anywhere.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import pytest  # noqa: E402
from msgsamples import make_samples  # noqa: E402

from bcg_nodes import domains  # noqa: E402

domains.claim_process_domain({'tests': 'pytest'})

LAYERS = ('unit', 'ros', 'cli')
"""Every test is in at least one layer: pure (unit), on rclpy / DDS (ros), a subprocess (cli)."""


def pytest_runtest_setup(item: pytest.Item) -> None:
    """A test with no layer marker fails (it would be missed by ``-m unit`` and the like)."""
    if not any(item.get_closest_marker(m) for m in LAYERS):
        pytest.fail(
            f'{item.nodeid} has no layer marker: mark it (or its module, with pytestmark) '
            f'{" / ".join(LAYERS)} (pyproject.toml, [tool.pytest.ini_options] markers)',
            pytrace=False,
        )


@pytest.fixture
def samples() -> dict[str, object]:
    """One filled rosbags message of every bcg_msgs type."""
    return make_samples()


@pytest.fixture
def context():
    """A private rclpy context for one test (discovery on loopback), shut down after it."""
    import rclpy

    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()
