"""C5LQ: its equations by hand, its rating, what it measures, and its targets against HF.

The property tests it shares with the other compact laws (odd symmetry,
monotonicity, finite Jacobians, water hammer, flow form) are in test_valves.py,
the 81-case and compressible grids in test_robustness.py.
"""

import math
import warnings

import numpy as np
import pytest

import ehsvctl
from ehsvctl.metrics import nrmse
from ehsvctl.twin import MapData, ModelErrorWarning, fit, heldout_family, run_family
from ehsvctl.valves.c5lq import RATED_OPENING, RATED_SUPPLY, TURBULENT_SHARE

LPM = 1 / 6e4


def _by_hand(x, q, psr, xss=1e-4, gpq=7.4e11, clk=2e-13, lap=1.033, edge=0.258):
    """The module docstring's equations in plain floats (an independent transcription)."""

    def sp(u, e):
        return 0.5 * (u + math.sqrt(u * u + e * e))

    def per_opening(d, r1, r2):
        return 2 * d / (r1 + math.sqrt(r1 * r1 + 4 * r2 * abs(d)))

    k = gpq * clk
    xe = max(abs(x), xss)
    pp = psr * x / (xe + k * xss)
    r1, r2 = (1 - TURBULENT_SHARE) * gpq * xss, TURBULENT_SHARE * (gpq * xss) ** 2 / 20e6
    # rating: no-load flow G_Q x_SM at x_SM = 5 x_SS and 20 MPa, leakage included
    d_r = 20e6 * 5 / (5 + k)
    o_r = (20e6 * 5 / gpq - clk * d_r) / per_opening(d_r, r1, r2)
    o = o_r * sp(abs(x) - lap * xss, edge * xss) / sp((5 - lap) * xss, edge * xss)
    r1x = r1 * o_r / o  # laminar coefficient per unit opening at this opening
    a = o + clk * r1x
    y = 2 * q / (a + math.sqrt(a * a + 4 * clk * r2 * abs(q)))
    return pp - r1x * y - r2 * y * abs(y)


@pytest.mark.parametrize(
    "x, q, psr",
    [(3e-4, 5e-5, 20e6), (-2e-4, 8e-5, 12e6), (5e-5, -1e-5, 20e6), (0.0, 2 * LPM, 20e6),
     (4e-4, -6e-5, 6e6), (1e-4, 1e-5, 1e3)],
)  # fmt: skip
def test_law_against_hand_transcription(x, q, psr):
    assert ehsvctl.valve("C5LQ").p12(x, q, psr) == pytest.approx(_by_hand(x, q, psr), rel=1e-12)


@pytest.mark.parametrize("lap, edge", [(1.033, 0.258), (0.0, 0.5), (1.8, 0.05)])
def test_rated_no_load_flow_is_the_seeds(lap, edge):
    """At P_n = 20 MPa and x_SM = 5 x_SS, P12 = 0 passes G_Q x_SM whatever the lap."""
    v = ehsvctl.valve("C5LQ", lap=lap, edge=edge)
    p = v.params
    x_sm = RATED_OPENING * p.xss
    g_q = RATED_SUPPLY / (p.gpq * p.xss)
    assert v.flow(x_sm, 0.0, RATED_SUPPLY) == pytest.approx(g_q * x_sm, rel=1e-12)


def test_dead_band_inside_the_lap():
    """Overlapped metering: at no load, x_S = 0.3 x_SS passes 17 % of G_Q x_S (most
    of it leakage; HF 14 %), C5 all of it."""
    x, g_q = 3e-5, 20e6 / (7.4e11 * 1e-4)
    lq, hf = (ehsvctl.valve(m).flow(x, 0.0, 20e6) for m in ("C5LQ", "HF"))
    assert ehsvctl.valve("C5").flow(x, 0.0, 20e6) == pytest.approx(g_q * x)
    assert 0.1 * g_q * x < lq < 0.25 * g_q * x
    assert 0.7 < lq / hf < 1.4


def test_flow_turns_quadratic_in_the_pressure_margin():
    """Open valve: doubling the metering drop (blocked-port pressure minus P12)
    multiplies the metering flow (flow minus leakage) by sqrt(2) less the 1 %
    laminar part, where C5's flow doubles (linear)."""
    x, psr = 5e-4, 20e6
    for name, clk, want in (("C5LQ", 2e-13, math.sqrt(2)), ("C5", 0.0, 2.0)):
        law = ehsvctl.valve(name)
        pp = law.p12(x, 0.0, psr)
        q4, q8 = (law.flow(x, pp - d, psr) - clk * d for d in (4e6, 8e6))
        assert q8 / q4 == pytest.approx(want, rel=0.01)


@pytest.mark.parametrize(
    "kw", [dict(), dict(lap=0.5, edge=0.1, gpq=5e11, clk=6e-13), dict(lap=0.0, edge=0.8, xss=8e-5)]
)
def test_characterise_measures_every_parameter(kw):
    """The virtual tests at the rated supply return C5LQ's own parameters,
    the two extras (lap, edge) from the no-load flow curve."""
    v = ehsvctl.valve("C5LQ", **kw)
    r = ehsvctl.characterise(v, x_max=RATED_OPENING * v.params.xss)
    p = v.params
    got = dict(xss=r.x_SS, gpq=r.G_PQ, clk=r.C_Lk, lap=r.lap, edge=r.edge)
    for name, val in got.items():
        assert val == pytest.approx(getattr(p, name), rel=1e-6, abs=1e-9), name
    # characterise's valve() rebuilds the law
    x = np.linspace(-5e-4, 5e-4, 11)
    np.testing.assert_allclose(r.valve("C5LQ").p12(x, 3e-5, 20e6), v.p12(x, 3e-5, 20e6), rtol=1e-6)


@pytest.fixture(scope="module")
def hf_load_flow():
    return MapData.load_flow("HF", psr=[6e6, 12e6, 20e6, 28e6])


def test_defaults_are_the_frozen_hf_fit(hf_load_flow):
    """lap and edge are HF's load-flow map fitted once (studies/c5lq_fit.py): refitting
    from elsewhere lands on the shipped defaults, and C5LQ's flow error is a
    fraction of C5's on that map."""
    start = ehsvctl.valve("C5LQ", lap=0.6, edge=0.6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no identifiability (nor data) warning...
        # ...but model error: a compact law fitted to HF cannot follow it exactly, so its
        # residuals are smooth along each curve by construction (not white)
        warnings.simplefilter("ignore", ModelErrorWarning)
        f = fit(hf_load_flow, start, ["lap", "edge"], space="flow")
    assert f.residual_analysis_["model_error"] and f.residual_analysis_["covariance"] == "hac"
    p = ehsvctl.valve("C5LQ").params
    assert f.params_["lap"] == pytest.approx(p.lap, rel=3e-3)
    assert f.params_["edge"] == pytest.approx(p.edge, rel=1e-2)
    for name in ("lap", "edge"):
        lo, hi = f.ci_[name]
        assert lo < getattr(p, name) < hi
    c5 = nrmse(ehsvctl.valve("C5").flow(hf_load_flow.xs, hf_load_flow.p12, hf_load_flow.psr),
               hf_load_flow.q)  # fmt: skip
    assert f.nrmse_after_["q"] < 0.2 * c5


def test_fig6_map_error_is_under_half_of_c5s():
    """Target: RMS of P12 - P12_HF over the Figure-6 grid (20 MPa) <= 1/2 of C5's."""
    m = ehsvctl.pressure_flow_map(["HF", "C5", "C5LQ"], psr=20e6)
    err = {k: float(np.sqrt(np.mean((m.p12[k] - m.p12["HF"]) ** 2))) for k in ("C5", "C5LQ")}
    assert err["C5LQ"] <= 0.5 * err["C5"]


def test_seed_bench_error_is_under_half_of_c5s():
    """Target: seed bench, x_J NRMSE against HF <= 1/2 of C5's; the over-stall
    recession (seed section 7) moves toward HF's speed."""
    b = ehsvctl.run_bench(models=["C5", "C5LQ"], progress=False)
    w = b.nrmse_wide()["x"]
    assert w["C5LQ"] <= 0.5 * w["C5"]

    def steady(m):
        g = b.model(m)
        return g[(g.t >= 0.43 - 1e-9) & (g.t <= 0.45 + 1e-9)].v.mean()

    assert abs(steady("C5LQ") - steady("HF")) < 0.5 * abs(steady("C5") - steady("HF"))


@pytest.mark.slow
def test_heldout_family_mean_error_is_under_half_of_c5s():
    """Target: mean x_J NRMSE over the held-out family (8 scenarios x 3 masses) <= 1/2 of C5's."""
    df = run_family(["C5", "C5LQ"], heldout_family())
    x = df[df.signal == "x"].groupby("model").nrmse_pct.mean()
    assert len(df[df.signal == "x"]) == 2 * 24
    assert x["C5LQ"] <= 0.5 * x["C5"]


def test_closed_metering_passes_only_the_leakage():
    """At null the metering is shut (laminar conductance ~ o^2): the small-signal
    pressure-flow coefficient is 1 / C_Lk and the no-load flow gain K_P C_Lk,
    both as HF's (measured by characterise), where C5's are G_PQ / (1 + k) and G_Q."""
    lq, hf = ehsvctl.characterise("C5LQ"), ehsvctl.characterise("HF")
    # 1 / C_Lk = 5e12, less the 5 % conductance of the nearly shut metering edge
    assert 0.9 / 2e-13 < lq.K_PQ < 1 / 2e-13
    assert lq.K_PQ == pytest.approx(hf.K_PQ, rel=0.1)
    assert lq.K_Q == pytest.approx(hf.K_Q, rel=0.1)
    assert ehsvctl.characterise("C5").K_Q > 5 * hf.K_Q
