"""Scenario templates and edits: `ehsvctl scenario`, Scenario.edit, seed defaults, bench edits."""

from __future__ import annotations

import json
import re
import tomllib
import warnings

import pandas as pd
import pytest

from ehsvctl.eha import Scenario, ScenarioWarning, seed_scenario
from ehsvctl.io import read_csv


# -- the template -------------------------------------------------------------
def test_show_prints_the_seed_as_commented_toml(cli):
    code, out, err = cli(["scenario", "--show"])
    assert code == 0 and err == ""
    table = tomllib.loads(out)["scenario"]
    assert Scenario.from_dict(table) == seed_scenario()
    lines = out.splitlines()
    assert lines[0].startswith("# ") and "SI units" in lines[0]
    units = {"t_end": "[s]", "x0": "[m]", "com": "[s, m]", "load": "[s, N]", "psr": "[s, Pa]"}
    for key, unit in units.items():
        (line,) = [ln for ln in lines if ln.startswith(f"{key} = ")]
        assert f"# {unit}" in line, line
    # the header says how to use it and names the edit options (the CLI's voice)
    assert "--scenario THIS_FILE" in out and "--psr-drop" in out and "--t-end" in out
    # without --save, the default action is --show
    code, out2, _ = cli(["scenario"])
    assert code == 0 and out2 == out


def test_save_writes_the_template_and_keeps_an_existing_file(tmp_path, cli):
    f = tmp_path / "sc.toml"
    code, out, _ = cli(["scenario", "--save", str(f)])
    assert code == 0 and f"wrote {f}" in out
    assert Scenario.from_toml(f) == seed_scenario()
    assert Scenario.from_toml(f).name == "seed section 7"
    f.write_text("# mine\n")
    code, _, err = cli(["scenario", "--save", str(f)])
    assert code == 2 and f.read_text() == "# mine\n"
    assert "use --force" in err and "force=True" not in err
    code, _, _ = cli(["scenario", "--save", str(f), "--force", "--psr", "18e6"])
    assert code == 0 and Scenario.from_toml(f).value("psr", 0.0) == 18e6


def test_template_round_trips_a_sampled_series(tmp_path):
    sc = Scenario(
        com=[(0.0, 0.0), (0.1, 0.01), (0.2, 0.01)],
        load=[(0.0, 0.0)],
        psr=[(0.0, 2e7)],
        t_end=0.3,
        interp={"com": "linear"},
    )
    f = tmp_path / "s.toml"
    sc.to_toml(f)
    assert Scenario.from_toml(f) == sc
    assert 'interp = "linear"' in f.read_text()


# -- edits (API: argument names) ------------------------------------------------
def test_edit_builds_the_timelines_by_hand_values():
    sc = seed_scenario().edit(
        psr=18e6,
        psr_drop=10e6,
        drop_window=(0.3, 0.5),
        load=5000.0,
        load_onset=0.1,
        com=[(0.0, 0.01), (0.2, 0.025)],
        t_end=0.8,
    )
    assert sc.psr == ((0.0, 18e6), (0.3, 8e6), (0.5, 18e6))
    assert sc.load == ((0.0, 0.0), (0.1, 5000.0))
    assert sc.com == ((0.0, 0.01), (0.2, 0.025))
    assert sc.t_end == 0.8 and sc.x0 == 0.0
    assert sc.switch_times == (0.1, 0.2, 0.3, 0.5)
    assert sc.name.startswith("seed section 7, ") and "drop 10 MPa 0.3-0.5 s" in sc.name
    # unedited parts stay; a level-only edit keeps the seed's drop depth and window
    s2 = seed_scenario().edit(psr=25e6)
    assert s2.psr == ((0.0, 25e6), (0.35, 17e6), (0.45, 25e6))
    assert s2.com == seed_scenario().com and s2.load == seed_scenario().load
    assert seed_scenario().edit(psr_drop=0.0).psr == ((0.0, 20e6),)
    assert seed_scenario().edit(load_onset=0.0).load == ((0.0, 10400.0),)
    assert seed_scenario().edit() == seed_scenario()


def test_edit_adds_a_drop_and_a_load_where_there_were_none():
    flat = Scenario(com=[(0.0, 0.01)], load=[(0.0, 0.0)], psr=[(0.0, 2e7)], t_end=1.0)
    sc = flat.edit(psr_drop=5e6, load=2000.0)
    assert sc.psr == ((0.0, 2e7), (0.35, 1.5e7), (0.45, 2e7))  # the seed's window
    assert sc.load == ((0.0, 2000.0),)  # from the start


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(psr_drop=3e7), r"^psr_drop=3e\+07 Pa is out of range; allowed range \[0, 2e\+07\)"),
        (dict(psr=-1.0), r"^psr=-1.0 Pa is out of range"),
        (dict(drop_window=(0.5, 0.4)), r"^drop_window=\(0.5, 0.4\) s; allowed: 0 < start < end"),
        (dict(drop_window=(1.5, 1.6)), r"^drop_window=.*after the end of the run \(1.2 s\)"),
        (dict(load_onset=2.0), r"^load_onset=2 s is out of range; allowed range \[0, 1.2\)"),
        (dict(t_end=0.0), r"^t_end=0.0 s is out of range"),
        (dict(com=[(0.0, 0.0), (0.1, 0.01), (0.05, 0.0)]), r"^com=.*not strictly increasing"),
        (dict(load=float("nan")), r"^load=nan must be finite"),
    ],
)
def test_edit_errors_name_the_argument(kw, match):
    with pytest.raises(ValueError, match=match):
        seed_scenario().edit(**kw)


def test_edit_refuses_timelines_of_another_shape():
    odd = seed_scenario().edit()
    odd = Scenario(odd.com, odd.load, [(0.0, 2e7), (0.1, 1e7), (0.2, 1.5e7)], 1.0)
    with pytest.raises(ValueError, match=r"psr=1e\+07 needs a supply timeline that is a level"):
        odd.edit(psr=1e7)
    series = Scenario.from_series([0.0, 0.1], [0.0, 0.01], 0.0, 2e7)
    with pytest.raises(ValueError, match="load=1 needs a step load"):
        series.edit(load=1.0)


def test_edit_warns_when_the_load_never_acts():
    with pytest.warns(ScenarioWarning, match="applied at 0.2 s, after the end of the run"):
        seed_scenario().edit(t_end=0.1, load=3000.0)


# -- left-out timelines ---------------------------------------------------------
def test_missing_timelines_take_the_seeds_with_a_note(tmp_path):
    f = tmp_path / "only_com.toml"
    f.write_text("[scenario]\ncom = [[0.0, 0.01], [0.5, 0.02]]\n")
    with pytest.warns(ScenarioWarning) as rec:
        sc = Scenario.from_toml(f)
    (w,) = rec
    assert "gives no load, psr, t_end: using the seed's" in str(w.message)
    assert "psr = [[0.0, 2e7], [0.35, 1.2e7], [0.45, 2e7]] [s, Pa]" in str(w.message)
    assert w.filename == __file__  # the note points at the caller's line
    seed = seed_scenario()
    assert sc.com == ((0.0, 0.01), (0.5, 0.02))
    assert (sc.load, sc.psr, sc.t_end) == (seed.load, seed.psr, seed.t_end)
    full = tmp_path / "full.toml"
    seed.to_toml(full)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file: no note
        assert Scenario.from_toml(full) == seed


# -- the command line: option names, notes, bench ---------------------------------
@pytest.mark.parametrize(
    "args, words",
    [
        (["--psr-drop", "3e7"], "ehsvctl: error: --psr-drop 3e+07 Pa is out of range"),
        (["--load-onset", "2"], "ehsvctl: error: --load-onset 2 s is out of range"),
        (["--drop-window", "1"], "Invalid value for '--drop-window': '1' is not START,END in s"),
        (["--com", "0:0.01,0.5"], "Invalid value for '--com'"),
        (["--psr", "0"], "Invalid value for '--psr'"),
        (["--t-end", "-1"], "Invalid value for '--t-end'"),
    ],
)
def test_cli_edit_errors_name_the_option(cli, args, words):
    code, out, err = cli(["scenario", *args])
    assert code == 2 and out == ""
    assert words in err and len(err.strip().splitlines()) == 1
    assert not re.search(r"\b(psr_drop|load_onset|drop_window|t_end)\b", err)  # no API names


def test_cli_edits_and_file_note(tmp_path, cli):
    f = tmp_path / "mine.toml"
    f.write_text("[scenario]\nt_end = 0.9\ncom = [[0.0, 0.01]]\n")
    code, out, err = cli(
        ["scenario", "--scenario", str(f), "--load", "4000", "--com", "0:0.01,0.4:0.02"]
    )
    assert code == 0
    (note,) = err.strip().splitlines()
    assert note.startswith("ehsvctl: note: scenario in ") and "gives no load, psr" in note
    sc = Scenario.from_dict(tomllib.loads(out)["scenario"])
    assert sc.com == ((0.0, 0.01), (0.4, 0.02)) and sc.t_end == 0.9
    assert sc.load == ((0.0, 0.0), (0.2, 4000.0))  # the seed's onset kept
    assert sc.name.startswith("mine.toml, ")


def test_bench_help_lists_the_edits_with_si_units(cli):
    code, out, _ = cli(["bench", "--help"])
    text = " ".join(out.split())
    assert code == 0
    for option, unit in [
        ("--psr", "[Pa]"),
        ("--psr-drop", "[Pa]"),
        ("--drop-window", "[s]"),
        ("--load", "[N]"),
        ("--load-onset", "[s]"),
        ("--com", "[s:m]"),
        ("--t-end", "[s]"),
    ]:
        i = text.index(f"{option} ")
        assert unit in text[i : i + 140], option


def test_bench_runs_the_edited_scenario(tmp_path, cli):
    out = tmp_path / "o"
    code, stdout, err = cli(
        [
            "bench",
            "--out",
            str(out),
            "--models",
            "C5",
            "--t-end",
            "0.5",
            "--psr",
            "15e6",
            "--psr-drop",
            "5e6",
            "--drop-window",
            "0.3,0.4",
            "--load",
            "3000",
            "--load-onset",
            "0.1",
            "--com",
            "0:0.01,0.25:0.02",
            "--progress",  # on (captured stderr is no terminal: off by default)
        ],
    )
    assert code == 0, err
    assert "ehsvctl bench" in err  # the progress bar, on stderr
    traj = read_csv(out / "trajectories.csv")
    hf = traj[traj.model == "HF"].set_index("t")
    assert hf.index.max() == pytest.approx(0.5)
    assert hf.loc[0.2, "psr"] == 15e6 and hf.loc[0.35, "psr"] == 10e6
    assert hf.loc[0.45, "psr"] == 15e6
    assert hf.loc[0.05, "load"] == 0.0 and hf.loc[0.15, "load"] == 3000.0
    assert hf.loc[0.2, "com"] == 0.01 and hf.loc[0.3, "com"] == 0.02
    info = json.loads((out / "run.json").read_text())
    assert info["scenario"]["psr"] == [[0.0, 15e6], [0.3, 10e6], [0.4, 15e6]]
    assert info["scenario_name"].startswith("seed section 7, t_end 0.5 s")
    assert info["params_source"] == "built-in defaults"
    assert info["scenario_edits"]["psr_drop"] == 5e6 and info["scenario_edits"]["t_end"] == 0.5
    # one build time per model: no integrator build_time beside build_s
    assert "build_time" not in json.dumps(info)
    walls = info["wall_time_s"]["per_model"]
    assert set(walls) == {"HF", "C5"}
    assert all(w["build_s"] > 0 and w["simulate_s"] > 0 for w in walls.values())
    assert traj.attrs["units"]["psr"] == "Pa"
    assert isinstance(pd.read_csv(out / "nrmse.csv", comment="#").nrmse_pct[0], float)
