"""True margins of a loop from its exact frequency response, crossing by crossing.

python-control's ``stability_margins`` finds crossings through polynomial
roots of the transfer function; on the EHA's loops (states spanning 1e-5 m to
1e7 Pa) it can return no crossing at all.  Here the loop's response is the
exact state-space evaluation (:func:`~ehsvctl.linear.analysis.modal_response`),
every crossing is bracketed on a dense log grid (plus points across each lightly
damped mode, :func:`~ehsvctl.linear.structured.default_grid`) and refined by
brentq: gain crossings |L| = 1 give PM = 180 - |angle L| (either way, as the
tuner reads it), phase crossings Im L = 0 with Re L < 0 give
GM = |20 log10 |Re L|| (gain increase or decrease).  No crossing: inf.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..linear.analysis import modal_response
from ..linear.structured import default_grid

__all__ = ["true_margins", "grid_for"]


def grid_for(plants, n=1200):
    """Dense frequency grid [rad/s] for ``plants`` (1e-2 .. 1e5, modes resolved)."""
    return default_grid(plants, n=n, lo=1e-2, hi=1e5)


def true_margins(L, omega) -> tuple[float, float]:
    """(GM [dB], PM [deg]) of the SISO loop ``L`` (control.StateSpace)."""
    if L.nstates == 0:
        return math.inf, math.inf
    H = modal_response(L)
    w = np.asarray(omega, float)
    h = H(1j * w)
    lw = np.log(w)

    def at(x):
        return complex(H(np.array([1j * math.exp(x)]))[0])

    pm = math.inf
    lm = np.log(np.maximum(np.abs(h), 1e-300))
    for k in np.flatnonzero(lm[:-1] * lm[1:] <= 0.0):
        if lm[k] == lm[k + 1]:
            continue
        x = brentq(lambda x: math.log(max(abs(at(x)), 1e-300)), lw[k], lw[k + 1], xtol=1e-12)
        pm = min(pm, 180.0 - abs(math.degrees(np.angle(at(x)))))
    gm = math.inf
    im = h.imag
    for k in np.flatnonzero(im[:-1] * im[1:] <= 0.0):
        if im[k] == im[k + 1] or h.real[k] + h.real[k + 1] >= 0.0:
            continue
        x = brentq(lambda x: at(x).imag, lw[k], lw[k + 1], xtol=1e-12)
        re = at(x).real
        if re < 0.0:
            gm = min(gm, abs(20.0 * math.log10(-re)))
    return gm, pm
