"""Real-time factor of the exported EHA: the C step function and the FMU under FMPy.

Measures, in one run on this machine, and prints one JSON object:

* the accuracy ladder of the fixed step (x NRMSE % against a tight adaptive
  CVODES run, rtol 1e-9, on the seed scenario) for SDIRK2 and backward Euler,
  and the largest step on the ladder with x NRMSE <= 0.5 %;
* microseconds per step of the compiled C step at that step (``eha_step_fixed``
  plus ``eha_outputs``, the work of one real-time frame, timed inside the
  harness over ``--repeat`` scenarios) and the real-time factor h / t_step,
  ``--rounds`` times, median and spread; wall clock, and the harness's own CPU
  time (what a dedicated core takes when the shared machine is loaded);
* the FMU under FMPy: CVODE with the output interval equal to that step
  (the step of a co-simulation master), microseconds per output step and the
  real-time factor;
* the baselines, timed interleaved with the C harness: ehsvctl's own C5
  simulation (CVODES, the default; Rosenbrock with JIT, the fastest) per
  scenario, and the ratio of each to the C export.

Target (issue 12): >= 1000x real time for C5 with the C step.  Not a test: it
never fails on time; it reports.

    python benchmarks/bench_realtime.py [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import interleaved
from bench_speed import _machine

import ehsvctl
from ehsvctl.metrics import nrmse
from ehsvctl.twin import fixed_step as fs
from ehsvctl.twin.export import H_DOC, export
from ehsvctl.twin.harness import c_compiler, run_harness

#: steps that divide the seed's switch times (multiples of 50 ms)
LADDER = (5e-4, 1e-3, 2e-3, 2.5e-3, 5e-3, 1e-2, 1.25e-2, 2.5e-2, 5e-2)
BOUND_PCT = 0.5
TARGET_RTF = 1000.0


def _stats(v):
    return dict(median=statistics.median(v), min=min(v), max=max(v), n=len(v))


def ladder(eha, sc, ref, method):
    rows = []
    for h in LADDER:
        run = fs.simulate_fixed(eha, sc, h, method)
        row = dict(h=h, max_resid=run.max_resid, share_resid_above_1e_3=np.mean(run.resid > 1e-3))
        for k in ("x", "v", "p12"):
            row[f"{k}_nrmse_pct"] = nrmse(run[k], np.interp(run.t, ref.t, ref[k]))
        rows.append(row)
    return rows


def largest(rows):
    """The largest ladder step at which x NRMSE <= bound, as at every smaller step."""
    best = None
    for r in rows:
        if r["x_nrmse_pct"] > BOUND_PCT:
            break
        best = r["h"]
    return best


def fmu_part(eha, sc, ref, h_c, out, rounds):
    from ehsvctl.twin.fmu import simulate_fmu

    path = out / f"eha_{eha.name}.fmu"

    def score(res):
        t = res["time"]
        keep = np.concatenate([t[1:] > t[:-1], [True]])
        return nrmse(res["x"][keep], np.interp(t[keep], ref.t, ref["x"]))

    cv = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        res = simulate_fmu(path, sc, output_interval=h_c)
        cv.append(time.perf_counter() - t0)
    n_out = int(round(sc.t_end / h_c))
    us = 1e6 * statistics.median(cv) / n_out
    return dict(
        cvode=dict(
            output_interval=h_c,
            x_nrmse_pct=score(res),
            wall_s=_stats(cv),
            us_per_output_step=us,
            real_time_factor=h_c / (us * 1e-6),
        ),
        note="FMPy's CVODE chooses its own steps; the output interval plays the frame. "
        "FMPy's fixed-step Euler stops on CasADi FMUs (see ehsvctl.twin.fmu.simulate_fmu)",
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--repeat", type=int, default=20, help="min scenarios per harness timing")
    ap.add_argument("--min-steps", type=int, default=200_000, help="min steps per timing")
    args = ap.parse_args()
    eha, sc = ehsvctl.EHA("C5"), ehsvctl.seed_scenario()
    ref = eha.simulate(sc, dt=1e-4, rtol=1e-9, atol=1e-11)
    report = dict(machine=_machine(), bound_x_nrmse_pct=BOUND_PCT, target_rtf=TARGET_RTF)
    rows = {m: ladder(eha, sc, ref, m) for m in fs.METHODS}
    report["ladder"] = rows
    h = largest(rows["sdirk2"])
    report["largest_step_s"] = {m: largest(r) for m, r in rows.items()}
    if c_compiler() is None:
        report["c"] = "skipped: no C compiler"
        print(json.dumps(report, indent=2))
        return
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        steps = sorted({H_DOC, h})
        runs, us, cpu = {}, {hh: [] for hh in steps}, {hh: [] for hh in steps}
        for hh in steps:
            export("C5", "c", out=out / f"c{hh:g}", h=hh, build=True)
            exe, csv = out / f"c{hh:g}" / "harness", out / f"c{hh:g}" / "scenario.csv"
            n = int(round(sc.t_end / hh))
            rep = max(args.repeat, -(-args.min_steps // n))  # >= min_steps steps per timing

            def c_run(exe=exe, csv=csv, hh=hh, rep=rep):
                summary = run_harness(exe, csv, hh, repeat=rep)[1]
                us[hh].append(summary["us_per_step"])
                cpu[hh].append(summary["cpu_us_per_step"])

            runs[f"c_h{hh:g}"] = c_run
        runs["ehsvctl_cvodes"] = lambda: eha.simulate(sc)
        runs["ehsvctl_rosenbrock_jit"] = lambda: eha.simulate(sc, solver="rosenbrock", jit=True)
        eha.simulate(sc, solver="rosenbrock", jit=True)  # build (and compile) outside the timing
        walls = interleaved(runs, args.rounds)
        base = {k: statistics.median(v) for k, v in walls.items() if k.startswith("ehsvctl")}
        report["baselines_per_scenario_s"] = base
        report["c"] = {}
        for hh in steps:
            med = statistics.median(us[hh])
            t_c = med * 1e-6 * int(round(sc.t_end / hh))  # one scenario in C
            report["c"][f"h={hh:g}"] = dict(
                method="sdirk2",
                h=hh,
                role="largest step with x NRMSE <= 0.5 %" if hh == h else "documented step",
                us_per_step=_stats(us[hh]),
                cpu_us_per_step=_stats(cpu[hh]),
                real_time_factor_cpu=hh / (statistics.median(cpu[hh]) * 1e-6),
                real_time_factor=hh / (med * 1e-6),
                real_time_factor_range=[hh / (max(us[hh]) * 1e-6), hh / (min(us[hh]) * 1e-6)],
                meets_target=hh / (med * 1e-6) >= TARGET_RTF,
                per_scenario_s=t_c,
                ratio_baseline_over_c={k: v / t_c for k, v in base.items()},
            )
        try:
            export("C5", "fmu", out=out / "fmu")
            report["fmu"] = fmu_part(eha, sc, ref, h, out / "fmu", args.rounds)
        except ValueError as exc:
            report["fmu"] = f"skipped: {exc}"
    report["load_average_end"] = list(os.getloadavg())
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
