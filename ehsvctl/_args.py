"""Argument type checks for the public API: a TypeError that names the argument.

(Values are checked where they are used: ValueError naming the value and its
allowed range.)
"""

from __future__ import annotations

import reprlib

import numpy as np

__all__ = ["require", "array", "is_bool", "no_bools", "clip", "show"]

_repr = reprlib.Repr()
_repr.maxstring = 40
_repr.maxother = 40


def clip(text: object, limit: int = 200) -> str:
    """``text`` cut to ``limit`` characters with an ellipsis (names and values echoed
    in messages, figure titles: a 1 MB key is not printed whole)."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "\u2026"


def show(value) -> str:
    """A short repr for messages: long strings and containers abridged, an integer
    too long to print (Python's 4300-digit limit) described by its size."""
    try:
        return _repr.repr(value)
    except ValueError:
        return f"<integer of {value.bit_length()} bits>"


def is_bool(value) -> bool:
    """True for Python and NumPy booleans (``True`` is an ``int`` in Python)."""
    return isinstance(value, (bool, np.bool_))


def no_bools(name: str, value, unit: str = ""):
    """``value`` unchanged, or ValueError naming ``name`` if it is a boolean or a
    (nested) list/tuple/array holding one: ``true`` is never read as 1.0."""
    if _holds_bool(value, 0):
        what = f" [{unit}]" if unit else ""
        verb = "is" if is_bool(value) else "holds"
        raise ValueError(
            f"{clip(name)}={show(value)} {verb} a boolean; give numbers{what} "
            "(true/false are not 1/0)"
        )
    return value


def _holds_bool(value, depth: int) -> bool:
    if is_bool(value):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == bool or (
            value.dtype == object and any(_holds_bool(v, depth + 1) for v in value.flat)
        )
    if isinstance(value, (list, tuple)) and depth < 64:
        return any(_holds_bool(v, depth + 1) for v in value)
    return False


def require(name: str, value, types, what: str):
    """``value`` if it is an instance of ``types``, else TypeError naming ``name``."""
    if not isinstance(value, types):
        raise TypeError(f"{name}={_repr.repr(value)} must be {what}, not {type(value).__name__}")
    return value


def array(name: str, value) -> np.ndarray:
    """``numpy.asarray(value, float)``, a ValueError naming ``name`` if it is not numeric.

    Booleans pass here (a 0/1 data series is a number series, e.g. a valve-open
    flag in ``nrmse``); parameter, timeline and study values use :func:`no_bools`."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}={_repr.repr(value)} is not numeric; give numbers (SI units)"
        ) from None
