"""The optimum checked apart from the NLP: no smooth stand-in, no reused graph.

* **Trajectory metrics**: a plain :class:`~ehsvctl.eha.model.EHA` with the
  optimum's parameters simulates the scenario (``EHA.simulate``, default
  solver settings) for every valve law of the spec, and the study metrics'
  own functions (:data:`ehsvctl.study.metrics.METRICS`) read the result.
* **Envelope metrics**: every envelope point is trimmed again *with the
  optimum's parameters and controller* (:func:`~ehsvctl.linear.envelope.build_points`)
  and linearised; per point python-control gives the true GM/PM at the three
  break points, the balanced disk margin, the bandwidth and the closed-loop
  poles (:func:`~ehsvctl.linear.results.point_row`, the tuner's exact evaluation).
  A constraint value is the worst over the points (GM, PM: over the break points too).
* **Design metrics**: the parameter itself, the stall force from
  :func:`~ehsvctl.linear.trim.stall_force` (the force curve over the spool's
  travel), the no-load speed from :func:`~ehsvctl.linear.envelope.no_load_speed`.

Each constraint is reported with its value, the bound and the margin to it
(positive: held); the re-check passes when every margin is >= 0 (to 1e-6
relative) and every envelope point's closed loop is stable.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from .catalog import DESIGN, kind_of
from .truth import grid_for, true_margins

__all__ = ["recheck", "REL_TOL"]

REL_TOL = 1e-6


def _worst(rows, keys):
    vals = [r[k] for r in rows for k in keys if r.get(k) is not None]
    return float(min(vals)) if vals else math.inf


def point_truth(pt, ctrl, omega) -> dict:
    """One envelope point's true margins at the three break points, disk margin,
    bandwidth and closed-loop stability (and python-control's GM/PM beside)."""
    from ..linear.analysis import fast_bandwidth, loop_metrics, modal_response
    from ..linear.structured import disk_margin

    Le, Lu = ctrl.position_loop(pt.G), ctrl.input_loop(pt.G)
    gm, pm = true_margins(Le, omega)
    gu, pu = true_margins(Lu, omega)
    gp, pp = true_margins(ctrl.pressure_loop(pt.G), omega) if ctrl.k_pf else (math.inf,) * 2
    dm = disk_margin(modal_response(Lu)(1j * omega))[0]
    poles = ctrl.closed_loop_poles(pt.G)
    pyc = loop_metrics(Le)
    return dict(
        pt.where,
        gm_db=gm,
        pm_deg=pm,
        gm_u_db=gu,
        pm_u_deg=pu,
        gm_p_db=gp,
        pm_p_deg=pp,
        disk_margin=dm,
        bandwidth=fast_bandwidth(ctrl.command_response(pt.G)),
        stable=bool(np.all(poles.real < 0)),
        gm_db_pyctl=pyc.gm_db,
        pm_deg_pyctl=pyc.pm_deg,
    )


def _envelope(spec, params, valve_params, controller) -> tuple[dict, list]:
    from ..linear.envelope import build_points
    from ..linear.structured import Controller

    plant = "compressible" if params.compressible else "rigid"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # stick points are linearised viscous, as tune does
        pts = build_points(
            params, spec.the_envelope(), plant, friction="viscous", valve_params=valve_params
        )
        ctrl = Controller(**controller)
        omega = grid_for([p.G for p in pts])
        rows = [point_truth(p, ctrl, omega) for p in pts]
    vals = dict(
        gm_db=_worst(rows, ("gm_db", "gm_u_db", "gm_p_db")),
        pm_deg=_worst(rows, ("pm_deg", "pm_u_deg", "pm_p_deg")),
        disk_margin=_worst(rows, ("disk_margin",)),
        bandwidth=_worst(rows, ("bandwidth",)),
    )
    vals["stable"] = bool(all(r["stable"] for r in rows))
    return vals, rows


def _design(name, eha, spec) -> float:
    from ..linear.envelope import no_load_speed
    from ..linear.trim import stall_force

    if name == "stall_force":
        return float(stall_force(eha, spec.psr)[1])
    if name == "no_load_speed":
        return float(no_load_speed(eha, spec.psr))
    p = eha.params
    return float(getattr(p, name) if hasattr(p, name) else getattr(eha.valve.params, name))


def recheck(spec, params, valve_params) -> dict[str, Any]:
    """Every objective and constraint metric of ``spec`` at ``params`` (EHAParams)
    and ``valve_params`` (law -> overrides), computed afresh.

    Returns ``metrics`` (name -> value, worst over the valve laws, and per
    law), ``constraints`` (name -> value, min, max, margin, held),
    ``envelope`` (worst values and ``stable``), ``rows`` (per envelope point)
    and ``passed``.
    """
    from ..eha import EHA
    from ..study.metrics import METRICS

    names = list(dict.fromkeys([*spec.objectives, *(b.metric for b in spec.constraints)]))
    kinds = {n: kind_of(n) for n in names}
    per: dict[str, dict[str, float]] = {n: {} for n in names}
    sims: dict[str, Any] = {}
    for v in spec.valves:
        eha = EHA(v, params=params, valve_params=valve_params.get(v))
        if any(k == "trajectory" for k in kinds.values()):
            res = eha.simulate(spec.the_scenario(), dt=spec.dt)
            sims[v] = dict(invalid=list(res.invalid))
            for n in names:
                if kinds[n] == "trajectory":
                    per[n][v] = float(METRICS[n].fn(res))
        for n in names:
            if kinds[n] == "design" and (n in DESIGN or v == spec.valves[0]):
                per[n][v] = _design(n, eha, spec)
    env: dict | None = None
    rows: list = []
    if any(k == "envelope" for k in kinds.values()):
        ctrl = {k: float(getattr(params, k)) for k in ("kp", "k_pf", "w_pf")}
        env, rows = _envelope(spec, params, valve_params, ctrl)
        for n in names:
            if kinds[n] == "envelope":
                per[n]["envelope"] = env[n]
    metrics = {}
    for n in names:
        vals = per[n]
        sense_max = n in (
            "gm_db",
            "pm_deg",
            "disk_margin",
            "bandwidth",
            "stall_force",
            "no_load_speed",
        )
        # the worst over the valve laws: the smallest of a 'larger is better' metric
        worst = min(vals.values()) if sense_max else max(vals.values())
        metrics[n] = dict(value=float(worst), per_valve=vals)
    cons = {}
    for b in spec.constraints:
        val = metrics[b.metric]["value"]
        margins = []
        if b.lo is not None:
            margins.append(val - b.lo)
        if b.hi is not None:
            margins.append(b.hi - val)
        margin = float(min(margins))
        tol = REL_TOL * max(abs(b.lo or 0.0), abs(b.hi or 0.0), 1.0)
        cons[b.metric] = dict(
            value=val, min=b.lo, max=b.hi, margin=margin, held=bool(margin >= -tol)
        )
    passed = all(c["held"] for c in cons.values()) and (env is None or env["stable"])
    passed = passed and not any(s["invalid"] for s in sims.values())
    return dict(
        metrics=metrics,
        constraints=cons,
        envelope=env,
        rows=rows,
        sims=sims,
        passed=bool(passed),
        n_points=len(rows),
    )
