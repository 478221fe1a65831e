"""Leakage wear against tracking: the valve's internal leakage x1 to x10.

Wear of the spool lands and sleeve raises the internal leakage of a servovalve,
the seed's C_Lk.  For C5 the multiplier applies to C_Lk directly (2e-13
m^3/s/Pa by default).  HF has no C_Lk: its null leakage is the flow through
the radial clearance c of the overlapped lands (laminar, ~c^3, in series with
the ports' orifice terms: the local exponent falls from 2.7 at x1.5 to 2.1 at
x10), so each multiplier is mapped to the clearance that gives that null
leakage at 20 MPa, found by root finding on HF's own leakage
(``HF.supply_flow`` at x_S = 0): c x1.16 for x1.5, x2.98 for x10.
Both laws then run the seed bench at every wear level (two full-factorial
studies) and are scored by tracking error, backward travel in the supply drop
and peak position.

Finding (printed and plotted): tracking error and backward travel grow
monotonically with wear for both laws, but C5 degrades much faster than HF at
the same null leakage (x10: tracking error 20.7 -> 40.7 % for C5, 19.6 ->
24.2 % for HF; backward travel x2.5 against x1.2).  In C5's law C_Lk sits in
the pressure gain, P12 = x_St P_SR / (max(|x_S|, x_SS) + G_PQ C_Lk x_SS): at
x10 the leakage term (1.5e-4 m) outgrows x_SS (1e-4 m) and the stiffness
against the load halves.  HF's wider clearance leaks as much at null but keeps
most of its pressure gain once the lands open.  Scaling C_Lk alone is the
compact law's view of wear; identifying C5 on the worn HF
(``ehsvctl.characterise``) is the physical one.

    python studies/leakage_wear.py [--out DIR] [--fast] [--study DIR] [--workers N]
        (writes leakage_wear.csv and study_leakage.png; studies/_cli.py)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from _cli import parse, parser
from scipy.optimize import brentq

import ehsvctl
from ehsvctl.io import write_csv

WEAR = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0)
METRICS = ["track_nrmse", "back_travel", "x_max", "p12_max"]
PSR = 20e6


def hf_null_leakage(c: float) -> float:
    """HF's internal leakage [m^3/s] at null (x_S = 0, Q_J = 0), 20 MPa, clearance c."""
    return float(ehsvctl.valve("HF", c=c).supply_flow(0.0, 0.0, PSR))


def hf_clearance(k: float) -> float:
    """The clearance c [m] whose null leakage is k times the default's."""
    c0 = ehsvctl.valve("HF").params.c
    target = k * hf_null_leakage(c0)
    return brentq(lambda c: hf_null_leakage(c) - target, 0.5 * c0, 4.0 * c0, xtol=1e-12)


def studies(wear):
    clk0 = ehsvctl.valve("C5").params.clk
    c5 = {
        "study": {"valve": "C5", "method": "full", "metrics": METRICS, "solver": "auto"},
        "factors": {"clk": {"levels": [k * clk0 for k in wear]}},
    }
    hf = {
        "study": {"valve": "HF", "method": "full", "metrics": METRICS, "solver": "auto"},
        "factors": {"c": {"levels": [hf_clearance(k) for k in wear]}},
    }
    return c5, hf


def run(fast=False, out=None, workers=None):
    wear = WEAR[::3] if fast else WEAR  # --fast: x1, x3, x6, x10
    tables = {}
    for spec in studies(wear):
        law = spec["study"]["valve"]
        where = f"{out}/{law}" if out else None
        res = ehsvctl.Study.from_dict(spec).run(where, workers=workers, progress=False, force=True)
        t = res.table.copy()
        t.insert(2, "wear", wear)
        tables[law] = t
    return tables


def summary(tables):
    for law, t in tables.items():
        cols = ["wear", "clk" if law == "C5" else "c", *METRICS]
        show = t[cols].copy()
        show[cols[1]] = show[cols[1]].map(lambda v: f"{v:.3g}")
        show["back_travel"] *= 1e3
        show["x_max"] *= 1e3
        show["p12_max"] /= 1e6
        print(f"\n{law}: back_travel, x_max [mm], p12_max [MPa]")
        print(show.round(4).to_string(index=False))
    for law, t in tables.items():
        mono = bool(np.all(np.diff(t["track_nrmse"]) > 0))
        print(f"{law}: tracking error grows with every wear step: {mono}")


def plot(tables, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
    for law, t in tables.items():
        style = dict(C5=dict(color="tab:blue", marker="o"), HF=dict(color="k", marker="s"))[law]
        axes[0].plot(t["wear"], t["track_nrmse"], label=law, **style)
        axes[1].plot(t["wear"], 1e3 * t["back_travel"], label=law, **style)
    axes[0].set_ylabel("track_nrmse [%]")
    axes[1].set_ylabel("back travel in the supply drop [mm]")
    for ax in axes:
        ax.set_xlabel("internal leakage / new valve's [-]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Seed bench against valve wear (C5: C_Lk scaled; HF: clearance for the "
                 "same null leakage)", fontsize=9)  # fmt: skip
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--study", type=Path, help="also write each law's output set under DIR/<law>")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    a = parse(__doc__, argv, ap)
    tables = run(a.fast, a.study, a.workers)
    summary(tables)
    rows = [t.assign(leak_param=t["clk" if law == "C5" else "c"])[
        ["valve", "wear", "leak_param", *METRICS]] for law, t in tables.items()]  # fmt: skip
    units = dict(valve="-", wear="1", leak_param="m^3/s/Pa (C5 clk) | m (HF c)",
                 track_nrmse="%", back_travel="m", x_max="m", p12_max="Pa")  # fmt: skip
    csv = write_csv(pd.concat(rows, ignore_index=True), a.out / "leakage_wear.csv", units)
    print(f"wrote {csv}")
    plot(tables, a.out / "study_leakage.png")
    print(f"wrote {a.out / 'study_leakage.png'}")
    return tables


if __name__ == "__main__":
    main()
