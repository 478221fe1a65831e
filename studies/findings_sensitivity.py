"""Sensitivity of the seed's six bench findings (section 7) to the EHA parameters, as a study.

The seed gives neither the moving mass nor the friction nor the loop gain of
its bench.  This study runs the seed bench for every valve law over a
full-factorial grid of kp x mass (``ehsvctl.Study``: one parametric model per
law, every core), records per run the quantities the findings are judged on
(as study metrics, registered below), and judges each finding per grid point
from the table, with the criteria of ``tests/test_findings.py``:

* F1 the unloaded run (0-0.2 s) is close to HF: x_J NRMSE <= 5 % for C1, C2, C3, C5;
* F2 model A has no backward movement in the supply drop: min v >= -0.1 mm/s;
* F3 C1 moves backward faster than HF, with a constant acceleration (CV < 0.25,
  below HF's, from C1's reversal + 5 ms to 0.45 s);
* F4 C5 moves backward slower than HF: both min v < -1 mm/s in the drop, steady
  over 0.43-0.45 s (std/|mean| < 0.1), |mean v(C5)| < |mean v(HF)|;
* F5 C3 overshoots the 30 mm command more than C5 (max x_J over 0.45-0.75 s);
* F6 C5 has the lowest x_J NRMSE against HF among A, C1, C2, C3, C5;

plus 5b, C3 runs past HF during the drop (peak x_J over 0.3-0.45 s, > 0.5 mm
and more than C5).  The metrics that compare with HF simulate HF at the run's
parameters (once per point and process, cached).

    python studies/findings_sensitivity.py [--out DIR] [--fast] [--study DIR] [--workers N]
        (writes findings_sensitivity.csv, and findings_sensitivity.png unless --fast)
    python studies/findings_sensitivity.py --check   # table verdicts == tests/test_findings.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from _cli import parse, parser

import ehsvctl
from ehsvctl.io import write_csv
from ehsvctl.metrics import nrmse
from ehsvctl.study import METRICS, register_metric

DROP = (0.35, 0.45)  # supply at 12 MPa
STEADY = (0.43, 0.45)  # last 20 ms of the drop
COMPACT_C = ("C1", "C2", "C3", "C5")
CANDIDATES = ("A", "C1", "C2", "C3", "C5")
KPS = (2.0, 4.0, 6.8, 10.0)
MASSES = (50.0, 100.0, 300.0, 500.0)
FINDINGS = ("F1", "F2", "F3", "F4", "F5", "F6")


# -- the quantities, as study metrics ----------------------------------------------------
_HF: dict = {}


def _hf(res):
    """HF at the run's EHA parameters and scenario (cached per process)."""
    key = (repr(res.params), res.scenario)
    if key not in _HF:
        _HF.clear()  # the grid visits a point's laws together
        _HF[key] = ehsvctl.EHA("HF", params=res.params).simulate(res.scenario)
    return _HF[key]


def _win(res, signal, t0, t1):
    sel = (res.t >= t0 - 1e-9) & (res.t <= t1 + 1e-9)
    return res.t[sel], res[signal][sel]


def nrmse_x_hf(res):
    """x_J NRMSE [%] against HF over the whole run."""
    return nrmse(res["x"], _hf(res)["x"])


def nrmse_x_hf_early(res):
    """x_J NRMSE [%] against HF over the unloaded run, 0-0.2 s."""
    return nrmse(_win(res, "x", 0.0, 0.2)[1], _win(_hf(res), "x", 0.0, 0.2)[1])


def v_min_drop(res):
    """min v [m/s] in the supply drop."""
    return float(_win(res, "v", *DROP)[1].min())


def v_late_mean(res):
    """mean v [m/s] over the last 20 ms of the drop."""
    return float(_win(res, "v", *STEADY)[1].mean())


def v_late_cv(res):
    """std / |mean| of v over the last 20 ms of the drop."""
    v = _win(res, "v", *STEADY)[1]
    return float(np.std(v) / abs(np.mean(v))) if np.mean(v) != 0 else math.inf


def ov_30(res):
    """max x_J over 0.45-0.75 s minus the 30 mm command [m]."""
    return float(_win(res, "x", 0.45, 0.75)[1].max() - 0.03)


def x_peak_drop(res):
    """peak x_J over 0.3-0.45 s [m]."""
    return float(_win(res, "x", 0.3, 0.45)[1].max())


def _cv(a):
    return float(np.std(a) / abs(np.mean(a))) if a.size and np.mean(a) != 0 else math.inf


def f3_c1(res):
    """1 where C1 backs off faster than HF with a constant acceleration (C1 rows only)."""
    if res.model != "C1":
        return math.nan
    hf = _hf(res)
    t, v = _win(res, "v", *DROP)
    th, vh = _win(hf, "v", *DROP)
    back = t[v < 0]
    if not back.size:
        return 0.0
    t0 = back[0] + 5e-3
    a1 = np.gradient(v, t)[t >= t0]
    ah = np.gradient(vh, th)[th >= t0]
    cv1, cvh = _cv(a1), _cv(ah)
    ok = v.min() < vh.min() < 0.0 and a1.size > 0 and a1.mean() < 0 and cv1 < 0.25 and cv1 < cvh
    return float(ok)


QUANTITIES = (nrmse_x_hf, nrmse_x_hf_early, v_min_drop, v_late_mean, v_late_cv, ov_30,
              x_peak_drop, f3_c1)  # fmt: skip
UNITS = dict(nrmse_x_hf="%", nrmse_x_hf_early="%", v_min_drop="m/s", v_late_mean="m/s",
             v_late_cv="1", ov_30="m", x_peak_drop="m", f3_c1="1")  # fmt: skip
for _fn in QUANTITIES:
    if _fn.__name__ not in METRICS:
        register_metric(_fn.__name__, _fn, UNITS[_fn.__name__])


def spec(kps=KPS, masses=MASSES) -> dict:
    return {
        "study": {
            "valve": list(ehsvctl.VALVE_MODELS),
            "method": "full",
            "solver": "auto",  # CVODES/IDAS: the bench's (and the tests') solvers
            "metrics": [fn.__name__ for fn in QUANTITIES],
        },
        "factors": {"kp": {"levels": list(kps)}, "mass": {"levels": list(masses)}},
    }


# -- the findings, judged on the table -------------------------------------------------------
def judge(table):
    """One row per (kp, mass): each finding's verdict and the numbers behind it."""
    import pandas as pd

    rows = []
    for (kp, mass), g in table.groupby(["kp", "mass"], sort=True):
        if (g["status"] != "ok").any():
            rows.append(dict(kp=kp, mass=mass, error="; ".join(g["message"][g["status"] != "ok"])))
            continue
        m = g.set_index("valve")
        r = dict(kp=kp, mass=mass)
        r["F1"] = bool((m.loc[list(COMPACT_C), "nrmse_x_hf_early"] <= 5.0).all())
        r["F2"] = bool(m.loc["A", "v_min_drop"] >= -1e-4)
        r["F3"] = bool(m.loc["C1", "f3_c1"] == 1.0)
        both = m.loc[["C5", "HF"]]
        r["F4"] = bool(
            (both["v_min_drop"] < -1e-3).all()
            and (both["v_late_mean"] < 0).all()
            and (both["v_late_cv"] < 0.1).all()
            and abs(m.loc["C5", "v_late_mean"]) < abs(m.loc["HF", "v_late_mean"])
        )
        r["F5"] = bool(m.loc["C3", "ov_30"] > 0 and m.loc["C3", "ov_30"] > m.loc["C5", "ov_30"])
        r["F6"] = bool(m.loc[list(CANDIDATES), "nrmse_x_hf"].idxmin() == "C5")
        d3, d5 = (m.loc[k, "x_peak_drop"] - m.loc["HF", "x_peak_drop"] for k in ("C3", "C5"))
        r["F5b"] = bool(d3 > 5e-4 and d3 > d5)
        r["hf_back"] = bool(m.loc["HF", "v_min_drop"] < -1e-3)
        r["n_hold"] = sum(r[f] for f in FINDINGS)
        r.update({f"nrmse_x_{k}": m.loc[k, "nrmse_x_hf"] for k in CANDIDATES})
        r.update(v_c5=m.loc["C5", "v_late_mean"], v_hf=m.loc["HF", "v_late_mean"],
                 ov_c3=m.loc["C3", "ov_30"], ov_c5=m.loc["C5", "ov_30"])  # fmt: skip
        rows.append(r)
    return pd.DataFrame(rows)


def print_table(j, file=None):
    file = file or sys.stdout  # looked up per call (not bound at import)
    print(f"{'kp':>6} {'mass':>5}  F1 F2 F3 F4 F5 F6 |n| 5b | NRMSE_x %:  A     C1     C2"
          f"     C3     C5 | ov C3/C5 [mm] | v C5/HF [mm/s]", file=file)  # fmt: skip
    for r in j.to_dict("records"):
        head = f"{r['kp']:6.3g} {r['mass']:5.0f}"
        if isinstance(r.get("error"), str):
            print(f"{head}  ERROR {r['error'][:100]}", file=file)
            continue
        flags = " ".join(f"{'Y' if r[f] else '.':>2}" for f in FINDINGS)
        nr = " ".join(f"{r[f'nrmse_x_{k}']:6.2f}" for k in CANDIDATES)
        print(f"{head}  {flags} |{r['n_hold']}| {'Y' if r['F5b'] else '.':>2} | {nr} | "
              f"{1e3 * r['ov_c3']:+6.2f} {1e3 * r['ov_c5']:+6.2f} | {1e3 * r['v_c5']:6.1f} "
              f"{1e3 * r['v_hf']:6.1f}", file=file)  # fmt: skip


def plot(j, path):
    """Which findings hold over the kp x mass grid (one panel per finding)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kps, ms = sorted(j["kp"].unique()), sorted(j["mass"].unique())
    fig, axes = plt.subplots(1, 7, figsize=(13, 2.6), layout="constrained", sharey=True)
    for ax, name in zip(axes, [*FINDINGS, "n_hold"], strict=True):
        z = np.full((len(ms), len(kps)), np.nan)
        for r in j.to_dict("records"):
            if name in r and not (isinstance(r[name], float) and math.isnan(r[name])):
                z[ms.index(r["mass"]), kps.index(r["kp"])] = float(r[name])
        ax.imshow(z, origin="lower", cmap="RdYlGn", vmin=0, vmax=6 if name == "n_hold" else 1,
                  aspect="auto")  # fmt: skip
        for i in range(len(ms)):
            for k in range(len(kps)):
                if not np.isnan(z[i, k]):
                    txt = f"{int(z[i, k])}" if name == "n_hold" else ("Y" if z[i, k] else "n")
                    ax.text(k, i, txt, ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(kps)), [f"{k:g}" for k in kps], fontsize=7)
        ax.set_yticks(range(len(ms)), [f"{m:g}" for m in ms], fontsize=7)
        ax.set_title("findings holding" if name == "n_hold" else f"finding {name[1]}", fontsize=9)
        ax.set_xlabel("kp [A/m]", fontsize=8)
    axes[0].set_ylabel("mass [kg]", fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def check_against_tests() -> int:
    """The table's verdicts at the default parameters against the test functions of
    tests/test_findings.py on the bench itself; returns the number that differ."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import test_findings as T

    p = ehsvctl.EHAParams()
    res = ehsvctl.Study.from_dict(spec([p.kp], [p.mass])).run(workers=1, progress=False)
    mine = judge(res.table).iloc[0]
    b = ehsvctl.run_bench(progress=False)
    tests = {
        "F1": [lambda b, m=m: T.test_unloaded_run_close_to_hf(b, m) for m in COMPACT_C],
        "F2": [T.test_model_a_has_no_backward_movement],
        "F3": [T.test_c1_backward_faster_with_constant_acceleration],
        "F4": [T.test_c5_backward_slower_than_hf],
        "F5": [T.test_c3_overshoots_command_more_than_c5],
    }

    def passes(fns):
        try:
            for f in fns:
                f(b)
            return True
        except (AssertionError, IndexError):
            return False

    bad = 0
    for name, fns in tests.items():
        theirs = passes(fns)
        bad += theirs != bool(mine[name])
        print(f"{name}: table {bool(mine[name])}, tests {theirs}")
    return bad


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--study", type=Path, help="also write the study's output set here")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    ap.add_argument("--check", action="store_true", help="compare with tests/test_findings.py")
    a = parse(__doc__, argv, ap)
    if a.check:
        raise SystemExit(1 if check_against_tests() else 0)
    sp = spec(KPS[::2], MASSES[1:3]) if a.fast else spec()
    res = ehsvctl.Study.from_dict(sp).run(a.study, workers=a.workers, progress=False, force=True)
    j = judge(res.table)
    print_table(j)
    print(f"\n{len(j)} points x {len(sp['study']['valve'])} laws in "
          f"{res.info['timings']['total_s']:.0f} s.  n: findings 1-6 holding; 5b: C3 runs past "
          "HF in the drop; ov: max x_J - 30 mm over 0.45-0.75 s")  # fmt: skip
    units = dict.fromkeys(j.columns, "-")
    units.update(kp="A/m", mass="kg", n_hold="1", v_c5="m/s", v_hf="m/s", ov_c3="m", ov_c5="m")
    units.update({c: "%" for c in j.columns if c.startswith("nrmse_x_")})
    csv = write_csv(j, a.out / "findings_sensitivity.csv", units)
    print(f"wrote {csv}")
    if not a.fast:
        plot(j, a.out / "findings_sensitivity.png")
        print(f"wrote {a.out / 'findings_sensitivity.png'}")
    return j


if __name__ == "__main__":
    main()
