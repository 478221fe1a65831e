"""Fit data are checked like simulation inputs: the envelope, unit typos, one model per file."""

import json

import numpy as np
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.twin import MapData, SeriesData, fit, load_data
from ehsvctl.twin.checks import check_series
from ehsvctl.twin.fit import DataWarning

SC = ehsvctl.Scenario(
    com=[(0.0, 0.0), (0.02, 0.01), (0.15, -0.005)],
    load=[(0.0, 0.0), (0.08, 6e3)],
    psr=[(0.0, 20e6), (0.1, 15e6)],
    t_end=0.25,
)


@pytest.fixture(scope="module")
def run():
    return ehsvctl.EHA("C5").simulate(SC, dt=1e-3)


def _csv(path, cols):
    names = list(cols)
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*cols.values(), strict=True):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def _cols(run, **scale):
    cols = {n: np.asarray(run[n] if n != "t" else run.t, dtype=float) for n in
            ("t", "com", "load", "psr", "x", "xs", "p12")}  # fmt: skip
    for n, k in scale.items():
        cols[n] = cols[n] * k
    return cols


@pytest.mark.parametrize(
    "scale, match",
    [
        (dict(psr=1e-6), "psr peaks at 20 Pa.*MPa or bar"),
        (dict(p12=1e-6), "p12 peaks at .* Pa while psr .* MPa or bar; give P12 in Pa"),
        (dict(t=1e3), "sampled every 1 s .* looks like ms; give t in s"),
        (dict(com=1e3), "column com = .* looks like mm"),
        (dict(x=1e3), "column x = .* looks like mm"),
        (dict(xs=1e3), "column xs = .* looks like mm"),
        (dict(load=28 * 14.1e3 / 9e3), "exceeds 2.5 x the stall force"),
    ],
)
def test_unit_typos_and_envelope_are_refused(run, tmp_path, scale, match):
    cols = _cols(run, **scale)
    path = _csv(tmp_path / "s.csv", cols)
    with pytest.raises(ValueError, match=match):
        fit(path, "C5", ["gpq"])


def test_positions_in_mm_inside_one_metre(tmp_path, run):
    """A sub-metre command in mm (0.5 for 0.5 mm) passes the reader's 1 m bound
    but not the stroke; the hint says mm."""
    cols = _cols(run)
    cols["com"] = np.where(cols["com"] > 0, 0.5, cols["com"])
    with pytest.raises(ValueError, match=r"leaves the stroke .*in mm\? give positions in m"):
        fit(_csv(tmp_path / "s.csv", cols), "C5", ["gpq"])
    # a command 0.2 m beyond the stroke (no mm reading explains it)
    cols["com"] = np.where(cols["com"] > 0, 0.25, cols["com"])
    with pytest.raises(ValueError, match=r"range \[-0.005, 0.25\] m leaves the stroke"):
        fit(_csv(tmp_path / "s.csv", cols), "C5", ["gpq"])
    d = SeriesData(run.t, run["com"], run["load"], run["psr"], {"x": 1e3 * run["x"]})
    with pytest.raises(ValueError, match=r"measured x = .* leaves the stroke .*in mm"):
        fit(d, "C5", ["gpq"])


def test_load_in_kn_is_flagged(run):
    d = SeriesData(run.t, run["com"], run["load"] * 1e-3, run["psr"], {"x": run["x"]})
    flags = check_series(d, ehsvctl.EHA("C5"))
    assert len(flags) == 1 and "load peaks at 6 N" in flags[0] and "in kN" in flags[0]
    assert check_series(SeriesData.from_result(run), ehsvctl.EHA("C5")) == []


def test_map_typos(tmp_path):
    d = MapData.from_law("C5", xs=np.linspace(-3e-4, 3e-4, 11), q=[0.0, 2e-5], psr=[20e6])
    with pytest.raises(ValueError, match="looks like L/min"):
        fit(MapData(d.xs, d.q * 6e4, d.psr, d.p12), "C5", ["gpq"])
    with pytest.raises(ValueError, match="column q = .* looks like L/min"):
        load_data(_csv(tmp_path / "m.csv", dict(xs=d.xs, q=d.q * 6e4, psr=d.psr, p12=d.p12)))
    with pytest.raises(ValueError, match="p12 peaks at .* MPa or bar"):
        load_data(_csv(tmp_path / "m.csv", dict(xs=d.xs, q=d.q, psr=d.psr, p12=d.p12 * 1e-6)))
    with pytest.raises(ValueError, match=r"\|P12\| peaks .* MPa or bar"):
        fit(MapData(d.xs, d.q, d.psr, d.p12 * 1e-6), "C5", ["gpq"])


def test_ehsvctl_own_tidy_outputs_need_a_model(tmp_path, capsys):
    """bench's trajectories.csv (C5 and the HF reference) and map's map.csv."""
    for args in (["bench", "--models", "C5"], ["map", "--models", "C5,HF"]):
        with pytest.raises(SystemExit) as e:
            main([*args, "--out", str(tmp_path / args[0])])
        assert e.value.code == 0
    traj, mp = tmp_path / "bench" / "trajectories.csv", tmp_path / "map" / "map.csv"
    for path in (traj, mp):
        with pytest.raises(SystemExit) as e:
            main(["fit", "--data", str(path), "--out", str(tmp_path / "no")])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "holds 2 models (C5, HF); choose one with" in err and "--model NAME" in err
    default = ehsvctl.valve("C5").params
    for path, extra in ((traj, ["--hold", "com,load,psr"]), (mp, [])):
        out = tmp_path / f"fit_{path.stem}"
        with pytest.raises(SystemExit) as e:
            main(["fit", "--data", str(path), "--model", "C5", "--out", str(out),
                  "--no-progress", *extra])  # fmt: skip
        assert e.value.code == 0
        rec = json.loads((out / "fit.json").read_text())
        # C5 fitted to its own run recovers its own (default) parameters
        assert rec["params"]["gpq"] == pytest.approx(default.gpq, rel=1e-3), path.name
        assert rec["params"]["clk"] == pytest.approx(default.clk, rel=1e-3), path.name
    with pytest.raises(ValueError, match="no rows of model 'C4'; the file holds C5, HF"):
        load_data(mp, model="C4")
    with pytest.raises(ValueError, match="valve map: hold= .* time series only"):
        load_data(mp, model="C5", hold="com")


def test_series_with_a_smeared_step_warns_but_fits(run):
    with pytest.warns(DataWarning, match="input com steps"):
        f = fit(SeriesData.from_result(run), "C5", ["gpq"])
    assert any("input com steps" in w for w in f.to_dict()["warnings"])
