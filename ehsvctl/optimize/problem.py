"""One NLP of a spec: variables, objective and constraints as CasADi MX.

The solver's variables are the free parameters mapped to [0, 1] (linearly,
or logarithmically for a range of 30x or more).  The objective and every
constraint are expressions of them: trajectory metrics through the chained
integrators (:mod:`.simgraph`), envelope metrics through the plants' frequency
responses (:mod:`.margins`; plants that depend on the design through the
trimmed, linearised parametric model, :mod:`.plantgraph`), design metrics in
closed form.  :meth:`Problem.solver` is a CasADi ``nlpsol`` with IPOPT and
a limited-memory Hessian (exact first derivatives, no second-order
sensitivities through the integrator).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .catalog import CONTROLLER, DESIGN, kind_of  # CONTROLLER: public here too
from .spec import Bound, OptimizeSpec

__all__ = ["Problem", "CONTROLLER"]

#: the controller's fields: a design free in these alone keeps the plants fixed
#: placeholder pressure-feedback gain of the simulated model while k_pf is free and
#: 0 in [eha] (the filter state must exist; the value itself is the free symbol's)
_PF_NOMINAL = 1e-12


@dataclass
class _Row:
    name: str
    expr: ca.MX
    lo: float
    hi: float


class Problem:
    """The NLP of ``spec`` (``objective`` index ``k``; ``eps``: bound on the
    other objective for an epsilon-constraint Pareto point)."""

    def __init__(
        self, spec: OptimizeSpec, k: int = 0, eps: float | None = None, plants=None
    ) -> None:
        self.spec = spec
        self.z = ca.MX.sym("z", len(spec.design))
        self.values = {d.name: d.from_unit(self.z[i]) for i, d in enumerate(spec.design)}
        self._sim: Any = None
        #: fixed plants (points, LoopSet), reusable by another problem of the spec
        self._loops = plants
        self._graph: Any = None
        self._scales: dict[str, float] = {}
        self.rows: list[_Row] = []
        self.k = k
        self.objective = self.metric(spec.objectives[k], smooth=True)
        self.sign = 1.0 if spec.senses[k] == "min" else -1.0
        for b in spec.constraints:
            self._bound(b)
        if eps is not None:
            other = 1 - k
            o = spec.objectives[other]
            self._bound(
                Bound(o, None, eps) if spec.senses[other] == "min" else Bound(o, eps, None)
            )

    # -- pieces -----------------------------------------------------------------------
    def value(self, name: str):
        """A parameter's value: the free symbol, else the fixed one."""
        if name in self.values:
            return self.values[name]
        p = self.spec.params
        if hasattr(p, name):
            return float(getattr(p, name))
        vp = self.law().params
        return float(getattr(vp, name))

    def law(self):
        from ..valves import valve as make_valve

        v = self.spec.valves[0]
        return make_valve(v, **self.spec.valve_params.get(v, {}))

    def sim(self):
        """The scenario run of the first valve law (built on first use)."""
        if self._sim is None:
            from ..eha import EHA
            from ..eha.parametric import ParametricEHA
            from .simgraph import SimGraph

            spec = self.spec
            p = spec.params
            if set(spec.free) & {"k_pf", "w_pf"} and p.k_pf == 0.0:
                p = p.replace(k_pf=_PF_NOMINAL)
            v = spec.valves[0]
            eha = EHA(v, params=p, valve_params=spec.valve_params.get(v))
            pm = ParametricEHA(
                eha, [f"{d.side}.{d.name}" if d.side == "valve" else d.name for d in spec.design]
            )
            P = ca.vertcat(*[self.values[n] for n in pm.free])
            self._sim = SimGraph(pm, P, spec.the_scenario(), spec.dt)
        return self._sim

    def loops(self):
        """The envelope's loop graph (plants fixed, or as functions of the design)."""
        from .margins import LoopGraph

        if self._graph is None:
            from .plantgraph import plant_responses

            Hx, Hp, omega = plant_responses(self, self._loops)
            kp, k_pf, w_pf = (self.value(n) for n in CONTROLLER)
            self._graph = LoopGraph(Hx, Hp, omega, kp, k_pf, w_pf)
        return self._graph

    def scale(self, name: str) -> float:
        """A typical magnitude of ``name`` (constraint and KS scaling)."""
        return {
            "track_nrmse": 1.0,
            "x_max": 0.01,
            "x_min": 0.01,
            "v_max": 0.1,
            "p12_max": 1e7,
            "overshoot": 1e-3,
            "settling_time": 0.1,
            "stall_force": 1e4,
            "no_load_speed": 0.1,
        }.get(name, 1.0)

    def metric(self, name: str, smooth: bool = False):
        kind = kind_of(name)
        if kind == "trajectory":
            return self.sim().smooth(name, self.scale(name))
        if kind == "design":
            return self._design(name)
        raise ValueError(f"{name} has no smooth value; use it as a constraint")

    def _design(self, name):
        if name not in DESIGN:
            return self.value(name)
        from ..eha.parametric import _law_view

        law = self.law()
        syms = {
            n: self.values[n]
            for n in self.values
            if hasattr(law.params, n) and not hasattr(self.spec.params, n)
        }
        view = _law_view(law, syms)
        area, x_sm, psr = self.value("area"), self.value("x_sm"), self.spec.psr
        if name == "stall_force":
            return area * view.law(x_sm, 0.0, psr)
        if not law.has_flow_form:
            raise ValueError(f"no_load_speed needs a valve law with a flow form, not {law.name}")
        return view.flow(x_sm, 0.0, psr) / area

    def _bound(self, b: Bound) -> None:
        kind = kind_of(b.metric)
        n = b.metric
        if n in ("gm_db", "pm_deg"):
            if n == "pm_deg":
                return  # held with gm_db as one disc
            from .margins import margin_disc

            pm = next(x.lo for x in self.spec.constraints if x.metric == "pm_deg")
            c, r = margin_disc(float(b.lo), float(pm))  # type: ignore[arg-type]
            self.rows.append(_Row("gm_db,pm_deg", self.loops().disc(c, r), 0.0, np.inf))
        elif n == "disk_margin":
            from .margins import disk_disc

            c, r = disk_disc(float(b.lo))  # type: ignore[arg-type]
            self.rows.append(_Row(n, self.loops().disc(c, r), 0.0, np.inf))
        elif n == "bandwidth":
            if b.hi is not None:
                raise ValueError("bandwidth takes a min bound only (the loop's speed)")
            self.rows.append(_Row(n, self.loops().bandwidth(b.lo), 0.0, np.inf))
        elif kind == "trajectory":
            self._trajectory(b)
        else:
            e = self._design(n) / self.scale(n)
            s = self.scale(n)
            lo = -np.inf if b.lo is None else b.lo / s
            hi = np.inf if b.hi is None else b.hi / s
            self.rows.append(_Row(n, e, lo, hi))

    def _trajectory(self, b: Bound) -> None:
        """Exact sample-wise rows where the bound is on the 'all samples' side,
        the smooth value otherwise."""
        sim, n, s = self.sim(), b.metric, self.scale(b.metric)
        self._sim_rows = True
        upper_all = n != "x_min"  # a max over time: 'max <= hi' holds sample by sample
        if n == "track_nrmse":
            e = sim.track_nrmse() / s
            self.rows.append(
                _Row(
                    n,
                    e,
                    -np.inf if b.lo is None else b.lo / s,
                    np.inf if b.hi is None else b.hi / s,
                )
            )
            return
        exact = b.hi if upper_all else b.lo
        if exact is not None:
            e = sim.samples(n, exact if upper_all else -exact)
            # settling rows are squared distances [m^2]: scaled by (1 mm)^2
            self.rows.append(_Row(n, e / (1e-6 if n == "settling_time" else s), -np.inf, 0.0))
        other = b.lo if upper_all else b.hi
        if other is not None:
            e = sim.smooth(n, s) / s
            lo, hi = (other / s, np.inf) if upper_all else (-np.inf, other / s)
            self.rows.append(_Row(n, e, lo, hi))

    def sim_in_constraints(self) -> bool:
        """Whether a constraint row runs the scenario (each g evaluation simulates)."""
        return bool(getattr(self, "_sim_rows", False))

    # -- the NLP ------------------------------------------------------------------------
    def nlp(self):
        g = ca.vertcat(*[r.expr for r in self.rows]) if self.rows else ca.MX(0, 1)
        lbg = (
            np.concatenate([np.full(r.expr.numel(), r.lo) for r in self.rows])
            if self.rows
            else np.zeros(0)
        )
        ubg = (
            np.concatenate([np.full(r.expr.numel(), r.hi) for r in self.rows])
            if self.rows
            else np.zeros(0)
        )
        return g, lbg, ubg

    def functions(self):
        """CasADi Functions z -> objective, z -> constraints (for values at a point)."""
        g, _, _ = self.nlp()
        return ca.Function("f", [self.z], [self.objective]), ca.Function("g", [self.z], [g])

    def solver(self, f_scale: float, max_iter: int = 60, tol: float = 1e-5):
        g, lbg, ubg = self.nlp()
        opts: dict[str, Any] = {
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.max_iter": max_iter,
            "ipopt.tol": tol,
            "ipopt.constr_viol_tol": 1e-7,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 3,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.mu_strategy": "adaptive",
            "print_time": False,
            # forward sensitivities through the integrator: a few parameters, where
            # CasADi's default weighting picked the adjoint (2-3x slower here)
            "oracle_options": {"ad_weight": 0.0, "ad_weight_sp": 0.0},
        }
        nlp = {"x": self.z, "f": self.sign * self.objective / f_scale, "g": g}
        return ca.nlpsol("optimize", "ipopt", nlp, opts), lbg, ubg
