"""Finite laws for any finite input: an exact re-evaluation where floats overflow.

Inside the envelope a law's float64 value is returned bit for bit.  Where an
intermediate overflows (a flow of 1e300 m^3/s, a supply of 1e300 Pa) float64
arithmetic gives inf, NaN, or, worse, a finite wrong number (the HF root
formula returns 0.0 at P_SR = 1e300); so whenever numpy flags an overflow or
an invalid operation, the call is re-evaluated exactly and every element whose
float64 value is non-finite or off by more than 1e-9 is replaced by the exact
value rounded to float64, clipped to +-1.8e308:

* compact laws: rational arithmetic (``fractions.Fraction``; the law's
  ``_ops`` calls work on it), exact and portable;
* HF (square roots, exponentials): ``numpy.longdouble``, exponent range to
  1e4932 on x86-64; where long double is double (MSVC, Apple ARM) its
  overflows are clipped instead (documented in docs/valves.md).

A call that flags nothing costs two ``np.errstate`` switches (~5 us).
"""

from __future__ import annotations

import copy
from fractions import Fraction
from types import SimpleNamespace

import numpy as np

__all__ = ["finite", "exact_rational", "extended"]

REALMAX = float(np.finfo(float).max)


def _round(v) -> float:
    try:
        return float(v)
    except OverflowError:
        return REALMAX if v > 0 else -REALMAX


def exact_rational(law, xs, q, psr) -> np.ndarray:
    """``law.law`` in exact rational arithmetic, element by element, rounded."""
    shadow = copy.copy(law)
    shadow.params = SimpleNamespace(
        **{k: Fraction(v) for k, v in law.params.to_dict().items() if isinstance(v, float)}
    )
    out = np.empty(xs.shape)
    for i in np.ndindex(xs.shape):
        out[i] = _round(shadow.law(Fraction(xs[i]), Fraction(q[i]), Fraction(psr[i])))
    return out


def extended(fn, xs, q, psr) -> np.ndarray:
    """``fn`` in long double, rounded and clipped to the float64 range."""
    L = np.longdouble
    with np.errstate(all="ignore"):
        y = np.asarray(fn(xs.astype(L), q.astype(L), psr.astype(L)))
    y = np.clip(np.nan_to_num(y, nan=0.0), -REALMAX, REALMAX)
    return y.astype(float)


def finite(fn, exact, xs, q, psr) -> np.ndarray:
    """``fn(xs, q, psr)`` (float64), corrected by ``exact(xs, q, psr)`` where it overflowed."""
    flagged = []
    with np.errstate(over="call", invalid="call"):
        old = np.seterrcall(lambda err, flag: flagged.append(err))
        try:
            y = np.asarray(fn(xs, q, psr), dtype=float)
        finally:
            np.seterrcall(old)
    if not flagged and np.all(np.isfinite(y)):
        return y
    y = np.array(y, dtype=float)
    ref = exact(xs, q, psr)
    with np.errstate(all="ignore"):
        off = ~np.isfinite(y) | (np.abs(y - ref) > 1e-9 * np.abs(ref))
    y[off] = ref[off]
    return y
