"""``optimize(spec)``: the multi-start NLP, the pick, the re-check (and a front).

One objective: IPOPT from every start (:mod:`.driver`); the feasible ends are
ranked by objective and the best whose exact re-check (:mod:`.recheck`)
holds is the optimum.  Two objectives: :mod:`.pareto`.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import guard
from .driver import OptimizeResult, run_starts, start_points
from .problem import Problem
from .spec import OptimizeSpec, load_spec

__all__ = ["optimize", "solve_one", "MAX_RECHECKS"]

#: feasible starts re-checked at most, best first, before giving up on them
MAX_RECHECKS = 3


def _as_spec(spec) -> OptimizeSpec:
    if isinstance(spec, OptimizeSpec):
        return spec
    if isinstance(spec, (str, Path)):
        return load_spec(spec)
    raise TypeError(f"spec={spec!r} must be an OptimizeSpec or a TOML path")


def optimize(
    spec: OptimizeSpec | str | Path,
    *,
    starts: int | None = None,
    max_wall_time: float | None = None,
    workers: int | None = None,
    progress: bool | None = False,
) -> OptimizeResult:
    """Solve an optimisation spec.

    Parameters
    ----------
    spec : OptimizeSpec or path
        The problem (:func:`~ehsvctl.optimize.spec.load_spec` for the TOML).
    starts : int, optional
        Multi-start count (default: the spec's ``starts``).
    max_wall_time : float, optional
        Wall-clock budget [s] (:mod:`ehsvctl.guard`); past it BudgetExceeded.
    workers : int, optional
        Processes running the starts (default: one per core, at most 2).
    progress : bool or None
        A bar of the finished starts on stderr (None: only on a terminal).

    Returns
    -------
    OptimizeResult
        ``design``, ``objective``, ``recheck`` (the independent check),
        ``runs`` (every start), ``pareto`` (two objectives), ``success``.
    """
    spec = _as_spec(spec)
    if starts is not None:
        spec = spec.with_starts(starts)
    t0 = time.perf_counter()
    with guard.budget("optimize", ",".join(spec.valves), max_wall_time) as b:
        if len(spec.objectives) == 2:
            from .pareto import pareto

            res = pareto(spec, b, workers, progress)
        else:
            res = solve_one(spec, b, workers=workers, progress=progress)
    res.wall_s = time.perf_counter() - t0
    return res


def solve_one(
    spec, budget, k=0, eps=None, plants=None, starts=None, workers=None, progress=False
) -> OptimizeResult:
    """The single-objective optimum (objective ``k``; other objective <= ``eps``)."""
    from .recheck import recheck

    t0 = time.perf_counter()
    problem = Problem(spec, k, eps, plants)
    z0 = start_points(spec, spec.starts, problem) if starts is None else starts
    runs = run_starts(problem, z0, budget, workers=workers, progress=progress)
    order = sorted(runs, key=lambda r: (not r.feasible, problem.sign * r.objective))
    best, rc, notes = order[0], None, []
    for r in order[:MAX_RECHECKS]:
        if not r.feasible:
            break
        res = OptimizeResult(spec, r.design, r.objective, runs, {}, False, 0.0)
        rc = recheck(spec, res.params(), res.valve_params())
        if rc["passed"]:
            best = r
            break
        notes.append(
            f"start {r.start}: feasible in the NLP but the re-check fails ({_why(rc)}); next start"
        )
    if rc is None or not rc["passed"]:
        best = order[0]
        res = OptimizeResult(spec, best.design, best.objective, runs, {}, False, 0.0)
        rc = recheck(spec, res.params(), res.valve_params())
        if not best.feasible:
            notes.append(f"no start converged feasible (best violation {best.violation:.3g})")
    out = OptimizeResult(
        spec,
        best.design,
        best.objective,
        runs,
        rc,
        bool(best.feasible and rc["passed"]),
        time.perf_counter() - t0,
        notes=tuple(notes),
    )
    out.problem = problem
    return out


def _why(rc) -> str:
    bad = [f"{n} {c['value']:.4g}" for n, c in rc["constraints"].items() if not c["held"]]
    if rc.get("envelope") and not rc["envelope"]["stable"]:
        bad.append("an unstable envelope point")
    if any(s["invalid"] for s in rc.get("sims", {}).values()):
        bad.append("an implausible simulation")
    return ", ".join(bad) or "?"
