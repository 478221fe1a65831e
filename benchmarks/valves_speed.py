"""Speed of the valve laws: P12 over 200,000 operating points.

For each compact law (linear, A, C1, C2, C3, C5, C5LQ) and for HF, measured
in one run on this machine and printed as one JSON object:

* ``numpy_s``: ``law.p12(xs, q, psr)`` on 200,000 random points of the
  envelope (best of ``--repeat``), the vectorised path the maps and tools use;
* ``casadi_map_s``: the law's ``casadi.Function`` mapped over the same points
  (``Function.map``, one call), the vectorised CasADi path;
* ``python_loop_s``: the baseline, the same law called point by point in a
  plain Python loop, timed on a subset and scaled to 200,000 points;
* ratios ``loop / numpy`` and ``casadi_map / numpy`` and whether the targets
  (<= 10 ms per compact law, <= 2 s for HF) are met;
* ``c5lq_vs_c5``: C5LQ against its baseline C5, timed interleaved in rounds
  (same load): P12 by numpy and by the CasADi map (target: <= 2x C5), and a
  seed-bench simulation (cached CVODES run, target: <= 1.5x C5), with medians,
  minima and the spread of the per-round ratios.

Not a test: it never fails on time; it reports.

    python benchmarks/valves_speed.py [--repeat N] [--points N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import casadi as ca
import numpy as np
from _timing import times

import ehsvctl
from ehsvctl.valves import X_SM

TARGET_COMPACT_S = 10e-3
TARGET_HF_S = 2.0
COMPACT = ("linear", "A", "C1", "C2", "C3", "C5", "C5LQ")


def _machine():
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    import numpy

    return dict(
        cpu=cpu,
        cores=os.cpu_count(),
        python=platform.python_version(),
        numpy=numpy.__version__,
        casadi=ca.__version__,
        system=platform.platform(),
    )


def _best(fn, repeat):
    ts = times(fn, repeat)
    return min(ts), float(np.median(ts))


def _points(n, seed=0):
    rng = np.random.default_rng(seed)
    xs = rng.uniform(-X_SM, X_SM, n)
    q = rng.uniform(-1e-4, 1e-4, n)  # +-6 L/min
    psr = rng.uniform(5e6, 28e6, n)
    return xs, q, psr


def bench_law(name, xs, q, psr, repeat, n_loop):
    law = ehsvctl.valve(name)
    n = xs.size
    law.p12(xs, q, psr)  # warm-up (allocations, caches)
    t_np, t_np_med = _best(lambda: law.p12(xs, q, psr), repeat)
    fmap = law.function.map(n)
    args = [ca.DM(a.reshape(1, -1)) for a in (xs, q, psr)]
    t_map, _ = _best(lambda: fmap(*args), max(1, min(repeat, 3)))
    ref = law.p12(xs, q, psr)
    map_err = float(np.max(np.abs(np.asarray(fmap(*args)).ravel() - ref)))
    # Baseline: the law point by point in plain Python (scalars), on a subset.
    pts = list(zip(xs[:n_loop].tolist(), q[:n_loop].tolist(), psr[:n_loop].tolist(), strict=True))
    point = law.law if law.explicit else (lambda a, b, c: float(law.function(a, b, c)))
    t0 = time.perf_counter()
    for a, b, c in pts:
        point(a, b, c)
    t_loop = (time.perf_counter() - t0) * n / n_loop
    target = TARGET_COMPACT_S if law.explicit else TARGET_HF_S
    return dict(
        numpy_s=t_np,
        numpy_median_s=t_np_med,
        casadi_map_s=t_map,
        python_loop_s=t_loop,
        python_loop_points_timed=n_loop,
        ratio_loop_over_numpy=t_loop / t_np,
        ratio_casadi_map_over_numpy=t_map / t_np,
        casadi_map_max_abs_diff_pa=map_err,
        target_s=target,
        meets_target=bool(t_np <= target),
    )


def _wall_and_cpu(fns: dict, rounds: int) -> dict:
    """Per fn: (wall, cpu) seconds of each call, interleaved in rounds.

    CPU time (``process_time``) is kept beside the wall clock: on this shared
    2-core VM a few-ms call is often descheduled, which inflates wall medians
    by up to 4x while its CPU time stays put.
    """
    out: dict = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            out[k].append((time.perf_counter() - t0, time.process_time() - c0))
    return {k: np.array(v) for k, v in out.items()}


def c5lq_vs_c5(xs, q, psr, rounds):
    """C5LQ against C5, interleaved: evaluation cost and seed-bench run time."""
    laws = {m: ehsvctl.valve(m) for m in ("C5", "C5LQ")}
    args = [ca.DM(a.reshape(1, -1)) for a in (xs, q, psr)]
    maps = {m: v.function.map(xs.size) for m, v in laws.items()}
    sc = ehsvctl.seed_scenario()
    ehas = {m: ehsvctl.EHA(m) for m in laws}
    for m in laws:  # builds and caches out of the timing
        laws[m].p12(xs, q, psr)
        maps[m](*args)
        ehas[m].simulate(sc)
    fns = {}
    for m in laws:
        fns[f"numpy {m}"] = lambda m=m: laws[m].p12(xs, q, psr)
        fns[f"casadi_map {m}"] = lambda m=m: maps[m](*args)
        fns[f"seed_bench {m}"] = lambda m=m: ehas[m].simulate(sc)
    t = _wall_and_cpu(fns, rounds)
    out = {}
    for what, target in (("numpy", 2.0), ("casadi_map", 2.0), ("seed_bench", 1.5)):
        rec = {"target_ratio": target}
        for k, clock in enumerate(("wall", "cpu")):
            a, b = t[f"{what} C5"][:, k], t[f"{what} C5LQ"][:, k]
            r = b / a
            rec[clock] = dict(
                c5_median_s=float(np.median(a)),
                c5lq_median_s=float(np.median(b)),
                ratio_of_medians=float(np.median(b) / np.median(a)),
                ratio_of_minima=float(b.min() / a.min()),
                per_round_ratio_p10_p90=[float(np.percentile(r, 10)), float(np.percentile(r, 90))],
            )
        rec["meets_target_cpu_median"] = bool(rec["cpu"]["ratio_of_medians"] <= target)
        out[what] = rec
    out["seed_bench"]["steps"] = {m: ehas[m].simulate(sc).stats["nsteps"] for m in laws}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--points", type=int, default=200_000)
    args = ap.parse_args(argv)
    xs, q, psr = _points(args.points)
    out = dict(
        benchmark="valve P12 evaluation",
        points=args.points,
        machine=_machine(),
        baseline="plain Python loop over points (same law, scalar calls), "
        "timed on a subset and scaled",
        laws={},
    )
    for name in COMPACT:
        out["laws"][name] = bench_law(name, xs, q, psr, args.repeat, n_loop=20_000)
    out["laws"]["HF"] = bench_law("HF", xs, q, psr, max(1, min(args.repeat, 3)), n_loop=2_000)
    out["c5lq_vs_c5"] = c5lq_vs_c5(xs, q, psr, rounds=max(20, 3 * args.repeat))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
