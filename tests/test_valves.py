"""The six compact valve laws against the seed's equations.

Hand values use the seed's section-6 valve: x_SS = 0.1 mm, G_PQ = 7.4e11 Pa s/m^3,
C_Lk = 2e-13 m^3/s/Pa, so G_PQ C_Lk = 0.148, and P_SR = 20 MPa, G_P = 2e11 Pa/m.
Q = 1 L/min = 1.6667e-5 m^3/s, so Q G_PQ = 1.23333e7 Pa.
"""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ehsvctl
from ehsvctl.valves import P_VAP, X_SM

COMPACT = ("linear", "A", "C1", "C2", "C3", "C5", "C5LQ")
LPM = 1.0 / 60000.0
PSR = 20e6
A_LK = 7.4e11 * 2e-13  # G_PQ C_Lk = 0.148
RATED_Q = 2e11 / 7.4e11 * X_SM  # G_Q x_SM at 20 MPa

# (model, x_S, Q_J, P_SR, expected P12), expected worked by hand:
HAND = [
    # G_P (x - Q G_PQ/G_P) = 2e11*5e-5 - 1.23333e7 = 1e7 - 1.23333e7
    ("linear", 5e-5, LPM, PSR, -2.333333333e6),
    # (1e7 - 1.23333e7) / 1.148
    ("A", 5e-5, LPM, PSR, -2.032520325e6),
    # 2e11*3e-4 / 1.148 = 6e7 / 1.148 (no saturation in A)
    ("A", 3e-4, 0.0, PSR, 5.226480836e7),
    # sat(6e7 - 1.23333e7, 2e7) / 1.148 = 2e7 / 1.148
    ("C1", 3e-4, LPM, PSR, 1.742160279e7),
    # sat((1e7 - 1.23333e7)/1.148, 2e7): inside the band
    ("C2", 5e-5, LPM, PSR, -2.032520325e6),
    # sat(6e7/1.148, 2e7) = 2e7
    ("C2", 3e-4, 0.0, PSR, 2.0e7),
    # k = 1e-4/2e-4 = 0.5; sat(4e7 - 1.23333e7, 2e7) / (1 + 0.148*0.5) = 2e7/1.074
    ("C3", 2e-4, LPM, PSR, 1.862197393e7),
    # x_St = 5e-5 - 1.6667e-5*7.4e11*1e-4/2e7 = -1.16667e-5 m;
    # P12 = -1.16667e-5 * 2e7 / (1e-4 + 0.148e-4)
    ("C5", 5e-5, LPM, PSR, -2.032520325e6),
    # water hammer at the closed valve: -6.1667e-5 * 2e7 / 1.148e-4
    ("C5", 0.0, LPM, PSR, -1.074332172e7),
    # P_SR below P_vap = 2 kPa: x_St = 1e-5 - 1.6667e-5*7.4e11*1e-4/2e3 = -0.6166567 m
    # P12 = -0.6166657 * 1e3 / 1.148e-4
    ("C5", 1e-5, LPM, 1e3, -5.371573751e6),
]


@pytest.mark.parametrize("name,xs,q,psr,expected", HAND)
def test_hand_values(name, xs, q, psr, expected):
    assert ehsvctl.valve(name).p12(xs, q, psr) == pytest.approx(expected, rel=1e-9)


def test_registry_names():
    # the seed's seven laws in its order, then ours (C5LQ, tests/test_c5lq.py)
    assert ehsvctl.VALVE_MODELS == ("linear", "A", "C1", "C2", "C3", "C5", "C5LQ", "HF")
    assert ehsvctl.valves.SEED_MODELS == ("linear", "A", "C1", "C2", "C3", "C5", "HF")


def test_broadcasting_shape():
    xs = np.linspace(-3e-4, 3e-4, 7)[:, None]
    q = np.array([-LPM, 0.0, LPM])
    out = ehsvctl.valve("C5").p12(xs, q, PSR)
    assert out.shape == (7, 3)
    assert out[3, 1] == 0.0


def test_leakage_free_c1_reaches_supply():
    """Seed 6: C1 reaches P_SR only without leakage (C_Lk = 0)."""
    assert ehsvctl.valve("C1", clk=0.0).p12(5e-4, 0.0, PSR) == pytest.approx(PSR)
    assert ehsvctl.valve("C1").p12(5e-4, 0.0, PSR) < PSR / 1.1


envelope_x = st.floats(-X_SM, X_SM, allow_nan=False)
envelope_q = st.floats(-5 * RATED_Q, 5 * RATED_Q, allow_nan=False)
envelope_p = st.floats(P_VAP, 35e6, allow_nan=False)


@pytest.mark.parametrize("name", COMPACT)
@settings(max_examples=200, deadline=None)
@given(x=envelope_x, q=envelope_q, p=envelope_p)
def test_odd_symmetry(name, x, q, p):
    v = ehsvctl.valve(name)
    a, b = v.p12(x, q, p), v.p12(-x, -q, p)
    assert a == pytest.approx(-b, rel=1e-12, abs=1e-6)


@pytest.mark.parametrize("name", COMPACT)
@settings(max_examples=200, deadline=None)
@given(x=envelope_x, q=envelope_q, dq=st.floats(1e-9, 1e-4), p=envelope_p)
def test_non_increasing_in_flow(name, x, q, dq, p):
    v = ehsvctl.valve(name)
    assert v.p12(x, q + dq, p) <= v.p12(x, q, p) + 1e-6 * p


@pytest.mark.parametrize("name", COMPACT)
@settings(max_examples=200, deadline=None)
@given(x=envelope_x, dx=st.floats(1e-9, 1e-4), p=envelope_p)
def test_non_decreasing_in_spool_at_zero_flow(name, x, dx, p):
    v = ehsvctl.valve(name)
    assert v.p12(x + dx, 0.0, p) >= v.p12(x, 0.0, p) - 1e-6 * p


def test_pressure_falls_as_port_opens_under_reverse_flow():
    """With flow forced back through an opening port, P12 falls as it opens (C5)."""
    v = ehsvctl.valve("C5")
    x = np.array([1.5e-4, 3e-4, 5e-4])
    p = v.p12(x, -2 * RATED_Q, PSR)
    assert np.all(np.diff(p) < 0) and np.all(p > PSR)


@pytest.mark.parametrize("name", COMPACT)
@settings(max_examples=150, deadline=None)
@given(x=envelope_x, q=envelope_q, p=envelope_p)
def test_finite_values_and_jacobians(name, x, q, p):
    v = ehsvctl.valve(name)
    assert np.isfinite(v.p12(x, q, p))
    jac = np.array(v.jacobian_function(x, q, p))
    assert np.all(np.isfinite(jac))


@pytest.mark.parametrize("name", COMPACT)
def test_jacobian_at_kinks_is_finite(name):
    """The corners |x_S| = x_SS, Q = 0, x_S = 0 and saturation edges."""
    v = ehsvctl.valve(name)
    for x, q in [(0.0, 0.0), (1e-4, 0.0), (-1e-4, 0.0), (1e-4 * 1.148, 0.0), (0.0, 1e-5)]:
        assert np.all(np.isfinite(np.array(v.jacobian_function(x, q, PSR))))


@settings(max_examples=200, deadline=None)
@given(x=envelope_x, q=envelope_q, p=envelope_p)
def test_c1_bound(x, q, p):
    assert abs(ehsvctl.valve("C1").p12(x, q, p)) <= p / (1 + A_LK) * (1 + 1e-12)


@pytest.mark.parametrize("name", ["C2", "C3", "C5", "C5LQ"])
@pytest.mark.parametrize("x", [5e-4, 1e-3, 3e-3])
def test_saturate_at_supply_with_open_spool(name, x):
    """|x_S| >> x_SS, Q = 0: P12 -> +-P_SR within the leakage term G_PQ C_Lk x_SS/|x_S|."""
    v = ehsvctl.valve(name)
    for s in (1, -1):
        p12 = s * v.p12(s * x, 0.0, PSR)
        assert PSR / (1 + A_LK * 1e-4 / x) * (1 - 1e-12) <= p12 <= PSR * (1 + 1e-12)


@pytest.mark.parametrize("q", [2 * LPM, RATED_Q, 5 * RATED_Q])
def test_water_hammer(q):
    """At the closed valve with forced flow C5 exceeds P_SR (|P12| = Q G_PQ/1.148,
    above 20 MPa from 1.86 L/min), and so does C5LQ; C1, C2, C3 never do."""
    for s in (1, -1):
        assert abs(ehsvctl.valve("C5").p12(0.0, s * q, PSR)) > PSR
        assert abs(ehsvctl.valve("C5LQ").p12(0.0, s * q, PSR)) > PSR
        for name in ("C1", "C2", "C3"):
            assert abs(ehsvctl.valve(name).p12(0.0, s * q, PSR)) <= PSR


@settings(max_examples=200, deadline=None)
@given(x=envelope_x, q=envelope_q, p=envelope_p)
def test_no_saturating_law_exceeds_supply(x, q, p):
    for name in ("C1", "C2", "C3"):
        assert abs(ehsvctl.valve(name).p12(x, q, p)) <= p * (1 + 1e-12)


@pytest.mark.parametrize("name", COMPACT)
def test_numpy_and_casadi_agree(name):
    rng = np.random.default_rng(1)
    x = rng.uniform(-X_SM, X_SM, 500)
    q = rng.uniform(-5 * RATED_Q, 5 * RATED_Q, 500)
    p = rng.uniform(P_VAP, 35e6, 500)
    v = ehsvctl.valve(name)
    num = v.p12(x, q, p)
    sym = np.array(v.function.map(500)(x, q, p)).ravel()
    assert np.allclose(sym, num, rtol=1e-12, atol=1e-12 * 35e6)


@pytest.mark.parametrize("name", COMPACT)
def test_symbolic_expression_is_casadi(name):
    xs, q, p = ca.SX.sym("xs"), ca.SX.sym("q"), ca.SX.sym("p")
    e = ehsvctl.valve(name).expr(xs, q, p)
    assert isinstance(e, ca.SX) and e.shape == (1, 1)


@pytest.mark.parametrize("name", ["linear", "A", "C5", "C5LQ"])
def test_flow_form_inverts_law(name):
    v = ehsvctl.valve(name)
    x = np.array([-4e-4, -5e-5, 0.0, 7e-5, 3e-4])
    q = np.array([1e-5, -3e-5, 2e-5, 0.0, 5e-5])
    p12 = v.p12(x, q, PSR)
    assert np.allclose(v.flow(x, p12, PSR), q, rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize(
    "xs, q, psr",
    [
        (1e-5, LPM, 1e3),  # the hand row above: P_SR below P_vap, x_St from P_vap
        (-2e-4, -3 * LPM, 500.0),
        (5e-5, LPM, P_VAP),  # at the switch of max(P_SR, P_vap)
    ],
)
def test_c5_flow_form_below_vapour_pressure(xs, q, psr):
    """C5's flow form Q_J = (x_S - x_St) max(P_SR, P_vap) / (G_PQ x_SS), with
    x_St = P12 (max(|x_S|, x_SS) + G_PQ C_Lk x_SS) / P_SR, inverts eq 3-4 also where
    the supply has collapsed below P_vap (the floor acts on the flow term only).
    Hand, first row: x_St = -5.371573751e6 * 1.148e-4 / 1e3 = -0.6166566 m, so
    Q_J = (1e-5 + 0.6166566) * 2e3 / 7.4e7 = 1.6667e-5 m^3/s (1 L/min)."""
    v = ehsvctl.valve("C5")
    p12 = v.p12(xs, q, psr)
    assert float(v.flow(xs, p12, psr)) == pytest.approx(q, rel=1e-9)
    if psr == 1e3:
        assert float(v.flow(1e-5, -5.371573751e6, 1e3)) == pytest.approx(LPM, rel=1e-9)
    sym = [ca.SX.sym(n) for n in ("xs", "p12", "psr")]
    f = ca.Function("flow", sym, [v.flow(*sym)])
    assert float(f(xs, p12, psr)) == pytest.approx(q, rel=1e-9)


@pytest.mark.parametrize("name", ["C1", "C2", "C3"])
def test_no_flow_form(name):
    with pytest.raises(ValueError, match="no flow form"):
        ehsvctl.valve(name).flow(1e-4, 1e6, PSR)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(xss=0.0), r"xss=0\.0 .*\(0, 0\.01\] m"),
        (dict(xss=-1e-4), "xss"),
        (dict(gpq=-1.0), "gpq"),
        (dict(clk=-1e-13), r"clk=.*\[0, 1e-06\]"),
        (dict(clk=float("nan")), "clk"),
        (dict(xss=float("inf")), "xss"),
        (dict(pvap="abc"), "not a number"),
        (dict(nope=1.0), "unknown parameter"),
    ],
)
def test_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        ehsvctl.valve("C5", **kw)


def test_unknown_model():
    with pytest.raises(ValueError, match="unknown valve model 'C4'.*C5"):
        ehsvctl.valve("C4")


@pytest.mark.parametrize(
    "args,match",
    [
        ((1e-4, 0.0, 0.0), "P_SR=0 Pa is not positive"),
        ((1e-4, 0.0, -1e6), "P_SR"),
        ((np.nan, 0.0, 2e7), "x_S contains NaN"),
        ((0.0, np.inf, 2e7), "Q_J"),
    ],
)
def test_bad_operating_inputs(args, match):
    with pytest.raises(ValueError, match=match):
        ehsvctl.valve("A").p12(*args)


def test_params_are_frozen_and_documented():
    v = ehsvctl.valve("C5")
    with pytest.raises(dataclasses.FrozenInstanceError, match="cannot assign to field 'xss'"):
        v.params.xss = 1.0
    rows = {r["name"]: r for r in type(v.params).describe()}
    assert rows["gpq"]["source"] == "seed" and rows["gpq"]["unit"] == "Pa s/m^3"
