"""Sensitivity of the seed's six bench findings (section 7) to the EHA parameters.

The seed gives neither the moving mass nor the friction nor the loop gain of
its bench.  This study re-evaluates the six findings the issue requires, with
exactly the criteria of ``tests/test_findings.py`` (re-stated below as
predicates, one per test), over

* a grid kp in {2, 4, 6.8, 10} A/m x mass in {50, 100, 300, 500} kg
  (6.8 A/m: the rigid tuner's gain with the first EHSV defaults at 500 kg;
  "tuned" is the rigid-oil tuner's gain limit for each set: 14.5 A/m at the
  300 kg default), and
* the narrow band of kp (phase margin ~42-44 deg) where findings 2 and 5 both
  hold, at 200-450 kg, and
* one-factor changes around centre points (``--centres``; default kp = 6.8 A/m,
  the tuner's gain re-computed for each changed set, and 8 A/m, all at 300 kg):
  viscous friction, dry friction, torque-motor lag and spool-stage frequency.

For every set it also gives the worst loop margins over the tuner's default
envelope at that gain (so "plausible" includes "a gain a flight-control
engineer would accept") and checks that the last 0.2 s of every trajectory
is at rest (no limit cycle).

    python studies/findings_sensitivity.py [--out DIR] [--fast] [--quick]
                                           [--centres "kp=6.8,mass=300;kp=tuned,mass=300"]
        (writes findings_sensitivity.csv and .png; studies/_cli.py)
    python studies/findings_sensitivity.py --check-tests   # predicates == test functions
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from _cli import parse, parser

import ehsvctl
from ehsvctl.io import write_csv
from ehsvctl.metrics import nrmse

# -- the criteria of tests/test_findings.py ------------------------------------
DROP = (0.35, 0.45)  # supply at 12 MPa
STEADY = (0.43, 0.45)  # last 20 ms of the drop
COMPACT_C = ("C1", "C2", "C3", "C5")
CANDIDATES = ("A", "C1", "C2", "C3", "C5")
TAIL = (1.0, 1.2)  # limit-cycle check: last 0.2 s
KP_TUNED = 6.8  # rigid tuner at 500 kg with the first EHSV defaults (a grid value now)


def _win(bench, model, t0, t1):
    g = bench.model(model)
    return g[(g.t >= t0 - 1e-9) & (g.t <= t1 + 1e-9)]


def f1_unloaded(bench):
    """test_unloaded_run_close_to_hf: NRMSE_x over 0-0.2 s <= 5 % for C1, C2, C3, C5."""
    ref = _win(bench, "HF", 0.0, 0.2).x.to_numpy()
    vals = {m: nrmse(_win(bench, m, 0.0, 0.2).x.to_numpy(), ref) for m in COMPACT_C}
    return all(v <= 5.0 for v in vals.values()), vals


def hf_back(bench):
    """test_hf_moves_backward_during_drop: min v(HF) in the drop < -1 mm/s."""
    v = float(_win(bench, "HF", *DROP).v.min())
    return v < -1e-3, v


def f2_a_no_back(bench):
    """test_model_a_has_no_backward_movement: min v(A) in the drop >= -0.1 mm/s."""
    v = float(_win(bench, "A", *DROP).v.min())
    return v >= -1e-4, v


def _cv(a):
    return float(np.std(a) / abs(np.mean(a))) if a.size and np.mean(a) != 0 else math.inf


def f3_c1_back(bench):
    """test_c1_backward_faster_with_constant_acceleration.

    min v(C1) < min v(HF) < 0; from C1's reversal + 5 ms to 0.45 s the mean
    acceleration of C1 < 0, its CV < 0.25 and below HF's.
    """
    c1, hf = _win(bench, "C1", *DROP), _win(bench, "HF", *DROP)
    back = c1.t[c1.v < 0].to_numpy()
    if not back.size:
        return False, dict(cv_c1=math.nan, cv_hf=math.nan, vmin_c1=float(c1.v.min()))
    t0 = back[0] + 5e-3
    a1 = np.gradient(c1.v.to_numpy(), c1.t.to_numpy())[c1.t.to_numpy() >= t0]
    ah = np.gradient(hf.v.to_numpy(), hf.t.to_numpy())[hf.t.to_numpy() >= t0]
    cv1, cvh = _cv(a1), _cv(ah)
    ok = (
        c1.v.min() < hf.v.min() < 0.0
        and a1.size > 0
        and np.mean(a1) < 0.0
        and cv1 < 0.25
        and cv1 < cvh
    )
    return bool(ok), dict(cv_c1=cv1, cv_hf=cvh, vmin_c1=float(c1.v.min()))


def f4_c5_slower(bench):
    """test_c5_backward_slower_than_hf.

    min v < -1 mm/s for C5 and HF in the drop; over 0.43-0.45 s both mean v < 0
    with std/|mean| < 0.1, and |mean v(C5)| < |mean v(HF)|.
    """
    ok = all(_win(bench, m, *DROP).v.min() < -1e-3 for m in ("C5", "HF"))
    vc5, vhf = (_win(bench, m, *STEADY).v.to_numpy() for m in ("C5", "HF"))
    for v in (vc5, vhf):
        ok = ok and np.mean(v) < 0.0 and np.std(v) / abs(np.mean(v)) < 0.1
    ok = ok and abs(np.mean(vc5)) < abs(np.mean(vhf))
    return bool(ok), dict(v_c5=float(np.mean(vc5)), v_hf=float(np.mean(vhf)))


def f5_overshoot(bench):
    """test_c3_overshoots_command_more_than_c5 (strict, 5a): over 0.45-0.75 s
    max x_J - 0.03 m > 0 for C3 and > C5's."""
    ov = {m: float(_win(bench, m, 0.45, 0.75).x.max() - 0.03) for m in ("C3", "C5", "HF")}
    return ov["C3"] > 0.0 and ov["C3"] > ov["C5"], ov


def own_overshoot(bench):
    """Not a test criterion (informative): max x_J over 0.45-0.75 s minus x_J at
    0.749 s, the overshoot above the model's own settled value, which the
    proportional loop's static droop under the opposing load does not hide."""
    out = {}
    for m in ("C3", "C5", "HF"):
        g = _win(bench, m, 0.45, 0.749)
        out[m] = float(g.x.max() - g.x.iloc[-1])
    return out


def f5b_runs_past(bench):
    """test_c3_runs_past_hf_during_drop (5b): peak x_J over 0.3-0.45 s minus HF's
    > 0.5 mm for C3 and more than C5's."""
    pk = {m: float(_win(bench, m, 0.3, 0.45).x.max()) for m in ("C3", "C5", "HF")}
    d3, d5 = pk["C3"] - pk["HF"], pk["C5"] - pk["HF"]
    return d3 > 5e-4 and d3 > d5, dict(c3=d3, c5=d5)


def f6_c5_best(bench):
    """test_c5_lowest_nrmse_on_position: argmin NRMSE_x over A, C1, C2, C3, C5 is C5."""
    w = bench.nrmse_wide()["x"]
    cand = w.loc[list(CANDIDATES)]
    return cand.idxmin() == "C5", {m: float(cand[m]) for m in CANDIDATES}


def tail_rest(bench):
    """Limit-cycle check over the last 0.2 s (1.0-1.2 s, 0.25 s after the last step).

    ``steady``: no model's velocity changes sign there (samples with |v| below
    0.01 mm/s ignored), i.e. nothing oscillates or hunts; ``settled``: also
    every x_J spans < 10 um (an overlapped HF at a low gain still creeps in).
    """
    ptp, flips = {}, {}
    for m in bench.models:
        g = _win(bench, m, *TAIL)
        v = g.v.to_numpy()
        s = np.sign(v[np.abs(v) > 1e-5])
        ptp[m], flips[m] = float(np.ptp(g.x.to_numpy())), int(np.sum(s[1:] != s[:-1]))
    steady = all(n == 0 for n in flips.values())
    return steady, dict(
        ptp=max(ptp.values()),
        worst=max(ptp, key=ptp.get),
        flips=sum(flips.values()),
        settled=steady and max(ptp.values()) < 1e-5,
    )


FINDINGS = (
    ("F1", f1_unloaded),
    ("F2", f2_a_no_back),
    ("F3", f3_c1_back),
    ("F4", f4_c5_slower),
    ("F5", f5_overshoot),
    ("F6", f6_c5_best),
)


# -- margins over the tuner's envelope -----------------------------------------------
_LOOPS: dict = {}


def margins(params, kp):
    """(min GM [dB], min PM [deg], tuned kp [A/m]) over the default envelope at ``kp``.

    The loops are linearised once per parameter set (at kp0 = 2 A/m) and
    scaled, L(s; kp) = (kp / kp0) L0(s), as ``ehsvctl.tune_gain`` does; the
    tuned kp is the envelope's gain limit (GM >= 6 dB, PM >= 45 deg), which is
    what ``tune_gain`` returns where bandwidth grows with kp (14.5 A/m at the
    defaults, both ways).  ``tune_gain`` itself is not called because its
    bandwidth scan evaluates L0(0) of these type-1 loops and can raise
    ``LinAlgError: Singular matrix`` (e.g. at zeta_sv = 1 or compressible=True).
    """
    from ehsvctl.linear.analysis import crossing_gain_limits, loop_metrics
    from ehsvctl.linear.tune import Envelope, _point_loops

    key = params.replace(kp=2.0)
    if key not in _LOOPS:
        loops = [L0 for _, _, L0 in _point_loops(key, Envelope(), "viscous")]
        k_star = key.kp * min(min(crossing_gain_limits(L0, 6.0, 45.0)) for L0 in loops)
        _LOOPS[key] = (loops, k_star)
    loops, k_star = _LOOPS[key]
    ms = [loop_metrics((kp / 2.0) * L0) for L0 in loops]
    return min(m.gm_db for m in ms), min(m.pm_deg for m in ms), k_star


# -- one parameter set ---------------------------------------------------------------
def evaluate(label, **change) -> dict:
    """Run the bench with ``EHAParams(**change)`` and score every finding.

    ``kp="tuned"`` uses the tuner's gain limit for that parameter set.
    """
    kp_set = change.get("kp", ehsvctl.EHAParams().kp)
    if kp_set == "tuned":
        change["kp"] = round(margins(ehsvctl.EHAParams(**dict(change, kp=2.0)), 2.0)[2], 3)
    row = dict(
        set=label,
        kp_set=str(kp_set),
        **{
            k: change.get(k, getattr(ehsvctl.EHAParams(), k))
            for k in ("kp", "mass", "c_visc", "f_static", "f_dynamic", "tau_tm", "wn_sv")
        },
    )
    p = ehsvctl.EHAParams(**change)
    try:
        b = ehsvctl.run_bench(params=p, progress=False, keep_going=True)
    except (ehsvctl.SimulationError, ValueError) as exc:
        row["error"] = " ".join(str(exc).split())[:200]
        return row
    fails = b.run_info["failures"]
    row["failures"] = ",".join(fails)
    if fails:  # a criterion needs every model: report, do not score
        row["error"] = "; ".join(f"{m}: {s[:80]}" for m, s in fails.items())
        return row
    for name, fn in FINDINGS:
        ok, val = fn(b)
        row[name] = bool(ok)
        if name == "F1":
            row["F1_max_nrmse_pct"] = max(val.values())
        elif name == "F2":
            row["vmin_A"] = val
        elif name == "F3":
            row.update(cv_c1=val["cv_c1"], cv_hf=val["cv_hf"])
        elif name == "F4":
            row.update(v_c5=val["v_c5"], v_hf=val["v_hf"])
        elif name == "F5":
            row.update(ov_c3=val["C3"], ov_c5=val["C5"], ov_hf=val["HF"])
        elif name == "F6":
            row.update({f"nrmse_x_{m}": v for m, v in val.items()})
    row["n_hold"] = sum(row[n] for n, _ in FINDINGS)
    row["hf_back"], row["vmin_hf"] = hf_back(b)
    row.update({f"ovown_{m}": v for m, v in own_overshoot(b).items()})
    row["F5b"], d = f5b_runs_past(b)
    row.update(past_hf_c3=d["c3"], past_hf_c5=d["c5"])
    row["steady"], tr = tail_rest(b)
    row.update(
        settled=tr["settled"], tail_ptp=tr["ptp"], tail_worst=tr["worst"], tail_flips=tr["flips"]
    )
    try:
        row["gm_db"], row["pm_deg"], row["kp_tuned"] = margins(p, p.kp)
    except ValueError as exc:
        row["error"] = "margins: " + " ".join(str(exc).split())[:150]
    return row


def parse_centres(text):
    """``"kp=6.8,mass=300;kp=8,mass=300"`` -> list of dicts."""
    out = []
    for part in filter(None, text.split(";")):
        d = {}
        for item in filter(None, part.split(",")):
            k, _, v = item.partition("=")
            d[k.strip()] = v.strip() if v.strip() == "tuned" else float(v)
        out.append(d)
    return out


def grid_sets(centres, quick=False):
    """(label, EHAParams changes) of every set: grid, window scan, one-factor changes."""
    kps = (2.0, KP_TUNED) if quick else (2.0, 4.0, KP_TUNED, 10.0, "tuned")
    masses = (100.0, 300.0) if quick else (50.0, 100.0, 300.0, 500.0)
    sets = [(f"grid kp={k} m={m:g}", dict(kp=k, mass=m)) for k in kps for m in masses]
    if not quick:  # the narrow band where F2 and F5 both hold
        sets += [
            (f"band kp={k:g} m={m:g}", dict(kp=k, mass=m))
            for m in (200.0, 250.0, 400.0, 450.0)
            for k in (12.0, 16.0, 18.0)
        ]
        sets += [
            (f"band kp={k:g} m=300", dict(kp=k, mass=300.0)) for k in (14.0, 15.0, 15.5, 17.0)
        ]
    base = ehsvctl.EHAParams()
    one = [("c_visc", dict(c_visc=c)) for c in (500.0, 5000.0)]
    one += [
        ("dry x0", dict(f_static=0.0, f_dynamic=0.0)),
        ("dry x2", dict(f_static=2 * base.f_static, f_dynamic=2 * base.f_dynamic)),
    ]
    one += [("tau_tm", dict(tau_tm=t)) for t in (1e-3, 4e-3)]
    one += [("wn_sv", dict(wn_sv=w)) for w in (2 * math.pi * 80, 2 * math.pi * 200)]
    if quick:
        one = one[:2]
    for centre in centres:
        tag = ",".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in centre.items()
        )
        for _name, ch in one:
            what = ",".join(f"{k}={v:.4g}" for k, v in ch.items() if k != "f_dynamic")
            sets.append((f"[{tag}] {what}", dict(centre, **ch)))
    return sets


def compressible_check(kps=(2.0, 4.0, KP_TUNED), mass=300.0):
    """Margins and limit cycles with compressible chambers (not the seed bench).

    The tuner's loops are incompressible, like the seed's laws.  With
    ``compressible=True`` (43 Hz hydraulic mode at 300 kg, docs/eha.md) this
    gives the worst GM/PM over the same envelope (C5, HF) and runs the seed
    scenario with the laws that have a flow form (linear, A, C5, HF).
    """
    from ehsvctl.linear.analysis import loop_metrics
    from ehsvctl.linear.tune import Envelope, _point_loops

    p0 = ehsvctl.EHAParams(kp=2.0, mass=mass, compressible=True)
    loops = _point_loops(p0, Envelope(), "viscous")
    rows = []
    for kp in kps:
        ms = [(w, loop_metrics((kp / 2.0) * L0)) for w, _, L0 in loops]
        worst = min(ms, key=lambda wm: wm[1].gm_db)
        row = dict(
            kp=kp,
            mass=mass,
            gm_db=worst[1].gm_db,
            pm_deg=min(m.pm_deg for _, m in ms),
            n_unstable=sum(not m.stable for _, m in ms),
            worst=f"{worst[0]['model']} {worst[0]['psr'] / 1e6:g} MPa "
            f"F={worst[0]['load']:.0f} N v={worst[0]['v']:.3f} m/s",
        )
        try:
            b = ehsvctl.run_bench(
                models=["linear", "A", "C5"],
                params=p0.replace(kp=kp),
                progress=False,
                keep_going=True,
            )
            for m in b.models:
                g = _win(b, m, *TAIL)
                v = g.v.to_numpy()
                sgn = np.sign(v[np.abs(v) > 1e-5])
                row[f"flips_{m}"] = int(np.sum(sgn[1:] != sgn[:-1]))
                row[f"p12_ptp_{m}"] = float(np.ptp(g.p12.to_numpy()))
        except (ehsvctl.SimulationError, ValueError) as exc:
            row["error"] = " ".join(str(exc).split())[:150]
        rows.append(row)
    return rows


def check_against_tests():
    """The predicates above against the test functions of tests/test_findings.py,
    called on the same bench, on sets where findings 2, 3, 5 and 6 each fail at least once."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import test_findings as T

    tests = {
        "F1": [lambda b, m=m: T.test_unloaded_run_close_to_hf(b, m) for m in COMPACT_C],
        "F2": [T.test_model_a_has_no_backward_movement],
        "F3": [T.test_c1_backward_faster_with_constant_acceleration],
        "F4": [T.test_c5_backward_slower_than_hf],
        "F5": [T.test_c3_overshoots_command_more_than_c5],
        "F6": [T.test_c5_lowest_nrmse_on_position],
    }

    def passes(fns, b):
        try:
            for f in fns:
                f(b)
            return True
        except (AssertionError, IndexError):
            return False

    n_bad = 0
    for ch in (
        dict(),
        dict(kp=8.0),
        dict(kp=10.0),
        dict(mass=100.0),
        dict(mass=500.0),
        dict(kp=6.8, wn_sv=502.655),
        dict(kp=6.8, c_visc=5000.0),
    ):
        b = ehsvctl.run_bench(params=ehsvctl.EHAParams(**ch), progress=False)
        mine = {n: fn(b)[0] for n, fn in FINDINGS}
        theirs = {n: passes(f, b) for n, f in tests.items()}
        n_bad += mine != theirs
        print(ch or "defaults", "agree" if mine == theirs else f"DIFFER {mine} {theirs}")
    return n_bad


# -- output -------------------------------------------------------------------------
def _mark(v):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else ("Y" if v else ".")


def print_table(df, file=None):
    file = file or sys.stdout  # looked up per call (not bound at import)
    hdr = (
        f"{'set':<40} {'kp':>6} {'m':>4} F1 F2 F3 F4 F5 F6 |n| 5b tail| GM dB PM deg |"
        f" NRMSE_x %: A     C1     C2     C3     C5 | ov C3/C5 [mm] own C3 | "
        f"v C5/HF [mm/s]"
    )
    print(hdr, file=file)
    print("-" * len(hdr), file=file)
    for r in df.to_dict("records"):
        head = f"{r['set'][:40]:<40} {r['kp']:6.3g} {r['mass']:4.0f}"
        if isinstance(r.get("error"), str) and r["error"]:
            print(f"{head} ERROR {r['error'][:120]}", file=file)
            continue
        flags = " ".join(f"{_mark(r[n]):>2}" for n, _ in FINDINGS)
        print(
            f"{head} {flags} |{int(r['n_hold'])}| {_mark(r['F5b']):>2} "
            f"{_mark(r['steady']):>3}{_mark(r['settled'])} | {r['gm_db']:5.1f} "
            f"{r['pm_deg']:6.1f} |     "
            + " ".join(f"{r[f'nrmse_x_{m}']:6.2f}" for m in CANDIDATES)
            + f" | {1e3 * r['ov_c3']:+6.2f} {1e3 * r['ov_c5']:+6.2f} "
            f"{1e3 * r['ovown_C3']:+5.2f} | {1e3 * r['v_c5']:6.1f} {1e3 * r['v_hf']:6.1f}",
            file=file,
        )


def plot(df, out):
    """Which findings hold over the kp x mass grid (one panel per finding)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = df[df["set"].str.startswith("grid")]
    kps = sorted(g.kp_set.unique(), key=lambda k: math.inf if k == "tuned" else float(k))
    ms = sorted(g.mass.unique())
    fig, axes = plt.subplots(1, 7, figsize=(13, 2.6), layout="constrained", sharey=True)
    for ax, name in zip(axes, [n for n, _ in FINDINGS] + ["n_hold"], strict=True):
        z = np.full((len(ms), len(kps)), np.nan)
        for r in g.to_dict("records"):
            if name in r and not (isinstance(r[name], float) and math.isnan(r[name])):
                z[ms.index(r["mass"]), kps.index(r["kp_set"])] = float(r[name])
        vmax = 6 if name == "n_hold" else 1
        ax.imshow(z, origin="lower", cmap="RdYlGn", vmin=0, vmax=vmax, aspect="auto")
        for i in range(len(ms)):
            for j in range(len(kps)):
                if not np.isnan(z[i, j]):
                    txt = f"{int(z[i, j])}" if name == "n_hold" else ("Y" if z[i, j] else "n")
                    ax.text(j, i, txt, ha="center", va="center", fontsize=8)
        ax.set_xticks(
            range(len(kps)), [k if k == "tuned" else f"{float(k):g}" for k in kps], fontsize=7
        )
        ax.set_yticks(range(len(ms)), [f"{m:g}" for m in ms], fontsize=7)
        ax.set_title("findings holding" if name == "n_hold" else f"finding {name[1]}", fontsize=9)
        ax.set_xlabel("kp [A/m]", fontsize=8)
    axes[0].set_ylabel("mass [kg]", fontsize=8)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None):
    import pandas as pd

    ap = parser(__doc__)
    ap.add_argument(
        "--centres",
        default=f"kp={KP_TUNED},mass=300;kp=tuned,mass=300;kp=8,mass=300",
        help="centres of the one-factor changes, ';'-separated, e.g. "
        "kp=6.8,mass=300;kp=tuned,mass=300 (tuned: the tuner's gain "
        "for each changed set)",
    )
    ap.add_argument("--quick", action="store_true", help="a few sets only (smoke test)")
    ap.add_argument(
        "--check-tests",
        action="store_true",
        help="only compare the predicates with tests/test_findings.py",
    )
    args = parse(__doc__, argv, ap)
    if args.check_tests:
        raise SystemExit(1 if check_against_tests() else 0)
    centres = parse_centres(args.centres)
    t0 = time.perf_counter()
    rows = []
    sets = [("defaults", {})] if args.fast else grid_sets(centres, args.quick)
    for label, change in sets:
        rows.append(evaluate(label, **change))
        print(
            f"  {label}: {rows[-1].get('n_hold', 'error')} ({time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
        )
    df = pd.DataFrame(rows)
    print_table(df)
    print(
        f"\n{len(df)} sets in {time.perf_counter() - t0:.0f} s.  n: findings 1-6 holding; "
        f"5b: C3 runs past HF in the drop; tail: Y. if no model's v changes sign over "
        f"{TAIL[0]}-{TAIL[1]} s, YY if also every x_J spans < 10 um; GM/PM: worst over the "
        f"tuner's 24-point envelope at that kp (specs 6 dB / 45 deg); ov: max x_J - 30 mm "
        f"over 0.45-0.75 s; own C3: C3's peak above its own x_J(0.749 s)"
    )
    if not (args.quick or args.fast):
        print(
            "\nCompressible chambers (not the seed bench), 300 kg: worst margins over "
            "the envelope, v sign changes and P12 span over 1.0-1.2 s"
        )
        comp = pd.DataFrame(compressible_check())
        print(comp.round(4).to_string(index=False))
    out = args.out / "findings_sensitivity.csv"
    write_csv(df, out, _csv_units(df), float_format="%.6g")
    print(f"wrote {out}")
    if not args.fast:  # one set makes no grid figure
        plot(df, args.out / "findings_sensitivity.png")
        print(f"wrote {args.out / 'findings_sensitivity.png'}")
    return df


def _csv_units(df) -> dict:
    """Unit of every column of the table (SI; findings are booleans)."""
    known = dict(kp="A/m", mass="kg", c_visc="N s/m", f_static="N", f_dynamic="N", tau_tm="s")
    known.update(wn_sv="rad/s", vmin_A="m/s", v_c5="m/s", v_hf="m/s", gm_db="dB", pm_deg="deg")
    known.update(F1_max_nrmse_pct="%", ov_c3="m", ov_c5="m", ov_hf="m", cv_c1="1", cv_hf="1")
    known.update(vmin_hf="m/s", kp_tuned="A/m", tail_ptp="m", n_hold="1", tail_flips="1")
    prefixes = dict(nrmse_x_="%", ovown_="m", past_hf_="m")

    def unit(c):
        hit = [u for pre, u in prefixes.items() if c.startswith(pre)]
        return known.get(c, hit[0] if hit else "-")  # "-": names, labels, yes/no flags

    return {c: unit(c) for c in df.columns}


if __name__ == "__main__":
    main()
