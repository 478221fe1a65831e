"""Trade-study speed and memory (issue 10 targets), JSON on stdout.

Measured, with every baseline in the same run and interleaved in rounds (the
machine is shared: ratios, medians and spreads, not single times):

* ``c5_1000``: a 1000-run C5 seed-bench LHS over mass, kp, C_Lk (metrics
  x_max, p12_max, track_nrmse) through ``Study.run`` on 2 local workers:
  seconds of running after the build, per solver (auto, auto + JIT, fast).
* ``end_to_end``: the same study through the CLI (``ehsvctl study run``, a
  fresh process: import, build, runs, files) against the plain per-point loop
  (a fresh process: ``EHA(...)`` per point, ``simulate``, the same metrics,
  a CSV) and against that loop on a 2-process pool (the strongest plain
  script); target: CLI >= 6x faster than the plain loop.  ``cli`` finds the
  study's compiled libraries in the cache (:mod:`ehsvctl.eha.jitcache`:
  a repeated study, or any later one on the same model and scenario),
  ``cli_cold`` starts from an empty cache (a first study: gcc runs).
  ``steal_share``: the hypervisor's steal time over each call (/proc/stat),
  so a slow spell of the host can be told from one of the code.
* ``hf_1000``: HF, 1000 runs, running after the build (target <= 10 s).
* ``stream_100k``: a 100,000-run study (short 0.05 s scenario: the claim is
  about streaming results, not run length) in a child process: peak RSS of
  the largest process and of parent + workers (RSS sum, which counts the
  forked workers' shared pages in each, and PSS sum; target <= 500 MB).
* ``dask``: per-run overhead of a LocalCluster (2 workers, loopback) over
  the local pool on the same design, and per task (chunks of 1 run).
* ``thread_map``: CasADi's thread ``map`` of the chained segment integrators
  (2 threads) against 2 forked processes, integration only, the same points.
* ``cpu``: CPU seconds per run in one process (plain loop against the study
  engine per solver, C5 and HF): the load-independent view on a shared machine.

Compiled libraries (:mod:`ehsvctl.eha.jitcache`) go to a cache of this run
only: a section's first build compiles, later rounds load them.

``fast(exact graph)`` is the fast solver with Rosenbrock on the exact model
graph (``integrators.EXP_FLOOR = None``): the solver before the exp-tail cut
(``integrators.cut_exp_tails``), as a baseline in the same run.

    python benchmarks/study_speed.py [--runs 1000] [--rounds 3] [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PY = sys.executable

FACTORS = {
    "mass": {"range": [150.0, 600.0]},
    "kp": {"range": [1.0, 3.0]},
    "clk": {"range": [2e-13, 2e-12], "scale": "log"},
}
METRICS = ["x_max", "p12_max", "track_nrmse"]


def spec(n, valve="C5", solver="auto", jit=False, **extra):
    st = dict(valve=valve, method="lhs", samples=n, seed=11, metrics=METRICS, solver=solver)
    if jit:
        st["jit"] = True
    d = {"study": st, "factors": dict(FACTORS)}
    if valve == "HF":
        d["factors"] = {k: v for k, v in FACTORS.items() if k != "clk"}
        d["factors"]["c"] = {"range": [5e-6, 8e-6]}
    d.update(extra)
    return d


def write_toml(path, d):
    import tomli_w

    Path(path).write_text(tomli_w.dumps(d))
    return path


def steal_s() -> float:
    """CPU seconds stolen by the hypervisor since boot, all CPUs (/proc/stat;
    NaN where there is none): a host's slow spell shows here, not in the load."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


def stats(xs):
    xs = np.asarray(xs, float)
    return dict(median=float(np.median(xs)), min=float(xs.min()), max=float(xs.max()), n=len(xs))


# -- 1. running after the build, per solver ---------------------------------------------
#: the fast solver on Rosenbrock's exact graph (no exp-tail cut): the solver
#: before integrators.cut_exp_tails, measured in the same run as a baseline
EXACT = "fast(exact graph)"


@contextlib.contextmanager
def exp_floor(key):
    """Rosenbrock's graph for variant ``key``: exact for EXACT, else the default cut."""
    from ehsvctl.eha import integrators as ig

    keep = ig.EXP_FLOOR
    ig.EXP_FLOOR = None if key == EXACT else keep
    try:
        yield
    finally:
        ig.EXP_FLOOR = keep


def _key(s, j):
    return EXACT if s == EXACT else f"{s}{'+jit' if j else ''}"


def c5_running(
    n,
    rounds,
    valve="C5",
    solvers=(("auto", False), ("auto", True), ("fast", False), (EXACT, False)),
):
    import ehsvctl

    out = {_key(s, j): dict(run_s=[], build_s=[], fallbacks=[], failed=[]) for s, j in solvers}
    for _ in range(rounds):
        for s, j in solvers:
            key = _key(s, j)
            ehsvctl.eha.clear_cache()
            from ehsvctl.study import engine

            engine._ENGINES.clear()
            with exp_floor(key):  # the forked workers inherit it
                st = ehsvctl.Study.from_dict(spec(n, valve, "fast" if s == EXACT else s, j))
                res = st.run(workers=2, progress=False)
            t = res.info["timings"]
            out[key]["run_s"].append(t["run_s"])
            out[key]["build_s"].append(t["build_s"])
            out[key]["fallbacks"].append(int(res.table["solver"].str.contains("fallback").sum()))
            out[key]["failed"].append(res.info["n_failed"])
    return {
        k: dict(run_s=stats(v["run_s"]), build_s=stats(v["build_s"]), fallbacks=v["fallbacks"],
                failed=v["failed"], ms_per_run_per_core=1e3 * 2 * np.median(v["run_s"]) / n)
        for k, v in out.items()
    }  # fmt: skip


# -- 2. end to end: CLI against the plain loop ------------------------------------------
PLAIN = textwrap.dedent(
    """
    import sys, csv
    import numpy as np
    import ehsvctl
    from ehsvctl.study.sampling import design
    from ehsvctl.study.spec import StudySpec
    import json
    spec = StudySpec.from_dict(json.loads(sys.argv[1]))
    rows = design(spec).to_dict("records")
    sc = ehsvctl.seed_scenario()
    workers = int(sys.argv[3])

    def one(r):
        eha = ehsvctl.EHA("C5", mass=r["mass"], kp=r["kp"], valve_params=dict(clk=r["clk"]))
        res = eha.simulate(sc)
        x, com = res["x"], res["com"]
        span = max(com.max(), sc.x0) - min(com.min(), sc.x0)
        return [r["run"], r["mass"], r["kp"], r["clk"], x.max(), np.abs(res["p12"]).max(),
                100 * np.sqrt(np.mean((x - com) ** 2)) / span]

    if workers > 1:
        import multiprocessing as mp
        with mp.get_context("fork").Pool(workers) as pool:
            out = pool.map(one, rows, chunksize=16)
    else:
        out = [one(r) for r in rows]
    with open(sys.argv[2], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "mass", "kp", "clk", "x_max", "p12_max", "track_nrmse"])
        w.writerows(out)
    """
)


def end_to_end(n, rounds, solver):
    tmp = Path(tempfile.mkdtemp(prefix="study-bench-"))
    d = spec(n, solver=solver)
    path = write_toml(tmp / "s.toml", d)
    # the compiled-library cache (ehsvctl.eha.jitcache): "cli" finds the study's
    # libraries there (compiled by an untimed first call), "cli_cold" starts empty
    warm_cache = tmp / "cache-warm"
    # Python's own bytecode caching, as on a user's machine (an environment with
    # PYTHONDONTWRITEBYTECODE set recompiles every edited module in every process)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(OMP_NUM_THREADS="1", EHSVCTL_CACHE_DIR=str(warm_cache))

    def cli(cold=False, k=[0]):  # noqa: B006  (a counter of output folders)
        k[0] += 1
        cmd = [PY, "-m", "ehsvctl", "study", "run", str(path), "--out", str(tmp / f"o{k[0]}")]
        e = dict(env, EHSVCTL_CACHE_DIR=str(tmp / f"cache-cold{k[0]}")) if cold else env
        subprocess.run(cmd + ["--no-progress", "--workers", "2"], check=True, env=e,
                       capture_output=True)  # fmt: skip

    def plain(workers):
        def go():
            out = tmp / f"plain{workers}.csv"
            subprocess.run([PY, "-c", PLAIN, json.dumps(d), str(out), str(workers)], check=True,
                           env=env, capture_output=True)  # fmt: skip

        return go

    cli()  # fills the warm cache (and writes the bytecode of what it imports)
    fns = {
        "cli": cli,
        "cli_cold": lambda: cli(cold=True),
        "plain_loop": plain(1),
        "plain_pool2": plain(2),
    }
    times = {k: [] for k in fns}
    steal = {k: [] for k in fns}  # CPU time the hypervisor gave to others meanwhile
    for _ in range(rounds):
        for k, fn in fns.items():
            s0, t0 = steal_s(), time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
            steal[k].append(steal_s() - s0)
    # the plain loop scores the same rows (the study runs a parametric model:
    # solver-tolerance agreement, docs/eha.md)
    import pandas as pd

    a = pd.read_csv(tmp / "plain1.csv")
    b = pd.read_parquet(tmp / "o1" / "results.parquet")
    agree = float(np.max(np.abs(a["x_max"].to_numpy() - b["x_max"].to_numpy())))

    def ratio(a, b):
        return [p / c for p, c in zip(times[a], times[b], strict=True)]

    ratios = ratio("plain_loop", "cli")
    ncpu = os.cpu_count() or 1
    return dict(
        seconds={k: stats(v) for k, v in times.items()},
        speedup_over_plain_loop=stats(ratios),
        speedup_over_plain_loop_cold_cache=stats(ratio("plain_loop", "cli_cold")),
        speedup_over_plain_pool2=stats(ratio("plain_pool2", "cli")),
        # the hypervisor's steal over each call, as a share of its wall time x cpus
        steal_share={k: stats(np.divide(steal[k], times[k]) / ncpu) for k in fns},
        x_max_max_abs_diff_m=agree,
        target_ge_6x=bool(np.median(ratios) >= 6.0),
    )


# -- 3. streaming 100k runs -------------------------------------------------------------
STREAM = textwrap.dedent(
    """
    import json, resource, sys, threading, time
    import psutil
    import ehsvctl
    peak = {"tree": 0, "pss": 0}
    me = psutil.Process()
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            try:
                procs = [me] + me.children(recursive=True)
                peak["tree"] = max(peak["tree"], sum(p.memory_info().rss for p in procs))
                # PSS shares the forked workers' common pages out fairly
                peak["pss"] = max(peak["pss"], sum(p.memory_full_info().pss for p in procs))
            except psutil.Error:
                pass
            time.sleep(0.2)

    threading.Thread(target=watch, daemon=True).start()
    res = ehsvctl.Study.from_dict(json.loads(sys.argv[1])).run(sys.argv[2], workers=2,
                                                               progress=False)
    stop.set()
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(json.dumps(dict(n=len(res.table), run_s=res.info["timings"]["run_s"],
                          peak_rss_largest_mb=max(own, kids) / 1024,
                          peak_rss_tree_mb=peak["tree"] / 2**20,
                          peak_pss_tree_mb=peak["pss"] / 2**20)))
    """
)


def stream(n):
    short = dict(t_end=0.05, x0=0.0, com=[[0.0, 0.01]], load=[[0.0, 0.0]], psr=[[0.0, 20e6]])
    d = spec(n, scenario=short)
    d["study"]["metrics"] = ["x_max", "p12_max"]
    tmp = Path(tempfile.mkdtemp(prefix="study-stream-"))
    t0 = time.perf_counter()
    r = subprocess.run([PY, "-c", STREAM, json.dumps(d), str(tmp / "out")], check=True,
                       capture_output=True, text=True)  # fmt: skip
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["wall_s"] = time.perf_counter() - t0
    # the target on the largest process and on the whole tree (PSS: shared pages once)
    out["target_le_500mb"] = bool(max(out["peak_rss_largest_mb"], out["peak_pss_tree_mb"]) <= 500)
    return out


# -- 4. Dask overhead -------------------------------------------------------------------
def dask_overhead(n, rounds):
    import distributed

    import ehsvctl

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                       dashboard_address=None)  # fmt: skip
    client = distributed.Client(cluster, set_as_default=False)
    try:
        st = ehsvctl.Study.from_dict(spec(n))
        st.run(client=client, progress=False)  # every worker builds once
        one = ehsvctl.Study.from_dict({**spec(n), "study": {**spec(n)["study"], "chunk": 1}})
        one.run(client=client, progress=False)
        t = {"dask": [], "local": [], "dask_chunk1": []}
        for _ in range(rounds):
            for k, s, kw in (("dask", st, dict(client=client)), ("local", st, dict(workers=2)),
                             ("dask_chunk1", one, dict(client=client))):  # fmt: skip
                t0 = time.perf_counter()
                s.run(progress=False, **kw)
                t[k].append(time.perf_counter() - t0)
        per_run = [(a - b) / n for a, b in zip(t["dask"], t["local"], strict=True)]
        per_task = [(a - b) / n for a, b in zip(t["dask_chunk1"], t["local"], strict=True)]
        return dict(
            seconds={k: stats(v) for k, v in t.items()},
            overhead_per_run_ms=stats(1e3 * np.array(per_run)),
            overhead_per_task_ms=stats(1e3 * np.array(per_task)),
            note="dask: chunks as in a local run; dask_chunk1: one run per task; "
            "overheads against the local 2-process pool on the same design (workers warm)",
        )
    finally:
        client.close()
        cluster.close(timeout=20)


# -- 5. CasADi thread map vs processes --------------------------------------------------
def thread_map(n, rounds):
    """Integration only: chained CVODES segments as one MX Function, map over n."""
    import casadi as ca

    import ehsvctl
    from ehsvctl.eha.parametric import ParametricEHA
    from ehsvctl.eha.runner import _runner
    from ehsvctl.eha.simulate import DEFAULT_OPTIONS

    sc = ehsvctl.seed_scenario()
    pm = ParametricEHA(ehsvctl.EHA("C5"), ["mass", "kp", "clk"])
    pt = pm.at()
    R, _ = _runner(pt, sc, sc.t_end, 1e-3, dict(DEFAULT_OPTIONS))
    x0s, p = ca.MX.sym("x0", 6), ca.MX.sym("p", 3)
    xs, xcur = [], x0s
    for F, _a, _rel, u_cols, keep, _off in R.segments:
        u = ca.DM(u_cols.reshape(F.args["u"][1], order="F"))
        xf = F.f(x0=xcur, u=u, p=p)["xf"]
        xs.append(xf[:, :keep])
        xcur = xf[:, -1]
    G = ca.Function("G", [x0s, p], [ca.horzcat(*xs)])
    rng = np.random.default_rng(0)
    P = np.vstack([rng.uniform(150, 600, n), rng.uniform(1, 3, n), rng.uniform(2e-13, 2e-12, n)])
    X0 = np.tile(pt.initial_state()[0], (n, 1)).T
    Gt = G.map(n, "thread", 2)
    Gs = G.map(n)

    def procs():
        import multiprocessing as mp

        half = n // 2
        with mp.get_context("fork").Pool(2) as pool:
            pool.starmap(
                _run_part, [(G, X0[:, :half], P[:, :half]), (G, X0[:, half:], P[:, half:])]
            )

    t = {"thread_map_2": [], "processes_2": [], "serial": []}
    for _ in range(rounds):
        for k, fn in (("thread_map_2", lambda: Gt(X0, P)), ("processes_2", procs),
                      ("serial", lambda: Gs(X0, P))):  # fmt: skip
            t0 = time.perf_counter()
            fn()
            t[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in t.items()}
    return dict(
        seconds={k: stats(v) for k, v in t.items()},
        faster=min(("thread_map_2", "processes_2"), key=med.get),
        speedup_thread_over_serial=med["serial"] / med["thread_map_2"],
        speedup_processes_over_serial=med["serial"] / med["processes_2"],
    )


# -- 6. CPU time per run (one process, interleaved): what the load does not change ------
def cpu_per_run(n, rounds):
    """CPU seconds per run in one process: the plain per-point loop (EHA build +
    simulate + metrics) against the study engine (parametric model) per solver.

    On a shared machine the wall clock of a 2-process pool says more about the
    neighbours than about the code; CPU time per run (``time.process_time``)
    does not, and the quiet-machine running time of a 2-worker study is about
    n x CPU per run / 2.
    """
    import ehsvctl
    from ehsvctl.study.engine import Engine
    from ehsvctl.study.metrics import METRICS as M
    from ehsvctl.study.sampling import design
    from ehsvctl.study.spec import StudySpec

    out = {}
    for valve in ("C5", "HF"):
        base = spec(n, valve)
        rows = design(StudySpec.from_dict(base)).to_dict("records")
        names = list(base["factors"])
        sc = ehsvctl.seed_scenario()
        engines = {}
        for s, j in (("auto", False), ("auto", True), ("fast", False), (EXACT, False)):
            with exp_floor(_key(s, j)):
                e = Engine(StudySpec.from_dict(spec(n, valve, "fast" if s == EXACT else s, j)))
                e.warm()
            engines[_key(s, j)] = e

        def plain(r, valve=valve, names=names, sc=sc):
            ev = {k: r[k] for k in names if k in ("mass", "kp")}
            vp = {k: r[k] for k in names if k not in ev}
            res = ehsvctl.EHA(valve, valve_params=vp, **ev).simulate(sc)
            return [M[m].fn(res) for m in METRICS]

        fns = {"plain_loop": lambda r, p=plain: p(r)}
        for k, e in engines.items():
            fns[k] = lambda r, e=e, names=names: e.run_row(0, e.spec.valves[0],
                                                           {m: r[m] for m in names})  # fmt: skip
        cpu = {k: [] for k in fns}
        fallbacks = dict.fromkeys(engines, 0)
        for _ in range(rounds):
            for k, fn in fns.items():
                with exp_floor(k):
                    t0 = time.process_time()
                    out_rows = [fn(r) for r in rows]
                    cpu[k].append((time.process_time() - t0) / len(rows))
                if k in fallbacks:
                    fallbacks[k] = sum("fallback" in o["solver"] for o in out_rows)
        med = {k: float(np.median(v)) for k, v in cpu.items()}
        out[valve] = dict(
            cpu_ms_per_run={k: stats(1e3 * np.array(v)) for k, v in cpu.items()},
            plain_over={k: med["plain_loop"] / v for k, v in med.items() if k != "plain_loop"},
            quiet_2core_running_s_for_1000={k: 1000 * v / 2 for k, v in med.items()},
            fallbacks=fallbacks,
        )
    return out


def _run_part(G, X0, P):
    return np.asarray(G.map(X0.shape[1])(X0, P)).shape


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--stream", type=int, default=100_000, help="runs of the streaming study")
    ap.add_argument("--e2e-solver", default="fast", help="the CLI study's solver")
    ap.add_argument("--cpu-runs", type=int, default=100, help="runs per round of 'cpu'")
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    ap.add_argument("--only", default="", help="comma-separated sections")
    a = ap.parse_args(argv)
    if a.quick:
        a.runs, a.rounds, a.stream = 40, 1, 400
    # a compiled-library cache of this run only: a section's first build compiles,
    # its later rounds load (build_s: max = cold, median = from the cache)
    os.environ["EHSVCTL_CACHE_DIR"] = tempfile.mkdtemp(prefix="study-bench-cache-")
    only = set(filter(None, a.only.split(",")))
    want = lambda k: not only or k in only
    out: dict = dict(machine=dict(cpus=os.cpu_count(), load_avg=os.getloadavg()))
    if want("c5_1000"):
        out["c5_1000"] = c5_running(a.runs, a.rounds)
        best = min(v["run_s"]["median"] for v in out["c5_1000"].values())
        out["c5_1000"]["target_le_2s_best_solver"] = bool(best <= 2.0)
    if want("end_to_end"):
        out["end_to_end"] = end_to_end(a.runs, a.rounds, a.e2e_solver)
    if want("hf_1000"):
        out["hf_1000"] = c5_running(a.runs, a.rounds, "HF", (("auto", False), ("fast", False)))
        best = min(v["run_s"]["median"] for v in out["hf_1000"].values())
        out["hf_1000"]["target_le_10s_best_solver"] = bool(best <= 10.0)
    if want("dask"):
        out["dask"] = dask_overhead(min(a.runs, 400), a.rounds)
    if want("thread_map"):
        out["thread_map"] = thread_map(min(a.runs, 200), a.rounds)
    if want("cpu"):
        out["cpu"] = cpu_per_run(min(a.runs, a.cpu_runs), a.rounds)
    if want("stream_100k"):
        out["stream_100k"] = stream(a.stream)
    out["machine"]["load_avg_end"] = os.getloadavg()
    out["machine"]["peak_rss_this_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
