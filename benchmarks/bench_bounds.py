"""What bounds the C5 speed ratio: the same timing in child processes that differ
only in their environment.  Prints one JSON object.

Each child builds the C5 simulator (JIT where a compiler works) and times it
interleaved with the strongest plain-Python baseline (``_baseline.py``: scipy
``odeint`` with a ``math``-module rhs and its analytic Jacobian) at the
simulator's default tolerances, one call of each per round, so each child's
ratio is measured under one load.
The children:

``as_is``
    the inherited environment, as a user runs it;
``blas_1_thread``
    ``OPENBLAS_NUM_THREADS=1``: no idle BLAS worker threads (each
    process-CPU-clock read sums over the process's threads);
``no_casadi_timer``  (diagnostic only, needs gcc)
    as ``blas_1_thread`` plus ``LD_PRELOAD`` of a small shim whose ``clock()``
    returns 0 (and counts the calls).  CasADi's ``OracleFunction::calc_function``
    reads ``std::clock()`` (a system call) before and after every rhs and
    Jacobian callback, with no
    option to turn it off; the shim removes that cost and nothing else, which
    the child proves by returning the same trajectory to the last bit.  This is
    a measurement of CasADi's overhead, never a way to run ehsvctl.

    python benchmarks/bench_bounds.py [--rounds N]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SHIM = """#include <time.h>
static long calls = 0;
clock_t clock(void) { ++calls; return 0; }
long clock_shim_calls(void) { return calls; }
"""


def child(rounds: int) -> dict:
    """Run in a child: interleaved C5 / LSODA timing, trajectory digest."""
    import numpy as np
    from _baseline import scipy_run
    from _timing import interleaved
    from bench_speed import jit_available

    import ehsvctl

    sc = ehsvctl.seed_scenario()
    eha = ehsvctl.EHA("C5")
    jit = jit_available()[0]
    res = eha.simulate(sc, jit=jit)
    rtol, atol = float(res.stats["rtol"]), float(res.stats["atol"])
    grid = np.round(np.arange(0.0, float(sc.t_end) + 0.5e-3, 1e-3), 12)
    walls = []
    T = interleaved(
        dict(
            ours=lambda: walls.append(eha.simulate(sc, jit=jit).stats["wall_time"]),
            baseline=lambda: scipy_run(eha, sc, grid, rtol, atol, "math", "odeint", jac=True),
        ),
        rounds,
    )
    ours, base = T["ours"], T["baseline"]
    x = np.ascontiguousarray(res["x"], dtype=float)
    reads = None
    if os.environ.get("LD_PRELOAD", "").endswith("clock_shim.so"):
        import ctypes

        count = ctypes.CDLL(os.environ["LD_PRELOAD"]).clock_shim_calls
        count.restype = ctypes.c_long
        before = count()
        eha.simulate(sc, jit=jit)
        reads = dict(
            per_run=count() - before, with_timing_options_off=_toy_reads_per_callback(count)
        )
    return dict(
        clock_reads=reads,
        jit=jit,
        threads=len(os.listdir("/proc/self/task")),
        nsteps=int(res.stats["nsteps"]),
        callbacks=int(res.stats["nfevals"] + res.stats["nlinsetups"]),
        c5_run_median_s=statistics.median(ours),
        c5_integrate_median_s=statistics.median(walls),
        baseline_odeint_math_jac_median_s=statistics.median(base),
        speed_ratio=statistics.median(base) / statistics.median(ours),
        x_sha256=hashlib.sha256(x.tobytes()).hexdigest(),
    )


def _toy_reads_per_callback(count) -> float:
    """clock() reads per callback of a toy CVODES integrator built with CasADi's
    timing options off (``record_time``, ``print_time``): they do not gate it."""
    import casadi as ca
    import numpy as np

    x = ca.SX.sym("x", 2)
    F = ca.integrator(
        "toy",
        "cvodes",
        {"x": x, "ode": ca.vertcat(x[1], -1e3 * x[0] - 10 * x[1])},
        0.0,
        np.linspace(0.0, 1.0, 11),
        dict(record_time=False, print_time=False),
    )
    before = count()
    F(x0=[1.0, 0.0])
    st = F.stats()
    return (count() - before) / (st["nfevals"] + st["nlinsetups"])


def _shim(tmp: str) -> str | None:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    src, lib = os.path.join(tmp, "clock_shim.c"), os.path.join(tmp, "clock_shim.so")
    with open(src, "w") as fh:
        fh.write(SHIM)
    ok = (
        subprocess.run(
            [cc, "-O2", "-shared", "-fPIC", src, "-o", lib], capture_output=True
        ).returncode
        == 0
    )
    return lib if ok else None


def main(rounds: int = 15) -> dict:
    report = dict(benchmark="what bounds the C5 speed ratio", rounds=rounds, children={})
    with tempfile.TemporaryDirectory() as tmp:
        shim = _shim(tmp)
        base = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
        one = dict(base, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        envs = dict(as_is=base, blas_1_thread=one)
        if shim:
            envs["no_casadi_timer"] = dict(one, LD_PRELOAD=shim)
        else:
            report["no_casadi_timer"] = "skipped: no working C compiler for the shim"
        for name, env in envs.items():
            out = subprocess.run(
                [sys.executable, os.path.abspath(__file__), "--child", "--rounds", str(rounds)],
                env=env,
                cwd=tmp,
                capture_output=True,
                text=True,
            )
            if out.returncode != 0:
                report["children"][name] = dict(error=out.stderr.strip()[-300:])
                continue
            report["children"][name] = json.loads(out.stdout)
    kids = report["children"]
    digests = {k: v.get("x_sha256") for k, v in kids.items()}
    report["same_trajectory_in_every_child"] = len(set(digests.values())) == 1
    if "as_is" in kids and "no_casadi_timer" in kids and "error" not in kids["no_casadi_timer"]:
        a, b = kids["as_is"], kids["no_casadi_timer"]
        report["casadi_timer_share_of_run"] = 1.0 - b["c5_run_median_s"] / a["c5_run_median_s"]
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15, help="timing rounds per child")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        sys.path.insert(0, HERE)
        print(json.dumps(child(args.rounds)))
    else:
        main(args.rounds)
