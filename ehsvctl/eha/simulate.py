"""Simulator: CVODES (explicit laws) or IDAS (HF) over a scenario.

The scenario is cut at its switch times into segments of constant inputs;
each segment is integrated by a fresh solver start (BDF history discarded),
so no step straddles an input discontinuity.  One integrator is built per
(model, parameters, segment output grid, options) and cached, so repeated
runs only integrate (segments of equal length share one).
"""
from __future__ import annotations

import os
import re
import tempfile
import time
from collections import OrderedDict

import casadi as ca
import numpy as np

from .results import SimResult

__all__ = ["simulate", "SimulationError", "DEFAULT_OPTIONS"]

#: Integrator defaults (tolerances apply to the scaled, O(1) states).
DEFAULT_OPTIONS = dict(rtol=1e-6, atol=1e-8, max_num_steps=20000, jit=False)

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 256
_COUNTERS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")


class SimulationError(RuntimeError):
    """The integrator failed; the message names model, time and solver message."""


def _grid(scenario, t_end: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Integration grid (output grid plus switch times) and the output mask."""
    n = int(round(t_end / dt))
    out = np.round(np.arange(n + 1) * dt, 12)
    if out[-1] < t_end - 1e-12:
        out = np.append(out, t_end)
    out[-1] = min(out[-1], t_end)
    sw = np.array([t for t in scenario.switch_times if t < t_end])
    grid = np.unique(np.concatenate([out, sw]))
    # merge near-duplicates created by rounding
    keep = np.concatenate([[True], np.diff(grid) > 1e-12])
    grid = grid[keep]
    mask = np.isin(np.round(grid, 10), np.round(out, 10))
    return grid, mask


def _solver_options(eha, opts: dict) -> dict:
    o = {"reltol": opts["rtol"], "abstol": opts["atol"],
         "max_num_steps": int(opts["max_num_steps"])}
    if opts.get("jit"):
        o.update(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False})
    if eha.implicit:
        o["calc_ic"] = True
    return o


def _build(eha, grid: np.ndarray, opts: dict):
    """Integrator over one segment's relative output times ``grid`` (cached)."""
    key = (eha.name, repr(eha.valve.params), repr(eha.params), grid.tobytes(),
           tuple(sorted(opts.items())))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit, 0.0
    t0 = time.perf_counter()
    m = eha.dae("closed")
    plugin = "idas" if eha.implicit else "cvodes"
    sopts = _solver_options(eha, opts)
    try:
        F = ca.integrator(f"eha_{eha.name}", plugin, m.dae_dict(), 0.0, grid, sopts)
    except RuntimeError as exc:
        if not opts.get("jit"):
            raise
        import warnings
        warnings.warn(f"JIT compilation unavailable ({str(exc).splitlines()[-1]}); "
                      "using the CasADi virtual machine", RuntimeWarning, stacklevel=3)
        sopts = {k: v for k, v in sopts.items() if k not in ("jit", "compiler", "jit_options")}
        F = ca.integrator(f"eha_{eha.name}", plugin, m.dae_dict(), 0.0, grid, sopts)
    _CACHE[key] = F
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return F, time.perf_counter() - t0


def _outputs(eha):
    key = ("out", eha.name, repr(eha.valve.params), repr(eha.params))
    hit = _CACHE.get(key)
    if hit is None:
        m = eha.dae("closed")
        hit = _CACHE[key] = (m.output_function(), m.output_names)
    return hit


def _failure_text(F, args) -> tuple[str, str]:
    """Re-run the failing call with C stderr captured: (time, SUNDIALS message)."""
    fd = 2
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            F(**args)
        except RuntimeError:
            pass
        finally:
            os.dup2(saved, fd)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    msg = lines[-1] if lines else ""
    m = re.search(r"t\s*=\s*([-+0-9.eE]+)", text)
    return (m.group(1) if m else "unknown"), msg


def simulate(eha, scenario, t_end: float | None = None, dt: float = 1e-3,
             **options) -> SimResult:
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
        ``rtol`` (1e-6), ``atol`` (1e-8, on scaled states), ``max_num_steps``
        (20000), ``jit`` (False; True compiles the model with gcc through
        CasADi's ``shell`` compiler, falling back with a warning).

    Returns
    -------
    SimResult

    Raises
    ------
    ValueError
        Bad ``t_end``/``dt``/option or a command outside the stroke.
    SimulationError
        The integrator failed (message names model, time, solver message).
    """
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS))
    if unknown:
        raise ValueError(f"unknown simulate option(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(DEFAULT_OPTIONS)}")
    opts = {**DEFAULT_OPTIONS, **options}
    t_end = float(scenario.t_end if t_end is None else t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={t_end!r} s; allowed range (0, inf) s")
    if not (np.isfinite(dt) and 0 < dt <= t_end):
        raise ValueError(f"dt={dt!r} s; allowed range (0, t_end={t_end:g}] s")
    if t_end / dt > 1e6:
        raise ValueError(f"t_end/dt = {t_end / dt:.3g} output samples; allowed <= 1e6")
    p = eha.params
    coms = [c for _, c in scenario.com] + [scenario.x0]
    if min(coms) < p.x_min or max(coms) > p.x_max:
        raise ValueError(f"scenario command/initial position range [{min(coms):g}, "
                         f"{max(coms):g}] m leaves the stroke [{p.x_min:g}, {p.x_max:g}] m")

    grid, mask = _grid(scenario, t_end, dt)
    bounds = [0.0, *[t for t in scenario.switch_times if t < t_end], t_end]
    solver = "IDAS" if eha.implicit else "CVODES"
    x0, z0 = eha.initial_state(scenario.x0, *(float(scenario.value(n, 0.0))
                                              for n in ("load", "psr")))
    xs, zs, us = [x0[:, None]], [z0[:, None]], []
    build = wall = 0.0
    counters: dict = {}
    for a, b in zip(bounds[:-1], bounds[1:]):
        sel = (grid > a + 1e-12) & (grid <= b + 1e-12)
        rel = np.round(grid[sel] - a, 12)
        F, tb = _build(eha, rel, opts)
        build += tb
        ins = scenario.inputs_at(0.5 * (a + b))
        u = np.array([ins["com"], ins["load"], ins["psr"]], dtype=float)
        args = {"x0": xs[-1][:, -1], "u": u}
        if eha.implicit:
            args["z0"] = zs[-1][:, -1]
        t0 = time.perf_counter()
        try:
            r = F(**args)
        except RuntimeError as exc:
            when, msg = _failure_text(F, args)
            try:
                when = f"{a + float(when):.6g}"
            except ValueError:
                when = f"{when} (segment from {a:g} s)"
            core = str(exc).strip().splitlines()[-1]
            raise SimulationError(f"model {eha.name}: {solver} failed at t = {when} s "
                                  f"(scenario end {t_end:g} s): {core} {msg}".strip()) from None
        wall += time.perf_counter() - t0
        for k, val in F.stats().items():
            if k in _COUNTERS:
                counters[k] = counters.get(k, 0) + int(val)
        xs.append(np.asarray(r["xf"]).reshape(len(x0), -1))
        zs.append(np.asarray(r["zf"]).reshape(len(z0), -1) if eha.implicit
                  else np.zeros((0, len(rel))))
        us.append(np.repeat(u[:, None], len(rel), axis=1))
    us.insert(0, np.array([[float(scenario.value(n, 0.0))] for n in ("com", "load", "psr")]))
    X, Z, U = np.hstack(xs), np.hstack(zs), np.hstack(us)
    fout, names = _outputs(eha)
    y = np.asarray(fout.map(X.shape[1])(X, Z, U))
    if not np.all(np.isfinite(y)):
        raise SimulationError(f"model {eha.name}: non-finite trajectory from {solver}")
    # inputs at the output instants themselves (right-continuous steps)
    signals = dict(scenario.inputs_at(grid[mask]))
    for k, n in enumerate(names):
        signals[n] = y[k, mask]
    stats = dict(counters)
    stats.update(solver="idas" if eha.implicit else "cvodes", wall_time=wall,
                 build_time=build, n_grid=len(grid), n_segments=len(bounds) - 1,
                 rtol=opts["rtol"], atol=opts["atol"], jit=bool(opts["jit"]))
    return SimResult(t=grid[mask], signals=signals, model=eha.name, stats=stats,
                     params=eha.params, scenario=scenario)
