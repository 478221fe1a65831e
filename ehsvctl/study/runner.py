"""The study runner: every run of the design, locally on all cores or on Dask.

``Study.from_toml(path).run(out, client=None)``:

* **local** (default): a pool of forked worker processes, one per core
  (:mod:`.local`).  The parent builds the parametric models (and JIT code)
  once before forking, so every worker starts with them; each worker then
  runs whole chunks, and the study's imports overlap on the cores.  (CasADi's
  thread ``map`` of the chained integrators was measured against it:
  ``benchmarks/study_speed.py``.)  ``workers=1`` runs in the calling process.
* **Dask** (``client=`` a ``distributed.Client`` or ``scheduler=`` an
  address): the same chunks as tasks; each Dask worker builds the models on
  its first chunk.  Either way a run's row depends only on its design point,
  so the table is the same whoever runs it.

Finished chunks are written atomically as they arrive (:mod:`.store`); a
killed study keeps them and ``resume=True`` runs only the missing ones.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._warn import warn
from . import dask_run, local
from . import engine as en
from .result import StudyResult
from .spec import StudySpec
from .store import ChunkStore, check_runs

if TYPE_CHECKING:
    import pandas as pd


__all__ = ["Study", "FINAL_NAMES"]

#: files of a finished study (figures added by the spec's method and pareto)
FINAL_NAMES = (
    "results.parquet",
    "results.csv",
    "study.json",
    "sensitivity.csv",
    "results.csv-metadata.json",  # the CSVs' units (W3C CSVW)
    "sensitivity.csv-metadata.json",
)


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


class Study:
    """A trade study: spec, design, run, results.

    Parameters
    ----------
    spec : StudySpec
        The validated spec (see :meth:`from_toml`, :meth:`from_dict`).

    Examples
    --------
    >>> import ehsvctl
    >>> st = ehsvctl.Study.from_dict({
    ...     "study": {"method": "lhs", "samples": 2, "seed": 1, "metrics": ["x_max"],
    ...               "solver": "auto"},
    ...     "factors": {"mass": {"range": [200.0, 400.0]}},
    ...     "scenario": {"t_end": 0.05, "com": [[0.0, 0.01]], "load": [[0.0, 0.0]],
    ...                  "psr": [[0.0, 2e7]]}})
    >>> st
    Study(C5, lhs, 2 runs, factors mass)
    >>> res = st.run(workers=1, progress=False)
    >>> res.table["status"].tolist()
    ['ok', 'ok']
    """

    def __init__(self, spec: StudySpec):
        if not isinstance(spec, StudySpec):
            raise ValueError(f"Study takes a StudySpec, got {type(spec).__name__}")
        self.spec = spec
        for law, name in spec.inert_factors():
            hint = dict(beta=" (the rigid plant: set [eha] compressible = true)",
                        w_pf=" (k_pf is 0 and fixed: make k_pf a factor too)")  # fmt: skip
            warn(f"[factors] {name}: no equation of valve law {law}'s model depends on "
                 f"it{hint.get(name, '')}; every metric is constant in it")  # fmt: skip

    @classmethod
    def from_toml(cls, path: str | Path) -> Study:
        """The study of a TOML spec file (ValueError naming the file and key)."""
        return cls(StudySpec.from_toml(path))

    @classmethod
    def from_dict(cls, data: dict) -> Study:
        """The study of parsed TOML-shaped data (see :class:`StudySpec`)."""
        return cls(StudySpec.from_dict(data))

    def __repr__(self):
        s = self.spec
        return (
            f"Study({'/'.join(s.valves)}, {s.method}, {self.n_runs} runs, "
            f"factors {', '.join(s.factor_names)})"
        )

    def design(self) -> pd.DataFrame:
        """The run table before running (run, valve, factors in SI)."""
        from .sampling import design

        return design(self.spec)

    @property
    def n_runs(self) -> int:
        """Number of runs of the design (every law)."""
        return len(self.design())

    def output_names(self) -> tuple[str, ...]:
        """Every file a finished study writes."""
        from .figures import figure_names

        return FINAL_NAMES + figure_names(self.spec)

    def plan(self, workers: int | None = None) -> dict[str, Any]:
        """What :meth:`run` would do on local cores, without running anything.

        Returns ``runs``, ``chunks``, ``chunk`` (runs per chunk), ``workers`` and
        ``estimate_s``, a rough wall time: the measured CPU cost of one run of
        each law and solver on the seed bench (docs/study.md, "Performance"),
        scaled by the scenario's length, plus each operating point's
        linearisation and the monitor's runs, spread over the workers; and
        ``build_s``, the one-off compile on an empty cache.
        """
        _check_run_args(None, None, workers)
        design = self.design()
        n_workers = _n_workers(None, workers)
        n = len(design)
        chunk = chunk_size(self.spec, n, n_workers)
        cost = design["valve"].map(lambda law: run_cost_s(self.spec, law)).sum()
        build = sum(_BUILD_S["HF" if law == "HF" else "law"] for law in self.spec.valves)
        return dict(
            runs=n, chunks=math.ceil(n / chunk), chunk=chunk, workers=n_workers,
            estimate_s=float(cost) / min(n_workers, max(1, n)), build_s=build,
        )  # fmt: skip

    # -- running ---------------------------------------------------------------------
    def run(
        self,
        out: str | Path | None = None,
        *,
        client: Any = None,
        scheduler: str | None = None,
        workers: int | None = None,
        resume: bool = False,
        force: bool = False,
        progress: bool | None = True,
    ) -> StudyResult:
        """Run every point of the design; write the output set to ``out`` if given.

        Parameters
        ----------
        out : path, optional
            Output folder (results.parquet, results.csv, study.json,
            sensitivity.csv, figures).  Without it nothing is written.
        client : distributed.Client, optional
            Run the chunks on this Dask cluster.
        scheduler : str, optional
            Address of a Dask scheduler (``tcp://host:8786``) to connect to
            (ValueError after 5 s of trying to connect if unreachable).
        workers : int, optional
            Local worker processes (default: every core); ignored with Dask.
        resume : bool
            Complete the unfinished study in ``out`` (same spec) instead of
            refusing to touch it.
        force : bool
            Replace existing outputs (and an unfinished study).
        progress : bool or None
            Progress bar with ETA on stderr (None: when stderr is a terminal).

        Returns
        -------
        StudyResult
            The table (rows sorted by run), the spec and the run record.
        """
        t_start = time.perf_counter()
        spec = self.spec
        _check_run_args(client, scheduler, workers)
        if spec.jit or spec.solver == "fast":  # every run would compile there
            from ..eha.jitcache import check_cache

            check_cache()
        pooled = client is None and not scheduler and _n_workers(None, workers) > 1
        timing = dict(build_s=0.0)
        names = self.output_names()
        store = None
        if out is not None:  # refuse a folder before the design and the build
            store = ChunkStore(out, spec.digest())
            store.check(names, resume=resume, force=force)
        if pooled:
            figures = out is not None and len(names) > len(FINAL_NAMES)
            design, timing["build_s"] = local.design_overlapped(
                spec, lambda: local.before_runs(spec, figures)
            )
        else:
            design = self.design()
        n = len(design)
        own_client = None
        if client is None and scheduler:
            client = own_client = dask_run.connect(scheduler)
        n_workers = _n_workers(client, workers)
        chunk = chunk_size(spec, n, n_workers)
        done: set[int] = set()
        try:
            if store is not None:
                done = store.open(names, design["run"].tolist(), chunk, resume=resume, force=force)
                chunk = store.chunk
            rows = design.to_dict("records")
            chunks = [(k, rows[a : a + chunk]) for k, a in enumerate(range(0, n, chunk))]
            todo = [(k, r) for k, r in chunks if k not in done]
            collected: dict[int, pd.DataFrame] = {}  # this call's chunks
            built_before = timing["build_s"]  # by before_runs, alongside the design
            t_run = time.perf_counter()
            bar = _bar(progress, n, sum(len(r) for k, r in chunks if k in done))

            def finished(k, out_rows):
                collected[k] = en.as_frame(out_rows, spec)
                if store is not None:
                    store.write(k, collected[k])
                bar.update(len(out_rows))

            try:
                if client is not None:
                    kind = "dask"
                    dask_run.run(client, spec, todo, finished)
                elif not pooled or len(todo) <= 1:
                    kind = "serial"
                    eng = en.engine(spec.to_dict(), spec.digest())
                    timing["build_s"] = eng.warm()
                    for k, r in todo:
                        finished(*en.run_chunk(spec.to_dict(), spec.digest(), k, r)[:2])
                else:
                    kind = "processes"
                    # no more processes than chunks to run
                    timing["build_s"] = local.run_pool(
                        spec, todo, min(n_workers, len(todo)), finished
                    )
            finally:
                bar.close()
            timing["run_s"] = time.perf_counter() - t_run - (timing["build_s"] - built_before)
            # the chunks of an earlier call (resume) from disk, this call's as they came
            table = (store.read_all(have=collected) if store is not None
                     else en.concat(collected.values()))  # fmt: skip
            check_runs(table, design["run"].tolist())  # once each, before any commit
            timing["total_s"] = time.perf_counter() - t_start
            timing["runs_this_call"] = sum(len(r) for _, r in todo)
            info = _info(spec, table, timing, kind, n_workers, chunk, len(done), client)
            if store is not None:
                info["dropped_chunks"] = [dict(file=f, reason=r) for f, r in store.dropped]
            result = StudyResult(table, spec, info)
            if store is not None:
                result.save(store.out, force=True, names=names, parallel=pooled)
                store.close(finished=True)
                store = None
            return result
        finally:
            if store is not None:
                store.close(finished=False)
            if own_client is not None:
                own_client.close()


def chunk_size(spec: StudySpec, n: int, n_workers: int) -> int:
    """Runs per chunk: the spec's, else ~8 chunks per worker within [4, 250]."""
    return spec.chunk or max(4, min(250, math.ceil(n / (8 * n_workers))))


#: CPU seconds of one seed-bench run (1.2 s of scenario) by solver family, compact
#: laws and HF, measured on the 2-core reference machine (docs/study.md)
_RUN_S = {"fast": dict(law=2.5e-3, HF=14e-3), "sundials": dict(law=6.5e-3, HF=24e-3)}
_LINEAR_POINT_S = 8e-3  # one operating point's trim + linearisation + margins
_BUILD_S = dict(law=1.0, HF=6.0)  # JIT build on an empty cache (a warm one: ~0.1 s)


def run_cost_s(spec: StudySpec, law: str) -> float:
    """Rough CPU seconds of one run of ``law`` in ``spec`` (see :meth:`Study.plan`)."""
    from .metrics import METRICS

    family = "fast" if spec.solver in ("fast", "rosenbrock") else "sundials"
    per = _RUN_S[family]["HF" if law == "HF" else "law"]
    plant = per * spec.get_scenario().t_end / 1.2
    kinds = {METRICS[m].kind for m in spec.metrics if m in METRICS}
    linear = _LINEAR_POINT_S * len(spec.operating_points or (None,)) if "linear" in kinds else 0.0
    monitor = 2.0 * _RUN_S["sundials"]["law"] if "monitor" in kinds else 0.0
    return plant + linear + monitor


def max_workers() -> int:
    """Most local worker processes a study starts: 4 per core (more only share the
    cores, each holding the built models, ~100 MB)."""
    return 4 * _cpus()


def _check_run_args(client, scheduler, workers) -> None:
    """TypeError/ValueError naming a bad argument of :meth:`Study.run`."""
    if client is not None and not (
        hasattr(client, "submit") and hasattr(client, "scheduler_info")
    ):
        raise TypeError(f"client={client!r} must be a distributed.Client (or None: local)")
    if scheduler is not None and not isinstance(scheduler, str):
        raise TypeError(f"scheduler={scheduler!r} must be an address string (tcp://host:8786)")
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise TypeError(f"workers={workers!r} must be an integer (or None: every core)")
    cap = max_workers()
    if not 1 <= workers <= cap:
        raise ValueError(
            f"workers={workers!r}; allowed: 1 .. {cap} (4 processes per core of the "
            f"{_cpus()} here; more only share the cores, each holding the built models)"
        )


def _n_workers(client, workers) -> int:
    if client is not None:
        return max(1, len(client.scheduler_info().get("workers", {})))
    return int(workers) if workers else _cpus()


def _bar(progress, total, initial):
    from tqdm import tqdm

    from .._progress import shown

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc="study",
        disable=not shown(progress),
        file=sys.stderr,
        smoothing=0.1,
        mininterval=0.5,
    )


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    from ..io import versions

    out: dict[str, str | None] = dict(versions("pandas"))
    for name in ("pyarrow", "dask", "distributed", "SALib", "tqdm"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:  # pragma: no cover
            out[name] = None
    return out


def _info(spec, table, timing, kind, n_workers, chunk, resumed, client) -> dict:
    failed = table[table["status"] != "ok"]
    solvers = table.loc[table["status"] == "ok", "solver"].value_counts().to_dict()
    n = len(table)
    return dict(
        spec=spec.to_dict(),
        digest=spec.digest(),
        source=spec.source,
        versions=_versions(),
        engine=dict(
            kind=kind,
            workers=n_workers,
            chunk=chunk,
            scheduler=getattr(getattr(client, "scheduler", None), "address", None),
        ),
        n_runs=n,
        n_failed=len(failed),
        resumed_chunks=resumed,
        solvers={str(k): int(v) for k, v in solvers.items()},
        timings=dict(
            timing,
            runs_per_s=timing["runs_this_call"] / timing["run_s"] if timing["run_s"] > 0 else None,
        ),
        failures=[
            dict(run=int(r.run), valve=r.valve, message=r.message)
            for r in failed.head(1000).itertuples()
        ],
    )
