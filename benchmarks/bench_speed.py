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
* an equal-accuracy comparison: ehsvctl at the loosest tolerance of a ladder
  (rtol, atol scaled together) whose error is <= LSODA's at the baseline
  tolerance;
* the ratios and one boolean per target (C5 <= 5 ms, HF <= 50 ms, ratio >= 30
  at the same tolerances with equal or better accuracy, or at equal accuracy).

Not a test: it never fails on time; it reports.

    python benchmarks/bench_speed.py [--repeat N]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import time

import numpy as np

import ehsvctl
from ehsvctl.metrics import nrmse

TARGET_C5_S = 5e-3
TARGET_HF_S = 50e-3
TARGET_RATIO = 30.0
#: tolerance factors tried for the equal-accuracy comparison (rtol, atol scaled)
LADDER = (1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01)


# -- the baseline: C5 EHA in numpy, same equations as ehsvctl.eha.model -------------
class _Lib:
    """Elementary functions: numpy ufuncs ("numpy") or the math module ("math",
    faster on scalars, so a stronger baseline)."""

    def __init__(self, kind):
        m = np if kind == "numpy" else math
        self.exp, self.log1p, self.tanh = m.exp, m.log1p, m.tanh
        self.abs = np.abs if kind == "numpy" else abs
        self.max = np.maximum if kind == "numpy" else max

    def softplus(self, u, w):
        return self.max(u, 0.0) + w * self.log1p(self.exp(-self.abs(u) / w))

    def smooth_sat(self, u, lim, w):
        return u - self.softplus(u - lim, w) + self.softplus(-u - lim, w)

    def dead_zone(self, u, b, w):
        return self.softplus(u - b, w) - self.softplus(-u - b, w)

    def step(self, u, w):
        return 0.5 * (1.0 + self.tanh(u / w))


def make_numpy_rhs(eha, kind="numpy"):
    """d(scaled state)/dt of the incompressible C5 EHA, hand-written.

    Mirrors ehsvctl/eha/model.py + components.py + valves/c5.py line by line.
    """
    L = _Lib(kind)
    _softplus, _smooth_sat, _dead_zone, _step = L.softplus, L.smooth_sat, L.dead_zone, L.step
    p, vp = eha.params, eha.valve.params
    sc = eha.x_scale()
    inv = 1.0 / sc
    w2, two_zw = p.wn_sv ** 2, 2.0 * p.zeta_sv * p.wn_sv
    k_sv = p.x_sm / p.i_rated
    sat_w = p.sat_width * p.i_rated
    spool_w = p.spool_stop_width * p.x_sm
    stop_damp = 2.0 * p.spool_stop_gain ** 0.5 / p.wn_sv
    bl_w = max(0.1 * p.backlash, 1e-7)
    leak = vp.gpq * vp.clk * vp.xss

    def rhs(t, y, com, load, psr):
        i_f, xs, vs, x, v, xl = y * sc
        i = _smooth_sat(p.kp * (com - x), p.i_rated, sat_w)
        d_if = (i - i_f) / p.tau_tm
        contact = _step(xs - p.x_sm, spool_w) + _step(-xs - p.x_sm, spool_w)
        stop = (p.spool_stop_gain * _dead_zone(xs, p.x_sm, spool_w)
                + stop_damp * vs * contact)
        d_vs = w2 * (k_sv * i_f - xs - stop) - two_zw * vs
        q = p.area * v
        xst = xs - q * vp.gpq * vp.xss / L.max(psr, vp.pvap)
        p12 = xst * psr / (L.max(L.abs(xs), vp.xss) + leak)
        level = p.f_dynamic + (p.f_static - p.f_dynamic) * L.exp(-(v / p.v_stribeck) ** 2)
        fric = level * L.tanh(v / p.v_eps) + p.c_visc * v
        pen_hi, pen_lo = x - p.x_max, p.x_min - x
        stopf = (p.k_stop * (_softplus(pen_hi, p.stop_width) - _softplus(pen_lo, p.stop_width))
                 + p.c_stop * v * (_step(pen_hi, p.stop_width) + _step(pen_lo, p.stop_width)))
        dv = (p.area * p12 - load - fric - stopf) / p.mass
        d_xl = _dead_zone(x - xl, p.backlash, bl_w) / p.tau_backlash
        return np.array([d_if, vs, d_vs, v, dv, d_xl]) * inv

    return rhs


def check_same_equations(eha, rhs, n=200, seed=1):
    """Max relative difference between the numpy rhs and the CasADi ODE."""
    f = eha.dae().function()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        y = rng.uniform(-1.2, 1.2, 6)
        u = [rng.uniform(-0.04, 0.04), rng.uniform(-15e3, 15e3), rng.uniform(5e6, 25e6)]
        ref = np.asarray(f(y, np.zeros(0), u)[0]).ravel()
        got = rhs(0.0, y, *u)
        worst = max(worst, float(np.max(np.abs(got - ref) / (np.abs(ref) + 1e-9))))
    return worst


def scipy_run(eha, scenario, grid, rtol, atol, kind="numpy", method="LSODA"):
    """solve_ivp over the scenario, restarted at every switch time; x_J on ``grid``."""
    from scipy.integrate import solve_ivp
    rhs = make_numpy_rhs(eha, kind)
    y0, _ = eha.initial_state(scenario.x0, *_inputs(scenario, 0.0)[1:])
    cuts = [0.0] + [s for s in sorted(scenario.switch_times) if 0 < s < grid[-1]] + [grid[-1]]
    xs_out = np.empty_like(grid)
    y = np.asarray(y0, dtype=float)
    for a, b in zip(cuts[:-1], cuts[1:]):
        u = _inputs(scenario, 0.5 * (a + b))
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=grid[sel], args=u,
                        rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"{method} failed: {sol.message}")
        xs_out[sel] = sol.y[3] * eha.x_scale()[3]
        y = sol.y[:, -1]
    return xs_out


def _inputs(scenario, t):
    """(com, load, psr) at time t."""
    ins = scenario.inputs_at(t)
    return tuple(float(ins[n]) for n in ("com", "load", "psr"))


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

    # equal accuracy: loosest tolerance on the ladder with error <= LSODA's
    ladder, matched = [], None
    for f in LADDER:
        r = c5.simulate(sc, rtol=rtol * f, atol=atol * f, jit=jit)
        e = _errors(np.asarray(r["x"], dtype=float), x_ref)
        ladder.append(dict(factor=f, rtol=rtol * f, atol=atol * f, nsteps=r.stats["nsteps"],
                           build_s=r.stats["build_time"], **e))
        if matched is None and e["max_abs_x_m"] <= err_lsoda["max_abs_x_m"]:
            matched = ladder[-1]
    # --- every timing interleaved in rounds, so all see the same machine load ---------
    walls = {k: [] for k in models}

    def ours(label, **kw):
        e, _, info = models[label]
        return lambda: walls[label].append(
            e.simulate(sc, jit=info["jit"], **kw).stats["wall_time"])

    fns = {k: ours(k) for k in models}
    fns.update(lsoda_numpy=lambda: scipy_run(c5, sc, grid, rtol, atol),
               lsoda_math=lambda: scipy_run(c5, sc, grid, rtol, atol, "math"))
    if matched is not None:
        fns["ehsvctl_c5_equal_accuracy"] = lambda: c5.simulate(
            sc, rtol=matched["rtol"], atol=matched["atol"], jit=jit)
    inner = {k: 3 for k in fns if not k.startswith("lsoda")}
    T = _interleaved(fns, repeat, inner)
    for k in models:
        runs[k].update(run=_summary(T[k]), integrate_only_median_s=statistics.median(walls[k]),
                       python_overhead_median_s=statistics.median(T[k])
                       - statistics.median(walls[k]))
    med = {k: statistics.median(v) for k, v in T.items()}
    ratio = med["lsoda_numpy"] / med[c5_label]
    ratio_eq = (med["lsoda_numpy"] / med["ehsvctl_c5_equal_accuracy"]
                if matched is not None else None)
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
        equal_accuracy=dict(ladder=ladder, matched=matched,
                            run_median_s=med.get("ehsvctl_c5_equal_accuracy"),
                            speed_ratio_lsoda_over_ehsvctl=ratio_eq),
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
            ratio_ge_30_at_equal_accuracy=bool(ratio_eq is not None and ratio_eq >= TARGET_RATIO),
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
