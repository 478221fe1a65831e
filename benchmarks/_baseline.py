"""The benchmarks' baselines: the C5 EHA written by hand in plain Python, for scipy.

``make_numpy_rhs`` mirrors ehsvctl/eha/model.py + components.py + valves/c5.py line
by line (``check_same_equations`` proves it against the CasADi graph);
``make_math_jacobian`` is its analytic Jacobian, written with the ``math`` module
(``check_same_jacobian`` proves it against CasADi's AD).  ``scipy_run``
integrates the rhs with ``solve_ivp`` or ``odeint`` (optionally with the
Jacobian), ``control_run`` with python-control's ``input_output_response`` on an
equivalent ``nlsys``; every one restarts at the scenario's switch times, as
ehsvctl does, and returns x_J on the output grid.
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


def _sig(u):
    """Logistic 1 / (1 + e^-u), overflow-free: the derivative of softplus."""
    if u >= 0.0:
        return 1.0 / (1.0 + math.exp(-u))
    e = math.exp(u)
    return e / (1.0 + e)


def make_math_jacobian(eha):
    """d(scaled rhs)/d(scaled state) of ``make_numpy_rhs``, analytic, ``math`` module.

    Returns ``jac(t, y, com, load, psr)`` -> 6 x 6 array (row: rate, column: state).
    """
    p, vp = eha.params, eha.valve.params
    sc = eha.x_scale()
    w2, two_zw = p.wn_sv**2, 2.0 * p.zeta_sv * p.wn_sv
    k_sv = p.x_sm / p.i_rated
    sat_w = p.sat_width * p.i_rated
    sw = p.spool_stop_width * p.x_sm
    g = p.spool_stop_gain
    stop_damp = 2.0 * g**0.5 / p.wn_sv
    bl_w = max(0.1 * p.backlash, 1e-7)
    leak = vp.gpq * vp.clk * vp.xss
    th, ex = math.tanh, math.exp
    scale = np.outer(1.0 / sc, sc)

    def step(u, w):
        return 0.5 * (1.0 + th(u / w))

    def dstep(u, w):
        return 0.5 * (1.0 - th(u / w) ** 2) / w

    def dz_slope(u, b, w):  # d dead_zone / du
        return _sig((u - b) / w) + _sig((-u - b) / w)

    def jac(t, y, com, load, psr):
        i_f, xs, vs, x, v, xl = (y[k] * sc[k] for k in range(6))
        e = p.kp * (com - x)
        di_dx = -p.kp * (1.0 - _sig((e - p.i_rated) / sat_w) - _sig((-e - p.i_rated) / sat_w))
        contact = step(xs - p.x_sm, sw) + step(-xs - p.x_sm, sw)
        dcontact = dstep(xs - p.x_sm, sw) - dstep(-xs - p.x_sm, sw)
        dstop_dxs = g * dz_slope(xs, p.x_sm, sw) + stop_damp * vs * dcontact
        dstop_dvs = stop_damp * contact
        pf = max(psr, vp.pvap)
        q = p.area * v
        xst = xs - q * vp.gpq * vp.xss / pf
        den = max(abs(xs), vp.xss) + leak
        dden = (1.0 if xs > 0 else -1.0) if abs(xs) > vp.xss else 0.0
        dp_dxs = psr / den - xst * psr * dden / den**2
        dp_dv = -p.area * vp.gpq * vp.xss / pf * psr / den
        ev = ex(-((v / p.v_stribeck) ** 2))
        level = p.f_dynamic + (p.f_static - p.f_dynamic) * ev
        tv = th(v / p.v_eps)
        dlevel = (p.f_static - p.f_dynamic) * ev * (-2.0 * v / p.v_stribeck**2)
        dfric = dlevel * tv + level * (1.0 - tv * tv) / p.v_eps + p.c_visc
        hi, lo = x - p.x_max, p.x_min - x
        w = p.stop_width
        dsf_dx = p.k_stop * (_sig(hi / w) + _sig(lo / w)) + p.c_stop * v * (
            dstep(hi, w) - dstep(lo, w)
        )
        dsf_dv = p.c_stop * (step(hi, w) + step(lo, w))
        dzb = dz_slope(x - xl, p.backlash, bl_w) / p.tau_backlash
        m = p.mass
        J = np.zeros((6, 6))
        J[0, 0], J[0, 3] = -1.0 / p.tau_tm, di_dx / p.tau_tm
        J[1, 2] = 1.0
        J[2, 0], J[2, 1] = w2 * k_sv, -w2 * (1.0 + dstop_dxs)
        J[2, 2] = -w2 * dstop_dvs - two_zw
        J[3, 4] = 1.0
        J[4, 1], J[4, 3] = p.area * dp_dxs / m, -dsf_dx / m
        J[4, 4] = (p.area * dp_dv - dfric - dsf_dv) / m
        J[5, 3], J[5, 5] = dzb, -dzb
        return J * scale

    return jac


def check_same_jacobian(eha, jac, n=200, seed=2):
    """Max difference between ``jac`` and CasADi's AD Jacobian of the ODE, relative
    to each row's largest entry (random states over the envelope, off the kinks)."""
    import casadi as ca

    m = eha.dae()
    J = ca.Function("J", [m.x, m.u], [ca.jacobian(m.ode, m.x)])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        y = rng.uniform(-1.2, 1.2, 6)
        u = [rng.uniform(-0.04, 0.04), rng.uniform(-15e3, 15e3), rng.uniform(5e6, 25e6)]
        ref = np.asarray(J(y, u))
        got = jac(0.0, y, *u)
        row = np.abs(ref).max(axis=1, keepdims=True) + 1e-300
        worst = max(worst, float(np.max(np.abs(got - ref) / row)))
    return worst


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


def _segments(eha, scenario, grid):
    y0, _ = eha.initial_state(scenario.x0, *_inputs(scenario, 0.0)[1:])
    cuts = [0.0] + [s for s in sorted(scenario.switch_times) if 0 < s < grid[-1]] + [grid[-1]]
    return np.asarray(y0, dtype=float), list(itertools.pairwise(cuts))


def scipy_run(eha, scenario, grid, rtol, atol, kind="numpy", method="LSODA", jac=False):
    """x_J on ``grid`` from scipy, restarted at every switch time.

    ``method``: a ``solve_ivp`` method, or ``"odeint"`` (``scipy.integrate.odeint``,
    ODEPACK's LSODA called directly); ``jac``: pass the analytic Jacobian
    (``make_math_jacobian``) instead of letting the solver difference the rhs.
    """
    from scipy.integrate import odeint, solve_ivp

    rhs = make_numpy_rhs(eha, kind)
    J = make_math_jacobian(eha) if jac else None
    y, segs = _segments(eha, scenario, grid)
    xs_out = np.empty_like(grid)
    for a, b in segs:
        u = _inputs(scenario, 0.5 * (a + b))
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        if method == "odeint":
            ts = grid[sel]
            t = ts if ts[0] == a else np.concatenate([[a], ts])
            sol, info = odeint(
                rhs, y, t, args=u, Dfun=J, rtol=rtol, atol=atol, tfirst=True,
                mxstep=20000, full_output=True,
            )  # fmt: skip
            if info["message"] != "Integration successful.":
                raise RuntimeError(f"odeint failed: {info['message']}")
            xs_out[sel] = sol[-ts.size :, 3] * eha.x_scale()[3]
            y = sol[-1]
            continue
        kw = dict(jac=J) if J is not None else {}
        sol = solve_ivp(
            rhs, (a, b), y, method=method, t_eval=grid[sel], args=u, rtol=rtol, atol=atol, **kw
        )
        if not sol.success:
            raise RuntimeError(f"{method} failed: {sol.message}")
        xs_out[sel] = sol.y[3] * eha.x_scale()[3]
        y = sol.y[:, -1]
    return xs_out


def control_run(eha, scenario, grid, rtol, atol, method="LSODA", jac=True):
    """x_J on ``grid`` from python-control: ``input_output_response`` of an ``nlsys``
    with the ``math`` rhs, one call per segment of constant inputs (its input
    signal is interpolated linearly between samples, so a step inside one call
    would become a 1 ms ramp), ``solve_ivp`` method ``method`` (python-control's
    default is RK45; LSODA with the Jacobian is ~4x faster here) and, with
    ``jac``, the analytic Jacobian passed through ``solve_ivp_kwargs``."""
    import control as ct

    rhs = make_numpy_rhs(eha, "math")
    J = make_math_jacobian(eha) if jac else None
    sys = ct.nlsys(
        lambda t, x, u, params: rhs(t, x, u[0], u[1], u[2]),
        lambda t, x, u, params: x[3:4],
        states=6,
        inputs=3,
        outputs=1,
        name="eha_c5",
    )
    y, segs = _segments(eha, scenario, grid)
    xs_out = np.empty_like(grid)
    for a, b in segs:
        u = _inputs(scenario, 0.5 * (a + b))
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        ts = grid[sel]
        t = ts if ts[0] == a else np.concatenate([[a], ts])
        kw = dict(rtol=rtol, atol=atol)
        if J is not None:
            kw["jac"] = lambda tt, x, u=u: J(tt, x, *u)
        U = np.repeat(np.asarray(u, dtype=float)[:, None], t.size, axis=1)
        r = ct.input_output_response(
            sys, t, U, X0=y, solve_ivp_method=method, solve_ivp_kwargs=kw, return_x=True
        )
        if not r.success:
            raise RuntimeError(f"input_output_response ({method}) failed: {r.message}")
        X = np.asarray(r.states)
        xs_out[sel] = X[3, -ts.size :] * eha.x_scale()[3]
        y = X[:, -1]
    return xs_out


def _inputs(scenario, t):
    """(com, load, psr) at time t."""
    ins = scenario.inputs_at(t)
    return tuple(float(ins[n]) for n in ("com", "load", "psr"))
