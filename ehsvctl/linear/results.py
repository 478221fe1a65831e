"""Exact evaluation of a servo controller at every envelope point (python-control).

The search (:mod:`ehsvctl.linear.tune`) works on frequency grids; this module
re-evaluates its result on the state-space loops: per point the position
loop's margins and bandwidth (:func:`~ehsvctl.linear.analysis.loop_metrics`),
the actuator-input margins (:func:`~ehsvctl.linear.structured.input_margins`)
and disk margin (``control.disk_margins``), the closed-loop poles, the
hydraulic mode and the K_v < 2 zeta_h w_h check, and the point's own gain
limit: exact (``crossing_gain_limits``, brentq-refined) where the position loop
binds, the grid bisection's where the actuator input does.  Where the exact
margins fall short of the specs by the grid's resolution, kp is lowered until
they hold.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .analysis import crossing_gain_limits, loop_metrics, modal_response
from .structured import Controller, disk_margin, input_margins

__all__ = ["evaluate", "point_row", "meets", "exact_limits"]

#: relative tolerance on the specs when checking an exact result
SPEC_TOL = 1e-6
#: per-point limits within this factor of the smallest are refined exactly
EXACT_WITHIN = 1.2


def point_row(pt, ctrl: Controller, omega) -> dict:
    """Margins, bandwidth, disk margin, hydraulic mode and K_v of one point at ``ctrl``;
    ``x`` the jack position, ``com`` the command holding it under ``ctrl`` (``err``
    the steady position error com - x)."""
    Le = ctrl.position_loop(pt.G)
    m = loop_metrics(Le).to_dict()
    if ctrl.k_pf:
        Lu = ctrl.input_loop(pt.G)
        gu, pu = input_margins(Lu)
        gp, pp = input_margins(ctrl.pressure_loop(pt.G))
    else:  # P only: the input loop is the position loop (PM symmetric: |PM|)
        Lu = Le
        gu = m["gm_db"] if m["gm_db"] is not None else math.inf
        pu = abs(m["pm_deg"]) if m["pm_deg"] is not None else math.inf
        gp = pp = math.inf
    dm, dgm_db, dpm = disk_margin(modal_response(Lu)(1j * omega))
    kv = ctrl.kp * pt.v_per_u
    com = pt.command(ctrl.kp)
    return dict(
        pt.where,
        com=com,
        err=com - pt.where["x"],
        **m,
        gm_u_db=gu,
        pm_u_deg=pu,
        gm_p_db=gp,
        pm_p_deg=pp,
        disk_margin=dm,
        disk_gm_db=dgm_db,
        disk_pm_deg=dpm,
        wh=pt.wh,
        zeta_h=pt.zeta_h,
        kv=kv,
        kv_bound=2.0 * pt.zeta_h * pt.wh,
        flags="; ".join((*pt.op.flags, *_command_flags(com, pt.stroke))),
    )


def _command_flags(com, stroke) -> tuple:
    """A point the controller cannot reach: its command is off the stroke (a ramp
    at this speed lags more than the stroke allows at this gain)."""
    lo, hi = stroke
    if lo < com < hi:
        return ()
    return (f"command {com * 1e3:.4g} mm outside the stroke ({lo * 1e3:g}, {hi * 1e3:g}) mm",)


def meets(row, gm, pm, tol=SPEC_TOL) -> bool:
    """Every break point meets GM/PM (to ``tol`` relative) and the loop is stable."""
    keys = (("gm_db", gm), ("pm_deg", pm), ("gm_u_db", gm), ("pm_u_deg", pm), ("gm_p_db", gm))
    vals = [(row[k], spec) for k, spec in (*keys, ("pm_p_deg", pm))]
    ok = all(v is not None and v >= s - tol * max(abs(s), 1.0) for v, s in vals)
    return bool(ok and row["stable"])


def exact_limits(pts, ls, ctrl, gm, pm):
    """Per point (kp_max, limit_by) at (k_pf, w_pf) of ``ctrl``: position-loop
    limits within ``EXACT_WITHIN`` of the binding one refined exactly (brentq),
    the others from the grid."""
    grid_k, grid_by = ls.gain_limits(ctrl.k_pf, ctrl.w_pf, gm, pm)
    near = grid_k <= EXACT_WITHIN * grid_k.min()
    out = []
    unit = replace(ctrl, kp=1.0)
    for j, pt in enumerate(pts):
        if grid_by[j] not in ("GM", "PM") or not near[j]:
            out.append((float(grid_k[j]), str(grid_by[j])))
            continue
        k_gm, k_pm = crossing_gain_limits(unit.position_loop(pt.G), gm, pm)
        out.append((min(k_gm, k_pm), "GM" if k_gm <= k_pm else "PM"))
    return out


def evaluate(pts, ls, ctrl: Controller, gm, pm, kp_range=(1e-3, 1e3), fraction=1.0, full=True):
    """Rows of every point at the controller, with its exact kp.

    kp = ``fraction`` x (smallest per-point limit), clipped to ``kp_range``.
    Where an exact margin still misses its spec (the grid's resolution), kp
    is bisected on those points alone (python-control each time), then every
    row is evaluated again.  ``full=False`` evaluates only the points whose
    limit is within ``EXACT_WITHIN`` of the binding one (the others hold the
    specs with that much gain to spare); their rows are None.  Returns
    ``(rows, controller, binding_index)``.
    """
    limits = exact_limits(pts, ls, ctrl, gm, pm)
    kmax = np.array([k for k, _ in limits])
    ib = int(np.argmin(kmax))
    todo = range(len(pts)) if full else np.nonzero(kmax <= EXACT_WITHIN * kmax[ib])[0]
    ctrl = replace(ctrl, kp=min(fraction * float(kmax[ib]), kp_range[1]))
    rows: list = [None] * len(pts)
    for _ in range(3):
        for j in todo:
            rows[j] = point_row(pts[j], ctrl, ls.omega)
        short = [j for j in todo if not meets(rows[j], gm, pm)]
        if not short:
            break
        lo, hi = 0.5 * ctrl.kp, ctrl.kp
        for _ in range(14):
            mid = math.sqrt(lo * hi)
            c = replace(ctrl, kp=mid)
            good = all(meets(point_row(pts[j], c, ls.omega), gm, pm) for j in short)
            lo, hi = (mid, hi) if good else (lo, mid)
        ctrl = replace(ctrl, kp=lo)
        ib = int(short[0])
    for r, (k, by) in zip(rows, limits, strict=True):
        if r is not None:
            r.update(kp_max=k, limit_by=by)
    if short:  # exact margins and the grid disagree at this point: its limit is this kp
        rows[ib].update(kp_max=ctrl.kp)
    return rows, ctrl, ib
