"""Simulator: CVODES (explicit laws) or IDAS (HF) over a scenario.

The scenario is cut at its switch times into segments of constant inputs;
each segment is integrated by a fresh solver start (BDF history discarded),
so no step straddles an input discontinuity.  One integrator is built per
(model, parameters, segment output grid, options) and cached, so repeated
runs only integrate (segments of equal length share one).  A cached
``_Runner`` per (model, scenario grid, options) chains the segment
integrators and the output map through preallocated buffers, so a repeated
run does no per-segment allocation or DM conversion.
"""
from __future__ import annotations

import os
import re
import tempfile
import time
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .results import SimResult

__all__ = ["simulate", "SimulationError", "DEFAULT_OPTIONS", "clear_cache"]

#: Integrator defaults (tolerances apply to the scaled, O(1) states).
DEFAULT_OPTIONS = dict(rtol=1e-5, atol=1e-7, max_num_steps=20000, jit=False)

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 256
_COUNTERS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")


def clear_cache() -> None:
    """Drop every cached integrator and plan (e.g. to time a cold build)."""
    _CACHE.clear()
    _plan.cache_clear()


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


def _jit_options() -> dict:
    """CasADi JIT through gcc (``shell`` compiler, ``-O2``).

    No ``directory`` option: with it, CasADi 3.8 still writes an integrator's
    generated C file to the working directory but deletes it from the other
    place, so the file would be left behind; without it every temporary is
    in the working directory and removed at exit.
    """
    return dict(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False})


def _solver_options(eha, opts: dict) -> dict:
    # Dense LAPACK LU: the system is small, and CasADi's sparse LU (csparse,
    # qr) stalled Newton on grid corners where Jacobian entries span 1e-150..1e4.
    o = {"reltol": opts["rtol"], "abstol": opts["atol"],
         "max_num_steps": int(opts["max_num_steps"]), "linear_solver": "lapacklu"}
    if opts.get("jit"):
        o.update(_jit_options())
    if eha.implicit:
        o["calc_ic"] = True
    return o


class _Buffered:
    """A casadi.Function evaluated through persistent zero-copy numpy buffers.

    Converting DM results to numpy costs more than integrating a short
    segment; ``Function.buffer`` writes straight into these arrays
    (``args``/``res``: name -> (flat array, shape), column-major).
    """

    def __init__(self, f: ca.Function, names_in, names_out):
        self.f = f
        self.buf, self._eval = f.buffer()
        self.args, self.res = {}, {}
        for n in names_in:
            i = f.index_in(n)
            a = np.zeros(f.nnz_in(i))
            self.buf.set_arg(i, memoryview(a))
            self.args[n] = (a, f.size_in(i))
        for n in names_out:
            i = f.index_out(n)
            a = np.zeros(f.nnz_out(i))
            self.buf.set_res(i, memoryview(a))
            self.res[n] = (a, f.size_out(i))

    def stats(self) -> dict:
        return self.buf.stats()


#: set once a JIT compilation failed (no working C compiler): warn once, then skip
_JIT = {"broken": False}


def _no_jit(sopts: dict) -> dict:
    return {k: v for k, v in sopts.items() if k not in ("jit", "compiler", "jit_options")}


def _remember(key, value):
    """Store in the bounded LRU cache; returns ``value``."""
    _CACHE[key] = value
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def _build(eha, grid: np.ndarray, opts: dict):
    """Integrator over one segment's relative output times ``grid`` (cached)."""
    key = (eha.cache_key, grid.tobytes(), tuple(sorted(opts.items())))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit, 0.0
    t0 = time.perf_counter()
    m = eha.dae("closed")
    plugin = "idas" if eha.implicit else "cvodes"
    sopts = _solver_options(eha, opts)
    if opts.get("jit") and _JIT["broken"]:
        sopts = _no_jit(sopts)
    try:
        F = ca.integrator(f"eha_{eha.name}", plugin, m.dae_dict(), 0.0, grid, sopts)
    except RuntimeError as exc:
        if "jit" not in sopts:
            raise
        import warnings
        _JIT["broken"] = True
        warnings.warn(f"JIT compilation unavailable ({str(exc).splitlines()[-1]}); "
                      "using the CasADi virtual machine from now on", RuntimeWarning,
                      stacklevel=3)
        sopts = _no_jit(sopts)
        F = ca.integrator(f"eha_{eha.name}", plugin, m.dae_dict(), 0.0, grid, sopts)
    names_in = ("x0", "u", "z0") if eha.implicit else ("x0", "u")
    names_out = ("xf", "zf") if eha.implicit else ("xf",)
    B = _remember(key, _Buffered(F, names_in, names_out))
    return B, time.perf_counter() - t0


def _outputs(eha, n: int, jit: bool = False):
    """Output function mapped over ``n`` samples, and the output names (cached).

    With ``jit`` the whole map (loop included) is compiled, so one call
    evaluates every sample; the VM evaluates the map sample by sample.
    """
    jit = jit and not _JIT["broken"]
    key = ("out", eha.cache_key, n, jit)
    hit = _CACHE.get(key)
    if hit is None:
        m = eha.dae("closed")
        f = m.output_function().map(n)
        if jit:
            X, Z, U = (ca.MX.sym(k, f.size1_in(i), n) for i, k in enumerate("xzu"))
            try:
                f = ca.Function("eha_out_jit", [X, Z, U], [f(X, Z, U)], ["x", "z", "u"],
                                ["y"], _jit_options())
            except RuntimeError:
                _JIT["broken"] = True
        hit = _remember(key, (_Buffered(f, ("x", "z", "u"), ("y",)), m.output_names))
    return hit


@dataclass(frozen=True)
class _Plan:
    grid: np.ndarray
    mask: np.ndarray
    segments: tuple      # (start time, relative times incl. 0 and the end, inputs, n kept)
    u0: np.ndarray       # inputs at t = 0
    U: np.ndarray        # inputs on the grid columns (3 x len(grid))
    inputs: dict         # com, load, psr at the output instants


@lru_cache(maxsize=64)
def _plan(scenario, t_end: float, dt: float) -> _Plan:
    """Segments of constant inputs between switch times, on the output grid.

    Each segment's integrator outputs its start (t = 0, where IDAS has made the
    algebraic variables consistent with the new inputs) through its end; the
    sample at a switch time is taken from the segment that starts there, so
    signals at a switch are right limits like the inputs.
    """
    grid, mask = _grid(scenario, t_end, dt)
    bounds = [0.0, *[t for t in scenario.switch_times if t < t_end], t_end]
    segs, cols = [], []
    u0 = np.array([float(scenario.value(n, 0.0)) for n in ("com", "load", "psr")])
    last = len(bounds) - 2
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        sel = (grid > a - 1e-12) & (grid <= b + 1e-12)
        rel = np.round(grid[sel] - a, 12)
        ins = scenario.inputs_at(0.5 * (a + b))
        u = np.array([float(ins[n]) for n in ("com", "load", "psr")])
        keep = len(rel) if k == last else len(rel) - 1
        segs.append((a, rel, u, keep))
        cols.append(np.repeat(u[:, None], keep, axis=1))
    inputs = scenario.inputs_at(grid[mask])
    return _Plan(grid, mask, tuple(segs), u0, np.hstack(cols), inputs)


class _Runner:
    """One scenario grid's segment integrators and output map, chained.

    The state at each segment end is written straight into the next
    integrator's input buffer and the kept samples into the output map's
    input buffer, so a run is a few numpy slice copies between CasADi calls.
    """

    def __init__(self, eha, plan: _Plan, opts: dict):
        self.build_time = 0.0
        self.segments = []
        offset = 0
        for a, rel, u, keep in plan.segments:
            F, tb = _build(eha, rel, opts)
            self.build_time += tb
            shape = F.args["u"][1]                  # u on every grid column
            u_cols = np.broadcast_to(u[:, None], shape).ravel(order="F").copy()
            self.segments.append((F, a, u, u_cols, keep, offset))
            offset += keep
        t0 = time.perf_counter()
        self.out, self.names = _outputs(eha, offset, bool(opts["jit"]))
        self.build_time += time.perf_counter() - t0
        n_x = len(eha.state_names())
        self.X = self.out.args["x"][0].reshape((n_x, offset), order="F")   # views
        self.Z = self.out.args["z"][0].reshape((-1, offset), order="F")
        self.U = plan.U.ravel(order="F")

    def run(self, eha, x0, z0, t_end, solver):
        """Integrate every segment from (x0, z0); returns (outputs, counters, wall)."""
        counters = dict.fromkeys(_COUNTERS, 0)
        wall = 0.0
        nz = len(z0)
        xcur, zcur = x0, z0
        X, Z = self.X, self.Z
        for F, a, u, u_cols, keep, off in self.segments:
            F.args["x0"][0][:] = xcur
            F.args["u"][0][:] = u_cols
            if nz:
                # after an input step the old z is far from consistent (P_SR can
                # halve): start IDAS's calc_ic from the valve's closed-form guess
                F.args["z0"][0][:] = eha.alg_guess(xcur, u) if a > 0 else zcur
            t0 = time.perf_counter()
            try:
                F._eval()
            except RuntimeError as exc:
                args = {"x0": np.array(xcur), "u": np.array(u)}
                if nz:
                    args["z0"] = F.args["z0"][0].copy()
                raise _failure(eha, F.f, args, a, t_end, exc, solver) from None
            wall += time.perf_counter() - t0
            st = F.stats()
            for k in _COUNTERS:
                counters[k] += int(st.get(k, 0))
            xf = F.res["xf"][0].reshape(F.res["xf"][1], order="F")
            X[:, off:off + keep] = xf[:, :keep]
            xcur = xf[:, -1]
            if nz:
                zf = F.res["zf"][0].reshape(F.res["zf"][1], order="F")
                Z[:, off:off + keep] = zf[:, :keep]
                zcur = zf[:, -1]
        self.out.args["u"][0][:] = self.U     # the map may be shared by other grids
        self.out._eval()
        return self.out.res["y"][0].reshape(self.out.res["y"][1], order="F"), counters, wall


def _runner(eha, scenario, t_end: float, dt: float, opts: dict) -> tuple[_Runner, float]:
    """The cached runner for (model, scenario grid, options) and its build time."""
    key = ("run", eha.cache_key, scenario, t_end, dt, tuple(sorted(opts.items())),
           _JIT["broken"])
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit, 0.0
    R = _remember(key, _Runner(eha, _plan(scenario, t_end, dt), opts))
    return R, R.build_time


def _failure_text(F, args) -> tuple[str, str]:
    """Re-run the failing call capturing the solver's report: (time, message).

    SUNDIALS reports through CasADi to Python's ``sys.stderr`` (or straight to
    file descriptor 2), so both are captured.
    """
    import contextlib
    import io
    fd = 2
    saved = os.dup(fd)
    py = io.StringIO()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            with contextlib.redirect_stderr(py):
                F(**args)
        except RuntimeError:
            pass
        finally:
            os.dup2(saved, fd)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace") + "\n" + py.getvalue()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    msg = lines[-1] if lines else ""
    m = re.search(r"t\s*=\s*([-+0-9.eE]+)", text)
    return (m.group(1).rstrip(",") if m else "unknown"), msg


def _failure(eha, F, args, a, t_end, exc, solver) -> SimulationError:
    when, msg = _failure_text(F, args)
    try:
        when = f"{a + float(when):.6g}"
    except ValueError:
        when = f"{when} (segment from {a:g} s)"
    core = str(exc).strip().splitlines()[-1]
    return SimulationError(f"model {eha.name}: {solver} failed at t = {when} s "
                           f"(scenario end {t_end:g} s): {core} {msg}".strip())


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
        ``rtol`` (1e-5), ``atol`` (1e-7, on scaled states), ``max_num_steps``
        (20000 solver steps between two output samples), ``jit`` (False; True
        compiles the model with gcc through CasADi's ``shell`` compiler,
        falling back with one warning where that fails).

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
    t_call = time.perf_counter()
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS))
    if unknown:
        raise ValueError(f"unknown simulate option(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(DEFAULT_OPTIONS)}")
    opts = {**DEFAULT_OPTIONS, **options}
    for name in ("rtol", "atol"):
        val = opts[name]
        if not (isinstance(val, (int, float)) and np.isfinite(val) and 0 < val < 1):
            raise ValueError(f"{name}={val!r}; allowed range (0, 1)")
    if not (isinstance(opts["max_num_steps"], int) and opts["max_num_steps"] >= 1):
        raise ValueError(f"max_num_steps={opts['max_num_steps']!r}; allowed: integer >= 1")
    if not isinstance(opts["jit"], bool):
        raise ValueError(f"jit={opts['jit']!r}; allowed: True or False")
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

    plan = _plan(scenario, t_end, float(dt))
    solver = "IDAS" if eha.implicit else "CVODES"
    x0, z0 = eha.initial_state(scenario.x0, plan.u0[1], plan.u0[2])
    R, build = _runner(eha, scenario, t_end, float(dt), opts)
    y, counters, wall = R.run(eha, x0, z0, t_end, solver)
    names = R.names
    if not np.all(np.isfinite(y)):
        raise SimulationError(f"model {eha.name}: non-finite trajectory from {solver}")
    signals = {k: np.array(val) for k, val in plan.inputs.items()}  # own copies
    for k, n in enumerate(names):
        signals[n] = y[k, plan.mask]
    stats = dict(counters)
    stats.update(solver=solver.lower(), wall_time=wall, build_time=build,
                 total_time=time.perf_counter() - t_call, n_grid=len(plan.grid),
                 n_segments=len(plan.segments), rtol=opts["rtol"], atol=opts["atol"],
                 jit=bool(opts["jit"]) and not _JIT["broken"])
    return SimResult(t=plan.grid[plan.mask], signals=signals, model=eha.name, stats=stats,
                     params=eha.params, scenario=scenario)
