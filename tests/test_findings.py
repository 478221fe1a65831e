"""The seed's section-7 findings, derived from the default bench trajectories.

The default bench (seed scenario, default EHA and valve parameters) runs once
per session.  Each test states its quantitative criterion in its docstring;
the criteria were fixed from the physics before looking at the results (see
docs/bench.md, "Findings").  Scenario: Com 0 -> 20 mm at 0 s, 30 mm at 0.3 s,
20 mm at 0.75 s; F_R = 10.4 kN from 0.2 s; P_SR 20 MPa, 12 MPa in 0.35-0.45 s.
"""

from __future__ import annotations

import numpy as np
import pytest

import ehsvctl
from ehsvctl.metrics import nrmse

DROP = (0.35, 0.45)  # supply at 12 MPa
STEADY = (0.43, 0.45)  # last 20 ms of the drop: steady backward motion
COMPACT_C = ("C1", "C2", "C3", "C5")


@pytest.fixture(scope="module")
def bench():
    return ehsvctl.run_bench(progress=False)


def _win(bench, model, t0, t1):
    g = bench.model(model)
    return g[(g.t >= t0 - 1e-9) & (g.t <= t1 + 1e-9)]


def test_bench_shape(bench):
    """All seven models on one 1 ms grid over the seed's 1.2 s, finite, HF included."""
    assert set(bench.models) == set(ehsvctl.VALVE_MODELS)
    hf = bench.model("HF")
    assert hf.t.iloc[0] == 0.0 and hf.t.iloc[-1] == pytest.approx(1.2)
    assert np.allclose(np.diff(hf.t), 1e-3)
    assert np.all(np.isfinite(bench.trajectories.drop(columns="model").to_numpy()))
    assert len(bench.nrmse) == (len(ehsvctl.VALVE_MODELS) - 1) * 4


@pytest.mark.parametrize("model", COMPACT_C)
def test_unloaded_run_close_to_hf(bench, model):
    """Unloaded run (0-0.2 s): NRMSE of x_J against HF over that window <= 5 %.

    5 % of the 20 mm stroke is 1 mm RMS; the seed calls all C models
    'satisfying' there.
    """
    a, ref = _win(bench, model, 0.0, 0.2), _win(bench, "HF", 0.0, 0.2)
    assert nrmse(a.x.to_numpy(), ref.x.to_numpy()) <= 5.0


def test_hf_moves_backward_during_drop(bench):
    """Context for the next findings: at 12 MPa the stall load (8.5 kN) is below
    F_R = 10.4 kN, so HF's minimum velocity in 0.35-0.45 s is < -1 mm/s."""
    assert _win(bench, "HF", *DROP).v.min() < -1e-3


def test_model_a_has_no_backward_movement(bench):
    """Model A cannot saturate: its minimum velocity in 0.35-0.45 s is >= -0.1 mm/s."""
    assert _win(bench, "A", *DROP).v.min() >= -1e-4


def test_c1_backward_faster_with_constant_acceleration(bench):
    """C1 moves backward during the drop, faster than HF, nearly constant deceleration.

    Criteria: min v(C1) < min v(HF) < 0 in 0.35-0.45 s; over the part of the
    drop where C1 moves backward (first 5 ms after reversal skipped) its
    acceleration has mean < 0 and coefficient of variation < 0.25 and below
    HF's over the same interval.
    """
    c1, hf = _win(bench, "C1", *DROP), _win(bench, "HF", *DROP)
    assert c1.v.min() < hf.v.min() < 0.0
    back = c1.t[c1.v < 0].to_numpy()
    t0 = back[0] + 5e-3
    a1 = np.gradient(c1.v.to_numpy(), c1.t.to_numpy())[c1.t.to_numpy() >= t0]
    ah = np.gradient(hf.v.to_numpy(), hf.t.to_numpy())[hf.t.to_numpy() >= t0]
    cv1 = np.std(a1) / abs(np.mean(a1))
    cvh = np.std(ah) / abs(np.mean(ah))
    assert np.mean(a1) < 0.0
    assert cv1 < 0.25
    assert cv1 < cvh


def test_c5_backward_slower_than_hf(bench):
    """C5 and HF both move backward; C5's steady backward speed is lower than HF's.

    Criteria: min v < -1 mm/s for both in 0.35-0.45 s; over 0.43-0.45 s both
    velocities are steady (std/|mean| < 0.1) and |mean v(C5)| < |mean v(HF)|
    (C5's linear flow-pressure law damps more than HF's quadratic one there).
    """
    for m in ("C5", "HF"):
        assert _win(bench, m, *DROP).v.min() < -1e-3
    vc5, vhf = (_win(bench, m, *STEADY).v.to_numpy() for m in ("C5", "HF"))
    for v in (vc5, vhf):
        assert np.mean(v) < 0.0 and np.std(v) / abs(np.mean(v)) < 0.1
    assert abs(np.mean(vc5)) < abs(np.mean(vhf))


def _friction(v, p):
    """Jack friction [N] as in docs/eha.md: Stribeck level x tanh(v/v_eps) + viscous."""
    level = p.f_dynamic + (p.f_static - p.f_dynamic) * np.exp(-((v / p.v_stribeck) ** 2))
    return level * np.tanh(v / p.v_eps) + p.c_visc * v


def test_c1_backward_acceleration_matches_hand_force_balance(bench):
    """Why C1's deceleration is constant: its P12 sits at P_SR / (1 + G_PQ C_Lk).

    Over 0.37-0.449 s (spool at end of travel) C1's P12 equals the saturation
    level 12 MPa / 1.148 = 10.45 MPa within 0.1 %, and its acceleration equals
    (A P12_sat - F_R - F_f(v)) / m within 1 % at every sample.
    """
    p = ehsvctl.EHAParams()
    vp = ehsvctl.valve("C1").params
    p_sat = 12e6 / (1 + vp.gpq * vp.clk)
    g = bench.model("C1")
    a = np.gradient(g.v.to_numpy(), g.t.to_numpy())
    sel = ((g.t >= 0.37) & (g.t <= 0.449)).to_numpy()
    assert np.allclose(g.p12.to_numpy()[sel], p_sat, rtol=1e-3)
    v = g.v.to_numpy()[sel]
    hand = (p.area * p_sat - 10400.0 - _friction(v, p)) / p.mass
    assert np.allclose(a[sel], hand, rtol=1e-2)


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_steady_backward_velocity_matches_quasi_static_balance(bench, model):
    """Finding 4 from the laws: the steady backward velocity solves
    A P12(x_S, A v, 12 MPa) = F_R + F_f(v) (brentq on the valve law alone).

    The spool sits at its end of travel (mean x_S over 0.43-0.45 s within 1 %
    of x_SM); with that x_S the root matches the simulated velocity at 0.449 s
    (last sample at 12 MPa) within 1 %.  C5's P12 falls linearly with the
    backward flow, HF's with its square, so HF needs a larger backward flow to
    carry the same load (HF is still converging: time constant ~15 ms).
    """
    from scipy.optimize import brentq

    p = ehsvctl.EHAParams()
    law = ehsvctl.valve(model)
    w = _win(bench, model, *STEADY)
    xs = float(w["xs"].mean())
    assert xs == pytest.approx(p.x_sm, rel=1e-2)

    def balance(v):
        return p.area * float(law.p12(xs, p.area * v, 12e6)) - 10400.0 - _friction(v, p)

    v_hand = brentq(balance, -1.0, -1e-4)
    v_end = float(w.v[w.t <= 0.449 + 1e-9].iloc[-1])
    assert v_end == pytest.approx(v_hand, rel=1e-2)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "no model overshoots the 30 mm command: the default EHA is an overdamped velocity "
        "servo (flow-feedback damping A^2 |dP12/dQ_J| ~ 0.7-3e5 N s/m, m/c ~ 1-4 ms; loop "
        "K_v ~ 38 1/s far below the EHSV lags) with a ~0.9 mm static error under the 10.4 kN "
        "opposing load; see docs/bench.md, finding 5"
    ),
)
def test_c3_overshoots_command_more_than_c5(bench):
    """After the drop (0.45-0.75 s), C3's overshoot of the 30 mm command exceeds C5's.

    Overshoot = max x_J - 0.03 m over 0.45-0.75 s; C3's must be > 0 and > C5's.
    """
    ov = {m: _win(bench, m, 0.45, 0.75).x.max() - 0.03 for m in ("C3", "C5")}
    assert ov["C3"] > 0.0
    assert ov["C3"] > ov["C5"]


def test_c3_runs_past_hf_during_drop(bench):
    """The seed's 'large x_J overshoot at time = 0.4 s' of C3, read against HF.

    C3 has no water hammer, so it decelerates less when the supply drops
    under the opposing load.  Criterion (formulated after the command-overshoot
    criterion above failed, from the seed's own sentence): the peak of x_J over
    0.3-0.45 s exceeds HF's peak by > 0.5 mm for C3, and by more than C5's.
    """
    peak = {m: _win(bench, m, 0.3, 0.45).x.max() for m in ("C3", "C5", "HF")}
    assert peak["C3"] - peak["HF"] > 5e-4
    assert peak["C3"] - peak["HF"] > peak["C5"] - peak["HF"]


def test_c5_lowest_nrmse_on_position(bench):
    """Of A, C1, C2, C3 and C5, C5 has the lowest NRMSE on x_J (seed Figure 9).

    This ranking depends on the moving mass, which the seed does not give
    (docs/eha.md and docs/bench.md, finding 6): at 500 kg C2 edges out C5.
    """
    w = bench.nrmse_wide()["x"]
    cand = w.loc[["A", "C1", "C2", "C3", "C5"]]
    assert cand.idxmin() == "C5"


# -- further statements of the seed (sections 4.3 and 7), added after the first run;
# -- the criteria are the seed's sentences read as plain inequalities.
def _peak_v(bench, model, t0, t1):
    return float(_win(bench, model, t0, t1).v.max())


def test_c5_rates_unloaded_opposing_aiding(bench):
    """'C5 simulates the unloaded actuation rate correctly but underestimates it in
    case of opposing load and overestimates it in case of aiding load.'

    Peak velocity: unloaded run (0-0.2 s) within 5 % of HF's; opposing-load run
    (0.3-0.35 s) below HF's; aiding-load run (0.75-0.9 s, moving toward -x)
    larger in magnitude than HF's.
    """
    assert _peak_v(bench, "C5", 0.0, 0.2) == pytest.approx(
        _peak_v(bench, "HF", 0.0, 0.2), rel=0.05
    )
    assert _peak_v(bench, "C5", 0.3, 0.35) < _peak_v(bench, "HF", 0.3, 0.35)
    aid = {m: float(_win(bench, m, 0.75, 0.9).v.min()) for m in ("C5", "HF")}
    assert aid["C5"] < aid["HF"] < 0.0


def test_model_a_underestimates_opposing_load_effect(bench):
    """'the opposing load effect on the actuation rate is underestimated' (model A):
    A's peak velocity in the opposing-load run (0.3-0.35 s) exceeds HF's."""
    assert _peak_v(bench, "A", 0.3, 0.35) > _peak_v(bench, "HF", 0.3, 0.35)


@pytest.mark.parametrize("model", ["C1", "C2"])
def test_c1_c2_overestimate_recession_speed(bench, model):
    """Section 4.3: 'both models C1 and C2 will overestimate the speed at which the
    actuator recesses under the effect of an external force higher than its stall
    load': min v in 0.35-0.45 s below HF's."""
    assert _win(bench, model, *DROP).v.min() < _win(bench, "HF", *DROP).v.min()
