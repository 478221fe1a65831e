"""Backend-neutral elementary operations.

A valve law is written once with these functions; they dispatch to numpy for
arrays and scalars and to CasADi for SX/MX/DM symbols, so the same lines give
both the vectorised evaluation and the symbolic graph.
"""

from __future__ import annotations

import decimal
from fractions import Fraction

import casadi as ca
import numpy as np

_SYM = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*args) -> bool:
    return any(isinstance(a, _SYM) for a in args)


def fmax(a, b):
    return ca.fmax(a, b) if is_symbolic(a, b) else np.maximum(a, b)


def fmin(a, b):
    return ca.fmin(a, b) if is_symbolic(a, b) else np.minimum(a, b)


def fabs(a):
    return ca.fabs(a) if is_symbolic(a) else np.abs(a)


def sqrt(a):
    if is_symbolic(a):
        return ca.sqrt(a)
    if isinstance(a, Fraction):
        return _fraction_sqrt(a)
    return np.sqrt(a)


def _fraction_sqrt(a: Fraction) -> Fraction:
    """Square root of a rational to 60 digits (the exact re-evaluation of
    :mod:`ehsvctl.valves._extreme`; float64 keeps 16 of them)."""
    with decimal.localcontext() as ctx:
        ctx.prec, ctx.Emax, ctx.Emin = 60, 10**6, -(10**6)
        root = (decimal.Decimal(a.numerator) / decimal.Decimal(a.denominator)).sqrt()
    return Fraction(root)


def tanh(a):
    return ca.tanh(a) if is_symbolic(a) else np.tanh(a)


def sat(v, limit):
    """sat(v, L) = min(max(v, -L), L)."""
    return fmin(fmax(v, -limit), limit)


def exp(a):
    return ca.exp(a) if is_symbolic(a) else np.exp(a)


def log1p(a):
    return ca.log1p(a) if is_symbolic(a) else np.log1p(a)


def smooth_ramp(u, eps):
    """Algebraic smooth max(u, 0): 0.5 (u + sqrt(u^2 + eps^2)).

    Within eps^2 / (4 |u|) of max(u, 0); used where a length must stay
    positive with a physical scale (HF openings, scale ~ the clearance).
    """
    return (u + sqrt(u * u + eps * eps)) / 2  # (not * 0.5: stays exact for Fractions)


def corner(u, w):
    """w log(1 + exp(-|u|/w)): the rounding a corner adds (0 far from it)."""
    return w * log1p(exp(-fabs(u) / w))


def softplus(u, w):
    """Smooth max(u, 0) with corner width ``w``, exponentially exact:
    max(u, 0) + w log(1 + exp(-|u|/w)), finite for any u; AD slope 1/2 at 0."""
    return fmax(u, 0.0) + corner(u, w)
