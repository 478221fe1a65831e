"""Seed Figure 8: the EHA test bench with the high-fidelity (HF) valve.

The HF valve (four overlapped passages, each with a laminar + turbulent
pressure-flow law, solved for the port pressures; docs/hf.md) is the
reference of the bench.  The panel shows the command
and jack position, the load and the supply pressure timelines.

    python studies/fig8_hf.py [--out DIR] [--fast]   (writes bench_fig8.png; studies/_cli.py)
"""

import matplotlib

matplotlib.use("Agg")

from _cli import parse, plain

import ehsvctl


def main(argv=None):
    args = parse(__doc__, argv)
    out = args.out / "bench_fig8.png"
    sc = ehsvctl.seed_scenario().edit(t_end=0.5) if args.fast else None  # drop included
    bench = ehsvctl.run_bench(models=["HF"], scenario=sc, progress=not args.fast)
    fig = bench.plot(models=["HF"], ncols=3, title=f"{bench.title}\nHF valve (cf. seed Figure 8)")
    fig.savefig(out, dpi=100)
    hf = bench.model("HF")
    drop = hf[(hf.t >= 0.35) & (hf.t <= 0.45)]
    stats = plain(bench.run_info["solver_stats"].get("HF"))
    print(
        f"HF: max x {1e3 * hf.x.max():.2f} mm, min v during the supply drop "
        f"{drop.v.min():.4f} m/s, stats {stats}"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
