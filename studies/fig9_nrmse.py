"""Seed Figure 9 and section 7: NRMSE% against HF and the seed's findings.

NRMSE% = 100 RMS(y - y_HF) / (max y_HF - min y_HF) over the whole bench run,
for the jack position x_J, velocity, spool position x_S and load pressure P12.
The script also redraws the full bench figure (all eight laws) used in
docs/bench.md and prints, for each of the seed's findings, the numbers the
tests in tests/test_findings.py check.  ``--sensitivity`` repeats the
findings over a grid of plausible EHA parameters (one changed at a time).

    python studies/fig9_nrmse.py [--out DIR] [--fast] [--sensitivity]
        (writes nrmse.png, bench.png, signals.png; studies/_cli.py)
"""

import matplotlib

matplotlib.use("Agg")

import numpy as np
from _cli import parse, parser, plain

import ehsvctl
from ehsvctl.metrics import nrmse

DROP, STEADY = (0.35, 0.45), (0.43, 0.45)


def _win(bench, model, t0, t1):
    g = bench.model(model)
    return g[(g.t >= t0 - 1e-9) & (g.t <= t1 + 1e-9)]


def finding_metrics(bench) -> dict:
    """The quantities behind each seed finding (SI; see tests/test_findings.py)."""
    have = set(bench.models)
    out = {}
    ref0 = _win(bench, "HF", 0.0, 0.2).x.to_numpy()
    out["1 unloaded NRMSE_x(0-0.2 s) %"] = {
        m: round(nrmse(_win(bench, m, 0.0, 0.2).x.to_numpy(), ref0), 2)
        for m in ("C1", "C2", "C3", "C5")
        if m in have
    }
    out["2 min v in drop [m/s]"] = {
        m: round(float(_win(bench, m, *DROP).v.min()), 4)
        for m in ("A", "C1", "C5", "HF")
        if m in have
    }
    if "C1" in have:
        c1 = _win(bench, "C1", *DROP)
        t0 = c1.t[c1.v < 0].iloc[0] + 5e-3 if (c1.v < 0).any() else DROP[1]
        cv = {}
        for m in ("C1", "HF"):
            g = _win(bench, m, *DROP)
            a = np.gradient(g.v.to_numpy(), g.t.to_numpy())[g.t.to_numpy() >= t0]
            cv[m] = round(float(np.std(a) / abs(np.mean(a))), 3) if a.size else None
        out["3 CV of backward acceleration (C1 reversal+5 ms .. 0.45 s)"] = cv
    out["4 mean v 0.43-0.45 s [m/s]"] = {
        m: round(float(_win(bench, m, *STEADY).v.mean()), 4) for m in ("C5", "HF") if m in have
    }
    out["5a overshoot of 30 mm, 0.45-0.75 s [mm]"] = {
        m: round(1e3 * (_win(bench, m, 0.45, 0.75).x.max() - 0.03), 2)
        for m in ("C3", "C5", "HF")
        if m in have
    }
    out["5b peak x_J 0.3-0.45 s minus HF's [mm]"] = {
        m: round(
            1e3 * (_win(bench, m, 0.3, 0.45).x.max() - _win(bench, "HF", 0.3, 0.45).x.max()), 2
        )
        for m in ("C3", "C5")
        if m in have
    }
    w = bench.nrmse_wide()["x"]
    cand = [m for m in ("A", "C1", "C2", "C3", "C5") if m in w.index]
    out["6 lowest NRMSE_x"] = w.loc[cand].idxmin() if cand else None
    return out


def markdown_table(wide) -> str:
    """The NRMSE table as Markdown (docs/bench.md), best per column in bold."""
    best = {c: wide[c].idxmin() for c in wide.columns}
    lines = ["| model | x_J | v | x_S | P12 |", "|---|---|---|---|---|"]
    for m, row in wide.iterrows():
        cells = [f"**{row[c]:.2f}**" if best[c] == m else f"{row[c]:.2f}" for c in wide.columns]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sensitivity(fast=False):
    """Findings over one-at-a-time changes of plausible EHA parameters."""
    grid = (
        [dict()]
        + [dict(kp=k) for k in (1.0, 5.0, 10.0)]
        + [dict(x_sm=x) for x in (3e-4, 1e-3)]
        + [dict(mass=m) for m in (100.0, 500.0, 2000.0)]
        + [dict(c_visc=c) for c in (500.0, 8000.0)]
    )
    models = FAST_MODELS if fast else None
    for change in grid[:2] if fast else grid:
        try:
            b = ehsvctl.run_bench(
                models=models,
                params=ehsvctl.EHAParams(**change),
                progress=False,
                keep_going=True,
            )
        except (ehsvctl.SimulationError, ValueError) as exc:
            print(change or "defaults", "FAILED:", " ".join(str(exc).split())[:160])
            continue
        w = b.nrmse_wide()["x"].round(2).to_dict()
        print(change or "defaults", "NRMSE_x", w, "failed:", list(b.run_info["failures"]))
        for k, v in finding_metrics(b).items():
            print("    ", k, plain(v))


#: --fast: the models findings 1-3 and 6 turn on
FAST_MODELS = ("A", "C1", "C5")


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--sensitivity", action="store_true", help="findings over a parameter grid")
    args = parse(__doc__, argv, ap)
    if args.sensitivity:
        return sensitivity(args.fast)
    bench = ehsvctl.run_bench(models=FAST_MODELS if args.fast else None, progress=not args.fast)
    names = ("nrmse.png", "bench.png", "signals.png")
    for name, plot in zip(names, (bench.plot_nrmse, bench.plot, bench.plot_signals), strict=True):
        plot().savefig(args.out / name, dpi=100)
    print(bench.nrmse_wide().round(3).to_string())
    print(markdown_table(bench.nrmse_wide()))
    for k, v in finding_metrics(bench).items():
        print(k, plain(v))
    walls = bench.run_info["wall_time_s"]["per_model"]
    print("simulate [s]:", {m: round(w["simulate_s"], 3) for m, w in walls.items()})
    print("wrote " + ", ".join(str(args.out / n) for n in names))


if __name__ == "__main__":
    main()
