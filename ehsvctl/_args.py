"""Argument type checks for the public API: a TypeError that names the argument.

(Values are checked where they are used: ValueError naming the value and its
allowed range.)
"""

from __future__ import annotations

import reprlib

import numpy as np

__all__ = ["require", "array"]

_repr = reprlib.Repr()
_repr.maxstring = 40
_repr.maxother = 40


def require(name: str, value, types, what: str):
    """``value`` if it is an instance of ``types``, else TypeError naming ``name``."""
    if not isinstance(value, types):
        raise TypeError(f"{name}={_repr.repr(value)} must be {what}, not {type(value).__name__}")
    return value


def array(name: str, value) -> np.ndarray:
    """``numpy.asarray(value, float)``, a ValueError naming ``name`` if it is not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}={_repr.repr(value)} is not numeric; give numbers (SI units)"
        ) from None
