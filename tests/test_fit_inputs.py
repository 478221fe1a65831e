"""Series inputs replayed as they were measured: zero-order hold, jumps, the smear warning.

A C5 actuator run with known G_PQ = 6.1e11, C_Lk = 3.3e-13 on stepped inputs
(command reversals under load and a supply dip, steps on the 1 ms samples),
sampled at 1 ms without noise: replayed linearly, each step becomes a 1 ms
ramp and the fit bends G_PQ and C_Lk to absorb it; replayed as held (or with
the step times given twice in the file) the fit recovers the truth.
"""

import json
import warnings

import numpy as np
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.twin import SeriesData, fit, load_data
from ehsvctl.twin.fit import DataWarning

TRUE = dict(gpq=6.1e11, clk=3.3e-13)
STEPPED = ehsvctl.Scenario(
    com=[(0.0, 0.0), (0.05, 0.015), (0.3, -0.01), (0.55, 0.012), (0.8, -0.004)],
    load=[(0.0, 0.0), (0.15, 9e3), (0.45, -7e3), (0.7, 6e3)],
    psr=[(0.0, 20e6), (0.35, 12e6), (0.5, 20e6)],
    t_end=1.0,
)


@pytest.fixture(scope="module")
def run():
    return ehsvctl.EHA("C5", valve_params=TRUE).simulate(STEPPED, dt=1e-3, rtol=1e-9, atol=1e-11)


def _rel(f):
    return {k: f.params_[k] / v - 1.0 for k, v in TRUE.items()}


def test_held_inputs_recover_the_truth_and_linear_ones_warn(run):
    lin = SeriesData.from_result(run, signals=("x",))
    with pytest.warns(DataWarning, match=r"input com steps .*\(--hold com\)"):
        f_lin = fit(lin, "C5", ["gpq", "clk"])
    # the ramps bias the fit by far more than its own interval
    assert abs(_rel(f_lin)["gpq"]) > 0.005
    lo, hi = f_lin.ci_["gpq"]
    assert not lo < TRUE["gpq"] < hi
    held = SeriesData.from_result(run, signals=("x",), hold="all")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing smeared, nothing to warn about
        f = fit(held, "C5", ["gpq", "clk"])
    for name, e in _rel(f).items():
        assert abs(e) < 1e-3, (name, e)  # the target: 0.1 %
    assert f.to_dict()["data"]["inputs"] == dict.fromkeys(("com", "load", "psr"), "hold")
    # the same by the estimator's hold= (over the data's own setting)
    f2 = fit(lin, "C5", ["gpq", "clk"], hold=["com", "load", "psr"])
    assert f2.params_ == pytest.approx(f.params_, rel=1e-9)


def test_noisy_held_series_intervals_cover(run):
    d = SeriesData.from_result(run, signals=("x",), noise=0.01, seed=3, hold="all")
    f = fit(d, "C5", ["gpq", "clk"])
    for name, want in TRUE.items():
        lo, hi = f.ci_[name]
        assert lo < want < hi, name


def _write(path, rows):
    with open(path, "w") as fh:
        fh.write("t,com,load,psr,x\n")
        for r in rows:
            fh.write(",".join(repr(float(v)) for v in r) + "\n")


def _rows(run):
    cols = [run.t, run["com"], run["load"], run["psr"], run["x"]]
    return [tuple(r) for r in zip(*cols, strict=True)]


def test_jumps_in_the_file_and_hold_on_the_cli(run, tmp_path, capsys):
    """A time given twice: the inputs jump there (before, then after), and the
    second row's x is the observation."""
    rows = _rows(run)
    jumps, sw = [], np.array(STEPPED.switch_times)
    for k, r in enumerate(rows):
        if k and np.min(np.abs(sw - r[0])) < 1e-9:
            jumps.append((r[0], *rows[k - 1][1:4], r[4]))
        jumps.append(r)
    _write(tmp_path / "jumps.csv", jumps)
    _write(tmp_path / "stepped.csv", rows)
    d = load_data(tmp_path / "jumps.csv")
    assert len(d) == len(rows) and d.t.size == len(rows) + len(sw)
    assert d.scenario.switch_times == STEPPED.switch_times
    for name, args in (("jumps", []), ("stepped", ["--hold", "com,load,psr"])):
        out = tmp_path / f"fit_{name}"
        with pytest.raises(SystemExit) as e:
            main(["fit", "--data", str(tmp_path / f"{name}.csv"), "--out", str(out),
                  "--no-progress", *args])  # fmt: skip
        assert e.value.code == 0
        rec = json.loads((out / "fit.json").read_text())
        for k, v in TRUE.items():
            assert rec["params"][k] == pytest.approx(v, rel=1e-3), (name, k)
        assert "steps by" not in capsys.readouterr().err


def test_hold_from_a_config_file(run, tmp_path):
    _write(tmp_path / "s.csv", _rows(run))
    cfg = tmp_path / "fit.toml"
    cfg.write_text(
        '[fit]\ndata = "s.csv"\nparams = ["gpq", "clk"]\nhold = ["com", "load", "psr"]\n'
    )
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as e:
        main(["fit", "--config", str(cfg), "--out", str(out), "--no-progress"])
    assert e.value.code == 0
    rec = json.loads((out / "fit.json").read_text())
    assert rec["data"]["inputs"]["com"] == "hold"
    assert rec["params"]["clk"] == pytest.approx(TRUE["clk"], rel=1e-3)


@pytest.mark.parametrize(
    "hold, err, match",
    [
        ("com,speed", ValueError, r"unknown input\(s\) speed; allowed: com, load, psr"),
        (3, TypeError, "list of input names"),
    ],
)
def test_bad_hold_names(run, hold, err, match):
    with pytest.raises(err, match=match):
        SeriesData.from_result(run, hold=hold)


def test_a_time_given_three_times_is_refused(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("t,com,load,psr,x\n0,0,0,2e7,0\n0.1,0,0,2e7,0\n0.1,0,0,2e7,0\n0.1,0,0,2e7,0\n")
    with pytest.raises(ValueError, match="line 5: t = 0.1 s is given three times"):
        load_data(p)
    with pytest.raises(ValueError, match="three times"):
        SeriesData([0, 0.1, 0.1, 0.1, 0.2], 0, 0, 2e7, {"x": np.zeros(5)})


def test_smooth_fast_inputs_do_not_warn():
    """A measured-like command (filtered moves over 15 samples) is no step."""
    t = np.round(np.arange(0.0, 0.3, 1e-3), 9)
    com = np.clip((t - 0.05) / 0.015, 0.0, 1.0) * 0.01
    d = SeriesData(t, com, 0.0, 2e7, {"x": com})
    from ehsvctl.twin.checks import smeared_steps

    assert smeared_steps(d, 5e-4) == []
    step = SeriesData(t, np.where(t >= 0.05, 0.01, 0.0), 0.0, 2e7, {"x": com})
    assert len(smeared_steps(step, 5e-4)) == 1
    assert smeared_steps(step, 2e-2) == []  # 1 ms is short against 20 ms dynamics
    assert (
        smeared_steps(SeriesData(step.t, step.com, 0.0, 2e7, {"x": com}, hold="com"), 5e-4) == []
    )
