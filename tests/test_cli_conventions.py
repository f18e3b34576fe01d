"""The ``bcg`` command's conventions, checked over every subcommand so that a new one that
breaks them fails here:

* the same flag names for the same things: ``--out`` (an output), ``--overwrite`` beside
  every flag that writes a file, ``--topic`` (repeatable: a selection) with ``--topics`` only
  as its alias, a single-stream ``--topic`` only beside ``--namespace``, no synonyms;
* ``--timeout S`` on the commands that wait on a live graph, exit 4 named in its help;
* ``--json`` prints JSON and nothing else on stdout: every command that has it is run here
  (a subprocess, small inputs) and its stdout read back as JSON.

The flags come from :func:`bcg_nodes.cli.parser`; the subcommands that parse their own
options (``record``, ``monitor``, ``bench``, ``bag repair``) from their ``--help``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import cache

import pytest

from bcg_nodes.cli import parser
from tests.helpers import ROOT, bcg, start_bcg, stop_processes

SAMPLE = ROOT / 'bags' / 'representative'
COHORT = ROOT / 'bags' / 'cohort'
SUBJECT = '/subject_01/bp/aortic'
TINY_COHORT = ROOT / 'tests' / 'data' / 'bp' / 'tiny.npz'


@dataclass(frozen=True)
class Flag:
    """One option of a subcommand: whether it may be given several times (None: unknown,
    read from ``--help``) and its help text."""

    repeatable: bool | None
    help: str


def _leaves(p: argparse.ArgumentParser, words: tuple[str, ...] = ()):
    """(words, parser) of every subcommand under ``p``, e.g. (('import', 'csv'), parser)."""
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield words, p
        return
    for name, child in subs[0].choices.items():
        yield from _leaves(child, (*words, name))


def _passthrough(p: argparse.ArgumentParser) -> bool:
    """A subcommand that parses its own options (the rest of the line, no -h of its own)."""
    return not p.add_help and any(a.nargs == argparse.REMAINDER for a in p._actions)


def _help_flags(words: tuple[str, ...]) -> dict[str, Flag]:
    """The options a passthrough subcommand's ``--help`` lists."""
    done = bcg(*words, '--help', timeout=60)
    assert done.returncode == 0, done.stderr
    text = done.stdout.split('options:', 1)[-1]
    names = re.findall(r'(?<![\w-])(--[a-z][a-z0-9-]*)', text)
    text = ' '.join(text.split())  # help wrapped at any width reads the same
    return {n: Flag(None, text) for n in names if n != '--help' and n != '--ros-args'}


@cache
def commands() -> dict[str, dict[str, Flag]]:
    """Every subcommand (``'import csv'``) -> its options."""
    out = {}
    for words, p in _leaves(parser()):
        if _passthrough(p):
            out[' '.join(words)] = _help_flags(words)
            continue
        flags = {}
        for a in p._actions:
            for name in a.option_strings:
                if name.startswith('--') and name != '--help':
                    many = isinstance(a, argparse._AppendAction) or a.nargs in ('+', '*')
                    flags[name] = Flag(many, a.help or '')
        out[' '.join(words)] = flags
    return out


WRITES = ('--out', '--record', '--png', '--csv', '--recording-png')
"""Flags naming a file or directory the command writes: each needs ``--overwrite`` beside."""

SYNONYMS = ('--output', '--output-dir', '--outdir', '--ns', '--subject', '--topic-name')
"""Other names for ``--out``, ``--namespace`` and ``--topic``: not used."""

LIVE = ('replay', 'record', 'monitor', 'up')
"""Subcommands that wait on a live graph (or run until stopped): ``--timeout S`` (those
present)."""


def _breaks(rule: str) -> dict[str, str]:
    """Subcommand -> what breaks ``rule`` (``overwrite``, ``topics``, ``namespace``,
    ``synonyms``, ``timeout``) in it."""
    found = {}
    for name, flags in commands().items():
        why = ''
        if rule == 'overwrite':
            writes = [f for f in WRITES if f in flags]
            if writes and '--overwrite' not in flags:
                why = f'{", ".join(writes)} without --overwrite'
        elif rule == 'topics' and '--topics' in flags and '--topic' not in flags:
            why = '--topics without --topic'
        elif rule == 'namespace' and '--topic' in flags:
            if flags['--topic'].repeatable is False and '--namespace' not in flags:
                why = 'a single-stream --topic without --namespace'
        elif rule == 'synonyms':
            why = ', '.join(f for f in SYNONYMS if f in flags)
        elif rule == 'timeout' and name in LIVE:
            timeout = flags.get('--timeout')
            if timeout is None:
                why = 'no --timeout'
            elif 'exit 4' not in timeout.help:
                why = '--timeout does not say it exits 4'
        if why:
            found[name] = why
    return found


RULES = ('overwrite', 'topics', 'namespace', 'synonyms', 'timeout')


@pytest.mark.cli
@pytest.mark.parametrize('rule', RULES)
def test_every_subcommand_follows(rule):
    broken = _breaks(rule)
    assert not broken, broken


@pytest.mark.unit
def test_the_walk_sees_every_subcommand_and_its_flags():
    """The walk over bcg_nodes.cli.parser() finds the subcommands and their repeatability
    (else the rules above would check nothing)."""
    leaves = {' '.join(w): p for w, p in _leaves(parser())}
    for name in ('replay', 'simulate', 'features', 'import csv', 'import wfdb', 'bag repair'):
        assert name in leaves, sorted(leaves)
    echo = {o: a for a in leaves['echo']._actions for o in a.option_strings}
    assert isinstance(echo['--topic'], argparse._AppendAction)
    assert _passthrough(leaves['record']) and not _passthrough(leaves['replay'])


# --- --json: JSON and nothing else on stdout ------------------------------------------------


RUN = '{run}'
"""In a case's arguments: the id of the live run (:func:`live_run`) the case watches."""


@dataclass(frozen=True)
class JsonCase:
    """A run of a subcommand with ``--json``: its arguments (:data:`RUN` for the live run's
    id), its exit codes, and for one that runs until Ctrl-C how long (s) before SIGINT."""

    args: tuple
    codes: tuple[int, ...] = (0,)
    sigint_after: float | None = None

    @property
    def live(self) -> bool:
        """Whether it needs the live graph of :func:`live_run`."""
        return RUN in self.args


JSON_CASES = {
    'replay': JsonCase(('replay', SAMPLE, '--duration', 3, '--json')),
    'replay --timeout': JsonCase(('replay', SAMPLE, '--json', '--loop', '--timeout', 3), (4,)),
    'model': JsonCase(('model', '--param', 'k5=900e3', '--json')),
    'features': JsonCase(('features', COHORT, '--namespace', 'subject_01', '--json')),
    'compare': JsonCase(('compare', ROOT / 'tests/data/compare/measured_like', '--json')),
    'features --measured': JsonCase(
        ('features', ROOT / 'tests/data/compare/measured_like', '--measured', '--json')
    ),
    'fit': JsonCase(
        ('fit', ROOT / 'tests/data/compare/measured_like', '--identifiability', 'none', '--json')
    ),
    'estimate BAG': JsonCase(('estimate', SAMPLE, '--json')),
    'estimate simulate': JsonCase(
        ('estimate', 'simulate', '--subjects', 1, '--segments', 1, '--segment-s', 5)
        + ('--workers', 1, '--out', 'cohort.npz', '--json')
    ),
    'estimate train': JsonCase(('estimate', 'train', TINY_COHORT, '--out', 'bp.json', '--json')),
    'estimate evaluate': JsonCase(
        ('estimate', 'evaluate', '--train', TINY_COHORT, '--estimators', 'ridge')
        + ('--out', '.', '--json')
    ),
    'info': JsonCase(('info', COHORT, '--json')),
    'echo': JsonCase(('echo', COHORT, '--topic', SUBJECT, '--json')),
    'monitor --runs': JsonCase(('monitor', '--runs', '--json')),
    'monitor': JsonCase(('monitor', '--json', '--run', RUN), sigint_after=6.0),
    'monitor --timeout': JsonCase(('monitor', '--json', '--run', RUN, '--timeout', 3), (4,)),
    'bench': JsonCase(('bench', '--quick', '--json', '--sections', 'core')),
    'topic list': JsonCase(('topic', 'list', '--json', '--run', RUN)),
    'topic echo': JsonCase(
        ('topic', 'echo', '/bcg/beats', '--count', 2, '--timeout', 30, '--json', '--run', RUN)
    ),
    'topic hz': JsonCase(
        ('topic', 'hz', '/bp/aortic', '--timeout', 4, '--json', '--run', RUN), (0, 4)
    ),
    'param list': JsonCase(('param', 'list', 'body', '--json', '--run', RUN)),
    'param get': JsonCase(('param', 'get', 'body', 'm1', '--json', '--run', RUN)),
    'param set': JsonCase(('param', 'set', 'body', 'm1', '12.5', '--json', '--run', RUN)),
    'param dump': JsonCase(('param', 'dump', 'body', '--json', '--run', RUN)),
}
"""Every subcommand with ``--json`` (the key's first word), run on small inputs."""

SLOW = ('bench', 'features', 'replay --timeout', 'estimate evaluate')


@pytest.fixture(scope='module')
def live_run(tmp_path_factory):
    """The id of a live graph for the cases that watch one: ``bcg replay --loop`` in real
    time, on a DDS domain of its own (its id read from the line it writes on stderr)."""
    log = tmp_path_factory.mktemp('live') / 'stderr'
    with open(log, 'w') as err:
        proc = start_bcg('replay', SAMPLE, '--loop', '--rate', 1, '--timeout', 300, stderr=err)
    try:
        deadline = time.monotonic() + 60
        while not (found := re.search(r'replay: DDS domain (\d+)', log.read_text())):
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        time.sleep(3.0)  # the graph built and playing
        yield found[1]
    finally:
        stop_processes([proc])


def _run(case: JsonCase, tmp_path, run_id: str = '') -> tuple[int, str, str]:
    """Run ``case`` (on the live run ``run_id``): (exit code, stdout, stderr)."""
    args = [run_id if a == RUN else a for a in case.args]
    if case.sigint_after is None:
        done = bcg(*args, timeout=600, cwd=tmp_path)
        return done.returncode, done.stdout, done.stderr
    proc = start_bcg(*args, stdout=subprocess.PIPE)
    try:
        time.sleep(case.sigint_after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        stop_processes([proc])
    return proc.returncode, out, err


def _json_values(stdout: str) -> list:
    """stdout as JSON: one object (maybe on several lines) or one value per line."""
    try:
        return [json.loads(stdout)]
    except json.JSONDecodeError:
        return [json.loads(line) for line in stdout.splitlines() if line.strip()]


@pytest.mark.cli
@pytest.mark.parametrize(
    'case',
    [
        pytest.param(k, marks=[pytest.mark.slow] if k in SLOW or c.live else [])
        for k, c in JSON_CASES.items()
    ],
)
def test_json_prints_only_json(case, tmp_path, request):
    spec = JSON_CASES[case]
    run_id = request.getfixturevalue('live_run') if spec.live else ''
    code, out, err = _run(spec, tmp_path, run_id)
    assert code in spec.codes, (code, err[-2000:])
    assert out.strip(), f'nothing on stdout; stderr: {err[-2000:]}'
    values = _json_values(out)  # raises on any line that is not JSON
    assert values and all(isinstance(v, (dict, list)) for v in values), out[:500]


@pytest.mark.cli
def test_every_json_flag_is_run_above():
    with_json = {n for n, flags in commands().items() if '--json' in flags}
    run = {n for n in commands() for k in JSON_CASES if k == n or k.startswith(f'{n} ')}
    assert with_json == run, (sorted(with_json - run), sorted(run - with_json))


# --- record: --topic (--topics its alias) and --timeout --------------------------------------


@pytest.mark.cli
@pytest.mark.slow
@pytest.mark.parametrize(
    'selection',
    [('--topic', '/bp/aortic', '--topic', '/bcg/limb'), ('--topics', '/bp/aortic', '/bcg/limb')],
    ids=['--topic', '--topics'],
)
def test_record_topic_selection_and_timeout(live_run, tmp_path, selection):
    """``bcg record --topic A --topic B`` records as ``--topics A B``; ``--timeout 5`` stops
    it as Ctrl-C does (a complete bag), exit 4, one line on stderr, what it recorded on
    stdout."""
    import bcg_msgs_py as bm

    env = {**os.environ, 'ROS_DOMAIN_ID': live_run}
    done = subprocess.run(
        [sys.executable, '-m', 'bcg_nodes.cli', 'record', '--out', tmp_path / 'bag', *selection]
        + ['--timeout', '5'],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert done.returncode == 4, done.stderr[-2000:]
    lines = [x for x in done.stderr.splitlines() if x.strip() and not x.startswith('[')]
    assert len(lines) == 1 and 'stopped by --timeout 5 s after' in lines[0], lines
    info = bm.bag_info(tmp_path / 'bag')
    assert info.incomplete == '' and {t.topic for t in info.topics} == {'/bp/aortic', '/bcg/limb'}
    assert all(t.count > 0 for t in info.topics), info.topics
    assert f'{info.message_count} messages on 2 topics' in done.stdout
