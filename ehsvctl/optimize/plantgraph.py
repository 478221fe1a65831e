"""The envelope's plants for the NLP: fixed, or functions of the design.

A design free in the controller gains alone (kp, k_pf, w_pf) leaves the plant
G from the servo command to (x_J, P12) unchanged (:mod:`ehsvctl.linear.plant`):
every envelope point is trimmed and linearised once, at the start design, with
the tune's public helpers (:func:`~ehsvctl.linear.envelope.build_points`), and
the loops are exact algebra on its frequency responses.  The steady state of
a loaded point moves with kp only by the steady error (micrometres), so the
re-check, which trims at the optimum, sees the same plants to that shift.
"""

from __future__ import annotations

import numpy as np

from .spec import required_frequencies

__all__ = ["fixed_plants", "plant_responses", "required_frequencies"]


def fixed_plants(spec, params=None):
    """``(points, LoopSet)`` of the spec's envelope at ``params`` (default: the start);
    the grid is the tuner's plus the bandwidth bounds."""
    from ..linear.envelope import build_points
    from ..linear.structured import LoopSet, default_grid

    params = params or spec.params
    plant = "compressible" if params.compressible else "rigid"
    pts = build_points(
        params, spec.the_envelope(), plant, friction="viscous", valve_params=spec.valve_params
    )
    plants = [p.G for p in pts]
    omega = np.union1d(default_grid(plants), required_frequencies(spec))
    return pts, LoopSet(plants, omega)


def plant_responses(problem, given=None):
    """``(Hx, Hp, omega)``: the envelope plants' responses for ``problem``'s design."""
    from .catalog import CONTROLLER

    spec = problem.spec
    if set(spec.free) <= set(CONTROLLER):
        if given is None:
            p = spec.params.replace(
                **{d.name: d.start for d in spec.design if d.start is not None}
            )
            given = fixed_plants(spec, p)
        problem._loops = given
        _pts, ls = given
        return np.asarray(ls.Hx), np.asarray(ls.Hp), np.asarray(ls.omega)
    from .plantdesign import parametric_responses

    return parametric_responses(problem)
