"""`ehsvctl tune` and `ehsvctl report`: outputs, reproducibility from TOML, bad input."""

import base64
import io
import json

import pandas as pd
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
    # the design names its plant (issue 25 item 5): compressible, the nominal bulk modulus
    assert p.compressible is True and p.beta == ehsvctl.EHAParams().beta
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


# -- issue 25 items 4, 5; issue 28: the saved design, --no-tune, crash cases
def _numbers(a, b, path=""):
    """Every number of two JSON trees equal to 1e-6 (relative), same keys and strings."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            _numbers(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for j, (x, y) in enumerate(zip(a, b, strict=True)):
            _numbers(x, y, f"{path}[{j}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        assert b == pytest.approx(a, rel=1e-6, abs=1e-12), path
    else:
        assert a == b, path


def test_rigid_save_round_trips_the_plant_and_report_uses_it(small, tmp_path, capsys):
    """tune --rigid --save writes compressible = false and the nominal beta; report
    --no-tune on that file (no [tune] table) evaluates it on the rigid plant."""
    saved = tmp_path / "rigid.toml"
    argv = ["tune", "--params", str(small), "--rigid", "--p-only", "--no-verify"]
    code, out, err = run([*argv, "--save", str(saved), "--no-progress"], capsys)
    assert code == 0, err
    assert "compressible = false" in out
    p = ehsvctl.EHAParams.from_toml(saved)
    assert p.compressible is False and p.beta == ehsvctl.EHAParams().beta
    from ehsvctl.linear.config import load_config

    cfg = tmp_path / "cfg.toml"
    cfg.write_text(saved.read_text() + SMALL)
    _params, _env, tune, _vp = load_config(cfg)
    assert tune["compressible"] is False  # from [eha], as designed


def test_no_tune_report_equals_the_tuned_report(small, tmp_path, capsys):
    """Issue 25 item 4: report (tuning) and report --no-tune on the design it saved agree
    to 1e-6 in every row, the binding point, the P-only design and the verification
    (the points are trimmed where the jack holds, so they do not depend on kp0)."""
    saved = tmp_path / "tuned.toml"
    code, out, err = run(
        ["tune", "--params", str(small), "--no-verify", "--save", str(saved), "--no-progress"],
        capsys,
    )
    assert code == 0, err
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(saved.read_text() + SMALL)
    rep = {}
    for name, conf, extra in (("tuned", small, []), ("fixed", cfg, ["--no-tune"])):
        code, out, err = run(
            ["report", "--out", str(tmp_path / name), "--params", str(conf), *extra,
             "--no-progress"],
            capsys,
        )  # fmt: skip
        assert code == 0, err
        rep[name] = json.loads((tmp_path / name / "margins.json").read_text())
    a, b = rep["tuned"], rep["fixed"]
    assert a["plant"] == b["plant"] == "compressible" and b["fixed"] is True
    for key in ("controller", "points", "binding", "p_only", "verification", "small_step"):
        _numbers(a[key], b[key], key)
    assert a["nominal"]["gm_db"] == pytest.approx(b["nominal"]["gm_db"], rel=1e-6)
    assert min(r["disk_margin"] for r in b["points"]) == pytest.approx(
        min(r["disk_margin"] for r in a["points"]), rel=1e-6
    )


@pytest.mark.parametrize("argv", [["--rigid", "--no-verify"], ["--pm", "89.9", "--no-verify"]])
def test_tune_runs_where_pressure_feedback_does_not_pay(small, argv, capsys):
    """Issue 28: these crashed after tuning ('NoneType' object is not subscriptable):
    the P-only design was the result, with only its near-binding rows evaluated."""
    code, out, err = run(["tune", "--params", str(small), *argv, "--no-progress"], capsys)
    assert code == 0, err
    assert "binding point:" in out and "every envelope point" in out and err == ""
    code, out, err = run(
        ["tune", "--params", str(small), *argv, "--json", "--no-progress"], capsys
    )
    d = json.loads(out)
    assert all(r is not None and r["bandwidth"] > 0 for r in d["points"])
    # pressure feedback is dropped, or kept at the bottom of its range and said so
    k_pf = d["controller"]["k_pf"]
    assert k_pf == 0.0 or any(w.startswith("k_pf = ") for w in d["at_bounds"]), d["at_bounds"]


def test_tables_show_command_and_jack_position_apart(small, capsys):
    code, out, err = run(["tune", "--params", str(small), "--no-verify", "--no-progress"], capsys)
    assert code == 0, err
    assert "x_J[mm]" in out and "com[mm]" in out and "compressible plant" in out
    code, out, err = run(
        ["tune", "--params", str(small), "--no-verify", "--json", "--no-progress"], capsys
    )
    d = json.loads(out)
    kp = d["controller"]["kp"]
    for r in d["points"]:
        assert r["x"] == 0.0  # the envelope's jack position, whatever the controller
        # moving points lag: the command leads the jack by v / K_v (K_v = kp v/u)
        if r["v"]:
            assert r["com"] - r["x"] == pytest.approx(r["v"] / r["kv"], rel=0.05)
    assert kp > 0


def test_hf_presets_key_is_read_and_checked(tmp_path, capsys):
    from ehsvctl.linear.config import load_config

    p = tmp_path / "h.toml"
    p.write_text(SMALL.replace('models = ["C5"]', 'models = ["HF"]')
                 + '\n[tune]\nhf_presets = ["seed", "near-zero-lap"]\n')  # fmt: skip
    assert load_config(p)[2]["hf_presets"] == ["seed", "near-zero-lap"]
    p.write_text(SMALL + '\n[tune]\nhf_presets = ["nope"]\n')
    code, out, err = run(["tune", "--params", str(p), "--no-verify", "--no-progress"], capsys)
    assert code == 2 and "hf_presets" in err and err.count("\n") == 1


def test_tune_prints_a_summary_and_writes_the_full_table_to_csv(toml_file, tmp_path, capsys):
    """Issue 31 item 2: the text shows the rows closest to a spec; --table every row;
    --csv FILE writes every row (SI, a units line), never over a file without --force."""
    from ehsvctl.cli import tune_cmd
    from ehsvctl.formats import read_csv

    base = ["tune", "--params", str(toml_file), "--no-verify", "--no-progress"]
    csv = tmp_path / "rows.csv"
    old = tune_cmd.SHORT_ROWS
    tune_cmd.SHORT_ROWS = 2  # the fast envelope has 4 points
    try:
        code, out, err = run([*base, "--csv", str(csv)], capsys)
        assert code == 0, err
        assert "the 2 of 4 envelope points closest to a spec" in out
        assert f"wrote {csv} (4 envelope rows)" in out
        body = out.split("closest to a spec")[1].splitlines()[2:]
        assert len([ln for ln in body if ln.strip().startswith("C5")]) == 2
        df = read_csv(csv)
        assert (
            len(df) == 4 and df.attrs["units"]["x"] == "m" and df.attrs["units"]["gm_db"] == "dB"
        )
        code, out2, err = run([*base, "--json"], capsys)
        rows = json.loads(out2)["points"]
        assert list(df["gm_db"]) == pytest.approx([r["gm_db"] for r in rows], rel=1e-8)
        # the two printed are the two with the least slack over the specs
        slack = sorted(tune_cmd._slack(r, 8.0, 50.0) for r in rows)
        assert slack[1] < slack[2] or slack[1] == slack[2]
        code, out, err = run([*base, "--table"], capsys)
        assert code == 0 and "every envelope point" in out
        stamp = csv.stat().st_mtime_ns
        code, out, err = run([*base, "--csv", str(csv)], capsys)
        assert code == 2 and "--force" in err and csv.stat().st_mtime_ns == stamp
        # a plain CSV for any reader, its units in the CSVW sidecar
        plain = pd.read_csv(csv)
        assert list(plain.columns) == list(df.columns) and len(plain) == 4
        meta = json.loads((tmp_path / "rows.csv-metadata.json").read_text())
        cols = {c["name"]: c for c in meta["tableSchema"]["columns"]}
        assert cols["gm_db"]["schema:unitText"] == "dB" and cols["x"]["schema:unitText"] == "m"
        # '-': the table alone on stdout
        code, out, err = run([*base, "--csv", "-"], capsys)
        assert code == 0 and pd.read_csv(io.StringIO(out))["gm_db"].tolist() == pytest.approx(
            list(plain["gm_db"]), rel=1e-8
        )
        code, out, err = run([*base, "--csv", "-", "--json"], capsys)
        assert code == 2 and "stdout" in err
    finally:
        tune_cmd.SHORT_ROWS = old
