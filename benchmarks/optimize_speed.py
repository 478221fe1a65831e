"""Gradient-based optimisation with exact sensitivities against derivative-free search
(issue 29 target: >= 10x less wall time to the same optimum).  Prints one JSON
object.  Not a test.

The same NLP for every method: the spec's objective and its smooth constraint
rows, as the CasADi Functions ehsvctl builds (:class:`ehsvctl.optimize.problem.Problem`),
on the unit box of the design:

* ``ipopt``: ehsvctl's solver (IPOPT, exact gradients through CVODES and the
  linearisation, limited-memory Hessian) from the same first start, one process;
* ``differential_evolution`` (SciPy, seed 0, its defaults: popsize 15, tol 0.01,
  polish), the constraints as a ``NonlinearConstraint`` of the same rows;
* ``nelder_mead`` (SciPy, bounds, the same first start), the constraints as a
  quadratic penalty (weight 1e4 on the scaled rows), xatol 1e-4, fatol 1e-6,
  at most 3000 evaluations.

Where the design is free in the controller alone, ``ipopt_polished`` also times
IPOPT followed by ehsvctl's polish on the true margins
(:mod:`ehsvctl.optimize.polish`): the optimum of the true-margin problem, not of
the disc NLP the three methods share, so it is not in the ratios.

Each is timed in the same run, one after the other, in wall time and in CPU
time of the process (what the work costs when other jobs share the cores).  ``evals`` counts model
evaluations (objective and constraint calls; an IPOPT gradient call is one
simulation with its sensitivities); ``same_optimum`` compares objectives to
1e-3 relative and the constraint violation to 1e-4.  Wall times on a shared
machine depend on its load (``load_average``).

    python benchmarks/optimize_speed.py [--problems gains_c5,sizing]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

import numpy as np

from ehsvctl.optimize import load_spec
from ehsvctl.optimize.driver import _violation, run_starts, start_points
from ehsvctl.optimize.problem import Problem

STUDIES = Path(__file__).resolve().parents[1] / "studies"
PROBLEMS = {"gains_c5": "optimize_gains_c5.toml", "sizing": "optimize_sizing.toml"}
TARGET_RATIO = 10.0
PENALTY = 1e4


def _cpu() -> float:
    """CPU seconds of this process and its finished children (user + system)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _timed(fn):
    t0, c0 = time.perf_counter(), _cpu()
    out = fn()
    out.update(wall_s=time.perf_counter() - t0, cpu_s=_cpu() - c0)
    return out


class Counted:
    """A CasADi Function of z as a float-valued callable, counting its calls."""

    def __init__(self, fn, scale=1.0):
        self.fn, self.scale, self.n = fn, scale, 0

    def __call__(self, z):
        self.n += 1
        return np.asarray(self.fn(np.asarray(z, float)), float).ravel() * self.scale


def _ipopt(problem, z0, polished=False):
    run = run_starts(problem, np.array([z0]), workers=1)[0]
    out = dict(objective=run.objective, z=run.z.tolist(), evals=run.n_evals)
    out["violation"] = run.violation
    if polished:  # and then the polish on the true margins (not the NLP's optimum)
        from ehsvctl.optimize.polish import polish

        p = polish(problem, run)
        if p is not None:
            out.update(objective=p.objective, z=p.z.tolist(), evals=run.n_evals + p.n_evals)
        out["polished"] = p is not None
    return out


def _de(problem, sign, f, g, lbg, ubg, n):
    from scipy.optimize import Bounds, NonlinearConstraint, differential_evolution

    cons = [NonlinearConstraint(g, lbg, ubg)] if lbg.size else []
    r = differential_evolution(
        lambda z: sign * f(z)[0], Bounds(np.zeros(n), np.ones(n)), constraints=cons, seed=0
    )
    return dict(
        objective=float(f(r.x)[0]),
        z=r.x.tolist(),
        evals=f.n + g.n - 1,
        violation=_violation(g(r.x), lbg, ubg),
        message=str(r.message),
    )


def _nm(problem, sign, f, g, lbg, ubg, n, z0):
    from scipy.optimize import minimize

    def pen(z):
        v = np.maximum(np.maximum(lbg - g(z), g(z) - ubg), 0.0) if lbg.size else 0.0
        return sign * f(z)[0] / abs(f0) + PENALTY * float(np.sum(np.square(v)))

    f0 = f(z0)[0] or 1.0
    r = minimize(
        pen,
        z0,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * n,
        options=dict(xatol=1e-4, fatol=1e-6, maxfev=3000),
    )
    return dict(
        objective=float(f(r.x)[0]),
        z=r.x.tolist(),
        evals=f.n + g.n - 2,
        violation=_violation(g(r.x), lbg, ubg),
        message=str(r.message),
    )


def bench(name):
    spec = load_spec(STUDIES / PROBLEMS[name])
    problem = Problem(spec)
    z0 = start_points(spec, 1)[0]
    f_fun, g_fun = problem.functions()
    _, lbg, ubg = problem.nlp()
    n = len(spec.design)
    out = dict(problem=name, spec=PROBLEMS[name], free=list(spec.free))
    out["ipopt"] = _timed(lambda: _ipopt(problem, z0))
    from ehsvctl.optimize.polish import can_polish

    if can_polish(problem):  # informative: the true-margin optimum, no DE/NM counterpart
        out["ipopt_polished"] = _timed(lambda: _ipopt(problem, z0, polished=True))
    f, g = Counted(f_fun), Counted(g_fun)
    out["differential_evolution"] = _timed(lambda: _de(problem, problem.sign, f, g, lbg, ubg, n))
    f, g = Counted(f_fun), Counted(g_fun)
    out["nelder_mead"] = _timed(lambda: _nm(problem, problem.sign, f, g, lbg, ubg, n, z0))
    ref = out["ipopt"]["objective"]
    for k in ("differential_evolution", "nelder_mead"):
        r = out[k]
        r["same_optimum"] = bool(
            abs(r["objective"] - ref) <= 1e-3 * abs(ref) and r["violation"] <= 1e-4
        )
        r["objective_rel_diff"] = (r["objective"] - ref) / abs(ref)
        r["wall_ratio"] = r["wall_s"] / out["ipopt"]["wall_s"]
        r["cpu_ratio"] = r["cpu_s"] / out["ipopt"]["cpu_s"]
        r["evals_ratio"] = r["evals"] / out["ipopt"]["evals"]
    out["meets_target"] = bool(
        min(out[k]["wall_ratio"] for k in ("differential_evolution", "nelder_mead"))
        >= TARGET_RATIO
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    args = ap.parse_args(argv)
    names = [s for s in args.problems.split(",") if s]
    bad = [s for s in names if s not in PROBLEMS]
    if bad:
        raise SystemExit(f"--problems: unknown {', '.join(bad)}; allowed: {', '.join(PROBLEMS)}")
    res = dict(
        target_wall_ratio=TARGET_RATIO,
        load_average=list(os.getloadavg()),
        cpus=os.cpu_count(),
        results=[bench(s) for s in names],
    )
    res["load_average_after"] = list(os.getloadavg())
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
