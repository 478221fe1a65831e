"""Physical plausibility (ehsvctl.plausibility) and valve laws finite for any finite input."""

import itertools
import json
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ehsvctl
from ehsvctl import EHA, Scenario, plausibility
from ehsvctl.eha.results import SimResult
from ehsvctl.valves import VALVE_MODELS


def _sc(load=0.0, psr=20e6, com=0.01, x0=0.0):
    return Scenario(com=[(0, com)], load=[(0, 0.0), (0.1, load)], psr=[(0, psr)], t_end=0.2, x0=x0)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(psr=15.0), r"scenario psr = 15 Pa is at or below the vapour pressure 2000 Pa"),
        (dict(psr=1e3), r"vapour pressure"),
        (dict(psr=-1.0), r"must be > 0 Pa"),  # the Scenario itself refuses it
        (dict(psr=1e12), r"above 51.75 MPa, the proof pressure"),
        (dict(load=1e12), r"load = 1e\+12 N exceeds 2.5 x the stall force A P_SR = 14100 N"),
        (dict(load=-35260.0), r"allowed \|F_R\| <= 35250 N"),
        (dict(com=0.06), r"leaves the stroke"),
        (dict(x0=-0.051), r"leaves the stroke"),
    ],
)
@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_inputs_outside_the_envelope_raise_saying_why(valve, kw, match):
    with pytest.raises(ValueError, match=match):
        EHA(valve).simulate(_sc(**kw))


def test_envelope_edges_are_accepted():
    """The documented limits themselves run and give valid results."""
    res = EHA("C5").simulate(_sc(load=35250.0, psr=20e6))
    assert res.valid
    res = EHA("C5").simulate(_sc(psr=plausibility.PSR_MAX))
    assert res.valid and res["psr"].max() == 1.5 * 34.5e6


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ehsvctl.trim(EHA("C5"), com=0.0, psr=15.0), "vapour pressure"),
        (lambda: ehsvctl.Envelope(psr=(1e3,)), "envelope psr = 1000 Pa"),
        (lambda: ehsvctl.pressure_flow_map(["C5"], psr=1e12), "psr = 1e\\+12 Pa"),
        (lambda: ehsvctl.characterise("C5", psr=15.0), "vapour pressure"),
        (lambda: ehsvctl.characterise("C5", n=10**7), r"n=10000000 is out of range"),
    ],
    ids=["trim", "envelope", "map", "characterise", "characterise-n"],
)
def test_every_entry_point_checks_the_envelope(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_sine_dwell_excursion_must_stay_in_the_stroke():
    eha = EHA("C5")
    op = ehsvctl.trim(eha, com=0.04)
    with pytest.raises(ValueError, match=r"sine dwell command 0.02 .. 0.06 m leaves the stroke"):
        ehsvctl.estimate_frequency_response(eha, op, [10.0], 0.02)


def _result(x, v=None, psr=20e6, load=0.0):
    t = np.linspace(0, 1, len(x))
    v = np.zeros_like(x) if v is None else v
    sig = dict(x=np.asarray(x, float), v=v, psr=np.full(len(x), psr), load=np.full(len(x), load))
    return SimResult(t=t, signals=sig, model="C5")


def test_overtravel_allowance_by_hand():
    """C5 at 20 MPa: blocked-port P12 at 1.01 x_SM is ~P_SR (x_S >> x_SS), so the push
    is A P_SR + |F_R|; allowed 2 (2 F / k + v sqrt(m / k)) + 5 w."""
    eha = EHA("C5")
    p = eha.params
    p12cap = float(np.max(np.abs(eha.valve.p12(1.01 * p.x_sm, 0.0, 20e6))))
    assert p12cap == pytest.approx(20e6, rel=0.05)  # 19.4 MPa: leakage keeps it below P_SR
    f = p.area * max(p12cap, 20e6) + 10e3
    hand = 2 * (2 * f / p.k_stop + 0.3 * math.sqrt(p.mass / p.k_stop)) + 5 * p.stop_width
    assert plausibility.overtravel_allowance(eha, 20e6, 10e3, 0.3) == pytest.approx(hand)
    # ~2 mm: twice (0.48 mm of spring under 24 kN + 0.52 mm of impact at 0.3 m/s) + 0.05 mm
    assert 2.0e-3 < hand < 2.1e-3


def test_results_beyond_the_stops_or_non_finite_are_flagged():
    eha = EHA("C5")
    p = eha.params
    allow = plausibility.overtravel_allowance(eha, 20e6, 0.0, 0.0)
    inside = _result([0.0, p.x_max + 0.5 * allow, 0.0])
    assert plausibility.check_result(inside, eha) == ()
    out = _result([0.0, p.x_max + 2 * allow, 0.0])
    (why,) = plausibility.check_result(out, eha)
    assert why.startswith("jack ") and "beyond the extended end stop at t = 0.5 s" in why
    far = _result([0.0, -10e3, 0.0])  # the issue's C5 run under 1e12 N: x_J = -10 km
    assert "beyond the retracted end stop" in plausibility.check_result(far, eha)[0]
    nan = _result([0.0, np.nan, 0.0])
    assert plausibility.check_result(nan, eha) == ("non-finite values in x",)


def test_a_normal_run_is_valid_and_says_so():
    res = EHA("HF").simulate()
    assert res.valid and res.invalid == ()


def test_flagged_bench_writes_flags_and_exits_2_unless_allowed(tmp_path, capsys, monkeypatch):
    real = EHA.simulate

    def flagged(self, *a, **k):
        res = real(self, *a, **k)
        if self.name == "C5":
            res.invalid = ("jack 12 mm beyond the retracted end stop (injected)",)
        return res

    monkeypatch.setattr(EHA, "simulate", flagged)
    from ehsvctl.cli import main

    for extra, code in (([], 2), (["--allow-invalid"], 0)):
        out = tmp_path / f"o{code}"
        with pytest.raises(SystemExit) as e:
            main(["bench", "--out", str(out), "--models", "C5", "--no-progress", *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == code
        assert len(err) == 1 and "invalid result" in err[0] and "model C5: jack 12 mm" in err[0]
        run = json.loads((out / "run.json").read_text())  # written, and flagged
        why = "jack 12 mm beyond the retracted end stop (injected)"
        assert run["validity"]["C5"] == dict(valid=False, reasons=[why])
        assert run["validity"]["HF"]["valid"] is True


def test_tune_flags_a_gain_set_by_the_kp_cap():
    # the rigid plant: at 0.3 MPa its loop gain is tiny and nothing but the cap limits
    # kp (the compressible plant's oil spring still binds there, at ~120 A/m)
    env = ehsvctl.Envelope(psr=(3e5,), load=(0.0,), speed=(0.0,))
    res = ehsvctl.tune_gain(envelope=env, verify=False, plant="rigid", pressure_feedback=False)
    assert res.gain == pytest.approx(1e3)  # the top of kp_range
    assert res.invalid and "set by the top of kp_range" in res.invalid[0]
    ok = ehsvctl.tune_gain(
        envelope=ehsvctl.Envelope(psr=(2e7,), load=(0.0,), speed=(0.0,)),
        verify=False,
        plant="rigid",
        pressure_feedback=False,
    )
    assert ok.invalid == ()


@pytest.mark.parametrize("kp_range", [(5, 1), (0, 1), (1, math.inf), ("a", 2), (1,)])
def test_kp_range_validated(kp_range):
    with pytest.raises(ValueError, match="kp_range"):
        ehsvctl.tune_gain(kp_range=kp_range, verify=False)


def test_run_json_records_command_options_and_file_hashes(tmp_path, capsys):
    import hashlib

    sc = tmp_path / "sc.toml"
    ehsvctl.seed_scenario().to_toml(sc)
    from ehsvctl.cli import main

    with pytest.raises(SystemExit):
        main(
            [
                "bench",
                "--out",
                str(tmp_path / "o"),
                "--models",
                "C5",
                "--no-progress",
                "--scenario",
                str(sc),
                "--keep-going",
            ]
        )
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    inv = run["invocation"]
    assert inv["command"][:2] == ["ehsvctl", "bench"] and "--keep-going" in inv["command"]
    assert inv["options"]["keep_going"] is True and inv["options"]["solver"] == "auto"
    assert inv["options"]["jit"] is False and inv["options"]["max_time"] == 600.0
    digest = hashlib.sha256(sc.read_bytes()).hexdigest()
    assert inv["files"]["scenario"]["sha256"] == digest
    assert run["inputs"]["scenario"]["sha256"] == digest  # the API records it too


# -- valve laws: finite, right sign, for any finite input; unchanged inside the envelope

MAGS = [0.0, 1e-300, 1e-12, 1e-6, 1e-4, 1e-3, 1.0, 1e3, 1e12, 1e100, 1e200, 1e300, 1.7e308]
VALS = sorted({s * m for m in MAGS for s in (1, -1)})


def _exact_compact(law, xs, q, psr):
    """The compact law in exact rationals (independent of the float path)."""
    import copy
    from types import SimpleNamespace

    shadow = copy.copy(law)
    shadow.params = SimpleNamespace(**{k: Fraction(v) for k, v in law.params.to_dict().items()})
    return shadow.law(Fraction(xs), Fraction(q), Fraction(psr))


@pytest.mark.parametrize("name", [n for n in VALVE_MODELS if n != "HF"])
def test_compact_laws_finite_with_the_exact_sign_everywhere(name):
    law = ehsvctl.valve(name)
    grid = list(itertools.product(VALS, VALS, [2e3, 2e7, 1e100, 1.7e308]))
    xs, q, psr = (np.array(a) for a in zip(*grid, strict=True))
    y = law.p12(xs, q, psr)
    assert np.all(np.isfinite(y))
    for k in range(0, len(grid), 7):  # every 7th point against exact arithmetic
        exact = _exact_compact(law, xs[k], q[k], psr[k])
        assert y[k] == 0.0 or np.sign(y[k]) == np.sign(exact), grid[k]
        if abs(exact) > 1e-300:
            assert np.sign(y[k]) == np.sign(exact), grid[k]


def test_hf_finite_and_never_the_wrong_sign():
    """Quadrants where the sign is known: blocked ports sign(x_S); null spool -sign(Q_J);
    x_S and Q_J of opposite signs sign(x_S).  Never the opposite sign; zero only
    where P12 is below the float64 resolution of the port pressures (a tiny x_S
    beside a 0.1 mm lap, or a null spool at P_SR >= 1e100 Pa, where P1 - P2
    cancels), so the sign must be exact up to P_SR = 1e12 Pa."""
    hf = ehsvctl.valve("HF")
    grid = list(itertools.product(VALS, VALS, [2e3, 2e7, 1e12, 1e300, 1.7e308]))
    xs, q, psr = (np.array(a) for a in zip(*grid, strict=True))
    y = hf.p12(xs, q, psr)
    assert np.all(np.isfinite(y))
    want = np.where(q == 0, np.sign(xs), np.where(xs == 0, -np.sign(q), 0.0))
    want = np.where(np.sign(xs) == -np.sign(q), np.sign(xs), want)
    known = want != 0
    assert not np.any(np.sign(y[known]) == -want[known])
    big = known & (np.maximum(np.abs(xs), np.abs(q)) >= 1e-6) & (psr <= 1e12)
    assert np.all(np.sign(y[big]) == want[big])


def test_the_issue_cases():
    c5 = float(ehsvctl.valve("C5").p12(5e-5, 1e300, 20e6))
    hf = float(ehsvctl.valve("HF").p12(5e-5, 0.0, 1e300))
    assert math.isfinite(c5) and c5 < 0  # was -inf
    assert math.isfinite(hf) and hf > 0  # was 0.0
    # the same fraction of P_SR as at 1e50 Pa, where float64 still works
    ref = float(ehsvctl.valve("HF").p12(5e-5, 0.0, 1e50)) / 1e50
    assert hf / 1e300 == pytest.approx(ref, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    xs=st.floats(-5e-4, 5e-4),
    q=st.floats(-5e-4, 5e-4),
    psr=st.floats(2.1e3, 5e7),
    name=st.sampled_from(VALVE_MODELS),
)
def test_inside_the_envelope_values_are_bit_for_bit_the_law(xs, q, psr, name):
    law = ehsvctl.valve(name)
    a = np.array([xs, 0.0, -xs]), np.array([q, q, 0.0]), np.full(3, psr)
    y = law.p12(*a)
    raw = law._p12_closed(*a) if name == "HF" else law.law(*a)
    assert np.array_equal(y, np.asarray(raw, float))
