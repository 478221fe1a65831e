"""Fluid with entrained air and a vapour floor in every compressible chamber (issue 25).

Hand formula (the mixture volume, per unit mixture volume at P_atm):
V_l(p) = (1 - a0) exp(-(p - P_atm) / beta),  V_a(p) = a0 ((P_atm - p_vap) / (p - p_vap))^(1/n),
beta_eff = -V dp/dV = (V_l + V_a) / (V_l / beta + V_a / (n (p - p_vap))).
"""

import math

import casadi as ca
import numpy as np
import pytest

import ehsvctl
from ehsvctl import Scenario
from ehsvctl.eha import components as cp
from ehsvctl.eha.results import UNITS

P = ehsvctl.EHAParams()
P_ATM = 101325.0


def beta_mix_hand(p, a0=P.air_fraction, n=P.polytropic, beta=P.beta, pv=P.p_vap):
    """beta_eff from the mixture volume V = V_l + V_a and its derivative, by hand."""
    v_l = (1.0 - a0) * math.exp(-(p - P_ATM) / beta)
    v_a = a0 * ((P_ATM - pv) / (p - pv)) ** (1.0 / n)
    return (v_l + v_a) / (v_l / beta + v_a / (n * (p - pv)))


@pytest.mark.parametrize("pa", [20e6, 1e6, 1e4])
@pytest.mark.parametrize("a0, n", [(0.005, 1.0), (0.01, 1.4)])
def test_bulk_modulus_matches_the_mixture_volume_by_hand(pa, a0, n):
    """Three pressures (10 kPa is 80 smoothing widths above p_vap: the softplus adds
    below 1e-30 Pa there, the 1e-7 Pa positivity floor 1.2e-11 relative): the
    package's s-form equals the volume form."""
    p = P.replace(air_fraction=a0, polytropic=n)
    assert float(cp.bulk_modulus(pa, p)) == pytest.approx(beta_mix_hand(pa, a0, n), rel=1e-10)


def test_bulk_modulus_hand_numbers():
    """Defaults (0.5 % air at P_atm, isothermal, beta = 1.2 GPa, p_vap = 2 kPa), by hand:
    at 1 MPa V_l = 0.995 exp(-898675 / 1.2e9) = 0.994255, V_a = 0.005 * 99325 / 998000
    = 4.9762e-4, beta_eff = 0.994753 / (8.28546e-10 + 4.98617e-10) = 7.4953e8 Pa;
    at 20 MPa the air is squeezed to V_a = 2.48e-5 (V_l = 0.97864): beta_eff = 0.99850 beta;
    1 kPa above p_vap the air is a third of the volume: V_a / V_l = 0.005 / 0.995 *
    99325 / 1000 = 0.4991, beta_eff = n (p - p_vap) (1 + V_l / V_a) = 3003.5 Pa."""
    assert float(cp.bulk_modulus(1e6, P)) == pytest.approx(7.4953e8, rel=1e-4)
    assert float(cp.bulk_modulus(20e6, P)) == pytest.approx(0.99850 * P.beta, rel=1e-4)
    assert float(cp.bulk_modulus(P.p_vap + 1e3, P)) == pytest.approx(3003.5, rel=1e-4)


def test_modulus_collapses_smoothly_at_the_vapour_pressure_with_finite_jacobians():
    """beta_eff > 0, finite, with a finite derivative, from far below p_vap (where a
    solver could only step by accident) to far above; it vanishes at p_vap within a
    few smoothing widths, so dP/dt -> 0 there: the chamber cannot be pulled through."""
    pa = ca.SX.sym("pa")
    b = cp.bulk_modulus(pa, P)
    f = ca.Function("b", [pa], [b, ca.jacobian(b, pa)])
    grid = np.concatenate([[-1e9, -1e6, -1e3, 0.0], P.p_vap + np.linspace(-1e3, 1e3, 41),
                           [1e5, 1e7, 5e7, 1e9]])  # fmt: skip
    vals, ders = (np.asarray(a).ravel() for a in f.map(len(grid))(grid))
    assert np.all(np.isfinite(vals)) and np.all(np.isfinite(ders))
    assert np.all(vals > 0.0) and np.all(np.diff(vals) > -1e-12)  # stiffer as p rises
    at_vap = float(cp.bulk_modulus(P.p_vap, P))
    assert at_vap < 2.0 * cp.P_CAV_WIDTH < 1e-6 * P.beta  # p_g = w ln 2 there
    assert float(cp.bulk_modulus(P.p_vap - 10 * cp.P_CAV_WIDTH, P)) < 1e-3 * at_vap


def test_air_free_limit_and_fraction_bounds():
    """Vanishing air gives back the liquid modulus (1e-6 air at 10 MPa: r = V_a / V_l
    = 1.0016e-8, beta_eff = beta / (1 + r (beta / p - 1)) = beta (1 - 1.192e-6) by
    hand); no air (0) is refused, since without it nothing holds the chambers above
    p_vap."""
    p = P.replace(air_fraction=1e-6)
    assert float(cp.bulk_modulus(10e6, p)) == pytest.approx(P.beta * (1 - 1.192e-6), rel=1e-8)
    with pytest.raises(ValueError, match="air_fraction"):
        P.replace(air_fraction=0.0)
    with pytest.raises(ValueError, match="p_return"):
        P.replace(p_return=1e3)  # below p_vap


# -- the done-when runs --------------------------------------------------------------------
AIDING = Scenario(
    com=((0.0, 0.0), (0.05, 0.04)), load=((0.0, -14e3),), psr=((0.0, 20e6),), t_end=0.6,
    x0=0.0, name="40 mm step, -14 kN aiding",
)  # fmt: skip
PM30 = Scenario(
    com=((0.0, 0.0),), load=((0.0, 0.0), (0.1, 30e3), (0.4, -30e3)), psr=((0.0, 20e6),),
    t_end=0.7, x0=0.0, name="+-30 kN",
)  # fmt: skip
SCENARIOS = {"seed": ehsvctl.seed_scenario(), "aiding": AIDING, "pm30": PM30}


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("law", ["HF", "C5"])
def test_compressible_chambers_stay_above_the_vapour_pressure(law, name):
    """Before this change HF fell to -5.47 MPa (seed), -3.94 MPa (aiding step),
    -37.7 MPa (+-30 kN) absolute, reported valid.  Now both chambers stay at or above
    p_vap (the result check allows 1 kPa) and the results are valid, but for the
    +-30 kN reversal (2.1 stall forces): as the cavity it pulls collapses, the closed
    chamber spikes past the burst pressure (2.5 x 20 MPa), which is flagged."""
    res = ehsvctl.EHA(law, compressible=True).simulate(SCENARIOS[name])
    if name == "pm30":
        assert res.invalid and all("burst pressure" in w for w in res.invalid), res.invalid
        assert max(float(np.max(res["p1"])), float(np.max(res["p2"]))) > 2.5 * 20e6
    else:
        assert res.valid, res.invalid
        assert max(float(np.max(res["p1"])), float(np.max(res["p2"]))) < 2.5 * 20e6
    assert UNITS["p1"] == UNITS["p2"] == "Pa"  # named signals, absolute, SI
    for k in ("p1", "p2"):
        assert float(np.min(res[k])) >= P.p_vap - 1e3
    np.testing.assert_allclose(res["p12"], res["p1"] - res["p2"], rtol=0, atol=1e-6)
    if name == "pm30":  # the 44 kN reversal does pull a chamber down to the floor
        assert min(float(np.min(res["p1"])), float(np.min(res["p2"]))) < 10e3


def test_explicit_law_chambers_give_back_the_law_in_steady_motion():
    """Explicit laws split their flow form over the two chambers by mirror symmetry:
    in a steady state (q1 = q2) the mean pressure is P_R + P_SR / 2 and P12 is the law's."""
    eha = ehsvctl.EHA("C5", compressible=True)
    from ehsvctl.eha.model import chamber_flows

    xs, psr, p12 = 2e-4, 20e6, 5e6
    pm = P.p_return + 0.5 * psr
    q1, q2 = chamber_flows(P, eha.valve, pm + 0.5 * p12, pm - 0.5 * p12, xs, psr)
    assert float(q1) == pytest.approx(float(q2), rel=1e-14)
    assert float(eha.valve.p12(xs, float(q1), psr)) == pytest.approx(p12, rel=1e-9)


def test_the_rigid_path_ignores_every_fluid_parameter():
    """The seed's rigid bench is untouched: its graph does not contain the new fluid
    parameters, so changing all of them leaves every rigid signal bit-identical."""
    fluid = dict(air_fraction=0.1, polytropic=1.4, p_vap=1e4, p_return=1e6)
    for law in ("C5", "HF"):
        a, b = ehsvctl.EHA(law), ehsvctl.EHA(law, **fluid)
        assert a.dae().function().serialize() == b.dae().function().serialize()
    ra = ehsvctl.EHA("C5").simulate(t_end=0.5)
    rb = ehsvctl.EHA("C5", **fluid).simulate(t_end=0.5)
    for k in ra.names:
        assert np.array_equal(ra[k], rb[k]), k


def test_a_run_below_the_vapour_pressure_is_flagged():
    """The result check reads the chamber pressures: a run whose p1 dips 1.5 kPa
    below p_vap is invalid, one that dips 0.5 kPa is not."""
    from ehsvctl.plausibility import check_result

    eha = ehsvctl.EHA("C5", compressible=True)
    res = eha.simulate(t_end=0.05)
    for dip, bad in ((1.5e3, True), (0.5e3, False)):
        res.signals["p1"] = res["p1"].copy()
        res.signals["p1"][10] = P.p_vap - dip
        why = check_result(res, eha)
        assert any("below the vapour pressure" in w for w in why) == bad


def test_k_stop_below_a_physical_stop_is_refused():
    """k_stop = 1e-3 N/m (allowed before, the jack reached 0.233 m on a 0.05 m stroke)."""
    with pytest.raises(ValueError, match="k_stop"):
        ehsvctl.EHA("C5", k_stop=1e-3)


def test_overtravel_beyond_one_percent_of_the_stroke_is_flagged_whatever_k_stop():
    """The softest admitted stop (1e6 N/m) under 30 kN: 30 mm in by hand; the contact
    model alone would allow it (2 F / k_stop is larger still), the fixed 1 % of the
    stroke (1 mm) does not."""
    sc = Scenario(com=((0.0, 0.0),), load=((0.0, 30e3),), psr=((0.0, 20e6),), t_end=0.6)
    res = ehsvctl.EHA("C5", k_stop=1e6, c_stop=2e4).simulate(sc)
    over = P.x_min - float(np.min(res["x"]))
    assert over > 0.01 * (P.x_max - P.x_min)
    assert not res.valid
    assert any("k_stop=1e+06 N/m is too soft" in w for w in res.invalid), res.invalid
    stiff = ehsvctl.EHA("C5").simulate(sc)  # default 1e8 N/m: 0.3 mm by hand
    assert stiff.valid and P.x_min - float(np.min(stiff["x"])) < 1e-3
