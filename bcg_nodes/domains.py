"""A DDS domain of its own for every run, so that no run ever receives another run's messages.

DDS hands a topic to every participant of the same domain on the machine (discovery stays on
loopback, ``docs/dds.md``): two graphs started on one domain -- two ``bcg replay`` with the
default ``ROS_DOMAIN_ID`` 0 -- would exchange their pressure chunks and beats. So each run of
the in-process graph (``bcg replay``, a :class:`bcg_nodes.harness.Graph`, a test session,
``bcg bench``) takes a domain no other run holds:

- **One lock file per domain id** in ``/tmp/limb-bcg-<uid>/domains/<id>.lock``, locked with
  ``fcntl.flock`` for the run's lifetime. The kernel drops the lock when the process ends,
  however it ends (SIGKILL included), so a crashed run never leaves its domain taken; a file
  whose lock nobody holds is stale and is reused. The file records who holds it (pid, command,
  start time and details such as the bag) for ``bcg monitor --runs`` / ``--run``. The
  directory is the same in every terminal, ssh session or cron job of the user (it does not
  follow ``$XDG_RUNTIME_DIR`` or ``$TMPDIR``, which differ between them).
- **Candidates** :data:`RUN_DOMAINS` (101-232, clear of the domains people set by hand),
  minus those locked by a live run, the environment's ``ROS_DOMAIN_ID``, and any whose DDS
  discovery ports are bound: a participant of another user or of a ROS system this project
  did not start is on that domain.

:func:`allocate` leases a free domain, :func:`claim` a chosen one (refused when another run
holds it), :func:`claim_process_domain` a domain for this process and the processes it starts
(they inherit ``ROS_DOMAIN_ID``), :func:`runs` / :func:`holder` say who holds what. Linux
(``fcntl``, ``/proc``); no ROS import.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from bcg_nodes.core.errors import ParameterError

__all__ = [
    'RUN_DOMAINS',
    'Lease',
    'RunInfo',
    'allocate',
    'claim',
    'claim_process_domain',
    'domain_in_use',
    'holder',
    'lock_dir',
    'process_domain',
    'runs',
]

RUN_DOMAINS = range(101, 233)
"""Domain ids runs are given: above the 0-100 people pick by hand, up to Fast DDS's last
domain with the default port mapping (232)."""

RUN_DOMAIN_ENV = 'LIMB_BCG_RUN_DOMAIN'
"""Set by :func:`claim_process_domain` (with ``ROS_DOMAIN_ID``) for the processes a run
starts: a child that finds it equal to ``ROS_DOMAIN_ID``, with the lock held by one of its
ancestors, joins its parent's run instead of taking a domain of its own."""

_PORT_BASE, _DOMAIN_GAIN, _PARTICIPANT_GAIN = 7400, 250, 2  # RTPS default port mapping
_PARTICIPANTS_PROBED = 4
_process_lease: Lease | None = None
_process_domain: int | None = None


@dataclass(frozen=True)
class RunInfo:
    """Who holds a domain: ``pid``, ``command`` line, ``started`` (Unix time, s), details."""

    domain_id: int
    pid: int
    command: str
    started: float
    details: Mapping[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """The record as written in the lock file (and by ``bcg monitor --runs --json``)."""
        return {
            'domain_id': self.domain_id,
            'pid': self.pid,
            'command': self.command,
            'started': self.started,
            'details': dict(self.details),
        }


class Lease:
    """A domain held by this process until :meth:`release` (or the process's end)."""

    def __init__(self, domain_id: int, fd: int, info: RunInfo) -> None:
        self.domain_id = domain_id
        self.info = info
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        """The lock is still held."""
        return self._fd is not None

    def release(self) -> None:
        """Give the domain back (safe to call twice). The file stays, to be reused."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # closing the last descriptor drops the flock

    def __enter__(self) -> Lease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __repr__(self) -> str:
        return f'Lease(domain_id={self.domain_id}, held={self.held})'


def lock_dir(directory: Path | None = None) -> Path:
    """The lock directory (created, mode 0700): ``directory`` or ``/tmp/limb-bcg-<uid>/domains``.

    Raises OSError if the user's directory is not the user's own (another user made it)."""
    if directory is not None:
        directory.mkdir(parents=True, exist_ok=True)
        return directory
    top = Path('/tmp') / f'limb-bcg-{os.getuid()}'
    top.mkdir(mode=0o700, exist_ok=True)
    st = top.lstat()
    if top.is_symlink() or st.st_uid != os.getuid():
        raise OSError(errno.EPERM, f'{top} is not a directory of this user (uid {os.getuid()})')
    path = top / 'domains'
    path.mkdir(mode=0o700, exist_ok=True)
    return path


def _path(domain_id: int, directory: Path | None) -> Path:
    return lock_dir(directory) / f'{domain_id}.lock'


def _try_lock(path: Path) -> int | None:
    """An exclusive flock on ``path`` (created): its descriptor, or None if someone holds it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _command() -> str:
    """This process's command line as typed: ``bcg replay BAG``, ``python -m pytest ...``."""
    argv = list(getattr(sys, 'orig_argv', sys.argv))
    if len(argv) > 1 and not argv[1].startswith('-'):
        argv = argv[1:]  # a script run by the interpreter (a console script's shebang)
    return ' '.join([Path(argv[0]).name, *argv[1:]]) if argv else ''


def _lease(domain_id: int, fd: int, details: Mapping[str, str] | None) -> Lease:
    info = RunInfo(
        domain_id=domain_id,
        pid=os.getpid(),
        command=_command(),
        started=time.time(),
        details={str(k): str(v) for k, v in (details or {}).items()},
    )
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(info.to_dict()) + '\n').encode(), 0)
    return Lease(domain_id, fd, info)


def domain_in_use(domain_id: int) -> bool:
    """A DDS participant binds a discovery port of ``domain_id`` on this machine (the
    multicast port, or the unicast port of one of the first participants)."""
    base = _PORT_BASE + _DOMAIN_GAIN * domain_id
    ports = [base] + [base + 10 + _PARTICIPANT_GAIN * p for p in range(_PARTICIPANTS_PROBED)]
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(('0.0.0.0', port))
            except OSError:
                return True
    return False


def _environment_domain() -> int | None:
    value = os.environ.get('ROS_DOMAIN_ID', '').strip()
    return int(value) if value.isdigit() else None


def allocate(
    details: Mapping[str, str] | None = None,
    *,
    candidates: Iterable[int] = RUN_DOMAINS,
    directory: Path | None = None,
) -> Lease:
    """Lease a domain no other run holds and no DDS participant uses (the lowest free of
    ``candidates``, never the environment's ``ROS_DOMAIN_ID``); ``details`` (e.g. the bag) go
    into the lock file. Raises OSError when every candidate is taken."""
    skip = _environment_domain()
    for domain_id in candidates:
        if domain_id == skip:
            continue
        fd = _try_lock(_path(domain_id, directory))
        if fd is None:
            continue
        if domain_in_use(domain_id):
            os.close(fd)
            continue
        return _lease(domain_id, fd, details)
    held = ', '.join(f'{r.domain_id} (pid {r.pid})' for r in runs(directory=directory))
    raise OSError(
        errno.EBUSY,
        f'no free DDS domain in {_span(candidates)}: held by runs {held or "of other users"} '
        'or in use by other DDS processes',
    )


def _span(candidates: Iterable[int]) -> str:
    ids = list(candidates)
    return f'{ids[0]}-{ids[-1]}' if ids else 'an empty range'


def claim(
    domain_id: int, details: Mapping[str, str] | None = None, *, directory: Path | None = None
) -> Lease:
    """Lease ``domain_id`` itself (``--domain N``), whether or not DDS processes use it; raises
    ParameterError when another run holds it."""
    if not 0 <= domain_id <= RUN_DOMAINS[-1]:
        raise ParameterError(f'DDS domain {domain_id} is out of range 0-{RUN_DOMAINS[-1]}')
    fd = _try_lock(_path(domain_id, directory))
    if fd is None:
        other = holder(domain_id, directory=directory)
        who = f'pid {other.pid}: {other.command}' if other else 'another run'
        raise ParameterError(f'DDS domain {domain_id} is held by a run ({who})')
    return _lease(domain_id, fd, details)


def _read(path: Path, domain_id: int) -> RunInfo:
    try:
        record = json.loads(path.read_text() or '{}')
    except (OSError, ValueError):
        record = {}
    return RunInfo(
        domain_id=domain_id,
        pid=int(record.get('pid', 0)),
        command=str(record.get('command', '')),
        started=float(record.get('started', 0.0)),
        details=dict(record.get('details', {})),
    )


def holder(domain_id: int, *, directory: Path | None = None) -> RunInfo | None:
    """The live run holding ``domain_id`` (this process's own leases included), or None."""
    path = _path(domain_id, directory)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _read(path, domain_id)
    finally:
        os.close(fd)
    return None


def runs(*, directory: Path | None = None) -> list[RunInfo]:
    """Every live run holding a domain, oldest first."""
    found = []
    for path in lock_dir(directory).glob('*.lock'):
        if path.stem.isdigit() and (info := holder(int(path.stem), directory=directory)):
            found.append(info)
    return sorted(found, key=lambda r: (r.started, r.domain_id))


def _ancestors() -> set[int]:
    """This process and its ancestors' pids (from ``/proc``)."""
    pids, pid = {os.getpid()}, os.getppid()
    while pid > 1 and pid not in pids:
        pids.add(pid)
        try:
            stat = Path(f'/proc/{pid}/stat').read_text()
        except OSError:
            break
        pid = int(stat.rsplit(')', 1)[1].split()[1])
    return pids


def claim_process_domain(details: Mapping[str, str] | None = None) -> int:
    """This process's run domain, set in ``ROS_DOMAIN_ID`` for it and its children.

    A child of a run that claimed one (``ROS_DOMAIN_ID`` equal to :data:`RUN_DOMAIN_ENV`, the
    lock held by an ancestor) joins it; otherwise a fresh domain is leased for the life of the
    process. A user-set ``ROS_DOMAIN_ID`` is not reused: a test session or a benchmark gets
    its own domain even beside another one started with the same environment."""
    global _process_lease, _process_domain
    if _process_domain is not None:
        return _process_domain
    inherited = os.environ.get(RUN_DOMAIN_ENV)
    if inherited is not None and inherited == os.environ.get('ROS_DOMAIN_ID'):
        owner = holder(int(inherited)) if inherited.isdigit() else None
        if owner is not None and owner.pid in _ancestors():
            _process_domain = int(inherited)
            return _process_domain
    _process_lease = allocate(details)
    _process_domain = _process_lease.domain_id
    os.environ['ROS_DOMAIN_ID'] = os.environ[RUN_DOMAIN_ENV] = str(_process_domain)
    return _process_domain


def process_domain() -> int | None:
    """The domain :func:`claim_process_domain` gave this process, if it still is
    ``ROS_DOMAIN_ID``; None otherwise."""
    if _process_domain is not None and os.environ.get('ROS_DOMAIN_ID') == str(_process_domain):
        return _process_domain
    return None
