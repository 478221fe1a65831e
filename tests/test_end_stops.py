"""End stops against hand calculations: contact stiffness, damping ratio, static
penetration (spool of the EHSV; stroke of the jack)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import ehsvctl
from ehsvctl.eha import components as cp

P = ehsvctl.EHAParams()


def _spool_jacobian(p, xs, vs=0.0, i_f=0.0):
    """d(dv_S/dt)/d(x_S, v_S) of the numpy spool equation, central differences."""

    def acc(x, v):
        return cp.ehsv_rhs(0.0, i_f, x, v, p)[2]

    hx, hv = 1e-4 * p.spool_stop_width * p.x_sm, 1e-6 * p.x_sm * p.wn_sv
    kx = (acc(xs + hx, vs) - acc(xs - hx, vs)) / (2 * hx)
    kv = (acc(xs, vs + hv) - acc(xs, vs - hv)) / (2 * hv)
    return -kx, -kv  # stiffness [1/s^2] and damping [1/s] per unit mass


@pytest.mark.parametrize("gain, zeta", [(100.0, 0.7), (400.0, 0.3)])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_spool_stop_contact_stiffness_and_damping_ratio(gain, zeta, side):
    """Deep in contact (20 regularisation widths past x_SM) the spool is a mass on
    the feedback spring plus the stop spring g wn^2, damped by its own 2 zeta wn
    plus the stop's critical damping 2 sqrt(g) wn:

        wn_c = wn sqrt(1 + g),  zeta_c = (zeta + sqrt(g)) / sqrt(1 + g)

    (g = 100, zeta = 0.7: wn_c = 7577.6 rad/s, zeta_c = 1.0647); the stop alone
    is critically damped.  Free of the stop (x_S = 0) the spool is the plain
    second-order stage (wn, zeta)."""
    p = P.replace(spool_stop_gain=gain, zeta_sv=zeta)
    wn = p.wn_sv
    xs = side * p.x_sm * (1 + 20 * p.spool_stop_width)
    k, c = _spool_jacobian(p, xs)
    wn_c, zeta_c = math.sqrt(k), c / (2 * math.sqrt(k))
    assert wn_c == pytest.approx(wn * math.sqrt(1 + gain), rel=1e-7)
    assert zeta_c == pytest.approx((zeta + math.sqrt(gain)) / math.sqrt(1 + gain), rel=1e-7)
    # the stop's own spring and damper: k_s = g wn^2, c_s = 2 sqrt(g) wn (zeta_s = 1)
    k_s, c_s = k - wn**2, c - 2 * zeta * wn
    assert k_s == pytest.approx(gain * wn**2, rel=1e-7)
    assert c_s / (2 * math.sqrt(k_s)) == pytest.approx(1.0, rel=1e-7)
    k0, c0 = _spool_jacobian(p, 0.0)
    assert k0 == pytest.approx(wn**2, rel=1e-9)
    assert c0 == pytest.approx(2 * zeta * wn, rel=1e-9)


def _overdriven_rest(p, i_f):
    return brentq(lambda x: cp.ehsv_rhs(0.0, i_f, x, 0.0, p)[2], 0.0, 2 * p.x_sm, xtol=1e-16)


def test_spool_static_penetration_under_overdrive():
    """Driven at twice the rated current the spool rests on the stop: the feedback
    spring and the stop spring share k_sv i_f - x_SM, penetration
    (k_sv i_f - x_SM) / (1 + g) = x_SM / 101 (4.95 um, ~10 widths w deep), exact to
    the regularisation's w e^(-pen / w)."""
    i_f = 2 * P.i_rated
    pen = (P.k_sv * i_f - P.x_sm) / (1 + P.spool_stop_gain)
    w = P.spool_stop_width * P.x_sm
    assert _overdriven_rest(P, i_f) - P.x_sm == pytest.approx(pen, abs=w * math.exp(-pen / w))


def test_spool_impact_on_the_stop_follows_the_contact_model():
    """Resting on the stop (overdriven), the spool is kicked further into it at
    0.1 wn x_SM: the trajectory is the over-critically damped contact oscillator
    (hand: x - x_rest = v0 (e^(r1 t) - e^(r2 t)) / (r1 - r2), r = -wn_c (zeta_c -+
    sqrt(zeta_c^2 - 1))), so it peaks once and creeps back without undershoot."""
    from scipy.integrate import solve_ivp

    p, i_f = P, 2 * P.i_rated
    rest = _overdriven_rest(p, i_f)
    v0 = 0.1 * p.wn_sv * p.x_sm
    sol = solve_ivp(
        lambda t, y: list(cp.ehsv_rhs(0.0, i_f, y[0], y[1], p)[1:]),
        (0.0, 2e-3),
        [rest, v0],
        method="Radau",
        rtol=1e-11,
        atol=1e-16,
        dense_output=True,
    )
    t = np.linspace(0.0, 2e-3, 801)
    x = sol.sol(t)[0] - rest
    g = p.spool_stop_gain
    wn_c = p.wn_sv * math.sqrt(1 + g)
    zc = (p.zeta_sv + math.sqrt(g)) / math.sqrt(1 + g)
    r1, r2 = -wn_c * (zc - math.sqrt(zc**2 - 1)), -wn_c * (zc + math.sqrt(zc**2 - 1))
    hand = v0 * (np.exp(r1 * t) - np.exp(r2 * t)) / (r1 - r2)
    # 2 um of overtravel on a 5 um penetration: the contact stays linear to ~1e-5
    assert np.max(np.abs(x - hand)) < 1e-4 * hand.max()
    assert x.min() > -1e-3 * hand.max()  # no undershoot: the contact is over-critical


def test_jack_end_stop_force_is_spring_plus_contact_damper():
    """5 um into the extended stop at 0.1 m/s: F = k_stop pen + c_stop v (softplus and
    smooth step exact to e^-5 at 0.5 widths ... here 0.5 mm deep, exact to 1e-20)."""
    pen, v = 5e-4, 0.1
    f = cp.end_stop_force(P.x_max + pen, v, P)
    assert f == pytest.approx(P.k_stop * pen + P.c_stop * v, rel=1e-12)
    f = cp.end_stop_force(P.x_min - pen, -v, P)
    assert f == pytest.approx(-(P.k_stop * pen + P.c_stop * v), rel=1e-12)
    # mid-stroke: no contact force at all (below double precision)
    assert abs(cp.end_stop_force(0.0, 1.0, P)) < 1e-300
