"""``optimize(spec)``: the multi-start NLP, the pick, the re-check (and a front).

One objective: IPOPT from every start (:mod:`.driver`); the feasible ends are
ranked by objective and the best whose exact re-check (:mod:`.recheck`)
holds is the optimum.  Two objectives: :mod:`.pareto`.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import guard
from .driver import OptimizeResult
from .single import MAX_RECHECKS, solve_one  # re-exported: public here too
from .spec import OptimizeSpec, load_spec

__all__ = ["optimize", "solve_one", "MAX_RECHECKS"]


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
