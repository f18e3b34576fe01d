"""Parameter checks shared by the model core: one wording for one rule."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['in_ranges', 'positive', 'positive_fields']


def positive(owner: str, name: str, value: Any, unit: str, hint: str = '') -> float:
    """Return ``value`` as a float when it is a finite real number > 0.

    Raises
    ------
    ValueError
        ``"Owner.name = value is not allowed: it must be finite and > 0 (unit)"``, with
        ``hint`` appended (e.g. what a typical value is).
    """
    real = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if not real or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise ValueError(
            f'{owner}.{name} = {value!r} is not allowed: it must be finite and > 0 ({unit}){hint}'
        )
    return float(value)


def positive_fields(obj: Any, units: dict[str, str] | None = None) -> None:
    """Check every field of a frozen dataclass with :func:`positive` (for ``__post_init__``)."""
    owner = type(obj).__name__
    for name, value in vars(obj).items():
        positive(owner, name, value, (units or {}).get(name, 'SI units'))


def in_ranges(
    obj: Any, ranges: dict[str, tuple[float, float]], units: dict[str, str] | None = None
) -> None:
    """Check fields of a dataclass are finite reals within ``[low, high]`` (``__post_init__``).

    Raises
    ------
    ValueError
        ``"Owner.name = value is outside [low, high] unit"`` for the first field that is not.
    """
    owner = type(obj).__name__
    for name, (low, high) in ranges.items():
        value = getattr(obj, name)
        real = not isinstance(value, bool) and isinstance(
            value, (int, float, np.integer, np.floating)
        )
        if not real or not math.isfinite(float(value)) or not low <= float(value) <= high:
            unit = (units or {}).get(name, '')
            raise ValueError(
                f'{owner}.{name} = {value!r} is outside [{low:g}, {high:g}]'
                f'{" " + unit if unit else ""}'
            )
