"""C5LQ, the law the seed's conclusions call for: its frozen extras and its scores.

1. Freeze: C5LQ's two extra parameters (lap, edge) fitted once to HF's
   load-flow map (flow at imposed x_S and P12 over the envelope, P_SR 6 to
   28 MPa), the values shipped as defaults; what characterise() reads off HF.
2. Calibrated C5, for comparison: C5 with the parameters characterise()
   identifies on HF (the seed's "easily detectable" virtual tests), and C5 with
   G_PQ, C_Lk fitted to an HF time series on a calibration scenario that is
   neither the bench nor the held-out family.
3. Scores against HF: the Figure-6 map error, the seed bench and the held-out
   family (8 scenarios x 150/300/600 kg, ehsvctl.twin.heldout), every case.

    python studies/c5lq.py [--out DIR] [--fast]     (writes heldout.csv, heldout.png)
"""

import sys
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
from _cli import parse, parser, plain

import ehsvctl
from ehsvctl.io import write_csv
from ehsvctl.metrics import nrmse
from ehsvctl.twin import MapData, SeriesData, fit, heldout_family, run_family

PSR_LEVELS = (6e6, 12e6, 20e6, 28e6)


def freeze(fast=False):
    """Fit lap and edge to HF's load-flow map (the shipped defaults)."""
    data = MapData.load_flow("HF", psr=PSR_LEVELS[1:3] if fast else PSR_LEVELS)
    start = ehsvctl.valve("C5LQ", lap=0.6, edge=0.6)
    f = fit(data, start, ["lap", "edge"], space="flow")
    c5 = ehsvctl.valve("C5")
    out = dict(
        points=len(data),
        lap=f.params_["lap"],
        edge=f.params_["edge"],
        ci=f.ci_,
        correlation=float(f.corr_[0, 1]),
        nrmse_flow_c5lq=f.nrmse_after_["q"],
        nrmse_flow_c5=nrmse(c5.flow(data.xs, data.p12, data.psr), data.q),
        warnings=f.warnings_,
    )
    r = ehsvctl.characterise("HF")
    out["characterise_HF"] = dict(lap=r.lap, edge=r.edge, x_SS=r.x_SS, G_PQ=r.G_PQ, C_Lk=r.C_Lk)
    return out


def calibration_scenario(t_end=1.2):
    """Bench-like sampled inputs (tests/test_fit.py uses the same shape)."""
    t = np.round(np.arange(0.0, t_end + 1e-9, 1e-3), 9)
    tc = np.array([0, 0.05, 0.051, 0.4, 0.401, 0.75, 0.751, 1.1, 1.101, 1.5]) * t_end / 1.5
    com = np.interp(t, tc, [0, 0, 0.015, 0.015, -0.01, -0.01, 0.004, 0.004, 0.01, 0.01])
    levels = [0, 0, 9e3, 9e3, -9e3, -9e3, 6e3, 6e3, -4e3, -4e3, 10e3, 10e3, 0]
    load = np.interp(t, np.linspace(0, t_end, 13), levels)
    psr = 20e6 - 6e6 * np.exp(-(((t - 0.36 * t_end) / 0.05) ** 2)) + 0.3e6 * np.sin(18 * np.pi * t)
    return ehsvctl.Scenario.from_series(t, com, load, psr, x0=0.0)


def calibrations(fast=False):
    """C5's parameters from HF: characterise(), and a time-series fit."""
    r = ehsvctl.characterise("HF")
    out = {"C5 characterised": dict(xss=r.x_SS, gpq=r.G_PQ, clk=r.C_Lk)}
    if fast:
        return out, {}
    res = ehsvctl.EHA("HF").simulate(calibration_scenario())
    data = SeriesData.from_result(res, signals=("x", "xs", "p12"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # reported below
        f = fit(data, "C5", ["gpq", "clk"])
    out["C5 fitted to HF series"] = dict(f.params_)
    info = dict(nrmse_before=f.nrmse_before_, nrmse_after=f.nrmse_after_, warnings=f.warnings_)
    return out, info


def map_errors():
    m = ehsvctl.pressure_flow_map(["HF", "C5", "C5LQ"], psr=20e6)
    out = {}
    for k in ("C5", "C5LQ"):
        d = m.p12[k] - m.p12["HF"]
        c = np.clip(m.p12[k], -40e6, 40e6) - np.clip(m.p12["HF"], -40e6, 40e6)
        out[k] = dict(
            rms_MPa=float(np.sqrt(np.mean(d**2))) / 1e6,
            rms_in_40MPa_frame_MPa=float(np.sqrt(np.mean(c**2))) / 1e6,
            mean_abs_MPa=float(np.mean(np.abs(d))) / 1e6,
        )
    return out


def scores(variants, fast=False):
    """Seed-bench and per-case family x_J NRMSE for each (label, law, valve_params)."""
    cases = heldout_family()
    if fast:
        cases = [c for c in cases if c.mass == 300.0][:2]
    sc = ehsvctl.seed_scenario()
    ref = ehsvctl.EHA("HF").simulate(sc)
    seed, rows = {}, []
    for label, law, vp in variants:
        seed[label] = nrmse(ehsvctl.EHA(law, valve_params=vp).simulate(sc)["x"], ref["x"])
        df = run_family([law], cases, valve_params=vp)
        df = df[df.signal == "x"].assign(model=label)
        rows.append(df)
    import pandas as pd

    table = pd.concat(rows).pivot(index="case", columns="model", values="nrmse_pct")
    order = [c.name for c in cases]
    return seed, table.loc[order, [v[0] for v in variants]]


def figure(table, path):
    """One panel per scenario: x_J NRMSE per model, grouped by mass."""
    import matplotlib.pyplot as plt

    scen = list(dict.fromkeys(c.split("@")[0] for c in table.index))
    masses = list(dict.fromkeys(c.split("@")[1] for c in table.index))
    ncol = min(4, len(scen))
    nrow = -(-len(scen) // ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(3.3 * ncol, 2.6 * nrow + 0.6), squeeze=False, layout="constrained"
    )
    w = 0.8 / len(table.columns)
    for ax, sname in zip(axes.ravel(), scen, strict=False):
        rows = [f"{sname}@{m}" for m in masses if f"{sname}@{m}" in table.index]
        pos = np.arange(len(rows))
        for k, col in enumerate(table.columns):
            x = pos + (k - (len(table.columns) - 1) / 2) * w
            ax.bar(x, table.loc[rows, col], w, label=col)
        ax.set_xticks(pos, [r.split("@")[1] for r in rows], fontsize=8)
        ax.set_title(sname.replace("_", " "), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.tick_params(axis="y", labelsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("x_J NRMSE vs HF [%]", fontsize=8)
    for ax in axes.ravel()[len(scen) :]:
        ax.set_visible(False)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncols=len(lab), fontsize=8)
    fig.suptitle(
        "Held-out family against HF: NRMSE = 100 RMS(x_J - x_J,HF) / range(x_J,HF)",
        fontsize=9,
    )
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    args = parse(__doc__, argv, parser(__doc__))
    fz = freeze(args.fast)
    print("1. C5LQ extras fitted to HF's load-flow map:", plain(fz))
    cal, info = calibrations(args.fast)
    print("2. calibrated C5:", plain(cal), plain(info))
    print("3a. Figure-6 map P12 error against HF (20 MPa):", plain(map_errors()))
    variants = [("C5", "C5", None)]
    variants += [(k, "C5", v) for k, v in cal.items()]
    variants += [("A", "A", None), ("C5LQ", "C5LQ", None)]
    seed, table = scores(variants, args.fast)
    print("3b. seed bench x_J NRMSE [%]:", plain({k: round(v, 3) for k, v in seed.items()}))
    print("3c. held-out family x_J NRMSE [%] per case:")
    print(table.round(2).to_string())
    print("mean:", plain(table.mean().round(3).to_dict()))
    print("C5LQ / C5 mean:", round(float(table["C5LQ"].mean() / table["C5"].mean()), 3))
    out_csv = Path(args.out) / "heldout.csv"
    long = table.reset_index().melt(id_vars="case", var_name="model", value_name="nrmse_x_pct")
    write_csv(long, out_csv, dict(case="-", model="-", nrmse_x_pct="%"), float_format="%.4f")
    print(f"wrote {out_csv}")
    png = Path(args.out) / "heldout.png"
    figure(table, png)
    print(f"wrote {png}")


if __name__ == "__main__":
    main(sys.argv[1:])
