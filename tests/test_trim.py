"""Operating points: hand-calculated steady states, feasibility, flags."""

import math

import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import stall_force, trim
from ehsvctl.linear.flags import STICK, kink_flags

P = ehsvctl.EHAParams()
VP = ehsvctl.valve("C5").params
G = VP.gpq * VP.clk  # leakage-loop gain G_PQ C_Lk


@pytest.fixture(scope="module")
def c5():
    return ehsvctl.EHA("C5")


def test_c5_hold_point_matches_hand_calculation(c5):
    """Holding 5 kN at 20 MPa: A P12 = F_R, x_S from eq 4 inside x_SS, i = x_S/k_sv,
    err = i/kp (below saturation), x_J = com - err."""
    load, psr, com = 5000.0, 20e6, 0.01
    op = trim(c5, com=com, load=load, psr=psr)
    p12 = load / P.area
    xs = p12 * VP.xss * (1 + G) / psr  # |x_S| < x_SS branch of eq 4
    i = xs / P.k_sv
    assert op.residual < 1e-8
    assert op["p12"] == pytest.approx(p12, rel=1e-9)
    assert op["xs"] == pytest.approx(xs, rel=1e-9)
    assert op["i"] == pytest.approx(i, rel=1e-9)
    assert op.err == pytest.approx(i / P.kp, rel=1e-9)
    assert op["x"] == pytest.approx(com - i / P.kp, rel=1e-9)
    assert op["v"] == pytest.approx(0.0, abs=1e-15)
    assert op.states["x_load"] == pytest.approx(op["x"], abs=1e-12)
    assert STICK in op.flags


@pytest.mark.parametrize("law", ["linear", "A", "C1", "C2", "C3", "C5", "HF"])
def test_every_law_balances_the_load(law):
    eha = ehsvctl.EHA(law)
    op = trim(eha, com=0.0, load=-3000.0, psr=12e6)
    assert op.residual < 1e-8
    assert P.area * op["p12"] == pytest.approx(-3000.0, rel=1e-7)
    assert op["xs"] < 0  # aiding load: spool opened toward -x


def test_steady_motion_balances_friction_and_flow(c5):
    """At v = 50 mm/s: Q_J = A v, A P12 = F_R + c v + F_d tanh(v/v_eps) (Stribeck ~ 0),
    and the load side trails the rod by the play b plus the inverse of the smooth dead
    zone, softplus(s, w) = tau_b v  ->  s = w ln(exp(tau_b v / w) - 1), w = 0.1 b."""
    v, load = 0.05, 2000.0
    op = trim(c5, com=0.0, load=load, v=v)
    assert op["q"] == pytest.approx(P.area * v, rel=1e-12)
    f_dry = (
        P.f_dynamic + (P.f_static - P.f_dynamic) * math.exp(-((v / P.v_stribeck) ** 2))
    ) * math.tanh(v / P.v_eps)
    assert P.area * op["p12"] == pytest.approx(load + P.c_visc * v + f_dry, rel=1e-9)
    lag = op["x"] - op.states["x_load"]
    w = 0.1 * P.backlash
    assert lag == pytest.approx(
        P.backlash + w * math.log(math.expm1(P.tau_backlash * v / w)), rel=1e-6
    )
    assert STICK not in op.flags


def test_stall_force_is_eq4_at_full_spool_travel(c5):
    """C5 at x_S = x_SM, Q = 0: P12 = P_SR x_SM / (x_SM + G_PQ C_Lk x_SS)."""
    lo, hi = stall_force(c5, 20e6)
    expect = P.area * 20e6 * P.x_sm / (P.x_sm + G * VP.xss)
    assert hi == pytest.approx(expect, rel=1e-9)
    assert lo == pytest.approx(-expect, rel=1e-9)
    # the seed: stall 14.1 kN at 20 MPa, 8.5 kN at 12 MPa without leakage
    nolk = ehsvctl.EHA("C5", valve_params={"clk": 0.0})
    assert stall_force(nolk, 20e6)[1] == pytest.approx(14.1e3, rel=0.01)
    assert stall_force(nolk, 12e6)[1] == pytest.approx(8.5e3, rel=0.01)


def test_load_above_stall_raises_with_reason(c5):
    with pytest.raises(ValueError, match=r"load F = 10400 N exceeds stall .* P_SR = 12 MPa"):
        trim(c5, load=10400.0, psr=12e6)  # the seed's over-stall condition


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(com=0.06), "outside the stroke"),
        (dict(com=-0.05), "outside the stroke"),
        (dict(psr=0.0), "not positive"),
        (dict(load=float("nan")), "finite"),
        (dict(com="abc"), "not a number"),
    ],
)
def test_bad_conditions_raise(c5, kwargs, match):
    with pytest.raises(ValueError, match=match):
        trim(c5, **kwargs)


def test_c5_corner_is_flagged(c5):
    """Load putting x_S exactly at x_SS sits on the max(|x_S|, x_SS) kink of eq 4."""
    load = P.area * 20e6 / (1 + G)  # P12 at x_S = x_SS, Q = 0
    op = trim(c5, load=load)
    assert op["xs"] == pytest.approx(VP.xss, rel=1e-9)
    assert "C5 max(|x_S|, x_SS) corner" in op.flags
    away = trim(c5, load=0.9 * load)
    assert not any("corner" in f for f in away.flags)


def _outputs(xs, x=0.0, v=0.0, q=0.0):
    return dict(x=x, v=v, xs=xs, q=q, p12=0.0, i=0.0)


@pytest.mark.parametrize("law", ["C1", "C2", "C3"])
def test_pressure_saturation_corner_flagged(law):
    """sat() argument G_P x_S - Q G_PQ (C2: over 1 + G_PQ C_Lk) against P_SR."""
    eha = ehsvctl.EHA(law, f_static=0.0, f_dynamic=0.0)
    psr, xss = 20e6, VP.xss
    x_corner = xss * ((1 + G) if law == "C2" else 1.0)
    at = kink_flags(eha, _outputs(x_corner * (1 + 5e-4)), com=0.0, psr=psr)
    assert f"{law} P12 saturation corner" in at
    inside = kink_flags(eha, _outputs(0.5 * x_corner), com=0.0, psr=psr)
    assert not any("P12" in f for f in inside)
    beyond = kink_flags(eha, _outputs(2 * x_corner), com=0.0, psr=psr)
    assert f"{law} P12 saturated (dP12/dx_S = 0)" in beyond


def test_smoothed_corners_flagged_within_three_widths(c5):
    """Current saturation (|kp err| = i_rated) and spool end of travel (|x_S| = x_SM)."""
    err = P.i_rated / P.kp
    w_i = P.sat_width * P.i_rated / P.kp
    f = kink_flags(c5, _outputs(0.0, x=-(err + 2 * w_i), v=1.0), com=0.0, psr=20e6)
    assert any("current-saturation corner" in s for s in f)
    f = kink_flags(c5, _outputs(0.0, x=-(err - 4 * w_i), v=1.0), com=0.0, psr=20e6)
    assert not any("current" in s for s in f)
    f = kink_flags(c5, _outputs(P.x_sm * (1 - 2 * P.spool_stop_width), v=1.0), com=0.0, psr=20e6)
    assert any("spool end-of-travel" in s for s in f)
    f = kink_flags(c5, _outputs(P.x_sm * 0.9, v=1.0), com=0.0, psr=20e6)
    assert not any("spool" in s for s in f)
    f = kink_flags(c5, _outputs(0.0, x=P.x_max - P.stop_width, v=1.0), com=P.x_max, psr=20e6)
    assert "jack end-stop contact" in f


def test_no_friction_no_stick_flag():
    eha = ehsvctl.EHA("C5", f_static=0.0, f_dynamic=0.0)
    assert trim(eha, load=1000.0).flags == ()


def test_operating_point_dict_and_lookup(c5):
    op = trim(c5, load=1000.0)
    d = op.to_dict()
    assert d["valve"] == "C5" and d["flags"] == list(op.flags)
    assert {"x", "v", "xs", "p12", "i", "q"} <= set(d["outputs"])
    with pytest.raises(KeyError, match="unknown signal 'nope'; allowed: "):
        op["nope"]
    with pytest.raises(ValueError, match="unknown signal"):
        op["nope"]
    assert np.isfinite(op.x_scaled).all()
    ser = op.to_pandas()
    assert ser["p12"] == op["p12"] and ser["state.xs"] == op.states["xs"]
