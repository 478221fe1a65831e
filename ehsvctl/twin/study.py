"""The twin's study plug-in: scenario, fault and twin factors, fault injection
and the monitor metrics, registered in :mod:`ehsvctl.plugins`.

Importing this module (the package root does) makes them known to every
study; the study engine itself knows nothing of twins or faults.  A
categorical factor is a ``[factors]`` key whose ``levels`` are names::

    [factors]
    scenario = { levels = ["seed", "validation"] }      # a family: all its members
    fault = { levels = ["none", "tm_gain:0.5@0.3", "leakage:10@0.3+friction:5@0.3"] }
    twin = { levels = ["linear", "C5", "C5LQ"] }

``scenario``
    the run's scenario (instead of ``[scenario]``): ``seed``, a member
    ``FAMILY[k]`` or a family name (``calibration``, ``validation``, or one
    added with :func:`ehsvctl.twin.scenarios.register_family`), which
    expands to its members in order.  The ``scenario.com/load/psr``
    multipliers apply to it.
``fault``
    faults switched on the plant within the run (:mod:`ehsvctl.twin.faults`):
    ``none`` (healthy), ``NAME:SEVERITY@ONSET`` (several joined by ``+``),
    or a bare fault ``NAME`` whose severity and onset are the numeric factors
    ``fault.severity`` and ``fault.onset`` (default 0 s): a severity sweep
    sampled like any factor.
``twin``
    the valve law of the monitor's twin (the monitor metrics,
    :mod:`.study_monitor`).

Levels are stored expanded and canonical (``tm_gain:0.5@0.3``), so the case
table names each run's scenario and faults.  With a fault factor or monitor
metrics the plant runs through :func:`ehsvctl.twin.faults.simulate` (the
fault parameters free in the parametric model, each run's faults switched per
segment); consecutive runs that differ only in the twin share one plant run.
The ROC figure (``roc.png``, :func:`.detection.plot_roc`) is drawn for a
study with ``score_before`` and ``score_after``.

The factors' code moved from ``ehsvctl.study.categorical`` to
:mod:`.study_factors`; the fault and monitor steps of a run from
``ehsvctl.study.engine`` to :class:`TwinStage`.
"""

from __future__ import annotations

from ..plugins import BUILTIN, RunStage, StageRun, StudyPlugin, register_metric, register_plugin
from .study_factors import (
    FAULT_FACTORS,
    NOMINAL,
    _faults,
    _scenarios,
    _twins,
    check_factors,
    first_onset,
    row_faults,
    severity_unit,
)

__all__ = [
    "FAULT_FACTORS",
    "NOMINAL",
    "TwinPlugin",
    "TwinStage",
    "row_faults",
    "first_onset",
    "faulted",
    "severity_unit",
]


def faulted(spec) -> bool:
    """The plant runs through fault injection (a fault factor or the monitor)."""
    return "fault" in spec.factor_names or spec.table("monitor") is not None


class TwinStage(RunStage):
    """A worker's faults and monitor for one study: each run's faults (checked
    against its scenario), the plant run with them switched per segment, and
    the monitor's verdict (:class:`.study_monitor.MonitorStage`)."""

    def __init__(self, spec):
        from .study_monitor import MonitorStage

        self.spec = spec
        self.monitor = MonitorStage(spec) if spec.table("monitor") is not None else None

    def prepare(self, values, scenario):
        faults = row_faults(values)
        if faults:
            from .faults import check_onsets

            check_onsets(faults, scenario)
        return faults

    def simulate(self, point, scenario, context, dt, **options):
        from .faults import simulate

        return simulate(point, scenario, context, dt=dt, **options)

    def result(self, run: StageRun):
        if self.monitor is None:
            raise ValueError("a monitor metric needs the study's monitor")
        return self.monitor.assess(
            run.nominal, run.point, run.values, run.scenario, run.res, run.context
        )

    def warm(self, engine) -> None:
        """Calibrate the monitor of every (law, twin) and run the twins."""
        if self.monitor is None:
            return
        spec = self.spec
        twin = next((f.names for f in spec.factors if f.name == "twin"), None)
        levels = next((f.names for f in spec.factors if f.name == "scenario"), ())
        for pm in engine.models.values():
            for w in twin or (self.monitor.default_twin,):
                self.monitor.calibration(pm.nominal, w)
                for name in levels:
                    self.monitor.twin_run(w, engine.scenario_named(name))


class TwinPlugin(StudyPlugin):
    """The scenario, fault and twin factors and the monitor metrics of studies."""

    name = "twin"
    kind = "monitor"
    tables = ("monitor",)
    numeric_factors = FAULT_FACTORS

    def categorical(self):
        return {"scenario": _scenarios, "fault": _faults, "twin": _twins}

    def check(self, factors, scenario):
        check_factors(factors, scenario)

    def parse(self, data, metrics, factors, dt):
        from .study_monitor import monitor_of

        monitor = monitor_of(data, metrics, factors, dt)
        return {} if monitor is None else {"monitor": monitor}

    def factor_unit(self, name, spec):
        if name == "fault.onset":
            return "s"
        if name == "fault.severity":
            return severity_unit(spec)
        return None

    def scenario(self, name):
        from .scenarios import scenario_named

        return scenario_named(name)

    def active(self, spec):
        return faulted(spec)

    def free_parameters(self, spec, eha):
        from .faults import fault_parameters

        return fault_parameters(eha) if faulted(spec) else []

    def stage(self, spec):
        return TwinStage(spec) if faulted(spec) else None

    def plots(self):
        from . import detection

        return {"roc": detection.plot_roc}

    def figures(self, spec):
        return ("roc",) if {"score_before", "score_after"} <= set(spec.metrics) else ()


def _register() -> None:
    from .study_monitor import MONITOR_METRICS

    register_plugin(TwinPlugin())
    for name, (fn, unit, doc, dtype) in MONITOR_METRICS.items():
        register_metric(name, fn, unit, doc, kind="monitor", dtype=dtype)
        BUILTIN.add(name)


_register()
