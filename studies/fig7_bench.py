"""Seed Figure 7: the EHA test bench with models A, C1, C3 and C5.

Section 7 of the seed drives the position-controlled EHA with three command
steps (0 -> 20 mm at 0 s, 30 mm at 0.3 s, 20 mm at 0.75 s), a 10.4 kN load
applied at 0.2 s (opposing the second run, aiding the third) and a supply
drop from 20 to 12 MPa between 0.35 and 0.45 s.  Each panel shows the
command, the model's jack position and the HF reference.

    python studies/fig7_bench.py [OUT.png]     (default docs/img/bench_fig7.png)
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ehsvctl

MODELS = ["A", "C1", "C3", "C5"]


def main(out=None):
    out = Path(out or Path(__file__).resolve().parents[1] / "docs/img/bench_fig7.png")
    bench = ehsvctl.run_bench(models=MODELS, progress=True)
    fig = bench.plot(models=MODELS, ncols=2)
    fig.suptitle("EHA test bench with the compact valve models (cf. seed Figure 7)", fontsize=10)
    fig.savefig(out, dpi=100)
    print(bench.nrmse_wide().round(3).to_string())
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
