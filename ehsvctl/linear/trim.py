"""Operating points of the EHA: steady state by CasADi Newton.

At fixed inputs (Com, F_R, P_SR) the unknowns are every state (and HF's
algebraic port pressures); the equations are d(state)/dt = 0 except the jack
position, whose rate is the requested velocity ``v`` (``v = 0``: holding
position; ``v != 0``: steady motion, i.e. the moving frame of a ramp command,
which moves the point off the dry-friction stick).  Feasibility is checked
before solving (load beyond stall, command outside the stroke) and the
residual after, so a condition with no steady state raises a ValueError
saying why instead of returning a non-converged number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .. import guard
from .._args import require
from .._params import finite_number
from ..eha.controller import FILTER_STATE
from ..plausibility import check_params, check_psr
from ._model import compiled
from .flags import kink_flags

if TYPE_CHECKING:
    import pandas as pd

    from ..eha import EHA


__all__ = ["OperatingPoint", "trim", "stall_force"]


class UnknownSignal(KeyError, ValueError):
    """An unknown signal name (a KeyError for mapping use, a ValueError for the CLI)."""

    def __str__(self):
        return str(self.args[0])


#: residual (row-normalised, i.e. in scaled-state units) accepted by trim
TRIM_TOL = 1e-8


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state of the EHA.

    Attributes
    ----------
    valve : str
        Valve law name.
    com, load, psr, v : float
        Inputs [m, N, Pa] and jack velocity [m/s] of the point.
    states : dict
        Physical state values by name (SI).
    outputs : dict
        Output values (x, v, xs, p12, q, i, ...) [SI].
    x_scaled, z_scaled, u : numpy.ndarray
        Scaled states, scaled algebraic unknowns and the closed-loop input
        vector (com, load, psr) as the DAE sees them.
    residual : float
        Max row-normalised residual of the steady-state equations.
    flags : tuple of str
        Non-smooth features the point sits on (see ``docs/linearisation.md``).
    p : numpy.ndarray
        Model parameter values the point was trimmed at (empty for a plain EHA;
        a parametric point's ``p_values``).
    """

    valve: str
    com: float
    load: float
    psr: float
    v: float
    states: dict
    outputs: dict
    x_scaled: np.ndarray = field(repr=False)
    z_scaled: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    residual: float = 0.0
    flags: tuple = ()
    p: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def err(self) -> float:
        """Position error Com - x_J [m]."""
        return self.com - self.outputs["x"]

    def __getitem__(self, name):
        if name in self.outputs:
            return self.outputs[name]
        if name in self.states:
            return self.states[name]
        raise UnknownSignal(
            f"unknown signal {name!r}; allowed: "
            f"{', '.join(sorted(set(self.outputs) | set(self.states)))}"
        )

    def __repr__(self) -> str:
        from .._repr import si
        from ..eha.results import UNITS

        ins = f"com {si(self.com, 'm')}, load {si(self.load, 'N')}, psr {si(self.psr, 'Pa')}"
        ins += f", v {si(self.v, 'm/s')}" if self.v else ""
        keys = [k for k in ("x", "xs", "p12", "i", "q") if k in self.outputs]
        outs = ", ".join(f"{k} {si(self.outputs[k], UNITS[k])}" for k in keys)
        flags = f"; flags: {', '.join(self.flags)}" if self.flags else ""
        return (
            f"OperatingPoint({self.valve}: {ins} -> {outs}; residual {self.residual:.2g}{flags})"
        )

    def _repr_html_(self) -> str:
        from .._repr import html_table, si
        from ..eha.results import UNITS

        rows = [("input", k, si(getattr(self, k), UNITS[k])) for k in ("com", "load", "psr")]
        rows.append(("input", "v (imposed)", si(self.v, "m/s")))
        rows += [("output", k, si(v, UNITS.get(k, ""))) for k, v in self.outputs.items()]
        flags = f" ({', '.join(self.flags)})" if self.flags else ""
        return html_table(rows, ("kind", "name", "value"), f"OperatingPoint {self.valve}{flags}")

    def to_pandas(self) -> pd.Series:
        """``pandas.Series`` of inputs, states and outputs by name (SI units)."""
        import pandas as pd

        data = dict(com=self.com, load=self.load, psr=self.psr)
        data.update({f"state.{k}": v for k, v in self.states.items()})
        data.update(self.outputs)
        return pd.Series(data, name=f"op_{self.valve}")

    def to_dict(self) -> dict:
        """JSON-ready summary (SI units)."""
        return dict(
            valve=self.valve,
            com=self.com,
            load=self.load,
            psr=self.psr,
            v=self.v,
            err=self.err,
            residual=self.residual,
            flags=list(self.flags),
            states=dict(self.states),
            outputs=dict(self.outputs),
        )


_num = finite_number


def _force_curve(eha, psr, v, n=801):
    """Steady hydraulic force A P12(x_S, A v) minus friction over the spool range."""
    p = eha.params
    xs = np.linspace(-p.x_sm, p.x_sm, n)
    from ..eha.components import friction_force

    p12 = np.asarray(eha.valve.p12(xs, np.full(n, p.area * v), np.full(n, psr)), float)
    return xs, p.area * p12 - float(friction_force(v, p))


def stall_force(eha: EHA, psr: float, v: float = 0.0) -> tuple[float, float]:
    """(min, max) load [N] the jack can hold/drive at velocity ``v`` and ``psr``.

    The spool's steady travel is +-x_SM (end of travel, reached at rated
    current), so the achievable force is A P12(x_S, A v, P_SR) - friction(v)
    for ``|x_S| <= x_SM``.
    """
    _, f = _force_curve(eha, psr, v)
    return float(f.min()), float(f.max())


def _guess(eha, cm, com, load, psr, v):
    p = eha.params
    xs_grid, f = _force_curve(eha, psr, v)
    order = np.argsort(f)
    xs0 = float(np.interp(load + p.c_visc * v, f[order], xs_grid[order]))
    i_f = float(np.clip(xs0 / p.k_sv, -p.i_rated, p.i_rated))
    err = (
        i_f / p.kp if abs(i_f) < 0.999 * p.i_rated else math.copysign(1.0 * p.i_rated / p.kp, i_f)
    )
    x0 = com - err
    w = max(0.1 * p.backlash, 1e-7)
    lag = 0.0 if v == 0 else math.copysign(p.backlash + p.tau_backlash * abs(v) + w, v)
    phys = {"i_f": i_f, "xs": xs0, "vs": 0.0, "x": x0, "v": v, "x_load": x0 - lag}
    if "p12" in cm.state_names:
        phys["p12"] = float(eha.valve.p12(xs0, p.area * v, psr))
    if "p1" in cm.state_names:
        p12 = float(np.clip(load / p.area, -0.9 * psr, 0.9 * psr))
        phys["p1"], phys["p2"] = 0.5 * (psr + p12), 0.5 * (psr - p12)
    if FILTER_STATE in cm.state_names:  # pressure feedback settled: no HP output
        phys[FILTER_STATE] = phys.get("p12", float(eha.valve.p12(xs0, p.area * v, psr)))
    x = np.array([phys.get(n, 0.0) for n in cm.state_names]) / eha.x_scale()
    z = np.zeros(cm.nz)
    if cm.nz:
        z = np.asarray(eha.valve.alg_guess(xs0, p.area * v, psr), float).ravel()
    return x, z


def _solver(cm):
    """Cached Newton rootfinder on the row-scaled steady-state equations."""
    if "trim" in cm._sim:
        return cm._sim["trim"]
    n = cm.nx + cm.nz
    sym = ca.MX
    w = sym.sym("w", n)
    par = sym.sym("par", cm.nu + 1 + n + cm.np)  # u, jack velocity (scaled), row scales, p
    x, z = w[: cm.nx], w[cm.nx :]
    u, vs = par[: cm.nu], par[cm.nu]
    D, pm = par[cm.nu + 1 : cm.nu + 1 + n], par[cm.nu + 1 + n :]
    target = ca.DM.zeros(cm.nx, 1)
    for k in cm.moving:  # positions translate at v in steady motion
        target[k] = 1.0
    r = (
        ca.vertcat(cm.f(x, z, u, pm) - vs * target, cm.g(x, z, u, pm))
        if cm.nz
        else cm.f(x, z, u, pm) - vs * target
    )
    F = ca.Function("steady", [w, par], [D * r])
    J = ca.Function("steady_jac", [w, par], [ca.jacobian(r, w)])
    opts = {"error_on_fail": False, "abstol": 1e-12, "abstolStep": 1e-14, "max_iter": 60}
    solvers = (
        ca.rootfinder("trim", "newton", F, opts),
        ca.rootfinder(
            "trim_ls",
            "kinsol",
            F,
            {"error_on_fail": False, "strategy": "linesearch", "abstol": 1e-12, "max_iter": 200},
        ),
    )
    cm._sim["trim"] = (solvers, F, J)
    return cm._sim["trim"]


#: steady-state residual (row-normalised) above which an operating point is
#: taken as another model's (trim converges to < TRIM_TOL; rounding stays far below)
FOREIGN_TOL = 1e-6


def check_op(cm, eha, op) -> None:
    """Raise ValueError if ``op`` was not trimmed on a model like ``eha``
    (for a parametric point: at the same parameter values); ``cm``: the
    compiled model of ``eha`` (moved here from ``CompiledDAE.check_op``: the
    check needs trim's residual, and trim the compiled model)."""
    require("op", op, OperatingPoint, "an OperatingPoint from ehsvctl.trim")
    if (
        op.valve != eha.valve.name
        or np.size(op.x_scaled) != cm.nx
        or np.size(op.z_scaled) != cm.nz
    ):
        raise ValueError(
            f"operating point of valve law {op.valve} with "
            f"{np.size(op.x_scaled)} states does not belong to this EHA "
            f"({eha.valve.name}, {cm.nx} states); trim this EHA first"
        )
    if not np.array_equal(np.asarray(op.p, float), np.asarray(eha.p_values, float)):
        raise ValueError(
            "operating point was trimmed at other parameter values than this "
            "design point; trim this point first"
        )
    res = steady_residual(eha, op)
    if not res < FOREIGN_TOL:  # another parameter set, or a hand-edited point
        raise ValueError(
            f"operating point does not belong to this EHA: its steady-state residual "
            f"on this model is {res:.3g} (> {FOREIGN_TOL:g}); it was trimmed on another "
            "model or parameter set: trim this EHA first"
        )


def steady_residual(eha, op) -> float:
    """Max row-normalised residual of ``eha``'s steady-state equations at ``op``'s
    states and inputs (trim's own measure, rows scaled by the Jacobian there)."""
    cm = compiled(eha, "closed")
    _, F, J = _solver(cm)
    w = np.concatenate([np.asarray(op.x_scaled, float), np.asarray(op.z_scaled, float)])
    pv = np.asarray(eha.p_values, float)
    vs = op.v / eha.x_scale()[cm.ix]
    u = np.asarray(op.u, float)
    J0 = np.asarray(J(w, np.concatenate([u, [vs], np.ones(w.size), pv])))
    D = 1.0 / np.maximum(np.abs(J0).max(axis=1), 1e-12)
    return float(np.max(np.abs(np.asarray(F(w, np.concatenate([u, [vs], D, pv]))))))


#: jack-position tolerance [m] of ``trim(x=...)`` (the command's iteration)
HOLD_TOL = 1e-12


def trim(
    eha: EHA,
    com: float | None = None,
    load: float = 0.0,
    psr: float = 20e6,
    v: float = 0.0,
    *,
    x: float | None = None,
    max_wall_time: float | None = None,
) -> OperatingPoint:
    """Steady state of the EHA at constant inputs.

    Parameters
    ----------
    eha : ehsvctl.EHA
        The actuator (any valve law, incompressible or compressible).
    com : float, optional
        Position command [m]; default mid-stroke (or: see ``x``).
    x : float, optional
        Jack position to hold [m] instead of a command: the command that holds
        it (x_J + the steady error of this EHA's controller) is solved for, to
        ``HOLD_TOL``.  Every state of the point but the controller's is then
        independent of the controller's gains, so an actuator plant taken there
        serves any controller.
    load : float
        External load F_R [N] (+ opposes +x).
    psr : float
        Supply-return pressure P_SR [Pa].
    v : float
        Jack velocity [m/s]: 0 holds position; non-zero trims steady motion.
    max_wall_time : float, optional
        Wall-clock budget [s]; default: the enclosing one, else 30 s
        (:mod:`ehsvctl.guard`).  Past it: BudgetExceeded.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    ValueError
        Command outside the stroke, load beyond the stall force at that P_SR
        (message gives both), non-positive P_SR, or no converged steady state.
    """
    from ..eha import EHA

    require("eha", eha, EHA, "an ehsvctl.EHA")
    if x is not None:
        if com is not None:
            raise ValueError("give com (a command) or x (a jack position to hold), not both")
        return _hold(eha, _num("x", x, "m"), load, psr, v, max_wall_time)
    p = eha.params
    com = p.x_mid if com is None else _num("com", com, "m")
    load, psr, v = _num("load", load, "N"), _num("psr", psr, "Pa"), _num("v", v, "m/s")
    check_psr(psr, eha.valve, "psr")  # vapour pressure < P_SR <= 51.7 MPa
    check_params(eha)
    if not p.x_min < com < p.x_max:
        raise ValueError(
            f"com={com:g} m is outside the stroke ({p.x_min:g}, {p.x_max:g}) m; "
            "no steady state off the end-stops"
        )
    fmin, fmax = stall_force(eha, psr, v)
    if not fmin <= load <= fmax:
        what = "stall" if v == 0 else f"the force available at v = {v:g} m/s"
        raise ValueError(
            f"load F = {load:g} N exceeds {what} A*P12max = {fmin:g} .. {fmax:g} N at "
            f"P_SR = {psr / 1e6:g} MPa for valve law {eha.valve.name}; no steady state"
        )
    cm = compiled(eha, "closed")
    (newton, kinsol), F, J = _solver(cm)
    x0, z0 = _guess(eha, cm, com, load, psr, v)
    w0 = np.concatenate([x0, z0])
    u = cm.u_vector(com=com, load=load, psr=psr)
    S, pv = eha.x_scale(), np.asarray(eha.p_values, float)
    vs = v / S[cm.ix]
    if any(abs(S[k] - S[cm.ix]) > 0 for k in cm.moving):
        raise ValueError("moving position states must share the jack-position scale")
    J0 = np.asarray(J(w0, np.concatenate([u, [vs], np.ones(w0.size), pv])))
    D = 1.0 / np.maximum(np.abs(J0).max(axis=1), 1e-12)
    par = np.concatenate([u, [vs], D, pv])
    best: tuple[np.ndarray, float] | None = None
    with guard.budget("trim", eha.valve.name, max_wall_time) as b:
        for solver in (newton, kinsol):
            b.check()
            w = np.asarray(b.call(solver, w0, par)).ravel()
            finite = np.all(np.isfinite(w))
            res = float(np.max(np.abs(np.asarray(F(w, par))))) if finite else math.inf
            if best is None or res < best[1]:
                best = (w, res)
            if res < TRIM_TOL:
                break
    assert best is not None  # the first solver always sets it
    w, res = best
    if not res < TRIM_TOL:
        raise ValueError(
            f"no steady state found at com={com:g} m, load={load:g} N, "
            f"P_SR={psr / 1e6:g} MPa, v={v:g} m/s for valve law {eha.valve.name}: "
            f"Newton residual {res:.3g} > {TRIM_TOL:g}"
        )
    xsc, zsc = w[: cm.nx], w[cm.nx :]
    y = np.asarray(cm.y_all(xsc, zsc, u, pv)).ravel()
    outputs = {n: float(y[k]) for k, n in enumerate(cm.all_output_names)}
    states = {n: float(xsc[k] * S[k]) for k, n in enumerate(cm.state_names)}
    flags = kink_flags(eha, outputs, com, psr)
    return OperatingPoint(
        valve=eha.valve.name,
        com=com,
        load=load,
        psr=psr,
        v=v,
        states=states,
        outputs=outputs,
        x_scaled=xsc,
        z_scaled=zsc,
        u=u,
        residual=res,
        flags=flags,
        p=pv.copy(),
    )


def _hold(eha, x, load, psr, v, max_wall_time) -> OperatingPoint:
    """Trim at the command that holds the jack at ``x``: x_J = com - err with err
    set by the load and velocity (not by com, off the end stops), so
    com <- com + (x - x_J) converges in one or two steps."""
    p = eha.params
    if not p.x_min < x < p.x_max:
        raise ValueError(
            f"x={x:g} m is outside the stroke ({p.x_min:g}, {p.x_max:g}) m; "
            "no steady state off the end-stops"
        )
    com = x
    with guard.budget("trim", eha.valve.name, max_wall_time):
        for _ in range(8):
            op = trim(eha, com=com, load=load, psr=psr, v=v)
            miss = x - op.outputs["x"]
            if abs(miss) <= HOLD_TOL:
                return op
            com += miss
    raise ValueError(
        f"no command holds the jack at x={x:g} m (load={load:g} N, v={v:g} m/s, "
        f"valve law {eha.valve.name}): {abs(miss):.3g} m off after 8 steps"
    )
