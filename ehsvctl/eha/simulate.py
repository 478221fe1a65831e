"""Simulator: a scenario through CasADi's CVODES/IDAS or Rosenbrock integrator.

:func:`simulate` checks the options, runs the cached segment runner
(:mod:`.runner`: the scenario cut at its switch times into segments of
constant inputs, each a fresh solver start, integrators built once per
(model, parameters, grid, options) and cached) and assembles the
:class:`~ehsvctl.eha.results.SimResult`; ``solver="fast"`` tries Rosenbrock
first and falls back to CVODES/IDAS.
"""

from __future__ import annotations

import time

import numpy as np

from .. import guard, plausibility
from .._args import array, require
from .._params import finite_number
from ..errors import BudgetExceeded, SimulationError
from . import integrators as ig
from .results import SimResult

# the plan and runner live in .runner; re-exported for existing importers
from .runner import (  # noqa: F401
    _NAMES,
    _failure,
    _first_unfilled,
    _grid,
    _outputs,
    _Plan,
    _plan,
    _ramp,
    _Runner,
    _runner,
)

__all__ = ["simulate", "SimulationError", "BudgetExceeded", "DEFAULT_OPTIONS", "clear_cache"]

#: Integrator defaults (tolerances apply to the scaled, O(1) states).
DEFAULT_OPTIONS = dict(rtol=1e-5, atol=1e-7, max_num_steps=20000, jit=False, solver="auto")


def clear_cache() -> None:
    """Drop every cached integrator and plan (e.g. to time a cold build)."""
    ig.clear()
    _plan.cache_clear()


def simulate(
    eha,
    scenario,
    t_end: float | None = None,
    dt: float = 1e-3,
    *,
    segment_params=None,
    max_wall_time: float | None = None,
    **options,
) -> SimResult:
    """Simulate ``eha`` over ``scenario``.

    Parameters
    ----------
    eha : EHA
    scenario : Scenario
    t_end : float, optional
        End time [s]; default ``scenario.t_end``.
    dt : float
        Output sampling interval [s].
    **options
        ``rtol`` (1e-5), ``atol`` (1e-7, on scaled states), ``max_num_steps``
        (20000 solver steps between two output samples), ``jit`` (False; True
        compiles the model with gcc through CasADi's ``shell`` compiler,
        falling back with one warning where that fails), ``solver``
        (``"auto"``: CVODES for the explicit laws, IDAS for HF; ``"cvodes"``,
        ``"idas"`` to insist on one; ``"rosenbrock"``: CasADi's L-stable
        Rosenbrock-Wanner method, for either, fastest with ``jit=True``; see
        :mod:`ehsvctl.eha.integrators`; ``"fast"``: Rosenbrock, with JIT
        unless ``jit=False``, and where that fails the run again with
        ``"auto"``; ``stats["solver"]`` names the solver that produced the
        result, ``stats["fallback"]`` the Rosenbrock failure or None).
    segment_params : array_like, optional
        For a point of a :class:`~ehsvctl.eha.parametric.ParametricEHA`: one
        parameter vector per segment of constant inputs (n_segments x
        n_free, segments cut at ``scenario.switch_times`` below ``t_end``), so
        parameters can switch at a known time within one run; default: the
        point's ``p_values`` throughout.
    max_wall_time : float, optional
        Wall-clock budget [s] (``math.inf``: none); default: the enclosing
        budget, else 120 s (:data:`ehsvctl.guard.DEFAULT_WALL_TIME`).

    Returns
    -------
    SimResult

    Raises
    ------
    ValueError
        Bad ``t_end``/``dt``/option, or an input outside the physical envelope
        (:mod:`ehsvctl.plausibility`: supply, load, stroke).  A result that
        leaves the valid region is returned with ``res.invalid`` set.
    SimulationError
        The integrator failed (message names model, time, solver message).
    BudgetExceeded
        Past ``max_wall_time`` (a SimulationError naming model, time reached
        and budget).  Ctrl-C raises KeyboardInterrupt, also inside SUNDIALS.
    """
    t_call = time.perf_counter()
    from .scenario import Scenario

    # the model (EHA.simulate calls this) is checked by what is used, not imported
    if not all(hasattr(eha, a) for a in ("initial_state", "p_values", "name")):
        require("eha", eha, (), "an ehsvctl.EHA")  # no type passes: the TypeError
    require("scenario", scenario, Scenario, "an ehsvctl.Scenario (seed_scenario(), from_toml)")
    dt = finite_number("dt", dt, "s")
    if t_end is not None:
        t_end = finite_number("t_end", t_end, "s")
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS))
    if unknown:
        raise ValueError(
            f"unknown simulate option(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(DEFAULT_OPTIONS)}"
        )
    fast = options.get("solver") == "fast"
    first = dict(options, solver="rosenbrock", jit=options.get("jit", True)) if fast else options
    checked = _checked_options(eha, first)
    t_end = float(scenario.t_end if t_end is None else t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={t_end!r} s; allowed range (0, inf) s")
    if not (np.isfinite(dt) and 0 < dt <= t_end):
        raise ValueError(f"dt={dt!r} s; allowed range (0, t_end={t_end:g}] s")
    guard.check_count("t_end/dt", t_end / dt, guard.MAX_SAMPLES, "output samples")
    plausibility.check_scenario(eha, scenario, t_end)  # supply, load, stroke
    P = None
    if segment_params is not None:
        P = array("segment_params", segment_params)
        shape = (len(_plan(scenario, t_end, dt).segments), len(eha.p_values))
        if P.shape != shape or not np.all(np.isfinite(P)):
            raise ValueError(
                f"segment_params must be finite with shape {shape} (segments x free "
                f"parameters), got shape {P.shape}"
            )
    run = (eha, scenario, t_end, dt, P)
    if not fast:
        return _run(*run, max_wall_time, *checked, t_call)
    # one wall-time budget covers both attempts; running out of it is not retried
    with guard.budget("simulate", eha.name, max_wall_time, horizon=t_end):
        try:
            res = _run(*run, None, *checked, t_call)
            res.stats["fallback"] = None
            return res
        except BudgetExceeded:
            raise
        except SimulationError as exc:
            reason = " ".join(str(exc).split())
        # CVODES/IDAS for a run Rosenbrock cannot finish (JIT only if asked for)
        again = dict(options, solver="auto", jit=options.get("jit", False))
        res = _run(*run, None, *_checked_options(eha, again), t_call)
    res.stats["fallback"] = reason
    return res


def _checked_options(eha, options: dict) -> tuple[dict, str]:
    """The integrator options (defaults filled in), each checked, and the
    CasADi plugin that runs them."""
    opts = {**DEFAULT_OPTIONS, **options}
    for name in ("rtol", "atol"):
        val = opts[name]
        if not (isinstance(val, (int, float)) and np.isfinite(val) and 0 < val < 1):
            raise ValueError(f"{name}={val!r}; allowed range (0, 1)")
    if not (isinstance(opts["max_num_steps"], int) and opts["max_num_steps"] >= 1):
        raise ValueError(f"max_num_steps={opts['max_num_steps']!r}; allowed: integer >= 1")
    if not isinstance(opts["jit"], bool):
        raise ValueError(f"jit={opts['jit']!r}; allowed: True or False")
    return opts, ig.resolve_solver(eha, opts["solver"])


def _run(eha, scenario, t_end, dt, P, max_wall_time, opts, plugin, t_call) -> SimResult:
    """Integrate a checked simulation and assemble its result."""
    with guard.budget("simulate", eha.name, max_wall_time, horizon=t_end) as b:
        plan = _plan(scenario, t_end, dt)
        solver = dict(cvodes="CVODES", idas="IDAS", rosenbrock="Rosenbrock")[plugin]
        x0, z0 = eha.initial_state(scenario.x0, plan.u0[1], plan.u0[2])
        R, build = _runner(eha, scenario, t_end, dt, opts)
        y, counters, wall = R.run(eha, x0, z0, t_end, solver, b, P)
    names = R.names
    if not np.all(np.isfinite(y)):
        raise SimulationError(
            f"model {eha.name}: non-finite trajectory from {solver}", model=eha.name
        )
    signals = {k: np.array(val) for k, val in plan.inputs.items()}  # own copies
    # a copy: y is the output map's buffer, reused by the next run
    kept = y.copy() if plan.every else y[:, plan.mask]
    for k, n in enumerate(names):
        signals[n] = kept[k]
    # a compiled Rosenbrock integrator records no counters
    stats = dict(counters) if counters is not None else dict.fromkeys(ig.COUNTERS)
    stats.update(
        solver=plugin,
        wall_time=wall,
        build_time=build,
        total_time=time.perf_counter() - t_call,
        n_grid=len(plan.grid),
        n_segments=len(plan.segments),
        rtol=opts["rtol"],
        atol=opts["atol"],
        jit=bool(opts["jit"]) and not ig.jit_broken(),
    )
    res = SimResult(
        t=np.array(plan.t_out),
        signals=signals,
        model=eha.name,
        stats=stats,
        params=eha.params,
        scenario=scenario,
    )
    res.invalid = plausibility.check_result(res, eha, finite=True)  # y checked above
    return res
