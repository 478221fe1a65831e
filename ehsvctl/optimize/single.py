"""One objective: IPOPT from every start, the feasible ends ranked, the best whose
exact re-check holds is the optimum (used by :func:`.api.optimize` and for
each point of a Pareto front, :mod:`.pareto`)."""

from __future__ import annotations

import time

from .driver import OptimizeResult, run_starts
from .polish import can_polish, polish
from .problem import Problem
from .starts import start_points

__all__ = ["solve_one", "MAX_RECHECKS"]

#: feasible starts re-checked at most, best first, before giving up on them
MAX_RECHECKS = 3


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
    best, rc = order[0], None
    notes: list[str] = []
    polishing = can_polish(problem)
    for r in order[:MAX_RECHECKS]:
        if not r.feasible:
            break
        if polishing:  # the best feasible end only; its re-check first where the polish holds
            polishing = False
            p, rc = _polished(spec, problem, r, notes)
            if rc is not None:
                runs.append(p)
                best = p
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


def _polished(spec, problem, run, notes):
    """``(polished run, its re-check)`` of ``run`` on the true margins (:mod:`.polish`)
    where it improves the objective and the re-check holds there; else ``(None, None)``."""
    from .recheck import recheck

    p = polish(problem, run)
    if p is None or problem.sign * p.objective >= problem.sign * run.objective:
        notes.append("the polish on the true margins did not improve the disc's optimum")
        return None, None
    res = OptimizeResult(spec, p.design, p.objective, [p], {}, False, 0.0)
    rc = recheck(spec, res.params(), res.valve_params())
    if not rc["passed"]:
        notes.append(f"the polished optimum fails the re-check ({_why(rc)}); the disc's kept")
        return None, None
    return p, rc
