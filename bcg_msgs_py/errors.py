"""The bag layer's error: :class:`BagError` (raised by :mod:`bcg_msgs_py.bag`,
:mod:`bcg_msgs_py.output` and the recorder's writer)."""

from __future__ import annotations

from bcg_nodes.core.errors import InputError

__all__ = ['BagError']


class BagError(InputError):
    """A bag could not be opened, read or written; the message says why and what to do."""
