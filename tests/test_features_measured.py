"""``bcg features BAG --measured``: a measured bag's beats, waves and ensembles, as a user
runs it (table, figure, reference choice, refusals)."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import bcg, one_error_line

pytestmark = pytest.mark.cli

BAG = Path(__file__).parent / 'data' / 'compare' / 'measured_like'


def test_the_table_names_the_reference_and_the_measured_signals_only(tmp_path):
    res = bcg('features', BAG, '--measured', '--png', tmp_path / 'm.png')
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert 'measured scale, wrist; beats on bp_onset (bp)' in out
    assert 'scale_displacement (waves present:' in out and 'wrist_acceleration' in out
    assert '\nforce' not in out  # not measured: not summarised
    assert 'ensembles (waves of the gated mean' in out
    assert (tmp_path / 'm.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert f'wrote {tmp_path / "m.png"}' in out


def test_j_peak_beats_are_timed_from_the_j_wave():
    res = bcg('features', BAG, '--measured', '--reference', 'bcg_j', '--ensemble-beats', '3')
    assert res.returncode == 0, res.stderr
    assert 'beats on bcg_j (scale)' in res.stdout
    line = next(x for x in res.stdout.splitlines() if x.strip().startswith('J time (ms)'))
    median = float(line.split(']')[0].split('[')[0].split()[-1])
    assert abs(median) < 5.0, line  # the scale J at its own reference


@pytest.mark.parametrize(
    'args, code, says',
    [
        (('--all-namespaces',), 2, '--all-namespaces is not for --measured'),
        (('--ensemble-beats', '0'), 1, '--ensemble-beats 0'),
        (('--reference', 'ecg_r'), 1, 'needs the ecg stream'),
    ],
)
def test_impossible_requests_are_refused_in_one_line(args, code, says):
    one_error_line(bcg('features', BAG, '--measured', *args), code, says)


def test_a_bag_without_measured_streams_says_what_it_holds():
    res = bcg('features', 'bags/representative', '--measured')
    one_error_line(res, 1, 'holds no measured stream', '/bp/aortic')
