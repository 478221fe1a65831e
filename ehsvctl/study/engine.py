"""One worker's side of a study: the parametric models, built once, and run rows.

A worker (the calling process, a forked pool process or a Dask worker)
builds one :class:`~ehsvctl.eha.parametric.ParametricEHA` per valve law of
the study on its first chunk and keeps it for the study's digest, so every
later run is a parameter vector, not a graph build.  A plug-in's run stage
(:class:`ehsvctl.plugins.RunStage`; the twin's faults and monitor) adds its
free parameters, prepares each run, may run the plant itself and gives its
metrics their input; consecutive runs with the same plant inputs share one
plant run.
"""

from __future__ import annotations

import math
import os
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import guard, plugins
from ..errors import BudgetExceeded
from ..plugins import StageRun
from .metrics import METRICS, Metric, MetricError, evaluate
from .spec import OperatingPointSpec, StudySpec

if TYPE_CHECKING:
    from ..eha import Scenario

__all__ = ["Engine", "engine", "run_chunk", "as_frame", "concat", "ROW_STATUS"]

ROW_STATUS = ("ok", "failed")
_ENGINES: dict[str, Engine] = {}
#: the cached integrators run through shared buffers: one chunk at a time per
#: process (Dask workers with several threads, or a threaded LocalCluster)
_LOCK = threading.Lock()


class Engine:
    """The built models, scenario and options of one study."""

    def __init__(self, spec: StudySpec):
        from ..eha import EHA
        from ..eha.parametric import ParametricEHA

        t0 = time.perf_counter()
        self.pid = os.getpid()  # the process that built it (forked workers inherit it)
        self.spec = spec
        self.models = {}
        for law in spec.valves:
            eha = EHA(law, valve_params=spec.valve_params, **spec.eha)
            self.models[law] = ParametricEHA(eha, _free(spec, eha))
        self.scenario = spec.get_scenario()
        self.points = spec.operating_points or (OperatingPointSpec(),)
        self.options: dict[str, Any] = dict(solver=spec.solver, rtol=spec.rtol, atol=spec.atol)
        if spec.jit or spec.solver == "fast":
            self.options["jit"] = spec.jit or spec.solver == "fast"
        self.stages = [(p, st) for p in plugins.plugins() if (st := p.stage(spec)) is not None]
        self._scenarios: dict[str, Scenario] = {}
        self._last: tuple = (None, None)  # (key, plant run) of the previous run
        self.warmed = False
        self.build_time = time.perf_counter() - t0

    def warm(self) -> float:
        """Build every law's integrators (and import what the metrics need) with
        one nominal run each, then warm the plug-ins' stages (the twin: calibrate
        the monitor of every (law, twin), run the twins); returns the build
        seconds so far.  Once is enough: a second
        call only returns them."""
        if self.warmed:
            return self.build_time
        t0 = time.perf_counter()
        spec = self.spec
        first: dict[str, Any] = {f.name: f.names[0] for f in spec.factors if f.categorical}
        first.update({n: 1.0 for n in spec.factor_names if n.startswith("scenario.")})
        own = [n for n in spec.factor_names if n in plugins.plugin_factor_names()]
        for law, pm in self.models.items():
            if own:  # values the design has (a fault severity)
                row = design_first(spec, law)
                first.update({n: row[n] for n in own})
            self.run_row(-1, law, {**pm.nominal_values(), **first})  # failing still builds
        for _, stage in self.stages:
            stage.warm(self)
        self.build_time += time.perf_counter() - t0
        self.warmed = True
        return self.build_time

    def scenario_named(self, name: str) -> Scenario:
        """The scenario of a ``scenario`` level (its plug-in's), kept."""
        if name not in self._scenarios:
            owner = plugins.owner("scenario")
            if owner is None:
                raise ValueError(f"scenario {name!r}: no plug-in gives named scenarios")
            self._scenarios[name] = owner.scenario(name)
        return self._scenarios[name]

    def scenario_of(self, values: dict) -> Scenario:
        """The run's scenario: its level (or the study's), scaled by the multipliers."""
        sc = self.scenario_named(values["scenario"]) if "scenario" in values else self.scenario
        scales = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("scenario.")}
        return sc.scaled(**scales) if scales else sc

    def plant_run(self, valve, point, scenario, contexts, values):
        """The plant's run (by the first stage that runs it, e.g. with faults
        switched per segment); the previous run is reused by a run with the
        same inputs (one that differs only in the twin)."""
        key = (valve, scenario, contexts, tuple(point.p_values.tolist()))
        if self._last[0] == key:
            return self._last[1]
        res = None
        for (_, stage), ctx in zip(self.stages, contexts, strict=True):
            res = stage.simulate(point, scenario, ctx, self.spec.dt, **self.options)
            if res is not None:
                break
        if res is None:
            res = point.simulate(scenario, dt=self.spec.dt, **self.options)
        self._last = (key, res)
        return res

    def run_row(self, run: int, valve: str, values: dict) -> dict:
        """One run: design point, simulation, metrics; failures become a status."""
        row: dict = {"run": run, "valve": valve, **values}
        row.update(dict.fromkeys(self.spec.metrics, math.nan))
        row.update(status="ok", message="", solver="")
        try:
            point = self.models[valve].at({k: values[k] for k in self.spec.model_factors})
            scenario = self.scenario_of(values)
            contexts = tuple(stage.prepare(values, scenario) for _, stage in self.stages)
        except ValueError as exc:
            return _failed(row, "design point", exc)
        try:
            res = self.plant_run(valve, point, scenario, contexts, values)
        except BudgetExceeded as exc:
            if guard.remaining() <= 0:  # the study's own budget is spent: stop it
                raise
            return _failed(row, "simulate", exc)  # this run's budget: the study goes on
        except Exception as exc:  # SimulationError, ValueError, CasADi errors alike
            return _failed(row, "simulate", exc)
        row["solver"] = res.stats["solver"] + (" (fallback)" if res.stats.get("fallback") else "")

        def given(stage, ctx):
            run = StageRun(point, self.models[valve].nominal, values, scenario, res, ctx)
            return lambda: stage.result(run)

        stages = {
            p.kind: given(stage, ctx)
            for (p, stage), ctx in zip(self.stages, contexts, strict=True)
            if p.kind
        }
        try:
            row.update(evaluate(self.spec.metrics, point, res, self.points, stages))
        except MetricError as exc:
            if isinstance(exc.__cause__, BudgetExceeded) and guard.remaining() <= 0:
                raise exc.__cause__ from None
            return _failed(row, "", exc)
        return row


def _free(spec, eha) -> list[str]:
    """Free parameters of a law's model: the design factors, then those the
    plug-ins set per run (the twin's fault parameters: the same model
    faults.simulate builds when there are no design factors)."""
    free = list(spec.model_factors)
    for p in plugins.plugins():
        free += [n for n in p.free_parameters(spec, eha) if n not in free]
    return free


def design_first(spec, law: str) -> dict:
    """The first design row of a law (values the design really takes)."""
    from .sampling import design

    d = design(spec)
    return d[d["valve"] == law].iloc[0].to_dict()


def _failed(row, stage, exc):
    row["status"] = "failed"
    text = " ".join(str(exc).split()) or type(exc).__name__
    row["message"] = f"{stage}: {text}" if stage else text
    return row


def engine(spec_dict: dict, digest: str, metrics: dict | None = None) -> Engine:
    """The worker's engine for this study (built on first use)."""
    eng = _ENGINES.get(digest)
    if eng is None:
        for name, m in (metrics or {}).items():  # user metrics shipped with the task
            METRICS.setdefault(name, m)
        eng = Engine(StudySpec.from_dict(spec_dict))
        _ENGINES.clear()  # one study per worker at a time
        _ENGINES[digest] = eng
    return eng


def run_chunk(spec_dict: dict, digest: str, k: int, rows, metrics: dict | None = None):
    """Run chunk ``k`` (``rows``: records of run, valve, factors); returns (k, rows, seconds)."""
    with _LOCK:
        t0 = time.perf_counter()
        eng = engine(spec_dict, digest, metrics)
        if eng.pid != os.getpid():  # a fork of the process that built it: a local pool's
            from .._lifeline import die_with_parent  # worker, which ends with the study

            die_with_parent()
        kinds = [(f.name, str if f.categorical else float) for f in eng.spec.factors]
        out = [
            eng.run_row(int(r["run"]), r["valve"], {n: cast(r[n]) for n, cast in kinds})
            for r in rows
        ]
        return k, out, time.perf_counter() - t0


def user_metrics(names) -> dict[str, Metric]:
    """The non-built-in metrics of a study (sent to Dask workers with each chunk)."""
    from .metrics import BUILTIN

    return {n: METRICS[n] for n in names if n not in BUILTIN}


def as_frame(rows, spec):
    """Result records to the table's column order and dtypes."""
    import pandas as pd

    cols = ["run", "valve", *spec.factor_names, *spec.metrics, "status", "message", "solver"]
    df = pd.DataFrame.from_records(rows, columns=cols)
    df["run"] = df["run"].astype(np.int64)
    for f in spec.factors:
        df[f.name] = df[f.name].astype(str if f.categorical else float)
    for c in spec.metrics:
        dtype = METRICS[c].dtype
        if dtype == "float":
            df[c] = df[c].astype(float)
        elif dtype == "bool":  # NA where the run failed
            df[c] = pd.array([None if _missing(v) else bool(v) for v in df[c]], dtype="boolean")
        else:
            df[c] = ["" if _missing(v) else str(v) for v in df[c]]
    for c in ("valve", "status", "message", "solver"):
        df[c] = df[c].astype(str)
    return df


def concat(frames):
    """Chunks' tables (:func:`as_frame`) as one, sorted by run."""
    import pandas as pd

    return pd.concat(list(frames), ignore_index=True).sort_values("run", ignore_index=True)


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))
