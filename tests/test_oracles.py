"""Independent oracles: references written from the documented equations, not
from the package's functions (issue 30, item 3).

* The EHA trajectory (C5 and HF) against scipy's Radau on a right-hand side
  written here from the equation table of ``docs/eha.md`` ("Components and
  equations" and "Regularisation"), the C5 law from the seed's equations 3-4
  (``docs/valves.md``) and HF from the passage law, port continuity and
  cavitation floor of ``docs/hf.md`` (equations 1-6), its ports solved here by
  bracketing (each continuity equation is strictly decreasing in its own port
  pressure).  Only parameter *values* and the scenario's inputs are read from
  the package.
* The tuned loop design (``tune_gain()``, compressible plant with pressure
  feedback): its nonlinear steps simulated here through the public ``EHA``
  API and their decay measured on the trajectory with this file's own
  envelope fit, and a sine dwell of the nonlinear model fitted here by least
  squares against the EHA's own linearisation.  These replace reading the
  tuner's verification record (``tests/test_loop_design.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import ehsvctl
from ehsvctl import EHA, EHAParams, seed_scenario

P = EHAParams()


# -- smooth primitives (docs/eha.md, "Regularisation") ------------------------------------
def sp(u, w):
    """softplus: w log(1 + exp(u / w)), the textbook definition (overflow-free form)."""
    return w * np.logaddexp(0.0, u / w)


def sat(u, lim, w):
    return u - sp(u - lim, w) + sp(-u - lim, w)


def dz(u, b, w):
    return sp(u - b, w) - sp(-u - b, w)


def H(u, w):
    return 0.5 * (1.0 + math.tanh(u / w))


# -- valve laws ------------------------------------------------------------------------------
def c5_p12(xs, q, psr, vp):
    """Seed eqs 3-4: x_St = x_S - Q G_PQ x_SS / max(P_SR, P_vap);
    P12 = x_St P_SR / (max(|x_S|, x_SS) + G_PQ C_Lk x_SS)."""
    xst = xs - q * vp.gpq * vp.xss / max(psr, vp.pvap)
    return xst * psr / (max(abs(xs), vp.xss) + vp.gpq * vp.clk * vp.xss)


def _passage(u, hp):
    """(R_lam, R_turb) of a passage of signed opening u (docs/hf.md eqs 2-3)."""
    eps = hp.eps_c * hp.c
    open_, lap = 0.5 * (u + math.hypot(u, eps)), 0.5 * (-u + math.hypot(u, eps))
    area = math.hypot(hp.w * open_, hp.w_leak * hp.c)
    dh = 2.0 * math.hypot(open_, hp.c)
    r_lam = 12.0 * hp.mu * lap / (hp.w_leak * hp.c**3) + hp.mu / (2 * hp.delta**2 * dh * area)
    r_turb = hp.rho / (2.0 * hp.cd**2 * area**2)
    return r_lam, r_turb


def _flow(dp, r):
    """Q(dP) = 2 dP / (R_lam + sqrt(R_lam^2 + 4 R_turb |dP|)) (docs/hf.md eq 4)."""
    r_lam, r_turb = r
    return 2.0 * dp / (r_lam + math.sqrt(r_lam * r_lam + 4.0 * r_turb * abs(dp)))


def _root(f, lo, hi):
    """Root of a decreasing f: widen [lo, hi] until it brackets, then Brent."""
    span = hi - lo
    while f(lo) < 0.0:
        lo -= span
        span *= 2.0
    while f(hi) > 0.0:
        hi += span
        span *= 2.0
    return brentq(f, lo, hi, xtol=1e-9, rtol=4 * np.finfo(float).eps, maxiter=500)


def hf_p12(xs, q, psr, hp):
    """docs/hf.md: port continuity (5) solved per port, floored at P_vap (6)."""
    ps, pr = hp.pr + psr, hp.pr
    s1, r1 = _passage(xs - hp.lap_s, hp), _passage(-xs - hp.lap_r, hp)
    s2, r2 = _passage(-xs - hp.lap_s, hp), _passage(xs - hp.lap_r, hp)
    p1 = _root(lambda p: _flow(ps - p, s1) - _flow(p - pr, r1) - q, pr, ps)
    p2 = _root(lambda p: _flow(ps - p, s2) - _flow(p - pr, r2) + q, pr, ps)

    def floor(p):  # P_vap + p_eps ln(1 + exp((P - P_vap) / p_eps))
        return hp.pvap + sp(p - hp.pvap, hp.p_eps)

    return floor(p1) - floor(p2)


# -- the actuator (docs/eha.md, "Components and equations") --------------------------------
def eha_rhs(p12_of):
    """States (i_f, x_S, v_S, x_J, v, x_load); P12 = p12_of(x_S, Q_J, P_SR)."""
    k_sv = P.x_sm / P.i_rated
    w_s = P.spool_stop_width * P.x_sm
    g = P.spool_stop_gain

    def rhs(t, s, com, load, psr):
        i_f, xs, vs, x, v, y = s
        i = sat(P.kp * (com - x), P.i_rated, P.sat_width * P.i_rated)
        d_if = (P.tm_gain * i + P.i_null - i_f) / P.tau_tm
        contact = H(xs - P.x_sm, w_s) + H(-xs - P.x_sm, w_s)
        stop = g * dz(xs, P.x_sm, w_s) + 2.0 * math.sqrt(g) * vs / P.wn_sv * contact
        d_vs = P.wn_sv**2 * (k_sv * i_f - xs - stop) - 2.0 * P.zeta_sv * P.wn_sv * vs
        p12 = p12_of(xs, P.area * v, psr)
        level = P.f_dynamic + (P.f_static - P.f_dynamic) * math.exp(-((v / P.v_stribeck) ** 2))
        f_f = level * math.tanh(v / P.v_eps) + P.c_visc * v
        w = P.stop_width
        hi, lo = x - P.x_max, P.x_min - x
        f_es = P.k_stop * (sp(hi, w) - sp(lo, w)) + P.c_stop * v * (H(hi, w) + H(lo, w))
        d_v = (P.area * p12 - load - f_f - f_es) / P.mass
        d_y = dz(x - y, P.backlash, 0.1 * P.backlash) / P.tau_backlash
        return [d_if, vs, d_vs, v, d_v, d_y]

    return rhs


def _reference(p12_of, sc, t_end, dt=1e-3):
    """Radau, restarted at every switch time (piecewise-constant inputs), sampled
    every dt; a sample at a switch time is the right limit.  Returns t and the
    states on that grid."""
    rhs = eha_rhs(p12_of)
    cuts = [0.0, *(s for s in sc.switch_times if 0.0 < s < t_end), t_end]
    s = np.zeros(6)  # at rest at x0 = 0, valve at null
    ts, ys = [], []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        u = sc.inputs_at(0.5 * (a + b))
        grid = np.linspace(a, b, int(round((b - a) / dt)) + 1)
        sol = solve_ivp(
            rhs, (a, b), s, method="Radau", t_eval=grid, rtol=1e-9,
            atol=[1e-14, 1e-12, 1e-10, 1e-12, 1e-11, 1e-12],
            args=(float(u["com"]), float(u["load"]), float(u["psr"])),
        )  # fmt: skip
        assert sol.status == 0, sol.message
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        s = sol.y[:, -1]
    return np.concatenate([*ts, [t_end]]), np.concatenate([*ys, s[:, None]], axis=1)


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_eha_trajectory_matches_the_documented_equations(valve):
    """The seed scenario's first 0.3 s (the 20 mm step at full current, the
    load step at 0.2 s): jack position, speed, spool, current and P12 of the
    CasADi/SUNDIALS model against the hand-written equations integrated by
    Radau at rtol 1e-9."""
    law = ehsvctl.valve(valve)
    vp = law.params
    p12_of = (lambda xs, q, psr: c5_p12(xs, q, psr, vp)) if valve == "C5" else (
        lambda xs, q, psr: hf_p12(xs, q, psr, vp)
    )  # fmt: skip
    # ends before the 0.3 s step: a sample at t_end on a switch time reports the
    # new command beside the old current (a right limit half taken)
    sc, t_end = seed_scenario(), 0.299
    t, y = _reference(p12_of, sc, t_end)
    res = EHA(valve).simulate(sc, t_end=t_end, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(res.t, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["x"], y[3], rtol=0, atol=1e-8)  # of a 20 mm step
    np.testing.assert_allclose(res["v"], y[4], rtol=0, atol=1e-6)  # of ~0.2 m/s
    np.testing.assert_allclose(res["xs"], y[1], rtol=0, atol=1e-9)  # of 0.5 mm
    i = sat(P.kp * (res["com"] - y[3]), P.i_rated, P.sat_width * P.i_rated)
    np.testing.assert_allclose(res["i"], i, rtol=0, atol=1e-8)  # of 10 mA
    p12 = np.array(
        [p12_of(a, P.area * b, c) for a, b, c in zip(y[1], y[4], res["psr"], strict=True)]
    )
    np.testing.assert_allclose(res["p12"], p12, rtol=0, atol=2e3)  # Pa, of ~1e7
    # the run exercises what it checks: full current, the spool near its stop,
    # the jack moving, then loaded
    assert np.max(np.abs(res["i"])) > 0.99 * P.i_rated
    assert np.max(np.abs(res["xs"])) > 0.99 * P.x_sm
    assert np.max(res["v"]) > 0.1 and np.max(np.abs(res["load"])) > 0


def test_the_hand_written_laws_are_the_documented_values():
    """The reference's valve laws at hand-checkable points: C5 inside x_SS is
    model A, at zero flow far open P12 = P_SR x_S / (x_S + k x_SS); HF's null is
    balanced, its blocked ports beyond the overlap reach P_SR, a flow forced into
    the closed valve is a water hammer past P_SR."""
    vp = ehsvctl.valve("C5").params
    k = vp.gpq * vp.clk
    gp = 20e6 / vp.xss
    assert c5_p12(0.5 * vp.xss, 0.0, 20e6, vp) == pytest.approx(gp * 0.5 * vp.xss / (1 + k))
    assert c5_p12(5 * vp.xss, 0.0, 20e6, vp) == pytest.approx(20e6 * 5 / (5 + k))
    hp = ehsvctl.valve("HF").params
    assert hf_p12(0.0, 0.0, 20e6, hp) == pytest.approx(0.0, abs=1e-6)
    # beyond the overlap the blocked ports reach the supply
    assert hf_p12(hp.xsm, 0.0, 20e6, hp) == pytest.approx(20e6, rel=1e-3)
    # a flow forced into a closed valve: water hammer beyond P_SR, the sign of -Q
    assert hf_p12(0.0, -1e-5, 20e6, hp) > 20e6


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_valve_laws_match_the_documented_equations_over_the_envelope(valve):
    """The package's P12 (C5; HF's closed form) against this file's laws at 400
    random points of the envelope: spool +-x_SM, flows to +-1.5 rated, P_SR
    from 1 kPa (below P_vap) to 30 MPa."""
    law = ehsvctl.valve(valve)
    vp = law.params
    ref = c5_p12 if valve == "C5" else hf_p12
    rng = np.random.default_rng(30)
    n = 400
    xs = rng.uniform(-5e-4, 5e-4, n)
    q = rng.uniform(-2e-4, 2e-4, n)
    psr = np.exp(rng.uniform(np.log(1e3), np.log(30e6), n))
    got = law.p12(xs, q, psr)
    want = np.array([ref(a, b, c, vp) for a, b, c in zip(xs, q, psr, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-3)


# -- the tuned loop design, checked on trajectories simulated here --------------------------
OLD_RIGID_GAIN = 7.264  # A/m: the first version's default tune (P only, rigid oil)


@pytest.fixture(scope="module")
def design(default_tune):
    """The default ``tune`` design (compressible plant, P + pressure feedback;
    tests/conftest.py): its parameters, on the compressible actuator.  Its own
    verification record is not read here: these tests do their own."""
    res = default_tune
    assert res.plant == "compressible" and res.controller["k_pf"] > 0
    return res.params.replace(compressible=True)


def _step(params, model, height, t_end, t_step=0.01, dt=5e-4):
    from ehsvctl import Scenario

    sc = Scenario(
        com=((0.0, 0.0), (t_step, height)), load=((0.0, 0.0),), psr=((0.0, 20e6),),
        t_end=t_end, x0=0.0,
    )  # fmt: skip
    r = EHA(model, params=params).simulate(sc, dt=dt)
    after = r.t >= t_step
    return r.t[after], np.asarray(r["x"])[after]


def _envelope(t, x, height):
    """The oscillation of x about its final value, read off the trajectory: the
    extrema of the error (where its slope changes sign) above 0.2 % of the step,
    the slope of log|extremum| against time (< 0: it decays), and the
    peak-to-peak of x over the last fifth of the window about its straight-line
    trend (what still oscillates, not what creeps: HF's leaky overlap creeps)."""
    e = x - x[-1]
    de = np.diff(e)
    k = np.nonzero(de[:-1] * de[1:] < 0)[0] + 1
    k = k[np.abs(e[k]) > 2e-3 * abs(height)]
    slope = np.polyfit(t[k], np.log(np.abs(e[k])), 1)[0] if k.size >= 3 else -np.inf
    tail = t >= t[0] + 0.8 * (t[-1] - t[0])
    tt, xt = t[tail], x[tail]
    ptp = float(np.ptp(xt - np.polyval(np.polyfit(tt, xt, 1), tt)))
    return slope, ptp, k.size


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_tuned_design_steps_settle_on_the_compressible_actuator(design, model):
    """Replaces reading the tuner's own verification record for its steps: a
    0.2 mm and a 10 mm command step of the compressible EHA carrying the tuned
    kp, k_pf, w_pf, simulated here; any oscillation's extrema shrink, what is
    left of it over the last fifth of the window is within 2 % of the step, and
    the jack is within 10 % of the command (measured: C5 within 0.6 %; HF 4.8 %
    after the 0.2 mm step, its leaky overlap still creeping)."""
    for height, t_end in ((2e-4, 0.6), (1e-2, 0.8)):
        t, x = _step(design, model, height, t_end)
        slope, tail, n = _envelope(t, x, height)
        assert slope < 0, (model, height, slope, n)
        assert tail <= 0.02 * height, (model, height, tail)
        assert abs(x[-1] - height) < 0.1 * height, (model, height, x[-1])


def test_the_step_check_catches_the_old_rigid_gain():
    """The same check on what it must refuse: 7.264 A/m, P only, tuned on rigid
    oil, on the compressible C5 grows an oscillation after a 0.1 mm step, into a
    limit cycle (the current saturates; the entrained air softens the low-pressure
    chamber) some 16 times the step: its tail fails the 2 % bound 80-fold."""
    params = EHAParams(kp=OLD_RIGID_GAIN, compressible=True)
    t, x = _step(params, "C5", 1e-4, 0.4)
    slope, tail, n = _envelope(t, x, 1e-4)
    assert n >= 3 and tail > 10 * 1e-4
    e = np.abs(x - 1e-4)  # the envelope grows: its peaks, 10-50 ms and 110-190 ms on
    assert e[(t >= 0.12) & (t < 0.2)].max() > 3 * e[(t >= 0.02) & (t < 0.06)].max()


def _dwell(eha, x_op, a, w, settle, periods=4, per=64):
    """Steady sine response of x to com = x_op + a sin(w t), fitted here by least
    squares over the last ``periods`` periods (sin, cos, offset, drift): the
    complex amplitude ratio X / a."""
    from ehsvctl import Scenario

    T = 2 * np.pi / w
    t_end = settle + periods * T
    n = int(np.ceil(t_end / T * per))
    t = np.linspace(0.0, t_end, n + 1)
    sc = Scenario.from_series(t, x_op + a * np.sin(w * t), 0.0, 20e6, x0=x_op)
    r = eha.simulate(sc, dt=T / per, rtol=1e-9, atol=1e-11)
    keep = r.t >= t_end - periods * T - 1e-12
    tt, xx = r.t[keep], np.asarray(r["x"])[keep] - x_op
    basis = np.column_stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt), tt - tt[0]])
    (s, c, _, _), *_ = np.linalg.lstsq(basis, xx, rcond=None)
    return complex(s, c) / a


def _visible_poles(G, tol=1e-6):
    """Poles of the modes com reaches and x sees (the play's load side, which x
    never sees, dropped): eigenvalues whose unit right eigenvector shows in C and
    whose left one is driven by B, relative to the best seen and driven mode
    (the states are in SI units: m beside Pa)."""
    from scipy.linalg import eig

    lam, left, right = eig(G.A, left=True, right=True)
    seen = np.abs(G.C @ right).ravel()
    driven = np.abs(left.conj().T @ G.B).ravel()
    return lam[(seen > tol * seen.max()) & (driven > tol * driven.max())]


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_tuned_design_sine_dwell_matches_its_linearisation(design, model):
    """Replaces reading the tuner's sine-dwell record: 10 um dwells of the
    nonlinear compressible EHA with the tuned controller (dry friction removed:
    its regularised stick would set so small a dwell, docs/linearisation.md),
    simulated and fitted here, against the EHA's AD linearisation com -> x at the
    hold point, at 0.2, 1 and 3 times the closed-loop bandwidth (python-control's)
    and at the hydraulic pole pair (damping below 0.7): within 1 dB and 5 deg.  A
    controller without the pressure feedback differs from it by more than that."""
    import control as ct

    from ehsvctl.linear import linearize, trim

    p = design.replace(f_static=0.0, f_dynamic=0.0)
    eha = EHA(model, params=p)
    op = trim(eha, com=p.x_mid, load=0.0, psr=20e6)
    sys = linearize(eha, op, warn=False)
    G = sys[sys.output_labels.index("x"), sys.input_labels.index("com")]
    poles = _visible_poles(ct.ss(G))
    bw = float(ct.bandwidth(G))
    osc = [q for q in poles if q.imag > 0 and -q.real / abs(q) < 0.7]
    omega = [0.2 * bw, bw, 3.0 * bw]
    if osc:
        omega.append(abs(max(osc, key=lambda q: q.imag)))
    # a transient e^-8 down; a slower mode's rest, near constant over the fit
    # window, is taken by the fit's offset and drift terms
    settle = float(np.clip(8.0 / min(-q.real for q in poles), 0.05, 2.0))
    for w in omega:
        ratio = _dwell(eha, p.x_mid, 1e-5, w, settle) / complex(G(1j * w))
        db, deg = 20 * np.log10(abs(ratio)), np.degrees(np.angle(ratio))
        assert abs(db) <= 1.0 and abs(deg) <= 5.0, (model, w, db, deg)
    # the tolerance tells designs apart: P only, same kp, is another response
    eha0 = EHA(model, params=p.replace(k_pf=0.0))
    sys0 = linearize(eha0, trim(eha0, com=p.x_mid, load=0.0, psr=20e6), warn=False)
    G0 = sys0[sys0.output_labels.index("x"), sys0.input_labels.index("com")]
    far = [abs(20 * np.log10(abs(complex(G0(1j * w)) / complex(G(1j * w))))) for w in omega]
    assert max(far) > 1.0, far
