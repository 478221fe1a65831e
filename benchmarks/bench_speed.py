"""Speed of the seed bench: ehsvctl (CasADi CVODES/IDAS, Rosenbrock) against scipy LSODA.

Measures, in one run on this machine, and prints one JSON object:

* machine info (CPU, load average, library versions) and whether the JIT
  works (a C compiler reachable by CasADi's ``shell`` compiler); the
  benchmark uses JIT when it does and says so when it does not;
* cold build time of the C5 and HF simulators (symbolic graph, integrators,
  JIT compilation) reported apart from the runs;
* per-run time (median and min of ``--repeat`` >= 20 runs) of the seed
  scenario for C5 and HF, with and without JIT, with the default solver
  (CVODES/IDAS) and with ``solver="rosenbrock"``, and the integrate-only part;
* the CVODES/IDAS counters of one run (steps, rhs evaluations, Jacobians =
  LU factorisations, Newton iterations, error-test and convergence failures)
  and CasADi's own per-callback timers;
* the same C5 EHA equations written in numpy and integrated by
  ``scipy.integrate.solve_ivp(method="LSODA")`` with the same rtol/atol on
  the same scaled states, restarted at the same switch times (the issue's
  baseline), timed interleaved with ehsvctl so both see the same machine
  load; a ``math``-module variant of the right-hand side is reported too;
* accuracy of each against a tight reference (CVODES rtol 1e-10, cross-checked
  against scipy Radau at rtol 1e-10) as max |x_J error| and NRMSE%;
* an equal-accuracy comparison from the work-precision curves of each solver
  and LSODA over a tolerance sweep (``_work_precision.py``);
* the ratios and, per solver, one boolean per target (C5 <= 5 ms, HF <= 50 ms,
  ratio >= 30 at the same tolerances with equal or better accuracy, or at
  equal accuracy).

Not a test: it never fails on time; it reports.

    python benchmarks/bench_speed.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import time

import numpy as np
from _baseline import check_same_equations, make_numpy_rhs, scipy_run
from _timing import interleaved
from _work_precision import work_precision

import ehsvctl
from ehsvctl.metrics import nrmse

TARGET_C5_S = 5e-3
TARGET_HF_S = 50e-3
TARGET_RATIO = 30.0
#: ehsvctl solvers compared (``simulate(solver=...)``) and their report names
SOLVERS = {"auto": "cvodes", "rosenbrock": "rosenbrock"}


def _summary(ts):
    return dict(median_s=statistics.median(ts), min_s=min(ts), max_s=max(ts), n=len(ts))


def _errors(x, x_ref):
    return dict(max_abs_x_m=float(np.max(np.abs(x - x_ref))), nrmse_x_pct=nrmse(x, x_ref))


def jit_available() -> tuple[bool, str]:
    """Can CasADi JIT-compile here (``shell`` compiler, i.e. a working C compiler)?"""
    import casadi as ca

    x = ca.SX.sym("x")
    try:
        f = ca.Function(
            "jit_probe",
            [x],
            [2 * x],
            dict(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False}),
        )
        ok = float(f(3.0)) == 6.0
        return ok, "ok" if ok else "JIT probe gave a wrong value"
    except Exception as exc:
        return False, " ".join(str(exc).split())[-200:]


def _machine() -> dict:
    import casadi
    import scipy

    cpu = ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), ""
            )
    except OSError:
        pass
    return dict(
        platform=platform.platform(),
        cpu=cpu or platform.processor(),
        cpu_count=os.cpu_count(),
        python=platform.python_version(),
        numpy=np.__version__,
        scipy=scipy.__version__,
        casadi=casadi.__version__,
        load_average_start=list(os.getloadavg()),
    )


def _timer_cost(n=20000) -> float:
    """Seconds per process-CPU-clock read (the syscall CasADi makes per callback)."""
    t0 = time.perf_counter()
    for _ in range(n):
        time.process_time()
    return (time.perf_counter() - t0) / n


def _label(name, solver, jit):
    return f"{name}{'_rosenbrock' if solver == 'rosenbrock' else ''}{'_jit' if jit else ''}"


def _build_model(name, jit, solver, sc):
    """A fresh EHA and its first run, which builds (and compiles) the simulator."""
    eha = ehsvctl.EHA(valve=name)
    t0 = time.perf_counter()
    res = eha.simulate(sc, jit=jit, solver=solver)
    first = time.perf_counter() - t0
    st = res.stats
    return (
        eha,
        res,
        dict(
            build_s=float(st["build_time"]),
            first_run_incl_build_s=first,
            jit=bool(st["jit"]),
            solver=solver,
            solver_stats={
                k: st[k]
                for k in (
                    "solver",
                    "nsteps",
                    "nfevals",
                    "nlinsetups",
                    "nniters",
                    "netfails",
                    "nncfails",
                    "n_segments",
                )
            },
        ),
    )


def main(repeat: int = 20) -> dict:
    repeat = max(int(repeat), 20)
    sc = ehsvctl.seed_scenario()
    t_end = float(sc.t_end)
    grid = np.round(np.arange(0.0, t_end + 0.5e-3, 1e-3), 12)
    report = dict(benchmark="seed bench speed", machine=_machine())
    jit_ok, jit_msg = jit_available()
    if not jit_ok:
        print(
            f"bench_speed: JIT unavailable ({jit_msg}); timing the CasADi VM only", file=sys.stderr
        )
    report["jit"] = dict(available=jit_ok, message=jit_msg)

    # --- ehsvctl: cold build of each simulator (reported apart) -----------------------
    ehsvctl.eha.clear_cache()
    runs, models = {}, {}
    for solver in SOLVERS:
        for name in ("C5", "HF"):
            for jit in (False, True) if jit_ok else (False,):
                label = _label(name, solver, jit)
                try:
                    models[label] = _build_model(name, jit, solver, sc)
                    runs[label] = models[label][2]
                except Exception as exc:
                    runs[label] = dict(error=" ".join(str(exc).split())[:300])
    best = {s_: {n: _label(n, s_, jit_ok) for n in ("C5", "HF")} for s_ in SOLVERS}
    c5_label = best["auto"]["C5"]
    c5, res_c5, _ = models[c5_label]
    rtol, atol = float(res_c5.stats["rtol"]), float(res_c5.stats["atol"])

    # --- tight reference, cross-checked by Radau ---------------------------------------
    x_ref = np.asarray(c5.simulate(sc, rtol=1e-10, atol=1e-12)["x"], dtype=float)
    x_radau = scipy_run(c5, sc, grid, 1e-10, 1e-12, "math", "Radau")
    ref_check = float(np.max(np.abs(x_radau - x_ref)))

    # --- LSODA baseline, same equations and tolerances, interleaved with ehsvctl -------
    rhs_diff = max(check_same_equations(c5, make_numpy_rhs(c5, k)) for k in ("numpy", "math"))
    err_lsoda = _errors(scipy_run(c5, sc, grid, rtol, atol), x_ref)
    err_math = _errors(scipy_run(c5, sc, grid, rtol, atol, "math"), x_ref)
    err = {
        SOLVERS[s_]: _errors(np.asarray(models[best[s_]["C5"]][1]["x"], dtype=float), x_ref)
        for s_ in SOLVERS
    }

    # equal accuracy from every solver's work-precision curve
    wp = work_precision(
        c5,
        sc,
        grid,
        x_ref,
        rtol,
        atol,
        {SOLVERS[s_]: dict(solver=s_, jit=jit_ok) for s_ in SOLVERS},
    )
    # --- every timing interleaved in rounds, so all see the same machine load ---------
    walls = {k: [] for k in models}

    def ours(label):
        e, _, info = models[label]
        return lambda: walls[label].append(
            e.simulate(sc, jit=info["jit"], solver=info["solver"]).stats["wall_time"]
        )

    fns = {k: ours(k) for k in models}
    fns.update(
        lsoda_numpy=lambda: scipy_run(c5, sc, grid, rtol, atol),
        lsoda_math=lambda: scipy_run(c5, sc, grid, rtol, atol, "math"),
    )
    inner = {k: 3 for k in fns if not k.startswith("lsoda")}
    T = interleaved(fns, repeat, inner)
    for k in models:
        runs[k].update(
            run=_summary(T[k]),
            integrate_only_median_s=statistics.median(walls[k]),
            python_overhead_median_s=statistics.median(T[k]) - statistics.median(walls[k]),
        )
    med = {k: statistics.median(v) for k, v in T.items()}
    ratio = {SOLVERS[s_]: med["lsoda_numpy"] / med[best[s_]["C5"]] for s_ in SOLVERS}

    # --- where the time goes: CasADi's per-callback timer (a process-CPU-clock read) ---
    st = runs[c5_label]["solver_stats"]
    n_cb = st["nfevals"] + st["nlinsetups"]  # rhs and Jacobian callbacks
    clock = _timer_cost()
    integ = runs[c5_label]["integrate_only_median_s"]

    targets = {}
    for s_, name in SOLVERS.items():
        acc_ok = err[name]["max_abs_x_m"] <= err_lsoda["max_abs_x_m"]
        eq = wp["solvers"][name]["speed_ratio_at_baseline_error"]
        targets[name] = dict(
            c5_run_le_5ms=runs[best[s_]["C5"]]["run"]["median_s"] <= TARGET_C5_S,
            hf_run_le_50ms=runs[best[s_]["HF"]]["run"]["median_s"] <= TARGET_HF_S,
            ratio_ge_30_same_tolerances=ratio[name] >= TARGET_RATIO,
            accuracy_equal_or_better_same_tolerances=acc_ok,
            ratio_ge_30_same_tolerances_and_accuracy=bool(ratio[name] >= TARGET_RATIO and acc_ok),
            ratio_ge_30_at_equal_accuracy=bool(eq >= TARGET_RATIO),
        )
    report.update(
        tolerances=dict(
            rtol=rtol,
            atol=atol,
            on="scaled O(1) states (same for LSODA)",
            reference="CVODES rtol 1e-10 atol 1e-12, checked against scipy "
            "Radau rtol 1e-10 atol 1e-12",
            reference_vs_radau_max_abs_x_m=ref_check,
        ),
        ehsvctl=runs,
        compared={SOLVERS[s_]: best[s_] for s_ in SOLVERS},
        interleaved_timing={k: _summary(v) for k, v in T.items()},
        scipy_lsoda_c5=dict(
            rhs_max_rel_diff_vs_casadi=rhs_diff,
            same_equations=rhs_diff < 1e-9,
            numpy_run_median_s=med["lsoda_numpy"],
            math_variant_run_median_s=med["lsoda_math"],
        ),
        accuracy_vs_reference=dict(
            **{f"ehsvctl_c5_{k}": v for k, v in err.items()},
            scipy_lsoda_c5=err_lsoda,
            scipy_lsoda_c5_math_variant=err_math,
        ),
        speed_ratio_lsoda_over_ehsvctl=ratio,
        speed_ratio_lsoda_math_over_ehsvctl={
            SOLVERS[s_]: med["lsoda_math"] / med[best[s_]["C5"]] for s_ in SOLVERS
        },
        equal_accuracy=wp,
        time_breakdown_c5_cvodes=dict(
            run_median_s=runs[c5_label]["run"]["median_s"],
            integrate_only_median_s=integ,
            python_overhead_median_s=runs[c5_label]["python_overhead_median_s"],
            integrate_per_step_s=integ / st["nsteps"],
            callbacks_per_run=n_cb,
            process_clock_read_s=clock,
            casadi_timer_clock_reads_s_est=2 * n_cb * clock,
            note="CasADi's OracleFunction::calc_function times every rhs/Jacobian "
            "callback with std::clock() (a process-CPU-clock syscall) at tic and "
            "toc; the estimate is 2 reads per callback at the cost measured here "
            "(benchmarks/bench_bounds.py measures it)",
        ),
        peak_rss_this_process_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        targets=dict(
            jit_used=jit_ok,
            **targets,
            all_met_by=[k for k, v in targets.items() if all(v.values())],
        ),
    )
    report["machine"]["load_average_end"] = list(os.getloadavg())
    print(json.dumps(report, indent=2, default=str))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="runs per timing (>= 20)")
    main(ap.parse_args().repeat)
