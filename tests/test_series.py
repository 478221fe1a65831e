"""Scenarios from sampled series: interpolation, jumps, TOML, CSV, simulation.

The simulator's piecewise-linear inputs are checked against an independent
integration: the hand-written numpy C5 right-hand side of benchmarks/_baseline.py
under scipy's Radau, restarted at every sample time, with the inputs read off
the scenario at each instant.
"""

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

import ehsvctl
from ehsvctl import Scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _baseline

RAMP = Scenario(
    com=[(0.0, 0.0), (0.05, 0.0), (0.25, 0.02), (0.4, 0.015)],
    load=[(0.0, 0.0), (0.1, 0.0), (0.1, 6000.0), (0.5, 6000.0)],  # a jump at 0.1 s
    psr=[(0.0, 20e6), (0.2, 20e6), (0.3, 7e6), (0.45, 18e6)],
    t_end=0.5,
    interp="linear",
)


def test_linear_values_slopes_and_jumps():
    sc = RAMP
    assert sc.value("com", 0.15) == pytest.approx(0.01)  # halfway up 0 -> 20 mm
    assert sc.slope("com", 0.15) == pytest.approx(0.1)  # 20 mm / 0.2 s
    assert sc.value("com", 0.49) == pytest.approx(0.015)  # held after the last sample
    assert sc.slope("com", 0.49) == 0.0
    assert sc.value("load", 0.0999) == 0.0 and sc.value("load", 0.1) == 6000.0  # right limit
    assert sc.value("psr", 0.25) == pytest.approx(13.5e6)
    assert sc.switch_times == (0.1,)  # only the jump is a discontinuity
    assert sc.knots == (0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.45)
    np.testing.assert_allclose(sc.inputs_at(np.array([0.25, 0.3]))["psr"], [13.5e6, 7e6])


def test_step_and_linear_mixed_per_signal():
    sc = Scenario(
        com=[(0.0, 0.0), (0.1, 0.01)],
        load=[(0.0, 0.0)],
        psr=[(0.0, 20e6), (0.2, 10e6)],
        t_end=0.3,
        interp={"psr": "linear"},
    )
    assert sc.interp == ("step", "step", "linear")
    assert sc.value("com", 0.05) == 0.0  # steps hold
    assert sc.value("psr", 0.1) == pytest.approx(15e6)
    assert sc.switch_times == (0.1,)


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(psr=[(0.0, 2e7), (0.1, 2e7), (0.1, 1e7), (0.1, 5e6)]), "three times"),
        (dict(psr=[(0.0, 2e7), (0.2, 2e7), (0.1, 1e7)]), "decrease at entry 2"),
        (dict(interp="cubic"), "interp='cubic'; allowed: step, linear"),
        (dict(interp={"speed": "linear"}), "unknown signal"),
    ],
)
def test_bad_series(kw, words):
    base = dict(com=[(0.0, 0.0)], load=[(0.0, 0.0)], psr=[(0.0, 2e7)], t_end=1.0)
    if "psr" in kw:
        base["interp"] = "linear"
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Scenario(**{**base, **kw})


def test_toml_round_trip_keeps_series(tmp_path):
    path = tmp_path / "s.toml"
    RAMP.to_toml(path)
    text = path.read_text()
    assert 'interp = "linear"' in text
    assert Scenario.from_toml(path) == RAMP
    with pytest.raises(ValueError, match="keys points"):
        Scenario.from_dict(
            dict(t_end=1.0, com={"interp": "linear"}, load=[[0.0, 0.0]], psr=[[0.0, 2e7]])
        )


def test_constant_series_give_the_step_result_bit_for_bit():
    """A linear signal with zero slope takes the constant-input path: same bits."""
    sc = ehsvctl.seed_scenario()
    as_series = Scenario(
        com=sc.com,
        load=sc.load,
        psr=[(0.0, 20e6), (0.35, 20e6), (0.35, 12e6), (0.45, 12e6), (0.45, 20e6)],
        t_end=sc.t_end,
        interp={"psr": "linear"},
    )
    assert as_series.switch_times == sc.switch_times
    a, b = (ehsvctl.EHA("C5").simulate(s) for s in (sc, as_series))
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["p12"], b["p12"])


def _radau_reference(eha, sc, grid):
    """x_J by scipy Radau on the hand-written rhs, restarted at every sample time."""
    from scipy.integrate import solve_ivp

    rhs = _baseline.make_numpy_rhs(eha)
    y, _ = eha.initial_state(sc.x0, 0.0, float(sc.value("psr", 0.0)))
    cuts = sorted({0.0, *sc.switch_times, *sc.knots, sc.t_end})
    out = np.empty_like(grid)
    for a, b in itertools.pairwise(cuts):
        sel = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        tm = 0.5 * (a + b)
        slope = [float(sc.slope(n, tm)) for n in ("com", "load", "psr")]
        base = [
            float(sc.value(n, tm)) - s * tm
            for n, s in zip(("com", "load", "psr"), slope, strict=True)
        ]

        def f(t, yy, base=base, slope=slope):
            return rhs(t, yy, *(c + s * t for c, s in zip(base, slope, strict=True)))

        sol = solve_ivp(f, (a, b), y, method="Radau", t_eval=grid[sel], rtol=1e-9, atol=1e-11)
        assert sol.success, sol.message
        out[sel] = sol.y[3] * eha.x_scale()[3]
        y = sol.y[:, -1]
    return out


@pytest.mark.parametrize("solver", ["auto", "rosenbrock"])
def test_ramps_match_an_independent_integration(solver):
    eha = ehsvctl.EHA("C5")
    res = eha.simulate(RAMP, solver=solver, rtol=1e-8, atol=1e-10)
    ref = _radau_reference(eha, RAMP, res.t)
    assert np.max(np.abs(res["x"] - ref)) < 2e-8  # m, on a 20 mm move
    # the recorded inputs are the series themselves
    np.testing.assert_allclose(res["psr"], RAMP.value("psr", res.t), rtol=1e-12)
    np.testing.assert_allclose(res["com"], RAMP.value("com", res.t), atol=1e-15)


def test_hf_dae_follows_a_supply_ramp():
    """IDAS with time-dependent inputs: HF under a supply ramp to below stall is
    pushed back, and its P12 stays on the valve law at the ramped P_SR."""
    res = ehsvctl.EHA("HF").simulate(RAMP)
    hf = ehsvctl.valve("HF")
    p12 = hf.p12(res["xs"], ehsvctl.EHAParams().area * res["v"], res["psr"])
    np.testing.assert_allclose(res["p12"], p12, atol=2e-3 * 20e6)
    assert res["v"][(res.t > 0.3) & (res.t < 0.32)].min() < -1e-3  # 7 MPa: below stall


def _csv(tmp_path, text, name="in.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_loads_measured_inputs(tmp_path):
    t = np.linspace(0.0, 0.4, 81) + 12.5  # a log that does not start at 0
    com = 0.01 * np.sin(2 * np.pi * 3 * (t - 12.5))
    rows = "\n".join(
        f"{a:.6f},{c:.9f},{500.0:.1f},{2e7:.1f},{0.002:.4f}" for a, c in zip(t, com, strict=True)
    )
    path = _csv(tmp_path, "# bench log\nt [s],com [m],load,psr [Pa],x\n" + rows + "\n")
    sc = Scenario.from_csv(path)
    assert sc.interp == ("linear",) * 3 and sc.t_end == pytest.approx(0.4)
    assert sc.x0 == 0.002  # the measured start position
    assert sc.value("com", 0.1) == pytest.approx(0.01 * np.sin(2 * np.pi * 0.3), abs=2e-9)
    res = ehsvctl.EHA("C5").simulate(sc)
    assert res.t[-1] == pytest.approx(0.4) and np.all(np.isfinite(res["x"]))


@pytest.mark.parametrize(
    "text, words",
    [
        ("t,com,load\n0,0,0\n0.1,0,0\n", r"missing column\(s\) psr; required: t \[s\], com \[m\]"),
        ("t,com,load,psr\n0,0,0,2e7\n0.2,0,0,2e7\n0.1,0,0,2e7\n", "line 4: column t decreases"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,0,0,2e7\n0.1,0,0,2e7\n0.1,0,0,2e7\n", "three times"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,0,nan,2e7\n0.2,0,0,2e7\n", "line 3: column load is nan"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,0,,2e7\n", "line 3: column load is empty"),
        ("t,com,load,psr\n0,0,0,20\n0.1,0,0,12\n", "column psr peaks at 20 Pa.*MPa or bar"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,20,0,2e7\n", "line 3: column com = 20 m .*mm"),
        ("t,com,load,psr [MPa]\n0,0,0,20\n0.1,0,0,20\n", r"psr is in \[MPa\]; give it in SI"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,abc,0,2e7\n", "line 3: column com value 'abc'"),
        ("t,com,load,psr\n0,0,0,2e7\n0.1,0,0,-1\n", "line 3: column psr = -1 Pa is not"),
        ("t,com,load,psr\n0,0,0,2e7\n", "1 data row"),
    ],
)
def test_csv_errors_name_column_and_line(tmp_path, text, words):
    with pytest.raises(ValueError, match=words):
        Scenario.from_csv(_csv(tmp_path, text))
