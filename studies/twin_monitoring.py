"""Health monitoring with compact-law twins (seed sections 1 and 8: twins for monitoring).

The seed's argument for C5 is that a digital twin used for monitoring must be
faithful: a poor twin (the linear law) makes a poor monitor.  This study
measures it.  The plant is HF; the twins are the linear law and C5 (and any
other compact law given with --twins); each is calibrated on the nominal
calibration family and evaluated on the validation family plus the seed
scenario, which calibration never saw:

* fault type x severity x scenario (onset 0.3 s): detection rate and delay;
* nominal runs: false alarms;
* ROC curves: the acceptance regions scaled by kappa (0.1 .. 10), detection
  after the onset and false alarms (nominal runs, and any alarm before a
  fault's onset), the acceptance region of every channel scaled by kappa.

The cases are a table (twin x scenario x fault), run locally; each HF plant
run serves every twin.  Writes monitoring.csv, monitor_roc.png and
monitor_seed_tm_gain.png into --out and prints the Markdown tables of
docs/monitor.md.  ``--fast``: the C5 twin calibrated on 3 scenarios, the seed
scenario and one validation scenario, nominal and one severity per fault.

    python studies/twin_monitoring.py [--out DIR] [--fast] [--twins linear,C5]
        (studies/_cli.py)
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _cli import parse, parser

import ehsvctl
from ehsvctl.errors import SimulationError
from ehsvctl.io import write_csv
from ehsvctl.twin import faults as flt
from ehsvctl.twin.monitor import assess, calibrate
from ehsvctl.twin.scenarios import validation_scenarios

SEVERITIES = {
    "tm_gain": (0.8, 0.65, 0.5),
    "supply_loss": (0.15, 0.3, 0.5),
    "leakage": (3.0, 10.0, 30.0),
    "null_bias": (0.05, 0.15, 0.3),
    "friction": (2.0, 5.0, 10.0),
    "sensor_bias": (2e-4, 5e-4, 2e-3),
}
ONSET = 0.3
KAPPA = np.geomspace(0.1, 10.0, 61)


def cases(fast=False):
    """(scenario index, fault spec or None) of the study."""
    scenarios = [ehsvctl.seed_scenario(), *validation_scenarios()][: 2 if fast else None]
    sev = {n: v[-1:] for n, v in SEVERITIES.items()} if fast else SEVERITIES
    faults = [None] + [f"{n}:{s:g}@{ONSET:g}" for n, levels in sev.items() for s in levels]
    return scenarios, list(itertools.product(range(len(scenarios)), faults))


def score(res) -> dict:
    """Largest score (alarm above 1) before and after the onset, over the channels
    (a nominal run is all "before")."""
    t = res.t
    onset = min((f.onset for f in res.faults), default=np.inf)
    ratio = np.max(list(res.score.values()), axis=0)
    before, after = ratio[t < onset], ratio[t >= onset]
    return dict(
        score_before=float(before.max()) if before.size else 0.0,
        score_after=float(after.max()) if after.size else 0.0,
    )


def run(twins, out: Path, fast=False):
    from ehsvctl.twin.scenarios import calibration_scenarios

    plant = ehsvctl.EHA("HF")
    scenarios, table = cases(fast)
    fam = calibration_scenarios()[:3] if fast else None
    cals = {w: calibrate(plant, w, scenarios=fam) for w in twins}
    twin_runs = {
        (w, j): ehsvctl.EHA(w).simulate(sc) for w in twins for j, sc in enumerate(scenarios)
    }
    rows = []
    t0 = time.perf_counter()
    for j, spec in table:
        faults = [spec] if spec else []
        try:
            meas = flt.simulate(plant, scenarios[j], faults, dt=1e-3)
        except SimulationError as exc:
            for w in twins:
                rows.append(dict(twin=w, scenario=j, fault=spec, status="plant failed",
                                 message=str(exc)[:200]))  # fmt: skip
            continue
        for w in twins:
            res = assess(meas, twin_runs[(w, j)], cals[w], faults, plant.params.i_rated)
            name, sev = spec.split("@")[0].split(":") if spec else ("nominal", "0")
            rows.append(
                dict(
                    twin=w,
                    scenario=j,
                    fault=name,
                    severity=float(sev),
                    status="ok",
                    alarm=res.alarm,
                    t_alarm=res.t_alarm,
                    delay=res.delay,
                    channel=res.channel,
                    isolated=res.isolated,
                    candidates=" ".join(res.candidates),
                    **score(res),
                )  # fmt: skip
            )
    df = pd.DataFrame(rows)
    units = dict(t_alarm="s", delay="s", score_before="1", score_after="1", scenario="1")
    units.update(severity="1")  # the fault's own measure (gain ratio, m for sensor bias, ...)
    write_csv(df, out / "monitoring.csv", {c: units.get(c, "-") for c in df.columns})
    print(f"wrote {out / 'monitoring.csv'}")
    print(f"{len(table)} plant runs x {len(twins)} twins in {time.perf_counter() - t0:.0f} s")
    return df, cals


def tables(df: pd.DataFrame, cals) -> str:
    ok = df[df.status == "ok"]
    nom = ok[ok.fault == "nominal"]
    lines = [
        "| twin | nominal runs | false alarms | thresholds: flow, hold, sensor |",
        "|---|---|---|---|",
    ]
    for w, g in nom.groupby("twin", sort=False):
        th = ", ".join(f"{v:.3g}" for v in cals[w].theta_.values())
        lines.append(f"| {w} | {len(g)} | {int(g.alarm.sum())} | {th} |")
    lines += ["", "| fault | severity | " + " | ".join(
        f"{w} detected | {w} median delay [ms] | {w} isolated / among candidates"
        for w in ok.twin.unique()) + " |",
        "|---|---|" + "---|---|---|" * ok.twin.nunique()]  # fmt: skip
    faulty = ok[ok.fault != "nominal"]
    for (f, s), g in faulty.groupby(["fault", "severity"], sort=False):
        cells = []
        for w in ok.twin.unique():
            h = g[g.twin == w]
            hit = h[h.alarm & (h.delay >= 0)]
            early = int((h.alarm & (h.delay < 0)).sum())
            med = f"{1e3 * hit.delay.median():.0f}" if len(hit) else "-"
            uniq = int((hit.isolated == f).sum())
            among = int(hit.candidates.str.split().apply(lambda c, f=f: f in c).sum())
            cells += [f"{len(hit)}/{len(h)}" + (f" ({early} early)" if early else ""), med,
                      f"{uniq} / {among}" if len(hit) else "-"]  # fmt: skip
        lines.append(f"| {f} | {s:g} | " + " | ".join(cells) + " |")
    failed = df[df.status != "ok"]
    if len(failed):
        which = sorted({f"{r.fault} in scenario {r.scenario}" for r in failed.itertuples()})
        n = len(failed) // df.twin.nunique()
        lines += ["", f"Plant runs that failed (HF, IDAS): {n}: " + ", ".join(which)]
    return "\n".join(lines)


def roc(df: pd.DataFrame, path: Path):
    """ROC (all faults) and the detection / false-alarm rates against kappa."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df.status == "ok"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.4))
    k1 = int(np.argmin(np.abs(KAPPA - 1.0)))
    colors = iter(["tab:blue", "tab:orange", "tab:green", "tab:red"])
    for w, g in ok.groupby("twin", sort=False):
        color = next(colors)
        nom = g[g.fault == "nominal"]
        bad = g[g.fault != "nominal"]
        # a false alarm: a nominal run over kappa, or a faulty run over it before its onset
        far = np.array([np.mean(np.r_[nom.score_before, bad.score_before] > k) for k in KAPPA])
        pdr = np.array([np.mean((bad.score_after > k) & (bad.score_before <= k)) for k in KAPPA])
        flow = bad[bad.fault.isin(["tm_gain", "supply_loss"])]
        pdf = [np.mean((flow.score_after > k) & (flow.score_before <= k)) for k in KAPPA]
        ax[0].plot(far, pdr, "o-", ms=3, lw=0.8, color=color, label=f"{w} twin")
        ax[0].plot(far[k1], pdr[k1], "k*", ms=11)
        ax[1].semilogx(KAPPA, pdr, "-", color=color, label=f"{w}: detection, all faults")
        ax[1].semilogx(KAPPA, pdf, "--", color=color, label=f"{w}: detection, flow faults")
        ax[1].semilogx(KAPPA, far, ":", color=color, lw=2, label=f"{w}: false alarms")
    ax[0].set_xlabel("false-alarm rate (per run)")
    ax[0].set_ylabel("detection rate (per faulty run)")
    ax[0].set_title("ROC over kappa (* = calibrated, kappa = 1)", fontsize=10)
    ax[0].set_xlim(-0.02, 1.02)
    ax[0].set_ylim(-0.02, 1.02)
    ax[1].axvline(1.0, color="k", lw=0.8)
    ax[1].set_xlabel("kappa: acceptance regions scaled (1 = calibrated)")
    ax[1].set_ylabel("rate")
    ax[1].set_title("rates against kappa", fontsize=10)
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize="x-small")
    n_cases = len(ok[ok.fault != "nominal"][["fault", "severity"]].drop_duplicates())
    fig.suptitle(
        f"HF plant, {' and '.join(ok.twin.unique())} twins: {df.scenario.nunique()} scenarios "
        f"x {n_cases} fault cases",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--twins", default=None, help="compact twin laws (default linear,C5)")
    args = parse(__doc__, argv, ap)
    twins = [t.strip() for t in (args.twins or ("C5" if args.fast else "linear,C5")).split(",")]
    df, cals = run([t for t in twins if t], args.out, args.fast)
    for w, c in cals.items():
        print(w, "thresholds", {k: round(float(v), 3) for k, v in c.theta_.items()})
    print(tables(df, cals))
    roc(df, args.out / "monitor_roc.png")
    print(f"wrote {args.out / 'monitor_roc.png'}")
    seed_case(cals.get("C5"), args.out / "monitor_seed_tm_gain.png")
    print(f"wrote {args.out / 'monitor_seed_tm_gain.png'}")


def seed_case(cal, path: Path):
    """The issue's case: HF plant, C5 twin, seed scenario, gain loss to 0.5 at 0.3 s."""
    if cal is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = ehsvctl.monitor("HF", "C5", faults=["tm_gain:0.5@0.3"], calibration=cal)
    print("seed case:", res.to_dict())
    fig = res.plot()
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
