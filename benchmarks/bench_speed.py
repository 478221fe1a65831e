"""Speed of the seed bench: ehsvctl (CasADi CVODES/IDAS) against scipy LSODA.

Measures, in one run on this machine, and prints one JSON object:

* machine info (CPU, load average, library versions) and whether the JIT
  works (a C compiler reachable by CasADi's ``shell`` compiler); the
  benchmark uses JIT when it does and says so when it does not;
* cold build time of the C5 and HF simulators (symbolic graph, integrators,
  JIT compilation) reported apart from the runs;
* per-run time (median and min of ``--repeat`` >= 20 runs) of the seed
  scenario for C5 and HF, with and without JIT, and the integrate-only part;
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
* an equal-accuracy comparison from both solvers' work-precision curves over a
  tolerance sweep (rtol, atol scaled together; see ``work_precision``);
* the ratios and one boolean per target (C5 <= 5 ms, HF <= 50 ms, ratio >= 30
  at the same tolerances with equal or better accuracy, or at equal accuracy).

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

import ehsvctl
from ehsvctl.metrics import nrmse

from _baseline import check_same_equations, make_numpy_rhs, scipy_run

TARGET_C5_S = 5e-3
TARGET_HF_S = 50e-3
TARGET_RATIO = 30.0
#: tolerance factors of the work-precision sweep (rtol and atol scaled together)
SWEEP = tuple(float(f) for f in 2.0 ** np.arange(-3.0, 2.01, 0.5))


def _times(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _summary(ts):
    return dict(median_s=statistics.median(ts), min_s=min(ts), max_s=max(ts), n=len(ts))


def _errors(x, x_ref):
    return dict(max_abs_x_m=float(np.max(np.abs(x - x_ref))), nrmse_x_pct=nrmse(x, x_ref))


def jit_available() -> tuple[bool, str]:
    """Can CasADi JIT-compile here (``shell`` compiler, i.e. a working C compiler)?"""
    import casadi as ca
    x = ca.SX.sym("x")
    try:
        f = ca.Function("jit_probe", [x], [2 * x], dict(
            jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False}))
        ok = float(f(3.0)) == 6.0
        return ok, "ok" if ok else "JIT probe gave a wrong value"
    except Exception as exc:                     # noqa: BLE001 - report any failure
        return False, " ".join(str(exc).split())[-200:]


def _machine() -> dict:
    import casadi
    import scipy
    cpu = ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")),
                       "")
    except OSError:
        pass
    return dict(platform=platform.platform(), cpu=cpu or platform.processor(),
                cpu_count=os.cpu_count(), python=platform.python_version(),
                numpy=np.__version__, scipy=scipy.__version__, casadi=casadi.__version__,
                load_average_start=list(os.getloadavg()))


def _timer_cost(n=20000) -> float:
    """Seconds per process-CPU-clock read (the syscall CasADi makes per callback)."""
    t0 = time.perf_counter()
    for _ in range(n):
        time.process_time()
    return (time.perf_counter() - t0) / n


def _build_model(name, jit, sc):
    """A fresh EHA and its first run, which builds (and compiles) the simulator."""
    eha = ehsvctl.EHA(valve=name)
    t0 = time.perf_counter()
    res = eha.simulate(sc, jit=jit)
    first = time.perf_counter() - t0
    st = res.stats
    return eha, res, dict(
        build_s=float(st["build_time"]), first_run_incl_build_s=first, jit=bool(st["jit"]),
        solver_stats={k: st[k] for k in ("solver", "nsteps", "nfevals", "nlinsetups",
                                         "nniters", "netfails", "nncfails", "n_segments")})


def _interleaved(fns: dict, rounds: int, inner: dict) -> dict:
    """Time each fn in rounds (``inner[k]`` calls per round) so all share the load."""
    out = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            out[k] += _times(fn, inner.get(k, 1))
    return out


def _fit_loglog(err, t):
    """Least-squares log10 t = a + b log10 err; returns (a, b)."""
    b, a = np.polyfit(np.log10(err), np.log10(t), 1)
    return float(a), float(b)


def work_precision(c5, sc, grid, x_ref, rtol, atol, jit, runs=5) -> dict:
    """Both solvers over the tolerance sweep ``SWEEP`` x (rtol, atol): error and time.

    The error of either solver is not monotone in the tolerance (stick-slip makes
    the step sequence, and so the error, jump), so one lucky or unlucky tolerance
    must not decide "equal accuracy".  Each solver's points get a least-squares
    line log t = a + b log err (a work-precision curve); the ratio of the two lines
    at LSODA's error at the baseline tolerance is the equal-accuracy ratio.  The
    model-free check beside it: for each LSODA point, the fastest ehsvctl point
    that is at least as accurate.
    """
    pts = []
    for f in SWEEP:
        kw = dict(rtol=rtol * f, atol=atol * f)
        r = c5.simulate(sc, jit=jit, **kw)
        t_o = statistics.median(_times(lambda: c5.simulate(sc, jit=jit, **kw), runs))
        x_l = scipy_run(c5, sc, grid, **kw)
        t_l = statistics.median(_times(lambda: scipy_run(c5, sc, grid, **kw), 2))
        pts.append(dict(factor=f, **kw, ehsvctl_s=t_o, ehsvctl_nsteps=int(r.stats["nsteps"]),
                        ehsvctl_max_abs_x_m=float(np.max(np.abs(np.asarray(r["x"]) - x_ref))),
                        lsoda_s=t_l,
                        lsoda_max_abs_x_m=float(np.max(np.abs(x_l - x_ref)))))
    e_o = np.array([p["ehsvctl_max_abs_x_m"] for p in pts])
    e_l = np.array([p["lsoda_max_abs_x_m"] for p in pts])
    fo = _fit_loglog(e_o, [p["ehsvctl_s"] for p in pts])
    fl = _fit_loglog(e_l, [p["lsoda_s"] for p in pts])
    e_star = float(e_l[SWEEP.index(1.0)])

    def at(fit, e):
        return 10.0 ** (fit[0] + fit[1] * np.log10(e))

    pareto = []
    for p in pts:
        ok = [q["ehsvctl_s"] for q in pts if q["ehsvctl_max_abs_x_m"] <= p["lsoda_max_abs_x_m"]]
        pareto.append(p["lsoda_s"] / min(ok) if ok else None)
    found = [r for r in pareto if r is not None]
    return dict(
        method="least-squares work-precision lines log10 t = a + b log10(max|x_J error|), "
               "one per solver, over rtol/atol x " + ", ".join(f"{f:g}" for f in SWEEP),
        points=pts, fit_ehsvctl=dict(a=fo[0], b=fo[1]), fit_lsoda=dict(a=fl[0], b=fl[1]),
        baseline_error_m=e_star, ehsvctl_s_at_baseline_error=float(at(fo, e_star)),
        lsoda_s_at_baseline_error=float(at(fl, e_star)),
        speed_ratio_at_baseline_error=float(at(fl, e_star) / at(fo, e_star)),
        pareto_ratio_per_lsoda_point=pareto,
        pareto_ratio_median=float(np.median(found)) if found else None)


def main(repeat: int = 20) -> dict:
    repeat = max(int(repeat), 20)
    sc = ehsvctl.seed_scenario()
    t_end = float(sc.t_end)
    grid = np.round(np.arange(0.0, t_end + 0.5e-3, 1e-3), 12)
    report = dict(benchmark="seed bench speed", machine=_machine())
    jit_ok, jit_msg = jit_available()
    if not jit_ok:
        print(f"bench_speed: JIT unavailable ({jit_msg}); timing the CasADi VM only",
              file=sys.stderr)
    report["jit"] = dict(available=jit_ok, message=jit_msg)

    # --- ehsvctl: cold build of each simulator (reported apart) -----------------------
    ehsvctl.eha.clear_cache()
    runs, models = {}, {}
    for name in ("C5", "HF"):
        for jit in ((False, True) if jit_ok else (False,)):
            label = f"{name}{'_jit' if jit else ''}"
            try:
                models[label] = _build_model(name, jit, sc)
                runs[label] = models[label][2]
            except Exception as exc:                  # noqa: BLE001 - report, do not die
                runs[label] = dict(error=" ".join(str(exc).split())[:300])
    c5_label = "C5_jit" if "C5_jit" in models else "C5"
    hf_label = "HF_jit" if "HF_jit" in models else "HF"
    c5, res_c5, _ = models[c5_label]
    jit = c5_label.endswith("_jit")
    rtol, atol = float(res_c5.stats["rtol"]), float(res_c5.stats["atol"])

    # --- tight reference, cross-checked by Radau ---------------------------------------
    x_ref = np.asarray(c5.simulate(sc, rtol=1e-10, atol=1e-12)["x"], dtype=float)
    x_radau = scipy_run(c5, sc, grid, 1e-10, 1e-12, "math", "Radau")
    ref_check = float(np.max(np.abs(x_radau - x_ref)))

    # --- LSODA baseline, same equations and tolerances, interleaved with ehsvctl -------
    rhs_diff = max(check_same_equations(c5, make_numpy_rhs(c5, k)) for k in ("numpy", "math"))
    x_lsoda = scipy_run(c5, sc, grid, rtol, atol)
    err_ours = _errors(np.asarray(res_c5["x"], dtype=float), x_ref)
    err_lsoda = _errors(x_lsoda, x_ref)
    err_math = _errors(scipy_run(c5, sc, grid, rtol, atol, "math"), x_ref)

    # equal accuracy from both solvers' work-precision curves (see work_precision)
    wp = work_precision(c5, sc, grid, x_ref, rtol, atol, jit)
    # --- every timing interleaved in rounds, so all see the same machine load ---------
    walls = {k: [] for k in models}

    def ours(label, **kw):
        e, _, info = models[label]
        return lambda: walls[label].append(
            e.simulate(sc, jit=info["jit"], **kw).stats["wall_time"])

    fns = {k: ours(k) for k in models}
    fns.update(lsoda_numpy=lambda: scipy_run(c5, sc, grid, rtol, atol),
               lsoda_math=lambda: scipy_run(c5, sc, grid, rtol, atol, "math"))
    inner = {k: 3 for k in fns if not k.startswith("lsoda")}
    T = _interleaved(fns, repeat, inner)
    for k in models:
        runs[k].update(run=_summary(T[k]), integrate_only_median_s=statistics.median(walls[k]),
                       python_overhead_median_s=statistics.median(T[k])
                       - statistics.median(walls[k]))
    med = {k: statistics.median(v) for k, v in T.items()}
    ratio = med["lsoda_numpy"] / med[c5_label]
    ratio_eq = wp["speed_ratio_at_baseline_error"]
    acc_ok = err_ours["max_abs_x_m"] <= err_lsoda["max_abs_x_m"]

    # --- where the time goes: CasADi's per-callback timer (a process-CPU-clock read) ---
    st = runs[c5_label]["solver_stats"]
    n_cb = st["nfevals"] + st["nlinsetups"]     # rhs and Jacobian callbacks
    clock = _timer_cost()
    integ = runs[c5_label]["integrate_only_median_s"]

    report.update(
        tolerances=dict(rtol=rtol, atol=atol, on="scaled O(1) states (same for LSODA)",
                        reference="CVODES rtol 1e-10 atol 1e-12, checked against scipy Radau rtol 1e-10 atol 1e-12",
                        reference_vs_radau_max_abs_x_m=ref_check),
        ehsvctl=runs,
        compared=dict(ehsvctl_c5=c5_label, ehsvctl_hf=hf_label),
        interleaved_timing={k: _summary(v) for k, v in T.items()},
        scipy_lsoda_c5=dict(rhs_max_rel_diff_vs_casadi=rhs_diff, same_equations=rhs_diff < 1e-9,
                            numpy_run_median_s=med["lsoda_numpy"],
                            math_variant_run_median_s=med["lsoda_math"]),
        accuracy_vs_reference=dict(ehsvctl_c5=err_ours, scipy_lsoda_c5=err_lsoda,
                                   scipy_lsoda_c5_math_variant=err_math),
        speed_ratio_lsoda_over_ehsvctl=ratio,
        speed_ratio_lsoda_math_over_ehsvctl=med["lsoda_math"] / med[c5_label],
        equal_accuracy=wp,
        time_breakdown_c5=dict(
            run_median_s=runs[c5_label]["run"]["median_s"], integrate_only_median_s=integ,
            python_overhead_median_s=runs[c5_label]["python_overhead_median_s"],
            integrate_per_step_s=integ / st["nsteps"],
            callbacks_per_run=n_cb, process_clock_read_s=clock,
            casadi_timer_clock_reads_s_est=2 * n_cb * clock,
            note="CasADi's OracleFunction::calc_function times every rhs/Jacobian "
                 "callback with std::clock() (a process-CPU-clock syscall) at tic and "
                 "toc; the estimate is 2 reads per callback at the cost measured here"),
        peak_rss_this_process_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        targets=dict(
            c5_run_le_5ms=runs[c5_label]["run"]["median_s"] <= TARGET_C5_S,
            hf_run_le_50ms=runs[hf_label]["run"]["median_s"] <= TARGET_HF_S,
            ratio_ge_30_same_tolerances=ratio >= TARGET_RATIO,
            accuracy_equal_or_better_same_tolerances=acc_ok,
            ratio_ge_30_same_tolerances_and_accuracy=bool(ratio >= TARGET_RATIO and acc_ok),
            ratio_ge_30_at_equal_accuracy=bool(ratio_eq >= TARGET_RATIO),
            jit_used=jit,
        ),
    )
    report["machine"]["load_average_end"] = list(os.getloadavg())
    print(json.dumps(report, indent=2, default=str))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="runs per timing (>= 20)")
    main(ap.parse_args().repeat)
