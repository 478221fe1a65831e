"""The optimisation problem as data: a TOML spec, validated once.

Shape (every table but ``[optimize]`` and ``[design]`` optional)::

    [optimize]
    valve = "C5"                  # or "HF", or a list: the optimum is checked on each
    objective = "track_nrmse"     # a metric (docs/optimize.md), or two: a Pareto front
    sense = "min"                 # or "max" (one per objective)
    starts = 4                    # multi-start count (the CLI's --starts wins)
    pareto_points = 7             # epsilon-constraint levels of a two-objective front
    psr = 20e6                    # Pa: supply of the design metrics (stall_force, ...)
    dt = 1e-3                     # s: output grid of the scenario's trajectory metrics
    [eha]                         # fixed parameters, as in a params file
    compressible = true
    [design]                      # free parameters, SI bounds
    kp = { range = [0.5, 10.0] }  # optional: start = 2.0, scale = "log" | "linear"
    [constraints]                 # metric = { min = .. } and/or { max = .. }
    gm_db = { min = 6.0 }
    [scenario]                    # the bench's format (default: the seed scenario)
    [envelope]                    # the tune envelope's keys (default: tune's, on ``valve``)
    [valve.C5]                    # valve-law parameter overrides, as in a tune config

Errors are ValueErrors naming the table and key (TypeError for a wrong type).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._params import load_toml
from .catalog import check_metric, design_fields

if TYPE_CHECKING:
    from ..eha import EHAParams, Scenario
    from ..linear.envelope import Envelope

__all__ = ["OptimizeSpec", "DesignVar", "Bound", "load_spec", "MAX_STARTS"]

_TABLES = ("optimize", "eha", "design", "constraints", "scenario", "envelope", "valve")
_OPT_KEYS = ("valve", "objective", "sense", "starts", "pareto_points", "psr", "dt")
MAX_STARTS = 64


@dataclass(frozen=True)
class DesignVar:
    """A free parameter: ``name``, SI bounds ``lo < hi``, ``scale`` ("linear"/"log"),
    optional ``start``, and ``side`` ("eha" or "valve": whose field it is)."""

    name: str
    lo: float
    hi: float
    scale: str = "linear"
    start: float | None = None
    side: str = "eha"

    def to_unit(self, v: float) -> float:
        """SI value -> [0, 1] (the solver's variable)."""
        if self.scale == "log":
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    def from_unit(self, z):
        """[0, 1] -> SI (numbers or CasADi expressions)."""
        if self.scale == "log":
            import casadi as ca

            lo, hi = math.log(self.lo), math.log(self.hi)
            return (
                ca.exp(lo + z * (hi - lo))
                if not isinstance(z, float)
                else math.exp(lo + z * (hi - lo))
            )
        return self.lo + z * (self.hi - self.lo)


@dataclass(frozen=True)
class Bound:
    """A constraint ``lo <= metric <= hi`` (either may be None)."""

    metric: str
    lo: float | None = None
    hi: float | None = None


@dataclass(frozen=True)
class OptimizeSpec:
    """A validated optimisation problem (see the module docstring for the TOML)."""

    valves: tuple[str, ...]
    objectives: tuple[str, ...]
    senses: tuple[str, ...]
    params: EHAParams
    design: tuple[DesignVar, ...]
    constraints: tuple[Bound, ...] = ()
    scenario: Scenario | None = None
    envelope: Envelope | None = None
    valve_params: dict = field(default_factory=dict)
    starts: int = 4
    pareto_points: int = 7
    psr: float = 20e6
    dt: float = 1e-3
    source: str = ""

    @property
    def free(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.design)

    def with_starts(self, n: int) -> OptimizeSpec:
        return dataclasses.replace(self, starts=_int("starts", n, 1, MAX_STARTS, "--starts"))

    def the_envelope(self) -> Envelope:
        """``[envelope]``, or the tune envelope on this spec's valve laws."""
        from ..linear.envelope import Envelope

        if self.envelope is not None:
            return self.envelope
        return Envelope(models=self.valves)

    def the_scenario(self) -> Scenario:
        from ..eha import seed_scenario

        return self.scenario or seed_scenario()


def _int(name, v, lo, hi, where):
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"{where} {name} = {v!r} must be an integer in [{lo}, {hi}]")
    if not lo <= v <= hi:
        raise ValueError(f"{where} {name} = {v}; allowed: {lo} .. {hi}")
    return v


def _num(v, where):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"{where} = {v!r} must be a number (SI)")
    if not math.isfinite(v):
        raise ValueError(f"{where} = {v!r}; allowed: a finite number (SI)")
    return float(v)


def _names(v, where, allowed=None, unique=True) -> tuple[str, ...]:
    vals = (v,) if isinstance(v, str) else v
    if (
        not isinstance(vals, (list, tuple))
        or not vals
        or not all(isinstance(s, str) for s in vals)
    ):
        raise TypeError(f"{where} = {v!r} must be a name or a list of names")
    if allowed is not None:
        bad = [s for s in vals if s not in allowed]
        if bad:
            raise ValueError(f"{where}: {', '.join(bad)} unknown; allowed: {', '.join(allowed)}")
    if unique and len(set(vals)) != len(vals):
        raise ValueError(f"{where} = {v!r} lists a name twice")
    return tuple(vals)


def _design(table, params, valves, valve_params, where) -> tuple[DesignVar, ...]:
    if not isinstance(table, dict) or not table:
        raise ValueError(
            f"{where} [design]: give at least one free parameter = {{ range = [lo, hi] }}"
        )
    fields = design_fields(params, valves[0], valve_params.get(valves[0]))
    out = []
    for name, d in table.items():
        w = f"{where} [design] {name}"
        if name not in fields:
            raise ValueError(
                f"{w}: unknown or structural parameter; allowed: {', '.join(sorted(fields))}"
            )
        side, meta = fields[name]
        if not isinstance(d, dict):
            raise TypeError(f"{w} = {d!r} must be a table {{ range = [lo, hi] }}")
        bad = sorted(set(d) - {"range", "start", "scale"})
        if bad:
            raise ValueError(f"{w}: unknown key(s) {', '.join(bad)}; allowed: range, start, scale")
        rng = d.get("range")
        if not (isinstance(rng, list) and len(rng) == 2):
            raise ValueError(f"{w}.range = {rng!r}; allowed: [lo, hi] in {meta['unit']}")
        lo, hi = (_num(v, f"{w}.range") for v in rng)
        plo, phi = meta["lo"], meta["hi"]
        lo_ok = lo > plo if meta.get("lo_open") else lo >= plo
        hi_ok = hi < phi if meta.get("hi_open") else hi <= phi
        if not (lo < hi and lo_ok and hi_ok):
            raise ValueError(
                f"{w}.range = [{lo:g}, {hi:g}]; allowed: lo < hi inside the parameter's range "
                f"[{plo:g}, {phi:g}] {meta['unit']}"
            )
        scale = d.get("scale", "log" if lo > 0 and hi / lo >= 30 else "linear")
        if scale not in ("linear", "log") or (scale == "log" and lo <= 0):
            raise ValueError(f"{w}.scale = {scale!r}; allowed: 'linear', 'log' (log needs lo > 0)")
        start = d.get("start")
        if start is not None:
            start = _num(start, f"{w}.start")
            if not lo <= start <= hi:
                raise ValueError(f"{w}.start = {start:g}; allowed: inside [{lo:g}, {hi:g}]")
        out.append(DesignVar(name, lo, hi, scale, start, side))
    return tuple(out)


def _constraints(table, where) -> tuple[Bound, ...]:
    if not isinstance(table, dict):
        raise TypeError(f"{where} [constraints] must be a table of metric = {{ min, max }}")
    out = []
    for name, d in table.items():
        w = f"{where} [constraints] {name}"
        check_metric(name, w, role="constraint")
        if not isinstance(d, dict) or not d or set(d) - {"min", "max"}:
            raise ValueError(f"{w} = {d!r}; allowed: {{ min = .. }} and/or {{ max = .. }}")
        lo = _num(d["min"], f"{w}.min") if "min" in d else None
        hi = _num(d["max"], f"{w}.max") if "max" in d else None
        if lo is not None and hi is not None and not lo <= hi:
            raise ValueError(f"{w}: min {lo:g} > max {hi:g}")
        out.append(Bound(name, lo, hi))
    return tuple(out)


def _valve_tables(valve, where) -> dict:
    """``[valve.<law>]`` override tables, each checked by building the law."""
    from ..valves import VALVE_MODELS
    from ..valves import valve as make_valve

    for law, table in valve.items():
        if law not in VALVE_MODELS or not isinstance(table, dict):
            raise ValueError(
                f"{where} [valve.{law}]: a table of parameters per valve law; allowed laws: "
                f"{', '.join(VALVE_MODELS)}"
            )
        make_valve(law, **table)  # unknown names and ranges raise, named
    return {law: dict(t) for law, t in valve.items()}


def load_spec(path: str | Path) -> OptimizeSpec:
    """Read and validate an optimisation spec (TOML); ValueError names the key."""
    data = load_toml(path)
    return spec_from_dict(data, where=str(path))


def spec_from_dict(data: dict[str, Any], where: str = "spec") -> OptimizeSpec:
    """:func:`load_spec` on an already-parsed mapping."""
    from ..eha import EHAParams, Scenario
    from ..linear.envelope import Envelope
    from ..valves import check_models

    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise ValueError(
            f"{where}: unknown table(s) {', '.join(unknown)}; allowed: {', '.join(_TABLES)}"
        )
    for t in _TABLES:
        if t in data and not isinstance(data[t], dict):
            raise TypeError(f"{where}: [{t}] must be a table")
    opt = data.get("optimize")
    if opt is None:
        raise ValueError(f"{where}: no [optimize] table (valve, objective, sense)")
    bad = sorted(set(opt) - set(_OPT_KEYS))
    if bad:
        raise ValueError(
            f"{where} [optimize]: unknown key(s) {', '.join(bad)}; allowed: {', '.join(_OPT_KEYS)}"
        )
    valves = tuple(
        check_models(
            _names(opt.get("valve", "C5"), f"{where} [optimize] valve"),
            f"{where} [optimize] valve",
        )
    )
    if "objective" not in opt:
        raise ValueError(f"{where} [optimize]: objective missing (a metric name, or two)")
    objectives = _names(opt["objective"], f"{where} [optimize] objective")
    if len(objectives) > 2:
        raise ValueError(f"{where} [optimize] objective: one metric, or two for a Pareto front")
    for o in objectives:
        check_metric(o, f"{where} [optimize] objective", role="objective")
    senses = _names(opt.get("sense", "min"), f"{where} [optimize] sense", unique=False)
    if len(senses) == 1:
        senses = senses * len(objectives)
    if len(senses) != len(objectives) or set(senses) - {"min", "max"}:
        raise ValueError(
            f"{where} [optimize] sense = {opt.get('sense')!r}; allowed: 'min' or 'max', "
            "one for every objective"
        )
    params = EHAParams.from_dict(data.get("eha", {}), where=f" in {where} [eha]")
    vp = _valve_tables(data.get("valve", {}), where)
    design = _design(data.get("design"), params, valves, vp, where)
    cons = _constraints(data.get("constraints", {}), where)
    names = {b.metric for b in cons}
    if ("gm_db" in names) != ("pm_deg" in names):
        raise ValueError(
            f"{where} [constraints]: gm_db and pm_deg are one smooth condition on the Nyquist "
            "curve (docs/optimize.md): give both, each with a min"
        )
    for b in cons:
        if b.metric in ("gm_db", "pm_deg", "disk_margin") and (b.lo is None or b.hi is not None):
            raise ValueError(f"{where} [constraints] {b.metric}: a margin takes a min only")
    sc = data.get("scenario")
    scenario = Scenario.from_dict(sc, where=f" in {where} [scenario]") if sc is not None else None
    env = data.get("envelope")
    try:
        # the envelope's laws are the spec's unless it names its own
        envelope = Envelope.from_dict({"models": list(valves), **env}) if env is not None else None
    except TypeError as exc:
        raise ValueError(f"malformed [envelope] in {where}: {exc}") from None
    kw: dict[str, Any] = {}
    if "starts" in opt:
        kw["starts"] = _int("starts", opt["starts"], 1, MAX_STARTS, f"{where} [optimize]")
    if "pareto_points" in opt:
        kw["pareto_points"] = _int(
            "pareto_points", opt["pareto_points"], 2, 50, f"{where} [optimize]"
        )
    if "psr" in opt:
        from ..plausibility import check_psr

        kw["psr"] = _num(opt["psr"], f"{where} [optimize] psr")
        check_psr(kw["psr"], what=f"{where} [optimize] psr")
    if "dt" in opt:
        kw["dt"] = _num(opt["dt"], f"{where} [optimize] dt")
        if not 1e-5 <= kw["dt"] <= 0.1:
            raise ValueError(f"{where} [optimize] dt = {kw['dt']:g} s; allowed 1e-5 .. 0.1 s")
    return OptimizeSpec(
        valves,
        objectives,
        senses,
        params,
        design,
        cons,
        scenario,
        envelope,
        vp,
        source=where,
        **kw,
    )


def required_frequencies(spec) -> list[float]:
    """Frequencies the grid must hold exactly: every bandwidth bound [rad/s]."""
    return [b.lo for b in spec.constraints if b.metric == "bandwidth" and b.lo is not None]
