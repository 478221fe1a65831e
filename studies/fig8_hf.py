"""Seed Figure 8: the EHA test bench with the high-fidelity (HF) valve.

The HF valve (four overlapped passages, each with a laminar + turbulent
pressure-flow law, solved for the port pressures; docs/hf.md) is the
reference of the bench.  The panel shows the command
and jack position, the load and the supply pressure timelines.

    python studies/fig8_hf.py [OUT.png]        (default docs/img/bench_fig8.png)
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ehsvctl


def main(out=None):
    out = Path(out or Path(__file__).resolve().parents[1] / "docs/img/bench_fig8.png")
    bench = ehsvctl.run_bench(models=["HF"], progress=True)
    fig = bench.plot(models=["HF"], ncols=3)
    fig.suptitle("EHA test bench with the HF valve (cf. seed Figure 8)", fontsize=10)
    fig.savefig(out, dpi=100)
    hf = bench.model("HF")
    drop = hf[(hf.t >= 0.35) & (hf.t <= 0.45)]
    print(
        f"HF: max x {1e3 * hf.x.max():.2f} mm, min v during the supply drop "
        f"{drop.v.min():.4f} m/s, stats {bench.run_info['solver_stats'].get('HF')}"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
