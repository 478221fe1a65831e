"""Segment plan and runner: a scenario grid's integrators and output map, chained.

The scenario is cut at its switch times into segments of constant (or
linear) inputs (:func:`_plan`), and each segment is integrated by a fresh
solver start (BDF history discarded, or a new Rosenbrock control group), so
no step straddles an input discontinuity.  CVODES/IDAS get one integrator per
segment (segments of equal length share one); Rosenbrock gets one integrator
whose control groups are the segments (see :mod:`.integrators`).  A cached
``_Runner`` per (model, scenario grid, options) chains them and the output map
through preallocated buffers, so a repeated run does no allocation or DM
conversion.  :func:`ehsvctl.eha.simulate.simulate` is the public entry.
"""

from __future__ import annotations

import itertools
import re
import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import BudgetExceeded, SimulationError
from . import integrators as ig


def _grid(scenario, t_end: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Integration grid (output grid plus switch times) and the output mask."""
    n = int(round(t_end / dt))
    out = np.round(np.arange(n + 1) * dt, 12)
    if out[-1] < t_end - 1e-12:
        out = np.append(out, t_end)
    out[-1] = min(out[-1], t_end)
    # switch times (restarts) and the sample times of linear signals (slope changes)
    sw = np.array([t for t in (*scenario.switch_times, *scenario.knots) if t < t_end])
    grid = np.unique(np.concatenate([out, sw]))
    # merge near-duplicates created by rounding
    keep = np.concatenate([[True], np.diff(grid) > 1e-12])
    grid = grid[keep]
    mask = np.isin(np.round(grid, 10), np.round(out, 10))
    return grid, mask


def _outputs(eha, n: int, jit: bool = False):
    """Output function mapped over ``n`` samples, and the output names (cached).

    The model parameters ``p`` are one shared (not mapped) input.  With
    ``jit`` the whole map (loop included) is compiled, so one call evaluates
    every sample; the VM evaluates the map sample by sample.
    """
    jit = jit and not ig.jit_broken()
    key = ("out", eha.cache_key, n, jit)
    hit = ig.cached(key)
    if hit is None:
        m = eha.dae("closed")
        names = ["x", "z", "u"] + (["p"] if m.param_names else [])
        f = m.output_function()
        f = f.map("eha_out_map", "serial", n, [3], []) if m.param_names else f.map(n)
        if jit:
            syms = [ca.MX.sym(k, f.size1_in(i), n) for i, k in enumerate("xzu")]
            if m.param_names:  # shared by every sample (not mapped)
                syms.append(ca.MX.sym("p", f.size_in(3)))
            f = ig.compile_or_vm(ca.Function("eha_out_jit", syms, [f(*syms)], names, ["y"]))
        hit = ig.remember(key, (ig.Buffered(f, names, ("y",)), m.output_names))
    return hit


@dataclass(frozen=True)
class _Plan:
    grid: np.ndarray
    mask: np.ndarray
    # (start time, relative times incl. 0 and the end, inputs, n kept, ramp):
    # ramp is None where the inputs are constant, else (intercepts, slopes), each
    # 3 x len(rel), u = intercept + slope * t (t absolute) on the interval
    # ending at that column.  Parameters are not part of the plan: the runner
    # takes one parameter vector per segment (rows of P in _Runner.run), so a
    # value may switch at a segment boundary (a fault onset) within one run.
    segments: tuple
    u0: np.ndarray  # inputs at t = 0
    U: np.ndarray  # inputs on the grid columns (3 x len(grid))
    inputs: dict  # com, load, psr at the output instants
    t_out: np.ndarray  # the output instants, grid[mask] (read-only)
    every: bool  # every grid point is an output (mask all true)

    @property
    def ramped(self) -> bool:
        return any(s[4] is not None for s in self.segments)


_NAMES = ("com", "load", "psr")


def _ramp(scenario, a, rel):
    """(intercepts, slopes) per grid column of a segment, or None if constant.

    Every sample time of a linear signal is on the grid, so the input is
    exactly linear on each interval; it is read at the interval's midpoint.
    Column 0 (the zero-length start) repeats column 1.
    """
    tm = a + 0.5 * (rel[:-1] + rel[1:])
    slope = np.array([scenario.slope(n, tm) for n in _NAMES], dtype=float)
    if not np.any(slope):
        return None
    val = np.array([scenario.value(n, tm) for n in _NAMES], dtype=float)
    icpt = val - slope * tm
    return np.hstack([icpt[:, :1], icpt]), np.hstack([slope[:, :1], slope])


@lru_cache(maxsize=64)
def _plan(scenario, t_end: float, dt: float) -> _Plan:
    """Segments between switch times (constant or linear inputs), on the output grid.

    Each segment's integrator outputs its start (t = 0, where IDAS has made the
    algebraic variables consistent with the new inputs) through its end; the
    sample at a switch time is taken from the segment that starts there, so
    signals at a switch are right limits like the inputs.
    """
    grid, mask = _grid(scenario, t_end, dt)
    bounds = [0.0, *[t for t in scenario.switch_times if t < t_end], t_end]
    segs, cols = [], []
    u0 = np.array([float(scenario.value(n, 0.0)) for n in _NAMES])
    last = len(bounds) - 2
    for k, (a, b) in enumerate(itertools.pairwise(bounds)):
        sel = (grid > a - 1e-12) & (grid <= b + 1e-12)
        rel = np.round(grid[sel] - a, 12)
        ins = scenario.inputs_at(0.5 * (a + b))
        u = np.array([float(ins[n]) for n in _NAMES])
        keep = len(rel) if k == last else len(rel) - 1
        ramp = _ramp(scenario, a, rel)
        segs.append((a, rel, u, keep, ramp))
        if ramp is None:
            cols.append(np.repeat(u[:, None], keep, axis=1))
        else:
            at = scenario.inputs_at(a + rel[:keep])
            cols.append(np.array([at[n] for n in _NAMES], dtype=float).reshape(3, keep))
    t_out = grid[mask]
    t_out.setflags(write=False)
    inputs = scenario.inputs_at(t_out)
    return _Plan(grid, mask, tuple(segs), u0, np.hstack(cols), inputs, t_out, bool(mask.all()))


class _Runner:
    """One scenario grid's integrators and output map, chained.

    Per segment (CVODES, IDAS, and Rosenbrock on the HF DAE): the state at
    each segment end is written straight into the next segment integrator's
    input buffer, and each segment outputs its start, where IDAS/Rosenbrock
    have made the algebraic states consistent with the new inputs.  Grouped
    (Rosenbrock on an ODE): one integrator over the whole grid, a control group
    per segment; the state is continuous, so the sample at a switch time is
    the end of one group.  (A zero-length interval opening a control group, the
    grouped way to output a DAE's right limit, derails CasADi 3.8's Rosenbrock
    by ~1 mm in x_J on HF, so DAEs stay per segment.)  Either way the kept
    samples go into the output map's input buffer.
    """

    def __init__(self, eha, plan: _Plan, opts: dict):
        self.plugin = ig.resolve_solver(eha, opts["solver"])
        self.max_steps = int(opts["max_num_steps"])
        self.build_time = 0.0
        self.segments = []
        self.n_segments = len(plan.segments)
        n_kept = sum(seg[3] for seg in plan.segments)
        self.grouped = None
        ramp = plan.ramped
        if self.plugin == "rosenbrock" and not eha.implicit:
            # a control group holds its u constant: one per constant segment,
            # one per grid interval where the inputs are ramps
            groups, cols = [], []
            for _, rel, u, _, rp in plan.segments:
                if rp is None:
                    groups.append(len(rel) - 1)
                    cols.append(np.concatenate([u, np.zeros(3)])[:, None] if ramp else u[:, None])
                else:
                    groups += [1] * (len(rel) - 1)
                    cols.append(np.vstack([rp[0][:, 1:], rp[1][:, 1:]]))
            F, self.build_time = ig.build(eha, self.plugin, plan.grid[1:], opts, groups, ramp)
            F.args["u"][0][:] = np.hstack(cols).ravel("F")
            self.grouped, self.tout = F, plan.grid[1:]
        else:
            offset = 0
            for a, rel, u, keep, rp in plan.segments:
                seg_groups: list[int] | None = None
                if rp is None:
                    if self.plugin == "rosenbrock":
                        seg_groups = [len(rel)]
                    F, tb = ig.build(eha, self.plugin, rel, opts, seg_groups)
                    shape = F.args["u"][1]  # u on every grid column
                    u_cols = np.broadcast_to(u[:, None], shape).ravel(order="F").copy()
                else:
                    # segment-relative time: u = (intercept + slope a) + slope t
                    seg_cols = np.vstack([rp[0] + rp[1] * a, rp[1]])
                    if self.plugin == "rosenbrock":  # constant u per group
                        seg_groups = [min(2, len(rel))] + [1] * (len(rel) - 2)
                        seg_cols = (
                            seg_cols[:, [0] + list(range(2, len(rel)))]
                            if len(rel) > 2
                            else seg_cols[:, :1]
                        )
                    F, tb = ig.build(eha, self.plugin, rel, opts, seg_groups, True)
                    u_cols = seg_cols.ravel(order="F").copy()
                self.build_time += tb
                self.segments.append((F, a, rel, u_cols, keep, offset))
                offset += keep
        t0 = time.perf_counter()
        self.out, self.names = _outputs(eha, n_kept, bool(opts["jit"]))
        self.build_time += time.perf_counter() - t0
        n_x = len(eha.state_names())
        self.X = self.out.args["x"][0].reshape((n_x, n_kept), order="F")  # views
        self.Z = self.out.args["z"][0].reshape((-1, n_kept), order="F")
        self.U = plan.U.ravel(order="F")
        # (first column, count) of each segment's kept samples
        keeps = [seg[3] for seg in plan.segments]
        self.kept = list(zip(np.cumsum([0, *keeps[:-1]]).tolist(), keeps, strict=True))

    def run(self, eha, x0, z0, t_end, solver, b, P=None):
        """Integrate the scenario from (x0, z0) within budget ``b`` (:mod:`ehsvctl.guard`);
        returns (outputs, counters, wall).

        ``P``: model parameters, one row per segment (n_segments x n_p); None for
        a model without parameters.  Each segment's samples are output with its
        own row (outputs such as the servo current depend on the parameters).
        """
        n_p = len(eha.p_values)
        if P is None:
            P = np.broadcast_to(eha.p_values, (self.n_segments, n_p))
        if self.grouped is not None:
            counters, wall = self._run_grouped(eha, x0, t_end, solver, P, b)
        else:
            counters, wall = self._run_segments(eha, x0, z0, t_end, solver, P, b)
        b.check(t_end)
        self.out.args["u"][0][:] = self.U  # the map may be shared by other grids
        # one map call per distinct row (a fault: 2); most runs have one
        rows = P[:1] if not n_p or (P == P[0]).all() else np.unique(P, axis=0)
        y = None
        for row in rows:
            if n_p:
                self.out.args["p"][0][:] = row
            with b.native():
                self.out._eval()
            if self.out.buf.ret():
                raise SimulationError(
                    f"model {eha.name}: the output map failed after {solver}", model=eha.name
                )
            out = self.out.res["y"][0].reshape(self.out.res["y"][1], order="F")
            if len(rows) == 1:
                return out, counters, wall
            if y is None:
                y = np.empty_like(out)
            for k, (off, keep) in enumerate(self.kept):
                if np.array_equal(P[k], row):
                    y[:, off : off + keep] = out[:, off : off + keep]
        return y, counters, wall

    def _call(self, eha, F, a, t_end, solver, tout, b):
        """Evaluate integrator ``F`` (outputs at ``a + tout``) within budget ``b``;
        SimulationError on failure (BudgetExceeded past the deadline)."""
        # unfilled outputs date a failure (Rosenbrock reports by return code
        # only) and the time a budget stopped the call at
        F.res["xf"][0][:] = np.nan
        t0 = time.perf_counter()
        try:
            with b.native() as cap:
                F._eval()
        except BudgetExceeded:
            k = _first_unfilled(F)
            raise b.exceeded(a + (tout[k - 1] if k > 0 else 0.0)) from None
        except RuntimeError as exc:
            k = _first_unfilled(F)
            reached = a + (tout[k - 1] if k > 0 else 0.0)
            raise _failure(eha, a, t_end, exc, solver, cap.text, reached) from None
        if F.buf.ret():
            k = _first_unfilled(F)
            lo = tout[k - 1] if k > 0 else 0.0
            span = (
                f"between t = {a + lo:.6g} and {a + tout[k]:.6g} s"
                if tout[k] > lo
                else f"at t = {a + lo:.6g} s"
            )
            raise SimulationError(
                f"model {eha.name}: {solver} failed {span} (scenario end {t_end:g} s): a step "
                f"was rejected down to the minimum size or more than max_num_steps="
                f"{self.max_steps} steps fell in one output interval (CasADi's Rosenbrock "
                "reports no reason)",
                model=eha.name,
                hint="try solver='auto' or tighter rtol/atol",
            )
        return time.perf_counter() - t0

    def _run_grouped(self, eha, x0, t_end, solver, P, b):
        F = self.grouped
        assert F is not None  # called only for a grouped plan
        F.args["x0"][0][:] = x0
        if P.shape[1]:
            if np.any(P != P[0]):
                raise ValueError(
                    "parameters that switch between segments need one integrator per "
                    "segment; the grouped Rosenbrock integrator takes one vector"
                )
            F.args["p"][0][:] = P[0]
        wall = self._call(eha, F, 0.0, t_end, solver, self.tout, b)
        self.X[:, 0] = x0
        self.X[:, 1:] = F.res["xf"][0].reshape(F.res["xf"][1], order="F")
        return ig.counters(F, self.plugin), wall

    def _run_segments(self, eha, x0, z0, t_end, solver, P, b):
        counters: dict[str, int] | None = dict.fromkeys(ig.COUNTERS, 0)
        wall = 0.0
        nz = len(z0)
        xcur, zcur = x0, z0
        X, Z = self.X, self.Z
        for k, (F, a, rel, u_cols, keep, off) in enumerate(self.segments):
            b.check(a)
            u = u_cols[:3]
            F.args["x0"][0][:] = xcur
            F.args["u"][0][:] = u_cols
            if P.shape[1]:
                F.args["p"][0][:] = P[k]
            if nz:
                # after an input step the old z is far from consistent (P_SR can
                # halve): start IDAS's calc_ic from the valve's closed-form guess,
                # at the segment's own parameters (a fault can change the valve)
                own = eha
                if P.shape[1] and not np.array_equal(P[k], eha.p_values):
                    own = eha.model.at(dict(zip(eha.model.free, P[k], strict=True)))
                F.args["z0"][0][:] = own.alg_guess(xcur, u) if a > 0 else zcur
            wall += self._call(eha, F, a, t_end, solver, rel, b)
            seg = ig.counters(F, self.plugin)
            if seg is None:  # compiled Rosenbrock: no counters
                counters = None
            elif counters is not None:
                for k, v in seg.items():
                    counters[k] += v
            xf = F.res["xf"][0].reshape(F.res["xf"][1], order="F")
            X[:, off : off + keep] = xf[:, :keep]
            xcur = xf[:, -1]
            if nz:
                zf = F.res["zf"][0].reshape(F.res["zf"][1], order="F")
                Z[:, off : off + keep] = zf[:, :keep]
                zcur = zf[:, -1]
        return counters, wall


def _runner(eha, scenario, t_end: float, dt: float, opts: dict) -> tuple[_Runner, float]:
    """The cached runner for (model, scenario grid, options) and its build time."""
    key = (
        "run",
        eha.cache_key,
        scenario,
        t_end,
        dt,
        tuple(sorted(opts.items())),
        ig.jit_broken(),
        ig.EXP_FLOOR,  # Rosenbrock's graph (integrators.cut_exp_tails)
    )
    hit = ig.cached(key)
    if hit is not None:
        return hit, 0.0
    R = ig.remember(key, _Runner(eha, _plan(scenario, t_end, dt), opts))
    return R, R.build_time


def _first_unfilled(F) -> int:
    """Index of the first output column the integrator did not reach (NaN-prefilled)."""
    cols = np.isnan(F.res["xf"][0].reshape(F.res["xf"][1], order="F")).any(axis=0)
    return int(np.argmax(cols)) if cols.any() else cols.size - 1


def _failure(eha, a, t_end, exc, solver, text, reached) -> SimulationError:
    """SimulationError from a failed call and what the solver printed during it.

    SUNDIALS reports through CasADi to ``sys.stderr``, captured during the
    call (:meth:`ehsvctl.guard.Budget.native`), so nothing is run twice.
    Without a time in that report (a failing consistent initialisation, say)
    the time is the last output the call reached, ``reached``.
    """
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    msg = lines[-1] if lines else ""
    m = re.search(r"t\s*=\s*([-+0-9.eE]+)", text)
    try:
        when = f"{a + float(m.group(1).rstrip(',')):.6g}" if m else ""
    except ValueError:
        when = ""
    when = when or f"{reached:.6g} (the last output reached)"
    core = str(exc).strip().splitlines()[-1]
    return SimulationError(
        f"model {eha.name}: {solver} failed at t = {when} s "
        f"(scenario end {t_end:g} s): {core} {msg}".strip(),
        model=eha.name,
    )
