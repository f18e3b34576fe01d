"""The project's own exceptions, as ``rosbags`` has ``ReaderError``.

- :class:`LimbBcgError` -- the base: ``except LimbBcgError`` catches every error limb-bcg
  raises on purpose, and nothing else (a ``TypeError`` from a bug stays a bug).
- :class:`InputError` -- an input that cannot be used: a record, a bag, a signal, a value.
  The message says what was wrong with it, in one line. Also a ``ValueError``, so code
  that catches ``ValueError`` keeps working.
- :class:`ParameterError` -- the kind of input error a caller tells apart: a parameter
  value (a model parameter, an option, a node parameter) that fails its check, as opposed
  to data that cannot be used (a node rejects the one and reports the other).

More specific input errors live with the code that raises them and derive from
:class:`InputError`: ``bcg_msgs_py.BagError`` (a bag), ``bp_import.BPImportError`` (a
recorded BP file), ``units.UnknownUnitError`` (a pressure unit).
"""

from __future__ import annotations

__all__ = ['InputError', 'LimbBcgError', 'ParameterError']


class LimbBcgError(Exception):
    """Base of the errors limb-bcg raises on purpose."""


class InputError(LimbBcgError, ValueError):
    """An input that cannot be used (a record, a bag, a signal, a value); the message says why."""


class ParameterError(InputError):
    """A parameter value that fails its check; the message names the parameter and the rule."""
