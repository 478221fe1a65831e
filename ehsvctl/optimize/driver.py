"""Multi-start IPOPT on a spec's NLP, and the result record.

Starts: the design's ``start`` values (else the [eha] values, else the range's
middle) and then a Latin-hypercube sample of the unit box (scipy.stats.qmc,
seed 0), so ``--starts N`` is reproducible.  Each start runs IPOPT to
convergence; the best start that converged feasible is the optimum (a start
whose optimum fails the exact re-check is passed over for the next best:
:mod:`.recheck`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .problem import Problem
from .spec import OptimizeSpec
from .starts import _violation, start_points  # start_points: public here too

__all__ = ["OptimizeResult", "run_starts", "start_points", "FEAS_TOL"]

#: constraint violation (in the rows' scaled units) accepted as feasible
FEAS_TOL = 1e-6


@dataclass
class StartRun:
    """One IPOPT run: where it started and ended, and what it cost."""

    start: int
    z0: np.ndarray
    z: np.ndarray
    design: dict
    objective: float
    violation: float
    success: bool
    status: str
    iterations: int
    n_evals: int
    wall_s: float
    history: list = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return self.violation <= FEAS_TOL


@dataclass
class OptimizeResult:
    """The optimum of a spec: ``design`` (SI), ``objective`` (its value by the
    NLP's definition), ``recheck`` (the independent check), every start's run
    in ``runs``; ``success`` is true when a start converged feasible and the
    re-check holds every constraint."""

    spec: OptimizeSpec
    design: dict
    objective: float
    runs: list
    recheck: dict
    success: bool
    wall_s: float
    pareto: list | None = None
    notes: tuple = ()
    #: the NLP of the chosen optimum (its graphs; not part of the record)
    problem: Any = field(default=None, repr=False)

    @property
    def n_starts(self) -> int:
        """Starts run (a polish of a start's optimum is listed in ``runs`` beside it)."""
        return len({r.start for r in self.runs})

    @property
    def n_evals(self) -> int:
        return sum(r.n_evals for r in self.runs)

    def params(self):
        """The optimum as EHAParams (design fields of the EHA applied)."""
        eha = {d.name: self.design[d.name] for d in self.spec.design if d.side == "eha"}
        return self.spec.params.replace(**eha)

    def valve_params(self) -> dict:
        """Per valve law the valve-law overrides of the spec and the optimum."""
        vv = {d.name: self.design[d.name] for d in self.spec.design if d.side == "valve"}
        return {
            v: {**self.spec.valve_params.get(v, {}), **vv}
            for v in self.spec.valves
            if vv or v in self.spec.valve_params
        }

    def to_dict(self) -> dict[str, Any]:
        from ..io import jsonable

        rc = self.recheck
        d = dict(
            design=self.design,
            objective={n: rc["metrics"].get(n, {}).get("value") for n in self.spec.objectives},
            objective_nlp=self.objective,
            sense=list(self.spec.senses),
            constraints=rc["constraints"],
            success=self.success,
            n_evals=self.n_evals,
            n_starts=self.n_starts,
            wall_s=self.wall_s,
            valves=list(self.spec.valves),
            starts=[
                dict(
                    start=r.start,
                    design=r.design,
                    objective=r.objective,
                    violation=r.violation,
                    success=r.success,
                    status=r.status,
                    iterations=r.iterations,
                    n_evals=r.n_evals,
                    wall_s=r.wall_s,
                )
                for r in self.runs
            ],
            recheck={k: v for k, v in rc.items() if k not in ("constraints", "rows")},
            notes=list(self.notes),
        )
        if self.pareto is not None:
            d["pareto"] = self.pareto
        return jsonable(d)

    def __repr__(self):
        des = ", ".join(f"{k} {v:.4g}" for k, v in self.design.items())
        ok = "success" if self.success else "NOT successful"
        return (
            f"OptimizeResult({ok}: {des}; {self.spec.objectives[0]} {self.objective:.4g}; "
            f"{self.n_starts} starts, {self.n_evals} model evaluations, {self.wall_s:.1f} s)"
        )


#: the problem a forked worker solves (set by the parent before the fork)
_PROBLEM: dict[str, Any] = {}


def _one(k: int, z0: np.ndarray, max_iter: int, budget=None) -> StartRun:
    problem = _PROBLEM["problem"]
    f_fun = _PROBLEM["f"]
    spec = problem.spec
    t0 = time.perf_counter()
    f0 = float(f_fun(z0))
    f_scale = abs(f0) if math.isfinite(f0) and abs(f0) > 1e-12 else 1.0
    S, lbg, ubg = problem.solver(f_scale, max_iter=max_iter)
    args = dict(x0=z0, lbx=0.0, ubx=1.0, lbg=lbg, ubg=ubg)
    # in this process the budget's timer can stop IPOPT inside an integrator call
    sol = budget.call(S, **args) if budget is not None else S(**args)
    st = S.stats()
    z = np.clip(np.asarray(sol["x"], float).ravel(), 0.0, 1.0)
    g = np.asarray(sol["g"], float).ravel()
    obj = float(sol["f"]) * f_scale * problem.sign
    evals = 1 + sum(int(st.get(f"n_call_{n}", 0)) for n in ("nlp_f", "nlp_grad_f"))
    if problem.sim_in_constraints():
        evals += sum(int(st.get(f"n_call_{n}", 0)) for n in ("nlp_g", "nlp_jac_g"))
    it = st.get("iterations", {})
    hist = [
        dict(start=k, iteration=i, objective=float(o) * f_scale * problem.sign, inf_pr=float(p))
        for i, (o, p) in enumerate(zip(it.get("obj", []), it.get("inf_pr", []), strict=False))
    ]
    design = {d.name: float(d.from_unit(float(zi))) for d, zi in zip(spec.design, z, strict=True)}
    return StartRun(
        k,
        np.asarray(z0),
        z,
        design,
        obj,
        _violation(g, lbg, ubg),
        bool(st.get("success", False)),
        str(st.get("return_status", "")),
        int(st.get("iter_count", 0)),
        evals,
        time.perf_counter() - t0,
        hist,
    )


def workers_for(n_starts: int, workers: int | None = None) -> int:
    """Processes for ``n_starts`` starts: ``workers``, else one per core up to 2."""
    import os

    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    return max(1, min(int(workers), n_starts))


def run_starts(
    problem: Problem,
    starts: np.ndarray,
    budget=None,
    max_iter: int = 60,
    workers: int | None = None,
    progress: bool | None = False,
) -> list:
    """IPOPT from every start; a list of :class:`StartRun` (in start order).

    With more than one worker the starts run in forked processes that inherit
    the built problem (no pickling of CasADi graphs); where the platform has
    no ``fork``, one after the other here.
    """
    from .._progress import bar
    from ..study.local import fork_context

    f_fun, _ = problem.functions()
    _PROBLEM.update(problem=problem, f=f_fun)
    n = workers_for(len(starts), workers)
    ctx = fork_context()
    ticks = bar(range(len(starts)), "ehsvctl optimize", "start", progress)
    try:
        if n == 1 or ctx is None:
            out = []
            for k, z0 in enumerate(starts):
                if budget is not None:
                    budget.check()
                out.append(_one(k, z0, max_iter, budget))
                ticks.update(1)
            return out
        return _pool(starts, n, ctx, budget, max_iter, ticks)
    finally:
        ticks.close()


def _pool(starts, n, ctx, budget, max_iter, ticks) -> list:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
    try:
        pending = {pool.submit(_one, k, z0, max_iter) for k, z0 in enumerate(starts)}
        done: list = []
        while pending:
            ready, pending = wait(pending, return_when=FIRST_COMPLETED, timeout=0.5)
            if budget is not None:
                budget.check()
            done += [f.result() for f in ready]
            ticks.update(len(ready))
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):
            p.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return sorted(done, key=lambda r: r.start)
