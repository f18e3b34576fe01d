"""Pressure units: the one place where mmHg and kPa are converted to and from pascals.

The model core works in SI (pressures in Pa, times in s). Millimetres of mercury appear only
at the edges: in arguments whose names say so (``..._mmhg``), in imported files, and in
reports. Everything that converts goes through this module.

Constants
---------
PA_PER_MMHG : 133.322387415 Pa, the conventional millimetre of mercury (ISO 80000-4).
PA_PER_KPA : 1000 Pa.
PRESSURE_UNITS : canonical unit name -> pascals per unit, for the units accepted anywhere
    in the project: ``'Pa'``, ``'kPa'``, ``'mmHg'``.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import TypeVar

import numpy as np

from bcg_nodes.core.errors import InputError

__all__ = [
    'PA_PER_KPA',
    'PA_PER_MMHG',
    'PRESSURE_UNITS',
    'UnknownUnitError',
    'from_pa',
    'mmhg_to_pa',
    'pa_to_mmhg',
    'pressure_unit',
    'to_pa',
]

PA_PER_MMHG: float = 133.322387415
PA_PER_KPA: float = 1000.0

PRESSURE_UNITS: Mapping[str, float] = MappingProxyType(
    {'Pa': 1.0, 'kPa': PA_PER_KPA, 'mmHg': PA_PER_MMHG}
)

# Spellings met in files and headers (compared case-insensitively, spaces and '_' removed).
_ALIASES: Mapping[str, str] = MappingProxyType(
    {
        'pa': 'Pa',
        'pascal': 'Pa',
        'pascals': 'Pa',
        'kpa': 'kPa',
        'kilopascal': 'kPa',
        'kilopascals': 'kPa',
        'mmhg': 'mmHg',
        'mm[hg]': 'mmHg',
        'torr': 'mmHg',
    }
)

T = TypeVar('T', float, np.ndarray)


class UnknownUnitError(InputError):
    """A pressure unit that is not one of `PRESSURE_UNITS` (the message lists those)."""


def pressure_unit(name: str) -> str:
    """Canonical name of a pressure unit.

    Parameters
    ----------
    name : str
        A unit as written by a caller or in a file: ``'mmHg'``, ``'mm Hg'``, ``'MMHG'``,
        ``'kPa'``, ``'Pa'``, ``'torr'`` ... (case, spaces and underscores ignored).

    Returns
    -------
    str
        One of ``'Pa'``, ``'kPa'``, ``'mmHg'``.

    Raises
    ------
    UnknownUnitError
        If `name` is not a pressure unit; the message lists the allowed units.
    """
    key = str(name).strip().lower().replace(' ', '').replace('_', '')
    try:
        return _ALIASES[key]
    except KeyError:
        allowed = ', '.join(PRESSURE_UNITS)
        raise UnknownUnitError(
            f'unknown pressure unit {name!r}: allowed units are {allowed}'
        ) from None


def to_pa(value: T, unit: str) -> T:
    """Convert a pressure (scalar or array, any shape) from `unit` to pascals.

    Parameters
    ----------
    value : float or ndarray
        Pressure in `unit`.
    unit : str
        Any spelling accepted by `pressure_unit`.

    Returns
    -------
    float or ndarray
        The same pressure in Pa (an ndarray input gives a new float64 array).
    """
    factor = PRESSURE_UNITS[pressure_unit(unit)]
    if isinstance(value, np.ndarray):
        return np.asarray(value, dtype=float) * factor
    return float(value) * factor


def from_pa(value: T, unit: str) -> T:
    """Convert a pressure (scalar or array) from pascals to `unit`; inverse of `to_pa`."""
    factor = PRESSURE_UNITS[pressure_unit(unit)]
    if isinstance(value, np.ndarray):
        return np.asarray(value, dtype=float) / factor
    return float(value) / factor


def mmhg_to_pa(value: T) -> T:
    """Pressure in mmHg -> Pa (shorthand for ``to_pa(value, 'mmHg')``)."""
    return to_pa(value, 'mmHg')


def pa_to_mmhg(value: T) -> T:
    """Pressure in Pa -> mmHg (shorthand for ``from_pa(value, 'mmHg')``)."""
    return from_pa(value, 'mmHg')
