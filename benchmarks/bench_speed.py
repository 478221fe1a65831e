"""Speed of the seed bench: ehsvctl (CasADi CVODES/IDAS, Rosenbrock) against the
strongest plain-Python competitors.

Measures, in one run on this machine, and prints one JSON object:

* machine info (CPU, load average, library versions) and whether the JIT
  works (a C compiler reachable by CasADi's ``shell`` compiler); the
  benchmark uses JIT when it does and says so when it does not;
* cold build time of the C5 and HF simulators (symbolic graph, integrators,
  JIT compilation) reported apart from the runs;
* per-run time (median, quartiles, min, max of ``--repeat`` >= 20 runs) of the
  seed scenario for C5 and HF, with and without JIT, with the default solver
  (CVODES/IDAS), with ``solver="rosenbrock"`` and with ``solver="fast"``
  (Rosenbrock with JIT, CVODES/IDAS where it fails: a solver that always
  completes), and the integrate-only part;
* the CVODES/IDAS counters of one run and CasADi's own per-callback timers;
* the baselines (``_baseline.py``): the same C5 EHA equations written by hand,
  restarted at the same switch times, at the same rtol/atol on the same scaled
  states.  Headline competitors, what a careful user would write:
  ``scipy.integrate.odeint`` and ``solve_ivp(method="LSODA")`` with a
  ``math``-module right-hand side and its analytic Jacobian, and python-control's
  ``input_output_response`` on an equivalent ``nlsys`` (LSODA with the same
  Jacobian: its fastest method here; BDF, Radau and the RK45 default are
  3-4x slower).  The *strongest* is the fastest of the scipy ones in this
  run.  Labelled extras: the earlier baselines (numpy-on-scalars rhs, no
  Jacobian; ``math`` rhs without Jacobian);
* every timing interleaved in rounds, one call of each per round, so ehsvctl
  and every baseline get the same repeats under the same load; ratios are
  reported as the ratio of medians and as quartiles of the per-round ratios;
* accuracy of each against a tight reference (CVODES rtol 1e-10, cross-checked
  against scipy Radau at rtol 1e-10) as max |x_J error| and NRMSE%;
* an equal-accuracy comparison from the work-precision curves of each solver
  and the strongest baseline over a tolerance sweep (``_work_precision.py``),
  read only inside both solvers' measured error ranges;
* per solver, one boolean per target (C5 <= 5 ms, HF <= 50 ms, C5 >= 20x the
  strongest baseline at the same tolerances and at equal accuracy, issue 15;
  the >= 50x goal is reported beside it).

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
from _baseline import (
    check_same_equations,
    check_same_jacobian,
    control_run,
    make_math_jacobian,
    make_numpy_rhs,
    scipy_run,
)
from _timing import interleaved
from _work_precision import work_precision

import ehsvctl
from ehsvctl.metrics import nrmse

TARGET_C5_S = 5e-3
TARGET_HF_S = 50e-3
TARGET_RATIO = 20.0  # issue 15: against the strongest baseline
GOAL_RATIO = 50.0
#: ehsvctl solvers compared (``simulate(solver=...)``) and their report names
SOLVERS = {"auto": "cvodes", "rosenbrock": "rosenbrock", "fast": "fast"}
#: solvers that complete every run (CVODES/IDAS; "fast" falls back to them)
ALWAYS_COMPLETES = {"cvodes": True, "rosenbrock": False, "fast": True}
#: name -> (runner, keywords); runner(eha, scenario, grid, rtol, atol, **keywords)
BASELINES = {
    "odeint_math_jac": (scipy_run, dict(kind="math", method="odeint", jac=True)),
    "solve_ivp_lsoda_math_jac": (scipy_run, dict(kind="math", method="LSODA", jac=True)),
    "control_lsoda_jac": (control_run, dict(method="LSODA", jac=True)),
    "odeint_math": (scipy_run, dict(kind="math", method="odeint")),
    "solve_ivp_lsoda_math": (scipy_run, dict(kind="math", method="LSODA")),
    "solve_ivp_lsoda_numpy": (scipy_run, dict(kind="numpy", method="LSODA")),
}
BASELINE_LABELS = {
    "odeint_math_jac": "scipy odeint (ODEPACK LSODA), math rhs + analytic Jacobian",
    "solve_ivp_lsoda_math_jac": "scipy solve_ivp LSODA, math rhs + analytic Jacobian",
    "control_lsoda_jac": "python-control input_output_response (nlsys), solve_ivp LSODA, "
    "math rhs + analytic Jacobian (its fastest method here; BDF, Radau and the RK45 "
    "default are 3-4x slower)",
    "odeint_math": "extra: scipy odeint, math rhs, finite-difference Jacobian",
    "solve_ivp_lsoda_math": "extra: solve_ivp LSODA, math rhs, no Jacobian",
    "solve_ivp_lsoda_numpy": "extra (the earlier headline): solve_ivp LSODA, "
    "numpy-on-scalars rhs, no Jacobian",
}
#: the strongest baseline is the fastest of these in the run
SCIPY_HEADLINE = ("odeint_math_jac", "solve_ivp_lsoda_math_jac")
HEADLINE = (*SCIPY_HEADLINE, "control_lsoda_jac")


def _summary(ts):
    q = np.quantile(ts, [0.25, 0.75])
    return dict(
        median_s=statistics.median(ts),
        q25_s=float(q[0]),
        q75_s=float(q[1]),
        min_s=min(ts),
        max_s=max(ts),
        n=len(ts),
    )


def _ratio(num, den) -> dict:
    """Ratio of medians and quartiles of the per-round ratios (interleaved rounds)."""
    per = np.asarray(num) / np.asarray(den)
    q = np.quantile(per, [0.25, 0.5, 0.75])
    return dict(
        of_medians=statistics.median(num) / statistics.median(den),
        per_round_q25=float(q[0]),
        per_round_median=float(q[1]),
        per_round_q75=float(q[2]),
    )


def _errors(x, x_ref):
    return dict(max_abs_x_m=float(np.max(np.abs(x - x_ref))), nrmse_x_pct=nrmse(x, x_ref))


def jit_available() -> tuple[bool, str]:
    """Can CasADi JIT-compile here (``shell`` compiler, i.e. a working C compiler)?"""
    import casadi as ca

    from ehsvctl._scratch import jit_workdir

    x = ca.SX.sym("x")
    try:
        with jit_workdir():  # CasADi's JIT temporaries go to the cwd: a scratch one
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
    tag = "" if solver == "auto" else f"_{solver}"
    return f"{name}{tag}{'_jit' if jit else ''}"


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

    # --- baselines: same equations and tolerances, interleaved with ehsvctl -----------
    rhs_diff = max(check_same_equations(c5, make_numpy_rhs(c5, k)) for k in ("numpy", "math"))
    jac_diff = check_same_jacobian(c5, make_math_jacobian(c5))
    runs_of = {
        name: (lambda rt, at, fn=fn, kw=kw: fn(c5, sc, grid, rt, at, **kw))
        for name, (fn, kw) in BASELINES.items()
    }
    err_base = {name: _errors(f(rtol, atol), x_ref) for name, f in runs_of.items()}
    err = {
        SOLVERS[s_]: _errors(np.asarray(models[best[s_]["C5"]][1]["x"], dtype=float), x_ref)
        for s_ in SOLVERS
    }
    # --- every timing interleaved in rounds (one call each), the same load for all ----
    walls = {k: [] for k in models}

    def ours(label):
        e, _, info = models[label]
        return lambda: walls[label].append(
            e.simulate(sc, jit=info["jit"], solver=info["solver"]).stats["wall_time"]
        )

    fns = {k: ours(k) for k in models}
    fns.update({name: (lambda f=f: f(rtol, atol)) for name, f in runs_of.items()})
    T = interleaved(fns, repeat)
    for k in models:
        runs[k].update(
            run=_summary(T[k]),
            integrate_only_median_s=statistics.median(walls[k]),
            python_overhead_median_s=statistics.median(T[k]) - statistics.median(walls[k]),
        )
    med = {k: statistics.median(v) for k, v in T.items()}
    strongest = min(SCIPY_HEADLINE, key=lambda k: med[k])
    ratios = {
        name: {SOLVERS[s_]: _ratio(T[name], T[best[s_]["C5"]]) for s_ in SOLVERS}
        for name in BASELINES
    }
    ratio = {n: ratios[strongest][n]["of_medians"] for n in SOLVERS.values()}

    # equal accuracy from every solver's work-precision curve against the strongest
    wp = work_precision(
        c5,
        sc,
        grid,
        x_ref,
        rtol,
        atol,
        {SOLVERS[s_]: dict(solver=s_, jit=jit_ok) for s_ in SOLVERS},
        runs_of[strongest],
    )
    wp["baseline"] = strongest

    # --- where the time goes: CasADi's per-callback timer (a process-CPU-clock read) ---
    st = runs[c5_label]["solver_stats"]
    n_cb = st["nfevals"] + st["nlinsetups"]  # rhs and Jacobian callbacks
    clock = _timer_cost()
    integ = runs[c5_label]["integrate_only_median_s"]

    targets = {}
    for s_, name in SOLVERS.items():
        acc_ok = err[name]["max_abs_x_m"] <= err_base[strongest]["max_abs_x_m"]
        eq = wp["solvers"][name]["speed_ratio_at_baseline_error"]
        targets[name] = dict(
            solver_always_completes=ALWAYS_COMPLETES[name],
            c5_run_le_5ms=runs[best[s_]["C5"]]["run"]["median_s"] <= TARGET_C5_S,
            hf_run_le_50ms=runs[best[s_]["HF"]]["run"]["median_s"] <= TARGET_HF_S,
            ratio_ge_20_same_tolerances=ratio[name] >= TARGET_RATIO,
            accuracy_equal_or_better_same_tolerances=acc_ok,
            ratio_ge_20_same_tolerances_and_accuracy=bool(ratio[name] >= TARGET_RATIO and acc_ok),
            ratio_ge_20_at_equal_accuracy=bool(eq is not None and eq >= TARGET_RATIO),
        )
    goal_50x = dict(
        c5_run_s_needed=med[strongest] / GOAL_RATIO,
        met_same_tolerances={n: bool(r >= GOAL_RATIO) for n, r in ratio.items()},
        note="the path to it is measured by benchmarks/bench_path.py",
    )
    report.update(
        tolerances=dict(
            rtol=rtol,
            atol=atol,
            on="scaled O(1) states (same for every baseline)",
            reference="CVODES rtol 1e-10 atol 1e-12, checked against scipy "
            "Radau rtol 1e-10 atol 1e-12",
            reference_vs_radau_max_abs_x_m=ref_check,
        ),
        ehsvctl=runs,
        compared={SOLVERS[s_]: best[s_] for s_ in SOLVERS},
        interleaved_timing={k: _summary(v) for k, v in T.items()},
        baselines=dict(
            strongest=strongest,
            labels={k: BASELINE_LABELS[k] for k in BASELINES},
            headline=[*SCIPY_HEADLINE, "control_lsoda_jac"],
            extras_earlier_baselines=[k for k in BASELINES if k not in HEADLINE],
            rhs_max_rel_diff_vs_casadi=rhs_diff,
            jacobian_max_rel_diff_vs_casadi_ad=jac_diff,
            same_equations=bool(rhs_diff < 1e-9 and jac_diff < 1e-9),
            run_median_s={k: med[k] for k in BASELINES},
        ),
        accuracy_vs_reference=dict(
            **{f"ehsvctl_c5_{k}": v for k, v in err.items()},
            **{f"baseline_{k}": v for k, v in err_base.items()},
        ),
        speed_ratio_strongest_baseline_over_ehsvctl=ratio,
        speed_ratios_per_baseline=ratios,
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
        goal_50x=goal_50x,
    )
    report["machine"]["load_average_end"] = list(os.getloadavg())
    print(json.dumps(report, indent=2, default=str))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="runs per timing (>= 20)")
    main(ap.parse_args().repeat)
