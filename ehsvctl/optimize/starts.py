"""Starting points of the multi-start: the given design, then a Latin hypercube of
the unit box screened on the constraints (no simulation unless one needs it)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .problem import Problem
    from .spec import OptimizeSpec

__all__ = ["start_points"]


def start_points(spec: OptimizeSpec, n: int, problem: Problem | None = None) -> np.ndarray:
    """``n`` starts in the unit box: the given design first, then points of a
    Latin hypercube (scipy.stats.qmc, seed 0) of 16 n points.

    With ``problem``, the sample is screened on the constraints alone (no
    simulation unless a constraint needs one): the points that hold them come
    first, in sample order, then the least violating, so no start is spent
    finding the feasible set.
    """
    from scipy.stats import qmc

    first = []
    for d in spec.design:
        v = d.start
        if v is None:
            v = getattr(spec.params, d.name, None) if d.side == "eha" else None
        u = d.to_unit(float(v)) if v is not None and d.lo <= float(v) <= d.hi else 0.5
        first.append(u)
    if n == 1:
        return np.array([first])
    # off the bounds: IPOPT keeps its iterates interior anyway
    lhs = 0.05 + 0.9 * qmc.LatinHypercube(d=len(spec.design), seed=0).random(16 * n)
    if problem is not None and not problem.sim_in_constraints():
        _, g_fun = problem.functions()
        _, lbg, ubg = problem.nlp()
        viol = np.array([_violation(g_fun(z), lbg, ubg) for z in lhs])
        lhs = lhs[np.argsort(viol, kind="stable")]
    return np.vstack([first, lhs[: n - 1]])


def _violation(g, lbg, ubg) -> float:
    g = np.asarray(g, float).ravel()
    if g.size == 0:
        return 0.0
    v = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
    return float(np.max(v)) if np.all(np.isfinite(g)) else math.inf
