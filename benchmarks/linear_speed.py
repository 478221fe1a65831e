"""Speed of the loop design (issue 8 targets: <= 10 ms per envelope point, <= 10 s for
``ehsvctl tune`` with its verification; issue 4: <= 1 s for a 100-point rigid P-only
envelope).  Prints one JSON object.  Not a test.

Per point (compressible C5, moving point, P + pressure feedback): trim, the plant
from the servo command (CasADi AD), and the exact analysis of one controller
(position-loop margins and bandwidth, actuator-input margins, disk margin,
closed-loop poles; ``ehsvctl.linear.results.point_row``).  Baseline, timed
interleaved in the same rounds: the same trim, then python-control's own
``linearize`` (finite differences) of an equivalent ``NonlinearIOSystem`` wrapping
the same CasADi right-hand side with the pressure-feedback filter in it,
``stability_margins`` on both loops, ``control.disk_margins`` and
``control.bandwidth`` (bisection).

Wall times on a shared machine depend on its load (``machine.load_average``);
``tune_cpu_s`` is the process CPU time of the same runs (both cores' worth of
BLAS threads included).

Per controller candidate (the tuner's search step over the 144-point default
envelope): ``LoopSet.gain_limits`` + the worst bandwidth, against what a careful
user does with python-control alone: the exact margins and poles of that candidate
at every point (``stability_margins`` on both loops, poles of T).  The tuner
evaluates ~50 candidates; the baseline tune time is extrapolated from that count.

    python benchmarks/linear_speed.py [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings

import control as ct
import numpy as np

import ehsvctl
from ehsvctl.linear import trim
from ehsvctl.linear._model import compiled
from ehsvctl.linear.plant import actuator_plant
from ehsvctl.linear.results import point_row
from ehsvctl.linear.structured import Controller, LoopSet, default_grid
from ehsvctl.linear.tune import Envelope, EnvelopePoint, build_points, tune_gain

TARGET_POINT_S = 0.010
TARGET_TUNE_S = 10.0
TARGET_RIGID_ENVELOPE_S = 1.0
CTRL = Controller(3.4, 3.4e-10, 33.0)


def _ours(eha, loads, omega):
    t0 = time.perf_counter()
    for load in loads:
        op = trim(eha, load=load, v=0.02)
        G = actuator_plant(eha, op)
        pt = EnvelopePoint(dict(load=load), op, G, np.nan, np.nan, 0.0)
        row = point_row(pt, CTRL, omega)
    return (time.perf_counter() - t0) / len(loads), row


def _baseline(eha, loads, omega):
    """Same trim; python-control finite-difference linearisation of an nlsys with the
    filter state, python-control margins, disk margins and bandwidth."""
    cm = compiled(eha, "open")
    S = eha.x_scale()
    p = np.zeros(0)
    ix, ip = cm.output_names.index("x"), cm.output_names.index("p12")

    def upd(t, x, u, params):
        xa, w = x[:-1], x[-1]
        f = S * np.asarray(cm.f(xa / S, np.zeros(0), u[:3], p)).ravel()
        p12 = float(np.asarray(cm.y(xa / S, np.zeros(0), u[:3], p))[ip, 0])
        return np.append(f, CTRL.w_pf * (p12 - w))

    def out(t, x, u, params):
        y = np.asarray(cm.y(x[:-1] / S, np.zeros(0), u[:3], p)).ravel()
        return [y[ix], y[ip] - x[-1]]

    sysn = ct.nlsys(
        upd, out, states=cm.nx + 1, inputs=["err", "load", "psr"], outputs=["x", "p12hp"]
    )
    t0 = time.perf_counter()
    for load in loads:
        op = trim(eha, load=load, v=0.02)
        x0 = np.append(op.x_scaled * S, op["p12"])
        u0 = np.array([op.err, op.load, op.psr])
        lin = ct.linearize(sysn, x0, u0)
        G = ct.ss(lin.A, lin.B[:, :1] / CTRL.kp, lin.C, lin.D[:, :1] / CTRL.kp)
        Lu = CTRL.kp * G[0, 0] + CTRL.k_pf * G[1, 0]  # the filter is inside G here
        inner = ct.feedback(G, ct.ss([], [], [], [[0.0, CTRL.k_pf]]), sign=-1)
        Le = CTRL.kp * inner[0, 0]
        ct.stability_margins(Le)
        ct.stability_margins(Lu)
        ct.disk_margins(Lu, omega)
        T = ct.feedback(Le, 1)
        bw = float(ct.bandwidth(T))
    return (time.perf_counter() - t0) / len(loads), bw


def _candidate_ours(ls):
    t0 = time.perf_counter()
    k, _ = ls.gain_limits(CTRL.k_pf, CTRL.w_pf, 6.0, 45.0)
    ls.bandwidths(k.min(), CTRL.k_pf, CTRL.w_pf).min()
    return time.perf_counter() - t0


def _candidate_baseline(pts):
    t0 = time.perf_counter()
    for pt in pts:
        ct.stability_margins(CTRL.position_loop(pt.G))
        ct.stability_margins(CTRL.input_loop(pt.G))
        CTRL.command_response(pt.G).poles()
    return time.perf_counter() - t0


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    eha = ehsvctl.EHA("C5", compressible=True)
    twin = ehsvctl.EHA("C5", compressible=True, k_pf=CTRL.k_pf, w_pf=CTRL.w_pf)
    t0 = time.perf_counter()
    op = trim(eha, load=1000.0, v=0.02)
    actuator_plant(eha, op)
    build = time.perf_counter() - t0
    omega = default_grid([actuator_plant(eha, op)])
    loads = np.linspace(-5000.0, 5000.0, 20)
    pts = build_points(ehsvctl.EHAParams(), Envelope())
    ls = LoopSet([p.G for p in pts])
    rigid_env = Envelope(
        psr=(12e6, 16e6, 20e6, 24e6, 28e6),
        load=(-0.5, -0.25, 0.0, 0.25, 0.5),
        speed=(0.0, 0.25),
        velocity=(),
        com=(0.0,),
        position=(),
        models=("C5", "HF"),
    )
    tune_gain(verify=False, envelope=rigid_env, plant="rigid", pressure_feedback=False)  # build
    per, base, cand, cand_b, tunes, rigid, cpu = [], [], [], [], [], [], []
    for _ in range(args.rounds):  # interleaved: every measurement sees the same load
        per.append(_ours(eha, loads, omega)[0])
        base.append(_baseline(twin, loads[:5], omega)[0])
        cand.append(_candidate_ours(ls))
        cand_b.append(_candidate_baseline(pts))
        t0, c0 = time.perf_counter(), time.process_time()
        res = tune_gain()
        tunes.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        t0 = time.perf_counter()
        tune_gain(verify=False, envelope=rigid_env, plant="rigid", pressure_feedback=False)
        rigid.append(time.perf_counter() - t0)
    n_cand = res.search["pf"]["evaluations"] + 1
    med = lambda xs: float(np.median(xs))
    spread = lambda xs: [round(float(min(xs)), 4), round(float(max(xs)), 4)]
    report = dict(
        benchmark="loop design: per point (trim + plant + exact analysis), per candidate, tune",
        machine=dict(
            platform=platform.platform(),
            cpu_count=os.cpu_count(),
            load_average=os.getloadavg(),
            python=platform.python_version(),
            casadi=__import__("casadi").__version__,
            control=ct.__version__,
        ),
        rounds=args.rounds,
        build_s=round(build, 4),
        per_point_s=round(med(per), 5),
        per_point_spread_s=spread(per),
        per_point_target_s=TARGET_POINT_S,
        per_point_baseline_s=round(med(base), 5),
        per_point_speedup=round(med(base) / med(per), 2),
        per_candidate_s=round(med(cand), 4),
        per_candidate_baseline_s=round(med(cand_b), 4),
        per_candidate_speedup=round(med(cand_b) / med(cand), 1),
        candidates_per_tune=n_cand,
        envelope_points=len(pts),
        tune_with_verification_s=round(med(tunes), 3),
        tune_spread_s=spread(tunes),
        tune_cpu_s=round(med(cpu), 3),
        tune_target_s=TARGET_TUNE_S,
        tune_baseline_extrapolated_s=round(n_cand * med(cand_b), 1),
        rigid_p_only_100_points_s=round(med(rigid), 3),
        rigid_target_s=TARGET_RIGID_ENVELOPE_S,
        targets_met=dict(
            per_point=bool(med(per) <= TARGET_POINT_S),
            tune=bool(med(tunes) <= TARGET_TUNE_S),
            rigid_envelope=bool(med(rigid) <= TARGET_RIGID_ENVELOPE_S),
        ),
    )
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
