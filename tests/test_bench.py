"""NRMSE (hand-checked), bench tables/figures on synthetic data, CLI bad input."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pandas as pd
import pytest

from ehsvctl.bench import OUTPUT_NAMES, BenchResult, _order, plot_bench, plot_nrmse
from ehsvctl.metrics import nrmse, nrmse_table
from ehsvctl.valves import VALVE_MODELS


# -- NRMSE -----------------------------------------------------------------
def test_nrmse_hand_value():
    # errors (0, 0, 1): RMS = sqrt(1/3); reference range 1 -> 57.735 %
    assert nrmse([0.0, 1.0, 2.0], [0.0, 1.0, 1.0]) == pytest.approx(100 / math.sqrt(3))


def test_nrmse_offset_and_scale():
    t = np.linspace(0, 1, 1001)
    ref = 3.0 * np.sin(2 * np.pi * t)  # range 6
    assert nrmse(ref + 0.06, ref) == pytest.approx(1.0, rel=1e-12)  # RMS 0.06 / 6
    # normalised: scaling both signals leaves the score unchanged
    assert nrmse(1e6 * (ref + 0.06), 1e6 * ref) == pytest.approx(1.0, rel=1e-12)
    # sine error of amplitude a has RMS a/sqrt(2)
    err = 0.3 * np.sin(2 * np.pi * t)
    assert nrmse(ref + err, ref) == pytest.approx(100 * 0.3 / math.sqrt(2) / 6.0, rel=1e-3)


def test_nrmse_identical_is_zero_and_not_symmetric():
    a = np.array([0.0, 2.0, 1.0])
    assert nrmse(a, a) == 0.0
    b = np.array([0.0, 4.0, 2.0])
    # the normaliser is the reference's range, so swapping arguments changes it
    assert nrmse(b, a) == pytest.approx(2 * nrmse(a, b))


@pytest.mark.parametrize(
    "y, ref, match",
    [
        ([1.0, 2.0], [1.0, 2.0, 3.0], "shapes differ"),
        ([], [], "no samples"),
        ([1.0, np.nan], [0.0, 1.0], "NaN or inf"),
        ([1.0, 2.0], [0.0, np.inf], "NaN or inf"),
        ([1.0, 2.0], [5.0, 5.0], "constant"),
    ],
)
def test_nrmse_bad_input(y, ref, match):
    with pytest.raises(ValueError, match=match):
        nrmse(y, ref)


def _synthetic(models=("A", "C5", "HF"), n=301):
    t = np.round(np.arange(n) * 1e-3, 12)
    rows = []
    for k, m in enumerate(models):
        off = 0.0 if m == "HF" else 1e-4 * (k + 1)
        x = 0.02 * (1 - np.exp(-t / 0.03)) + off
        rows.append(
            pd.DataFrame(
                dict(
                    model=m,
                    t=t,
                    com=np.where(t >= 0, 0.02, 0.0),
                    x=x,
                    v=np.gradient(x, t) + off,
                    xs=1e-4 * np.exp(-t / 0.03) + 1e-6 * k,
                    p12=1e6 * np.sin(20 * t) + 1e4 * k,
                    q=1e-4 * np.exp(-t / 0.03),
                    i=0.01 * np.exp(-t / 0.03),
                    psr=np.where((t > 0.1) & (t < 0.2), 12e6, 20e6),
                    load=np.where(t > 0.05, 10400.0, 0.0),
                )
            )
        )
    return pd.concat(rows, ignore_index=True)


def test_nrmse_table_matches_function():
    df = _synthetic()
    tab = nrmse_table(df)
    assert list(tab.columns) == ["model", "signal", "nrmse_pct"]
    assert set(tab["model"]) == {"A", "C5"}  # reference excluded
    assert len(tab) == 2 * 4
    hf, a = df[df.model == "HF"], df[df.model == "A"]
    got = tab.set_index(["model", "signal"]).loc[("A", "x"), "nrmse_pct"]
    # constant offset 1e-4 over an HF range of x
    span = hf["x"].max() - hf["x"].min()
    assert got == pytest.approx(100 * 1e-4 / span)
    assert got == pytest.approx(nrmse(a["x"], hf["x"]))


def test_nrmse_table_errors():
    df = _synthetic(models=("A", "C5"))
    with pytest.raises(ValueError, match="reference model 'HF'"):
        nrmse_table(df)
    df = _synthetic()
    with pytest.raises(ValueError, match="lack column"):
        nrmse_table(df.drop(columns="p12"))
    bad = df[~((df.model == "A") & (df.t > 0.2))]
    with pytest.raises(ValueError, match="time grid"):
        nrmse_table(bad)


def test_order_always_adds_hf_first_and_rejects_unknown():
    assert _order(["C5"]) == ("HF", "C5")
    assert _order(["C5", "A", "HF"]) == ("HF", "A", "C5")
    assert _order(None)[0] == "HF" and set(_order(None)) == set(VALVE_MODELS)
    with pytest.raises(ValueError, match="unknown valve model.*C4.*allowed"):
        _order(["C5", "C4"])


# -- figures and saving on synthetic data ------------------------------------
def _result():
    df = _synthetic()
    return BenchResult(trajectories=df, nrmse=nrmse_table(df), run_info={"a": np.float64(1.5)})


def test_plot_bench_layout():
    import matplotlib.pyplot as plt

    fig = plot_bench(_synthetic())
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 3 + 2  # 3 models + F_R + P_SR
    labels = [ax.get_ylabel() for ax in visible]
    assert labels[-2:] == ["F_R [kN]", "P_SR [MPa]"]
    # x_J shown in mm: synthetic HF settles near 20 mm
    line = visible[2].get_lines()[-1]
    assert 19.0 < np.max(line.get_ydata()) < 20.5
    # HF panel does not overlay itself: Com + x_J only
    assert len(visible[2].get_lines()) == 2 and len(visible[0].get_lines()) == 3
    plt.close(fig)
    with pytest.raises(ValueError, match="not in trajectories"):
        plot_bench(_synthetic(), models=["C3"])


def test_plot_nrmse_bars():
    import matplotlib.pyplot as plt

    tab = nrmse_table(_synthetic())
    fig = plot_nrmse(tab)
    ax = fig.axes[0]
    heights = sorted(p.get_height() for p in ax.patches)
    assert heights == pytest.approx(sorted(tab["nrmse_pct"]))
    plt.close(fig)


def test_save_writes_all_and_refuses_overwrite(tmp_path):
    r = _result()
    out = tmp_path / "run"
    r.save(out)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_NAMES)
    back = pd.read_csv(out / "trajectories.csv", comment="#")
    assert list(back.columns) == [
        "model",
        "t",
        "com",
        "x",
        "v",
        "xs",
        "p12",
        "q",
        "i",
        "psr",
        "load",
    ]
    assert json.loads((out / "run.json").read_text()) == {"a": 1.5}
    before = (out / "nrmse.csv").read_text()
    with pytest.raises(ValueError, match=r"use force=True"):  # the API's voice
        r.save(out)
    assert (out / "nrmse.csv").read_text() == before
    r.save(out, force=True)
    assert not [p for p in out.iterdir() if p.name.startswith(".ehsvctl-")]


def test_save_failure_leaves_nothing(tmp_path, monkeypatch):
    r = _result()

    def boom(self):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(BenchResult, "plot_nrmse", boom)
    with pytest.raises(RuntimeError, match="figure failed"):
        r.save(tmp_path / "o")
    assert list(tmp_path.iterdir()) == []  # no OUT (this save made it), no temp folder


# -- CLI: bad input and safe outputs -----------------------------------------
def _cli(args, capsys):
    from ehsvctl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(args)
    cap = capsys.readouterr()
    return exc.value.code, cap.out, cap.err


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--models", "C5,C4"], "unknown valve model(s) C4; allowed"),
        (["--dt", "0"], "Invalid value for '--dt'"),
    ],
)
def test_cli_bad_options_exit_2(tmp_path, capsys, extra, match):
    code, _, err = _cli(["bench", "--out", str(tmp_path / "o"), "--no-progress", *extra], capsys)
    assert code == 2
    assert match in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "run.json").exists()


@pytest.mark.parametrize(
    "kind, text, match",
    [
        ("params", "[eha]\nkp = \n", "malformed TOML"),
        ("params", "[eha]\nkp = -1.0\n", "kp"),
        ("params", "[eha]\nkpp = 1.0\n", "unknown parameter(s) kpp"),
        (
            "scenario",
            "[scenario]\nt_end = 1.0\ncom = [[0.0, 0.01]]\nload = [[0.0, 0.0]]\nx = 1\n",
            "unknown scenario key(s) x",
        ),
        ("scenario", "[scenario\n", "malformed TOML"),
    ],
)
def test_cli_bad_toml_exit_2(tmp_path, capsys, kind, text, match):
    f = tmp_path / f"{kind}.toml"
    f.write_text(text)
    code, _, err = _cli(
        ["bench", "--out", str(tmp_path / "o"), "--no-progress", f"--{kind}", str(f)], capsys
    )
    assert code == 2
    assert match in err and len(err.strip().splitlines()) == 1


def test_cli_missing_file_exit_2(tmp_path, capsys):
    code, _, err = _cli(
        [
            "bench",
            "--out",
            str(tmp_path / "o"),
            "--no-progress",
            "--params",
            str(tmp_path / "nope.toml"),
        ],
        capsys,
    )
    assert code == 2 and "not found" in err


def test_cli_runs_adds_hf_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "o"
    code, stdout, _ = _cli(["bench", "--out", str(out), "--models", "C5", "--no-progress"], capsys)
    assert code == 0
    traj = pd.read_csv(out / "trajectories.csv", comment="#")
    assert list(dict.fromkeys(traj["model"])) == ["C5", "HF"]  # HF always run
    tab = pd.read_csv(out / "nrmse.csv", comment="#")
    assert set(tab["signal"]) == {"x", "v", "xs", "p12"} and set(tab["model"]) == {"C5"}
    info = json.loads((out / "run.json").read_text())
    assert info["reference"] == "HF" and set(info["solver_stats"]) == {"HF", "C5"}
    assert info["parameters"]["valves"]["C5"]["xss"] == pytest.approx(1e-4)
    assert "casadi" in info["versions"] and info["wall_time_s"]["total"] > 0
    assert "C5" in stdout
    # the table in nrmse.csv is the function applied to trajectories.csv
    c5, hf = traj[traj.model == "C5"], traj[traj.model == "HF"]
    row = tab[(tab.model == "C5") & (tab.signal == "v")].nrmse_pct.iloc[0]
    assert row == pytest.approx(nrmse(c5.v.to_numpy(), hf.v.to_numpy()), rel=1e-5)
    stamp = (out / "trajectories.csv").stat().st_mtime_ns
    code, _, err = _cli(["bench", "--out", str(out), "--models", "C5", "--no-progress"], capsys)
    assert code == 2 and "--force" in err
    assert (out / "trajectories.csv").stat().st_mtime_ns == stamp


def _failing_simulate(fail_on):
    import ehsvctl

    real = ehsvctl.EHA.simulate

    def simulate(self, *a, **k):
        if self.name in fail_on:
            raise ehsvctl.SimulationError(f"model {self.name}: CVODES failed at t = 0.4 s")
        return real(self, *a, **k)

    return simulate


def test_cli_solver_failure_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import ehsvctl

    monkeypatch.setattr(ehsvctl.EHA, "simulate", _failing_simulate({"C5"}))
    code, _, err = _cli(
        ["bench", "--out", str(tmp_path / "o"), "--models", "C5", "--no-progress"], capsys
    )
    assert code == 2  # the README's policy (issue 9): every failure exits 2
    assert "simulation failed: model C5" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "trajectories.csv").exists()


def test_keep_going_skips_failed_model_but_never_hf(monkeypatch):
    import ehsvctl

    monkeypatch.setattr(ehsvctl.EHA, "simulate", _failing_simulate({"C5"}))
    b = ehsvctl.run_bench(models=["C3", "C5"], progress=False, keep_going=True)
    assert b.models == ("C3", "HF")
    assert "C5" in b.run_info["failures"] and set(b.nrmse.model) == {"C3"}
    monkeypatch.setattr(ehsvctl.EHA, "simulate", _failing_simulate({"HF"}))
    with pytest.raises(ehsvctl.SimulationError, match="model HF"):
        ehsvctl.run_bench(models=["C3"], progress=False, keep_going=True)


def _default_bench_nrmse(models=("C5",)):
    import ehsvctl

    b = ehsvctl.run_bench(models=list(models), progress=False)
    return b.nrmse.set_index(["model", "signal"]).nrmse_pct


def test_cli_rosenbrock_bench_matches_default_c2_included(tmp_path, capsys):
    # C2 failed here until Rosenbrock's graph cut its exp tails (integrators.cut_exp_tails);
    # --keep-going on a failing model: tests/test_ergonomics.py
    out = tmp_path / "o"
    code, stdout, err = _cli(
        [
            "bench",
            "--out",
            str(out),
            "--models",
            "C2,C5",
            "--no-progress",
            "--solver",
            "rosenbrock",
            "--keep-going",
        ],
        capsys,
    )
    assert code == 0
    assert err.strip() == ""  # no skipped model, no CasADi chatter
    info = json.loads((out / "run.json").read_text())
    assert {m: s["solver"] for m, s in info["solver_stats"].items()} == {
        "HF": "rosenbrock",
        "C2": "rosenbrock",
        "C5": "rosenbrock",
    }
    tab = pd.read_csv(out / "nrmse.csv", comment="#").set_index(["model", "signal"]).nrmse_pct
    ref = _default_bench_nrmse(("C2", "C5"))
    for model, sig in itertools.product(("C2", "C5"), ("x", "v", "xs", "p12")):
        assert tab[model, sig] == pytest.approx(ref[model, sig], abs=0.01)  # % points


def test_cli_bad_solver_exit_2(tmp_path, capsys):
    code, _, err = _cli(
        ["bench", "--out", str(tmp_path / "o"), "--no-progress", "--solver", "rk4"], capsys
    )
    assert code == 2 and "rk4" in err


def test_compressible_bench_runs_the_flow_form_laws_and_names_the_skipped(tmp_path, capsys):
    """Issue 25 item 5: a compressible parameter set (as `tune --save` writes) runs every
    law with a flow form; C1 (none: P12 saturates independently of flow) is left out
    with the reason, on stderr and in run.json; the plant is named."""
    import ehsvctl

    params = tmp_path / "comp.toml"
    ehsvctl.EHAParams(compressible=True).to_toml(params)
    out = tmp_path / "o"
    argv = ["bench", "--out", str(out), "--models", "C1,C5", "--params", str(params)]
    code, stdout, err = _cli([*argv, "--no-progress"], capsys)
    assert code == 0, err
    assert "C1 not run on the compressible plant: no flow form" in err
    assert "compressible plant" in stdout
    info = json.loads((out / "run.json").read_text())
    assert info["plant"] == "compressible" and set(info["skipped"]) == {"C1"}
    assert info["models"] == ["C5", "HF"] and info["parameters"]["eha"]["compressible"]
    traj = pd.read_csv(out / "trajectories.csv", comment="#")
    assert set(traj["model"]) == {"C5", "HF"}
    # a rigid bench skips nothing
    rigid = BenchResult(traj, pd.DataFrame(), dict(plant="rigid", scenario_name="seed"))
    assert "rigid plant" in rigid.title
