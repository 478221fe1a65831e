"""A trade study as data: the TOML spec, validated in one place.

::

    [study]
    valve = "C5"          # or a list of laws
    method = "lhs"        # full | lhs | sobol | morris | mc
    samples = 1000
    seed = 11
    metrics = ["x_max", "p12_max", "track_nrmse"]
    [factors]             # EHA or valve-law parameter names, SI
    mass = { range = [150.0, 600.0] }
    kp = { range = [1.0, 3.0] }
    clk = { range = [2e-13, 2e-12], scale = "log" }
    beta = { dist = "normal", mean = 1.2e9, std = 1e8 }

Factors ``scenario.com``, ``scenario.load`` and ``scenario.psr`` multiply every
value of that scenario timeline (the supply/load envelope).  Categorical
factors take ``levels`` of names (:mod:`.categorical`); they, their numeric
companions and extra tables come from plug-ins (:mod:`ehsvctl.plugins`): the
twin's ``scenario``, ``fault``, ``twin``, ``fault.severity``/``fault.onset``
and ``[monitor]`` (:mod:`ehsvctl.twin.study`).

Optional: ``[study]`` keys ``solver``, ``rtol``, ``atol``, ``dt``, ``chunk``,
``second_order`` (Sobol), ``levels`` (Morris grid), ``pareto`` (two metrics);
``[eha]`` and ``[valve_params]`` tables (the nominal design, e.g.
``compressible = true``); ``[scenario]`` in the bench's format (default: the
seed scenario); ``[[operating_points]]`` (``com``, ``load``, ``psr``, ``v``)
for the linear metrics; ``[monitor]`` for the monitor metrics.  Every error
names the key and the allowed values.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import plugins
from .._params import load_toml
from .factors import DISTS, Factor, OperatingPointSpec, _num

if TYPE_CHECKING:
    from ..eha import Scenario


__all__ = ["StudySpec", "Factor", "OperatingPointSpec", "METHODS", "DISTS"]

METHODS = ("full", "lhs", "sobol", "morris", "mc")
SOLVERS = ("auto", "fast", "cvodes", "idas", "rosenbrock")
#: factors that scale the scenario's timelines (every value of Com, F_R, P_SR)
SCENARIO_FACTORS = ("scenario.com", "scenario.load", "scenario.psr")
_STUDY_KEYS = {
    "valve",
    "method",
    "samples",
    "seed",
    "metrics",
    "solver",
    "jit",
    "rtol",
    "atol",
    "dt",
    "chunk",
    "second_order",
    "levels",
    "pareto",
}
_BASE_KEYS = {"study", "factors", "eha", "valve_params", "scenario", "operating_points"}


class _Live:
    """A set of names looked up when used (``in``, iteration, ``set - it``): the
    engine's and the registered plug-ins' (one may register after this import)."""

    def __init__(self, names: Callable[[], Iterable[str]]):
        self._names = names

    def __contains__(self, name: object) -> bool:
        return name in set(self._names())

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._names()))

    def __rsub__(self, other: Iterable[str]) -> set[str]:
        return set(other) - set(self._names())


#: the spec's tables: the engine's and the plug-ins' (``[monitor]``)
_TOP_KEYS = _Live(lambda: _BASE_KEYS | {t for p in plugins.plugins() for t in p.tables})


@dataclass(frozen=True)
class StudySpec:
    """A validated study: design, nominal EHA, scenario, metrics, run options.

    Build it with :meth:`from_toml` or :meth:`from_dict`, which check every
    key (the module docstring and ``docs/study.md`` list them); the fields
    mirror the TOML keys (``valves`` is ``[study] valve`` as a tuple).
    """

    valves: tuple[str, ...]
    method: str
    samples: int
    seed: int
    metrics: tuple[str, ...]
    factors: tuple[Factor, ...]
    eha: dict = field(default_factory=dict)
    valve_params: dict = field(default_factory=dict)
    scenario: dict | None = None
    operating_points: tuple[OperatingPointSpec, ...] = ()
    solver: str = "fast"
    jit: bool = False
    rtol: float = 1e-5
    atol: float = 1e-7
    dt: float = 1e-3
    chunk: int = 0
    second_order: bool = False
    levels: int = 4
    pareto: tuple[str, ...] = ()
    #: the plug-ins' parsed tables, (name, value) pairs (:meth:`table`)
    tables: tuple[tuple[str, Any], ...] = ()
    source: str = ""

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> StudySpec:
        """Read and validate a spec file; errors name the file and the key."""
        data = load_toml(path)
        try:
            return cls.from_dict(data, source=str(path))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "") -> StudySpec:
        """Validate a parsed spec; errors name the key (``[study] samples``...)."""
        from .metrics import check_metrics

        if not isinstance(data, Mapping):
            raise TypeError(
                f"StudySpec.from_dict(data): data must be a mapping (the parsed TOML), "
                f"got {type(data).__name__}"
            )
        bad = sorted(set(data) - _TOP_KEYS)
        if bad:
            raise ValueError(f"unknown table(s) {', '.join(bad)}; allowed: {sorted(_TOP_KEYS)}")
        st = data.get("study")
        if not isinstance(st, Mapping):
            raise ValueError("no [study] table (valve, method, samples, seed, metrics)")
        bad = sorted(set(st) - _STUDY_KEYS)
        if bad:
            raise ValueError(
                f"[study]: unknown key(s) {', '.join(bad)}; allowed: {sorted(_STUDY_KEYS)}"
            )
        valves = _valves(st.get("valve", "C5"))
        method = st.get("method", "lhs")
        if method not in METHODS:
            raise ValueError(f"[study] method = {method!r}; allowed: {', '.join(METHODS)}")
        seed = int(_num("[study] seed", st.get("seed", 0), integer=True))
        if seed < 0:
            raise ValueError(f"[study] seed = {seed}: must be >= 0")
        samples = _samples(st, method)
        metrics = st.get("metrics")
        if not isinstance(metrics, (list, tuple)) or not metrics:
            raise ValueError("[study] metrics must be a non-empty list of metric names")
        metrics = tuple(metrics)
        check_metrics(metrics, "[study] metrics")
        fac = data.get("factors")
        if not isinstance(fac, Mapping) or not fac:
            raise ValueError("no [factors] table (name = { range = [lo, hi] } per factor)")
        factors = tuple(Factor.from_dict(n, d) for n, d in fac.items())
        eha = _table(data, "eha")
        valve_params = _table(data, "valve_params")
        models = _check_factor_names(factors, valves, eha, valve_params)
        _check_method(method, factors)
        _check_columns(factors, metrics)
        scenario = data.get("scenario")
        built = None
        if scenario is not None:
            from ..eha import Scenario

            if not isinstance(scenario, Mapping):
                raise ValueError("[scenario] must be a table (the bench's format)")
            built = Scenario.from_dict(scenario, where=" in [scenario]")
            scenario = dict(scenario)
        for p in plugins.plugins():
            p.check(factors, scenario)
        ops = data.get("operating_points", [])
        if not isinstance(ops, list):
            raise ValueError("operating_points must be an array of tables [[operating_points]]")
        ops = tuple(OperatingPointSpec.from_dict(k, d) for k, d in enumerate(ops))
        solver = st.get("solver", "fast")
        if solver not in SOLVERS:
            raise ValueError(f"[study] solver = {solver!r}; allowed: {', '.join(SOLVERS)}")
        jit = st.get("jit", False)
        if not isinstance(jit, bool):
            raise ValueError(f"[study] jit = {jit!r}; allowed: true or false")
        rtol, atol = (_num(f"[study] {k}", st.get(k, dflt), positive=True) for k, dflt in
                      (("rtol", 1e-5), ("atol", 1e-7)))  # fmt: skip
        if not (rtol < 1 and atol < 1):
            raise ValueError("[study] rtol and atol must be in (0, 1)")
        dt = _num("[study] dt", st.get("dt", 1e-3), positive=True)
        chunk = int(_num("[study] chunk", st.get("chunk", 0), integer=True))
        if chunk < 0:
            raise ValueError(f"[study] chunk = {chunk}: must be >= 0 (0: automatic)")
        second = st.get("second_order", False)
        if not isinstance(second, bool):
            raise ValueError(f"[study] second_order = {second!r}; allowed: true or false")
        levels = int(_num("[study] levels", st.get("levels", 4), integer=True))
        if levels < 2 or levels % 2:
            raise ValueError(f"[study] levels = {levels}: Morris needs an even number >= 2")
        pareto = tuple(st.get("pareto", ()))
        if pareto:
            if len(pareto) != 2 or any(m not in metrics for m in pareto):
                raise ValueError(
                    f"[study] pareto = {list(pareto)}: give two of the study's metrics"
                )
        _check_every_run(built, dt, models, factors)
        tables: dict[str, Any] = {}
        for p in plugins.plugins():
            tables.update(p.parse(data, metrics, factors, dt))
        return cls(
            valves=valves,
            method=method,
            samples=samples,
            seed=seed,
            metrics=metrics,
            factors=factors,
            eha=eha,
            valve_params=valve_params,
            scenario=scenario,
            operating_points=ops,
            solver=solver,
            jit=jit,
            rtol=rtol,
            atol=atol,
            dt=dt,
            chunk=chunk,
            second_order=second,
            levels=levels,
            pareto=pareto,
            tables=tuple(tables.items()),
            source=source,
        )

    # -- views ------------------------------------------------------------------------
    @property
    def factor_names(self) -> tuple[str, ...]:
        """Factor names in the spec's order (the table's factor columns)."""
        return tuple(f.name for f in self.factors)

    @property
    def model_factors(self) -> tuple[str, ...]:
        """Factors that are EHA or valve-law parameters (free in the model)."""
        return tuple(n for n in self.factor_names if n not in _NOT_MODEL)

    def table(self, name: str) -> Any:
        """A plug-in's parsed table (``"monitor"``: the twin's), None if absent."""
        return dict(self.tables).get(name)

    def to_dict(self) -> dict[str, Any]:
        """The spec as TOML-shaped data (round-trips through :meth:`from_dict`)."""
        st: dict[str, Any] = dict(
            valve=list(self.valves) if len(self.valves) > 1 else self.valves[0],
            method=self.method,
            samples=self.samples,
            seed=self.seed,
            metrics=list(self.metrics),
            solver=self.solver,
            jit=self.jit,
            rtol=self.rtol,
            atol=self.atol,
            dt=self.dt,
            chunk=self.chunk,
            second_order=self.second_order,
            levels=self.levels,
        )
        if self.pareto:
            st["pareto"] = list(self.pareto)
        if self.method == "full":  # the levels set the size
            del st["samples"]
        d: dict[str, Any] = {"study": st, "factors": {f.name: f.to_dict() for f in self.factors}}
        if self.eha:
            d["eha"] = dict(self.eha)
        if self.valve_params:
            d["valve_params"] = dict(self.valve_params)
        if self.scenario is not None:
            d["scenario"] = dict(self.scenario)
        if self.operating_points:
            d["operating_points"] = [vars(o).copy() for o in self.operating_points]
        for name, value in self.tables:
            d[name] = value.to_dict()
        return d

    def inert_factors(self) -> list[tuple[str, str]]:
        """(law, factor) pairs where no equation of the law's model depends on the
        factor, so every metric is constant in it (``beta`` on the rigid plant)."""
        from ..eha import EHA
        from ..eha.parametric import ParametricEHA

        names = self.model_factors
        if not names:
            return []
        out = []
        for law in self.valves:
            model = EHA(law, valve_params=self.valve_params, **self.eha)
            out += [(law, n) for n in ParametricEHA(model, names).inert()]
        return out

    def digest(self) -> str:
        """Hash of everything that determines the results table (resume check)."""
        d = self.to_dict()
        d["study"].pop("chunk", None)
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def get_scenario(self) -> Scenario:
        """The bench scenario of the study (the seed's by default)."""
        from ..eha import Scenario, seed_scenario

        return seed_scenario() if self.scenario is None else Scenario.from_dict(self.scenario)


#: factors that are no model parameters: the multipliers and the plug-ins' factors
_NOT_MODEL = _Live(
    lambda: (*SCENARIO_FACTORS, *plugins.categorical_names(), *plugins.plugin_factor_names())
)


def _valves(v) -> tuple[str, ...]:
    from ..valves import VALVE_MODELS

    names = [v] if isinstance(v, str) else v
    if not isinstance(names, (list, tuple)) or not names:
        raise ValueError(f"[study] valve = {v!r}: a law name or a list of them")
    bad = [n for n in names if n not in VALVE_MODELS]
    if bad:
        raise ValueError(
            f"[study] valve: unknown law(s) {', '.join(map(str, bad))}; "
            f"allowed: {', '.join(VALVE_MODELS)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"[study] valve = {names}: a law is listed twice")
    return tuple(names)


def _samples(st, method) -> int:
    if "samples" not in st:
        if method == "full":
            return 0
        raise ValueError(f"[study] samples is required for method = {method!r}")
    n = _num("[study] samples", st["samples"], integer=True)
    if n <= 0:
        raise ValueError(f"[study] samples = {st['samples']!r}: must be > 0")
    n = int(n)
    if method == "sobol" and n & (n - 1):
        lo = 1 << (n.bit_length() - 1)
        raise ValueError(
            f"[study] samples = {n}: Sobol' sampling needs a power of 2 "
            f"(e.g. {lo} or {2 * lo}); the study runs samples * (factors + 2) points"
        )
    return n


def _table(data, name) -> dict:
    t = data.get(name, {})
    if not isinstance(t, Mapping):
        raise ValueError(f"[{name}] must be a table of parameter = value")
    return dict(t)


def _check_factor_names(factors, valves, eha, valve_params):
    """Every factor must be a free-able parameter of every law of the study."""
    from ..eha import EHA
    from ..eha.parametric import free_names

    models = []
    for law in valves:
        try:
            model = EHA(law, valve_params=valve_params, **eha)
        except ValueError as exc:
            raise ValueError(f"[eha]/[valve_params] for valve {law}: {exc}") from None
        models.append(model)
        allowed = free_names(model, feedback=True)
        for f in factors:
            if f.name in _NOT_MODEL:
                continue
            if f.name not in allowed:
                raise ValueError(
                    f"[factors] {f.name}: unknown factor for valve law {law}; allowed: "
                    f"{', '.join(sorted(allowed))}, the scenario multipliers "
                    f"{', '.join(SCENARIO_FACTORS)} and the factors "
                    f"{', '.join((*plugins.categorical_names(), *plugins.plugin_factor_names()))}"
                )
    return models


#: the table's own columns besides factors and metrics
_COLUMNS = ("run", "valve", "status", "message", "solver")


def _check_columns(factors, metrics):
    """A factor is a column of the table: it may not share a metric's name."""
    for f in factors:
        if f.name in metrics or f.name in _COLUMNS:
            what = "metric" if f.name in metrics else "column"
            raise ValueError(
                f"[factors] {f.name}: the name of a {what} of the results table "
                f"([study] metrics, or {', '.join(_COLUMNS)}); a factor and a metric cannot "
                "share a name, drop one of them"
            )


def _check_every_run(scenario, dt, models, factors):
    """What every run of the study would fail on, refused before any run:
    a step longer than the scenario, too many samples, a supply pressure
    outside the envelope (in MPa by mistake)."""
    from ..eha import seed_scenario
    from ..guard import MAX_SAMPLES
    from ..plausibility import check_psr

    sc = seed_scenario() if scenario is None else scenario
    if dt > sc.t_end:
        raise ValueError(
            f"[study] dt = {dt:g} s is longer than the scenario's t_end = {sc.t_end:g} s; "
            f"allowed range (0, {sc.t_end:g}] s"
        )
    if sc.t_end / dt > MAX_SAMPLES:
        raise ValueError(
            f"[study] dt = {dt:g} s gives t_end/dt = {sc.t_end / dt:.3g} samples per run; "
            f"allowed at most {MAX_SAMPLES:g} (dt >= {sc.t_end / MAX_SAMPLES:g} s)"
        )
    if "scenario.psr" in {f.name for f in factors}:
        return  # the multiplier sets each run's P_SR: checked per run
    for model in models:
        try:
            check_psr([v for _, v in sc.psr], model.valve, "psr")
        except ValueError as exc:
            raise ValueError(f"[scenario] {exc}") from None


def _check_method(method, factors):
    for f in factors:
        where = f"[factors] {f.name}"
        if method == "full" and f.levels is None:
            raise ValueError(f"{where}: method = 'full' needs levels = [...] (or a count)")
        if method != "full" and f.lo is None and f.dist == "uniform" and not f.categorical:
            raise ValueError(f"{where}: method = {method!r} needs a range or dist = 'normal'")
        if method == "morris" and f.dist != "uniform" and not f.categorical:
            raise ValueError(f"{where}: Morris screening needs uniform ranges (dist = 'uniform')")
