"""When do JIT and the Rosenbrock solver pay off?  One bench against repeated runs.

Measures, interleaved in one run, and prints one JSON object:

* ``one_bench``: wall time of the README's main job as a user runs it, a fresh
  ``ehsvctl bench`` process (all seven models, figures written), with the
  defaults (CVODES/IDAS in CasADi's VM) and with ``--solver rosenbrock --jit
  --keep-going``; ratio opt-in / default (> 1: the opt-in is slower);
* ``repeated``: per model (C5, HF), the cold cost of the first run (graph,
  integrators, JIT compilation) and the warm per-run time of the seed scenario
  for both configurations, in one process; ``break_even_runs`` = extra cold
  cost / per-run saving: the number of runs of one model on one scenario grid
  after which the opt-in is ahead (a study's sweep, a Monte Carlo, a fit).

The opt-in is timed twice: ``rosenbrock_jit`` with an empty compiled-library
cache (:mod:`ehsvctl.eha.jitcache`; the first time on a machine: gcc runs) and
``rosenbrock_jit_cached`` with the libraries already there (any later process
on the same models and scenario grid).

Not a test: it never fails on time; it reports.

    python benchmarks/solver_payoff.py [--rounds N] [--repeat N]
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-m", "ehsvctl"]
OPT_IN = ["--solver", "rosenbrock", "--jit", "--keep-going"]


def _tmp(prefix: str) -> Path:
    d = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, d, True)
    return d


WARM_CACHE = _tmp("payoff-cache-")


def _env(cached: bool) -> dict:
    """The child's environment: the shared warm cache, or a new empty one."""
    d = WARM_CACHE if cached else _tmp("payoff-cold-")
    return dict(os.environ, EHSVCTL_CACHE_DIR=str(d))


def _one_bench(extra: list[str], cached: bool = False) -> float:
    out = Path(tempfile.mkdtemp(prefix="payoff-"))
    try:
        t0 = time.perf_counter()
        subprocess.run(
            [*CLI, "bench", "--out", str(out / "o"), "--no-progress", *extra],
            check=True,
            capture_output=True,
            cwd=out,
            env=_env(cached),
        )
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


_CHILD = """
import json, sys, time
import ehsvctl
from ehsvctl.eha import clear_cache
model, solver, jit, repeat = sys.argv[1], sys.argv[2], sys.argv[3] == "1", int(sys.argv[4])
sc = ehsvctl.seed_scenario()
clear_cache()
t0 = time.perf_counter()
eha = ehsvctl.EHA(model)
eha.simulate(sc, solver=solver, jit=jit)
cold = time.perf_counter() - t0
warm = []
for _ in range(repeat):
    t0 = time.perf_counter()
    eha.simulate(sc, solver=solver, jit=jit)
    warm.append(time.perf_counter() - t0)
print(json.dumps(dict(cold=cold, warm=warm)))
"""


def _repeated(model: str, solver: str, jit: bool, repeat: int, cached: bool = False) -> dict:
    """Cold first run and warm runs in a fresh process (no in-memory caches shared;
    the compiled-library cache shared with ``cached``)."""
    res = subprocess.run(
        [sys.executable, "-c", _CHILD, model, solver, "1" if jit else "0", str(repeat)],
        check=True,
        capture_output=True,
        text=True,
        env=_env(cached),
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--repeat", type=int, default=30, help="warm runs per round (default 30)")
    args = ap.parse_args(argv)
    configs = {
        "default": ("auto", False, False),
        "rosenbrock_jit": ("rosenbrock", True, False),
        "rosenbrock_jit_cached": ("rosenbrock", True, True),
    }

    _one_bench(OPT_IN, cached=True)  # fills the warm cache
    for m in ("C5", "HF"):
        _repeated(m, "rosenbrock", True, 1, cached=True)
    bench = {k: [] for k in configs}
    rep = {(m, k): [] for m in ("C5", "HF") for k in configs}
    for _ in range(args.rounds):
        bench["default"].append(_one_bench([]))
        bench["rosenbrock_jit"].append(_one_bench(OPT_IN))
        bench["rosenbrock_jit_cached"].append(_one_bench(OPT_IN, cached=True))
        for m in ("C5", "HF"):
            for k, (solver, jit, cached) in configs.items():
                rep[(m, k)].append(_repeated(m, solver, jit, args.repeat, cached))

    def spread(xs):
        return dict(median=statistics.median(xs), min=min(xs), max=max(xs))

    out = dict(
        load_average=os.getloadavg(),
        rounds=args.rounds,
        one_bench_s={k: spread(v) for k, v in bench.items()},
        one_bench_ratio_optin_over_default={
            k: statistics.median(bench[k]) / statistics.median(bench["default"])
            for k in ("rosenbrock_jit", "rosenbrock_jit_cached")
        },
        repeated={},
    )
    for m in ("C5", "HF"):
        row = {}
        for k in configs:
            runs = rep[(m, k)]
            row[k] = dict(
                cold_s=spread([r["cold"] for r in runs]),
                per_run_ms=spread([1e3 * statistics.median(r["warm"]) for r in runs]),
            )
        cold = {k: row[k]["cold_s"]["median"] for k in configs}
        per = {k: 1e-3 * row[k]["per_run_ms"]["median"] for k in configs}
        saving = per["default"] - per["rosenbrock_jit"]
        row["per_run_ratio_default_over_optin"] = per["default"] / per["rosenbrock_jit"]
        row["break_even_runs"] = {
            k: (cold[k] - cold["default"]) / saving if saving > 0 else None
            for k in ("rosenbrock_jit", "rosenbrock_jit_cached")
        }
        out["repeated"][m] = row
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
