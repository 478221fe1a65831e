"""Tolerance Monte Carlo: valve parameters and bulk modulus against the loop margins.

The loop margins of a position servo are quoted for one nominal valve and one
fluid.  Production valves scatter (x_SS, G_PQ, C_Lk) and the effective bulk
modulus of the oil falls with entrained air, so the margins scatter too.  This
study samples them (Monte Carlo, seeded) and takes the margins on the
*compressible* plant, the one with the hydraulic mode (43 Hz at 300 kg): the
rigid plant has no such mode and overstates the gain margin.

Tolerances (1 sigma, normal, truncated at 3 sigma): x_SS 5 %, G_PQ 5 %, bulk
modulus 1.2 GPa +- 0.15 GPa (air content); C_Lk log-uniform x0.5 .. x2 (new to
run-in).  Gain kp = 1.5 A/m: nominally GM ~ 8 dB on the compressible plant.
(The default 2 A/m gives 5.6 dB there, and the tuner's gain on the rigid plant,
14.5 A/m, is unstable on it: check margins on the fuller model.)  Linear
metrics at two trim points: mid-stroke at rest, and 30 mm out against 5 kN.

Finding (printed and plotted; 256 valves): the nominal GM of 7.9 dB scatters
from 5.5 to 10.4 dB (1-99 %), and 94.5 % of the valves keep GM >= 6 dB and
PM >= 45 deg (PM stays 85-86 deg: the margin that matters is the gain
margin at the hydraulic mode).  The bulk modulus moves it most (Spearman
+0.87, through wh from 37 to 48 Hz), then x_SS (+0.41); C_Lk and G_PQ
little (+0.22, +0.06).

    python studies/tolerance_mc.py [--out DIR] [--fast] [--samples N] [--kp KP] [--study DIR]
        (writes tolerance_mc.csv and study_tolerance.png; studies/_cli.py)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _cli import parse, parser

import ehsvctl
from ehsvctl.io import write_csv

GM_SPEC, PM_SPEC = 6.0, 45.0


def spec(samples: int, kp: float = 1.5) -> dict:
    v = ehsvctl.valve("C5").params

    def normal(mean, rel):
        s = rel * mean
        return {"dist": "normal", "mean": mean, "std": s, "range": [mean - 3 * s, mean + 3 * s]}

    return {
        "study": {
            "valve": "C5",
            "method": "mc",
            "solver": "auto",  # 50 ms holds: a JIT build would not pay
            "samples": samples,
            "seed": 7,
            "metrics": ["gm_db", "pm_deg", "bandwidth", "wh"],
            "pareto": ["bandwidth", "gm_db"],
        },
        "eha": {"compressible": True, "kp": kp},
        "factors": {
            "xss": normal(v.xss, 0.05),
            "gpq": normal(v.gpq, 0.05),
            "clk": {"range": [0.5 * v.clk, 2.0 * v.clk], "scale": "log"},
            "beta": {"dist": "normal", "mean": 1.2e9, "std": 0.15e9, "range": [0.75e9, 1.65e9]},
        },
        # the margins need no long run: a 50 ms hold (the study simulates every point)
        "scenario": {
            "t_end": 0.05,
            "com": [[0.0, 0.0]],
            "load": [[0.0, 0.0]],
            "psr": [[0.0, 20e6]],
        },  # fmt: skip
        "operating_points": [{"com": 0.0}, {"com": 0.03, "load": 5000.0}],
    }


def summary(res):
    t = res.table[res.table["status"] == "ok"]
    ok = (t["gm_db"] >= GM_SPEC) & (t["pm_deg"] >= PM_SPEC)
    print(f"{len(t)}/{len(res.table)} runs ok")
    for m in ("gm_db", "pm_deg", "bandwidth", "wh"):
        q = np.percentile(t[m], [1, 50, 99])
        print(f"  {m:<10} 1 % {q[0]:9.3f}   median {q[1]:9.3f}   99 % {q[2]:9.3f}")
    print(f"GM >= {GM_SPEC:g} dB and PM >= {PM_SPEC:g} deg: {100 * ok.mean():.1f} % of the valves")
    s = res.sensitivity()
    g = s[s["metric"] == "gm_db"].set_index("factor")["value"]
    print("rank correlation with the gain margin: "
          + ", ".join(f"{f} {v:+.2f}" for f, v in g.items()))  # fmt: skip
    return float(ok.mean())


def plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res.table[res.table["status"] == "ok"]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.3), layout="constrained")
    axes[0].hist(t["gm_db"], bins=30, color="tab:blue")
    axes[0].axvline(GM_SPEC, color="r", ls="--", label=f"spec {GM_SPEC:g} dB")
    axes[0].set_xlabel("gain margin [dB] (worst of the two points)")
    axes[1].hist(t["pm_deg"], bins=30, color="tab:green")
    axes[1].axvline(PM_SPEC, color="r", ls="--", label=f"spec {PM_SPEC:g} deg")
    axes[1].set_xlabel("phase margin [deg]")
    sc = axes[2].scatter(t["beta"] / 1e9, t["gm_db"], c=t["wh"] / (2 * np.pi), s=6, cmap="viridis")
    fig.colorbar(sc, ax=axes[2], label="hydraulic mode wh/2pi [Hz]")
    axes[2].axhline(GM_SPEC, color="r", ls="--")
    axes[2].set_xlabel("bulk modulus [GPa]")
    axes[2].set_ylabel("gain margin [dB]")
    for ax in axes[:2]:
        ax.set_ylabel("valves")
        ax.legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"C5, compressible, kp = {res.spec.eha['kp']:g} A/m: {len(t)} valves (Monte "
                 "Carlo of x_SS, G_PQ, C_Lk, beta)", fontsize=9)  # fmt: skip
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--samples", type=int, default=256, help="valves (Monte Carlo samples)")
    ap.add_argument("--kp", type=float, default=1.5, help="position-loop gain [A/m]")
    ap.add_argument("--study", type=Path, help="also write the study's output set here")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    a = parse(__doc__, argv, ap)
    n = 16 if a.fast else a.samples
    st = ehsvctl.Study.from_dict(spec(n, a.kp))
    res = st.run(a.study, workers=a.workers, progress=False, force=True)
    summary(res)
    cols = ["run", *res.spec.factor_names, *res.spec.metrics, "status"]
    csv = write_csv(res.table[cols], a.out / "tolerance_mc.csv", res.units())
    print(f"wrote {csv}")
    plot(res, a.out / "study_tolerance.png")
    print(f"wrote {a.out / 'study_tolerance.png'}")
    return res


if __name__ == "__main__":
    main()
