"""The supply/load envelope: where the seed bench's actuator holds its command.

The seed's section 7 drops the supply to 12 MPa under a 10.4 kN opposing load
and reports that HF (and C5, more slowly) moves backward.  This study sweeps the
two amplitudes of that scenario, the supply P_SR (x0.4 .. x1.0 of every
P_SR value) and the external load F_R (x0 .. x1.5), for C5 and HF, and scores
each run by its tracking error, its backward travel during the supply drop and
its stall margin (stall force A P12max at P_SR minus |F_R|, worst instant).

Finding (printed and plotted; 7 x 7 levels, 98 runs): the jack gives way
(back travel > 0.1 mm) where the stall margin is negative, the boundary
F_R = A P12max(P_SR) of the valve's map, in 96 % of the runs for both laws
(the rest sit on the boundary, where a small deficit moves the jack less
than 0.1 mm or dry friction holds it); above it the backward travel grows
with the load deficit, and C5 gives way less than HF everywhere (at the
seed point 2.3 against 6.1 mm), the seed's finding 4 over the whole
envelope.

    python studies/envelope.py [--out DIR] [--fast] [--study DIR] [--workers N]
        (writes envelope.csv and study_envelope.png; studies/_cli.py)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _cli import parse, parser

import ehsvctl
from ehsvctl.io import write_csv

SPEC = {
    "study": {
        "valve": ["C5", "HF"],
        "method": "full",
        "solver": "auto",  # the bench's solvers (no JIT build for 98 short runs)
        "metrics": ["track_nrmse", "back_travel", "stall_margin", "x_max"],
    },
    "factors": {
        "scenario.psr": {"range": [0.4, 1.0], "levels": 7},
        "scenario.load": {"range": [0.0, 1.5], "levels": 7},
    },
}


def run(fast=False, out=None, workers=None):
    spec = {**SPEC, "factors": {k: dict(v) for k, v in SPEC["factors"].items()}}
    if fast:
        for f in spec["factors"].values():
            f["levels"] = 3
    return ehsvctl.Study.from_dict(spec).run(out, workers=workers, progress=False, force=True)


def summary(res):
    t = res.table
    ok = t["status"] == "ok"
    gives = t["back_travel"] > 1e-4  # 0.1 mm
    stalls = t["stall_margin"] < 0
    agree = float(np.mean((gives == stalls)[ok & t["back_travel"].notna()]))
    print(f"{int(ok.sum())}/{len(t)} runs ok; back travel > 0.1 mm exactly where the stall "
          f"margin < 0 in {100 * agree:.0f} % of the runs")  # fmt: skip
    for law in res.spec.valves:
        g = t[t["valve"] == law]
        tab = g.pivot(index="scenario.load", columns="scenario.psr", values="back_travel")
        print(f"\n{law}: back travel [mm] (rows F_R multiplier, columns P_SR multiplier)")
        print((1e3 * tab).round(2).to_string())
    return agree


def plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res.table
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.9), layout="constrained", sharey=True)
    for ax, law in zip(axes, res.spec.valves, strict=True):
        g = t[t["valve"] == law]
        tab = g.pivot(index="scenario.load", columns="scenario.psr", values="back_travel")
        psr = 12e6 * tab.columns.to_numpy()  # the drop's supply [Pa]
        load = 10.4e3 * tab.index.to_numpy()  # the seed's load [N]
        im = ax.pcolormesh(psr / 1e6, load / 1e3, 1e3 * tab.to_numpy(), shading="nearest",
                           cmap="magma_r")  # fmt: skip
        fig.colorbar(im, ax=ax, label="back travel in the drop [mm]")
        # stall boundary of the law: A P12max at the drop's supply
        xs = np.linspace(psr.min(), psr.max(), 50)
        eha = ehsvctl.EHA(law)
        stall = [ehsvctl.stall_force(eha, float(q))[1] for q in xs]
        ax.plot(xs / 1e6, np.array(stall) / 1e3, "c--", lw=1.5, label="stall force A P12max")
        ax.set_title(f"{law}: seed scenario, supply and load scaled", fontsize=9)
        ax.set_xlabel("P_SR during the drop [MPa]")
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_ylabel("F_R during the drop [kN]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--study", type=Path, help="also write the study's output set here")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    a = parse(__doc__, argv, ap)
    res = run(a.fast, a.study, a.workers)
    summary(res)
    cols = ["valve", "scenario.psr", "scenario.load", *res.spec.metrics]
    csv = write_csv(res.table[cols], a.out / "envelope.csv", res.units())
    print(f"wrote {csv}")
    plot(res, a.out / "study_envelope.png")
    print(f"wrote {a.out / 'study_envelope.png'}")
    return res


if __name__ == "__main__":
    main()
