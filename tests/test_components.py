"""EHA components at their corners and health terms, against hand values and an
independent implementation of the documented formulas (numpy ``logaddexp``)."""

import math

import numpy as np
import pytest

from ehsvctl import EHAParams
from ehsvctl.eha import components as cp

P = EHAParams()
LN2 = math.log(2.0)


def _softplus_ref(u, w):
    """w ln(1 + e^(u/w)), the textbook softplus, overflow-free."""
    return w * np.logaddexp(0.0, u / w)


def test_smooth_sat_and_dead_zone_follow_their_softplus_definitions_through_the_corners():
    """docs/eha.md: sat(u, L) = u - sp(u - L) + sp(-u - L), dead(u, b) = sp(u - b) -
    sp(-u - b); on a grid through both corners (w = L / 10, so the rounding is
    visible), the implementation agrees with the definition."""
    L, w = 0.5, 0.05
    u = np.linspace(-1.2, 1.2, 481)
    sat = u - _softplus_ref(u - L, w) + _softplus_ref(-u - L, w)
    dead = _softplus_ref(u - L, w) - _softplus_ref(-u - L, w)
    np.testing.assert_allclose(cp.smooth_sat(u, L, w), sat, rtol=0, atol=1e-14)
    np.testing.assert_allclose(cp.dead_zone(u, L, w), dead, rtol=0, atol=1e-14)
    # hand values at the corners: the rounding there is w ln 2 (e^(-2L/w) = 4.5e-9 apart)
    for s in (1.0, -1.0):
        assert cp.smooth_sat(s * L, L, w) == pytest.approx(s * (L - w * LN2), abs=1e-9)
        assert cp.dead_zone(s * L, L, w) == pytest.approx(s * w * LN2, abs=1e-9)


def test_smooth_step_is_the_logistic_function():
    """0.5 (1 + tanh(u / w)) = 1 / (1 + e^(-2u/w)): 1/2 at 0, 0.8808 one width in."""
    u, w = np.linspace(-5e-3, 5e-3, 101), 1e-3
    np.testing.assert_allclose(cp.step(u, w), 1.0 / (1.0 + np.exp(-2.0 * u / w)), rtol=1e-12)
    assert cp.step(w, w) == pytest.approx(1.0 / (1.0 + math.exp(-2.0)), rel=1e-12)


def test_control_current_at_the_saturation_corner():
    """At kp err = i_rated the amplifier gives i_rated (1 - sat_width ln 2)."""
    err = P.i_rated / P.kp
    want = P.i_rated * (1.0 - P.sat_width * LN2)
    assert cp.control_current(err, P) == pytest.approx(want, rel=1e-9)
    assert cp.control_current(-err, P) == pytest.approx(-want, rel=1e-9)


def test_first_stage_with_torque_motor_gain_and_null_bias():
    """Health terms: d i_f / dt = (g_tm i + i_null - i_f) / tau_tm, so the first stage
    settles at g_tm i + i_null and the spool at k_sv (g_tm i + i_null).  Hand values
    for g_tm = 0.5, i_null = 1 mA, i = 4 mA: 6.0 A/s from rest, i_f -> 3 mA."""
    p = P.replace(tm_gain=0.5, i_null=1e-3)
    di, dxs, dvs = cp.ehsv_rhs(4e-3, 0.0, 0.0, 0.0, p)
    assert di == pytest.approx((0.5 * 4e-3 + 1e-3) / P.tau_tm, rel=1e-12)
    assert di == pytest.approx(6.0, rel=1e-12)
    assert dxs == 0.0 and dvs == 0.0  # at rest, nothing yet on the spool
    i_f = 3e-3  # the first stage's rest point: no more drive
    assert cp.ehsv_rhs(4e-3, i_f, 0.0, 0.0, p)[0] == pytest.approx(0.0, abs=1e-12)
    xs = P.k_sv * i_f  # 0.3 x_SM, far from the stop: the spool at rest there
    assert abs(cp.ehsv_rhs(4e-3, i_f, xs, 0.0, p)[2]) < 1e-9 * P.wn_sv**2 * P.x_sm
    # the spool's own equation away from the stop: x'' = wn^2 (k_sv i_f - x) - 2 zeta wn v
    vs = 0.01
    want = P.wn_sv**2 * (P.k_sv * i_f - 0.1 * P.x_sm) - 2.0 * P.zeta_sv * P.wn_sv * vs
    assert cp.ehsv_rhs(0.0, i_f, 0.1 * P.x_sm, vs, p)[2] == pytest.approx(want, rel=1e-12)


def test_stribeck_friction_hand_value_at_the_stribeck_velocity():
    """v = +-v_St: F = +-((F_d + (F_s - F_d) / e) tanh(v_St / v_eps) + c v_St)
    = +-(300 + 100 / e + 10) N = +-346.79 N."""
    v = P.v_stribeck
    want = (P.f_dynamic + (P.f_static - P.f_dynamic) / math.e) * math.tanh(v / P.v_eps)
    want += P.c_visc * v
    assert want == pytest.approx(346.788, abs=1e-3)
    assert cp.friction_force(v, P) == pytest.approx(want, rel=1e-12)
    assert cp.friction_force(-v, P) == pytest.approx(-want, rel=1e-12)


@pytest.mark.parametrize("backlash, width", [(5e-5, 5e-6), (5e-7, 1e-7)])
def test_backlash_take_up_rate_at_the_edge_of_the_play(backlash, width):
    """At x - y = +-backlash the take-up rate is the corner's w ln 2 / tau, with
    w = max(0.1 backlash, 0.1 um) (the floor for a near-zero play)."""
    p = P.replace(backlash=backlash)
    for s in (1.0, -1.0):
        rate = cp.backlash_rate(s * backlash, 0.0, p)
        assert rate == pytest.approx(s * width * LN2 / p.tau_backlash, rel=1e-3)
    # deep outside the play: slope one, minus the play
    d = backlash + 100 * width
    assert cp.backlash_rate(0.0, -d, p) == pytest.approx(
        (d - backlash) / p.tau_backlash, rel=1e-12
    )
