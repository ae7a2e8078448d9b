"""Type checks shared by the parameter classes: NumPy's scalars count as numbers.

``np.float32(0.02)``, ``np.int64(60)`` (what ``np.arange`` or a NumPy computation hands a user)
are accepted wherever a Python number is, and stored as the Python number, so parameters print,
compare, hash and serialise (JSON, run ids) the same whichever the user passed. ``True`` and
``False`` are not numbers here.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

__all__ = ["check_period", "is_integer", "is_real", "plain_numbers"]


def is_real(value) -> bool:
    """A real number (Python or NumPy int or float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_integer(value) -> bool:
    """An integer (Python or NumPy), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def check_period(period_sec) -> float:
    """``period_sec`` as a float, or a ValueError naming it unless it is a finite number > 0."""
    if not (is_real(period_sec) and math.isfinite(period_sec) and period_sec > 0):
        raise ValueError(f"period_sec must be finite and > 0, got {period_sec!r}")
    return float(period_sec)


def _plain(value):
    """``value`` with its NumPy scalars as Python numbers; ``value`` itself when it has none."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        items = [_plain(v) for v in value]
        if any(a is not b for a, b in zip(items, value)):
            return type(value)(items)
    return value


def plain_numbers(obj) -> None:
    """Replace the NumPy scalars among a (frozen) dataclass's fields, also inside tuples and
    lists, by the Python numbers of the same value (call first in ``__post_init__``)."""
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        plain = _plain(value)
        if plain is not value:
            object.__setattr__(obj, field.name, plain)
