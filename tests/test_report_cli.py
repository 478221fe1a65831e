"""`ehsvctl tune` and `ehsvctl report`: outputs, reproducibility from TOML, bad input."""

import base64
import json

import pytest

from ehsvctl.cli import main

FAST_TOML = """
[eha]
kp = 2.5

[envelope]
psr = [20e6]
load = [0.0, 0.5]
speed = [0.0, 0.25]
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


def test_tune_text_with_verification(capsys):
    code, out, err = run(["tune", "--models", "C5", "--gm", "6", "--pm", "45"], capsys)
    assert code == 0, err
    assert "tuned kp =" in out and "binding point: C5" in out
    assert "seed scenario C5: tracking NRMSE" in out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["tune", "--pm", "95"], "pm=95.0 deg is out of range"),
        (["tune", "--gm", "-3"], "gm=-3.0 dB is out of range"),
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
    assert m["small_step"]["C5"]["rel"] < 0.2
    assert not list(out.glob(".ehsvctl-*"))  # temporary directory cleaned up
    code, so, err = run(["report", "--out", str(out), "--params", str(toml_file)], capsys)
    assert code == 2 and "--force" in err
    code, so, err = run(
        ["report", "--out", str(out), "--params", str(toml_file), "--force"], capsys
    )
    assert code == 0, err
