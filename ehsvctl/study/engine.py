"""One worker's side of a study: the parametric models, built once, and run rows.

A worker (the calling process, a forked pool process or a Dask worker)
builds one :class:`~ehsvctl.eha.parametric.ParametricEHA` per valve law of
the study on its first chunk and keeps it for the study's digest, so every
later run is a parameter vector, not a graph build.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from .. import guard
from ..errors import BudgetExceeded
from .metrics import METRICS, Metric, MetricError, evaluate
from .spec import OperatingPointSpec, StudySpec

__all__ = ["Engine", "engine", "run_chunk", "ROW_STATUS"]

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
        self.spec = spec
        self.models = {
            law: ParametricEHA(
                EHA(law, valve_params=spec.valve_params, **spec.eha), spec.model_factors
            )
            for law in spec.valves
        }
        self.scenario = spec.get_scenario()
        self.points = spec.operating_points or (OperatingPointSpec(),)
        self.options: dict[str, Any] = dict(solver=spec.solver, rtol=spec.rtol, atol=spec.atol)
        if spec.jit or spec.solver == "fast":
            self.options["jit"] = spec.jit or spec.solver == "fast"
        self.build_time = time.perf_counter() - t0

    def warm(self) -> float:
        """Build every law's integrators (and import what the metrics need) with
        one nominal run each; returns the build seconds so far."""
        t0 = time.perf_counter()
        ones = {n: 1.0 for n in self.spec.factor_names if n.startswith("scenario.")}
        for law, pm in self.models.items():
            self.run_row(-1, law, {**pm.nominal_values(), **ones})  # failing still builds
        self.build_time += time.perf_counter() - t0
        return self.build_time

    def run_row(self, run: int, valve: str, values: dict) -> dict:
        """One run: design point, simulation, metrics; failures become a status."""
        row: dict = {"run": run, "valve": valve, **values}
        row.update(dict.fromkeys(self.spec.metrics, math.nan))
        row.update(status="ok", message="", solver="")
        scales = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("scenario.")}
        try:
            point = self.models[valve].at({k: values[k] for k in self.spec.model_factors})
            scenario = self.scenario.scaled(**scales) if scales else self.scenario
        except ValueError as exc:
            return _failed(row, "design point", exc)
        try:
            res = point.simulate(scenario, dt=self.spec.dt, **self.options)
        except BudgetExceeded as exc:
            if guard.remaining() <= 0:  # the study's own budget is spent: stop it
                raise
            return _failed(row, "simulate", exc)  # this run's budget: the study goes on
        except Exception as exc:  # SimulationError, ValueError, CasADi errors alike
            return _failed(row, "simulate", exc)
        row["solver"] = res.stats["solver"] + (" (fallback)" if res.stats.get("fallback") else "")
        try:
            row.update(evaluate(self.spec.metrics, point, res, self.points))
        except MetricError as exc:
            if isinstance(exc.__cause__, BudgetExceeded) and guard.remaining() <= 0:
                raise exc.__cause__ from None
            return _failed(row, "", exc)
        return row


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
        names = eng.spec.factor_names
        out = [
            eng.run_row(int(r["run"]), r["valve"], {n: float(r[n]) for n in names}) for r in rows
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
    for c in (*spec.factor_names, *spec.metrics):
        df[c] = df[c].astype(float)
    for c in ("valve", "status", "message", "solver"):
        df[c] = df[c].astype(str)
    return df
