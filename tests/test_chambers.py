"""Compressible chambers against hand calculations: the oil spring of the jack.

dP1/dt = beta1 / V1 (q1 - A v),  dP2/dt = beta2 / V2 (A v - q2),
beta_k = beta_eff(P_k): the liquid-and-entrained-air modulus at the chamber's
absolute pressure (hand formula in ``test_fluid.beta_mix_hand``),
V1 = V_dead + A (x - x_min),   V2 = V_dead + A (x_max - x);
blocked valve: hydraulic stiffness k_h = A^2 (beta1/V1 + beta2/V2), natural
frequency w_h = sqrt(k_h / m) (defaults at mid-stroke, air-free: 268.3 rad/s, 42.7 Hz;
with the default 0.5 % air at the 10.3 MPa trim pressure: 267.5 rad/s).
"""

import math
import warnings

import numpy as np
import pytest
from test_fluid import beta_mix_hand

import ehsvctl
from ehsvctl.eha import components as cp
from ehsvctl.linear import LinearizationWarning, linearize, trim

P = ehsvctl.EHAParams()


def test_chamber_rate_hand_values():
    """beta / V (q_in -+ A v): chamber 1 fills with q_in and empties as the rod
    extends; chamber 2 (sign -1) is compressed by the extending rod."""
    q, v, vol = 1e-4, 0.1, 5e-5
    k = P.beta / vol
    assert cp.chamber_rate(q, v, vol, P, 1.0) == pytest.approx(k * (q - P.area * v), rel=1e-15)
    assert cp.chamber_rate(q, v, vol, P, -1.0) == pytest.approx(k * (q + P.area * v), rel=1e-15)
    # 1 L/min into 20 cm^3 at rest: 1.2e9 / 2e-5 * 1.6667e-5 = 1e9 Pa/s
    assert cp.chamber_rate(1 / 60000, 0.0, 2e-5, P, 1.0) == pytest.approx(1e9, rel=1e-12)


def _lin(eha, op, loop="open"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        return linearize(eha, op, loop=loop, units="physical")


@pytest.mark.parametrize("x0", [0.0, 0.03])
def test_hf_chamber_rows_are_the_oil_spring(x0):
    """Linearised HF with chambers, friction off, holding at x0: the pressure rows'
    velocity entries are -beta1 A / V1 and +beta2 A / V2 (beta_k the mixture modulus
    at the trimmed chamber pressure), the jack row's pressure entries +-A / m (hand,
    from the chamber volumes at x0)."""
    eha = ehsvctl.EHA("HF", compressible=True, f_static=0.0, f_dynamic=0.0)
    op = trim(eha, com=x0)
    sys = _lin(eha, op, loop="closed")
    s = {n: k for k, n in enumerate(sys.state_labels)}
    v1, v2 = P.chamber_volumes(x0)
    b1, b2 = beta_mix_hand(op["p1"]), beta_mix_hand(op["p2"])
    assert 0.99 * P.beta < min(b1, b2) <= max(b1, b2) < P.beta  # 10.3 MPa: a little air
    A = sys.A
    assert A[s["p1"], s["v"]] == pytest.approx(-b1 * P.area / v1, rel=1e-9)
    assert A[s["p2"], s["v"]] == pytest.approx(b2 * P.area / v2, rel=1e-9)
    assert A[s["v"], s["p1"]] == pytest.approx(P.area / P.mass, rel=1e-12)
    assert A[s["v"], s["p2"]] == pytest.approx(-P.area / P.mass, rel=1e-12)


@pytest.mark.parametrize("law, rel", [("HF", 1e-3), ("C5", 5e-3)])
def test_hydraulic_natural_frequency_of_the_blocked_jack(law, rel):
    """Valve held at null (loop open, err = 0), friction off, mid-stroke: the
    jack-on-oil-spring pole pair sits at w_h = sqrt(A^2 (beta1/V1 + beta2/V2) / m),
    beta_k the mixture modulus at the trimmed chamber pressures (P_R + P_SR / 2 =
    10.3 MPa: 0.9944 beta, so 267.5 rad/s against 268.3 air-free; C5 measured within
    0.5 %): the valve's flow-pressure coefficient damps it and shifts it by well
    under 1 %."""
    eha = ehsvctl.EHA(law, compressible=True, f_static=0.0, f_dynamic=0.0)
    op = trim(eha)
    poles = _lin(eha, op).poles()
    v1, v2 = P.chamber_volumes(0.0)
    assert math.sqrt(P.beta * P.area**2 * (1 / v1 + 1 / v2) / P.mass) == pytest.approx(
        268.3, rel=1e-3
    )
    b1, b2 = beta_mix_hand(op["p1"]), beta_mix_hand(op["p2"])
    assert op["p1"] == pytest.approx(10.3e6, rel=1e-3)  # both laws: P_R + P_SR / 2
    w_h = math.sqrt(P.area**2 * (b1 / v1 + b2 / v2) / P.mass)
    assert w_h == pytest.approx(267.5, rel=1e-3)
    osc = poles[np.abs(poles.imag) > 1.0]
    k = np.argmin(np.abs(np.abs(osc) - w_h))
    assert abs(osc[k]) == pytest.approx(w_h, rel=rel)
    assert -osc[k].real / abs(osc[k]) < 0.5  # a damped oscillation, not overdamped
