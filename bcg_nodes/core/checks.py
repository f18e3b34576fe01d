"""Argument checks and coercions shared by the model core: one wording for one rule.

Numbers: :func:`positive` (finite, > 0), :func:`in_range` (finite, within bounds) and their
dataclass forms :func:`positive_fields`, :func:`in_ranges`. Arrays: :func:`frozen_array`
(a read-only float copy of a given dimension). Random sources: :data:`RngLike` and
:func:`generator`. ``NAME=VALUE`` texts: :func:`assignments`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bcg_nodes.core.errors import InputError, ParameterError

__all__ = [
    'RngLike',
    'assignments',
    'frozen_array',
    'generator',
    'in_range',
    'in_ranges',
    'positive',
    'positive_fields',
]

RngLike = np.random.Generator | int | None
"""A random source: a Generator, a seed, or None (fresh, not reproducible)."""


def _is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def positive(owner: str, name: str, value: Any, unit: str, hint: str = '') -> float:
    """Return ``value`` as a float when it is a finite real number > 0.

    Raises
    ------
    ParameterError
        ``"Owner.name = value is not allowed: it must be finite and > 0 (unit)"``, with
        ``hint`` appended (e.g. what a typical value is).
    """
    if not _is_real(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise ParameterError(
            f'{owner}.{name} = {value!r} is not allowed: it must be finite and > 0 ({unit}){hint}'
        )
    return float(value)


def positive_fields(obj: Any, units: dict[str, str] | None = None) -> None:
    """Check every field of a frozen dataclass with :func:`positive` (for ``__post_init__``)."""
    owner = type(obj).__name__
    for name, value in vars(obj).items():
        positive(owner, name, value, (units or {}).get(name, 'SI units'))


def in_range(name: str, value: Any, low: float, high: float, unit: str = '') -> float:
    """Return ``value`` as a float when it is a finite real number within ``[low, high]``.

    Raises
    ------
    ParameterError
        ``"name = value unit is outside [low, high] unit"``.
    """
    if not _is_real(value) or not math.isfinite(float(value)) or not low <= float(value) <= high:
        shown = f'{float(value):g}' if _is_real(value) else repr(value)
        u = f' {unit}' if unit else ''
        raise ParameterError(f'{name} = {shown}{u} is outside [{low:g}, {high:g}]{u}')
    return float(value)


def in_ranges(
    obj: Any, ranges: dict[str, tuple[float, float]], units: dict[str, str] | None = None
) -> None:
    """Check fields of a dataclass with :func:`in_range` (for ``__post_init__``).

    Raises
    ------
    ParameterError
        ``"Owner.name = value unit is outside [low, high] unit"`` for the first field that is
        not.
    """
    owner = type(obj).__name__
    for name, (low, high) in ranges.items():
        in_range(f'{owner}.{name}', getattr(obj, name), low, high, (units or {}).get(name, ''))


def frozen_array(x: object, name: str, ndim: int = 1) -> np.ndarray:
    """A read-only float copy of ``x``, which must have ``ndim`` dimensions.

    Raises
    ------
    InputError
        ``"name must be a 1-D array, got shape (..)"``.
    """
    a = np.array(x, dtype=float)
    if a.ndim != ndim:
        raise InputError(f'{name} must be a {ndim}-D array, got shape {a.shape}')
    a.setflags(write=False)
    return a


def generator(rng: RngLike) -> np.random.Generator:
    """A Generator from a Generator (itself), a seed, or None (fresh, not reproducible)."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def assignments(pairs: Any, what: str = '--param') -> dict[str, float]:
    """``['k5=900e3', 'c14=1.2e3']`` -> ``{'k5': 900e3, 'c14': 1.2e3}`` (numbers, in order).

    Raises
    ------
    ParameterError
        ``"<what> takes NAME=VALUE, got ..."`` or ``"<what> NAME: ... is not a number"``.
    """
    out: dict[str, float] = {}
    for pair in pairs:
        name, sep, value = str(pair).partition('=')
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f'{what} takes NAME=VALUE, got {pair!r}')
        try:
            out[name] = float(value)
        except ValueError:
            raise ParameterError(f'{what} {name}: {value!r} is not a number') from None
    return out
