"""The study engine's plug-in registry: metrics, categorical factors, run stages.

The study engine (:mod:`ehsvctl.study`) reads what it can compute from here
and knows nothing of what fills it: its own trajectory, design and linear
metrics, the digital twin's monitor metrics and fault, scenario and twin
factors (:mod:`ehsvctl.twin.study`, registered whenever ``ehsvctl`` is
imported), or a user's.  This module sits in the core layer: it imports
nothing of ehsvctl, so every layer may fill it.

Two ways in:

* :func:`register_metric`: a named number of one run, ``fn(res)`` of the
  :class:`~ehsvctl.eha.results.SimResult` (``kind="sim"``), or of what a
  plug-in's run stage gives (``kind`` = the plug-in's :attr:`StudyPlugin.kind`,
  e.g. ``"monitor"``).
* :func:`register_plugin`: a :class:`StudyPlugin` subclass instance that
  adds categorical factors (names as levels), numeric non-model factors, spec
  tables, its own plant simulation, a per-worker run stage and figures.  Every
  hook has a neutral default, so a plug-in overrides only what it adds.

Example: a user metric and a plug-in that scores each run against a limit
given in its own ``[limits]`` table::

    from dataclasses import dataclass

    import ehsvctl
    from ehsvctl.plugins import RunStage, StudyPlugin, register_plugin

    @dataclass(frozen=True)
    class Limit:  # the parsed table: frozen, with to_dict() (the spec's digest)
        x_max: float

        def to_dict(self):
            return {"x_max": self.x_max}

    class Limits(StudyPlugin):
        name, kind, tables = "limits", "limits", ("limits",)

        def parse(self, data, metrics, factors, dt):
            t = data.get("limits")
            return {} if t is None else {"limits": Limit(float(t["x_max"]))}

        def stage(self, spec):
            return LimitStage(spec.table("limits").x_max) if spec.table("limits") else None

    class LimitStage(RunStage):
        def __init__(self, x_max):
            self.x_max = x_max

        def result(self, run):  # a StageRun: point, values, scenario, res, ...
            return float(run.res["x"].max()) / self.x_max

    register_plugin(Limits())
    ehsvctl.register_metric("x_ratio", lambda r: r, unit="1", kind="limits")

A spec with ``[limits] x_max = 0.02`` and ``metrics = ["x_ratio"]`` then has
the column ``x_ratio`` (``tests/test_architecture.py`` runs this plug-in).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Metric",
    "METRICS",
    "BUILTIN",
    "register_metric",
    "StudyPlugin",
    "RunStage",
    "StageRun",
    "register_plugin",
    "plugins",
    "categorical_names",
    "plugin_factor_names",
    "stage_kinds",
]

#: metric kinds of the engine itself ("design" and "linear": built-in only)
BASE_KINDS = ("sim",)
DTYPES = ("float", "bool", "str")


@dataclass(frozen=True)
class Metric:
    """A named metric: ``kind`` ``"sim"`` (fn(res)), ``"design"`` (fn(eha, res)),
    ``"linear"`` (taken from the loop metrics at the operating points) or a
    plug-in's stage kind such as ``"monitor"`` (fn(what the stage gives));
    ``dtype`` the table column's type."""

    name: str
    fn: Any
    unit: str
    doc: str
    kind: str = "sim"
    #: "min" or "max": the better direction (Pareto fronts)
    sense: str = "min"
    #: "float", "bool" (nullable: NA where a run failed) or "str" ("" where it failed)
    dtype: str = "float"

    @property
    def numeric(self) -> bool:
        """A number per run (sensitivity and scatter figures take it)."""
        return self.dtype != "str"


#: every metric a study can ask for, by name
METRICS: dict[str, Metric] = {}
#: names registered by ehsvctl itself (a worker has them; user metrics are
#: shipped to Dask workers with each task)
BUILTIN: set[str] = set()


def register_metric(
    name: str,
    fn: Callable,
    unit: str = "",
    doc: str = "",
    sense: str = "min",
    kind: str = "sim",
    dtype: str = "float",
) -> Metric:
    """Add a study metric computed from a simulation or a plug-in's stage.

    Parameters
    ----------
    name : str
        Metric name (an identifier; an existing name raises ValueError).
    fn : callable
        ``fn(res) -> float`` of a :class:`~ehsvctl.eha.results.SimResult` (SI),
        or, with a plug-in's ``kind`` (``"monitor"``), of what its run stage
        gives (the run's :class:`~ehsvctl.twin.monitor.MonitorResult`).
    unit : str
        SI unit, for tables and axis labels.
    doc : str
        One-line definition (default: the first line of ``fn``'s docstring).
    sense : {"min", "max"}
        The better direction, for Pareto fronts.
    kind : str
        What ``fn`` takes: ``"sim"`` the plant run, or a registered
        plug-in's stage kind (``"monitor"``: the monitor's verdict on the run;
        the study then runs a twin beside the plant: ``[monitor]``).
    dtype : {"float", "bool", "str"}
        The value's type (the table column's).

    Returns
    -------
    Metric
        The registered record.

    Notes
    -----
    Forked local workers inherit the registry; Dask workers get the function
    with each task (cloudpickle), so a lambda works on both.

    Examples
    --------
    >>> import ehsvctl
    >>> m = ehsvctl.register_metric("x_final_doc", lambda r: float(r["x"][-1]), unit="m")
    >>> m.unit, m.sense
    ('m', 'min')
    """
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"metric name {name!r} must be an identifier")
    if name in METRICS:
        raise ValueError(f"metric {name!r} is already registered")
    if not callable(fn):
        raise ValueError(f"metric {name!r}: fn must be callable")
    if sense not in ("min", "max"):
        raise ValueError(f"metric {name!r}: sense={sense!r}; allowed: 'min', 'max'")
    kinds = (*BASE_KINDS, *stage_kinds())
    if kind not in kinds:
        raise ValueError(f"metric {name!r}: kind={kind!r}; allowed: {', '.join(kinds)}")
    if dtype not in DTYPES:
        raise ValueError(f"metric {name!r}: dtype={dtype!r}; allowed: {', '.join(DTYPES)}")
    doc = doc or (fn.__doc__ or "").strip().split("\n")[0]
    METRICS[name] = Metric(name, fn, unit, doc, kind=kind, sense=sense, dtype=dtype)
    return METRICS[name]


@dataclass(frozen=True)
class StageRun:
    """One run as a stage sees it after the plant ran: the design point (an
    :class:`~ehsvctl.eha.parametric.EHAPoint`), the law's nominal EHA, the
    run's factor values, its scenario, the plant's result and the context
    :meth:`RunStage.prepare` gave."""

    point: Any
    nominal: Any
    values: Mapping[str, Any]
    scenario: Any
    res: Any
    context: Any


class RunStage:
    """A plug-in's part of one worker's study (built once per worker and study)."""

    def prepare(self, values: Mapping[str, Any], scenario: Any) -> Any:
        """The run's context from its factor values (hashable; ``None``: nothing).
        A ValueError marks the run's design point as failed."""
        return None

    def simulate(self, point: Any, scenario: Any, context: Any, dt: float, **options: Any) -> Any:
        """The plant's run, if this stage runs it (``None``: ``point.simulate``)."""
        return None

    def result(self, run: StageRun) -> Any:
        """What this stage's metrics (its plug-in's ``kind``) are computed from."""
        return None

    def warm(self, engine: Any) -> None:
        """Build what the first runs would (the engine's ``models``, scenarios)."""


class StudyPlugin:
    """What a plug-in adds to studies; override the attributes and hooks it uses.

    Attributes
    ----------
    name : str
        The plug-in's name (one registration per name).
    kind : str or None
        The metric kind its run stage serves (:func:`register_metric`).
    tables : tuple of str
        Top-level spec tables it reads (:meth:`parse`).
    numeric_factors : tuple of str
        Numeric factors it owns that are no model parameters (``fault.severity``).
    """

    name: str = ""
    kind: str | None = None
    tables: tuple[str, ...] = ()
    numeric_factors: tuple[str, ...] = ()

    def categorical(self) -> Mapping[str, Callable[[Sequence[str]], list[str]]]:
        """Categorical factor name -> ``expand(levels)``: the checked, canonical
        levels (ValueError naming the bad level)."""
        return {}

    def check(self, factors: Sequence[Any], scenario: Mapping | None) -> None:
        """Rules across a spec's factors (ValueError naming the key)."""

    def parse(
        self, data: Mapping[str, Any], metrics: Sequence[str], factors: Sequence[Any], dt: float
    ) -> Mapping[str, Any]:
        """The parsed values of its spec tables (name -> a frozen value, with a
        ``to_dict()`` for the spec's round trip; leave a table out when absent)."""
        return {}

    def factor_unit(self, name: str, spec: Any) -> str | None:
        """SI unit of one of its factors (None: not its factor)."""
        return None

    def scenario(self, name: str) -> Any:
        """The scenario of a ``scenario`` level, if it knows the name (else None)."""
        return None

    def active(self, spec: Any) -> bool:
        """Whether the spec's plant runs through this plug-in (its stage's simulate)."""
        return False

    def free_parameters(self, spec: Any, eha: Any) -> list[str]:
        """Parameters its stage sets per run (free in the parametric model)."""
        return []

    def stage(self, spec: Any) -> RunStage | None:
        """Its part of a worker's study (None: nothing to do in this study)."""
        return None

    def plots(self) -> Mapping[str, Callable[..., Any]]:
        """Figure kind -> ``plot(result, **kw) -> Figure``, offered by
        ``StudyResult.plot(kind)``."""
        return {}

    def figures(self, spec: Any) -> tuple[str, ...]:
        """The kinds of :meth:`plots` a finished study of ``spec`` writes (``KIND.png``)."""
        return ()


_PLUGINS: dict[str, StudyPlugin] = {}


def register_plugin(plugin: StudyPlugin) -> StudyPlugin:
    """Make a plug-in known to every study of this process (its name once).

    Register at import time of the plug-in's module: forked workers inherit
    it, Dask workers import the module that defines the task's functions.
    """
    if not isinstance(plugin, StudyPlugin):
        raise TypeError(f"plugin={plugin!r} must be a StudyPlugin instance")
    if not (isinstance(plugin.name, str) and plugin.name):
        raise ValueError("a plug-in needs a name")
    if plugin.name in _PLUGINS:
        raise ValueError(f"plug-in {plugin.name!r} is already registered")
    taken = set(categorical_names()) | set(plugin_factor_names())
    new = [*plugin.categorical(), *plugin.numeric_factors]
    clash = sorted(taken.intersection(new))
    if clash:
        raise ValueError(f"plug-in {plugin.name!r}: factor(s) {', '.join(clash)} already taken")
    _PLUGINS[plugin.name] = plugin
    return plugin


def plugins() -> tuple[StudyPlugin, ...]:
    """The registered plug-ins, in registration order."""
    return tuple(_PLUGINS.values())


def categorical_names() -> tuple[str, ...]:
    """Every categorical factor (levels of names), in registration order."""
    return tuple(n for p in _PLUGINS.values() for n in p.categorical())


def plugin_factor_names() -> tuple[str, ...]:
    """The plug-ins' numeric factors that are no model parameters."""
    return tuple(n for p in _PLUGINS.values() for n in p.numeric_factors)


def stage_kinds() -> tuple[str, ...]:
    """The metric kinds the plug-ins' stages serve."""
    return tuple(p.kind for p in _PLUGINS.values() if p.kind)


def owner(factor: str) -> StudyPlugin | None:
    """The plug-in that owns a categorical factor (None: no plug-in)."""
    return next((p for p in _PLUGINS.values() if factor in p.categorical()), None)
