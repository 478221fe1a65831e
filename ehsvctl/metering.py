"""The metering opening read off the no-load flow test: lap and edge width.

:func:`ehsvctl.characterise` runs the no-load flow test (P12 = 0, x_S swept).
With the blocked-port curve P_P(x_S) (test 1, the zero-flow pressure) and the
leakage coefficient, the no-load flow splits into the leakage C_Lk P_P and
the metering flow Q_m = o(x_S) y(P_P): the metering opening times the flow
per unit opening at the metering drop P_P.  Dividing out y (the C5LQ loss,
nearly turbulent) leaves the opening o(x_S) up to a constant, which an
overlapped valve shows as a dead band of width ``lap`` x_SS with a rounded
edge of width ``edge`` x_SS:

    o(x_S) / o(x_max) = sp(|x_S| - lap x_SS, edge x_SS) / sp(x_max - lap x_SS, edge x_SS)

with sp(u, e) = (u + sqrt(u^2 + e^2)) / 2 (the shape of C5LQ's opening, and of
HF's orifice area once its overlap ends).  ``lap`` and ``edge`` follow by
least squares over 0 <= |x_S| <= x_max; they are the two parameters C5LQ adds
to the seed's.
"""

from __future__ import annotations

import numpy as np

from .valves import _ops as op
from .valves.c5lq import rated_metering

__all__ = ["metering_opening"]


def metering_opening(xs, q_noload, p_blocked, psr, x_ss, g_pq, c_lk):
    """``(lap, edge, ratio)``: the metering's dead band and edge width over x_SS,
    and the measured opening ratio o(x_S) / o(x_max) on ``xs``.

    Parameters
    ----------
    xs, q_noload, p_blocked : ndarray
        Spool positions [m], no-load flows [m^3/s] and blocked-port pressures
        [Pa] of the characterisation tests (same grid, symmetric about 0).
    psr, x_ss, g_pq, c_lk : float
        Test supply [Pa] and the identified compact parameters (SI).
    """
    from scipy.optimize import least_squares

    xs = np.asarray(xs, dtype=float)
    pos = xs > 0
    x = xs[pos]
    # the two halves averaged (odd curves), then the leakage taken out
    q = 0.5 * (np.asarray(q_noload)[pos] - np.asarray(q_noload)[::-1][pos])
    pp = 0.5 * (np.asarray(p_blocked)[pos] - np.asarray(p_blocked)[::-1][pos])
    # the metering's opening at each point, from its flow and drop:
    # D = R_1 (o_r / o) Q_m / o + R_2 (Q_m / o)^2 solved for o (C5LQ's loss law)
    r1o, r2, _ = rated_metering(g_pq, x_ss, c_lk)
    qm = np.abs(q - c_lk * pp)
    o = np.sqrt((r1o * qm + r2 * qm * qm) / np.abs(pp))
    ratio = o / o[-1]
    x_max = x[-1]

    def shape(th):
        lap, edge = th * x_ss
        return op.smooth_ramp(x - lap, edge) / op.smooth_ramp(x_max - lap, edge)

    sol = least_squares(
        lambda th: shape(th) - ratio, [1.0, 0.25], bounds=([0.0, 0.01], [2.0, 2.0]), xtol=1e-14,
        ftol=1e-14, gtol=1e-14,
    )  # fmt: skip
    full = np.empty_like(xs)
    full[pos] = ratio
    full[~pos] = np.interp(np.abs(xs[~pos]), np.r_[0.0, x], np.r_[0.0, ratio])
    return float(sol.x[0]), float(sol.x[1]), full
