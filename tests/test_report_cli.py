"""`ehsvctl tune` and `ehsvctl report`: outputs, reproducibility from TOML, bad input."""

import base64
import json

import pytest

import ehsvctl
from ehsvctl.cli import main

FAST_TOML = """
[eha]
kp = 2.5

[envelope]
psr = [20e6]
load = [0.0, 0.5]
speed = [0.0, 0.25]
position = [0.0]
beta = [1.0]
models = ["C5"]

[tune]
gm = 8.0
pm = 50.0
"""


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture()
def toml_file(tmp_path):
    p = tmp_path / "fast.toml"
    p.write_text(FAST_TOML)
    return p


def test_tune_json_from_toml(toml_file, capsys):
    code, out, err = run(["tune", "--params", str(toml_file), "--json", "--no-verify"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["gm_spec"] == 8.0 and d["pm_spec"] == 50.0 and d["kp0"] == 2.5
    assert len(d["points"]) == 4
    assert all(p["gm_db"] >= 8.0 - 1e-6 and p["pm_deg"] >= 50.0 - 1e-6 for p in d["points"])
    assert d["params_file"] == str(toml_file)


def test_tune_text_with_verification(toml_file, capsys):
    argv = ["tune", "--params", str(toml_file), "--gm", "6", "--pm", "45", "--no-progress"]
    code, out, err = run(argv, capsys)
    assert code == 0, err
    assert "plant: compressible plant" in out and "tuned controller: kp =" in out
    assert "binding point: C5" in out and "hydraulic mode there: w_h =" in out
    assert "tuned C5 (compressible): seed tracking NRMSE" in out and "decays" in out
    assert err == ""  # --no-progress: nothing on stderr


@pytest.mark.parametrize(
    "argv, match",
    [
        (["tune", "--pm", "95"], "Invalid value for '--pm': 95.0 is not in the range 0.0<=x<90.0"),
        (["tune", "--gm", "-3"], "Invalid value for '--gm': -3.0 is not in the range 0.0<=x<60.0"),
        (["report", "--out", "r", "--gm", "-3"], "Invalid value for '--gm': -3.0 is not"),
        (["tune", "--models", "C5,Q7"], "unknown valve model"),
    ],
)
def test_tune_bad_input_exit_2(argv, match, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2
    assert match in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "text, match",
    [
        ("[eha]\nkp = -1.0\n", "kp=-1.0 is out of range"),
        ("[tune]\ngm = -3.0\n", "[tune] gm=-3.0 dB is out of range; allowed [0, 60) dB"),
        ("[tune]\npm = 90\n", "[tune] pm=90 deg is out of range; allowed [0, 90) deg"),
        ("[eha]\nkp = 2.0\n[envelope]\nspeeds = [0.0]\n", "unknown envelope key"),
        ("[eha]\nkp = 2.0\n[tuning]\ngm = 6\n", "unknown table"),
        ("[eha\nkp = ", "malformed TOML"),
        ("[envelope]\nmodels = ['XX']\n", "unknown valve model"),
    ],
)
def test_bad_toml_exit_2(tmp_path, text, match, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    code, out, err = run(["tune", "--params", str(p), "--no-verify"], capsys)
    assert code == 2 and match in err


def test_report_writes_everything_and_refuses_overwrite(tmp_path, toml_file, capsys):
    out = tmp_path / "rep"
    code, so, err = run(["report", "--out", str(out), "--params", str(toml_file)], capsys)
    assert code == 0, err
    for name in (
        "report.html",
        "report.md",
        "margins.json",
        "bode.png",
        "root_locus.png",
        "margin_map.png",
        "steps.png",
    ):
        assert (out / name).stat().st_size > 0, name
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4
    b64 = html.split("data:image/png;base64,")[1].split("'")[0]
    assert base64.b64decode(b64)[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    assert "![" in md and "(bode.png)" in md and str(toml_file) in md
    assert "casadi" in md and "control" in md
    m = json.loads((out / "margins.json").read_text())
    assert m["params_file"] == str(toml_file) and m["versions"]["control"]
    assert len(m["points"]) == 4
    for p in m["points"]:
        assert {"gm_db", "pm_deg", "wcg", "wcp", "bandwidth"} <= set(p)
        assert p["pm_deg"] >= 50.0 - 1e-6
    # the nonlinear jack sticks until the error current builds the breakaway
    # pressure F_s/A: through the C5 pressure gain and, transiently, through the
    # pressure feedback; the linear model (friction as viscous) has neither
    p, vp = ehsvctl.EHAParams(), ehsvctl.valve("C5").params
    c = m["controller"]
    stick = p.f_static / p.area * (vp.xss * (1 + vp.gpq * vp.clk) / (20e6 * p.k_sv) + c["k_pf"])
    assert 0.0 < m["small_step"]["C5"]["max_abs_diff"] <= stick / c["kp"]
    assert m["plant"] == "compressible" and m["controller"]["k_pf"] > 0
    assert all({"wh", "zeta_h", "disk_margin", "kv", "kv_bound"} <= set(p) for p in m["points"])
    assert not list(out.glob(".ehsvctl-*"))  # temporary directory cleaned up
    code, so, err = run(["report", "--out", str(out), "--params", str(toml_file)], capsys)
    assert code == 2 and "--force" in err
    code, so, err = run(
        ["report", "--out", str(out), "--params", str(toml_file), "--force"], capsys
    )
    assert code == 0, err


# -- issue 8: --json params, --save, --rigid, --p-only, --progress, bench/report use
SMALL = """
[envelope]
psr = [20e6]
load = [0.0, 0.5]
velocity = [0.0, 0.05]
position = [0.0]
beta = [1.0, 0.6667]
models = ["C5"]
"""


@pytest.fixture()
def small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def test_json_carries_params_and_the_plant(small, capsys):
    code, out, err = run(
        ["tune", "--params", str(small), "--json", "--no-verify", "--no-progress"], capsys
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["plant"] == "compressible"
    assert set(d["params"]) == {"kp", "k_pf", "w_pf"} and d["params"]["k_pf"] > 0
    assert d["params"]["kp"] == d["gain"] == d["controller"]["kp"]
    assert d["p_only"]["controller"]["k_pf"] == 0.0 and len(d["points"]) == 8
    assert all(
        {"wh", "zeta_h", "disk_margin", "gm_u_db", "pm_u_deg"} <= set(p) for p in d["points"]
    )


def test_rigid_and_p_only_flags(small, capsys):
    code, out, err = run(
        [
            "tune",
            "--params",
            str(small),
            "--json",
            "--no-verify",
            "--rigid",
            "--p-only",
            "--no-progress",
        ],
        capsys,
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["plant"] == "rigid" and d["params"]["k_pf"] == 0.0
    assert len(d["points"]) == 4  # no bulk-modulus axis on the rigid plant
    assert d["envelope"]["beta"] == [1.0]


def test_tune_config_asks_for_the_rigid_plant(tmp_path, capsys):
    p = tmp_path / "r.toml"
    p.write_text(SMALL + "\n[tune]\ncompressible = false\npressure_feedback = false\n")
    code, out, err = run(
        ["tune", "--params", str(p), "--json", "--no-verify", "--no-progress"], capsys
    )
    assert code == 0, err
    assert json.loads(out)["plant"] == "rigid"


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[tune]\ncompressible = 1\n", "compressible = 1"),
        ("[tune]\ncorner_range = [30.0]\n", "corner_range"),
        ("[valve.HF]\nlap_s = 1.0\n", "lap_s"),
        ("[valve.Q9]\nx = 1\n", "allowed laws"),
    ],
)
def test_bad_tune_config_exit_2(tmp_path, extra, match, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(SMALL + "\n" + extra)
    code, out, err = run(["tune", "--params", str(p), "--no-verify", "--no-progress"], capsys)
    assert code == 2 and match in err and err.count("\n") == 1


def test_save_writes_a_complete_eha_toml_used_by_bench_and_report(small, tmp_path, capsys):
    saved = tmp_path / "tuned.toml"
    code, out, err = run(
        ["tune", "--params", str(small), "--no-verify", "--save", str(saved), "--no-progress"],
        capsys,
    )
    assert code == 0, err
    assert f"wrote {saved}" in out
    p = ehsvctl.EHAParams.from_toml(saved)
    assert p.k_pf > 0 and p.kp != ehsvctl.EHAParams().kp
    assert set(ehsvctl.EHAParams().to_dict()) == set(p.to_dict())  # every field written
    assert p.compressible is False  # the bench stays rigid, with the tuned controller
    # never over an existing file silently
    code, out, err = run(
        ["tune", "--params", str(small), "--no-verify", "--save", str(saved), "--no-progress"],
        capsys,
    )
    assert code == 2 and "--force" in err
    # bench runs the tuned actuator
    code, out, err = run(
        [
            "bench",
            "--out",
            str(tmp_path / "b"),
            "--models",
            "C5",
            "--params",
            str(saved),
            "--no-progress",
        ],
        capsys,
    )
    assert code == 0, err
    run_json = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run_json["parameters"]["eha"]["k_pf"] == p.k_pf
    # report evaluates the saved controller as it is
    rep = tmp_path / "rep"
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(saved.read_text() + SMALL)
    code, out, err = run(
        ["report", "--out", str(rep), "--params", str(cfg), "--no-tune", "--no-progress"], capsys
    )
    assert code == 0, err
    m = json.loads((rep / "margins.json").read_text())
    assert m["fixed"] is True and m["controller"]["kp"] == pytest.approx(p.kp, rel=1e-12)
    assert m["controller"]["k_pf"] == pytest.approx(p.k_pf, rel=1e-12)
    md = (rep / "report.md").read_text()
    assert "hydraulic mode at the binding point" in md and "w_h =" in md


def test_progress_bar_on_stderr(small, capsys):
    code, out, err = run(["tune", "--params", str(small), "--no-verify", "--progress"], capsys)
    assert code == 0 and "ehsvctl tune" in err
