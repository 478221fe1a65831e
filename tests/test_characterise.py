"""Virtual valve tests: round trips, hand values, identifiability, bad input."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ehsvctl
from ehsvctl import characterise
from ehsvctl.valves.c5 import ModelC5

PSR = 20e6
# Two parameter sets: the seed's (section 6) and a different, leakier valve.
SETS = [dict(xss=1e-4, gpq=7.4e11, clk=2e-13), dict(xss=6e-5, gpq=3e11, clk=1.2e-12)]
# The tail model P_SR/P12 - 1 = a + b/|x| is exact for C1, C3 and C5 and the
# null slopes come from AD, so only floating-point rounding (the least-squares
# fit over ~100 tail points) separates the result from the truth.
RTOL = 1e-8


@pytest.mark.parametrize("name", ["C1", "C3", "C5"])
@pytest.mark.parametrize("pset", SETS)
def test_round_trip_identifiable_laws(name, pset):
    r = characterise(ehsvctl.valve(name, **pset), psr=PSR)
    assert r.x_SS == pytest.approx(pset["xss"], rel=RTOL)
    assert r.G_PQ == pytest.approx(pset["gpq"], rel=RTOL)
    assert r.C_Lk == pytest.approx(pset["clk"], rel=RTOL)
    assert r.G_P == pytest.approx(PSR / pset["xss"], rel=RTOL)
    assert r.G_Q == pytest.approx(PSR / pset["xss"] / pset["gpq"], rel=RTOL)
    assert r.saturates


@pytest.mark.parametrize("name", ["linear", "A", "C2"])
@pytest.mark.parametrize("pset", SETS)
def test_non_identifiable_laws_give_equivalent_leak_free_law(name, pset):
    law = ehsvctl.valve(name, **pset)
    r = characterise(law, psr=PSR)
    k = 0.0 if name == "linear" else pset["gpq"] * pset["clk"]  # linear ignores C_Lk
    # Only G_P/(1+k) and G_PQ/(1+k) are observable: the equivalent valve is leak-free.
    assert r.C_Lk == 0.0
    assert r.x_SS == pytest.approx(pset["xss"] * (1 + k), rel=RTOL)
    assert r.G_PQ == pytest.approx(pset["gpq"] / (1 + k), rel=RTOL)
    # ... and reproduces the original law everywhere on the envelope.
    xs, q = np.meshgrid(np.linspace(-5e-4, 5e-4, 41), np.linspace(-1e-4, 1e-4, 21))
    assert np.allclose(
        r.valve(name).p12(xs, q, PSR), law.p12(xs, q, PSR), rtol=1e-9, atol=1e-6 * PSR
    )
    assert r.saturates == (name == "C2")


def test_c2_leakage_really_is_invisible():
    """Two different C2 valves with the same G_P/(1+k), G_PQ/(1+k) test identically."""
    k = 7.4e11 * 2e-13
    a = characterise(ehsvctl.valve("C2"), psr=PSR)
    b = characterise(
        ehsvctl.valve("C2", xss=1e-4 * (1 + k), gpq=7.4e11 / (1 + k), clk=0.0), psr=PSR
    )
    for f in ("x_SS", "G_PQ", "C_Lk", "G_Q", "K_P", "K_PQ"):
        assert getattr(a, f) == pytest.approx(getattr(b, f), rel=1e-12, abs=1e-30)


def test_c5_seed_hand_values():
    r = characterise("C5", psr=PSR)
    k = 7.4e11 * 2e-13  # 0.148
    assert r.K_P == pytest.approx(PSR / (1e-4 * (1 + k)), rel=1e-12)  # 1.742e11 Pa/m
    assert r.K_PQ == pytest.approx(7.4e11 / (1 + k), rel=1e-12)
    assert r.G_Q == pytest.approx(2e11 / 7.4e11, rel=1e-12)  # 0.270 m^2/s
    assert r.tail_b == pytest.approx(k * 1e-4, rel=RTOL)  # fading leakage
    assert r.tail_a == pytest.approx(0.0, abs=1e-9)
    # Blocked port at x_SM = 5 x_SS: P_SR / (1 + k/5).
    assert r.p12_blocked[-1] == pytest.approx(PSR / (1 + k / 5), rel=1e-12)
    # Null test: water hammer beyond P_SR at the default q_max = 2 P_SR / K_PQ.
    assert r.q_null[-1] == pytest.approx(2 * PSR / r.K_PQ, rel=1e-12)
    assert r.p12_null[0] == pytest.approx(2 * PSR, rel=1e-9)
    assert r.q_leak is None and r.C_Lk_sr is None


def test_c1_saturated_level_gives_leakage():
    r = characterise("C1", psr=PSR)
    k = 7.4e11 * 2e-13
    assert np.max(r.p12_blocked) == pytest.approx(PSR / (1 + k), rel=1e-12)
    assert r.tail_a == pytest.approx(k, rel=RTOL) and r.tail_b == pytest.approx(0, abs=1e-15)
    # C1-C3 cap the null water hammer at their saturation level.
    assert np.max(np.abs(r.p12_null)) == pytest.approx(PSR / (1 + k), rel=1e-12)


@pytest.mark.parametrize("name", ["linear", "A", "C5"])
def test_no_load_flow_matches_flow_form(name):
    law = ehsvctl.valve(name, **SETS[1])
    r = characterise(law, psr=PSR, n=51)
    assert np.allclose(r.q_noload, law.flow(r.xs_noload, 0.0, PSR), rtol=1e-9, atol=1e-15)
    assert np.allclose(law.p12(r.xs_noload, r.q_noload, PSR), 0.0, atol=1e-6)


@pytest.mark.parametrize("name", ["C1", "C2", "C3"])
def test_no_load_flow_of_saturating_laws(name):
    """Root of sat(G_P x - G_PQ Q, .) = 0 is Q = G_P x / G_PQ, even at full opening."""
    r = characterise(name, psr=PSR, n=51)
    assert np.allclose(r.q_noload, 2e11 * r.xs_noload / 7.4e11, rtol=1e-9, atol=1e-15)
    assert r.G_Q == pytest.approx(2e11 / 7.4e11, rel=1e-9) and r.K_Q == pytest.approx(r.G_Q)


@pytest.mark.parametrize("psr", [12e6, 28e6])
def test_supply_pressure_scaling(psr):
    """x_SS, G_PQ, C_Lk are supply-independent in C5; G_P = P_SR / x_SS."""
    r = characterise("C5", psr=psr)
    assert r.x_SS == pytest.approx(1e-4, rel=RTOL)
    assert r.G_PQ == pytest.approx(7.4e11, rel=RTOL)
    assert r.C_Lk == pytest.approx(2e-13, rel=RTOL)
    assert r.G_P == pytest.approx(psr / 1e-4, rel=RTOL)
    assert r.psr == psr


class _LeakyC5(ModelC5):
    """C5 plus a supply-to-return flow peaked at null whose null value is
    C_Lk P_SR, the datasheet rating: the supply-flow path must recover C5."""

    def supply_flow(self, xs, q, psr):
        return self.params.clk * psr / (1 + (np.asarray(xs) / 2e-5) ** 2)


@pytest.mark.parametrize("pset", SETS)
def test_supply_leakage_path_round_trip(pset):
    r = characterise(_LeakyC5(**pset), psr=PSR, n=41)
    assert r.leak_test == "supply_flow"
    assert r.q_leak == pytest.approx(pset["clk"] * PSR, rel=1e-12)
    assert r.C_Lk_sr == pytest.approx(pset["clk"], rel=1e-12)
    # x_SS = P_SR/K_P - P_SR C_Lk/G_Q = x_SS (1 + k) - x_SS k
    assert r.x_SS == pytest.approx(pset["xss"], rel=1e-9)
    assert r.G_PQ == pytest.approx(pset["gpq"], rel=1e-9)
    assert r.C_Lk == pytest.approx(pset["clk"], rel=1e-12)


def test_supply_leakage_rating_differs_from_port_leakage():
    """A supply leakage of 3e-13 P_SR on the seed's C5: C_Lk follows the
    supply test and x_SS absorbs the rest of the null pressure gain."""

    class Leaky(ModelC5):
        def supply_flow(self, xs, q, psr):
            return 3e-13 * psr * np.ones_like(np.asarray(xs, dtype=float))

    r = characterise(Leaky(), psr=PSR, n=41)
    k_p = PSR / (1e-4 * (1 + 7.4e11 * 2e-13))
    assert r.C_Lk == pytest.approx(3e-13)
    assert r.x_SS == pytest.approx(PSR / k_p - PSR * 3e-13 / (2e11 / 7.4e11), rel=1e-9)


def test_outputs_and_plot():
    r = characterise(_LeakyC5(), psr=PSR, n=41)
    assert r.q_supply.shape == r.xs_blocked.shape and r.q_supply[20] == pytest.approx(4e-6)
    d = r.to_dict()
    assert {"G_P", "G_Q", "G_PQ", "x_SS", "C_Lk", "psr", "C_Lk_sr", "leak_test"} <= set(d)
    assert not any(isinstance(v, np.ndarray) for v in d.values())
    df = r.to_pandas()
    assert list(df.columns) == ["test", "xs", "q", "p12", "q_supply"]
    assert (df.test.value_counts() == 41).all() and len(df) == 123
    assert np.isfinite(df.loc[df.test == "blocked_port", "q_supply"]).all()
    fig = r.plot()
    assert len(fig.axes) == 4
    # The C5 overlay built from the equivalent parameters lies on the curve.
    x, y = fig.axes[0].lines[1].get_data()
    assert np.allclose(y, r.p12_blocked * 1e-6, rtol=1e-9)
    import matplotlib.pyplot as plt

    plt.close(fig)
    assert len(characterise("C1", n=21).plot().axes) == 3
    plt.close("all")


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(psr=0.0), "psr"),
        (dict(psr=-1e6), "psr"),
        (dict(psr=float("nan")), "psr"),
        (dict(psr=float("inf")), "psr"),
        (dict(x_max=0.0), "x_max"),
        (dict(x_max=float("nan")), "x_max"),
        (dict(q_max=-1.0), "q_max"),
        (dict(n=5), "n="),
        (dict(n=2.5), "n="),
    ],
)
def test_bad_input(kw, word):
    with pytest.raises(ValueError, match=word):
        characterise("C5", **kw)


def test_bad_valve():
    with pytest.raises(ValueError, match="unknown valve model 'C9'"):
        characterise("C9")
    with pytest.raises(ValueError, match="ValveLaw"):
        characterise(3.0)


def test_range_too_small_for_leakage_is_reported():
    """x_max below x_SS: the tail is unsaturated and cannot give C_Lk."""
    with pytest.raises(ValueError, match="x_max"):
        characterise("C5", x_max=5e-5)


def test_hf_characterisation():
    hf = ehsvctl.valve("HF")
    r = characterise(hf, psr=PSR)
    assert r.leak_test == "supply_flow" and r.q_leak > 0
    assert r.C_Lk == pytest.approx(r.q_leak / PSR)
    # HF's defaults are sized on the seed's section-6 valve (docs/hf.md): its
    # equivalent compact parameters land within 15 % of x_SS = 0.1 mm,
    # G_PQ = 7.4e11, C_Lk = 2e-13 (measured: -6 %, +7 %, +4 %).
    assert r.x_SS == pytest.approx(1e-4, rel=0.15)
    assert r.G_PQ == pytest.approx(7.4e11, rel=0.15)
    assert r.C_Lk == pytest.approx(2e-13, rel=0.15)
    assert r.G_Q == pytest.approx(2e11 / 7.4e11, rel=0.15)
    # The equivalent C5 matches the blocked-port null gain by construction.
    c5 = r.valve("C5")
    assert float(c5.jacobian_function(0.0, 0.0, PSR)[0]) == pytest.approx(r.K_P, rel=1e-9)
    # HF saturates towards P_SR at full opening and never exceeds it, blocked ports.
    assert r.saturates and np.all(np.abs(r.p12_blocked) <= PSR * (1 + 1e-9))
    assert r.p12_blocked[-1] > 0.99 * PSR
    # Water hammer: forcing flow through the closed valve exceeds P_SR.
    assert np.max(np.abs(r.p12_null)) > PSR
    # The no-load root really has P12 = 0 (HF's numpy closed form).
    assert np.allclose(hf.p12(r.xs_noload, r.q_noload, PSR), 0.0, atol=1e-6 * PSR)
    # Overlapped lands: the null flow gain is below the rated one.
    assert r.K_Q < 0.5 * r.G_Q


def test_hf_supply_dependence():
    """x_SS is nearly supply-independent (seed 4.1); the turbulent HF flow gain
    scales as sqrt(P_SR), so G_PQ = G_P/G_Q does too (the seed takes it constant)."""
    hi, lo = characterise("HF", psr=20e6, n=101), characterise("HF", psr=12e6, n=101)
    assert lo.x_SS == pytest.approx(hi.x_SS, rel=0.03)
    assert lo.G_Q / hi.G_Q == pytest.approx(np.sqrt(12 / 20), rel=0.03)


@pytest.mark.parametrize("lap", [0.0, -2e-5])
def test_critical_centre_hf_falls_back_to_tail(lap):
    """Open metering edges at null leak more than the C5 structure allows
    (Q_leak/P_SR > G_Q/K_P): C_Lk then comes from the blocked-port tail."""
    r = characterise(ehsvctl.valve("HF", lap_s=lap, lap_r=lap), psr=PSR, n=101)
    assert r.C_Lk_sr > r.G_Q / r.K_P
    assert r.leak_test == "blocked_tail" and "exceeds" in r.note
    assert r.x_SS > 0 and r.C_Lk >= 0
    # No dead band without overlap: the null flow gain is not below the rated one.
    assert r.K_Q > 0.5 * r.G_Q


@settings(max_examples=25, deadline=None)
@given(
    name=st.sampled_from(["C1", "C3", "C5"]),
    xss=st.floats(2e-5, 1.5e-4),
    gpq=st.floats(1e11, 5e12),
    k=st.floats(0.0, 0.5),
    psr=st.floats(3e6, 35e6),
)
def test_round_trip_property(name, xss, gpq, k, psr):
    """Any C1/C3/C5 valve whose tail (x_max/2 = 0.25 mm) is saturated,
    i.e. x_SS (1 + k) < 0.25 mm, is recovered; k = G_PQ C_Lk up to 0.5."""
    clk = k / gpq
    r = characterise(ehsvctl.valve(name, xss=xss, gpq=gpq, clk=clk), psr=psr, n=41)
    assert r.x_SS == pytest.approx(xss, rel=1e-7)
    assert r.G_PQ == pytest.approx(gpq, rel=1e-7)
    assert r.C_Lk == pytest.approx(clk, rel=1e-6, abs=1e-9 / gpq)
