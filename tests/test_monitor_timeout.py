"""``bcg monitor --timeout S`` as a user runs it: after S s one last refresh on stdout (the
table, or a JSON line with ``--json``), one line on stderr, exit 4; its usage says
``bcg monitor``. Each run watches a DDS domain this test holds, on which nothing else runs."""

from __future__ import annotations

import json
import time

import pytest
from helpers import bcg

from bcg_nodes import domains


@pytest.fixture
def empty_domain():
    """A domain of the run range held by this test (no run can take it meanwhile)."""
    with domains.allocate({'test': 'monitor --timeout'}) as lease:
        yield lease.domain_id


def _stopped(done, seconds: str) -> None:
    """Exit 4 and exactly the one stderr line of the timeout."""
    assert done.returncode == 4, (done.returncode, done.stderr[-2000:])
    lines = [x for x in done.stderr.splitlines() if x.strip()]
    assert lines == [f'monitor: stopped by --timeout {seconds} s'], lines


@pytest.mark.cli
def test_monitor_timeout_json_prints_the_last_snapshot_and_exits_4(empty_domain):
    start = time.monotonic()
    done = bcg('monitor', '--domain', empty_domain, '--timeout', '2', '--json', timeout=60)
    took = time.monotonic() - start
    _stopped(done, '2')
    assert 2 <= took < 10, took
    lines = done.stdout.splitlines()
    assert lines, 'no snapshot printed'
    snaps = [json.loads(line) for line in lines]  # JSON and nothing else
    # the last one is the final state: taken after the 2 s, with the monitor's own status
    assert all(s['node'] == '/monitor' for s in snaps)
    assert snaps[-1]['time_s'] >= snaps[0]['time_s']
    assert '/diagnostics' in snaps[-1]['topics']


@pytest.mark.cli
def test_monitor_timeout_table_ends_with_the_final_table(empty_domain):
    done = bcg('monitor', '--domain', empty_domain, '--timeout', '1.5', timeout=60)
    _stopped(done, '1.5')
    assert '/diagnostics' in done.stdout.strip().split('\n\n')[-1]
    assert '\x1b[' not in done.stdout  # not a terminal: plain text


@pytest.mark.cli
def test_monitor_usage_names_bcg_monitor_and_timeout_says_exit_4():
    helped = bcg('monitor', '--help', timeout=60)
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith('usage: bcg monitor')
    assert 'exit 4' in ' '.join(helped.stdout.split('--timeout S', 2)[-1].split())
    for bad in ('0', '-1', 'nan', 'soon'):
        done = bcg('monitor', '--timeout', bad, timeout=60)
        assert done.returncode == 2, (bad, done.stderr)
        assert 'bcg monitor: error: argument --timeout' in done.stderr, done.stderr
