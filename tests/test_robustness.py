"""Robustness: the seed scenario completes for every model across a parameter grid.

Design.  The issue asks for moving mass x0.1 to x100, dry friction 0 to 2x,
loop gain x0.5 to x2 and the P_SR profile scaled 0.5x to 1.5x.  One run takes
~10 ms (HF ~25 ms) after a ~30 ms build, so instead of a covering design we run
the FULL factorial of each factor at its two extremes and its nominal value,
3^4 = 81 combinations x 7 models = 567 runs (~10-20 s on two cores).  The
corners matter: the stalls this bench had before (CVODES too-much-work at high
gain and low mass, repeated right-hand-side failures at high mass) appeared
only in combinations, never one factor at a time.

Each run must finish without a solver error and give finite trajectories that
stay physical: spool within its end of travel, current within the rated
current, jack within the stroke plus the end-stop compliance.

Compressible chambers (laws with a flow form) get a one-factor-at-a-time
design around the nominal point, since their extra pressure states make the
runs a little longer.
"""

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ehsvctl
from ehsvctl import EHA, VALVE_MODELS, EHAParams, Scenario, seed_scenario
from ehsvctl.plausibility import LOAD_STALL_MULTIPLE

P = EHAParams()
MASS = (0.1, 1.0, 100.0)
FRICTION = (0.0, 1.0, 2.0)
GAIN = (0.5, 1.0, 2.0)
PSR = (0.5, 1.0, 1.5)
FULL = list(itertools.product(MASS, FRICTION, GAIN, PSR))


def _eha(valve, mass, friction, gain, **kw):
    return EHA(
        valve,
        mass=P.mass * mass,
        f_static=P.f_static * friction,
        f_dynamic=P.f_dynamic * friction,
        kp=P.kp * gain,
        **kw,
    )


def _check(res, case):
    sig = res.to_pandas(extra=True)
    assert np.all(np.isfinite(sig.to_numpy())), case
    assert np.max(np.abs(res["xs"])) <= 1.01 * P.x_sm, case
    assert np.max(np.abs(res["i"])) <= P.i_rated * (1 + 1e-9), case
    # the stiff end-stop (1e8 N/m) allows a few mm under the heaviest impacts
    assert P.x_min - 5e-3 < np.min(res["x"]) and np.max(res["x"]) < P.x_max + 5e-3, case
    assert res.t[-1] == pytest.approx(1.2)
    assert res.valid, (case, res.invalid)  # ehsvctl.plausibility finds nothing to flag


@pytest.mark.slow
@pytest.mark.parametrize("valve", VALVE_MODELS)
def test_full_factorial_grid_completes(valve):
    base = seed_scenario()
    steps = []
    for mass, friction, gain, psr in FULL:
        res = _eha(valve, mass, friction, gain).simulate(base.scaled(psr=psr))
        _check(res, (valve, mass, friction, gain, psr))
        steps.append(res.stats["nsteps"])
    assert len(steps) == 81
    # no run needed anywhere near the step limit (a sign of chattering)
    assert max(steps) < 0.5 * 20000


ONE_FACTOR = [(1.0, 1.0, 1.0, 1.0)] + [
    tuple(level if k == j else 1.0 for k in range(4))
    for j, levels in enumerate((MASS, FRICTION, GAIN, PSR))
    for level in levels
    if level != 1.0
]


@pytest.mark.slow
@pytest.mark.parametrize("valve", ["linear", "A", "C5", "C5LQ", "HF"])
def test_compressible_one_factor_grid_completes(valve):
    base = seed_scenario()
    for mass, friction, gain, psr in ONE_FACTOR:
        res = _eha(valve, mass, friction, gain, compressible=True).simulate(base.scaled(psr=psr))
        _check(res, ("compressible", valve, mass, friction, gain, psr))


# -- random scenarios: switch times off the output grid, loads and supplies over the envelope


def _timeline(draw, lo, hi, t_end):
    n = draw(st.integers(1, 4))
    times = sorted({0.0, *(round(draw(st.floats(1e-3, t_end - 1e-3)), 5) for _ in range(n - 1))})
    return [(t, draw(st.floats(lo, hi))) for t in times]


@st.composite
def scenarios(draw):
    t_end = draw(st.floats(0.1, 0.8))
    psr = _timeline(draw, 3e6, 30e6, t_end)
    # loads inside the documented envelope: |F_R| <= 2.5 x A P_SR,max (ehsvctl.plausibility)
    cap = min(15e3, LOAD_STALL_MULTIPLE * P.area * max(v for _, v in psr))
    return Scenario(
        com=_timeline(draw, -0.045, 0.045, t_end),
        load=_timeline(draw, -cap, cap, t_end),
        psr=psr,
        t_end=t_end,
        x0=draw(st.floats(-0.04, 0.04)),
    )


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenarios())
def test_random_scenarios_complete(sc):
    """Random piecewise timelines (switch times off the 1 ms grid, |F_R| <= 15 kN
    and within the load envelope, P_SR 3-30 MPa, commands over the stroke): every
    run completes, physically, and is not flagged invalid."""
    for valve, comp in (("C1", False), ("C5", False), ("HF", False), ("C5", True)):
        res = EHA(valve, compressible=comp).simulate(sc)
        assert np.all(np.isfinite(res["x"])) and np.all(np.isfinite(res["p12"]))
        assert np.max(np.abs(res["xs"])) <= 1.01 * P.x_sm
        assert res.t[-1] == pytest.approx(sc.t_end)
        assert res.valid, res.invalid


def test_hf_supply_drop_under_load_restarts_consistently():
    """Regression (found by the random test): P_SR falling from 24.5 to 6.7 MPa
    under 8.8 kN made IDAS's consistent-initialisation fail when started from
    the previous segment's z; the valve's closed-form guess at the new P_SR
    fixes it."""
    sc = Scenario(
        com=[(0.0, 0.0)],
        load=[(0.0, 0.0), (0.03125, 8808.0), (0.125, 0.0), (0.25, 0.0)],
        psr=[(0.0, 24505616.0), (0.0625, 6671899.0), (0.25, 3000000.0)],
        t_end=0.5,
        x0=0.03125,
    )
    res = EHA("HF").simulate(sc)
    hf = EHA("HF").valve
    p12 = hf.p12(res["xs"], P.area * res["v"], res["psr"])
    np.testing.assert_allclose(res["p12"], p12, atol=2e-3 * 20e6)


def test_pressure_flow_map_sizes_are_capped_before_anything_is_computed():
    from ehsvctl.characterise import MAX_N
    from ehsvctl.maps import MAX_GRID

    with pytest.raises(ValueError, match=rf"xs has {MAX_N + 1} values; allowed at most {MAX_N}"):
        ehsvctl.pressure_flow_map(["C5"], xs=np.zeros(MAX_N + 1))
    with pytest.raises(ValueError, match=rf"q has {10**6} values; allowed at most {MAX_N}"):
        ehsvctl.pressure_flow_map(["C5"], q=range(10**6))
    with pytest.raises(ValueError, match=r"xs x q = 4000 x 4000 = 16000000 points per law; "
                       r"allowed at most 1e\+07"):  # fmt: skip
        ehsvctl.pressure_flow_map(["C5"], xs=np.linspace(-1e-4, 1e-4, 4000), q=np.zeros(4000))
    assert 4000 * 4000 > MAX_GRID
    m = ehsvctl.pressure_flow_map(["C5"], xs=np.linspace(-1e-4, 1e-4, 1000), q=np.zeros(1000))
    assert m.p12["C5"].shape == (1000, 1000)  # just below the cap: computed
