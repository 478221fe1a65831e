"""Loop analysis on hand-made systems with known answers, and the gain tuning."""

import itertools
import math

import control as ct
import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import loop_transfer, trim
from ehsvctl.linear.analysis import (
    bandwidth_vs_gain,
    closed_loop,
    crossing_gain_limits,
    dynamic_stiffness,
    fast_bandwidth,
    loop_metrics,
    step_metrics,
)
from ehsvctl.linear.tune import Envelope, check_specs, tune_gain

# L = K / (s (s+1) (s+10)): phase -180 at w = sqrt(10), |L| there = K / 110
L1 = ct.tf([1.0], [1.0, 11.0, 10.0, 0.0])


def test_margins_of_a_third_order_type1_loop():
    m = loop_metrics(L1)
    assert m.wcg == pytest.approx(math.sqrt(10), rel=1e-9)
    assert m.gm_db == pytest.approx(20 * math.log10(110), rel=1e-9)
    # gain crossover: w^2 (w^2+1)(w^2+100) = 1
    wc = [
        r
        for r in np.sqrt(np.roots([1, 101, 100, -1]).astype(complex))
        if abs(r.imag) < 1e-12 and r.real > 0
    ][0].real
    assert m.wcp == pytest.approx(wc, rel=1e-7)
    pm = 180 - 90 - math.degrees(math.atan(wc)) - math.degrees(math.atan(wc / 10))
    assert m.pm_deg == pytest.approx(pm, rel=1e-7)
    assert m.stable


def test_unstable_gain_reported_unstable():
    m = loop_metrics(200 * L1)  # beyond the 110 gain margin
    assert not m.stable and m.gm_db < 0


@pytest.mark.parametrize(
    "sys", [closed_loop(5 * L1), ct.tf([4.0], [1.0, 0.8, 4.0]), ct.tf([1.0], [0.01, 1.0])]
)
def test_fast_bandwidth_equals_python_control(sys):
    assert fast_bandwidth(sys) == pytest.approx(float(ct.bandwidth(sys)), rel=1e-8)


def test_bandwidth_vs_gain_equals_closed_loop_bandwidth():
    ks = [0.5, 5.0, 40.0]
    got = bandwidth_vs_gain(L1, ks)
    for k, b in zip(ks, got, strict=True):
        assert b == pytest.approx(float(ct.bandwidth(closed_loop(k * L1))), rel=1e-8)


def test_first_order_bandwidth_is_at_minus_3_db():
    """1/(tau s + 1) falls to 10^(-3/20) of DC at w = sqrt(10^0.3 - 1)/tau (-3 dB, not
    the -3.01 dB corner)."""
    w3 = 100.0 * math.sqrt(10**0.3 - 1)
    assert fast_bandwidth(ct.tf([1.0], [0.01, 1.0])) == pytest.approx(w3, rel=1e-9)


def test_gain_limits_hit_the_specs_exactly():
    k_gm, k_pm = crossing_gain_limits(L1, 6.0, 45.0)
    assert k_gm == pytest.approx(110 * 10 ** (-6 / 20), rel=1e-9)
    gm, pm, *_ = ct.stability_margins(k_pm * L1)
    assert pm == pytest.approx(45.0, abs=1e-6)
    gm, pm, *_ = ct.stability_margins(k_gm * L1)
    assert 20 * math.log10(gm) == pytest.approx(6.0, abs=1e-9)


def test_gain_limits_set_by_a_resonance_above_crossover():
    """A lightly damped resonance at 400 rad/s (zeta 0.02) far above the ~50 rad/s
    crossover: |L| peaks again there, so the limits come from the resonance (phase
    crossover near 400 rad/s for GM, a second gain crossing at the peak for PM), not
    from the low-frequency crossover, which alone would allow a 10x larger gain."""
    base = ct.tf([50.0], [1.0, 0.0]) * ct.tf([1.0], [1 / 2000.0, 1.0])
    L = base * ct.tf([1.0], [1 / 400.0**2, 2 * 0.02 / 400.0, 1.0])
    k_gm, k_pm = crossing_gain_limits(L, 6.0, 45.0)
    k = min(k_gm, k_pm)
    assert k < 0.1 * min(crossing_gain_limits(base, 6.0, 45.0))
    gm, pm, *_ = ct.stability_margins(k * L, returnall=True)
    assert np.min(pm) >= 45.0 - 1e-6 and 20 * np.log10(np.min(gm)) >= 6.0 - 1e-6
    m = loop_metrics(1.02 * k * L)
    assert m.pm_deg < 45.0 or m.gm_db < 6.0  # just above the limit a spec fails
    gm, pm, *_ = ct.stability_margins(1.01 * k_pm * L, returnall=True)
    assert len(pm) == 3 and np.min(pm) < 45.0  # the resonance adds two crossings


def test_step_metrics_of_a_second_order_system():
    z, wn = 0.3, 10.0
    info = step_metrics(
        ct.tf([wn**2], [1, 2 * z * wn, wn**2]), timepts=np.linspace(0.0, 3.0, 30001)
    )
    assert info["Overshoot"] == pytest.approx(
        100 * math.exp(-z * math.pi / math.sqrt(1 - z**2)), rel=1e-3
    )
    assert info["PeakTime"] == pytest.approx(math.pi / (wn * math.sqrt(1 - z**2)), rel=1e-3)


def test_dynamic_stiffness_of_a_mass_spring_damper():
    m, c, k = 2.0, 30.0, 5e4
    G = ct.tf([1.0], [m, c, k])
    w = np.array([0.0, math.sqrt(k / m)])
    s = dynamic_stiffness(G, w)
    assert s[0] == pytest.approx(k, rel=1e-12)
    assert s[1] == pytest.approx(c * math.sqrt(k / m), rel=1e-9)  # at resonance only c w


def test_eha_static_stiffness_is_the_servo_chain():
    """Static stiffness of the C5 EHA at hold (friction off): a load F needs
    dP12 = F/A, i.e. dx_S = dP12 x_SS (1+G)/P_SR, di = dx_S/k_sv, dx_J = -di/kp."""
    eha = ehsvctl.EHA("C5", f_static=0.0, f_dynamic=0.0)
    op = trim(eha, load=1000.0)
    sys = ehsvctl.linearize(eha, op)
    G = sys[sys.output_labels.index("x"), sys.input_labels.index("load")]
    p, vp = eha.params, eha.valve.params
    k_hand = p.area * 20e6 / (vp.xss * (1 + vp.gpq * vp.clk)) * p.k_sv * p.kp
    assert dynamic_stiffness(G, [0.0])[0] == pytest.approx(k_hand, rel=1e-9)


@pytest.mark.parametrize(
    "gm, pm",
    [(-1.0, 45.0), (6.0, 90.0), (6.0, -5.0), (70.0, 45.0), ("x", 45.0), (float("nan"), 45.0)],
)
def test_bad_specs(gm, pm):
    with pytest.raises(ValueError, match="out of range|not a number"):
        check_specs(gm, pm)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(psr=(0.0,)), "psr"),
        (dict(load=(1.2,)), "load"),
        (dict(models=("C9",)), "unknown valve model"),
        (dict(speed=(), velocity=()), "both empty"),
        (dict(beta=(3.0,)), "beta"),
        (dict(position=(1.0,)), "position"),
    ],
)
def test_bad_envelopes(kw, match):
    with pytest.raises(ValueError, match=match):
        Envelope(**kw)


#: the first version's envelope (speeds as fractions of the no-load speed, mid-stroke)
RIGID_ENV = dict(speed=(0.0, 0.25), velocity=(), com=(0.0,), position=())


@pytest.fixture(scope="module")
def tuned():
    """P-only on the rigid plant: the exact crossing-limit tuner of issue 4."""
    env = Envelope(psr=(12e6, 20e6), load=(-0.5, 0.0, 0.5), models=("C5",), **RIGID_ENV)
    return tune_gain(envelope=env, verify=True, plant="rigid", pressure_feedback=False)


def test_tuned_gain_meets_specs_everywhere_and_binds_somewhere(tuned):
    df = tuned.to_pandas()
    assert (df["gm_db"] >= 6.0 - 1e-6).all() and (df["pm_deg"] >= 45.0 - 1e-6).all()
    assert df["stable"].all()
    b = tuned.binding
    assert min(b["gm_db"] - 6.0, b["pm_deg"] - 45.0) == pytest.approx(0.0, abs=1e-6)
    assert tuned.gain == pytest.approx(df["kp_max"].min(), rel=1e-12)
    # loop gain grows with P_SR (G_Q ~ P_SR), so the binding point is at 20 MPa
    assert b["psr"] == 20e6


def test_tuned_gain_relinearised_at_that_gain(tuned):
    """Re-trim and re-linearise the binding point with kp = gain: same margins."""
    b = tuned.binding
    eha = ehsvctl.EHA(b["model"], kp=tuned.gain)
    op = trim(eha, com=b["com"], load=b["load"], psr=b["psr"], v=b["v"])
    m = loop_metrics(loop_transfer(eha, op, warn=False))
    assert m.pm_deg == pytest.approx(b["pm_deg"], abs=1e-6)
    assert m.gm_db == pytest.approx(b["gm_db"], abs=1e-6)


def test_bandwidth_grows_with_gain_up_to_the_limit(tuned):
    worst = tuned.bandwidth_scan["worst_bandwidth"]
    assert all(b2 > b1 for b1, b2 in itertools.pairwise(worst))
    kp0 = tuned.to_pandas()["bandwidth"].min()
    assert tuned.gain > tuned.kp0 and kp0 > 0


def test_verification_by_nonlinear_simulation(tuned):
    v = tuned.verification["C5"]["seed"]
    assert "error" not in v
    assert 0.0 <= v["overshoot_pct"] < 20.0
    # lower bound from the rate-limited first step alone: 20 mm slewed at the
    # no-load speed G_Q x_SM / A = 0.19 m/s leaves a ramp error of RMS
    # 0.02 sqrt(0.105 / (3 * 1.2)) = 3.4 mm over 1.2 s, 11 % of the 30 mm excursion
    assert 11.0 < v["tracking_nrmse"] < 30.0
    from ehsvctl.linear.tune import verify_gain

    base = verify_gain(tuned.params, tuned.kp0, ("C5",))["C5"]
    assert v["tracking_nrmse"] <= base["tracking_nrmse"]
    d = tuned.to_dict()
    assert d["gain"] == tuned.gain and len(d["points"]) == 12


def test_no_feasible_gain_names_the_point():
    env = Envelope(psr=(20e6,), load=(0.0,), models=("C5",), **dict(RIGID_ENV, speed=(0.25,)))
    with pytest.raises(ValueError, match=r"no feasible gain: envelope point C5 P_SR=20 MPa"):
        tune_gain(envelope=env, verify=False, kp_range=(50.0, 1e3))


def test_modal_response_defective_system_with_integrator():
    """A repeated pole (critically damped spool, zeta = 1) makes A defective; the
    direct-solve path must match python-control and give inf on the s = 0 pole."""
    import control as ct

    from ehsvctl.linear.analysis import modal_response

    G = ct.tf([1.0], [1.0, 2.0, 1.0, 0.0])  # 1 / (s (s + 1)^2): defective after ss()
    H = modal_response(ct.ss(G))
    s = np.array([0.5j, 2j, 10j])
    assert np.allclose(H(s), [complex(G(si)) for si in s], rtol=1e-9)
    assert not np.isfinite(H(np.array([0j]))[0])


@pytest.mark.parametrize("kw", [dict(plant="rigid"), dict(plant="compressible")])
def test_tune_handles_defective_and_compressible_loops(kw):
    """Both used to crash in the bandwidth scan (singular solve at s = 0); zeta_sv = 1
    makes the spool pair a defective double pole."""
    env = Envelope(psr=(20e6,), models=("C5",), beta=(1.0,), **RIGID_ENV)
    res = tune_gain(ehsvctl.EHAParams(zeta_sv=1.0), envelope=env, verify=False, **kw)
    b = res.binding
    assert np.isfinite(res.gain) and res.gain > 0
    assert b["gm_db"] >= 6.0 - 1e-6 and b["pm_deg"] >= 45.0 - 1e-6


@pytest.mark.parametrize("k", [1e-2, 1.0, 300.0])
def test_bandwidth_below_the_frequency_grid_is_not_clipped(k):
    """L0 = 1/(s (s + 100)): the grid starts at 1 rad/s, while k = 0.01 puts the
    closed-loop -3 dB point near k/100 = 1e-4 rad/s.  It used to be clipped to the
    grid's first point, which flattened the tuner's bandwidth scan."""
    L0 = ct.tf([1.0], [1.0, 100.0, 0.0])
    ref = ct.bandwidth(ct.feedback(k * L0, 1))
    assert bandwidth_vs_gain(L0, [k])[0] == pytest.approx(ref, rel=1e-6)


def test_regularised_friction_tuning_reaches_the_point_limits():
    """With stick points linearised by their tanh slope the tuned gain is still the
    smallest per-point limit (it was 1.45 A/m when the stick bandwidths were clipped)."""
    env = Envelope(**RIGID_ENV)
    res = tune_gain(
        friction="regularised", envelope=env, verify=False, plant="rigid", pressure_feedback=False
    )
    assert res.gain == pytest.approx(min(p["kp_max"] for p in res.points), rel=1e-6)


_HAND_LOOPS = [
    L1,
    0.01 * L1,
    ct.tf([50.0, 100.0], [1.0, 3.0, 0.0, 0.0]),  # type 2, lead: PM only
    ct.tf([2.0e4], [1.0, 0.4, 1.0e4]) * ct.tf([1.0], [1.0, 1.0, 0.0]),  # lightly damped mode
]


@pytest.mark.parametrize("L", _HAND_LOOPS)
def test_margins_from_the_frequency_response_equal_python_controls_polynomial_ones(L):
    """stability_margins (frequency response, no polynomial) = python-control's "poly"
    margins on well-conditioned hand-made loops, computed without slycot."""
    from _slycot import no_slycot

    from ehsvctl.linear.analysis import stability_margins

    with no_slycot():
        ref = ct.stability_margins(L, returnall=True)
    got = stability_margins(L, returnall=True)
    inside = np.asarray(ref[3]) < 1e4  # phase crossovers within the loops' band
    for k, sel in ((0, inside), (3, inside), (1, slice(None)), (4, slice(None))):
        want = np.sort(np.asarray(ref[k], float)[sel])  # GM, PM, their frequencies
        np.testing.assert_allclose(np.sort(got[k]), want, rtol=1e-7)
    assert float(np.min(got[2])) == pytest.approx(float(np.min(ref[2])), rel=1e-6)
