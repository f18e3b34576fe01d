"""The output rule: when a command may write a bag (or a directory of results), and how it
replaces an old one. Every writer of the project goes through :class:`StagedOutput`
(:class:`~bcg_msgs_py.bag.BagWriter`, the recorder's ``RecordingWriter``, ``bcg bag repair
--out``, ``bcg paper --out``), and every table file through :func:`write_file_output`
(``bcg features --csv``), so the rule is in this one place:

1. **Only when asked.** An existing output is replaced only with ``overwrite``
   (``--overwrite``); an empty directory counts as none.
2. **Only what is ours.** A bag directory is made of ``metadata.yaml`` and the files it lists
   (:func:`bag_files`); a directory of results of the files its writer makes. Anything else
   in it (other files, sub-directories, the user's data) makes the output refused, in one line
   naming the foreign files, and nothing is deleted. A file where a directory should be is
   refused too.
3. **Never the input.** An output that is an input, holds one or is inside one (compared
   after following symbolic links) is refused, and so is an output that is itself a symbolic
   link (replacing it would replace the link, not what it points to).
4. **Whole or not at all.** The new output is written at a temporary sibling,
   ``.NAME.partial-PID/NAME`` next to ``NAME``, and renamed into place only when complete
   (:meth:`StagedOutput.commit`); an old one is first renamed aside (``.NAME.old-PID``) and
   removed only once the new one is in place. A writer that fails or is interrupted removes its
   sibling (:meth:`StagedOutput.abort`) and leaves the old output as it was; a killed one
   leaves the hidden sibling, whose name no command takes for ``NAME``.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path

from bcg_msgs_py.errors import BagError

__all__ = [
    'StagedOutput',
    'bag_files',
    'check_file_output',
    'check_output',
    'fsync_dir',
    'write_file_output',
]

_META = 'metadata.yaml'


def bag_files(path: Path) -> set[str] | None:
    """The names of the files a bag directory is made of: ``metadata.yaml`` and the storage
    files it lists (``relative_file_paths``). None when ``path`` holds no readable
    ``metadata.yaml``, i.e. it is not a bag."""
    from ruamel.yaml import YAML

    meta = path / _META
    if not meta.is_file():
        return None
    try:
        info = YAML(typ='safe').load(meta.read_text(encoding='utf-8'))
        listed = info['rosbag2_bagfile_information']['relative_file_paths']
        return {_META, *(Path(str(p)).name for p in listed)}
    except Exception:  # unreadable metadata: not recognisably a bag
        return None


def _names(paths: Iterable[Path], limit: int = 5) -> str:
    names = sorted(p.name + ('/' if p.is_dir() and not p.is_symlink() else '') for p in paths)
    more = f' and {len(names) - limit} more' if len(names) > limit else ''
    return ', '.join(names[:limit]) + more


def _relation(out: Path, inputs: Iterable[str | Path]) -> str | None:
    """How ``out`` overlaps one of ``inputs`` (after following links), or None."""
    target = out.resolve()
    for given in inputs:
        source = Path(given).resolve()
        if target == source:
            return f'is the input {given}'
        if target in source.parents:
            return f'holds the input {given}'
        if source in target.parents:
            return f'is inside the input {given}'
    return None


def check_file_output(
    path: str | Path, inputs: Iterable[str | Path] = (), *, overwrite: bool | None = None
) -> Path:
    """Rule 3 for an output *file* (a figure, a table): it must not be, or be inside, an
    input, nor be a directory. With ``overwrite`` given (not None), rule 1 too: an existing
    file (or a symbolic link) is refused unless ``overwrite`` (a link always). Returns the
    path.

    Raises
    ------
    BagError
        The file would overwrite or go inside an input, ``path`` is a directory, or (rule 1)
        it exists.
    """
    path = Path(path)
    relation = _relation(path, inputs)
    if relation is not None and not relation.startswith('holds'):
        raise BagError(f'{path} {relation}; refusing to write over it: give another output')
    if path.is_dir():
        raise BagError(f'{path} is a directory; give a file name for this output')
    if overwrite is not None and path.is_symlink():
        raise BagError(f'{path} is a symbolic link; give the real path of the output file')
    if overwrite is False and path.exists():
        raise BagError(
            f'{path} already exists; choose another path or pass --overwrite to replace it'
        )
    return path


def write_file_output(
    path: str | Path, text: str, *, overwrite: bool = False, inputs: Iterable[str | Path] = ()
) -> Path:
    """Write a text output *file* (a table) by the rule: rules 3 and 1
    (:func:`check_file_output` with ``overwrite``), and rule 4: written at the hidden sibling
    ``.NAME.partial-PID``, renamed into place when complete, removed on any failure. UTF-8.
    Returns the path.

    Raises
    ------
    BagError
        The output is refused; the one-line message says why and what to do.
    """
    path = check_file_output(path, inputs, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.parent / f'.{path.name}.partial-{os.getpid()}'
    try:
        with open(staged, 'w', encoding='utf-8', newline='') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(staged, path)
    except BaseException:
        staged.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def check_output(
    out: str | Path,
    *,
    overwrite: bool = False,
    inputs: Iterable[str | Path] = (),
    own: Callable[[Path], set[str] | None] = bag_files,
    what: str = 'bag',
) -> bool:
    """Apply rules 1-3 to an output directory; True when there is an old output to replace.

    Parameters
    ----------
    out : str or Path
        The output directory.
    overwrite : bool
        Whether the caller was asked to replace an existing output.
    inputs : iterable of str or Path
        What the command reads (files or directories).
    own : callable
        The names of the files an existing output of this kind is made of (None: it is not
        one); default :func:`bag_files`.
    what : str
        What the output is, for the messages (``'bag'``, ``'results directory'``).

    Raises
    ------
    BagError
        The output is refused; the one-line message says why and what to do.
    """
    out = Path(out)
    relation = _relation(out, inputs)
    if relation is not None:
        raise BagError(f'{out} {relation}; refusing to write there: give another output')
    if out.is_symlink():
        raise BagError(f'{out} is a symbolic link; give the real path of the output {what}')
    if not out.exists():
        return False
    if not out.is_dir():
        raise BagError(
            f'{out} exists and is a file, not a {what} directory; refusing to replace it'
        )
    held = list(out.iterdir())
    if not held:
        return False
    if not overwrite:
        raise BagError(
            f'{out} already exists; choose another path or pass --overwrite to replace it'
        )
    ours = own(out)
    if ours is None:
        raise BagError(
            f'{out} exists and is not a {what}; refusing to replace it (it holds {_names(held)})'
        )
    foreign = [p for p in held if p.name not in ours or not p.is_file() or p.is_symlink()]
    if foreign:
        raise BagError(
            f'{out} holds files that are not part of a {what} ({_names(foreign)}); refusing '
            'to replace it: move them away first'
        )
    return True


class StagedOutput:
    """An output directory written at a temporary sibling and put in place when complete.

    >>> stage = StagedOutput('out/bag', overwrite=True)            # doctest: +SKIP
    >>> write_everything_into(stage.path); stage.commit()          # doctest: +SKIP

    The rules are checked on creation (and again on :meth:`commit`); the caller writes into
    :attr:`path` (which does not exist yet: create it, or let the writer do so) and calls
    :meth:`commit` when the output is complete, :meth:`abort` otherwise. Parameters as
    :func:`check_output`.
    """

    def __init__(
        self,
        out: str | Path,
        *,
        overwrite: bool = False,
        inputs: Iterable[str | Path] = (),
        own: Callable[[Path], set[str] | None] = bag_files,
        what: str = 'bag',
    ) -> None:
        self.final = Path(out)
        self._rule = dict(overwrite=overwrite, inputs=tuple(inputs), own=own, what=what)
        check_output(self.final, **self._rule)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self._box = self.final.parent / f'.{self.final.name}.partial-{os.getpid()}'
        if self._box.exists():  # a previous writer of this process id, interrupted
            shutil.rmtree(self._box)
        self._box.mkdir()
        self.path = self._box / self.final.name
        """Where the new output is written until :meth:`commit`: ``NAME`` inside the hidden
        ``.NAME.partial-PID`` (same name, so files named after their bag keep their name)."""
        self.done = False

    def commit(self) -> Path:
        """Put the complete output in place of the old one (if any); returns the final path.

        Raises
        ------
        BagError
            The destination changed meanwhile and the rule now refuses it (the new output is
            removed, the destination left as it is).
        """
        try:
            replace = check_output(self.final, **self._rule)
        except BagError:
            self.abort()
            raise
        old = self.final.parent / f'.{self.final.name}.old-{os.getpid()}'
        if replace or self.final.is_dir():  # an old output, or an empty directory
            os.rename(self.final, old)
        try:
            os.rename(self.path, self.final)
        except BaseException:
            if old.exists():
                os.rename(old, self.final)
            self.abort()
            raise
        self.done = True
        fsync_dir(self.final.parent)
        shutil.rmtree(self._box, ignore_errors=True)
        if old.exists():
            shutil.rmtree(old)
        return self.final

    def abort(self) -> None:
        """Remove the unfinished output; the destination stays as it was. Idempotent."""
        if not self.done:
            shutil.rmtree(self._box, ignore_errors=True)


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
