"""Real-time export: the fixed step, the generated C and its harness, the FMU under FMPy."""

import json
import subprocess

import casadi as ca
import numpy as np
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.metrics import nrmse
from ehsvctl.twin import fixed_step as fs
from ehsvctl.twin.export import H_DOC, export, scenario_csv
from ehsvctl.twin.harness import build_harness, c_compiler, run_harness

NO_CC = "no C compiler (cc/gcc) on PATH: the generated sources cannot be built here"


@pytest.fixture(scope="module")
def c5():
    return ehsvctl.EHA("C5")


@pytest.fixture(scope="module")
def seed():
    return ehsvctl.seed_scenario()


@pytest.fixture(scope="module")
def c5_seed(c5, seed):
    """ehsvctl's own C5 trajectory (default solver settings) on the 2 ms grid."""
    return c5.simulate(seed, dt=H_DOC)


@pytest.fixture(scope="module")
def c_export(tmp_path_factory):
    """The C export of C5, built once (skips without a compiler)."""
    if c_compiler() is None:
        pytest.skip(NO_CC)
    out = tmp_path_factory.mktemp("c_export")
    res = export("C5", "c", out=out, build=True)
    return res


@pytest.fixture(scope="module")
def fmu_export(tmp_path_factory):
    pytest.importorskip("fmpy", reason="FMPy is not installed (pip install 'ehsvctl[fmu]')")
    if c_compiler() is None:
        pytest.skip(NO_CC)
    out = tmp_path_factory.mktemp("fmu_export")
    return export("C5", "fmu", out=out)


# -- the fixed step (CasADi evaluation, no compiler) -----------------------------------------
def test_sdirk2_at_documented_step_matches_adaptive_run(c5, seed, c5_seed):
    run = fs.simulate_fixed(c5, seed, H_DOC)
    np.testing.assert_allclose(run.t, c5_seed.t, atol=1e-12)
    assert nrmse(run["x"], c5_seed["x"]) <= 0.1
    assert nrmse(run["p12"], c5_seed["p12"]) <= 2.0
    # Newton converges except in the few steps where the spool lands on its end-stop
    assert np.mean(run.resid > 1e-3) < 0.02 and np.all(np.isfinite(run.resid))


def test_step_is_stable_far_beyond_the_explicit_limit(c5, seed, c5_seed):
    # the stiffest eigenvalue at stick is about -1.3e4 1/s (friction F_s / v_eps / m):
    # explicit Euler is unstable above ~0.15 ms; it explodes at 2 ms
    m = c5.dae("closed")
    h = ca.SX.sym("h")
    explicit = ca.Function("e", [m.x, m.u, h], [m.x + h * m.ode])
    n = int(round(seed.t_end / H_DOC))
    t = np.arange(n + 1) * H_DOC
    x0, _ = c5.initial_state()
    with np.errstate(all="ignore"):
        X = np.asarray(explicit.mapaccum(n)(x0, fs.input_samples(seed, t)[:, :-1], H_DOC))
    assert not np.all(np.abs(X[3]) < 1.0)  # left the +-50 mm stroke or overflowed
    # the L-stable implicit step at 10 ms (60x the explicit limit) stays accurate
    run = fs.simulate_fixed(c5, seed, 10e-3)
    ref = np.interp(run.t, c5_seed.t, c5_seed["x"])
    assert nrmse(run["x"], ref) <= 0.5


def test_backward_euler_converges_at_order_1_sdirk2_at_order_2(c5, seed):
    ref = c5.simulate(seed, dt=1e-4, rtol=1e-9, atol=1e-11)

    def err(method, h):
        run = fs.simulate_fixed(c5, seed, h, method)
        return nrmse(run["x"], np.interp(run.t, ref.t, ref["x"]))

    assert 1.5 < err("euler", 1e-3) / err("euler", 5e-4) < 2.5
    assert 3.0 < err("sdirk2", 1e-3) / err("sdirk2", 5e-4) < 5.0


def test_step_rejects_dae_bad_method_and_newton_count():
    with pytest.raises(ValueError, match="explicit valve law"):
        fs.step_function(ehsvctl.EHA("HF"))
    with pytest.raises(ValueError, match="method='rk4'"):
        fs.step_function(ehsvctl.EHA("C5"), method="rk4")
    with pytest.raises(ValueError, match="n_newton"):
        fs.step_function(ehsvctl.EHA("C5"), n_newton=0)


def test_scenario_csv_encodes_steps_as_repeated_times(seed):
    lines = scenario_csv(seed).splitlines()
    assert lines[0] == "t,com,load,psr"
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    at_03 = rows[rows[:, 0] == 0.3]
    np.testing.assert_allclose(at_03[:, 1], [0.02, 0.03])  # left, then right value
    assert rows[0, 0] == 0.0 and rows[-1, 0] == seed.t_end
    # a sampled series keeps its samples (linear between them, as the harness reads it)
    series = ehsvctl.Scenario.from_series([0, 0.1, 0.3], [0, 0.01, 0.0], [0] * 3, [2e7] * 3)
    assert scenario_csv(series).splitlines()[1:] == [
        "0.0,0.0,0.0,20000000.0",
        "0.1,0.01,0.0,20000000.0",
        "0.3,0.0,0.0,20000000.0",
    ]


# -- the generated C -------------------------------------------------------------------------
def test_c_header_documents_inputs_outputs_states_and_every_parameter(c_export):
    text = (c_export.out / "eha.h").read_text()
    for token in ("u[0] com   [m]", "u[2] psr   [Pa]", "y[3] p12   [Pa]", "x[3] x "):
        assert token in text
    from ehsvctl.eha.parametric import PRESSURE_FEEDBACK

    # every parameter but the pressure feedback's, which has no graph at k_pf = 0
    names = [r["name"] for r in ehsvctl.EHAParams.describe() if r["name"] not in PRESSURE_FEEDBACK]
    names += [r["name"] for r in type(ehsvctl.EHA("C5").valve.params).describe()]
    for k, name in enumerate(names):  # every parameter, in p order, with unit and range
        assert f"*   p[{k:>2}] {name} " in text, name
    assert "m^3/s/Pa" in text and "(0, 1e+06]" in text  # C_Lk's unit, the mass range
    assert f"#define EHA_H_DOC {H_DOC!r}" in text and f"#define EHA_NP {len(names)}" in text
    rec = json.loads((c_export.out / "export.json").read_text())
    assert rec["accuracy"]["x_nrmse_pct"] <= 0.1 and rec["method"] == "sdirk2"


def test_c_harness_equals_casadi_step_and_ehsvctl_trajectory(c_export, c5, seed, c5_seed):
    exe = c_export.out / "harness"
    df, summary = run_harness(exe, c_export.out / "scenario.csv")
    vm = fs.simulate_fixed(c5, seed, H_DOC)
    for k in ("x", "v", "xs", "p12"):  # the compiled step is the CasADi step
        np.testing.assert_allclose(df[k], vm[k], rtol=1e-9, atol=1e-12 * np.ptp(vm[k]))
    assert nrmse(df["x"].to_numpy(), c5_seed["x"]) <= 0.1
    assert summary["steps"] == 600 and summary["max_resid"] == pytest.approx(vm.max_resid)
    # inputs replayed: the command step at 0.3 s and the supply drop at 0.35 s
    np.testing.assert_allclose(df["com"], c5_seed["com"])
    np.testing.assert_allclose(df["psr"], c5_seed["psr"])


def test_c_parameters_are_runtime_inputs(c_export, seed):
    # one build, another design and fault point: --p sets parameters by name
    exe = c_export.out / "harness"
    df, _ = run_harness(exe, c_export.out / "scenario.csv", params=dict(mass=600.0, tm_gain=0.5))
    vm = fs.simulate_fixed(ehsvctl.EHA("C5", mass=600.0, tm_gain=0.5), seed, H_DOC)
    np.testing.assert_allclose(df["x"], vm["x"], rtol=1e-9, atol=1e-12)
    nominal = fs.simulate_fixed(ehsvctl.EHA("C5"), seed, H_DOC)
    assert nrmse(df["x"].to_numpy(), nominal["x"]) > 1.0
    proc = subprocess.run(
        [str(exe), str(c_export.out / "scenario.csv"), "--p", "masss=1"], capture_output=True
    )
    assert proc.returncode == 2


def test_c_harness_reads_linear_segments_and_rejects_bad_csv(c_export, tmp_path):
    exe = c_export.out / "harness"
    ramp = tmp_path / "ramp.csv"
    ramp.write_text("t,psr,load,com\n0,2e7,0,0\n0.2,2e7,0,0.01\n0.4,2e7,0,0.01\n")
    df, _ = run_harness(exe, ramp, h=1e-3)
    np.testing.assert_allclose(df["com"].iloc[100], 0.005, rtol=1e-9)  # halfway up the ramp
    assert df["x"].iloc[-1] == pytest.approx(0.01, abs=2e-4)  # tracks it
    bad = tmp_path / "bad.csv"
    bad.write_text("t,com,load\n0,0,0\n")
    proc = subprocess.run([str(exe), str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and "missing column psr" in proc.stderr
    back = tmp_path / "back.csv"
    back.write_text("t,com,load,psr\n0,0,0,2e7\n0.2,0,0,2e7\n0.1,0,0,2e7\n")
    proc = subprocess.run([str(exe), str(back)], capture_output=True, text=True)
    assert proc.returncode == 2 and "time decreases" in proc.stderr


def test_c_export_of_compressible_linear_law_builds_and_matches(tmp_path):
    if c_compiler() is None:
        pytest.skip(NO_CC)
    eha = ehsvctl.EHA("linear", compressible=True)
    # 1 ms: chamber 2 sits near the vapour pressure (soft air-laden mixture) for 0.6 s,
    # which SDIRK2 at H_DOC = 2 ms misses by 1.2 % x NRMSE (1 ms: 0.02 %)
    export("linear", "c", out=tmp_path, params=eha.params, h=1e-3)
    assert "#define EHA_NX 8" in (tmp_path / "eha.h").read_text()  # p1, p2 chamber states
    exe = build_harness(tmp_path, flags=("-O0",))  # the sources compile; -O0 builds fastest
    df, _ = run_harness(exe, tmp_path / "scenario.csv", h=1e-3)
    ref = eha.simulate(ehsvctl.seed_scenario(), dt=1e-3)
    assert nrmse(df["x"].to_numpy(), ref["x"]) <= 0.1


def test_build_without_compiler_is_a_clear_error(tmp_path, monkeypatch):
    import ehsvctl.twin.harness as hz

    monkeypatch.setattr(hz, "c_compiler", lambda: None)
    with pytest.raises(ValueError, match="no C compiler"):
        build_harness(tmp_path)


# -- the FMU -----------------------------------------------------------------------------------
def test_fmu_validates_and_declares_the_interface(fmu_export):
    import fmpy

    from ehsvctl.twin.fmu import validate

    path = fmu_export.out / "eha_C5.fmu"
    assert validate(path) == []
    md = fmpy.read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.modelExchange is not None
    var = {v.name: v for v in md.modelVariables}
    assert [n for n, v in var.items() if v.causality == "input"] == ["com", "load", "psr"]
    outs = [n for n, v in var.items() if v.causality == "output"]
    assert outs[:4] == ["x", "v", "xs", "p12"]
    assert var["p12"].unit == "Pa" and var["psr"].unit == "Pa" and var["v"].unit == "m/s"
    assert len(md.derivatives) == 6


def test_fmu_under_fmpy_matches_ehsvctl_c5(fmu_export, c5, seed):
    from ehsvctl.twin.fmu import check_fmu

    rec = check_fmu(fmu_export.out / "eha_C5.fmu", c5, seed)
    assert rec["x_nrmse_pct"] <= 0.1
    assert rec["p12_nrmse_pct"] <= 0.1


def test_fmu_parameters_are_fmu_parameters(fmu_export, seed):
    from ehsvctl.twin.fmu import check_fmu

    path = fmu_export.out / "eha_C5.fmu"
    other = ehsvctl.EHA("C5", mass=600.0, tm_gain=0.5)
    # the check can fail: by default the FMU is C5 at 300 kg and full gain ...
    assert check_fmu(path, other, seed)["x_nrmse_pct"] > 0.5
    # ... and its parameters, set as FMU start values, make it the other point
    rec = check_fmu(path, other, seed, start_values=dict(mass=600.0, tm_gain=0.5))
    assert rec["x_nrmse_pct"] <= 0.1


def test_unit_exponents_by_hand():
    from ehsvctl.twin.fmu import unit_exponents, unit_xml

    assert unit_exponents("N s/m") == (1, 0, -1, 0, 0)  # kg m s^-2 s m^-1
    assert unit_exponents("m^3/s/Pa") == (-1, 4, 1, 0, 0)
    assert unit_exponents("rad/s") == (0, 0, -1, 0, 1)
    assert '<Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/></Unit>' in unit_xml(["Pa"])
    with pytest.raises(ValueError, match="unknown symbol 'furlong'"):
        unit_exponents("furlong/s")


# -- CLI ---------------------------------------------------------------------------------------
def test_cli_export_bad_input_exits_2(tmp_path, capsys):
    for args, msg in (
        (["export", "--law", "HF", "--out", str(tmp_path / "a")], "explicit valve law"),
        (["export", "--law", "C9", "--out", str(tmp_path / "b")], "unknown valve model"),
        (["export", "--h", "-1", "--out", str(tmp_path / "c")], "step h=-1"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(args)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_cli_export_check_with_a_relative_out(tmp_path, monkeypatch, capsys):
    if c_compiler() is None:
        pytest.skip(NO_CC)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["export", "--format", "c", "--out", "rt", "--check"])
    assert exc.value.code == 0, capsys.readouterr().err
    assert "check against ehsvctl: NRMSE % x 0.04" in capsys.readouterr().out
    assert (tmp_path / "rt" / "harness").is_file()


def test_cli_export_c_json_and_no_silent_overwrite(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["export", "--format", "c", "--out", str(tmp_path), "--json"])
    assert exc.value.code == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["law"] == "C5" and rec["h"] == H_DOC and "eha.h" in rec["files"]
    before = (tmp_path / "eha.h").read_text()
    with pytest.raises(SystemExit) as exc:
        main(["export", "--format", "c", "--out", str(tmp_path), "--h", "1e-3"])
    assert exc.value.code == 2 and "--force" in capsys.readouterr().err
    assert (tmp_path / "eha.h").read_text() == before


# -- checks that can fail (issue 28), offset starts (issue 30) --------------------------------
def test_judge_names_every_signal_beyond_its_tolerance():
    from ehsvctl.twin.export import CHECK_TOL, judge

    tol = CHECK_TOL["c"]
    ok = {"x_nrmse_pct": 0.4, "v_nrmse_pct": 4.9, "xs_nrmse_pct": 9.0, "p12_nrmse_pct": 0.1}
    assert judge(ok, tol) == []
    bad = dict(ok, x_nrmse_pct=0.51, p12_nrmse_pct=float("nan"))
    assert judge(bad, tol) == ["x 0.51 % > 0.5 %", "p12 nan % > 10 %"]
    assert judge({}, {"x": 1.0}) == ["x nan % > 1 %"]  # a missing score fails too


def test_export_tolerances_are_checked(tmp_path):
    for tol, exc, msg in (
        ({"q": 1.0}, ValueError, "unknown signal 'q'"),
        ({"x": True}, ValueError, "tol x=True"),
        ({"x": 0.0}, ValueError, r"allowed range \(0, inf\)"),
        (5, TypeError, "tol=5 must be a dict"),
    ):
        with pytest.raises(exc, match=msg):
            export("C5", "c", out=tmp_path / "t", tol=tol)
    assert not (tmp_path / "t").exists()


def test_cli_export_check_fails_beyond_the_tolerances(tmp_path, capsys):
    """kp = 1000 at the 2 ms step: the fixed step misses the stiff loop (x 23 %)."""
    from ehsvctl.twin.export import ExportCheckFailed

    if c_compiler() is None:
        pytest.skip(NO_CC)
    params = tmp_path / "k.toml"
    params.write_text("[eha]\nkp = 1000\n")
    with pytest.raises(SystemExit) as exc:
        main(["export", "--params", str(params), "--check", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1
    assert "export check failed: x " in err and "% > 0.5 %" in err and "v " in err
    rec = json.loads((tmp_path / "o" / "export.json").read_text())["check"]
    assert rec["passed"] is False and rec["x_nrmse_pct"] > 10
    assert rec["tolerances"] == {"x": 0.5, "v": 5.0, "xs": 10.0, "p12": 10.0}
    # the API raises the same (a ValueError), the files and their record kept
    with pytest.raises(ExportCheckFailed, match="export check failed") as info:
        export("C5", "c", out=tmp_path / "o", params=params, check=True, force=True)
    assert isinstance(info.value, ValueError) and not info.value.result.info["check"]["passed"]
    # the same export passes with tolerances a user widened on purpose
    res = export("C5", "c", out=tmp_path / "o", params=params, check=True, force=True,
                 tol={"x": 50, "v": 50, "xs": 500, "p12": 50})  # fmt: skip
    assert res.info["check"]["passed"] is True


OFFSET = ehsvctl.Scenario(
    com=[[0.0, 0.03], [0.3, 0.01]],
    load=[[0.0, 8000.0], [0.35, -5000.0]],
    psr=[[0.0, 2e7]],
    t_end=0.5,
    x0=0.02,
)


@pytest.mark.parametrize("compressible", [True, False], ids=["compressible", "rigid"])
def test_c_export_with_offset_start_and_load_from_t0(tmp_path, compressible):
    """x0 = 20 mm and 8 kN from t = 0: the harness starts where ehsvctl does and
    follows it; started at x = 0 it misses by far more than the tolerance."""
    from ehsvctl.twin.export import CHECK_TOL, _compare, judge

    if c_compiler() is None:
        pytest.skip(NO_CC)
    eha = ehsvctl.EHA("C5", compressible=compressible)
    res = export("C5", "c", out=tmp_path, params=eha.params, scenario=OFFSET, check=True)
    c = res.info["check"]
    assert c["passed"] and c["x_nrmse_pct"] <= 0.1, c
    df, _ = run_harness(tmp_path / "harness", tmp_path / "scenario.csv", H_DOC, OFFSET.x0)
    assert df["x"][0] == pytest.approx(0.02, abs=1e-12) and df["v"][0] == pytest.approx(0.0)
    if compressible:  # at rest the chambers carry the load: P12 = F_R / A
        assert df["p12"][0] == pytest.approx(8000.0 / eha.params.area, rel=1e-9)
    wrong, _ = run_harness(tmp_path / "harness", tmp_path / "scenario.csv", H_DOC, 0.0)
    assert judge(_compare(wrong, eha, OFFSET, H_DOC), CHECK_TOL["c"])[0].startswith("x ")


@pytest.mark.parametrize("compressible", [True, False], ids=["compressible", "rigid"])
def test_fmu_with_offset_start_and_load_from_t0(tmp_path, compressible):
    """The same for the FMU, in FMPy and in the reference-style C importer; an FMU
    built for x0 = 0 fails the check against the x0 = 20 mm scenario."""
    import dataclasses

    from ehsvctl.twin.fmu import build_fmu, check_fmu

    pytest.importorskip("fmpy", reason="FMPy is not installed (pip install 'ehsvctl[fmu]')")
    if c_compiler() is None:
        pytest.skip(NO_CC)
    eha = ehsvctl.EHA("C5", compressible=compressible)
    res = export("C5", "fmu", out=tmp_path / "ok", params=eha.params, scenario=OFFSET, check=True)
    c = res.info["check"]
    assert c["passed"] and c["failed"] == [], c
    assert c["x_nrmse_pct"] <= 0.01 and c["importer"]["x_nrmse_pct"] <= 0.01
    assert c["importer"]["p12_nrmse_pct"] <= 0.01
    build_fmu(eha, tmp_path / "zero.fmu", dataclasses.replace(OFFSET, x0=0.0))
    bad = check_fmu(tmp_path / "zero.fmu", eha, OFFSET)
    assert not bad["passed"] and bad["x_nrmse_pct"] > 5
    assert any(f.startswith("C importer x ") for f in bad["failed"])


# -- the FMU driven the way the FMI reference importer drives it -----------------------------
def test_fmu_wrapper_is_bounds_checked(fmu_export, tmp_path):
    import zipfile

    with zipfile.ZipFile(fmu_export.out / "eha_C5.fmu") as z:
        wrap = z.read("sources/eha_C5_wrap.c").decode()
    assert wrap.count("if (EHSVCTL_BAD_VR(vr)) return fmi3Error;") == 8
    assert "values[val_ind++] = m->t;" in wrap  # time served from fmi3SetTime


def test_patch_wrapper_refuses_a_wrapper_it_does_not_know(tmp_path):
    from ehsvctl.twin.fmu import patch_wrapper

    md = tmp_path / "modelDescription.xml"
    md.write_text('<fmiModelDescription><ModelVariables><Float64 name="time" '
                  'causality="independent" valueReference="4294967295"/><Float64 name="a" '
                  'valueReference="1"/></ModelVariables></fmiModelDescription>')  # fmt: skip
    wrap = tmp_path / "m_wrap.c"
    wrap.write_text("#define N_VAR 2\nFMI3_Export fmi3Status fmi3SetFloat64(\n}\n")
    with pytest.raises(RuntimeError, match="CasADi changed"):
        patch_wrapper(wrap, md)


def test_fmu_in_the_c_importer(fmu_export, c5, seed):
    """dlopen, instantiate (Model Exchange), Get every declared value reference and
    time, Get/Set undeclared ones (fmi3Error, no crash), RK4 against ehsvctl."""
    import fmpy

    from ehsvctl.twin.export import CHECK_TOL
    from ehsvctl.twin.fmi_importer import FMI_ERROR, run_importer
    from ehsvctl.twin.fmu import probe_failures

    df, p = run_importer(fmu_export.out / "eha_C5.fmu", seed)
    # every variable the model description declares (read by FMPy, not by our importer)
    md = fmpy.read_model_description(str(fmu_export.out / "eha_C5.fmu"))
    declared = sum(v.name != "time" for v in md.modelVariables)  # time: its own reference
    assert declared > 60 and p["declared"] == declared and p["get_each_ok"] and p["get_all_ok"]
    assert p["time_ok"] and p["time_at_start"] == 0.0 and p["time_mismatch"] == 0
    assert p["bad_vrs"][1] == 4294967294
    assert p["bad_get"] == [FMI_ERROR] * 3 and p["bad_set"] == [FMI_ERROR] * 3
    assert p["set_time"] == FMI_ERROR and p["short_get"] == FMI_ERROR
    assert p["event_indicators"] == 0  # fmi3OK for a model without event indicators
    assert probe_failures(p) == []
    assert probe_failures(dict(p, bad_get=[FMI_ERROR, 0, FMI_ERROR])) != []
    ref = c5.simulate(seed, dt=1e-3)
    np.testing.assert_allclose(df["t"], ref.t, atol=1e-12)
    for k in ("x", "v", "xs", "p12"):
        assert nrmse(df[k].to_numpy(), ref[k]) <= min(CHECK_TOL["fmu"][k], 0.01), k


def test_fmu_time_and_bad_references_under_fmpy(fmu_export):
    """FMPy's own low-level API: time readable by its value reference, bad ones refused."""
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Model

    path = str(fmu_export.out / "eha_C5.fmu")
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ident = md.modelExchange.modelIdentifier
    fmu = FMU3Model(
        guid=md.guid, unzipDirectory=fmpy.extract(path), modelIdentifier=ident, instanceName="t"
    )
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.25)
    fmu.exitInitializationMode()
    assert fmu.getFloat64([vr["time"]]) == [0.25]
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.5)
    assert fmu.getFloat64([vr["time"], vr["com"]]) == [0.5, 0.02]
    past = max(v for n, v in vr.items() if n != "time") + 1
    assert past not in vr.values()
    for bad in (0, past, 4294967294):  # 0 and past are not declared; past is past the table
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            fmu.getFloat64([bad])
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            fmu.setFloat64([bad], [1.0])
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        fmu.setFloat64([vr["time"]], [1.0])  # time is set by fmi3SetTime only
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        fmu.getInt32([vr["com"]])  # a Float64 variable asked for as another type
    fmu.terminate()
    fmu.freeInstance()


def test_fmu_check_of_linear_inputs_is_judged_by_the_c_importer(fmu_export, c5):
    """FMPy holds inputs between output points (its ramp error is not the FMU's):
    a linear-input scenario is judged by the C importer, which interpolates."""
    from ehsvctl.twin.fmu import check_fmu

    ramps = ehsvctl.Scenario(
        com=[[0.0, 0.0], [0.2, 0.03], [0.5, 0.01]],
        load=[[0.0, 0.0], [0.3, 6000.0]],
        psr=[[0.0, 2e7], [0.25, 1.5e7], [0.4, 2e7]],
        t_end=0.6,
        interp="linear",
    )
    path = fmu_export.out / "eha_C5.fmu"
    rec = check_fmu(path, c5, ramps)
    assert rec["passed"] and not rec["fmpy_judged"] and rec["against"].startswith("C importer")
    assert rec["importer"]["x_nrmse_pct"] <= 0.01 and rec["importer"]["p12_nrmse_pct"] <= 0.05
    assert rec["v_nrmse_pct"] > 10 * rec["importer"]["v_nrmse_pct"]  # FMPy's hold error
    other = check_fmu(path, ehsvctl.EHA("C5", mass=600.0, tm_gain=0.5), ramps)
    assert not other["passed"] and any(f.startswith("C importer x") for f in other["failed"])
