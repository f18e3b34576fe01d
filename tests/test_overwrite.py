"""The output rule (``bcg_msgs_py.output``) for every command that writes, tried as a hostile
user would: nothing of the user's deleted, never the input, nothing partial that looks whole.

Each case states what it expects: a refused output is one line on stderr and exit 1, and
leaves what was there byte for byte; Ctrl-C is one line and exit 130; a replay stopped by
``--timeout`` exits 4 with its recording marked incomplete.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import helpers
import numpy as np
import pytest
from helpers import bcg

import bcg_msgs_py as bm
from bcg_nodes.core.units import PA_PER_MMHG

pytestmark = pytest.mark.cli

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / 'bags' / 'representative'
COHORT = ROOT / 'bags' / 'cohort'


def one_line(done: subprocess.CompletedProcess, code: int, *needles: str) -> str:
    """The command exited with ``code`` and said so in one line, without a traceback."""
    assert done.returncode == code, (done.returncode, done.stderr[-2000:])
    assert 'Traceback' not in done.stderr, done.stderr[-2000:]
    noise = ('[INFO]', 'replay:')  # the replay's progress and the recorder's log
    lines = [x for x in done.stderr.splitlines() if x.strip() and not x.startswith(noise)]
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def snapshot(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` (relative name -> bytes)."""
    if path.is_file():
        return {'': path.read_bytes()}
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob('*')) if p.is_file()
    }


def leftovers(parent: Path) -> list[str]:
    """Hidden staging directories a writer left behind."""
    return sorted(p.name for p in parent.iterdir() if '.partial-' in p.name or '.old-' in p.name)


def write_csv(path: Path, seconds: float, fs: float = 250.0, bom: bool = False) -> Path:
    t = np.arange(int(seconds * fs)) / fs
    p = 95 + 25 * np.sin(2 * np.pi * 1.2 * t) ** 8  # mmHg, a pulse-like wave at 72 bpm
    text = 't,p0 [mmHg]\n' + ''.join(f'{a:.4f},{b:.3f}\n' for a, b in zip(t, p))
    path.write_bytes(('\ufeff' if bom else '').encode() + text.encode())
    return path


@pytest.fixture(scope='module')
def small(tmp_path_factory) -> Path:
    """A small BP bag (10 s) to be 'the old bag' and an input."""
    d = tmp_path_factory.mktemp('small')
    done = bcg('import', 'csv', write_csv(d / 'bp.csv', 10), '--time-column', 't', '--out', d / 'b')
    assert done.returncode == 0, done.stderr
    return d / 'b'


def old_bag(small: Path, where: Path) -> Path:
    shutil.copytree(small, where)
    return where


# The writing commands, each as (arguments before the output, output option, output dir)
def writers(tmp: Path, small: Path) -> dict[str, tuple[list, Path]]:
    csv = write_csv(tmp / 'in.csv', 5)
    out = tmp / 'out'
    return {
        'import csv': (['import', 'csv', csv, '--time-column', 't', '--out', out], out),
        'simulate': (['simulate', '--duration', '3', '--png', '', '--out', out], out),
        'replay --record': (['replay', small, '--record', tmp], tmp / 'bag'),
        'paper': (['paper', '--subjects', '2', '--out', out], out),
        'sample-bags': (['sample-bags', '--out', tmp], tmp / 'cohort'),
    }


@pytest.mark.parametrize(
    'command', ['import csv', 'simulate', 'replay --record', 'paper', 'sample-bags']
)
def test_existing_output_refused_and_foreign_files_kept(tmp_path, small, command):
    """Without --overwrite an existing bag is refused; with it, a directory holding anything
    but a bag's files is refused, naming them; both leave everything as it was."""
    args, out = writers(tmp_path, small)[command]
    old_bag(small, out)
    before = snapshot(out)
    one_line(bcg(*args), 1, 'already exists', '--overwrite')
    (out / 'thesis.tex').write_text('years of work')
    (out / 'data').mkdir()
    before = snapshot(out)
    one_line(bcg(*args, '--overwrite'), 1, 'thesis.tex', 'data/', 'refusing')
    assert snapshot(out) == before
    assert leftovers(out.parent) == []


def test_overwrite_replaces_a_bag_whole(tmp_path, small):
    """--overwrite on a bag: the new bag in place, no staging left, the old one gone."""
    out = old_bag(small, tmp_path / 'out')
    csv = write_csv(tmp_path / 'in.csv', 4)
    done = bcg('import', 'csv', csv, '--time-column', 't', '--out', out, '--overwrite')
    assert done.returncode == 0, done.stderr
    assert bm.bag_info(out).duration_s < 5 < bm.bag_info(small).duration_s
    assert sorted(p.name for p in out.iterdir()) == ['metadata.yaml', 'out.mcap']
    assert leftovers(tmp_path) == []


def test_output_is_holds_or_is_inside_the_input(tmp_path, small):
    """Refused before anything is written; the input byte for byte as it was."""
    bag = old_bag(small, tmp_path / 'in')
    before = snapshot(bag)
    cases = [
        (['replay', bag / '..' / 'in', '--record', bag, '--overwrite'], 'is inside the input'),
        (['simulate', '--bp', bag, '--png', '', '--out', bag, '--overwrite'], 'is the input'),
        (['bag', 'repair', bag, '--out', bag / 'fixed'], 'is inside the input'),
        (['features', bag, '--png', bag / 'metadata.yaml'], 'is inside the input'),
    ]
    for args, needle in cases:
        one_line(bcg(*args), 1, needle)
        assert snapshot(bag) == before, args
    # bcg replay OUT/bag --record OUT: the recording would be its own input
    out = tmp_path / 'run'
    old_bag(small, out / 'bag')
    run_before = snapshot(out)
    one_line(bcg('replay', out / 'bag', '--record', out, '--overwrite'), 1, 'is the input')
    assert snapshot(out) == run_before
    # an output directory that holds the input CSV
    data = tmp_path / 'data'
    data.mkdir()
    csv = write_csv(data / 'bp.csv', 3)
    one_line(
        bcg('import', 'csv', csv, '--time-column', 't', '--out', data, '--overwrite'),
        1,
        'holds the input',
    )
    assert csv.is_file()
    # an output that is a symbolic link to the input
    link = tmp_path / 'link'
    link.symlink_to(bag)
    one_line(bcg('simulate', '--bp', bag, '--png', '', '--out', link, '--overwrite'), 1, 'input')
    assert snapshot(bag) == before
    # ... while an input given through a link reads as the bag itself
    done = bcg('info', link)
    assert done.returncode == 0 and 'messages:' in done.stdout, done.stderr


def test_ctrl_c_during_import_leaves_no_bag(tmp_path):
    """SIGINT to `bcg import csv` of a large CSV mid-way: exit 130, one line, no bag, no
    staging directory."""
    csv = write_csv(tmp_path / 'big.csv', 2400)  # 600 000 rows
    out = tmp_path / 'out'
    proc = helpers.start_bcg('import', 'csv', csv, '--time-column', 't', '--out', out)
    time.sleep(2.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    done = subprocess.CompletedProcess(proc.args, proc.returncode, '', err)
    one_line(done, 130, 'interrupted')
    assert not out.exists() and leftovers(tmp_path) == []


def test_replay_timeout_marks_the_recording_incomplete(tmp_path):
    """`replay --timeout 1` (the graph needs ~4 s): exit 4, one line saying so; the bag is
    marked incomplete and `bcg info` / `features` / `replay` say it in one line."""
    done = bcg('replay', SAMPLE, '--record', tmp_path, '--timeout', '1')
    one_line(done, 4, 'stopped by --timeout 1 s', 'marked incomplete')
    bag = tmp_path / 'bag'
    info = bm.bag_info(bag)
    assert 'stopped by --timeout' in info.incomplete and info.message_count > 0
    shown = bcg('info', bag)
    assert 'complete:  no' in shown.stdout
    feats = bcg('features', bag, '--json')
    assert feats.returncode == 0
    warning = [x for x in feats.stderr.splitlines() if 'incomplete' in x]
    assert len(warning) == 1 and 'part it holds' in warning[0]
    assert json.loads(feats.stdout.splitlines()[-1])['complete'] is False


def _limited(max_bytes: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG (an OSError) instead of a kill


def bcg_limited(*args: object, max_bytes: int) -> subprocess.CompletedProcess:
    """`bcg` with a file-size limit: a full disk, as far as the writer can tell."""
    return subprocess.run(
        [sys.executable, '-m', 'bcg_nodes.cli', *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ),
        preexec_fn=lambda: _limited(max_bytes),
    )


def test_full_disk_keeps_the_old_bag(tmp_path, small):
    """A write that fails (EFBIG) with --overwrite: one line, exit 1, the old bag intact, no
    staging left; a failed `repair --out` leaves nothing either."""
    out = old_bag(small, tmp_path / 'out')
    before = snapshot(out)
    csv = write_csv(tmp_path / 'in.csv', 60)
    done = bcg_limited(
        'import', 'csv', csv, '--time-column', 't', '--out', out, '--overwrite', max_bytes=50_000
    )
    one_line(done, 1, 'File too large')
    assert snapshot(out) == before and leftovers(tmp_path) == []
    size = next(out.glob('*.mcap')).stat().st_size
    done = bcg_limited('bag', 'repair', out, '--out', tmp_path / 'fixed', max_bytes=size // 2)
    one_line(done, 1)
    assert not (tmp_path / 'fixed').exists() and leftovers(tmp_path) == []


def test_bag_named_dot_bag_reads(tmp_path):
    """A directory named x.bag (rosbags takes *.bag for ROS 1) is read like any bag, and
    repair finds it complete without a loop."""
    csv = write_csv(tmp_path / 'in.csv', 10)
    out = tmp_path / 'x.bag'
    assert bcg('import', 'csv', csv, '--time-column', 't', '--out', out).returncode == 0
    done = bcg('info', out)
    assert done.returncode == 0 and 'messages:  ' in done.stdout, done.stderr
    assert bcg('features', out).returncode == 0
    assert 'already complete' in bcg('bag', 'repair', out).stdout


def test_bom_csv_imports_like_the_plain_one(tmp_path):
    """Excel's 'CSV UTF-8' (a byte-order mark) imports to the same pressures."""
    plain, bom = tmp_path / 'plain', tmp_path / 'bom'
    for name, out in (('plain', plain), ('bom', bom)):
        csv = write_csv(tmp_path / f'{name}.csv', 5, bom=name == 'bom')
        done = bcg('import', 'csv', csv, '--time-column', 't', '--out', out)
        assert done.returncode == 0, done.stderr
    a = bm.read_stream(plain, bm.PRESSURE_CHUNK).segments[0]
    b = bm.read_stream(bom, bm.PRESSURE_CHUNK).segments[0]
    np.testing.assert_array_equal(a.signals['p0_inlet'], b.signals['p0_inlet'])
    assert a.signals['p0_inlet'].max() == pytest.approx(120 * PA_PER_MMHG, rel=1e-3)


def test_unwritable_places_and_wrong_kinds(tmp_path, small):
    """A directory that cannot be written, a directory given as a file and a file given as
    a directory: one line, exit 1, nothing left behind."""
    csv = write_csv(tmp_path / 'in.csv', 3)
    if os.geteuid() == 0:  # root writes anywhere but in /proc
        unwritable = Path('/proc/limb-bcg-test')
    else:
        ro = tmp_path / 'ro'
        ro.mkdir()
        ro.chmod(0o555)
        unwritable = ro / 'bag'
    imp = ['import', 'csv', csv, '--time-column', 't', '--out']
    one_line(bcg(*imp, unwritable), 1)
    one_line(bcg('import', 'csv', tmp_path, '--time-column', 't', '--out', tmp_path / 'o'), 1)
    assert not (tmp_path / 'o').exists()
    one_line(bcg(*imp, csv), 1, 'is the input')  # the output names a file: the CSV itself
    note = tmp_path / 'note.txt'
    note.write_text('mine')
    one_line(bcg(*imp, note, '--overwrite'), 1, 'is a file')
    one_line(bcg(*imp, note / 'bag'), 1)
    assert note.read_text() == 'mine'
    one_line(bcg('features', small, '--png', tmp_path), 1, 'is a directory')
    assert leftovers(tmp_path) == []


def test_ctrl_c_during_replay_marks_the_recording_incomplete(tmp_path):
    """SIGINT to `bcg replay --record` in real time: exit 130, one line; the recording says
    it was interrupted, and where."""
    proc = helpers.start_bcg('replay', SAMPLE, '--record', tmp_path, '--rate', '1')
    helpers.wait_until(lambda: (tmp_path / 'bag' / 'metadata.yaml').exists(), 30, alive=[proc])
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    one_line(subprocess.CompletedProcess(proc.args, proc.returncode, '', err), 130, 'interrupted')
    assert 'interrupted (Ctrl-C) after' in bm.bag_info(tmp_path / 'bag').incomplete


def test_ctrl_c_while_the_command_starts_is_one_line_exit_130():
    """A SIGINT that arrives while ``bcg`` still imports its subcommands' modules (sent by an
    import hook when the first of them is imported, as the console script imports them)."""
    hook = (
        'import os, signal, sys\n'
        'class Hook:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name == 'bcg_nodes.cli.bags':\n"
        '            os.kill(os.getpid(), signal.SIGINT)\n'
        'sys.meta_path.insert(0, Hook())\n'
        "sys.argv = ['bcg', '--help']\n"
        'from bcg_nodes.cli import main\n'
        'sys.exit(main())\n'
    )
    done = helpers.python('-c', hook, timeout=60)
    one_line(done, 130, 'interrupted')


def _killed_bag(small: Path, where: Path) -> Path:
    """A copy of ``small`` whose MCAP lost its last byte, as a killed writer leaves it (no
    complete footer: readers refuse it, ``bcg bag repair`` recovers it)."""
    bag = old_bag(small, where)
    mcap = next(bag.glob('*.mcap'))
    with mcap.open('r+b') as f:
        f.truncate(mcap.stat().st_size - 1)
    with pytest.raises(bm.BagError, match='repair'):
        bm.bag_info(bag)
    return bag


def test_repair_out_follows_the_output_rule(tmp_path, small):
    """`bag repair --out`: an existing bag there is refused without --overwrite (one line
    naming it, the bag byte for byte as it was) and replaced whole with it; the input itself
    is refused as --out even with --overwrite; --overwrite without --out is a usage error."""
    killed = _killed_bag(small, tmp_path / 'killed')
    killed_before = snapshot(killed)
    out = old_bag(small, tmp_path / 'out')
    before = snapshot(out)
    one_line(bcg('bag', 'repair', killed, '--out', out), 1, 'already exists', '--overwrite')
    assert snapshot(out) == before and leftovers(tmp_path) == []
    done = bcg('bag', 'repair', killed, '--out', out, '--overwrite')
    assert done.returncode == 0, done.stderr
    assert snapshot(out) != before
    assert sorted(p.name for p in out.iterdir()) == ['metadata.yaml', 'out.mcap']
    info = bm.bag_info(out)
    assert info.incomplete and info.message_count == bm.bag_info(small).message_count > 0
    assert sum(1 for _ in bm.read_messages(out)) == info.message_count
    assert leftovers(tmp_path) == []
    for same in (killed, tmp_path / 'out' / '..' / 'killed'):
        one_line(bcg('bag', 'repair', killed, '--out', same, '--overwrite'), 1, 'is the input')
    assert snapshot(killed) == killed_before and leftovers(tmp_path) == []
    done = bcg('bag', 'repair', killed, '--overwrite')
    assert done.returncode == 2 and '--overwrite goes with --out' in done.stderr, done.stderr
    assert snapshot(killed) == killed_before


@pytest.mark.parametrize('flag', ['--png', '--recording-png'])
def test_features_figure_refused_without_overwrite_replaced_with_it(tmp_path, flag):
    """`features --png / --recording-png FILE`: an existing FILE is refused without
    --overwrite (one line, exit 1, the file as it was) and replaced by the figure with it."""
    png = tmp_path / 'figure.png'
    png.write_bytes(b'an old figure')
    args = ('features', COHORT, '--namespace', 'subject_01', flag, png)
    one_line(bcg(*args), 1, 'already exists', '--overwrite')
    assert png.read_bytes() == b'an old figure'
    done = bcg(*args, '--overwrite')
    assert done.returncode == 0, done.stderr
    assert f'wrote {png}' in done.stdout
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert leftovers(tmp_path) == []
