"""The path from ~10-20x to >= 50x the strongest baseline (C5 seed bench): where
the ehsvctl run's time goes and what each step towards 0.7 ms buys.  Prints JSON.

All timings interleaved in rounds with the strongest plain-Python baseline
(scipy ``odeint``, ``math`` rhs + analytic Jacobian, ``_baseline.py``), one
call of each per round, so every ratio is measured under one load:

``rosenbrock_jit``
    ``simulate(solver="rosenbrock", jit=True)`` at the default tolerances: the
    whole integrator and output loop compiled; total and integrate-only time
    (the difference is Python: scenario plan, buffers, result object).
``rosenbrock_jit_dt10ms``
    the same with a 10 ms output grid (121 instead of 1201 samples): the cost
    of the dense output and of the output map.
``rosenbrock_jit_tol_xF``
    looser tolerances (rtol/atol x F): fewer steps; the max |x_J error| against
    a tight reference tells which of them still match the baseline's error.
``floor``
    the arithmetic floor: the compiled (JIT) rhs and Jacobian of the same graph,
    each timed over 10^3 evaluations inside one compiled ``map`` loop (no
    per-call overhead; best of 21), times the number of rhs and Jacobian evaluations a Rosenbrock
    run makes (counted on a VM run: 8 stages + error estimate per step, one
    Jacobian per step).  What is left of the integrate-only time is the
    integrator's own work per step (sparse QR of the 6 x 6 step matrix, stage
    solves, step control, dense output).
``compiled_fixed_step``
    the C export of the twin (``ehsvctl.twin``: SDIRK2, two Newton iterations
    per stage, compiled with the harness): microseconds per step inside the C
    harness, times the steps of one scenario, at steps h from 2 ms down; its
    max |x_J error| against the same tight reference; and the baseline at the
    tolerance that gives the *same* error (odeint + Jacobian over a tolerance
    ladder, log-log interpolation), so the ratio is at equal accuracy.

    python benchmarks/bench_path.py [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time

import casadi as ca
import numpy as np
from _baseline import scipy_run
from _timing import interleaved
from bench_speed import _machine, jit_available

import ehsvctl
from ehsvctl._scratch import jit_workdir
from ehsvctl.eha import integrators as ig

FACTORS = (2.0, 4.0, 8.0, 16.0)


def _floor(eha, n=1000) -> dict:
    """Seconds per compiled rhs and Jacobian evaluation (JIT, batched by map)."""
    m = eha.dae()
    jac = ca.jacobian(m.ode, m.x)
    out = {}
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.5, 0.5, (m.x.numel(), n))
    U = np.tile(np.array([[0.01], [1e3], [2e7]]), (1, n))
    Xs, Us = ca.MX.sym("X", m.x.numel(), n), ca.MX.sym("U", m.u.numel(), n)
    for name, e in (("rhs", m.ode), ("jacobian", jac)):
        f = ca.Function(name, [m.x, m.u], [e])
        # one compiled loop over n evaluations: no per-call overhead left to time
        with jit_workdir():  # CasADi's JIT temporaries go to the cwd: a scratch one
            fm = ca.Function(f"{name}_loop", [Xs, Us], [f.map(n)(Xs, Us)], ig.jit_options())
        fm(X, U)
        ts = []
        for _ in range(21):
            t0 = time.perf_counter()
            fm(X, U)
            ts.append((time.perf_counter() - t0) / n)
        out[f"{name}_s"] = min(ts)
    return out


def _compiled_fixed_step(eha, sc, grid, x_ref, rounds) -> dict:
    """The twin's compiled SDIRK2 step against odeint + Jacobian at equal accuracy."""
    from pathlib import Path

    from ehsvctl.twin import fixed_step as fs
    from ehsvctl.twin.export import export
    from ehsvctl.twin.harness import c_compiler, run_harness

    if c_compiler() is None:
        return dict(skipped="no C compiler")
    t_ref = grid

    def err_fixed(h):
        r = fs.simulate_fixed(eha, sc, h)
        return float(np.max(np.abs(np.asarray(r["x"]) - np.interp(r.t, t_ref, x_ref))))

    # the baseline's work-precision ladder (odeint + Jacobian), for equal accuracy
    ladder = []
    for rt in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        f = lambda rt=rt: scipy_run(eha, sc, grid, rt, rt * 1e-2, "math", "odeint", jac=True)
        e = float(np.max(np.abs(f() - x_ref)))
        ladder.append(dict(rtol=rt, max_abs_x_m=e, s=min(interleaved({"b": f}, 5)["b"])))
    le, lt = np.log([p["max_abs_x_m"] for p in ladder]), np.log([p["s"] for p in ladder])
    out = dict(baseline_ladder=ladder, steps={})
    with tempfile.TemporaryDirectory() as d:
        for h in (2e-3, 5e-4, 1e-4):
            dd = Path(d) / f"h{h:g}"
            export("C5", "c", out=dd, h=h, build=True)
            n = int(round(sc.t_end / h))
            us = [
                run_harness(dd / "harness", dd / "scenario.csv", h, repeat=max(5, 200_000 // n))[
                    1
                ]["us_per_step"]
                for _ in range(rounds)
            ]
            e = err_fixed(h)
            t_run = statistics.median(us) * 1e-6 * n
            o = np.argsort(le)
            inside = le.min() <= math.log(e) <= le.max()  # no extrapolation
            t_base = float(np.exp(np.interp(math.log(e), le[o], lt[o]))) if inside else None
            out["steps"][f"h={h:g}"] = dict(
                h=h,
                steps_per_run=n,
                us_per_step_median=statistics.median(us),
                us_per_step_range=[min(us), max(us)],
                run_s=t_run,
                max_abs_x_m=e,
                baseline_s_at_equal_error=t_base,
                speed_ratio_at_equal_error=t_base / t_run if t_base else None,
            )
    return out


def main(rounds: int = 20) -> dict:
    sc = ehsvctl.seed_scenario()
    eha = ehsvctl.EHA("C5")
    grid = np.round(np.arange(0.0, float(sc.t_end) + 0.5e-3, 1e-3), 12)
    jit, msg = jit_available()
    report = dict(benchmark="path to 50x (C5 seed bench)", machine=_machine(), jit=jit)
    if not jit:
        report["skipped"] = f"no JIT ({msg}): the path below is the compiled one"
        print(json.dumps(report, indent=2))
        return report
    base = eha.simulate(sc)
    rtol, atol = float(base.stats["rtol"]), float(base.stats["atol"])
    x_ref = np.asarray(eha.simulate(sc, rtol=1e-10, atol=1e-12)["x"], dtype=float)

    def err(x):
        return float(np.max(np.abs(np.asarray(x, dtype=float) - x_ref)))

    cfgs = {"rosenbrock_jit": dict(solver="rosenbrock", jit=True)}
    cfgs["rosenbrock_jit_dt10ms"] = dict(solver="rosenbrock", jit=True, dt=1e-2)
    for f in FACTORS:
        cfgs[f"rosenbrock_jit_tol_x{f:g}"] = dict(
            solver="rosenbrock", jit=True, rtol=rtol * f, atol=atol * f
        )
    info = {}
    for name, kw in cfgs.items():
        r = eha.simulate(sc, **kw)  # builds and compiles
        vm = eha.simulate(sc, **dict(kw, jit=False))  # counters (JIT records none)
        e = err(r["x"]) if "dt" not in kw else None  # 10 ms grid: not comparable
        info[name] = dict(
            options=kw,
            nsteps=int(vm.stats["nsteps"]),
            n_rhs=int(vm.stats["nfevals"]),
            n_jac=int(vm.stats["nlinsetups"]),
            max_abs_x_m=e,
        )
    e_base = err(scipy_run(eha, sc, grid, rtol, atol, "math", "odeint", jac=True))
    walls = {k: [] for k in cfgs}

    def ours(name):
        kw = cfgs[name]
        return lambda: walls[name].append(eha.simulate(sc, **kw).stats["wall_time"])

    fns = {k: ours(k) for k in cfgs}
    fns["baseline"] = lambda: scipy_run(eha, sc, grid, rtol, atol, "math", "odeint", jac=True)
    T = interleaved(fns, rounds)
    med = {k: statistics.median(v) for k, v in T.items()}
    for k in cfgs:
        info[k].update(
            run_median_s=med[k],
            run_q25_q75_s=[float(q) for q in np.quantile(T[k], [0.25, 0.75])],
            integrate_only_median_s=statistics.median(walls[k]),
            speed_ratio=med["baseline"] / med[k],
            per_round_ratio_q25_q75=[
                float(q) for q in np.quantile(np.divide(T["baseline"], T[k]), [0.25, 0.75])
            ],
        )
    fl = _floor(eha)
    r0 = info["rosenbrock_jit"]
    floor_s = r0["n_rhs"] * fl["rhs_s"] + r0["n_jac"] * fl["jacobian_s"]
    equal = [
        k for k, v in info.items() if v["max_abs_x_m"] is not None and v["max_abs_x_m"] <= e_base
    ]
    fastest_equal = min(equal, key=lambda k: med[k]) if equal else None
    report.update(
        tolerances=dict(rtol=rtol, atol=atol),
        baseline=dict(
            name="odeint_math_jac",
            run_median_s=med["baseline"],
            max_abs_x_m=e_base,
            s_for_50x=med["baseline"] / 50.0,
            s_for_20x=med["baseline"] / 20.0,
        ),
        ehsvctl=info,
        breakdown_rosenbrock_jit=dict(
            run_median_s=r0["run_median_s"],
            python_s=r0["run_median_s"] - r0["integrate_only_median_s"],
            integrate_only_s=r0["integrate_only_median_s"],
            output_grid_1ms_vs_10ms_s=r0["integrate_only_median_s"]
            - info["rosenbrock_jit_dt10ms"]["integrate_only_median_s"],
            rhs_and_jacobian_floor_s=floor_s,
            per_eval_s=fl,
            integrator_own_work_s=r0["integrate_only_median_s"] - floor_s,
            integrator_own_work_per_step_s=(r0["integrate_only_median_s"] - floor_s)
            / r0["nsteps"],
        ),
        fastest_at_equal_or_better_accuracy=fastest_equal,
        compiled_fixed_step=_compiled_fixed_step(eha, sc, grid, x_ref, min(rounds, 7)),
        load_average_end=list(os.getloadavg()),
    )
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=20, help="interleaved timing rounds")
    main(ap.parse_args().rounds)
