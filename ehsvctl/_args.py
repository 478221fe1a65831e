"""Argument type checks for the public API: a TypeError that names the argument.

(Values are checked where they are used: ValueError naming the value and its
allowed range.)
"""

from __future__ import annotations

import math
import reprlib

import numpy as np

__all__ = ["require", "number", "array"]

_repr = reprlib.Repr()
_repr.maxstring = 40
_repr.maxother = 40


def require(name: str, value, types, what: str):
    """``value`` if it is an instance of ``types``, else TypeError naming ``name``."""
    if not isinstance(value, types):
        raise TypeError(f"{name}={_repr.repr(value)} must be {what}, not {type(value).__name__}")
    return value


def number(name: str, value, unit: str = "") -> float:
    """A finite real number (bools refused), else TypeError/ValueError naming ``name``."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        and not hasattr(value, "__float__")
    ):
        raise TypeError(
            f"{name}={_repr.repr(value)} must be a number{f' [{unit}]' if unit else ''}"
        )
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} must be finite{f' [{unit}]' if unit else ''}")
    return v


def array(name: str, value) -> np.ndarray:
    """``numpy.asarray(value, float)``, a ValueError naming ``name`` if it is not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}={_repr.repr(value)} is not numeric; give numbers (SI units)"
        ) from None
