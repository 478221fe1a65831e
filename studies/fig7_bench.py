"""Seed Figure 7: the EHA test bench with models A, C1, C3 and C5.

Section 7 of the seed drives the position-controlled EHA with three command
steps (0 -> 20 mm at 0 s, 30 mm at 0.3 s, 20 mm at 0.75 s), a 10.4 kN load
applied at 0.2 s (opposing the second run, aiding the third) and a supply
drop from 20 to 12 MPa between 0.35 and 0.45 s.  Each panel shows the
command, the model's jack position and the HF reference.

    python studies/fig7_bench.py [--out DIR] [--fast]   (writes bench_fig7.png; studies/_cli.py)
"""

import matplotlib

matplotlib.use("Agg")

from _cli import parse

import ehsvctl

MODELS = ["A", "C1", "C3", "C5"]


def main(argv=None):
    args = parse(__doc__, argv)
    out = args.out / "bench_fig7.png"
    models = MODELS[-1:] if args.fast else MODELS
    sc = ehsvctl.seed_scenario().edit(t_end=0.5) if args.fast else None
    bench = ehsvctl.run_bench(models=models, scenario=sc, progress=not args.fast)
    fig = bench.plot(
        models=models, ncols=2, title=f"{bench.title}\ncompact valve models (cf. seed Figure 7)"
    )
    fig.savefig(out, dpi=100)
    print(bench.nrmse_wide().round(3).to_string())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
