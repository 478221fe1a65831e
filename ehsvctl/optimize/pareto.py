"""Two objectives: a Pareto front by the epsilon-constraint method.

1. Each objective alone (multi-start) gives the front's two ends, f1* and f2*.
2. Between f2 at f1's optimum and f2*, ``pareto_points`` levels eps_j (the last
   f2* itself, so that end is f1's best at f2's optimum); at each,
   minimise (or maximise) f1 subject to f2 <= eps_j (>= for a "max" f2), IPOPT
   warm-started from the previous level's design and from f2's end.
3. Every point is re-checked (:mod:`.recheck`); the front keeps the points
   the others do not dominate (NLP values), in order of eps.

The optimum reported (``optimum.toml``) is the front's end at f1's optimum;
the whole front is ``pareto.csv``.
"""

from __future__ import annotations

import numpy as np

from .driver import OptimizeResult

__all__ = ["pareto"]


def _dominated(a, b, senses) -> bool:
    """``a`` dominated by ``b`` (no worse in both, better in one)."""
    s = np.array([1.0 if x == "min" else -1.0 for x in senses])
    fa, fb = s * np.asarray(a), s * np.asarray(b)
    return bool(np.all(fb <= fa) and np.any(fb < fa))


def pareto(spec, budget, workers=None, progress=False) -> OptimizeResult:
    """The front of ``spec``'s two objectives (see the module docstring)."""
    from .problem import Problem
    from .recheck import recheck
    from .single import solve_one

    end1 = solve_one(spec, budget, k=0, workers=workers, progress=progress)
    plants = getattr(end1.problem, "_loops", None)
    end2 = solve_one(spec, budget, k=1, workers=workers, plants=plants, progress=progress)
    p1 = Problem(spec, 0, None, plants)
    f1_fun = p1.functions()[0]
    f2_fun = Problem(spec, 1, None, plants).functions()[0]
    z1 = next(r.z for r in end1.runs if r.design == end1.design)
    z2 = next(r.z for r in end2.runs if r.design == end2.design)
    a, b = float(f2_fun(z1)), float(f2_fun(z2))
    # the last level is f2's optimum itself: f1 at the best f2 (lexicographic), not
    # whatever f1 the f2-alone optimum happened to leave
    levels = np.linspace(a, b, spec.pareto_points)[1:]
    levels[-1] = b + 1e-9 * max(abs(b), 1e-300) * (1.0 if spec.senses[1] == "min" else -1.0)
    points = [(float(f1_fun(z1)), a, end1, z1)]
    z_prev = z1
    for eps in levels:
        res = solve_one(
            spec,
            budget,
            k=0,
            eps=float(eps),
            plants=plants,
            starts=np.array([z_prev, z2]),
            workers=workers,
        )
        z = next(r.z for r in res.runs if r.design == res.design)
        points.append((float(f1_fun(z)), float(f2_fun(z)), res, z))
        z_prev = z
    rows = []
    for f1, f2, res, _z in points:
        rc = res.recheck or recheck(spec, res.params(), res.valve_params())
        rows.append(
            dict(
                **{f"design.{k}": v for k, v in res.design.items()},
                **{spec.objectives[0]: f1, spec.objectives[1]: f2},
                **{f"recheck.{n}": m["value"] for n, m in rc["metrics"].items()},
                feasible=bool(res.success),
                passed=bool(rc["passed"]),
            )
        )
    objs = [(r[spec.objectives[0]], r[spec.objectives[1]]) for r in rows]
    for i, r in enumerate(rows):
        r["dominated"] = any(
            _dominated(objs[i], objs[j], spec.senses)
            for j in range(len(rows))
            if j != i and rows[j]["feasible"]
        )
    runs = [r for _f1, _f2, res, _z in points for r in res.runs]
    out = OptimizeResult(
        spec,
        end1.design,
        end1.objective,
        runs,
        end1.recheck,
        end1.success,
        0.0,
        pareto=rows,
        notes=end1.notes,
    )
    return out
