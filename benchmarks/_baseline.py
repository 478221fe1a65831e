"""The benchmarks' baseline: the C5 EHA written by hand in numpy, for scipy.

``make_numpy_rhs`` mirrors ehsvctl/eha/model.py + components.py + valves/c5.py line
by line (``check_same_equations`` proves it against the CasADi graph), and
``scipy_run`` integrates it with ``solve_ivp`` restarted at the scenario's switch
times, as ehsvctl does.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


class _Lib:
    """Elementary functions: numpy ufuncs ("numpy") or the math module ("math",
    faster on scalars, so a stronger baseline)."""

    def __init__(self, kind):
        m = np if kind == "numpy" else math
        self.exp, self.log1p, self.tanh = m.exp, m.log1p, m.tanh
        self.abs = np.abs if kind == "numpy" else abs
        self.max = np.maximum if kind == "numpy" else max

    def softplus(self, u, w):
        return self.max(u, 0.0) + w * self.log1p(self.exp(-self.abs(u) / w))

    def smooth_sat(self, u, lim, w):
        return u - self.softplus(u - lim, w) + self.softplus(-u - lim, w)

    def dead_zone(self, u, b, w):
        return self.softplus(u - b, w) - self.softplus(-u - b, w)

    def step(self, u, w):
        return 0.5 * (1.0 + self.tanh(u / w))


def make_numpy_rhs(eha, kind="numpy"):
    """d(scaled state)/dt of the incompressible C5 EHA, hand-written.

    Mirrors ehsvctl/eha/model.py + components.py + valves/c5.py line by line.
    """
    L = _Lib(kind)
    _softplus, _smooth_sat, _dead_zone, _step = L.softplus, L.smooth_sat, L.dead_zone, L.step
    p, vp = eha.params, eha.valve.params
    sc = eha.x_scale()
    inv = 1.0 / sc
    w2, two_zw = p.wn_sv**2, 2.0 * p.zeta_sv * p.wn_sv
    k_sv = p.x_sm / p.i_rated
    sat_w = p.sat_width * p.i_rated
    spool_w = p.spool_stop_width * p.x_sm
    stop_damp = 2.0 * p.spool_stop_gain**0.5 / p.wn_sv
    bl_w = max(0.1 * p.backlash, 1e-7)
    leak = vp.gpq * vp.clk * vp.xss

    def rhs(t, y, com, load, psr):
        i_f, xs, vs, x, v, xl = y * sc
        i = _smooth_sat(p.kp * (com - x), p.i_rated, sat_w)
        d_if = (i - i_f) / p.tau_tm
        contact = _step(xs - p.x_sm, spool_w) + _step(-xs - p.x_sm, spool_w)
        stop = p.spool_stop_gain * _dead_zone(xs, p.x_sm, spool_w) + stop_damp * vs * contact
        d_vs = w2 * (k_sv * i_f - xs - stop) - two_zw * vs
        q = p.area * v
        xst = xs - q * vp.gpq * vp.xss / L.max(psr, vp.pvap)
        p12 = xst * psr / (L.max(L.abs(xs), vp.xss) + leak)
        level = p.f_dynamic + (p.f_static - p.f_dynamic) * L.exp(-((v / p.v_stribeck) ** 2))
        fric = level * L.tanh(v / p.v_eps) + p.c_visc * v
        pen_hi, pen_lo = x - p.x_max, p.x_min - x
        stopf = p.k_stop * (
            _softplus(pen_hi, p.stop_width) - _softplus(pen_lo, p.stop_width)
        ) + p.c_stop * v * (_step(pen_hi, p.stop_width) + _step(pen_lo, p.stop_width))
        dv = (p.area * p12 - load - fric - stopf) / p.mass
        d_xl = _dead_zone(x - xl, p.backlash, bl_w) / p.tau_backlash
        return np.array([d_if, vs, d_vs, v, dv, d_xl]) * inv

    return rhs


def check_same_equations(eha, rhs, n=200, seed=1):
    """Max relative difference between the numpy rhs and the CasADi ODE."""
    f = eha.dae().function()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        y = rng.uniform(-1.2, 1.2, 6)
        u = [rng.uniform(-0.04, 0.04), rng.uniform(-15e3, 15e3), rng.uniform(5e6, 25e6)]
        ref = np.asarray(f(y, np.zeros(0), u)[0]).ravel()
        got = rhs(0.0, y, *u)
        worst = max(worst, float(np.max(np.abs(got - ref) / (np.abs(ref) + 1e-9))))
    return worst


def scipy_run(eha, scenario, grid, rtol, atol, kind="numpy", method="LSODA"):
    """solve_ivp over the scenario, restarted at every switch time; x_J on ``grid``."""
    from scipy.integrate import solve_ivp

    rhs = make_numpy_rhs(eha, kind)
    y0, _ = eha.initial_state(scenario.x0, *_inputs(scenario, 0.0)[1:])
    cuts = [0.0] + [s for s in sorted(scenario.switch_times) if 0 < s < grid[-1]] + [grid[-1]]
    xs_out = np.empty_like(grid)
    y = np.asarray(y0, dtype=float)
    for a, b in itertools.pairwise(cuts):
        u = _inputs(scenario, 0.5 * (a + b))
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        sol = solve_ivp(
            rhs, (a, b), y, method=method, t_eval=grid[sel], args=u, rtol=rtol, atol=atol
        )
        if not sol.success:
            raise RuntimeError(f"{method} failed: {sol.message}")
        xs_out[sel] = sol.y[3] * eha.x_scale()[3]
        y = sol.y[:, -1]
    return xs_out


def _inputs(scenario, t):
    """(com, load, psr) at time t."""
    ins = scenario.inputs_at(t)
    return tuple(float(ins[n]) for n in ("com", "load", "psr"))
