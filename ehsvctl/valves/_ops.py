"""Backend-neutral elementary operations.

A valve law is written once with these functions; they dispatch to numpy for
arrays and scalars and to CasADi for SX/MX/DM symbols, so the same lines give
both the vectorised evaluation and the symbolic graph.
"""
from __future__ import annotations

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
    return ca.sqrt(a) if is_symbolic(a) else np.sqrt(a)


def tanh(a):
    return ca.tanh(a) if is_symbolic(a) else np.tanh(a)


def sat(v, limit):
    """sat(v, L) = min(max(v, -L), L)."""
    return fmin(fmax(v, -limit), limit)


def softplus(u, eps):
    """Smooth max(u, 0): 0.5 (u + sqrt(u^2 + eps^2)); exact for |u| >> eps."""
    return 0.5 * (u + sqrt(u * u + eps * eps))
