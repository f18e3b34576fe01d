"""Input files: only regular files are read, and text files with a bound.

A character device (``/dev/zero``, ``/dev/urandom``), a FIFO or a socket has no end a
reader can count on; every command that takes a file refuses one up front (`regular_file`),
and small text inputs (params files) are read up to a size limit (`read_bounded`).
"""

from __future__ import annotations

import stat
from pathlib import Path

from bcg_nodes.core.errors import InputError

__all__ = ['read_bounded', 'regular_file']

_KINDS = (
    (stat.S_ISCHR, 'a character device'),
    (stat.S_ISBLK, 'a block device'),
    (stat.S_ISFIFO, 'a FIFO (named pipe)'),
    (stat.S_ISSOCK, 'a socket'),
    (stat.S_ISDIR, 'a directory'),
)


def regular_file(path: str | Path, what: str = 'input') -> Path:
    """`path` as a Path if it is a regular file (or a link to one).

    Raises:
        FileNotFoundError: there is no such file.
        InputError: it is a device, FIFO, socket or directory (the message says which).
    """
    path = Path(path)
    mode = path.stat().st_mode  # FileNotFoundError names the file
    for test, kind in _KINDS:
        if test(mode):
            raise InputError(f'{what} {path} is {kind}, not a regular file')
    return path


def read_bounded(path: str | Path, limit: int, what: str = 'input') -> str:
    """The text of a regular file of at most `limit` bytes (UTF-8).

    Raises:
        InputError: not a regular file, larger than `limit` (the limit named), or not UTF-8.
    """
    path = regular_file(path, what)
    with path.open('rb') as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise InputError(f'{what} {path} is larger than {limit} bytes; is it the right file?')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise InputError(
            f'{what} {path} is not UTF-8 text (byte {err.start}); is it the right file?'
        ) from None
