"""Everyday use: reprs with units, dir(), warnings once at the user's line, CSV units,
TOML unit comments, figure labels, one voice per interface (CLI options vs API arguments)."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl._repr import si
from ehsvctl.io import read_csv, write_csv

ROOT = Path(__file__).resolve().parents[1]


# -- reprs ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "value, unit, text",
    [
        (2e7, "Pa", "20 MPa"),
        (-2.323e-4, "m", "-232.3 um"),
        (0.02, "m", "20 mm"),
        (10400.0, "N", "10.4 kN"),
        (0.0, "m", "0 m"),
        (1.5, "s", "1.5 s"),
        (3600.0, "s", "3600 s"),  # no ks
        (4.647e-4, "A", "464.7 uA"),
        (1.7e-26, "m/s", "1.7e-26 m/s"),  # round-off shown as it is, no prefix
        (412.58, "rad/s", "412.6 rad/s"),
        (float("inf"), "dB", "inf dB"),
    ],
)
def test_si_text(value, unit, text):
    assert si(value, unit) == text


@pytest.fixture(scope="module")
def c5_run():
    return ehsvctl.EHA("C5").simulate(ehsvctl.seed_scenario(), t_end=0.3)


def test_simresult_repr_is_short_with_units(c5_run):
    text = repr(c5_run)
    assert len(text) < 250 and "array(" not in text and "\n" not in text
    assert text.startswith("<SimResult C5: 301 samples, t 0 s to 300 ms;")
    x_max = 1e3 * c5_run["x"].max()
    assert f"x 0 m to {x_max:.4g} mm" in text and " MPa" in text and "cvodes" in text
    html = c5_run._repr_html_()
    assert html.count("<tr>") == 1 + 9  # header + the 9 signals of to_pandas()
    assert "<td>p12</td><td>Pa</td>" in html


def test_loop_metrics_repr_states_units():
    m = ehsvctl.LoopMetrics(
        gm_db=8.0, pm_deg=45.5, wcg=600.0, wcp=200.0, bandwidth=314.159, stable=True
    )
    assert repr(m) == (
        "LoopMetrics(GM 8 dB at 600 rad/s, PM 45.5 deg at 200 rad/s, "
        "bandwidth 314.2 rad/s (50 Hz), stable)"
    )


def test_operating_point_repr_and_html():
    eha = ehsvctl.EHA("C5")
    op = ehsvctl.trim(eha, com=0.0, load=3000.0, psr=20e6)
    text = repr(op)
    assert text.startswith("OperatingPoint(C5: com 0 m, load 3 kN, psr 20 MPa -> x ")
    assert f"p12 {op['p12'] * 1e-6:.4g} MPa" in text and "flags: dry-friction stick" in text
    assert len(text) < 250 and "array(" not in text
    assert "<td>psr</td><td>20 MPa</td>" in op._repr_html_()


def test_tune_and_bench_result_reprs():
    from ehsvctl.linear.tune import Envelope, TuneResult

    b = dict(model="HF", com=0.0, psr=12e6, load=-5e3, gm_db=6.0, pm_deg=61.0, bandwidth=250.0)
    pts = [dict(b, kp_max=7.0, v=0.0, wcg=1.0, wcp=1.0, stable=True)] * 3
    r = TuneResult(
        gain=7.264,
        kp0=2.0,
        gm_spec=6.0,
        pm_spec=45.0,
        binding=b,
        points=pts,
        envelope=Envelope(),
        params=ehsvctl.EHAParams(),
        verification={"C5": dict(tracking_nrmse=20.2, overshoot_pct=0.0)},
    )
    assert repr(r) == (
        "TuneResult(kp 7.264 A/m on the compressible plant for GM >= 6 dB, PM >= 45 deg over "
        "3 points; binding HF at com 0 m, psr 12 MPa, load -5 kN: GM 6 dB, PM 61 deg, "
        "bandwidth 250 rad/s; C5 tracking NRMSE 20.2 %)"
    )
    html = r._repr_html_()
    assert "<th>gm_db [dB]</th>" in html and "<th>bandwidth [rad/s]</th>" in html

    from test_bench import _result

    bench = _result()
    text = repr(bench)
    assert text.startswith("<BenchResult 3 models vs HF") and "NRMSE x [%]: A " in text
    assert "<table" in bench._repr_html_()


# -- dir() and lazy names ------------------------------------------------------------
def test_dir_lists_the_lazy_names_without_importing_them():
    code = (
        "import sys, ehsvctl; names = dir(ehsvctl); "
        "print('control' in sys.modules, all(n in names for n in ehsvctl._LAZY))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
    for name in ("trim", "linearize", "loop_metrics", "tune_gain", "seed_scenario"):
        assert name in dir(ehsvctl)


# -- warnings -----------------------------------------------------------------------
def test_linearisation_warning_once_at_the_users_line(tmp_path):
    user = tmp_path / "tour.py"
    user.write_text(
        "import ehsvctl\n"
        "eha = ehsvctl.EHA(valve='C5')\n"
        "op = ehsvctl.trim(eha, com=0.0, load=3000.0, psr=20e6)\n"
        "sys = ehsvctl.linearize(eha, op)\n"
        "m = ehsvctl.loop_metrics(ehsvctl.loop_transfer(eha, op))\n"
    )
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")  # not even Python's per-line registry dedups
        exec(compile(user.read_text(), str(user), "exec"), {"__name__": "tour"})
    lin = [w for w in rec if issubclass(w.category, ehsvctl.LinearizationWarning)]
    assert len(lin) == 1
    assert lin[0].filename == str(user) and lin[0].lineno == 4
    assert "dry-friction stick" in str(lin[0].message)


def test_warn_once_per_object_and_message():
    from ehsvctl._warn import warn

    class Thing:
        pass

    a, b = Thing(), Thing()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for obj in (a, a, b):
            warn("about it", UserWarning, once_for=obj)
        warn("about it again", UserWarning, once_for=a)
    assert [str(w.message) for w in rec] == ["about it", "about it", "about it again"]
    assert {w.filename for w in rec} == {__file__}


# -- CSV units and TOML comments --------------------------------------------------------
def test_csv_units_sidecar_round_trip(tmp_path):
    df = pd.DataFrame(dict(model=["C5", "HF"], t=[0.0, 0.1], p12=[1e6, 2e6]))
    f = write_csv(df, tmp_path / "a.csv", dict(model="-", t="s", p12="Pa"))
    assert f.read_text().splitlines()[0] == "model,t,p12"
    back = pd.read_csv(f)  # the defaults
    pd.testing.assert_frame_equal(back, df)
    assert read_csv(f).attrs["units"] == dict(model="-", t="s", p12="Pa")
    with pytest.raises(ValueError, match="no unit for column.*p12"):
        write_csv(df, tmp_path / "b.csv", dict(model="-", t="s"))
    assert not (tmp_path / "b.csv").exists()


def test_bench_csvs_carry_every_unit(tmp_path, monkeypatch):
    from test_bench import _result

    from ehsvctl.bench import BenchResult

    for name in ("plot", "plot_signals", "plot_nrmse"):  # figures: tested elsewhere
        monkeypatch.setattr(BenchResult, name, lambda self: plt.figure(figsize=(1, 1)))
    _result().save(tmp_path / "o")
    traj = read_csv(tmp_path / "o" / "trajectories.csv")
    units = traj.attrs["units"]
    assert list(units) == list(traj.columns)  # every column, in order
    assert (units["model"], units["t"], units["x"], units["v"]) == ("-", "s", "m", "m/s")
    assert (units["p12"], units["q"], units["i"], units["load"]) == ("Pa", "m^3/s", "A", "N")
    tab = read_csv(tmp_path / "o" / "nrmse.csv")
    assert tab.attrs["units"] == dict(model="-", signal="-", nrmse_pct="%")


def test_map_csv_carries_units(tmp_path, cli):
    code, out, _ = cli(["map", "--out", str(tmp_path), "--models", "C5"])
    assert code == 0 and out.strip().endswith("(1 model)")
    df = read_csv(tmp_path / "map.csv")
    assert df.attrs["units"] == dict(model="-", xs="m", q="m^3/s", psr="Pa", p12="Pa")
    assert len(df) == 7 * 241


def test_saved_params_toml_has_unit_comments(tmp_path):
    p = ehsvctl.EHAParams(mass=123.0)
    text = p.to_toml()
    assert ehsvctl.EHAParams.from_dict(tomllib.loads(text)["eha"]) == p
    rows = {r["name"]: r for r in ehsvctl.EHAParams.table()}
    for line in text.splitlines():
        if "=" in line and not line.startswith("#"):
            key = line.split("=")[0].strip()
            unit = rows[key]["unit"] or "-"
            assert re.search(rf"# \[{re.escape(unit)}\] ", line), line
    assert "mass = 123.0" in text and "# [kg] moving mass" in text
    assert "area = 7.05e-4 " in text  # shortest exact float, not 0.000705...
    assert "source" not in text and "; seed" in text.split("area =")[1].splitlines()[0]


# -- figures --------------------------------------------------------------------------
def test_signals_figure_shows_every_scored_signal_against_hf():
    from test_bench import _result

    b = _result()
    b.run_info.update(scenario_name="seed section 7", params_source="my.toml")
    fig = b.plot_signals()
    axes = np.array(fig.axes).reshape(2, 4)  # models A, C5 x signals x, v, xs, p12
    titles = [ax.get_title() for ax in axes[0]]
    assert [t.split(":")[0] for t in titles] == ["x", "v", "xs", "p12"]  # the CSV names
    assert "[mm]" in titles[0] and "[MPa]" in titles[3]
    score = b.nrmse.set_index(["model", "signal"]).nrmse_pct
    for r, m in enumerate(("A", "C5")):
        for c, s in enumerate(("x", "v", "xs", "p12")):
            (txt,) = axes[r, c].texts
            assert txt.get_text() == f"NRMSE {score[(m, s)]:.1f} %"
            # grey HF reference and the model, in display units
            hf = [ln for ln in axes[r, c].lines if ln.get_label() == "HF"]
            assert len(hf) == 1
    head = fig._suptitle.get_text()
    assert "scenario: seed section 7" in head and "parameters: my.toml" in head
    assert "(max y_HF - min y_HF)" in head
    plt.close(fig)


def test_nrmse_figure_labels_match_the_csv_and_state_the_normalisation():
    from test_bench import _result

    fig = _result().plot_nrmse()
    ax = fig.axes[0]
    labels = [t.get_text().split(":")[0] for t in ax.get_legend().get_texts()]
    assert labels == ["x", "v", "xs", "p12"]
    assert "NRMSE = 100 RMS(y - y_HF) / (max y_HF - min y_HF)" in ax.get_title()
    plt.close(fig)


def test_bench_figure_title_and_legible_legends():
    from test_bench import _result

    b = _result()
    b.run_info.update(scenario_name="gust.toml", params_source="/x/p.toml")
    fig = b.plot()
    assert fig._suptitle.get_text() == (
        "EHA test bench; scenario: gust.toml; parameters: /x/p.toml"
    )
    sizes = {
        t.get_fontsize() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
    }
    assert min(sizes) >= 9
    plt.close(fig)
    long = "EHA test bench; scenario: a very long scenario name, edited twice; parameters: x.toml"
    for fig in (b.plot(ncols=2, title=long + "\nsecond line"), b.plot_signals()):
        assert _inside(fig, fig._suptitle)  # wrapped and given room, not clipped
        plt.close(fig)


def _inside(fig, artist):
    fig.canvas.draw()
    box = artist.get_window_extent(fig.canvas.get_renderer())
    W, H = fig.canvas.get_width_height()
    return box.x0 >= 0 and box.y0 >= 0 and box.x1 <= W and box.y1 <= H


@pytest.mark.parametrize("models", [["HF"], ["C5", "HF"], list(ehsvctl.VALVE_MODELS)])
def test_map_title_is_not_clipped(models):
    fig = ehsvctl.pressure_flow_map(models).plot()
    assert _inside(fig, fig._suptitle)
    plt.close(fig)


def test_simresult_plot_legends_name_psr(c5_run):
    fig = c5_run.plot()
    labels = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert labels == ["P12 C5", "P_SR"]
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["x_J C5", "Com"]
    plt.close(fig)


# -- one voice per interface ------------------------------------------------------------
def test_top_level_help_shows_whole_first_lines(cli):
    from ehsvctl.cli import _common

    code, out, _ = cli(["--help"])
    assert code == 0 and "..." not in out.split("Commands:")[1]
    text = " ".join(out.split())
    group = _common.main_group
    for name in ("bench", "map", "params", "report", "scenario", "tune"):
        first = group.commands[name].help.strip().splitlines()[0]
        assert f"{name} {first}" in text
    code, out, _ = cli(["study", "--help"])  # a subgroup lists its commands whole too
    assert code == 0 and "..." not in out.split("Commands:")[1]


def test_api_and_cli_spell_force_their_own_way(tmp_path, cli):
    from ehsvctl.io import write_text

    f = tmp_path / "p.toml"
    f.write_text("")
    with pytest.raises(ValueError) as exc:
        write_text(f, "x")
    assert "use force=True" in str(exc.value) and "--force" not in str(exc.value)
    code, _, err = cli(["params", "--save", str(f)])
    assert code == 2 and "use --force" in err and "force=True" not in err
    out = tmp_path / "m"
    out.mkdir()
    (out / "map.csv").write_text("")
    code, _, err = cli(["map", "--out", str(out)])
    assert code == 2 and "use --force" in err and "force=True" not in err


def test_cli_solver_failure_suggests_cli_options(tmp_path, cli, monkeypatch):
    real = ehsvctl.EHA.simulate

    def simulate(self, *a, **k):
        if self.name == "C2":  # what Rosenbrock reports on C2 at the seed bench
            raise ehsvctl.SimulationError(
                "model C2: Rosenbrock failed between t = 0.49 and 0.5 s",
                model="C2",
                hint="try solver='auto' or tighter rtol/atol",
            )
        return real(self, *a, **k)

    monkeypatch.setattr(ehsvctl.EHA, "simulate", simulate)
    with pytest.raises(ehsvctl.SimulationError, match=r"; try solver='auto'"):
        ehsvctl.run_bench(models=["C2"], progress=False, solver="rosenbrock")
    args = ["bench", "--out", str(tmp_path / "o"), "--models", "C2", "--no-progress"]
    code, _, err = cli([*args, "--solver", "rosenbrock", "--t-end", "0.05"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "simulation failed: model C2: Rosenbrock failed between" in err
    assert "try --solver auto (CVODES/IDAS), or --keep-going to go on without C2" in err
    assert "solver='auto'" not in err and "rtol" not in err
    code, _, err = cli([*args, "--solver", "rosenbrock", "--t-end", "0.05", "--keep-going"])
    assert code == 0 and "ehsvctl: warning: model C2 skipped: model C2: Rosenbrock" in err
    assert "solver='auto'" not in err


def test_cli_messages_speakcli(cli):
    """No message in the CLI layer spells an API argument (name=value, force=True)."""
    for f in sorted((ROOT / "ehsvctl" / "cli").glob("*.py")):
        for s in re.findall(r'"([^"\n]*)"', f.read_text()):
            assert not re.search(r"\b[a-z_]+=(True|False|'[^']*')", s), (f.name, s)


# -- progress ----------------------------------------------------------------------------
#: commands that finish within ~2 s (no bar needed), and loop's tune/report (issue 8)
QUICK = {"map", "params", "scenario", "tune", "report"}


def test_long_commands_have_a_progress_switch():
    from ehsvctl.cli import _register
    from ehsvctl.cli._common import main_group

    _register()

    def leaves(group, prefix=""):
        for name, cmd in group.commands.items():
            if hasattr(cmd, "commands"):
                yield from leaves(cmd, f"{prefix}{name} ")
            else:
                yield f"{prefix}{name}", cmd

    checked = []
    for name, cmd in leaves(main_group):
        if name.split()[0] in QUICK or name == "study metrics":
            continue
        opts = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)}
        assert {"--progress", "--no-progress"} <= opts, name
        checked.append(name)
    assert {"bench", "export", "monitor", "study run"} <= set(checked)


def test_stages_bar_names_the_step_on_stderr(capsys):
    from ehsvctl._progress import stages

    seen = list(stages(["accuracy", "compile"], "ehsvctl export: c", True))
    err = capsys.readouterr().err
    assert seen == ["accuracy", "compile"] and "ehsvctl export: c" in err and "compile" in err
    assert list(stages(["a"], "x", False)) == ["a"] and capsys.readouterr().err == ""


# -- figure files and the user's matplotlib backend ---------------------------------
_STUDY = (
    "from ehsvctl.study import Study\n"
    "st = Study.from_dict({'study': {'method': 'lhs', 'samples': 3, 'seed': 1,\n"
    "    'metrics': ['x_max'], 'solver': 'auto'},\n"
    "    'factors': {'mass': {'range': [200.0, 400.0]}},\n"
    "    'scenario': {'t_end': 0.05, 'com': [[0.0, 0.01]], 'load': [[0.0, 0.0]],\n"
    "    'psr': [[0.0, 2e7]]}})\n"
    "st.run(OUT, workers=1, progress=False)\n"
)


@pytest.mark.parametrize(
    "setup, env, backend",
    [
        ("import matplotlib; matplotlib.use('svg')", {}, "svg"),  # a notebook's inline, say
        ("", {"MPLBACKEND": "pdf"}, "pdf"),
        ("", {}, "agg"),  # nothing chosen: Agg, not a GUI toolkit
    ],
    ids=["use", "MPLBACKEND", "unchosen"],
)
def test_writing_figures_keeps_the_users_backend(tmp_path, setup, env, backend):
    """``Study.run(out)`` (and every writer through ``ehsvctl._mpl``) picks Agg
    only where no backend was chosen; an explicit choice stays and still
    writes the PNGs."""
    out = tmp_path / "o"
    prog = (
        f"{setup}\nOUT = {str(out)!r}\n{_STUDY}"
        "import matplotlib; print(matplotlib.get_backend().lower())\n"
    )
    e = {k: v for k, v in __import__("os").environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                       env={**e, **env}, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == backend
    for name in ("indices.png", "scatter.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
