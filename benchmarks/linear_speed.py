"""Speed of trim + linearise + margins (targets: <= 10 ms per point after build,
<= 1 s for a 100-point envelope).  Prints one JSON object.  Not a test.

Baseline, measured in the same run: the same trim, then python-control's own
``linearize`` (finite differences) of an equivalent ``NonlinearIOSystem``
wrapping the same CasADi right-hand side, and python-control's
``bandwidth`` (bisection) instead of the modal evaluation.

    python benchmarks/linear_speed.py
"""

from __future__ import annotations

import json
import os
import platform
import time
import warnings

import control as ct
import numpy as np

import ehsvctl
from ehsvctl.linear import loop_metrics, loop_transfer, trim
from ehsvctl.linear._model import compiled
from ehsvctl.linear.analysis import closed_loop
from ehsvctl.linear.tune import Envelope, tune_gain

TARGET_POINT_S = 0.010
TARGET_ENVELOPE_S = 1.0


def _ours(eha, loads):
    t0 = time.perf_counter()
    for load in loads:
        op = trim(eha, load=load, v=0.02)
        m = loop_metrics(loop_transfer(eha, op, warn=False))
    return (time.perf_counter() - t0) / len(loads), m


def _baseline(eha, loads):
    """Same trim, then ct.linearize (finite differences) and ct.bandwidth."""
    cm = compiled(eha, "open")
    S = cm.x_scale
    ix = cm.output_names.index("x")

    def upd(t, x, u, params):
        return S * np.asarray(cm.f(x / S, np.zeros(0), u, np.zeros(0))).ravel()

    def out(t, x, u, params):
        return [float(np.asarray(cm.y(x / S, np.zeros(0), u, np.zeros(0)))[ix, 0])]

    sysn = ct.nlsys(upd, out, states=cm.nx, inputs=["err", "load", "psr"], outputs=["x"])
    t0 = time.perf_counter()
    for load in loads:
        op = trim(eha, load=load, v=0.02)
        u = np.array([op.err, op.load, op.psr])
        lin = ct.linearize(sysn, op.x_scaled * S, u)
        L = lin[0, 0]
        ct.stability_margins(L)
        float(ct.bandwidth(closed_loop(L)))
    return (time.perf_counter() - t0) / len(loads), loop_metrics(L)


def main() -> dict:
    warnings.simplefilter("ignore")
    eha = ehsvctl.EHA("C5")
    t0 = time.perf_counter()
    op = trim(eha, load=1000.0, v=0.02)
    loop_transfer(eha, op, warn=False)
    build = time.perf_counter() - t0
    loads = np.linspace(-5000.0, 5000.0, 40)
    ours, m_ours = _ours(eha, loads)
    base, m_base = _baseline(eha, loads)
    env = Envelope(
        psr=(12e6, 16e6, 20e6, 24e6, 28e6),
        load=(-0.5, -0.25, 0.0, 0.25, 0.5),
        speed=(0.0, 0.25),
        models=("C5", "HF"),
    )
    tune_gain(envelope=env, verify=False)  # build both models once
    t0 = time.perf_counter()
    res = tune_gain(envelope=env, verify=False)
    t_env = time.perf_counter() - t0
    report = dict(
        benchmark="trim + linearise + margins (C5, moving point) and 100-point envelope",
        machine=dict(
            platform=platform.platform(),
            cpu_count=os.cpu_count(),
            python=platform.python_version(),
            casadi=__import__("casadi").__version__,
            control=ct.__version__,
        ),
        build_s=round(build, 4),
        per_point_s=round(ours, 5),
        per_point_target_s=TARGET_POINT_S,
        per_point_baseline_s=round(base, 5),
        speedup_vs_baseline=round(base / ours, 2),
        pm_deg_ours=round(m_ours.pm_deg, 4),
        pm_deg_baseline=round(m_base.pm_deg, 4),
        envelope_points=len(res.points),
        envelope_s=round(t_env, 3),
        envelope_target_s=TARGET_ENVELOPE_S,
        target_met=bool(ours <= TARGET_POINT_S and t_env <= TARGET_ENVELOPE_S),
    )
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
