"""Loop design on the compressible actuator: hand-derived transfer functions (issue 8).

The linear compressible loop of C5 is derived by hand, stage by stage, and
compared with the CasADi AD linearisation (``loop_transfer``) and with the
plant-plus-controller composition the tuner uses (``Controller`` on
``actuator_plant``):

    servo-amplifier  i = kp err                      (saturation slope 1 here)
    torque motor     i_f = i / (tau_tm s + 1)
    spool            x_S = k_sv wn^2 / (s^2 + 2 zeta wn s + wn^2) i_f
    valve (C5)       Q(P12) = K_q x_S - K_c P12,  K_q = dQ/dx_S, K_c = -dQ/dP12,
                     per chamber q1 = Q(2 P1 - P_S - P_R), q2 = Q(P_S + P_R - 2 P2)
    chambers         s P1 = b1 (q1 - A v),  s P2 = -b2 (q2 - A v),  b_k = beta_k / V_k
    jack             m s v = A P12 - c v,    c = c_visc + dF_dry/dv
    so               P12 = H (K_q x_S - A v),  H = b1 / (s + 2 K_c b1) + b2 / (s + 2 K_c b2)
                     v / x_S = H K_q A / (m s + c + A^2 H),  x = v / s
    (equal b1 = b2 = b / 2: the one-state b K_q A / ((s + b K_c)(m s + c) + b A^2))

K_q and K_c come from C5's flow form written out by hand (seed eqs 3-4),
V1, V2 from the chamber volumes at the jack position, beta_k the entrained-air
mixture modulus at the trimmed chamber pressure (``test_fluid.beta_mix_hand``; its
slope multiplies q_k - A v = 0 at a steady point, so it drops out).
"""

import math

import control as ct
import numpy as np
import pytest
from test_fluid import beta_mix_hand

import ehsvctl
from ehsvctl.linear import loop_transfer, trim
from ehsvctl.linear.plant import actuator_plant, hydraulic_mode, velocity_constant
from ehsvctl.linear.structured import Controller, disk_margin, input_margins

V = 0.05  # m/s: a moving point, off the dry-friction stick, spool beyond x_SS
COM, LOAD, PSR = 0.01, 2000.0, 20e6  # off mid-stroke: unequal chambers
W = np.array([3.0, 30.0, 150.0, 300.0, 900.0, 3000.0])  # rad/s, across the band


def _hand(eha, op):
    """(K_q, K_c, (b1, b2), c): the valve-to-velocity pieces by hand."""
    p, vp = eha.params, eha.valve.params
    xs, p12 = op["xs"], op["p12"]
    assert abs(abs(xs) - vp.xss) > 0.05 * vp.xss  # off the max(|x_S|, x_SS) kink
    den = max(abs(xs), vp.xss) + vp.gpq * vp.clk * vp.xss
    # Q = (x_S - P12 den / P_SR) P_SR / (G_PQ x_SS); d den / d x_S = sign(x_S) beyond x_SS
    dden = math.copysign(1.0, xs) if abs(xs) > vp.xss else 0.0
    k_q = (1.0 - p12 * dden / PSR) * PSR / (vp.gpq * vp.xss)
    k_c = den / (vp.gpq * vp.xss)
    v1, v2 = p.chamber_volumes(op["x"])
    b = (beta_mix_hand(op["p1"]) / v1, beta_mix_hand(op["p2"]) / v2)
    # dry friction (F_d + (F_s - F_d) exp(-(v/v_St)^2)) tanh(v/v_eps): its slope at v
    e = math.exp(-((V / p.v_stribeck) ** 2))
    level = p.f_dynamic + (p.f_static - p.f_dynamic) * e
    dlevel = (p.f_static - p.f_dynamic) * e * (-2.0 * V / p.v_stribeck**2)
    th = math.tanh(V / p.v_eps)
    c = p.c_visc + dlevel * th + level * (1.0 - th * th) / p.v_eps
    return k_q, k_c, b, c


def _h(b, k_c, s):
    """P12 / (K_q x_S - A v) of the two chambers fed by the mirrored valve flows."""
    b1, b2 = b
    return b1 / (s + 2 * k_c * b1) + b2 / (s + 2 * k_c * b2)


def _stages(eha, s):
    p = eha.params
    tm = 1.0 / (p.tau_tm * s + 1.0)
    spool = p.k_sv * p.wn_sv**2 / (s * s + 2 * p.zeta_sv * p.wn_sv * s + p.wn_sv**2)
    return tm * spool


@pytest.fixture(scope="module")
def point():
    eha = ehsvctl.EHA("C5", compressible=True)
    op = trim(eha, com=COM, load=LOAD, psr=PSR, v=V)
    return eha, op


def test_linear_compressible_loop_equals_the_hand_derived_transfer_function(point):
    eha, op = point
    p = eha.params
    k_q, k_c, b, c = _hand(eha, op)
    s = 1j * W
    h = _h(b, k_c, s)
    v_xs = h * k_q * p.area / (p.mass * s + c + p.area**2 * h)
    L_hand = p.kp * _stages(eha, s) * v_xs / s
    L = loop_transfer(eha, op, warn=False)
    got = np.array([complex(L(si)) for si in s])
    assert np.allclose(got, L_hand, rtol=1e-6)
    # the tuner's plant + controller gives the same loop
    G = actuator_plant(eha, op)
    comp = Controller(p.kp).position_loop(G)
    assert np.allclose([complex(comp(si)) for si in s], L_hand, rtol=1e-6)


def test_pressure_feedback_loop_equals_the_hand_derived_transfer_function(point):
    """With u = kp err - k_pf s/(s + w_pf) P12 the position loop is
    kp G_x / (1 + k_pf HP G_p), G_p = P12/u = stages b K_q (m s + c) / (...)."""
    eha0, _ = point
    k_pf, w_pf = 3e-10, 40.0
    eha = ehsvctl.EHA("C5", compressible=True, k_pf=k_pf, w_pf=w_pf)
    op = trim(eha, com=COM, load=LOAD, psr=PSR, v=V)
    assert op.states["p12_lp"] == pytest.approx(op["p12"], rel=1e-12)  # HP output 0
    p = eha.params
    k_q, k_c, b, c = _hand(eha, op)
    s = 1j * W
    h = _h(b, k_c, s)
    d = p.mass * s + c + p.area**2 * h
    g_x = _stages(eha, s) * h * k_q * p.area / d / s
    g_p = _stages(eha, s) * h * k_q * (p.mass * s + c) / d
    L_hand = p.kp * g_x / (1.0 + k_pf * s / (s + w_pf) * g_p)
    L = loop_transfer(eha, op, warn=False)  # the EHA's own graph, filter state included
    assert np.allclose([complex(L(si)) for si in s], L_hand, rtol=1e-6)
    # actuator-input loop: kp G_x + k_pf HP G_p
    Lu_hand = p.kp * g_x + k_pf * s / (s + w_pf) * g_p
    Lu = Controller(p.kp, k_pf, w_pf).input_loop(actuator_plant(eha, op))
    assert np.allclose([complex(Lu(si)) for si in s], Lu_hand, rtol=1e-6)


def test_hydraulic_mode_and_velocity_gain_from_the_plant_poles(point):
    """(w_h, zeta_h) = the complex root pair of (m s + c)(s + 2 K_c b1)(s + 2 K_c b2)
    + A^2 (b1 (s + 2 K_c b2) + b2 (s + 2 K_c b1)), which the valve stages do not touch
    (the third, real root is the mean chamber pressure settling); v/u at low
    frequency = k_sv K_q A / (K_c c + A^2) (H(0) = 1 / K_c)."""
    eha, op = point
    p = eha.params
    k_q, k_c, (b1, b2), c = _hand(eha, op)
    a1, a2 = 2 * k_c * b1, 2 * k_c * b2
    poly = np.polyadd(
        np.polymul([p.mass, c], np.polymul([1.0, a1], [1.0, a2])),
        p.area**2 * np.array([b1 + b2, b1 * a2 + b2 * a1]),
    )
    roots = np.roots(poly)
    r = roots[roots.imag > 0][0]
    G = actuator_plant(eha, op)
    wh, zh = hydraulic_mode(G, eha)
    assert wh == pytest.approx(abs(r), rel=1e-9)
    assert zh == pytest.approx(-r.real / abs(r), rel=1e-9)
    # mid-stroke textbook limit sqrt(4 beta A^2 / (V_t m)) is within 20 % off-centre
    v_t = 2 * p.v_dead + p.area * (p.x_max - p.x_min)
    assert wh == pytest.approx(math.sqrt(4 * p.beta * p.area**2 / (v_t * p.mass)), rel=0.2)
    vu = p.k_sv * k_q * p.area / (k_c * c + p.area**2)
    assert velocity_constant(G) == pytest.approx(vu, rel=1e-5)


def test_input_margins_read_a_crossing_above_the_real_axis_as_margin():
    """L = 2 s / (s + 1) crosses |L| = 1 at w = 1/sqrt(3) with phase +60 deg: a
    stable loop (1 + L has its zero at -1/3) 120 deg from -180 deg.  python-control's
    lag-only PM reads it as -120 deg."""
    L = ct.tf([2.0, 0.0], [1.0, 1.0])
    _gm, pm_ct, *_ = ct.stability_margins(L)
    assert pm_ct == pytest.approx(-120.0, abs=1e-6)
    gm, pm = input_margins(L)
    assert pm == pytest.approx(120.0, abs=1e-6) and gm == math.inf
    assert np.all(ct.feedback(L, 1).poles().real < 0)


def test_disk_margin_is_python_controls():
    L = ct.tf([50.0], [1 / 2000.0, 1.0, 0.0]) * ct.tf([1.0], [1 / 400.0**2, 0.2 / 400.0, 1.0])
    w = np.logspace(-1, 4, 3000)
    ref = ct.disk_margins(L, w)
    assert disk_margin(L(1j * w)) == pytest.approx(tuple(float(r) for r in ref), rel=1e-9)
