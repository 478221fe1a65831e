"""The EHA graph with parameters as CasADi symbols: one build, many design points.

A :class:`ParametricEHA` is built from an :class:`~ehsvctl.eha.model.EHA` (the
nominal point: valve law, every parameter value) and a list of *free* names:
any :class:`~ehsvctl.eha.params.EHAParams` field and any field of the valve
law's parameters.  Its DAE is the very graph a plain EHA builds
(:func:`~ehsvctl.eha.model.build_dae`), read through a small proxy that
returns a symbol for a free field and the float otherwise; derived quantities
(``k_sv``, ``chamber_volumes``, the state scales) are evaluated through the
same proxy, so they are expressions of the parameters too.  The parameters
enter the integrator as its ``p`` input, the scaled ODE is the same function
as the per-point model's, and results agree with a plain ``EHA`` at the same
point and solver settings to rounding (tested to 1e-9 relative).

:meth:`ParametricEHA.at` gives an :class:`EHAPoint`: an ``EHA`` at concrete
values (validated ranges, numeric helpers such as the initial state and HF's
algebraic guess) that shares the parametric graph and its cached integrators.
Everything that accepts an ``EHA`` (``simulate``, ``trim``, ``linearize``,
``loop_transfer``, the sine dwell) accepts a point, without a rebuild.

Structural switches (``compressible``, the valve law) cannot be free: they
change the graph.  Every other field of the shipped laws can, HF included: its
DAE uses only the port-continuity residuals and chamber flows, pure
expressions of its parameters (its closed-form guess and rootfinder ``expr``
are numeric helpers, evaluated on the concrete point).
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .model import EHA, LOOPS, build_dae, rest_rootfinder

if TYPE_CHECKING:
    from ..valves import ValveLaw
    from .model import EHADae
    from .params import EHAParams
    from .results import SimResult
    from .scenario import Scenario


__all__ = ["ParametricEHA", "EHAPoint", "free_names"]

#: fields that change the graph's structure, never free
STRUCTURAL = ("compressible",)


class _View:
    """Parameter view: a symbol for a free field, the base value otherwise.

    Properties and methods of the base class (``k_sv``, ``chamber_volumes``)
    are evaluated on the view, so derived quantities follow the symbols.
    """

    def __init__(self, base, symbols: Mapping):
        self._base = base
        self._symbols = dict(symbols)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        if name in self._symbols:
            return self._symbols[name]
        attr = getattr(type(self._base), name, None)
        if isinstance(attr, property) and attr.fget is not None:
            return attr.fget(self)
        if isinstance(attr, types.FunctionType):
            return types.MethodType(attr, self)
        return getattr(self._base, name)


def _law_view(valve, symbols):
    """A copy of the valve law whose ``params`` is a view (symbols for free fields)."""
    law = object.__new__(type(valve))
    law.__dict__["params"] = _View(valve.params, symbols)
    return law


_K_PF = ca.SX.sym("k_pf")  # marks the gain symbolic in a point's layout

#: pressure-feedback fields: no graph of their own while k_pf = 0 and fixed
PRESSURE_FEEDBACK = ("k_pf", "w_pf")


def free_names(eha: EHA, *, feedback: bool = False) -> dict[str, str]:
    """Names that can be free parameters of ``eha``: name -> ``"eha"`` or ``"valve"``.

    Every field but the structural ones.  ``feedback=False`` leaves out the
    pressure feedback's fields where ``k_pf == 0`` (the parameters of the graph
    as built, e.g. for an export); ``feedback=True`` keeps them: a free ``k_pf``
    builds the filter state even where the nominal gain is 0 (at ``k_pf = 0``
    that state is fed back with zero gain: the trajectory without it).
    """
    fixed: tuple[str, ...] = STRUCTURAL
    if not feedback and eha.params.k_pf == 0.0:
        fixed += PRESSURE_FEEDBACK
    out = {f.name: "eha" for f in dataclasses.fields(eha.params) if f.name not in fixed}
    for f in dataclasses.fields(eha.valve.params):
        out[f.name] = "both" if f.name in out else "valve"
    return out


class ParametricEHA:
    """An EHA whose chosen parameters are symbols of one compiled model.

    Parameters
    ----------
    eha : EHA or str
        The nominal actuator (or a valve-law name, with ``**kwargs`` as for
        :class:`~ehsvctl.eha.model.EHA`).  Parameters that are not free keep
        its values.
    free : sequence of str
        Free parameter names: ``EHAParams`` fields and valve-law fields
        (``"valve.<name>"`` or ``"eha.<name>"`` where a name is in both).

    Examples
    --------
    >>> import ehsvctl
    >>> pm = ehsvctl.ParametricEHA(ehsvctl.EHA("C5"), ["mass", "kp", "clk"])
    >>> pm.free
    ('mass', 'kp', 'clk')
    >>> res = pm.simulate(dict(mass=450.0, clk=1e-12))
    >>> round(float(res["x"][-1]) * 1e3, 1)  # x_J at the end of the seed scenario [mm]
    18.2
    >>> op = ehsvctl.trim(pm.at(mass=450.0), com=0.01)
    >>> round(float(op["x"]) * 1e3, 3)  # held at the command [mm]
    10.0
    """

    def __init__(self, eha: EHA | str = "C5", free: Iterable[str] = (), **kwargs: Any) -> None:
        if not isinstance(eha, EHA):
            eha = EHA(eha, **kwargs)
        elif kwargs:
            raise ValueError("give either an EHA or a valve name with EHA keyword arguments")
        if isinstance(eha, EHAPoint):
            raise ValueError("build a ParametricEHA from a plain EHA, not from a point of one")
        if isinstance(free, str):
            free = [free]
        self.nominal = eha
        allowed = free_names(eha, feedback=True)
        names, where = [], {}
        for raw in free:
            kind, _, name = raw.rpartition(".") if "." in str(raw) else ("", "", raw)
            if name in STRUCTURAL:
                raise ValueError(
                    f"parameter {name!r} changes the model's structure and cannot be free; "
                    "build one ParametricEHA per value"
                )
            if name not in allowed or kind not in ("", "eha", "valve"):
                raise ValueError(
                    f"unknown parameter {raw!r} for a parametric {eha.name} EHA; allowed: "
                    f"{', '.join(sorted(allowed))}"
                )
            side = allowed[name]
            if side == "both":
                if not kind:
                    raise ValueError(
                        f"parameter {name!r} names an EHA and a valve-law field; "
                        f"write 'eha.{name}' or 'valve.{name}'"
                    )
                side = kind
            elif kind and kind != side:
                raise ValueError(f"parameter {raw!r}: {name!r} is a {side} field")
            if name in where:
                raise ValueError(f"parameter {name!r} is listed twice")
            names.append(name)
            where[name] = side
        self.free: tuple[str, ...] = tuple(names)
        self._side = where
        self.cache_key = ("parametric", *eha.cache_key, self.free)
        self._dae: dict = {}
        self._rest: ca.Function | None = None
        self._siblings: dict = {}

    # -- description ----------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.nominal.name

    @property
    def implicit(self) -> bool:
        return self.nominal.implicit

    def __repr__(self):
        return f"ParametricEHA({self.nominal!r}, free={list(self.free)})"

    def nominal_values(self) -> dict[str, float]:
        """Free parameter values of the nominal EHA (SI)."""
        eha = self.nominal
        return {
            n: float(getattr(eha.params if s == "eha" else eha.valve.params, n))
            for n, s in self._side.items()
        }

    def values(self, values: Mapping | None = None, **kw: float) -> dict[str, float]:
        """All free values: nominal ones updated by ``values``/keywords (unknown
        or non-free names raise ValueError)."""
        given = {**(values or {}), **kw}
        bad = sorted(set(given) - set(self.free))
        if bad:
            raise ValueError(
                f"parameter(s) {', '.join(bad)} not free in this model; "
                f"free: {', '.join(self.free) or 'none'}"
            )
        out = self.nominal_values()
        out.update({k: float(v) for k, v in given.items()})
        return out

    def p_vector(self, values: Mapping | None = None, **kw: float) -> np.ndarray:
        """The parameter vector (in ``free`` order) the compiled model takes."""
        vals = self.values(values, **kw)
        return np.array([vals[n] for n in self.free], dtype=float)

    # -- the graph --------------------------------------------------------------------
    def _views(self, sym):
        psym = sym.sym("p", len(self.free))
        eha_syms = {n: psym[k] for k, n in enumerate(self.free) if self._side[n] == "eha"}
        valve_syms = {n: psym[k] for k, n in enumerate(self.free) if self._side[n] == "valve"}
        view = _View(self.nominal.params, eha_syms)
        law = _law_view(self.nominal.valve, valve_syms)
        return psym, view, law

    def dae(self, loop: str = "closed", sym: type[ca.SX] | type[ca.MX] = ca.SX) -> EHADae:
        """The symbolic model with ``p`` (free parameters, in ``free`` order) as a
        column; ``x_scale_expr`` gives the state scales as an expression of ``p``
        (``x_scale`` is the nominal point's)."""
        if loop not in LOOPS:
            raise ValueError(f"loop={loop!r}; allowed: 'closed', 'open' or 'current'")
        key = (loop, sym.__name__)
        if key not in self._dae:
            psym, view, law = self._views(sym)
            try:
                m = build_dae(view, law, loop, sym, psym=psym, param_names=self.free)
            except (RuntimeError, TypeError) as exc:
                raise ValueError(
                    f"a {self.name} EHA cannot take {', '.join(self.free)} as symbols: "
                    f"{str(exc).strip().splitlines()[-1]}"
                ) from None
            self._dae[key] = dataclasses.replace(m, x_scale=self.nominal.x_scale())
        return self._dae[key]

    def inert(self) -> tuple[str, ...]:
        """Free names that no equation, output or state scale of the model depends
        on: changing them changes no run (``beta`` on the rigid plant, ``w_pf``
        while ``k_pf`` is 0 and fixed)."""
        m = self.dae()
        graph = ca.vertcat(m.ode, m.alg, *[ca.SX(v) for v in m.outputs.values()])
        scale = ca.SX(m.x_scale_expr)
        return tuple(
            n
            for k, n in enumerate(self.free)
            if not (ca.depends_on(graph, m.p[k]) or ca.depends_on(scale, m.p[k]))
        )

    def rest_solver(self) -> ca.Function:
        """Newton solve of the mean chamber pressure at rest (compressible HF),
        parameters ``[p12_0, psr0, p]``; built once."""
        if self._rest is None:
            psym, _, law = self._views(ca.SX)
            self._rest = rest_rootfinder(law, psym)
        return self._rest

    # -- points -------------------------------------------------------------------------
    def at(self, values: Mapping | None = None, **kw: float) -> EHAPoint:
        """The design point at ``values`` (an EHA sharing this compiled model).

        Ranges and cross-field rules are checked as for a plain EHA
        (ValueError naming the parameter).
        """
        vals = self.values(values, **kw)
        eha = self.nominal
        ev = {n: v for n, v in vals.items() if self._side[n] == "eha"}
        vv = {n: v for n, v in vals.items() if self._side[n] == "valve"}
        params = eha.params.replace(**ev) if ev else eha.params
        valve = type(eha.valve)(eha.valve.params.replace(**vv)) if vv else eha.valve
        return EHAPoint(self, valve, params, np.array([vals[n] for n in self.free], float))

    def simulate(
        self, values: Mapping | None = None, scenario: Scenario | None = None, **options: Any
    ) -> SimResult:
        """Simulate the point at ``values``; see :func:`ehsvctl.eha.simulate.simulate`."""
        return self.at(values).simulate(scenario, **options)


class EHAPoint(EHA):
    """One design point of a :class:`ParametricEHA`.

    A full ``EHA`` (``params``, ``valve``, ``simulate``...) at concrete values,
    whose graph is the parametric model's: ``cache_key`` is the model's, so
    integrators and compiled functions are shared by every point, and
    ``p_values`` is the point's parameter vector.
    """

    def __init__(
        self, model: ParametricEHA, valve: ValveLaw, params: EHAParams, p_values: np.ndarray
    ) -> None:
        self.valve = valve
        self.params = params
        self._check_valve()
        self.model = model
        self.p_values = p_values
        self.cache_key = model.cache_key
        self._dae = {}

    def _layout(self) -> Any:
        # a free k_pf builds the filter state whatever this point's gain (0 included)
        if "k_pf" in self.model.free:
            return _View(self.params, {"k_pf": _K_PF})
        return self.params

    def __repr__(self):
        vals = ", ".join(f"{n}={v:g}" for n, v in zip(self.model.free, self.p_values, strict=True))
        return f"EHAPoint({self.name!r}, {vals})"

    def dae(self, loop: str = "closed", sym: type[ca.SX] | type[ca.MX] = ca.SX) -> EHADae:
        """The parametric model's graph, with this point's numeric ``x_scale``."""
        key = (loop, sym.__name__)
        if key not in self._dae:
            m = self.model.dae(loop, sym)
            self._dae[key] = dataclasses.replace(m, x_scale=self.x_scale())
        return self._dae[key]

    def with_params(self, **changes: Any) -> EHA:
        """The same design with EHA fields changed: a point of the same model where
        every changed field is free, else of a sibling model (the nominal EHA with
        those changes, same free names; built once per change set)."""
        vals = dict(zip(self.model.free, self.p_values, strict=True))
        if set(changes) <= set(self.model.free):
            return self.model.at({**vals, **changes})
        fixed = {k: v for k, v in changes.items() if k not in self.model.free}
        key = tuple(sorted(fixed.items()))
        sib = self.model._siblings.get(key)
        if sib is None:
            sib = ParametricEHA(self.model.nominal.with_params(**fixed), self.model.free)
            self.model._siblings[key] = sib
        free = {k: v for k, v in changes.items() if k in self.model.free}
        return sib.at({**vals, **free})

    def _rest_chamber_pressures(self, p12_0, psr0):
        par = np.concatenate([[p12_0, psr0], self.p_values])
        mean = float(self.model.rest_solver()(0.5 * psr0, par))
        return mean + 0.5 * p12_0, mean - 0.5 * p12_0
