"""Health monitoring with compact-law twins (seed sections 1 and 8: twins for monitoring).

The seed's argument for C5 is that a digital twin used for monitoring must be
faithful: a poor twin (the linear law) makes a poor monitor.  This study
measures it, and asks whether issue 11's C5LQ, a closer fit to HF, makes a
better monitor.  The plant is HF; the twins are the linear law, C5 and C5LQ.
Each is calibrated on nominal runs of the calibration family and evaluated on
the validation family plus the seed scenario, which calibration never saw
(and, for comparison, on the calibration family itself):

* fault type x severity x scenario (onset 0.3 s): detection rate and delay;
* nominal runs: false alarms;
* ROC curves: every channel's acceptance region scaled by kappa (0.1 .. 10),
  detection after the onset against false alarms (nominal runs, and any
  alarm before a fault's onset).

The cases are one study (studies/twin_monitoring.toml, run by the study
runner; ehsvctl.twin.detection analyses its table).  Writes monitoring.csv,
monitor_roc.png and monitor_seed_tm_gain.png into --out and prints the
Markdown tables of docs/monitor.md.  ``--fast``: the C5 twin calibrated on 3
scenarios, the seed scenario and one validation scenario, nominal and the
largest severity of each fault.

    python studies/twin_monitoring.py [--out DIR] [--fast] [--study DIR]
        [--workers N] [--twins linear,C5,C5LQ]   (studies/_cli.py)
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from _cli import parse, parser

import ehsvctl
from ehsvctl._params import load_toml
from ehsvctl.io import write_csv
from ehsvctl.twin import detection

SPEC = Path(__file__).with_name("twin_monitoring.toml")
COLUMNS = (
    *("twin", "set", "scenario", "fault", "severity", "onset"),
    *("alarm", "t_alarm", "delay", "channel", "isolated", "candidates"),
    *("score_before", "score_after"),
)
UNITS = dict(severity="1", onset="s", t_alarm="s", delay="s", score_before="1", score_after="1")


def spec(fast=False, twins=None) -> dict:
    """The study spec (the TOML file), made small for ``fast``."""
    data = load_toml(SPEC)
    factors = data["factors"]
    if twins:
        factors["twin"] = {"levels": list(twins)}
    if fast:
        last = {}  # the largest severity of each fault
        for level in factors["fault"]["levels"]:
            last[level.split(":")[0]] = level
        factors["fault"] = {"levels": list(last.values())}
        factors["scenario"] = {"levels": ["seed", "validation[0]"]}
        factors["twin"] = {"levels": list(twins or ["C5"])}
        data["monitor"]["calibration"] = [f"calibration[{k}]" for k in (0, 13, 27)]
    return data


def run(fast=False, twins=None, out=None, workers=None):
    t0 = time.perf_counter()
    st = ehsvctl.Study.from_dict(spec(fast, twins))
    res = st.run(out, workers=workers, progress=False, force=True)
    print(f"{res.info['n_runs']} runs ({res.info['n_failed']} failed) in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    return res


def thresholds(res) -> dict:
    """Each twin's calibration (cached by the study's run in this process)."""
    from ehsvctl.twin.monitor import calibrate
    from ehsvctl.twin.scenarios import scenario_named

    mon = res.spec.table("monitor")
    scenarios = [scenario_named(n) for n in mon.scenario_names()]
    settings = mon.monitor_settings(res.spec.dt)
    twins = dict.fromkeys(detection.cases(res)["twin"])
    plant = ehsvctl.EHA(res.spec.valves[0])
    return {w: calibrate(plant, w, scenarios, settings) for w in twins}


def tables(res, cals) -> str:
    """The Markdown tables of docs/monitor.md."""
    head = ("twin", "scenarios", "nominal runs", "false alarms",
            "faulty runs alarming before the onset", "largest nominal score",
            "thresholds: flow, hold, sensor")  # fmt: skip
    lines = _md(head, [
        (r.twin, f"{r.set} ({r.scenarios})", r.nominal_runs, r.false_alarms,
         f"{r.early_alarms} of {r.faulty_runs}", f"{r.max_nominal_score:.2f}",
         ", ".join(f"{v:.3g}" for v in cals[r.twin].theta_.values()))
        for r in detection.false_alarms(res).itertuples()
    ])  # fmt: skip
    det = detection.detection(res)
    twins = list(dict.fromkeys(det["twin"]))
    for s in ("validation", "calibration"):
        d = det[det["set"] == s]
        if not len(d):
            continue
        lines += ["", f"*{s} scenarios:*", "", "| fault | severity | " + " | ".join(
            f"{w} detected | {w} median delay [ms] | {w} isolated / among candidates"
            for w in twins) + " |", "|---|---|" + "---|---|---|" * len(twins)]  # fmt: skip
        for (f, sev), g in d.groupby(["fault", "severity"], sort=False):
            cells = []
            for w in twins:
                h = g[g["twin"] == w].iloc[0]
                early = f" ({h.early} early)" if h.early else ""
                med = f"{1e3 * h.median_delay:.0f}" if h.detected else "-"
                iso = f"{h.isolated} / {h.among_candidates}" if h.detected else "-"
                cells += [f"{h.detected}/{h.runs}{early}", med, iso]
            lines.append(f"| {f} | {sev:g} | " + " | ".join(cells) + " |")
    lines += ["", summary(res), "", areas(res)]
    failed = res.table[res.table["status"] != "ok"]
    if len(failed):
        first = "; ".join(f"{r.scenario} {r.fault} ({r.message[:80]})"
                          for r in failed.head(5).itertuples())  # fmt: skip
        lines += ["", f"Runs that failed: {len(failed)}: {first}"]
    return "\n".join(lines)


def summary(res) -> str:
    """Detection and false-alarm rates at kappa = 1, 0.9, 0.8, per twin and set."""
    r = detection.roc(res, np.array([1.0, 0.9, 0.8]))
    head = ("twin", "scenarios", "kappa = 1: detected, false alarms", "kappa = 0.9", "kappa = 0.8")
    rows = [(w, s, *(f"{100 * a.detection_rate:.0f} %, {100 * a.false_alarm_rate:.1f} %"
                     for a in g.itertuples()))
            for (w, s), g in r.groupby(["twin", "set"], sort=False)]  # fmt: skip
    return "\n".join(_md(head, rows))


def areas(res) -> str:
    """ROC areas and detection at 1 % and 5 % false alarms, per twin and set."""
    head = ("twin", "scenarios", "AUC, all faults", "AUC, tm_gain + supply_loss",
            "detected at <= 1 % false alarms", "at <= 5 %")  # fmt: skip
    rows = [(r.twin, r.set, f"{r.auc:.3f}", f"{r.flow_auc:.3f}",
             f"{100 * r.detection_at_1pct:.0f} %", f"{100 * r.detection_at_5pct:.0f} %")
            for r in detection.auc(res).itertuples()]  # fmt: skip
    return "\n".join(_md(head, rows))


def _md(head, rows) -> list[str]:
    """A Markdown table's lines."""
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return out + ["| " + " | ".join(map(str, r)) + " |" for r in rows]


def case_table(res, path: Path):
    t = detection.cases(res)
    cols = [c for c in COLUMNS if c in t.columns]
    write_csv(t[cols], path, {c: UNITS.get(c, "-") for c in cols})
    print(f"wrote {path}")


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
    print(f"wrote {path}")


def main(argv=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = parser(__doc__)
    ap.add_argument("--twins", default=None, help="twin laws (default linear,C5,C5LQ)")
    ap.add_argument("--study", type=Path, help="also write the study's output set here")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    args = parse(__doc__, argv, ap)
    twins = [t.strip() for t in args.twins.split(",") if t.strip()] if args.twins else None
    res = run(args.fast, twins, args.study, args.workers)
    cals = thresholds(res)
    for w, c in cals.items():
        print(w, "thresholds", {k: round(float(v), 3) for k, v in c.theta_.items()})
    print(tables(res, cals))
    case_table(res, args.out / "monitoring.csv")
    fig = detection.plot_roc(res)
    fig.savefig(args.out / "monitor_roc.png", dpi=100)
    plt.close(fig)
    print(f"wrote {args.out / 'monitor_roc.png'}")
    seed_case(cals.get("C5"), args.out / "monitor_seed_tm_gain.png")
    return res


if __name__ == "__main__":
    main()
