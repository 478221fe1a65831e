"""The controller-only optimum polished on the true margins.

The NLP holds GM/PM through the exclusion disc (:mod:`.margins`), a
*sufficient* condition: the disc is larger than the set the margins exclude
(the real segment [-1/a, -a] and the unit-circle arc within phi of -180 deg),
so the disc's optimum keeps more margin than asked (e.g. 7.2 dB where 6 dB
is asked) and gives away tracking.  Where the design is free in the
controller alone the envelope's plants are fixed state-space models, and the
true margins (:func:`.truth.true_margins`, crossing by crossing) are smooth
in the gains between changes of the worst crossing.  From the disc's optimum
SciPy's SLSQP minimises the same objective (its exact CasADi gradient) under
the true GM/PM of every loop of the points near binding (relative margin within
``NEAR`` of the least at the start; finite differences of the gains) and the
NLP's other rows.  The polished design replaces the disc's only when the
exact re-check (:mod:`.recheck`) holds at it and its objective is better.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .catalog import CONTROLLER
from .driver import FEAS_TOL, StartRun
from .truth import grid_for, true_margins

__all__ = ["polish", "can_polish"]

#: finite stand-in [dB, deg] for a loop with no crossing (SLSQP needs numbers)
NO_CROSSING = 90.0
MARGIN_ROW = "gm_db,pm_deg"
#: relative margin SLSQP is asked to keep above each bound: it ends on an active
#: bound only to its tolerance (measured 4e-8 relative under it at ftol 1e-6), and
#: the polished design is kept only where every true margin is >= its bound
#: (1e-5 of 6 dB is 6e-5 dB)
BACKOFF = 1e-5
#: points held by SLSQP: relative margin within this of the least at the start
NEAR = 0.25


def can_polish(problem) -> bool:
    """Whether ``problem`` holds GM/PM on fixed plants (a controller-only design)."""
    spec = problem.spec
    return (
        set(spec.free) <= set(CONTROLLER)
        and problem._loops is not None
        and any(r.name == MARGIN_ROW for r in problem.rows)
    )


def _margin_fn(problem, pts):
    """z -> per point of ``pts`` and bound: (true margin - bound) / bound - BACKOFF,
    worst over the loops."""
    from ..linear.structured import Controller

    spec = problem.spec
    omega = grid_for([p.G for p in problem._loops[0]])
    lo = {b.metric: float(b.lo) for b in spec.constraints if b.metric in ("gm_db", "pm_deg")}

    def gains(z):
        vals = {d.name: float(d.from_unit(float(u))) for d, u in zip(spec.design, z, strict=True)}
        return {n: vals.get(n, float(getattr(spec.params, n))) for n in CONTROLLER}

    def fn(z):
        ctrl = Controller(**gains(z))
        out = []
        for p in pts:
            loops = [ctrl.position_loop(p.G), ctrl.input_loop(p.G)]
            if ctrl.k_pf:
                loops.append(ctrl.pressure_loop(p.G))
            gm, pm = np.array([true_margins(L, omega) for L in loops]).T
            worst = dict(gm_db=min(gm.min(), NO_CROSSING), pm_deg=min(pm.min(), NO_CROSSING))
            out += [(worst[n] - b) / b - BACKOFF for n, b in lo.items()]
        return np.array(out)

    return fn


def _near_points(problem, z):
    """The envelope points whose true margins at ``z`` are within NEAR (relative)
    of the least: the ones a local move can make binding (the re-check holds
    every point at the polished design)."""
    pts = problem._loops[0]
    m = _margin_fn(problem, pts)(z).reshape(len(pts), -1).min(axis=1)
    return [p for p, v in zip(pts, m, strict=True) if v <= m.min() + NEAR]


def polish(problem, run: StartRun, max_iter: int = 40) -> StartRun | None:
    """SLSQP from ``run``'s optimum on the true margins; a :class:`StartRun`
    (``status`` names SLSQP's end), or None where it did not end feasible."""
    from scipy.optimize import minimize

    spec = problem.spec
    t0 = time.perf_counter()
    f_fun, g_fun = problem.functions()
    # SLSQP's line search asks for values alone (a plain simulation each); the
    # gradient (a simulation with sensitivities) only at the points it accepts
    both = ca.Function(
        "f_df", [problem.z], [problem.objective, ca.gradient(problem.objective, problem.z)]
    )
    f0 = float(f_fun(run.z))
    scale = problem.sign / (abs(f0) if abs(f0) > 1e-12 else 1.0)
    n_evals = [0, 0]  # plain simulations, simulations with sensitivities

    def value(z):
        n_evals[0] += 1
        return scale * float(f_fun(z))

    def gradient(z):
        n_evals[1] += 1
        return scale * np.asarray(both(z)[1], float).ravel()

    keep, lbg, ubg, k = [], [], [], 0
    for r in problem.rows:
        n = r.expr.numel()
        if r.name != MARGIN_ROW:
            keep += list(range(k, k + n))
            lbg += [r.lo] * n
            ubg += [r.hi] * n
        k += n
    lb, ub = np.array(lbg), np.array(ubg)

    cons = [dict(type="ineq", fun=_margin_fn(problem, _near_points(problem, run.z)))]
    if keep:

        def rows(z):
            g = np.asarray(g_fun(z), float).ravel()[keep]
            return np.concatenate(
                [
                    g[np.isfinite(lb)] - lb[np.isfinite(lb)],
                    ub[np.isfinite(ub)] - g[np.isfinite(ub)],
                ]
            )

        cons.append(dict(type="ineq", fun=rows))
    sol = minimize(
        value,
        run.z,
        jac=gradient,
        bounds=[(0.0, 1.0)] * run.z.size,
        constraints=cons,
        method="SLSQP",
        options={"maxiter": max_iter, "ftol": 1e-6},
    )
    z = np.clip(np.asarray(sol.x, float), 0.0, 1.0)
    # every true margin >= its bound (not only to the back-off); the other rows to FEAS_TOL
    m = cons[0]["fun"](z) + BACKOFF
    rows_viol = float(np.max(-cons[1]["fun"](z), initial=0.0)) if len(cons) > 1 else 0.0
    if not (np.all(np.isfinite(m)) and m.min() >= 0.0 and 0.0 <= rows_viol <= FEAS_TOL):
        return None
    viol = max(rows_viol, 0.0)
    design = {d.name: float(d.from_unit(float(zi))) for d, zi in zip(spec.design, z, strict=True)}
    return StartRun(
        run.start,
        run.z,
        z,
        design,
        float(f_fun(z)),
        viol,
        bool(sol.success),
        f"polished on the true margins (SLSQP: {sol.message})",
        int(sol.nit),
        n_evals[0] + n_evals[1],
        time.perf_counter() - t0,
    )
