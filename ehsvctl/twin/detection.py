"""Analysers of a monitor study's case table: detection, false alarms, ROC
(moved from ``ehsvctl.study.detection``).

Each run of a study with monitor metrics (:mod:`.study_monitor`) is a case:
its twin, its scenario's set (``calibration`` where the scenario is one the
thresholds were calibrated on, unscaled; ``validation`` otherwise), its
fault and severity (``nominal`` for a healthy run) and the monitor's
verdict.  The outcome of a faulty run is *detected* (an alarm at or after
the first onset, none before), *early* (an alarm before the onset) or
*missed*; a healthy run that alarms is a *false alarm*.

Scaling every channel's acceptance region by kappa (kappa = 1: the
calibrated monitor) alarms a run where its peak score exceeds kappa, so
``score_before`` and ``score_after`` give every case's outcome at every
kappa: a false alarm is a healthy run over kappa, or a faulty run over it
before its onset; a detection a faulty run over kappa after the onset and
not before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "cases",
    "false_alarms",
    "detection",
    "roc",
    "auc",
    "plot_roc",
    "KAPPA",
    "FLOW_FAULTS",
]

#: acceptance-region scales of the ROC
KAPPA = np.geomspace(0.1, 10.0, 61)
#: faults that remove flow capacity (the flow channel's signature)
FLOW_FAULTS = ("tm_gain", "supply_loss")
_NEEDED = ("alarm", "delay", "isolated", "candidates")


def cases(result: Any) -> pd.DataFrame:
    """The ok runs of a monitor study with ``twin``, ``set``, ``fault``
    (names joined by ``+``; ``nominal``), ``severity`` (NaN for nominal or
    several faults), ``onset`` [s], ``detected``, ``early`` and ``false_alarm``."""
    from .study_factors import FAULT_FACTORS, row_faults

    spec = result.spec
    monitor = spec.table("monitor")
    missing = [m for m in _NEEDED if m not in spec.metrics]
    if monitor is None or missing:
        raise ValueError(
            f"a detection analysis needs the monitor metrics {', '.join(_NEEDED)} "
            f"(missing: {', '.join(missing) or 'the [monitor]'})"
        )
    t = result.table[result.table["status"] == "ok"].copy()
    if "twin" not in t:
        t["twin"] = monitor.twin or "C5"
    cal = set(monitor.scenario_names())
    scaled = np.zeros(len(t), dtype=bool)
    for c in (c for c in t.columns if c.startswith("scenario.")):
        scaled |= ~np.isclose(t[c].to_numpy(float), 1.0)
    in_cal = t["scenario"].isin(cal).to_numpy() if "scenario" in t else np.zeros(len(t), bool)
    t["set"] = np.where(in_cal & ~scaled, "calibration", "validation")
    cols = [n for n in ("fault", *FAULT_FACTORS) if n in t]
    seen: dict = {}
    faults = [
        seen.setdefault(key, row_faults(dict(zip(cols, key, strict=True))))
        for key in t[cols].itertuples(index=False, name=None)
    ]
    t["fault"] = ["+".join(f.name for f in fs) or "nominal" for fs in faults]
    t["severity"] = [fs[0].severity if len(fs) == 1 else np.nan for fs in faults]
    t["onset"] = [min((f.onset for f in fs), default=np.nan) for fs in faults]
    alarm = t["alarm"].fillna(False).to_numpy(bool)
    delay = t["delay"].to_numpy(float)
    faulty = (t["fault"] != "nominal").to_numpy()
    t["detected"] = faulty & alarm & (delay >= 0)
    t["early"] = faulty & alarm & (delay < 0)
    t["false_alarm"] = ~faulty & alarm
    return t


def false_alarms(result: Any) -> pd.DataFrame:
    """Per twin and scenario set: healthy runs, false alarms among them, faulty
    runs that alarmed before their onset, and the largest score of a healthy
    run (``max_nominal_score``: 1 alarms; its inverse is the margin to alarm)."""
    import pandas as pd

    t = cases(result)
    rows = []
    for (twin, s), g in t.groupby(["twin", "set"], sort=False):
        nom = g[g["fault"] == "nominal"]
        bad = g[g["fault"] != "nominal"]
        rows.append(
            dict(
                twin=twin,
                set=s,
                scenarios=int(g["scenario"].nunique()) if "scenario" in g else 1,
                nominal_runs=len(nom),
                false_alarms=int(nom["false_alarm"].sum()),
                faulty_runs=len(bad),
                early_alarms=int(bad["early"].sum()),
                max_nominal_score=_max(nom, "score_before"),
            )
        )
    return pd.DataFrame(rows)


def detection(result: Any) -> pd.DataFrame:
    """Per twin, set, fault and severity: runs, detected, early, delays (median,
    max over the detected runs) [s], isolated alone, among the candidates."""
    import pandas as pd

    t = cases(result)
    t = t[t["fault"] != "nominal"]
    rows = []
    keys = ["twin", "set", "fault", "severity"]
    for (twin, s, f, sev), g in t.groupby(keys, sort=False, dropna=False):
        hit = g[g["detected"]]
        among = hit["candidates"].str.split().apply(lambda c, f=f: f in c)
        rows.append(
            dict(
                twin=twin,
                set=s,
                fault=f,
                severity=sev,
                runs=len(g),
                detected=len(hit),
                early=int(g["early"].sum()),
                median_delay=float(hit["delay"].median()) if len(hit) else np.nan,
                max_delay=float(hit["delay"].max()) if len(hit) else np.nan,
                isolated=int((hit["isolated"] == f).sum()),
                among_candidates=int(among.sum()),
            )
        )
    return pd.DataFrame(rows)


def roc(result: Any, kappa: np.ndarray | None = None) -> pd.DataFrame:
    """Per twin and set, at every kappa: false-alarm rate (per run), detection
    rate (per faulty run) and detection rate of the flow faults.

    ``kappa`` default: :data:`KAPPA` and every score of the group, so the curve
    has each of its corners (a rate changes only where kappa crosses a score).
    """
    import pandas as pd

    t = _scored(result)
    rows = []
    for (twin, s), g in t.groupby(["twin", "set"], sort=False):
        bad = g[g["fault"] != "nominal"]
        flow = bad[bad["fault"].isin(FLOW_FAULTS)]
        before = g["score_before"].to_numpy(float)
        ks = kappa
        if ks is None:
            ks = np.unique(np.concatenate([KAPPA, before, g["score_after"].to_numpy(float)]))
        ks = np.asarray(ks, dtype=float)
        far = (before[None, :] > ks[:, None]).mean(axis=1) if len(g) else np.nan + ks
        rows.append(
            pd.DataFrame(
                dict(
                    twin=twin,
                    set=s,
                    kappa=ks,
                    false_alarm_rate=far,
                    detection_rate=_rates(bad, ks),
                    flow_detection_rate=_rates(flow, ks),
                )
            )
        )
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=_ROC)


_ROC = ("twin", "set", "kappa", "false_alarm_rate", "detection_rate", "flow_detection_rate")


def auc(result: Any, far: tuple[float, ...] = (0.01, 0.05)) -> pd.DataFrame:
    """Per twin and set: the area under the ROC of the run scores and the
    detection rates at given false-alarm rates.

    ``auc`` is the Mann-Whitney estimate of P(a faulty run's peak score after
    its onset > a healthy stretch's peak score), ties counted half: healthy
    stretches are the nominal runs and the faulty runs before their onsets
    (0.5: a monitor that cannot tell them apart; 1: one threshold separates
    them all).  ``flow_auc`` the same for the flow faults.  ``detection_at_Npct``:
    the largest detection rate of :func:`roc` (an alarm after the onset and none
    before) at a kappa with at most N % false alarms per run (``far``: 0.01, 0.05).
    """
    import pandas as pd
    from scipy.stats import mannwhitneyu

    def area(pos, neg) -> float:
        if not (len(pos) and len(neg)):
            return np.nan
        u = mannwhitneyu(pos, neg, alternative="two-sided", method="asymptotic").statistic
        return float(u / (len(pos) * len(neg)))

    t = _scored(result)
    curves = roc(result)
    rows = []
    for (twin, s), g in t.groupby(["twin", "set"], sort=False):
        bad = g[g["fault"] != "nominal"]
        neg = g["score_before"].to_numpy(float)
        flow = bad[bad["fault"].isin(FLOW_FAULTS)]
        row = dict(
            twin=twin,
            set=s,
            faulty_runs=len(bad),
            healthy_stretches=len(g),
            auc=area(bad["score_after"].to_numpy(float), neg),
            flow_auc=area(flow["score_after"].to_numpy(float), neg),
        )
        c = curves[(curves["twin"] == twin) & (curves["set"] == s)]
        for f in far:
            ok = c[c["false_alarm_rate"] <= f]
            best = float(ok["detection_rate"].max()) if len(ok) else 0.0
            row[f"detection_at_{100 * f:g}pct"] = best
        rows.append(row)
    return pd.DataFrame(rows)


def _scored(result):
    t = cases(result)
    if not {"score_before", "score_after"} <= set(t.columns):
        raise ValueError("ROC curves need the metrics score_before and score_after")
    return t


def _max(g, col) -> float:
    return float(g[col].max()) if col in g and len(g) else np.nan


def _rates(g, ks) -> np.ndarray:
    """Per kappa: the fraction of ``g``'s runs over kappa after the onset, not before."""
    if not len(g):
        return np.full(len(ks), np.nan)
    a = g["score_after"].to_numpy(float)[None, :] > ks[:, None]
    b = g["score_before"].to_numpy(float)[None, :] <= ks[:, None]
    return (a & b).mean(axis=1)


_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def plot_roc(result: Any, kappa: np.ndarray | None = None, far_max: float = 0.25) -> Figure:
    """ROC of every twin (validation scenarios solid, calibration dashed; the
    star is the calibrated monitor, kappa = 1; the legend gives each twin's
    validation :func:`auc`), up to ``far_max`` false alarms; detection and
    false-alarm rates against kappa."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    r = roc(result, kappa)
    areas = auc(result).set_index(["twin", "set"])["auc"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.3), layout="constrained")
    twins = list(dict.fromkeys(r["twin"]))
    styles = {"validation": "-", "calibration": "--"}
    for color, w in zip(_COLORS, twins, strict=False):
        for s, ls in styles.items():
            g = r[(r["twin"] == w) & (r["set"] == s)].sort_values("kappa", ascending=False)
            if not len(g):
                continue
            ax[0].plot(g["false_alarm_rate"], g["detection_rate"], ls, lw=1.2, color=color)
            at = g.iloc[[int(np.argmin(np.abs(np.log(g["kappa"].clip(lower=1e-300)))))]]
            ax[0].plot(at["false_alarm_rate"], at["detection_rate"], "*", ms=11, color=color,
                       mec="k", mew=0.6)  # fmt: skip
            ax[2].semilogx(g["kappa"], g["false_alarm_rate"], ls, color=color, lw=1.2)
            if s == "validation":
                ax[1].semilogx(g["kappa"], g["detection_rate"], "-", color=color, lw=1.2)
                ax[1].semilogx(g["kappa"], g["flow_detection_rate"], ":", color=color, lw=1.6)
    ax[0].set_xlim(-0.005, far_max)
    ax[0].set_ylim(-0.02, 1.02)
    ax[0].set_xlabel("false-alarm rate (per run)")
    ax[0].set_ylabel("detection rate (per faulty run)")
    ax[0].set_title("ROC over kappa (* calibrated, kappa = 1)", fontsize=10)
    ax[1].set_ylabel("detection rate, validation scenarios")
    ax[1].set_title("detection: all faults (solid), tm_gain + supply_loss (dotted)", fontsize=9)
    ax[2].set_ylabel("false-alarm rate")
    ax[2].set_title("false alarms: validation (solid), calibration (dashed)", fontsize=9)
    for a in ax[1:]:
        a.axvline(1.0, color="k", lw=0.8)
        a.set_xlabel("kappa: acceptance regions scaled (1 = calibrated)")
        a.set_ylim(-0.02, 1.02)
        a.set_xlim(0.4, 10.0)  # below 0.6 every run alarms at once
    for a in ax:
        a.grid(True, alpha=0.3)

    def label(w):
        a = areas.get((w, "validation"), np.nan)
        return f"{w} twin" + ("" if np.isnan(a) else f" (AUC {a:.2f})")

    handles = [Line2D([], [], color=c, lw=2, label=label(w))
               for c, w in zip(_COLORS, twins, strict=False)]  # fmt: skip
    handles += [Line2D([], [], color="k", ls=ls, label=f"{s} scenarios")
                for s, ls in styles.items()]  # fmt: skip
    ax[0].legend(handles=handles, fontsize="small", loc="lower right")
    t = cases(result)
    n_sc = t.groupby("set")["scenario"].nunique().to_dict() if "scenario" in t else {}
    sets = ", ".join(f"{n} {s}" for s, n in n_sc.items())
    plant = "/".join(result.spec.valves)
    fig.suptitle(f"{plant} plant, twins {', '.join(twins)}; scenarios: {sets or '1'}", fontsize=11)
    return fig
