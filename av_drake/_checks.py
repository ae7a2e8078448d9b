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

__all__ = ["check_number", "check_period", "is_integer", "is_real", "plain_numbers"]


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


def check_number(name: str, value, lo: float = -math.inf, hi: float = math.inf, *, open_lo: bool = False,
                 open_hi: bool = False, integer: bool = False):
    """``value`` unless it is not a finite number (an integer with ``integer``) within
    [lo, hi] (``open_lo`` / ``open_hi``: the end excluded): then a ValueError naming ``name``
    and the range, e.g. ``EmParams.mask_threshold must be a finite number in (0, 1), got 1.5``."""
    if not ((is_integer(value) if integer else is_real(value)) and math.isfinite(value)
            and (lo < value if open_lo else lo <= value) and (value < hi if open_hi else value <= hi)):
        kind = "an integer" if integer else "a finite number"
        if hi == math.inf:
            where = f"{'>' if open_lo else '>='} {lo:g}"
        elif lo == -math.inf:
            where = f"{'<' if open_hi else '<='} {hi:g}"
        else:
            where = f"in {'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}"
        raise ValueError(f"{name} must be {kind} {where}, got {value!r}")
    return value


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
