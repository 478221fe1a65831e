"""Work-precision figure from a ``bench_speed.py`` JSON report.

    python benchmarks/bench_speed.py > speed.json
    python benchmarks/plot_work_precision.py speed.json docs/img/work_precision.png

Refuses to overwrite an existing figure unless ``--force``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

LABELS = dict(
    cvodes=("ehsvctl C5, CVODES", "o"),
    rosenbrock=("ehsvctl C5, Rosenbrock", "^"),
    fast=("ehsvctl C5, fast (Rosenbrock, CVODES fallback)", "v"),
    baseline=("strongest baseline", "s"),
)


def plot(report: dict):
    wp = report["equal_accuracy"]
    pts = wp["points"]
    jit = " (JIT)" if report["targets"]["jit_used"] else ""
    fig, ax = plt.subplots(figsize=(8.6, 4.2))
    base = report["baselines"]["labels"][wp["baseline"]].split(",")[0]
    for key, fit in wp["fits"].items():
        label, mark = LABELS.get(key, (key, "x"))
        if key == "baseline":
            label = f"{base} + Jacobian ({wp['baseline']})"
        err = np.array([p[f"{key}_max_abs_x_m"] for p in pts])
        t = np.array([p[f"{key}_s"] for p in pts])
        line = ax.loglog(
            1e6 * err, 1e3 * t, mark, label=label + ("" if key == "baseline" else jit)
        )[0]
        e = np.geomspace(err.min(), err.max(), 20)
        ax.loglog(
            1e6 * e,
            1e3 * 10.0 ** (fit["a"] + fit["b"] * np.log10(e)),
            "-",
            color=line.get_color(),
            alpha=0.6,
        )
        if key == "baseline":  # issue 15: 20x below the strongest baseline (goal 50x)
            for k, ls in ((20.0, "--"), (50.0, ":")):
                ax.loglog(
                    1e6 * e,
                    1e3 / k * 10.0 ** (fit["a"] + fit["b"] * np.log10(e)),
                    ls,
                    color="0.4",
                    lw=1,
                    label=f"baseline / {k:.0f}" + (" (target)" if k == 20 else " (goal)"),
                )
    ax.axvline(1e6 * wp["baseline_error_m"], color="0.5", ls=":", lw=1)
    ratios = ", ".join(
        f"{k} {r:.0f}x" if (r := v["speed_ratio_at_baseline_error"]) else f"{k} out of range"
        for k, v in wp["solvers"].items()
    )
    ax.set_title(
        f"Seed bench C5, rtol/atol x 1/8..4; at the baseline's error: {ratios}", fontsize=9
    )
    ax.set_xlabel("max |x_J error| vs reference [µm]")
    ax.set_ylabel("run time [ms]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    if a.out.exists() and not a.force:
        sys.exit(f"{a.out} exists; pass --force to overwrite")
    fig = plot(json.loads(a.report.read_text()))
    tmp = a.out.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=80, bbox_inches="tight")
    tmp.replace(a.out)


if __name__ == "__main__":
    main()
