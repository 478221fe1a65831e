"""HF four-way spool valve: physics, symmetry, envelope, solver agreement.

Reference values use the defaults (docs/hf.md): laps 0.1 mm, c = 6 um,
w_leak = pi * 5 mm, w = 3.62 mm, mu = 0.0125 Pa s, rho = 850 kg/m^3,
Cd = 0.61, delta = 0.2, P_R = 0.3 MPa; compact defaults x_SS = 0.1 mm,
G_PQ = 7.4e11 Pa s/m^3, C_Lk = 2e-13 m^3/s/Pa, P_SR = 20 MPa.
"""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import ehsvctl
from ehsvctl.valves import P_VAP, X_SM
from ehsvctl.valves.hf import HF, P_REF, Q_REF, HFParams, passage_flow

PSR = 20e6
XSS, GPQ, CLK = 1e-4, 7.4e11, 2e-13
G_Q = PSR / XSS / GPQ  # 0.27 m^2/s
RATED_Q = G_Q * X_SM  # 1.35e-4 m^3/s

env_x = st.floats(-X_SM, X_SM, allow_nan=False)
env_q = st.floats(-5 * RATED_Q, 5 * RATED_Q, allow_nan=False)
env_p = st.floats(P_VAP, 35e6, allow_nan=False)


@pytest.fixture(scope="module")
def hf():
    return ehsvctl.valve("HF")


# -- an independent scalar implementation of the documented equations ------------
def _sp(u, eps):
    return 0.5 * (u + math.sqrt(u * u + eps * eps))


def _coeffs(p, u):
    """(R_lam, R_turb) of docs/hf.md eq. (1)-(3), written again from the text."""
    eps = p.eps_c * p.c
    so, sl = _sp(u, eps), _sp(-u, eps)
    area = math.hypot(p.w * so, p.w_leak * p.c)
    dh = 2.0 * math.hypot(so, p.c)
    k_ch = 12.0 * p.mu / (p.w_leak * p.c**3)
    return k_ch * sl + p.mu / (2 * p.delta**2 * dh * area), p.rho / (2 * p.cd**2 * area**2)


def _q(dp, rl, rt):
    """Root of rl Q + rt Q|Q| = dp, by the quadratic formula for sign(Q) = sign(dp)."""
    s = 1.0 if dp >= 0 else -1.0
    return s * (-rl + math.sqrt(rl * rl + 4 * rt * abs(dp))) / (2 * rt)


def _port_brentq(p, u_in, u_out, q_out, psr):
    ps, pr = p.pr + psr, p.pr
    a, b = _coeffs(p, u_in), _coeffs(p, u_out)

    def cont(P):  # inflow from S minus outflow to R and to the jack: decreasing in P
        return _q(ps - P, *a) - _q(P - pr, *b) - q_out

    return brentq(cont, pr - 1e12, ps + 1e12, xtol=1e-7, rtol=1e-15, maxiter=500)


def _floor(p, P):
    u = (P - p.pvap) / p.p_eps
    return p.pvap + p.p_eps * (u + math.log1p(math.exp(-u)) if u > 0 else math.log1p(math.exp(u)))


def _p12_brentq(p, xs, q, psr):
    p1 = _port_brentq(p, xs - p.lap_s, -xs - p.lap_r, q, psr)
    p2 = _port_brentq(p, -xs - p.lap_s, xs - p.lap_r, -q, psr)
    return _floor(p, p1) - _floor(p, p2)


# -- contract -------------------------------------------------------------------------
def test_registry_and_flags(hf):
    assert isinstance(hf, HF) and hf.name == "HF"
    assert hf.explicit is False and hf.has_flow_form is True and hf.n_alg == 2
    assert isinstance(hf.params, HFParams)
    assert hf.function.name() == "p12_HF"


@pytest.mark.parametrize(
    "bad,match",
    [
        (dict(c=0.0), "c=0"),
        (dict(lap_s=6e-4), "lap_s"),
        (dict(lap_r=X_SM), "lap_r"),
        (dict(pr=1e3), "pr"),
        (dict(cd=1.5), "cd"),
        (dict(mu=-1.0), "mu"),
        (dict(foo=1.0), "unknown parameter"),
    ],
)
def test_bad_parameters_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        ehsvctl.valve("HF", **bad)


def test_bad_inputs_raise(hf):
    with pytest.raises(ValueError, match="P_SR"):
        hf.p12(0.0, 0.0, -1.0)
    with pytest.raises(ValueError, match="x_S"):
        hf.p12(np.nan, 0.0, PSR)
    with pytest.raises(ValueError, match="MX"):
        hf.expr(ca.SX.sym("x"), 0.0, PSR)


# -- physics by hand ------------------------------------------------------------------
def test_laminar_limit_blocked_port_by_hand():
    """mu = 1 Pa s: turbulence negligible, each overlapped passage is the channel
    12 mu L / (w_leak c^3) plus the orifice laminar term mu / (4 delta^2 w_leak c^2),
    i.e. an extra length dL = c / (48 delta^2) = 3.125 um.  Two laminar resistors in
    series: P12 = P_SR (L_b - L_a) / (L_a + L_b), Q_S = P_SR / R(L0 + dL) at null."""
    v = ehsvctl.valve("HF", mu=1.0)
    p = v.params
    eps, dl = p.eps_c * p.c, p.c / (48 * p.delta**2)
    x = 3e-5
    la, lb = _sp(p.lap_s - x, eps) + dl, _sp(p.lap_r + x, eps) + dl
    assert v.p12(x, 0.0, PSR) == pytest.approx(PSR * (lb - la) / (la + lb), rel=1e-4)
    k = 12 * p.mu / (p.w_leak * p.c**3)
    assert v.supply_flow(0.0, 0.0, PSR) == pytest.approx(
        PSR / (k * (_sp(p.lap_s, eps) + dl)), rel=1e-4
    )


def test_no_load_flow_at_rated_opening_by_hand(hf):
    """Two open orifices in series, P_SR/2 each: Q = Cd w (x_SM - lap) sqrt(P_SR / rho),
    = G_Q x_SM by the choice of w.  Neglected here: the laminar terms and the leakage of
    the two closed passages (~1 %), hence rel=1.5e-2."""
    p = hf.params
    hand = p.cd * p.w * (X_SM - p.lap_s) * math.sqrt(PSR / p.rho)
    q = float(hf.flow(X_SM, 0.0, PSR))
    assert q == pytest.approx(hand, rel=1.5e-2)
    assert q == pytest.approx(RATED_Q, rel=1e-2)


def test_consistency_with_compact_defaults(hf):
    """Null pressure gain ~ P_SR/x_SS, saturation near x_SS, null leakage ~ C_Lk P_SR."""
    jac = np.asarray(hf.jacobian_function(0.0, 0.0, PSR)).ravel()
    assert 0.85 * PSR / XSS < jac[0] < 1.05 * PSR / XSS
    assert hf.p12(XSS, 0.0, PSR) > 0.85 * PSR
    assert hf.p12(2 * XSS, 0.0, PSR) > 0.99 * PSR
    assert hf.p12(X_SM, 0.0, PSR) <= PSR
    assert hf.supply_flow(0.0, 0.0, PSR) == pytest.approx(CLK * PSR, rel=0.1)


def test_overlap_flow_deadband(hf):
    """Known difference from the compact laws: inside the overlap the no-load flow is
    leakage only.  Laminar limit (mu = 1 Pa s) by hand: at P12 = 0 the symmetric valve
    has P1 = P2 = P_R + P_SR/2, so Q_J = (P_SR / 2k) [1/L_a - 1/L_b] with the passage
    lengths of test_laminar_limit_blocked_port_by_hand."""
    v = ehsvctl.valve("HF", mu=1.0)
    p = v.params
    eps, dl = p.eps_c * p.c, p.c / (48 * p.delta**2)
    k = 12 * p.mu / (p.w_leak * p.c**3)
    x = 0.5 * XSS
    la, lb = _sp(p.lap_s - x, eps) + dl, _sp(p.lap_r + x, eps) + dl
    assert float(v.flow(x, 0.0, PSR)) == pytest.approx(PSR / (2 * k) * (1 / la - 1 / lb), rel=1e-3)
    # default fluid: a leaky deadband, well below the compact laws' G_Q x_S
    assert 0 < float(hf.flow(x, 0.0, PSR)) < 0.2 * G_Q * x
    assert float(hf.flow(3 * XSS, 0.0, PSR)) > 0.5 * G_Q * 3 * XSS


def test_quadratic_damping_at_large_opening(hf):
    """Seed 7: HF damping is quadratic (turbulent): P_SR - P12 grows ~4x when Q_J
    doubles at full opening, where a linear law gives 2x."""
    q_nl = float(hf.flow(X_SM, 0.0, PSR))
    d1 = hf.p12(X_SM, 0.0, PSR) - hf.p12(X_SM, 0.2 * q_nl, PSR)
    d2 = hf.p12(X_SM, 0.0, PSR) - hf.p12(X_SM, 0.4 * q_nl, PSR)
    assert 3.6 < d2 / d1 < 4.1


@pytest.mark.parametrize("mult", [1.0, 5.0])
def test_water_hammer_exceeds_supply(hf, mult):
    """Flow forced through the closed valve: |P12| >> P_SR, opposing the flow."""
    for psr in (2e6, PSR, 35e6):
        assert hf.p12(0.0, mult * RATED_Q, psr) < -psr
        assert hf.p12(0.0, -mult * RATED_Q, psr) > psr
    assert abs(hf.p12(0.0, 5 * RATED_Q, PSR)) > 1e9  # incompressible closed valve


def test_cavitation_floor(hf):
    """A starved port sits at P_vap, not below (smooth floor, scale p_eps)."""
    p1, p2 = hf.port_pressures(0.0, 2 * RATED_Q, PSR)
    assert hf.params.pvap <= p1 < hf.params.pvap + hf.params.p_eps
    assert p2 > PSR
    z = hf.alg_guess(0.0, 2 * RATED_Q, PSR)
    assert z[0] * P_REF < 0  # the unconstrained root lies below vacuum


# -- symmetry and monotonicity -----------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(x=env_x, q=env_q, p=env_p, ls=st.floats(-2e-5, 2e-4), lr=st.floats(-2e-5, 2e-4))
def test_odd_symmetry(x, q, p, ls, lr):
    v = ehsvctl.valve("HF", lap_s=ls, lap_r=lr)
    a, b = v.p12(x, q, p), v.p12(-x, -q, p)
    assert b == pytest.approx(-a, rel=1e-12, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(x=env_x, p=env_p)
def test_non_increasing_in_flow(hf, x, p):
    q = np.linspace(-5 * RATED_Q, 5 * RATED_Q, 201)
    p12 = hf.p12(x, q, p)
    assert np.all(np.diff(p12) <= 1e-12 * np.max(np.abs(p12)))


@settings(max_examples=60, deadline=None)
@given(p=env_p, ls=st.floats(-2e-5, 2e-4))
def test_non_decreasing_in_spool_at_zero_flow(p, ls):
    v = ehsvctl.valve("HF", lap_s=ls)
    p12 = v.p12(np.linspace(-X_SM, X_SM, 401), 0.0, p)
    assert np.all(np.diff(p12) >= -1e-12 * p)
    assert np.all(np.abs(p12) <= p * (1 + 1e-12))  # no flow: never beyond the supply


# -- envelope: finite values and Jacobians ------------------------------------------------
@settings(max_examples=120, deadline=None)
@given(x=env_x, q=env_q, p=env_p)
def test_finite_values_and_jacobians(hf, x, q, p):
    assert np.isfinite(hf.p12(x, q, p))
    jac = np.asarray(hf.jacobian_function(x, q, p))
    assert np.all(np.isfinite(jac))
    assert jac[0, 1] < 0  # dP12/dQ_J < 0 everywhere (unique inverse law)


@pytest.mark.parametrize("x", [0.0, XSS, -X_SM, X_SM])
@pytest.mark.parametrize("q", [0.0, -5 * RATED_Q, 5 * RATED_Q])
@pytest.mark.parametrize("p", [P_VAP, PSR, 35e6])
def test_envelope_corners_finite(hf, x, q, p):
    jac = np.asarray(hf.jacobian_function(x, q, p))
    assert np.all(np.isfinite(jac)) and np.isfinite(float(hf.function(x, q, p)))
    z, prm = ca.SX.sym("z", 2), ca.SX.sym("u", 3)
    r = hf.alg_residual(z, prm[0], prm[1], prm[2])
    jr = ca.Function("jr", [z, prm], [ca.jacobian(r, ca.vertcat(z, prm))])
    assert np.all(np.isfinite(np.asarray(jr(hf.alg_guess(x, q, p), [x, q, p]))))


# -- solver agreement ------------------------------------------------------------------------
def _grid(n=3000, seed=3):
    rng = np.random.default_rng(seed)
    xs = rng.uniform(-X_SM, X_SM, n)
    q = rng.uniform(-5 * RATED_Q, 5 * RATED_Q, n)
    p = np.exp(rng.uniform(np.log(P_VAP), np.log(35e6), n))
    xs[:20], q[20:40] = 0.0, 0.0
    return xs, q, p


def test_numpy_and_casadi_agree(hf):
    xs, q, p = _grid()
    a = hf.p12(xs, q, p)
    b = np.asarray(hf.function.map(xs.size)(xs[None], q[None], p[None])).ravel()
    assert np.all(np.isfinite(b))
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * PSR)
    # law() routes symbolic inputs to the rootfinder, numbers to the closed form
    x = ca.MX.sym("x")
    e = ca.Function("e", [x], [hf.law(x, q[5], p[5])])
    assert float(e(xs[5])) == pytest.approx(hf.law(xs[5], q[5], p[5]), rel=1e-12)


@pytest.mark.parametrize("ls,lr", [(1e-4, 1e-4), (1.5e-4, 0.5e-4), (-1e-5, 2e-5)])
def test_agrees_with_independent_brentq(ls, lr):
    v = ehsvctl.valve("HF", lap_s=ls, lap_r=lr)
    xs, q, p = _grid(60, seed=7)
    pts = list(zip(xs, q, p, strict=True)) + [
        (0.0, 5 * RATED_Q, PSR),
        (0.0, 0.0, P_VAP),
        (X_SM, -5 * RATED_Q, 35e6),
        (2e-5, RATED_Q, 1e5),
    ]
    for x, qq, pp in pts:
        ref = _p12_brentq(v.params, x, qq, pp)
        assert v.p12(x, qq, pp) == pytest.approx(ref, rel=1e-9, abs=1e-6)


def test_algebraic_form_consistent(hf):
    xs, q, p = _grid(400, seed=11)
    z = hf.alg_guess(xs, q, p)
    r = np.asarray(hf.alg_residual(z, xs, q, p))
    # the closed form is a root to within a few ulps of the largest absolute pressure
    big = np.maximum(np.abs(z), (hf.params.pr + p) / P_REF)
    ulps = np.asarray(hf.alg_residual(z + 8 * np.spacing(big), xs, q, p)) - r
    s1, r1, s2, r2 = hf._passages(xs)
    pr, ps = hf.params.pr, hf.params.pr + p
    gross = np.abs(q) + sum(
        np.abs(passage_flow(dp, *rr))
        for dp, rr in [
            (ps - P_REF * z[0], s1),
            (P_REF * z[0] - pr, r1),
            (ps - P_REF * z[1], s2),
            (P_REF * z[1] - pr, r2),
        ]
    )
    assert np.all(np.abs(r) <= np.abs(ulps) + 1e-12 * gross / Q_REF)
    assert np.max(np.abs(r)) < 1e-9
    np.testing.assert_allclose(hf.p12_from_alg(z, p), hf.p12(xs, q, p), rtol=1e-14)
    # Newton from the guess (the DAE's path) lands on the same root
    zs = np.asarray(hf.solve_alg(xs[7], q[7], p[7])).ravel()
    np.testing.assert_allclose(zs, z[:, 7], rtol=1e-12, atol=1e-15)


def test_chamber_flows_balance_at_solution(hf):
    """Non-cavitating points: valve delivers Q_J into port 1 and takes it from port 2."""
    for x, q in [(2e-4, 1e-5), (-3e-4, -2e-5), (X_SM, 0.5 * RATED_Q), (0.0, 0.0), (5e-5, 1e-6)]:
        p1, p2 = hf.port_pressures(x, q, PSR)
        q1, q2 = hf.chamber_flows(p1, p2, x, PSR)
        assert q1 == pytest.approx(q, rel=1e-6, abs=1e-12)
        assert q2 == pytest.approx(q, rel=1e-6, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(x=env_x, q=env_q, p=env_p)
def test_flow_inverts_p12(hf, x, q, p):
    p12 = hf.p12(x, q, p)
    back = float(hf.flow(x, p12, p))
    # P12 -> Q_J is ill-conditioned where dP12/dQ_J is small: compare in P12
    assert hf.p12(x, back, p) == pytest.approx(p12, rel=1e-9, abs=1e-6 * p)
    assert back == pytest.approx(q, rel=1e-6, abs=1e-9 * RATED_Q)


def test_underlap_leaks_more_by_hand():
    """Open centre (laps -0.1 mm): at null four equal, turbulent orifices of area
    A = sqrt((w U)^2 + (w_leak c)^2) in two series pairs, P_SR/2 across each:
    Q_S = 2 Cd A sqrt(P_SR / rho) (laminar terms neglected: Re ~ 1e3, rel 1e-2).
    Far above the overlapped valve's C_Lk P_SR."""
    v = ehsvctl.valve("HF", lap_s=-1e-4, lap_r=-1e-4)
    p = v.params
    area = math.hypot(p.w * 1e-4, p.w_leak * p.c)
    under = float(v.supply_flow(0.0, 0.0, PSR))
    assert under == pytest.approx(2 * p.cd * area * math.sqrt(PSR / p.rho), rel=1e-2)
    assert under > 10 * ehsvctl.valve("HF").supply_flow(0.0, 0.0, PSR)


@settings(max_examples=60, deadline=None)
@given(x=env_x, q=env_q, p=env_p, z=st.tuples(st.floats(-100, 100), st.floats(-100, 100)))
def test_alg_residual_is_index_one(hf, x, q, p, z):
    """For IDAS: each continuity residual strictly decreases in its own port pressure
    and ignores the other one, at any z (not only at the root), so d res/dz is a
    nonsingular diagonal."""
    zz, prm = ca.SX.sym("z", 2), ca.SX.sym("u", 3)
    jz = ca.Function(
        "jz", [zz, prm], [ca.jacobian(hf.alg_residual(zz, prm[0], prm[1], prm[2]), zz)]
    )
    j = np.asarray(jz(list(z), [x, q, p]))
    assert j[0, 0] < 0 and j[1, 1] < 0
    assert j[0, 1] == 0 and j[1, 0] == 0


def test_flow_symbolic_matches_numeric(hf):
    x, p12 = ca.MX.sym("x"), ca.MX.sym("p12")
    f = ca.Function("f", [x, p12], [hf.flow(x, p12, PSR)])
    for xv, pv in [(2e-4, 5e6), (-4e-4, -1e7), (0.0, 3e7)]:
        assert float(f(xv, pv)) == pytest.approx(float(hf.flow(xv, pv, PSR)), rel=1e-12)
        assert hf.p12(xv, float(f(xv, pv)), PSR) == pytest.approx(pv, rel=1e-9)
