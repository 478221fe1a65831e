"""The search of the structured tuning (:func:`ehsvctl.linear.tune.tune_gain`).

For fixed pressure-feedback gains (k_pf, w_pf) the largest kp meeting the
specs at every point follows from the loops' exact limits
(:meth:`~ehsvctl.linear.structured.LoopSet.gain_limits`); :func:`_search_pf`
searches (k_pf, w_pf) for the best worst-case bandwidth over the envelope
(scan, bisection to the feasibility edge, Nelder-Mead polish).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .envelope import _label
from .results import exact_limits, point_row
from .structured import Controller, LoopSet

if TYPE_CHECKING:
    from .tune import TuneResult

__all__ = ["K_PF_RANGE", "p_only_rows"]

#: searched pressure-feedback gains [A/Pa] and corners [rad/s] (docs/linearisation.md):
#: k_pf K_q k_sv from 0.03 to 10 times C5's flow-pressure coefficient K_c; corners
#: from 30 rad/s (measured: lower ones buy no kp and slow the dry-friction creep)
#: to 300 rad/s (beyond, the feedback is washed out at the hydraulic mode)
K_PF_RANGE = (1e-11, 3e-9)


def _given(pts, ls, ctrl, gm, pm):
    """Rows of a controller evaluated as it is; binding: the smallest kp_max.

    The per-point limits are :func:`~ehsvctl.linear.results.exact_limits`, as
    for a tuned result, so a saved design evaluated as it is reports the rows
    the tuner reported for it."""
    limits = exact_limits(pts, ls, ctrl, gm, pm)
    rows = [
        dict(point_row(pt, ctrl, ls.omega), kp_max=float(k), limit_by=str(b))
        for pt, (k, b) in zip(pts, limits, strict=True)
    ]
    return rows, ctrl, int(np.argmin([k for k, _ in limits]))


def _p_only_summary(pts, ls, ctrl, rows, ib) -> dict:
    """P-only design: controller, binding row and the exact row of its worst bandwidth."""
    iw = int(np.argmin(ls.bandwidths(ctrl.kp, 0.0, 1.0)))
    worst = rows[iw] or point_row(pts[iw], ctrl, ls.omega)
    # where the point is, its margins and bandwidth (its kp limit is in the rows)
    worst = {k: v for k, v in worst.items() if k not in ("kp_max", "limit_by")}
    return dict(
        controller=ctrl.overrides(),
        binding=dict(rows[ib]),
        worst=dict(worst),
        worst_bandwidth=worst["bandwidth"],
        binding_index=ib,
        points=rows,
    )


def p_only_rows(res: TuneResult) -> list:
    """Every envelope row of the P-only design (computed once, on demand: the report)."""
    rows = res.p_only["points"]
    if any(r is None for r in rows):
        ctrl = Controller(**res.p_only["controller"])
        ls = LoopSet([p.G for p in res.loops])
        limits = exact_limits(res.loops, ls, ctrl, res.gm_spec, res.pm_spec)
        for j, pt in enumerate(res.loops):
            if rows[j] is None:
                k, by = limits[j]
                rows[j] = dict(point_row(pt, ctrl, ls.omega), kp_max=k, limit_by=by)
    return rows


def _best_kp(ls, k_pf, w_pf, gm, pm, kp_range, pts, scan=True):
    """Largest feasible kp for fixed (k_pf, w_pf), then the best worst-case bandwidth
    over 10 gains up to it (``scan=False``: at the limit only, for the search)."""
    kmax, _by = ls.gain_limits(k_pf, w_pf, gm, pm)
    ib = int(np.argmin(kmax))
    k_star = min(float(kmax[ib]), kp_range[1])
    if k_star < kp_range[0]:
        raise ValueError(
            f"no feasible gain: envelope point {_label(pts[ib].where)} allows kp <= "
            f"{kmax[ib]:.3g} A/m (GM >= {gm:g} dB, PM >= {pm:g} deg"
            + (f", k_pf = {k_pf:.3g} A/Pa" if k_pf else "")
            + f"), below the smallest allowed kp {kp_range[0]:g} A/m"
        )
    ks = k_star * (np.linspace(0.1, 1.0, 10) if scan else np.ones(1))
    worst = [float(ls.bandwidths(k, k_pf, w_pf).min()) for k in ks]
    best = int(np.argmax(worst))
    scan_d = dict(gain=ks.tolist(), worst_bandwidth=worst)
    info = dict(worst=worst[best], scan=scan_d, kp_max=k_star, fraction=float(ks[best] / k_star))
    return Controller(float(ks[best]), k_pf, w_pf), info


def _search_pf(ls, gm, pm, kp_range, corners, p_ctrl, p_scan, pts):
    """(k_pf, w_pf) maximising the worst-case bandwidth.

    The worst-case bandwidth grows with k_pf until, past some gain, a point's
    pressure loop or closed loop fails and the design becomes infeasible (a
    cliff, not a smooth maximum).  So for each of 4 log-spaced corners a scan
    of 7 log-spaced gains brackets the best one, bisection (log scale) walks it
    up to the cliff's edge, and a short Nelder-Mead (scipy.optimize) polishes
    (k_pf, w_pf) from the best of them.
    """
    from scipy.optimize import minimize

    p_worst = p_scan["worst"]
    lo = np.log10([K_PF_RANGE[0], corners[0]])
    hi = np.log10([K_PF_RANGE[1], corners[1]])
    cache: dict = {}

    def value(z):
        z = np.clip(z, lo, hi)
        key = tuple(np.round(z, 6))
        if key not in cache:
            try:
                c, info = _best_kp(ls, 10 ** z[0], 10 ** z[1], gm, pm, kp_range, pts, False)
                cache[key] = (info["worst"], c)
            except ValueError:
                cache[key] = (-math.inf, None)
        return cache[key][0]

    gains = np.linspace(lo[0], hi[0], 7)
    starts = []
    for b in np.linspace(lo[1], hi[1], 4):
        vals = [value(np.array([a, b])) for a in gains]
        k = int(np.argmax(vals))
        best, up = gains[k], gains[min(k + 1, gains.size - 1)]
        for _ in range(4):  # walk up to the edge of the feasible gains
            mid = 0.5 * (best + up)
            if value(np.array([mid, b])) > value(np.array([best, b])):
                best = mid
            else:
                up = mid
        starts.append(np.array([best, b]))
    z0 = max(starts, key=value)
    nm = dict(
        xatol=0.005,
        fatol=1e-3 * max(p_worst, 1e-9),
        maxiter=12,
        initial_simplex=[z0, z0 + [0.05, 0.0], z0 + [0.0, 0.1]],
    )
    opt = minimize(lambda z: -value(z), z0, method="Nelder-Mead", options=nm)
    best_val, best_c = max(cache.values(), key=lambda t: t[0])
    if best_c is None or best_val <= p_worst:  # pressure feedback does not pay here
        return p_ctrl, dict(p_scan, evaluations=len(cache), nelder_mead=int(opt.nit))
    ctrl, info = _best_kp(ls, best_c.k_pf, best_c.w_pf, gm, pm, kp_range, pts)  # full scan
    return ctrl, dict(info, evaluations=len(cache), nelder_mead=int(opt.nit))
