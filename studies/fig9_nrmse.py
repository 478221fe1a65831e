"""Seed Figure 9: NRMSE% of every compact model against HF.

NRMSE% = 100 RMS(y - y_HF) / (max y_HF - min y_HF) over the whole bench run,
for the jack position x_J, velocity, spool position x_S and load pressure P12.
Also redraws the full seven-model bench figure used in docs/bench.md.

    python studies/fig9_nrmse.py [OUTDIR]      (default docs/img)
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ehsvctl  # noqa: E402


def main(outdir=None):
    outdir = Path(outdir or Path(__file__).resolve().parents[1] / "docs/img")
    bench = ehsvctl.run_bench(progress=True)
    bench.plot_nrmse().savefig(outdir / "nrmse.png", dpi=100)
    bench.plot().savefig(outdir / "bench.png", dpi=100)
    print(bench.nrmse_wide().round(3).to_string())
    walls = bench.run_info["wall_time_s"]["per_model"]
    print("simulate [s]:", {m: round(w["simulate_s"], 3) for m, w in walls.items()})
    print(f"wrote {outdir / 'nrmse.png'} and {outdir / 'bench.png'}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
