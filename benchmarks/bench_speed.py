"""Speed of the seed bench: ehsvctl (CasADi CVODES/IDAS) against scipy LSODA.

Measures, in one run on this machine, and prints one JSON object:

* build time of the C5 and HF EHA simulators (graph + integrator creation,
  JIT compilation where a C compiler exists), reported apart;
* per-run time (median of several) of the seed scenario with C5 and HF;
* the same C5 EHA equations written in plain numpy/Python and integrated by
  ``scipy.integrate.solve_ivp(method="LSODA")`` with the same rtol/atol on
  the same scaled states, restarted at the same switch times;
* accuracy of both against a tight-tolerance reference (CVODES, rtol 1e-10),
  as max |x_J error| and NRMSE% on the 1 ms grid;
* the speed ratio and whether the targets are met (C5 <= 5 ms, HF <= 50 ms,
  ratio >= 30 at equal or better accuracy).

Not a test: it never fails on time; it reports.

    python benchmarks/bench_speed.py [--repeat N]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time

import numpy as np

import ehsvctl
from ehsvctl.metrics import nrmse

TARGET_C5_S = 5e-3
TARGET_HF_S = 50e-3
TARGET_RATIO = 30.0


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


def scipy_run(eha, scenario, grid, rtol, atol, kind="numpy"):
    """LSODA over the scenario, restarted at every switch time; x_J on ``grid``."""
    from scipy.integrate import solve_ivp
    rhs = make_numpy_rhs(eha, kind)
    y0, _ = eha.initial_state(scenario.x0, *_inputs(scenario, 0.0)[1:])
    cuts = [0.0] + [s for s in sorted(scenario.switch_times) if 0 < s < grid[-1]] + [grid[-1]]
    xs_out = np.empty_like(grid)
    y = np.asarray(y0, dtype=float)
    for a, b in zip(cuts[:-1], cuts[1:]):
        u = _inputs(scenario, 0.5 * (a + b))
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        sol = solve_ivp(rhs, (a, b), y, method="LSODA", t_eval=grid[sel], args=u,
                        rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"LSODA failed: {sol.message}")
        xs_out[sel] = sol.y[3] * eha.x_scale()[3]
        y = sol.y[:, -1]
    return xs_out


def _inputs(scenario, t):
    """(com, load, psr) at time t."""
    ins = scenario.inputs_at(t)
    return tuple(float(ins[n]) for n in ("com", "load", "psr"))


def _median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def _errors(x, x_ref):
    return dict(max_abs_x_m=float(np.max(np.abs(x - x_ref))), nrmse_x_pct=nrmse(x, x_ref))


def main(repeat: int = 7) -> dict:
    import casadi

    sc = ehsvctl.seed_scenario()
    t_end = float(sc.t_end)
    grid = np.round(np.arange(0.0, t_end + 0.5e-3, 1e-3), 12)
    report = dict(benchmark="seed bench speed",
                  machine=dict(platform=platform.platform(), cpu_count=os.cpu_count(),
                               python=platform.python_version(),
                               casadi=casadi.__version__))

    # --- ehsvctl: build (reported apart), then repeated runs -----------------
    runs = {}
    for name, jit in (("C5", False), ("C5", True), ("HF", False), ("HF", True)):
        label = f"{name}{'_jit' if jit else ''}"
        eha = ehsvctl.EHA(valve=name)
        t0 = time.perf_counter()
        try:
            res = eha.simulate(sc, t_end=t_end, jit=jit)   # first run builds (and compiles)
        except Exception as exc:                          # report, do not die
            runs[label] = dict(error=" ".join(str(exc).split())[:300])
            continue
        first = time.perf_counter() - t0
        med, best = _median_time(lambda: eha.simulate(sc, t_end=t_end, jit=jit), repeat)
        again = eha.simulate(sc, t_end=t_end, jit=jit)
        runs[label] = dict(eha=eha, res=res, first_run_s=first,
                           build_s=float(res.stats.get("build_time", float("nan"))),
                           median_s=med, min_s=best,
                           integrate_only_s=float(again.stats.get("wall_time", float("nan"))),
                           stats=res.stats)
    c5 = runs["C5"]["eha"]
    rtol = float(runs["C5"]["stats"]["rtol"])
    atol = float(runs["C5"]["stats"]["atol"])

    # --- tight reference ------------------------------------------------------
    ref = c5.simulate(sc, t_end=t_end, rtol=1e-10, atol=1e-12)
    x_ref = np.asarray(ref["x"], dtype=float)
    best_c5 = min((k for k in ("C5", "C5_jit") if "median_s" in runs[k]),
                  key=lambda k: runs[k]["median_s"])
    x_ours = np.asarray(runs[best_c5]["res"]["x"], dtype=float)

    # --- scipy LSODA baseline: same equations, same tolerances -------------------
    rhs_diff = max(check_same_equations(c5, make_numpy_rhs(c5, k)) for k in ("numpy", "math"))
    x_lsoda = scipy_run(c5, sc, grid, rtol, atol)
    lsoda_med, lsoda_min = _median_time(lambda: scipy_run(c5, sc, grid, rtol, atol),
                                        max(3, repeat // 2))
    math_med, _ = _median_time(lambda: scipy_run(c5, sc, grid, rtol, atol, "math"),
                               max(3, repeat // 2))

    err_ours, err_lsoda = _errors(x_ours, x_ref), _errors(x_lsoda, x_ref)
    ratio = lsoda_med / runs[best_c5]["median_s"]

    # --- equal accuracy: tighten ehsvctl until its error <= LSODA's ----------------
    jit = best_c5.endswith("_jit")
    matched = None
    for k in range(0, 5):
        rt, at = rtol / 10 ** k, atol / 10 ** k
        xk = np.asarray(c5.simulate(sc, t_end=t_end, rtol=rt, atol=at, jit=jit)["x"])
        ek = _errors(xk, x_ref)
        if ek["max_abs_x_m"] <= err_lsoda["max_abs_x_m"]:
            med_k, _ = _median_time(lambda: c5.simulate(sc, t_end=t_end, rtol=rt, atol=at,
                                                        jit=jit), repeat)
            matched = dict(rtol=rt, atol=at, run_median_s=med_k, error=ek,
                           speed_ratio_lsoda_over_ehsvctl=lsoda_med / med_k)
            break
    best_hf = min((k for k in ("HF", "HF_jit") if "median_s" in runs[k]),
                  key=lambda k: runs[k]["median_s"])
    report.update(
        tolerances=dict(rtol=rtol, atol=atol, reference="CVODES rtol 1e-10 atol 1e-12"),
        ehsvctl={n: (r if "error" in r else dict(
            first_run_incl_build_s=r["first_run_s"], build_s=r["build_s"],
            run_median_s=r["median_s"], run_min_s=r["min_s"],
            integrate_only_s=r["integrate_only_s"], repeat=repeat,
            stats={k: v for k, v in r["stats"].items()
                   if isinstance(v, (int, float, str, bool))}))
            for n, r in runs.items()},
        compared=dict(ehsvctl_c5=best_c5, ehsvctl_hf=best_hf),
        scipy_lsoda_c5=dict(run_median_s=lsoda_med, run_min_s=lsoda_min,
                            rhs_max_rel_diff_vs_casadi=rhs_diff,
                            math_module_variant_run_median_s=math_med,
                            speed_ratio_math_variant_over_ehsvctl=math_med
                            / runs[best_c5]["median_s"],
                            same_equations=rhs_diff < 1e-9),
        accuracy_vs_reference=dict(ehsvctl_c5=err_ours, scipy_lsoda_c5=err_lsoda),
        speed_ratio_lsoda_over_ehsvctl=ratio,
        equal_accuracy=matched,
        targets=dict(
            c5_run_le_5ms=runs[best_c5]["median_s"] <= TARGET_C5_S,
            hf_run_le_50ms=runs[best_hf]["median_s"] <= TARGET_HF_S,
            ratio_ge_30=ratio >= TARGET_RATIO,
            accuracy_equal_or_better=err_ours["max_abs_x_m"] <= err_lsoda["max_abs_x_m"],
            ratio_ge_30_at_equal_accuracy=bool(
                matched and matched["speed_ratio_lsoda_over_ehsvctl"] >= TARGET_RATIO),
        ),
    )
    print(json.dumps(report, indent=2, default=str))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    main(ap.parse_args().repeat)
