"""Plausibility of the defaults against published servovalve practice (issue 8, item 6).

* EHSV dynamics: the servovalve's 90 deg phase frequency should be at least three
  times the load (hydraulic) resonance (Moog's sizing rule, Thayer, Moog TB 103).
* HF's near-zero-lap preset: a flight-control valve lapped close to zero (2 um
  underlap), with the seed valve's rated flow and a null flow gain of 100-200 % of
  it (data sheets: 50-200 %).
"""

import math

import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import linearize, trim
from ehsvctl.valves.hf_params import PRESETS, HFParams


def _phase_deg(H):
    return np.degrees(np.unwrap(np.angle(H)))


def test_valve_reaches_90_deg_beyond_three_times_the_hydraulic_mode():
    """Spool response x_S/i from the AD linearisation (open loop, C5 hold) against the
    hydraulic mode read from the compressible linear model's poles."""
    eha = ehsvctl.EHA("C5", compressible=True, f_static=0.0, f_dynamic=0.0)
    op = trim(eha, com=0.0, load=0.0, psr=20e6)
    sys = linearize(eha, op, loop="open", warn=False)
    G = sys[sys.output_labels.index("xs"), sys.input_labels.index("err")]
    w = np.logspace(1, 4.5, 4000)
    ph = _phase_deg(G(1j * w).ravel())
    w90 = w[np.argmax(ph <= ph[0] - 90.0)]
    # the lightly damped complex pair of the jack with the oil spring
    poles = sys.poles()
    pair = poles[(poles.imag > 1.0)]
    wh = np.abs(pair[np.argmin(-pair.real / np.abs(pair))])
    p = eha.params
    v = 2 * p.v_dead + p.area * (p.x_max - p.x_min)
    assert wh == pytest.approx(math.sqrt(4 * p.beta * p.area**2 / (v * p.mass)), rel=0.1)
    assert w90 >= 3.0 * wh
    assert w90 / (2 * math.pi) == pytest.approx(146.0, rel=0.02)  # docs/eha.md


def test_near_zero_lap_preset_keeps_rated_flow_and_loses_the_deadband():
    """Null leakage by hand: each side two equal edges in series, open by
    sp(2 um) = (2 + sqrt(5)) / 2 um = 2.118 um (opening regularisation 1 um), area
    w sqrt(sp^2 + c^2) = 8.42e-9 m^2; turbulent only, Q = 2 Cd A sqrt(P_SR / rho)
    = 1.576e-6 m^3/s; the laminar terms of the 2 um gaps take some of the drop."""
    seed = ehsvctl.characterise(ehsvctl.valve("C5"))
    default = ehsvctl.characterise(ehsvctl.valve("HF"))
    hf0 = ehsvctl.characterise(ehsvctl.valve("HF", **HFParams.preset("near-zero-lap")))
    assert hf0.G_Q == pytest.approx(seed.G_Q, rel=5e-3)  # rated no-load flow kept
    sp = 0.5 * (2e-6 + math.sqrt(4e-12 + 1e-12))
    turb = 2 * 0.61 * 2.89e-3 * math.hypot(sp, 2e-6) * math.sqrt(20e6 / 850.0)
    assert turb == pytest.approx(1.576e-6, rel=1e-3)
    assert 0.8 * turb < hf0.q_leak < turb
    # null flow gain: 0.13 G_Q inside the default 0.1 mm overlap; 100-200 % of G_Q for
    # the underlapped valve (2 G_Q for a sharp-edged underlap, less with the clearance)
    assert default.K_Q < 0.2 * default.G_Q
    assert 1.0 * hf0.G_Q <= hf0.K_Q <= 2.0 * hf0.G_Q
    assert hf0.x_SS < 0.02 * ehsvctl.valves.X_SM  # pressure saturates within 2 % of stroke


def test_near_zero_lap_null_flow_gain_follows_the_lap_not_the_regularisation():
    """With the edge annulus across the port width, the null flow gain rises with the
    underlap (overlap 1 um: far below G_Q; underlap 2 um: 1.37 G_Q; 5 um: towards the
    sharp-edged 2 G_Q) and hardly moves when the opening regularisation is 5 times
    narrower (the old full-circumference annulus made a 1 um overlap read 2.1 G_Q)."""
    pre = HFParams.preset("near-zero-lap")

    def ratio(lap, eps_c=0.5):
        law = ehsvctl.valve("HF", **{**pre, "lap_s": lap, "lap_r": lap, "eps_c": eps_c})
        c = ehsvctl.characterise(law)
        return c.K_Q / c.G_Q

    over, under2, under5 = ratio(1e-6), ratio(-2e-6), ratio(-5e-6)
    assert over < 0.5 < 1.0 < under2 < under5 < 2.0
    assert ratio(-2e-6, eps_c=0.1) == pytest.approx(under2, rel=0.05)


def test_presets_are_valid_parameter_sets_and_unknown_names_are_rejected():
    for name in PRESETS:
        HFParams(**HFParams.preset(name))
    d = HFParams.preset("near-zero-lap")
    d["lap_s"] = 1.0  # a copy: the registry is not changed
    assert PRESETS["near-zero-lap"]["lap_s"] == -2e-6
    with pytest.raises(ValueError, match="unknown HF preset 'zero'; allowed: near-zero-lap"):
        HFParams.preset("zero")


def test_bench_runs_with_the_preset_as_reference():
    b = ehsvctl.run_bench(
        models=["C5"], hf_params=HFParams.preset("near-zero-lap"), progress=False
    )
    assert b.run_info["parameters"]["valves"]["HF"]["lap_s"] == -2e-6
    assert b.run_info["parameters"]["valves"]["C5"]["xss"] == 1e-4  # compact laws untouched
