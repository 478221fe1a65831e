"""ehsvctl optimize: spec validation, the smooth margin conditions against their
geometry, derivatives against finite differences of independent computations,
the examples (shortened) re-checked, the output set and the CLI."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import casadi as ca
import control as ct
import numpy as np
import pytest

from ehsvctl.optimize import load_spec, optimize, spec_from_dict
from ehsvctl.optimize.margins import disk_disc, margin_disc

STUDIES = Path(__file__).resolve().parents[1] / "studies"
#: a short stepped scenario: one 5 mm step, a load step, no supply drop (0.25 s)
SHORT = dict(
    com=[[0.0, 0.005]], load=[[0.0, 0.0], [0.15, 3000.0]], psr=[[0.0, 20e6]], t_end=0.25, x0=0.0
)
#: two hold points and one moving point, one supply
SMALL_ENV = dict(psr=[20e6], load=[0.0], velocity=[0.0], position=[0.0, 0.9], beta=[1.0])


def _spec(**tables):
    base = dict(
        optimize=dict(valve="C5", objective="track_nrmse", starts=1),
        eha=dict(compressible=True),
        design=dict(kp={"range": [0.5, 10.0]}),
    )
    for k, v in tables.items():
        if v is None:
            base.pop(k, None)
        elif isinstance(v, dict) and k in base and k != "design":
            base[k] = {**base[k], **v}
        else:
            base[k] = v
    return base


# -- the spec ------------------------------------------------------------------------------
def test_the_issue_spec_loads():
    spec = load_spec(STUDIES / "optimize_gains_c5.toml")
    assert spec.valves == ("C5",) and spec.objectives == ("track_nrmse",)
    assert spec.free == ("kp", "k_pf", "w_pf")
    assert [(b.metric, b.lo) for b in spec.constraints] == [("gm_db", 6.0), ("pm_deg", 45.0)]
    env = spec.the_envelope()  # the tune envelope on the spec's valve law
    assert env.models == ("C5",) and len(env) == 72
    assert spec.design[2].scale == "log" and spec.design[1].scale == "linear"


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(bogus={}), "unknown table.*bogus"),
        (dict(optimize=dict(algo="x")), r"\[optimize\]: unknown key.*algo"),
        (dict(optimize=dict(objective="nope")), "unknown metric 'nope'"),
        (dict(optimize=dict(objective="back_travel")), "back_travel.*no smooth formulation"),
        (dict(optimize=dict(objective="gm_db")), "gm_db is a constraint only"),
        (dict(optimize=dict(objective="settling_time")), "settling_time is a constraint"),
        (dict(optimize=dict(sense="up")), r"sense = 'up'"),
        (dict(optimize=dict(valve="C9")), "C9"),
        (dict(design=dict(kp={"range": [0.5, 2e3]})), r"\[design\] kp.range.*\[0, 1000\]"),
        (dict(design=dict(kp={"range": [2.0, 1.0]})), r"\[design\] kp.range.*lo < hi"),
        (dict(design=dict(kp={"range": [1.0, 2.0], "start": 3.0})), r"kp.start = 3"),
        (dict(design=dict(compressible={"range": [0, 1]})), r"\[design\] compressible"),
        (dict(design=dict(kp={"rng": [1, 2]})), r"\[design\] kp: unknown key.*rng"),
        (dict(constraints=dict(gm_db={"min": 6.0})), "gm_db and pm_deg.*give both"),
        (dict(constraints=dict(x_max={"low": 1.0})), r"\[constraints\] x_max"),
        (dict(constraints=dict(x_max={"min": 2.0, "max": 1.0})), "min 2 > max 1"),
        (dict(eha=dict(kp=-1.0)), "kp"),
        (dict(eha=dict(bogus=1.0)), r"bogus.*\[eha\]"),
        (dict(envelope=dict(psr=[1e9])), "psr"),
    ],
)
def test_bad_specs_name_the_key(change, match):
    with pytest.raises(ValueError, match=match):
        spec_from_dict(_spec(**change), where="t.toml")


def test_wrong_types_are_type_errors():
    with pytest.raises(TypeError, match="starts"):
        spec_from_dict(_spec(optimize=dict(starts=2.5)), where="t.toml")
    with pytest.raises(TypeError, match=r"kp.range"):
        spec_from_dict(_spec(design=dict(kp={"range": ["a", 2.0]})), where="t.toml")


# -- the smooth margin conditions -----------------------------------------------------------
@pytest.mark.parametrize(("gm", "pm"), [(6.0, 45.0), (3.0, 30.0), (10.0, 60.0), (6.0, 70.0)])
def test_outside_the_disc_the_margins_hold(gm, pm):
    """Every unit-circle point and every negative real point outside the disc has
    PM >= pm and GM >= gm (both ways), read off the point itself."""
    c, r = margin_disc(gm, pm)
    th = np.linspace(-math.pi, math.pi, 20001)
    z = np.exp(1j * th)
    out = np.abs(z + c) >= r
    assert np.all(180.0 - np.abs(np.degrees(np.angle(z[out]))) >= pm - 1e-6)
    x = -np.logspace(-3, 3, 20001)
    out = np.abs(x + c) >= r
    assert np.all(np.abs(20 * np.log10(-x[out])) >= gm - 1e-6)
    # and the disc is no bigger than it must be on the gain-increase side (cos phi > a)
    a = 10 ** (-gm / 20)
    if math.cos(math.radians(pm)) - a >= 0.05:
        assert abs((c - r) - a) < 1e-12


def test_disk_disc_is_the_disk_margin_set():
    """On the disc's boundary |S - 1/2| = 1/alpha (S = 1/(1 + L)), control.disk_margins' set."""
    for alpha in (0.3, 0.8, 1.5):
        c, r = disk_disc(alpha)
        L = -c + r * np.exp(1j * np.linspace(0, 2 * math.pi, 50))
        S = 1.0 / (1.0 + L)
        np.testing.assert_allclose(np.abs(S - 0.5), 1.0 / alpha, rtol=1e-9)


def test_true_margins_of_a_hand_loop():
    """L = K / (s (s + 1) (s + 2)): phase crossover at sqrt(2) where |L| = K/6 (GM = 6/K);
    against python-control, which handles this small loop well."""
    from ehsvctl.optimize.truth import true_margins

    for K in (1.0, 2.0, 4.0):
        L = ct.ss(ct.tf([K], [1, 3, 2, 0]))
        gm, pm = true_margins(L, np.logspace(-3, 3, 3000))
        assert gm == pytest.approx(20 * math.log10(6.0 / K), abs=1e-8)
        ref = ct.stability_margins(L)
        assert pm == pytest.approx(ref[1], abs=1e-6)


def test_loop_graph_is_the_tuners_loop_algebra():
    """The NLP's loops on fixed plants equal LoopSet's numpy algebra (input loop)."""
    from ehsvctl.optimize.margins import LoopGraph
    from ehsvctl.optimize.plantgraph import fixed_plants

    spec = spec_from_dict(_spec(envelope=SMALL_ENV), where="t")
    _pts, ls = fixed_plants(spec)
    kp, kpf, wpf = 2.5, 3e-10, 60.0
    g = LoopGraph(ls.Hx, ls.Hp, ls.omega, kp, kpf, wpf)
    Lu = np.asarray(ca.evalf(g.Lu.re)) + 1j * np.asarray(ca.evalf(g.Lu.im))
    s = 1j * ls.omega
    np.testing.assert_allclose(Lu, kp * ls.Hx + kpf * s / (s + wpf) * ls.Hp, rtol=1e-12)


# -- derivatives ----------------------------------------------------------------------------
def test_trajectory_value_and_gradient():
    """The graph's track_nrmse equals the study metric of a plain simulation, and its
    gradient (CVODES sensitivities) matches central differences of plain simulations."""
    from ehsvctl.eha import EHA, EHAParams, Scenario
    from ehsvctl.optimize.problem import Problem
    from ehsvctl.study.metrics import METRICS

    sc = Scenario.from_dict(SHORT)
    spec = spec_from_dict(
        _spec(
            scenario=SHORT, design=dict(kp={"range": [0.5, 10.0]}, area={"range": [5e-4, 1e-3]})
        ),
        where="t",
    )
    pr = Problem(spec)
    F = ca.Function("F", [pr.z], [pr.objective, ca.jacobian(pr.objective, pr.z)])
    z = np.array([0.3, 0.4])
    f, J = (np.asarray(v, float).ravel() for v in F(z))

    def plain(zz):
        kp, area = (d.from_unit(float(u)) for d, u in zip(spec.design, zz, strict=True))
        p = EHAParams(compressible=True, kp=kp, area=area)
        res = EHA("C5", params=p).simulate(sc, dt=spec.dt, rtol=1e-9, atol=1e-11)
        return METRICS["track_nrmse"].fn(res)

    assert f[0] == pytest.approx(plain(z), rel=1e-4)
    h = 1e-4
    fd = [(plain(z + h * e) - plain(z - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(J, fd, rtol=2e-3)


def test_plant_responses_follow_the_design():
    """Trim + linearisation in the graph: at a design away from the start the response
    equals actuator_plant of a fresh trim, and its derivative equals the finite
    difference of fresh trims (implicit-function theorem through the rootfinder)."""
    from ehsvctl.linear.analysis import modal_response
    from ehsvctl.optimize.plantdesign import parametric_responses
    from ehsvctl.optimize.plantgraph import fixed_plants
    from ehsvctl.optimize.problem import Problem

    spec = spec_from_dict(
        _spec(
            optimize=dict(objective="area"),
            design=dict(area={"range": [5e-4, 1e-3]}),
            envelope=SMALL_ENV,
        ),
        where="t",
    )
    pr = Problem.__new__(Problem)
    pr.spec, pr.z = spec, ca.MX.sym("z", 1)
    pr.values = {"area": spec.design[0].from_unit(pr.z[0])}
    Hx, _Hp, omega = parametric_responses(pr)
    F = ca.Function("F", [pr.z], [Hx.re, Hx.im, ca.jacobian(ca.vec(Hx.re), pr.z)])

    def fresh(area):
        _pts, _ls = fixed_plants(spec, spec.params.replace(area=area))
        return np.array([modal_response(p.G[0, 0])(1j * omega) for p in _pts])

    z = 0.7
    area = spec.design[0].from_unit(z)
    re, im, dre = (np.asarray(v) for v in F(z))
    np.testing.assert_allclose(re + 1j * im, fresh(area), rtol=1e-6, atol=1e-12)
    h = 1e-5
    fd = (fresh(spec.design[0].from_unit(z + h)) - fresh(spec.design[0].from_unit(z - h))) / (
        2 * h
    )
    got = dre.reshape(re.shape, order="F")
    scale = np.abs(fd.real).max(axis=1, keepdims=True)
    np.testing.assert_allclose(got / scale, fd.real / scale, atol=2e-4)


# -- the examples, shortened ------------------------------------------------------------------
def _short(name, **over):
    data = tomllib.loads((STUDIES / name).read_text())
    for k, v in over.items():
        data[k] = {**data.get(k, {}), **v} if isinstance(v, dict) else v
    return spec_from_dict(data, where=name)


def test_gains_example_c5_beats_the_tuner():
    """Example (a), shortened: on a small envelope the optimum holds GM >= 6 dB and
    PM >= 45 deg at every point (true margins) and tracks the short scenario no worse
    than the tuner's design for the same envelope and plant."""
    from ehsvctl.eha import EHA, Scenario
    from ehsvctl.linear.tune import Envelope, tune_gain
    from ehsvctl.study.metrics import METRICS

    spec = _short(
        "optimize_gains_c5.toml", scenario=SHORT, envelope=SMALL_ENV, optimize={"starts": 2}
    )
    res = optimize(spec, workers=1)
    assert res.success, res.notes
    rc = res.recheck
    assert (
        rc["constraints"]["gm_db"]["value"] >= 6.0 and rc["constraints"]["pm_deg"]["value"] >= 45
    )
    assert rc["envelope"]["stable"] and rc["n_points"] == 2
    for row in rc["rows"]:
        assert min(row["gm_db"], row["gm_u_db"], row["gm_p_db"]) >= 6.0
        assert min(row["pm_deg"], row["pm_u_deg"], row["pm_p_deg"]) >= 45.0
    tuned = tune_gain(
        spec.params,
        envelope=Envelope(**{k: tuple(v) for k, v in SMALL_ENV.items()}, models=("C5",)),
        verify=False,
    )
    sim = EHA("C5", params=tuned.params).simulate(Scenario.from_dict(SHORT), dt=spec.dt)
    assert rc["metrics"]["track_nrmse"]["value"] <= METRICS["track_nrmse"].fn(sim) + 1e-9
    # the NLP's value is the re-check's: same metric, same model, other code path
    assert res.objective == pytest.approx(rc["metrics"]["track_nrmse"]["value"], rel=1e-3)
    # the disc is sufficient only: the polish on the true margins gains tracking, the
    # GM bound active (to its 1e-5 relative back-off), and it is listed beside its start
    disc = [r for r in res.runs if not r.status.startswith("polished")]
    assert res.objective < min(r.objective for r in disc)
    assert rc["constraints"]["gm_db"]["value"] == pytest.approx(6.0, abs=1e-3)
    assert res.n_starts == len(disc) == 2


def test_gains_example_hf_runs():
    spec = _short(
        "optimize_gains_hf.toml",
        scenario=SHORT,
        envelope=dict(SMALL_ENV, position=[0.0]),
        optimize={"starts": 1},
    )
    res = optimize(spec, workers=1)
    assert res.success, res.notes
    assert res.recheck["constraints"]["pm_deg"]["value"] >= 45.0


def test_sizing_example_meets_its_requirements_at_least_size():
    """Example (b): the stall-force bound is active, so the area is the hand value
    F / P12(x_SM, Q = 0, psr) of the law itself; every requirement holds when re-checked."""
    from ehsvctl.valves import valve

    spec = _short("optimize_sizing.toml", envelope=dict(SMALL_ENV, position=[0.0]))
    res = optimize(spec, workers=1)
    assert res.success, res.notes
    a, x_sm = res.design["area"], res.design["x_sm"]
    p12 = float(valve("C5").p12(x_sm, 0.0, 20e6))
    assert a == pytest.approx(10000.0 / p12, rel=1e-5)
    for n, c in res.recheck["constraints"].items():
        assert c["held"], n
    # the least valve: the bandwidth or the rate is active (margin ~ 0)
    m = res.recheck["constraints"]
    assert min(m["bandwidth"]["margin"] / 20.0, m["no_load_speed"]["margin"] / 0.12) < 1e-3


def test_pareto_front_is_monotone(tmp_path):
    spec = _short(
        "optimize_pareto.toml",
        scenario=SHORT,
        optimize={"pareto_points": 3, "starts": 1},
        envelope=dict(SMALL_ENV, position=[0.0]),
    )
    res = optimize(spec, workers=1)
    pts = [p for p in res.pareto if p["feasible"]]
    assert len(pts) >= 2
    f1 = [p["track_nrmse"] for p in pts]
    f2 = [p["area"] for p in pts]
    assert all(b <= a + 1e-12 for a, b in zip(f2, f2[1:], strict=False))  # eps walks down
    assert all(b >= a - 1e-6 for a, b in zip(f1, f1[1:], strict=False))  # tracking pays
    assert not any(p["dominated"] for p in pts)
    from ehsvctl.optimize.output import write_outputs

    write_outputs(res, tmp_path / "o")
    assert {p.name for p in (tmp_path / "o").iterdir()} >= {"pareto.csv", "pareto.png"}


# -- outputs and CLI --------------------------------------------------------------------------
def test_cli_writes_a_params_file_the_other_commands_read(tmp_path):
    from ehsvctl.cli import main
    from ehsvctl.eha import EHAParams
    from ehsvctl.linear.config import load_config

    spec = tomllib.loads((STUDIES / "optimize_sizing.toml").read_text())
    spec["envelope"]["position"] = [0.0]
    from ehsvctl._params import dumps_toml

    f = tmp_path / "s.toml"
    f.write_text(dumps_toml(spec))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["optimize", str(f), "--out", str(out), "--workers", "1"])
    assert exc.value.code == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"optimum.toml", "optimum.json", "history.parquet", "convergence.png"}
    rec = json.loads((out / "optimum.json").read_text())
    for k in ("design", "objective", "constraints", "success", "n_evals", "n_starts", "wall_s"):
        assert k in rec
    assert rec["success"] is True and rec["n_starts"] == 2
    c = rec["constraints"]["stall_force"]
    assert c["margin"] == pytest.approx(c["value"] - c["min"])
    p = EHAParams.from_toml(out / "optimum.toml")
    assert p.area == pytest.approx(rec["design"]["area"], rel=1e-15)
    params, _env, _tune, _vp = load_config(out / "optimum.toml")
    assert params == p
    import pandas as pd

    hist = pd.read_parquet(out / "history.parquet")
    assert set(hist.columns) == {"start", "iteration", "objective", "inf_pr"} and len(hist) > 2
    # a second run without --force keeps the files and fails with one line
    with pytest.raises(SystemExit) as exc:
        main(["optimize", str(f), "--out", str(out)])
    assert exc.value.code == 2


def test_cli_bad_spec_is_one_line(tmp_path, capsys):
    from ehsvctl.cli import main

    f = tmp_path / "s.toml"
    f.write_text('[optimize]\nobjective = "track_nrmse"\n[design]\nkp = { range = [5, 1] }\n')
    with pytest.raises(SystemExit) as exc:
        main(["optimize", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "[design] kp.range" in err[0]
    assert not (tmp_path / "o").exists()


def test_complex_helper():
    from ehsvctl.optimize.margins import Complex

    a, b = 1.5 - 2j, -0.3 + 0.7j
    A, B = Complex(ca.DM(a.real), ca.DM(a.imag)), Complex(ca.DM(b.real), ca.DM(b.imag))
    for got, want in (
        (A * B, a * b),
        (A / B, a / b),
        (A + B, a + b),
        ((1.0 + A) / B, (1 + a) / b),
    ):
        assert complex(float(got.re), float(got.im)) == pytest.approx(want, rel=1e-14)
    assert float(A.abs2()) == pytest.approx(abs(a) ** 2)


@pytest.mark.parametrize(
    ("kind", "args", "match"),
    [
        (
            "missing file",
            ["optimize", "{tmp}/nope.toml", "--out", "{tmp}/o"],
            "TOML file not found",
        ),
        (
            "not a directory",
            ["optimize", "{spec}", "--out", "{file}/o"],
            "Not a directory|not a dir",
        ),
        ("non-utf8", ["optimize", "{latin1}", "--out", "{tmp}/o"], "not UTF-8"),
        ("bad value", ["optimize", "{spec}", "--out", "{tmp}/o", "--starts", "0"], "starts = 0"),
        (
            "budget",
            ["optimize", "{spec}", "--out", "{tmp}/o", "--max-time", "2", "--workers", "1"],
            "simulation failed: .*2 s",
        ),
    ],
)
def test_cli_error_walk(tmp_path, capsys, kind, args, match):
    """Each failure is one line on stderr, exit 2, nothing written."""
    from ehsvctl.cli import main

    spec = tomllib.loads((STUDIES / "optimize_gains_c5.toml").read_text())
    spec["scenario"] = SHORT
    from ehsvctl._params import dumps_toml

    (tmp_path / "s.toml").write_text(dumps_toml(spec))
    (tmp_path / "afile").write_text("")
    (tmp_path / "l1.toml").write_bytes('[optimize]\nobjective = "\xe9"\n'.encode("latin-1"))
    sub = dict(
        tmp=str(tmp_path),
        spec=str(tmp_path / "s.toml"),
        file=str(tmp_path / "afile"),
        latin1=str(tmp_path / "l1.toml"),
    )
    with pytest.raises(SystemExit) as exc:
        main([a.format(**sub) for a in args])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1, err
    assert re.search(match, err[0]), err[0]
    assert not (tmp_path / "o").exists(), kind


def test_plant_responses_hf_dae_and_a_moving_point():
    """The same on HF (algebraic port pressures eliminated) at a hold and a moving point."""
    from ehsvctl.linear.analysis import modal_response
    from ehsvctl.optimize.plantdesign import parametric_responses
    from ehsvctl.optimize.plantgraph import fixed_plants
    from ehsvctl.optimize.problem import Problem

    env = dict(SMALL_ENV, velocity=[0.0, 0.05], position=[0.0])
    spec = spec_from_dict(
        _spec(
            optimize=dict(valve="HF", objective="area"),
            design=dict(area={"range": [5e-4, 1.2e-3]}),
            envelope=env,
        ),
        where="t",
    )
    pr = Problem.__new__(Problem)
    pr.spec, pr.z = spec, ca.MX.sym("z", 1)
    pr.values = {"area": spec.design[0].from_unit(pr.z[0])}
    Hx, Hp, omega = parametric_responses(pr)
    F = ca.Function("F", [pr.z], [Hx.re, Hx.im, Hp.re, Hp.im])
    area = 1.1e-3
    a, b, c, d = (np.asarray(v) for v in F(spec.design[0].to_unit(area)))
    pts, _ls = fixed_plants(spec, spec.params.replace(area=area))
    assert len(pts) == 2 and pts[1].where["v"] == 0.05
    for k, p in enumerate(pts):
        np.testing.assert_allclose(
            a[k] + 1j * b[k], modal_response(p.G[0, 0])(1j * omega), rtol=1e-6
        )
        np.testing.assert_allclose(
            c[k] + 1j * d[k], modal_response(p.G[2, 0])(1j * omega), rtol=1e-6
        )
