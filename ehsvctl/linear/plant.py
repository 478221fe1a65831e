"""The actuator as seen by its controller: servo command -> (x_J, v, P12).

Every feedback path of the servo controller (:mod:`ehsvctl.eha.controller`)
acts on one signal, the servo command u [A] before the current saturation:
u = kp (Com - x_J) - k_pf HP(s) P12.  :func:`actuator_plant` gives the linear
map G(s) from u to the measured signals at an operating point; the loops the
tuner and the report analyse are then compositions of G with the controller
(:mod:`ehsvctl.linear.structured`), so the plant is linearised once per
operating point whatever the controller gains.

It is taken from the EHA's open loop (input ``err``, current sat(kp err)) of
the same actuator without pressure feedback, divided by kp: the local slope
of the current saturation is included, and at a steady point the feedback's
high-pass output is zero, so the operating point is the same with or without
it.  :func:`hydraulic_mode` reads the oil-spring mode (w_h, zeta_h) off the
plant's poles, :func:`velocity_constant` the loop's K_v / kp.
"""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np

from ..eha.controller import FILTER_STATE, has_pressure_feedback
from .linearize import drop_unobservable, linearize

__all__ = ["actuator_plant", "hydraulic_mode", "velocity_constant", "proportional_twin"]

PLANT_OUTPUTS = ("x", "v", "p12")
_PRESSURE_STATES = ("p12", "p1", "p2")


def proportional_twin(eha):
    """``(eha, drop)``: the same actuator without pressure feedback, and a function
    mapping its operating points to the twin's (drops the filter state)."""
    if not has_pressure_feedback(eha.params):
        return eha, lambda op: op
    twin = type(eha)(eha.valve, params=eha.params.replace(k_pf=0.0))
    k = eha.state_names().index(FILTER_STATE)

    def drop(op):
        states = {n: v for n, v in op.states.items() if n != FILTER_STATE}
        return dataclasses.replace(op, x_scaled=np.delete(op.x_scaled, k), states=states)

    return twin, drop


def actuator_plant(eha, op, *, friction: str = "viscous", warn: bool = False) -> ct.StateSpace:
    """Linear plant from the servo command u [A] to (x [m], v [m/s], p12 [Pa]).

    Parameters
    ----------
    eha : ehsvctl.EHA
        The actuator (any valve law, rigid or compressible; its pressure
        feedback, if any, is left out: it is part of the controller).
    op : OperatingPoint
        From :func:`ehsvctl.trim` on ``eha``.
    friction : {"viscous", "regularised"}
        Dry friction at a stick point, as :func:`ehsvctl.linearize`.
    warn : bool
        Issue the linearisation warning at non-smooth points.

    Returns
    -------
    control.StateSpace
        Input ``u``, outputs ``x, v, p12``, named states scaled as
        :func:`ehsvctl.linearize`'s (the play's load side dropped); attributes
        ``flags``, ``op``, ``state_scale``.
    """
    twin, drop = proportional_twin(eha)
    op = drop(op)
    sys = linearize(
        twin, op, loop="open", outputs=list(PLANT_OUTPUTS), friction=friction, warn=warn
    )
    kp = twin.params.kp  # the open loop's input is err, its current sat(kp err)
    G = ct.ss(
        sys.A,
        sys.B[:, :1] / kp,
        sys.C,
        sys.D[:, :1] / kp,
        inputs=["u"],
        outputs=list(PLANT_OUTPUTS),
        states=sys.state_labels,
        name=f"G_{eha.valve.name}",
    )
    G.state_scale = sys.state_scale
    G = drop_unobservable(G)
    G.flags, G.op = sys.flags, op
    return G


def hydraulic_mode(G, eha=None) -> tuple[float, float]:
    """(w_h [rad/s], zeta_h) of the oil-spring mode, from the plant's poles.

    The hydraulic mode is the complex pole pair whose eigenvector, in the
    EHA's scaled states (``eha.x_scale()``: currents by i_rated, the spool by
    x_SM, pressures by 1e7 Pa, ...; default: ``G.op``'s actuator), lies most in
    the chamber-pressure states (``p12`` or ``p1``, ``p2``).  ``G``'s states are
    taken in the units of its ``state_scale`` (physical if it has none).  A
    rigid-oil plant has no pressure state and no such mode: (nan, nan).
    """
    names = list(G.state_labels)
    press = [k for k, n in enumerate(names) if n in _PRESSURE_STATES]
    if not press or G.nstates == 0:
        return math.nan, math.nan
    scale = dict(zip(eha.state_names(), eha.x_scale(), strict=True)) if eha is not None else {}
    default = {"p12": 1e7, "p1": 1e7, "p2": 1e7, "v": 0.1, "xs": 5e-4, "vs": 0.6, "i_f": 0.01}
    sc = np.array([scale.get(n, default.get(n, 1.0)) for n in names])
    sc = sc / np.asarray(getattr(G, "state_scale", np.ones(len(names))), float)
    lam, V = np.linalg.eig(np.asarray(G.A, float))
    W = np.abs(V / sc[:, None]) ** 2
    share = W[press].sum(0) / np.maximum(W.sum(0), 1e-300)
    cand = np.nonzero(lam.imag > 1e-9 * np.abs(lam))[0]
    if cand.size == 0:
        return math.nan, math.nan
    k = cand[int(np.argmax(share[cand]))]
    wh = float(abs(lam[k]))
    return wh, float(-lam[k].real / wh)


def velocity_constant(G) -> float:
    """Jack speed per unit servo command in the loop's band, v/u [m/s/A]: K_v = kp times this.

    The low-frequency plateau of v/u, read at s = j min(1, 1e-3 w_1) with w_1
    the smallest plant pole magnitude above 1 rad/s: the position integrator
    does not feed v, and near an end stop the stop's exponential tail adds a
    pole of ~1e-5 rad/s that the loop never sees.
    """
    H = G[PLANT_OUTPUTS.index("v"), 0]
    p = np.abs(np.linalg.eigvals(np.asarray(H.A, float))) if H.nstates else np.array([1e3])
    p = p[p > 1.0]
    w = min(1.0, 1e-3 * (p.min() if p.size else 1e3))
    return float(np.real(H(1j * w)))
