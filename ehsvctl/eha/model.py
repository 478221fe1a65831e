"""The EHA as one CasADi graph: named, scaled states, inputs and outputs.

States (physical = ``x_scale`` * scaled):

========  =====================================  ==============
name      meaning                                scale
========  =====================================  ==============
i_f       first-stage equivalent current [A]     i_rated
xs        spool displacement [m]                 x_SM
vs        spool velocity [m/s]                   x_SM wn_sv
x         jack (rod) position x_J [m]            stroke
v         jack velocity [m/s]                    0.1 m/s
x_load    load-side position behind the play     stroke
p1, p2    absolute chamber pressures [Pa]        1e7 Pa
          (compressible only, every law)
p12_lp    pressure-feedback filter state [Pa]    1e7 Pa
          (only with k_pf != 0, ``controller``)
========  =====================================  ==============

HF, incompressible, adds the valve's algebraic unknowns ``z`` (scaled port
pressures) and is integrated with IDAS; everything else is an ODE (CVODES).

The graph is built from a parameter *view* ``p`` and a valve law ``v``: for a
plain :class:`EHA` these are its frozen parameters (floats), for a
:class:`~ehsvctl.eha.parametric.ParametricEHA` a proxy that returns a CasADi
symbol for each free parameter.  Component code therefore uses
:mod:`ehsvctl.valves._ops` (``fmax``, ``fabs``...), never Python ``max`` or
``if`` on a parameter value, so any field can be symbolic.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .._args import require
from ..valves import ValveLaw
from ..valves import _ops as op
from ..valves import valve as make_valve
from . import components as cp
from . import controller as ctl
from .params import EHAParams

if TYPE_CHECKING:
    from .results import SimResult
    from .scenario import Scenario


__all__ = ["EHA", "EHADae", "P_SCALE", "V_SCALE", "build_dae", "x_scales"]

#: ways to close the loop (see EHA.dae)
LOOPS = ("closed", "open", "current")
P_SCALE = 1e7  # Pa, pressure-state scale
V_SCALE = 0.1  # m/s, jack-velocity scale


@dataclass
class EHADae:
    """The symbolic EHA: columns ``x``, ``z``, ``u`` and right-hand sides.

    ``ode`` is d(scaled x)/dt, ``alg`` the algebraic residuals (empty for
    explicit laws), ``outputs`` physical expressions of (x, z, u).
    """

    x: ca.SX
    z: ca.SX
    u: ca.SX
    ode: ca.SX
    alg: ca.SX
    state_names: tuple[str, ...]
    alg_names: tuple[str, ...]
    input_names: tuple[str, ...]
    outputs: dict[str, Any] = field(default_factory=dict)
    x_scale: Any = None
    #: model parameters as symbols (empty column for a plain EHA)
    p: Any = None
    param_names: tuple[str, ...] = ()
    #: the state scales as an expression of ``p`` (numeric for a plain EHA)
    x_scale_expr: Any = None

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.outputs)

    def _args(self, with_p):
        names = ["x", "z", "u"] + (["p"] if with_p or self.param_names else [])
        syms = [self.x, self.z, self.u, self.p][: len(names)]
        return syms, names

    def function(self, with_p: bool = False) -> ca.Function:
        """``Function('eha', [x, z, u(, p)], [ode, alg])``; ``p`` is an input when
        the model has parameters or ``with_p``."""
        syms, names = self._args(with_p)
        return ca.Function("eha", syms, [self.ode, self.alg], names, ["ode", "alg"])

    def output_function(self, with_p: bool = False) -> ca.Function:
        """``Function('eha_out', [x, z, u(, p)], [y])``, y stacked in ``output_names``."""
        y = ca.vertcat(*self.outputs.values())
        syms, names = self._args(with_p)
        return ca.Function("eha_out", syms, [y], names, ["y"])

    def dae_dict(self) -> dict:
        """The ``casadi.integrator`` problem: x, u (, z, alg) (, p)."""
        d = {"x": self.x, "u": self.u, "ode": self.ode}
        if self.z.numel():
            d.update(z=self.z, alg=self.alg)
        if self.param_names:
            d["p"] = self.p
        return d


class EHA:
    """Position-controlled electrohydraulic actuator with a chosen valve law.

    Parameters
    ----------
    valve : str or ValveLaw
        One of ``ehsvctl.VALVE_MODELS`` (e.g. ``"C5"``) or a law instance.
    params : EHAParams, optional
        Complete EHA parameter set (default: the documented defaults).
    valve_params : dict, optional
        Overrides of the valve law's parameters (e.g. ``{"clk": 0.0}``).
    **overrides
        EHAParams field values replacing those of ``params``.

    Examples
    --------
    >>> import ehsvctl
    >>> eha = ehsvctl.EHA("C5", mass=200.0)
    >>> res = eha.simulate(ehsvctl.seed_scenario())
    >>> res.to_pandas().columns[:4].tolist()
    ['t', 'com', 'x', 'v']
    """

    #: numeric values of the model parameters (none for a plain EHA; a point of
    #: a ParametricEHA carries its vector here)
    p_values = np.zeros(0)

    def __init__(
        self,
        valve: str | ValveLaw = "C5",
        params: EHAParams | None = None,
        valve_params: dict | None = None,
        **overrides: Any,
    ) -> None:
        require("valve", valve, (str, ValveLaw), "a valve-law name or a ValveLaw")
        if valve_params is not None:
            require("valve_params", valve_params, Mapping, "a dict of valve-law parameters")
        if params is not None and not isinstance(params, EHAParams):
            raise ValueError(f"EHA params must be EHAParams, got {type(params).__name__}")
        if isinstance(valve, ValveLaw):
            if valve_params:
                valve = type(valve)(valve.params, **valve_params)
            self.valve = valve
        else:
            self.valve = make_valve(valve, **(valve_params or {}))
        if params is None:
            params = EHAParams.from_dict(overrides, where=" for EHA")
        elif overrides:
            params = params.replace(**overrides)
        self.params = params
        self._check_valve()
        #: identifies (law, valve params, EHA params) in the integrator cache
        self.cache_key: tuple = (self.valve.name, repr(self.valve.params), repr(self.params))
        self._dae: dict = {}

    @property
    def name(self) -> str:
        return self.valve.name

    @property
    def implicit(self) -> bool:
        """True where the model is a DAE (HF, incompressible): IDAS."""
        return (not self.valve.explicit) and not self.params.compressible

    def __repr__(self):
        mode = "compressible" if self.params.compressible else "incompressible"
        return f"EHA(valve={self.name!r}, {mode})"

    def _check_valve(self):
        v, p = self.valve, self.params
        if v.explicit:
            if p.compressible and not v.has_flow_form:
                from ..valves import FLOW_FORM_MODELS

                raise ValueError(
                    f"valve law {v.name} has no flow form (its P12 saturates "
                    "independently of flow), so it cannot drive compressible "
                    f"chambers; use {', '.join(FLOW_FORM_MODELS)}, or compressible=false"
                )
            return
        needed = (
            ("chamber_flows",)
            if p.compressible
            else ("n_alg", "alg_residual", "p12_from_alg", "alg_guess")
        )
        missing = [n for n in needed if not hasattr(v, n)]
        if missing:
            raise ValueError(
                f"valve law {v.name} lacks {', '.join(missing)} needed by the "
                "EHA; it is not usable in this mode yet"
            )

    # -- the graph ---------------------------------------------------------------
    def x_scale(self) -> np.ndarray:
        """Physical state = x_scale * scaled state (see the module table)."""
        return np.array(x_scales(self._layout(), self.valve), dtype=float)

    def _layout(self) -> Any:
        """The parameters that decide which states the graph has (``params``; a
        parametric point overrides it with its model's)."""
        return self.params

    def state_names(self) -> tuple[str, ...]:
        return state_names(self._layout(), self.valve)

    def dae(self, loop: str = "closed", sym: type[ca.SX] | type[ca.MX] = ca.SX) -> EHADae:
        """The symbolic model (built once per loop and symbol type, then cached).

        Parameters
        ----------
        loop : {"closed", "open", "current"}
            ``"closed"``: inputs (com, load, psr), current from Com - x_J.
            ``"open"``: inputs (err, load, psr), ``err`` replaces Com - x_J.
            ``"current"``: inputs (i, load, psr): the actuator driven by a given
            servo current (a twin fed with the measured current).
        sym : casadi.SX or casadi.MX
        """
        if loop not in LOOPS:
            raise ValueError(f"loop={loop!r}; allowed: 'closed', 'open' or 'current'")
        key = (loop, sym.__name__)
        if key not in self._dae:
            self._dae[key] = build_dae(self.params, self.valve, loop, sym)
        return self._dae[key]

    # -- initial values ------------------------------------------------------------
    def initial_state(
        self, x0: float = 0.0, load0: float = 0.0, psr0: float = 20e6
    ) -> tuple[np.ndarray, np.ndarray]:
        """Scaled (x, z) at rest at jack position ``x0``, valve at null.

        Pressure states start at the force balance P12 = F_R / A (bounded by
        the supply); HF's algebraic unknowns start at the valve's guess, then
        IDAS makes them consistent (``calc_ic``).
        """
        p, v = self.params, self.valve
        phys = [0.0, 0.0, 0.0, x0, 0.0, x0]
        z0 = np.zeros(0)
        p12_0 = float(np.clip(load0 / p.area, -psr0, psr0))
        if p.compressible:
            if v.explicit:
                phys += list(rest_pressures_explicit(p12_0, psr0, p.p_return))
            else:
                phys += list(self._rest_chamber_pressures(p12_0, psr0))
        elif not v.explicit:
            z0 = np.asarray(v.alg_guess(0.0, 0.0, psr0), dtype=float).ravel()
        phys += ctl.rest_states(p12_0, self._layout())
        return np.asarray(phys) / self.x_scale(), z0

    def alg_guess(self, x_scaled: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Initial z for IDAS at scaled state ``x_scaled`` and inputs ``u``.

        The valve's own guess at the current spool opening, flow A v and P_SR.
        """
        xsc = self.x_scale()
        names = self.state_names()
        xs = float(x_scaled[names.index("xs")] * xsc[names.index("xs")])
        v = float(x_scaled[names.index("v")] * xsc[names.index("v")])
        return np.asarray(
            self.valve.alg_guess(xs, self.params.area * v, float(u[2])), dtype=float
        ).ravel()

    def _rest_chamber_pressures(self, p12_0, psr0):
        """(P1, P2) at null spool with P1 - P2 = P12_0 and zero net valve flow."""
        if "rest" not in self._dae:
            self._dae["rest"] = rest_rootfinder(self.valve, ca.SX(0, 1))
        mean = float(self._dae["rest"](0.5 * psr0, [p12_0, psr0]))
        return mean + 0.5 * p12_0, mean - 0.5 * p12_0

    def with_params(self, **changes: Any) -> EHA:
        """The same actuator with some EHAParams fields changed (validated)."""
        return type(self)(self.valve, params=self.params.replace(**changes))

    # -- simulation -------------------------------------------------------------------
    def simulate(
        self,
        scenario: Scenario | None = None,
        t_end: float | None = None,
        dt: float = 1e-3,
        **options: Any,
    ) -> SimResult:
        """Simulate a scenario; see :func:`ehsvctl.eha.simulate.simulate`."""
        from .simulate import simulate

        if scenario is None:
            from .scenario import seed_scenario

            scenario = seed_scenario()
        return simulate(self, scenario, t_end=t_end, dt=dt, **options)


def chamber_flows(p, v, p1, p2, xs, psr):
    """(q1, q2) [m^3/s]: valve flow into chamber 1 and out of chamber 2 at
    absolute chamber pressures p1, p2.

    HF: its own four passages.  An explicit law with a flow form Q_J(x_S, P12,
    P_SR) describes a symmetric valve whose chamber-1 flow depends on P1 only
    and whose chamber-2 flow mirrors it, q2(P2) = q1(P_S + P_R - P2), so
    q1 = Q_J(x_S, 2 P1 - P_S - P_R), q2 = Q_J(x_S, P_S + P_R - 2 P2) (exact for
    the ideal four-way valve; with q1 = q2 it gives back P1 + P2 = P_S + P_R
    and the law itself), P_R = ``p_return``, P_S = P_R + P_SR.
    """
    if not v.explicit:
        return v.chamber_flows(p1, p2, xs, psr)
    total = 2.0 * p.p_return + psr
    return v.flow(xs, 2.0 * p1 - total, psr), v.flow(xs, total - 2.0 * p2, psr)


def rest_pressures_explicit(p12_0, psr0, p_return):
    """(P1, P2) at rest of an explicit law's chambers: mean P_R + P_SR / 2 (the
    mirror symmetry of :func:`chamber_flows`), difference ``p12_0``; numbers or
    CasADi expressions."""
    mean = p_return + 0.5 * psr0
    return mean + 0.5 * p12_0, mean - 0.5 * p12_0


def x_scales(p, v) -> list:
    """State scales of an EHA with parameters ``p`` and valve law ``v`` (floats,
    or CasADi expressions where ``p`` holds symbols)."""
    stroke = op.fmax(op.fabs(p.x_min), op.fabs(p.x_max))
    s = [p.i_rated, p.x_sm, p.x_sm * p.wn_sv, stroke, V_SCALE, stroke]
    if p.compressible:
        s += [P_SCALE, P_SCALE]
    return s + ctl.state_scales(p)


def state_names(p, v) -> tuple[str, ...]:
    names: tuple[str, ...] = ("i_f", "xs", "vs", "x", "v", "x_load")
    if p.compressible:
        names += ("p1", "p2")
    return names + ctl.state_names(p)


def build_dae(p, v, loop: str, sym=ca.SX, psym=None, param_names=()) -> EHADae:
    """The EHA graph for parameter view ``p`` and valve law ``v``.

    ``psym`` is the column of parameter symbols ``p`` refers to (None: a plain
    EHA, no parameters).
    """
    names = state_names(p, v)
    xsc = [s if op.is_symbolic(s) else float(s) for s in x_scales(p, v)]
    xs_sym = sym.sym("x", len(names))
    X = {n: xsc[k] * xs_sym[k] for k, n in enumerate(names)}
    u_names = (dict(closed="com", open="err", current="i")[loop], "load", "psr")
    u = sym.sym("u", 3)
    first, load, psr = u[0], u[1], u[2]
    # the controller sees the position transducer: x_J plus its bias (0 when healthy)
    err = first - (X["x"] + p.x_bias) if loop == "closed" else first

    xj, vj = X["x"], X["v"]
    z = sym(0, 1)
    alg = sym(0, 1)
    alg_names: tuple[str, ...] = ()
    extra_rates = []
    extra_out = {}
    if not p.compressible:
        q = p.area * vj
        if v.explicit:
            p12 = v.expr(X["xs"], q, psr)
        else:
            z = sym.sym("z", v.n_alg)
            alg = v.alg_residual(z, X["xs"], q, psr)
            p12 = v.p12_from_alg(z, psr)
            alg_names = tuple(f"z{k + 1}" for k in range(v.n_alg))
    else:
        v1, v2 = (ca.fmax(vol, 0.1 * p.v_dead) for vol in p.chamber_volumes(xj))
        p1, p2 = X["p1"], X["p2"]
        q1, q2 = chamber_flows(p, v, p1, p2, X["xs"], psr)
        p12 = p1 - p2
        q = 0.5 * (q1 + q2)
        # absolute chamber pressures through the mixture modulus (entrained air, vapour floor)
        extra_rates = [
            cp.chamber_rate(q1, vj, v1, p, 1.0, pa=p1),
            cp.chamber_rate(-q2, vj, v2, p, -1.0, pa=p2),
        ]
        extra_out = {"p1": p1, "p2": p2}
    # servo current (P + pressure feedback, controller.py) once P12 is known
    i = first if loop == "current" else ctl.servo_current(err, p12, X, p)
    d_if, d_xs, d_vs = cp.ehsv_rhs(i, X["i_f"], X["xs"], X["vs"], p)
    force = p.area * p12 - load - cp.friction_force(vj, p) - cp.end_stop_force(xj, vj, p)
    rates = [d_if, d_xs, d_vs, vj, force / p.mass, cp.backlash_rate(xj, X["x_load"], p)]
    rates += extra_rates + ctl.filter_rates(p12, X, p)
    ode = ca.vertcat(*[r / xsc[k] for k, r in enumerate(rates)])
    outputs = {
        "x": xj,
        "v": vj,
        "xs": X["xs"],
        "p12": p12,
        "q": q,
        "i": i,
        "i_f": X["i_f"],
        "vs": X["vs"],
        "x_load": X["x_load"],
        "f_fric": cp.friction_force(vj, p),
    }
    outputs.update(extra_out)
    if psym is None:
        psym = sym(0, 1)
        x_scale = np.array(xsc, dtype=float)
        scale_expr = x_scale
    else:
        scale_expr = ca.vertcat(*xsc)
        x_scale = None
    return EHADae(
        x=xs_sym,
        z=z,
        u=u,
        ode=ode,
        alg=alg,
        state_names=names,
        alg_names=alg_names,
        input_names=u_names,
        outputs=outputs,
        x_scale=x_scale,
        p=psym,
        param_names=tuple(param_names),
        x_scale_expr=scale_expr,
    )


def rest_rootfinder(law, psym) -> ca.Function:
    """Newton on zero net valve flow at null spool: the mean chamber pressure
    ``pm`` (P1, P2 = pm +- p12_0 / 2) from parameters ``[p12_0, psr0, psym]``."""
    pm, a = ca.SX.sym("pm"), ca.SX.sym("a", 2)
    q1, q2 = law.chamber_flows(pm + 0.5 * a[0], pm - 0.5 * a[0], 0.0, a[1])
    res = ca.Function("rest_res", [pm, ca.vertcat(a, psym)], [(q1 - q2) * 1e4])
    return ca.rootfinder("rest", "newton", res, {"error_on_fail": False})
