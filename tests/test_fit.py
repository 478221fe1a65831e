"""ehsvctl.fit: recovery of known parameters from noisy data, CIs, identifiability, CLI.

Noise is additive Gaussian with a standard deviation of 1 % of each signal's
full scale (max |y|), the usual way a transducer's accuracy is quoted.
"""

import json
import tomllib
import warnings

import numpy as np
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.twin import (
    Calibration,
    IdentifiabilityWarning,
    MapData,
    ModelErrorWarning,
    SeriesData,
    fit,
    load_data,
)

TRUE_MAP = dict(gpq=5e11, clk=4e-13)
# A valve with 4x the seed's leakage: on the actuator C_Lk acts through
# k/(1 + k), k = G_PQ C_Lk (the pressure gain), so its trace in a time series
# is k/(1 + k) = 0.32 here against 0.13 with the seed's values.
TRUE_SERIES = dict(gpq=6e11, clk=8e-13)


def _noisy_map(seed=1):
    d = MapData.from_law(ehsvctl.valve("C5", **TRUE_MAP), psr=[12e6, 20e6])
    rng = np.random.default_rng(seed)
    noise = 0.01 * np.max(np.abs(d.p12)) * rng.standard_normal(len(d))
    return MapData(d.xs, d.q, d.psr, d.p12 + noise, source="synthetic C5")


def test_recovers_c5_from_a_noisy_map():
    f = fit(_noisy_map(), "C5", ["gpq", "clk"])  # starts from the seed's values
    for name, want in TRUE_MAP.items():
        assert f.params_[name] == pytest.approx(want, rel=0.02)
        lo, hi = f.ci_[name]
        assert lo < want < hi  # the 95 % interval covers the truth
    assert f.nrmse_after_["p12"] < 0.2 * f.nrmse_before_["p12"]
    assert f.rank_ == 2 and f.warnings_ == []
    # the residual sits at the noise level: 1 % of full scale
    rms = np.sqrt(np.mean(f.residuals_["p12"] ** 2))
    assert rms == pytest.approx(0.01 * np.max(np.abs(f.data_.p12)), rel=0.1)


def _smooth(y, n=15):
    return np.convolve(np.pad(y, (n, n), mode="edge"), np.ones(n) / n, mode="same")[n:-n]


def _measured_like(t_end=1.2, h=1e-3):
    """Bench-like inputs sampled at 1 kHz: filtered command moves and holds, a
    load stepping through levels while the command holds, a supply sag with
    ripple."""
    t = np.round(np.arange(0.0, t_end + 1e-9, h), 9)
    tc = np.array([0, 0.05, 0.051, 0.4, 0.401, 0.75, 0.751, 1.1, 1.101, 1.5]) * t_end / 1.5
    com = _smooth(np.interp(t, tc, [0, 0, 0.015, 0.015, -0.01, -0.01, 0.004, 0.004, 0.01, 0.01]))
    levels = [0, 0, 9e3, 9e3, -9e3, -9e3, 6e3, 6e3, -4e3, -4e3, 10e3, 10e3, 0]
    load = _smooth(np.interp(t, np.linspace(0, t_end, 13), levels))
    psr = 20e6 - 6e6 * np.exp(-(((t - 0.36 * t_end) / 0.05) ** 2)) + 0.3e6 * np.sin(18 * np.pi * t)
    return ehsvctl.Scenario.from_series(t, com, load, psr, x0=0.0)


@pytest.fixture(scope="module")
def series():
    res = ehsvctl.EHA("C5", valve_params=TRUE_SERIES).simulate(
        _measured_like(), rtol=1e-9, atol=1e-11
    )
    return SeriesData.from_result(res, signals=("x", "xs", "p12"), noise=0.01, seed=4)


def test_recovers_c5_from_a_noisy_time_series(series):
    """Sensitivities by AD through CVODES; the start is the seed's valve (C_Lk 4x off)."""
    f = fit(series, "C5", ["gpq", "clk"])
    for name, want in TRUE_SERIES.items():
        assert f.params_[name] == pytest.approx(want, rel=0.02)
        lo, hi = f.ci_[name]
        assert lo < want < hi
    assert abs(f.nuisance_["x0"]) < 1e-4  # the initial position, estimated
    for s in ("x", "xs", "p12"):
        # what is left is the injected noise: 1 % of full scale
        rms = np.sqrt(np.mean(f.residuals_[s] ** 2))
        assert rms == pytest.approx(0.01 * np.max(np.abs(series.signals[s])), rel=0.1), s
        assert f.nrmse_after_[s] < f.nrmse_before_[s]
    assert f.nrmse_after_["x"] < 0.2 * f.nrmse_before_["x"]
    assert f.rank_ == 2 and not f.warnings_


def test_series_fit_reaches_eha_parameters():
    """An EHA field (viscous friction) fitted with a law parameter from x_J alone.

    Both damp the jack (the flow counter-reaction acts as a damper A^2 dP12/dQ_J
    beside c_visc), so the fit warns that they are correlated, with full rank.
    """
    sc = _measured_like(t_end=0.4)
    true = ehsvctl.EHA("C5", valve_params=dict(gpq=6e11), c_visc=3500.0)
    d = SeriesData.from_result(true.simulate(sc, rtol=1e-9, atol=1e-11), signals=("x",))
    with pytest.warns(IdentifiabilityWarning, match="gpq and c_visc are correlated"):
        f = fit(d, "C5", ["gpq", "c_visc"])
    assert f.rank_ == 2
    assert f.params_["c_visc"] == pytest.approx(3500.0, rel=1e-3)
    assert f.params_["gpq"] == pytest.approx(6e11, rel=1e-4)
    assert f.eha_params_.c_visc == f.params_["c_visc"]
    assert f.law_.params.gpq == f.params_["gpq"]


def test_identifiability_warnings():
    """Inside |x_S| < x_SS, Q_J = 0 the C5 map is G_P x_S / (1 + k): x_SS and C_Lk
    enter only as x_SS (1 + G_PQ C_Lk), and G_PQ not at all."""
    d = MapData.from_law("C5", xs=np.linspace(-8e-5, 8e-5, 21), q=[0.0], psr=[20e6])
    with pytest.warns(IdentifiabilityWarning) as rec:
        f = fit(d, "C5", ["xss", "gpq", "clk"])
    text = " ".join(str(w.message) for w in rec)
    assert f.rank_ == 1 and "rank 1 < 3" in text and "correlated" in text


def test_bounds_hold_and_are_reported():
    d = _noisy_map()
    # clk held below its truth (4e-13): the law cannot follow the map, its residual is not white
    with (
        pytest.warns(ModelErrorWarning) as rec,
        pytest.warns(IdentifiabilityWarning, match="clk = .* ended on its bound"),
    ):
        f = fit(d, "C5", ["gpq", "clk"], bounds=dict(clk=(0.0, 3e-13)))
    text = " ".join(str(w.message) for w in rec if w.category is ModelErrorWarning)
    assert "residuals of p12 are not white" in text and "HAC" in text
    assert f.params_["clk"] == pytest.approx(3e-13, rel=1e-6)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(params=["speed"]), "unknown fit parameter 'speed'"),
        (dict(params=["mass"]), "unknown fit parameter 'mass' for the valve law"),
        (dict(params=[]), "one or more distinct names"),
        (dict(params=["gpq", "gpq"]), "distinct"),
        (dict(bounds=dict(gpq=(-1.0, 1e12))), r"bounds for gpq .* inside its range"),
        (dict(bounds=dict(clk=(0.0, 1e-12))), "not fitted"),
        (dict(law="HF"), "implicit"),
        (dict(law="C2", space="flow"), "no flow form"),
    ],
)
def test_bad_requests_name_the_problem(kw, match):
    kw = {"law": "C5", "params": ["gpq"], **kw}
    with pytest.raises(ValueError, match=match):
        Calibration(**kw).fit(_noisy_map())


def _map_csv(tmp_path):
    path = tmp_path / "map.csv"
    _noisy_map().to_pandas().to_csv(path, index=False)
    return path


def test_cli_writes_the_output_set(tmp_path, capsys):
    out = tmp_path / "fit"
    with pytest.raises(SystemExit) as e:
        main(["fit", "--data", str(_map_csv(tmp_path)), "--law", "C5", "--params", "gpq,clk",
              "--out", str(out)])  # fmt: skip
    assert e.value.code == 0
    rec = json.loads((out / "fit.json").read_text())
    for key in ("params", "ci", "nrmse_before", "nrmse_after"):
        assert key in rec
    assert rec["params"]["gpq"] == pytest.approx(TRUE_MAP["gpq"], rel=0.02)
    toml = tomllib.loads((out / "params.toml").read_text())
    assert toml["valve"]["model"] == "C5" and toml["valve"]["clk"] == rec["params"]["clk"]
    assert ehsvctl.valve("C5", **{k: v for k, v in toml["valve"].items() if k != "model"})
    assert (out / "fit.png").stat().st_size > 10_000
    assert "gpq = " in capsys.readouterr().out
    # existing outputs are kept without --force (one line, exit 2)
    with pytest.raises(SystemExit) as e:
        main(["fit", "--data", str(_map_csv(tmp_path)), "--out", str(out)])
    assert e.value.code == 2
    assert "use --force" in capsys.readouterr().err


def test_cli_bad_input_writes_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    for args in (
        ["--params", "gpq,nope"],
        ["--law", "C4"],
        ["--bounds", "gpq=1e11"],
    ):
        with pytest.raises(SystemExit) as e:
            main(["fit", "--data", str(_map_csv(tmp_path)), "--out", str(out), *args])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ehsvctl:")
    assert not out.exists() or not any(out.iterdir())


def test_data_files_are_told_apart_and_checked(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("t,com,load,psr,x,xs\n0,0,0,2e7,0,0\n0.001,0,0,2e7,0,0\n0.002,0,0,2e7,0,0\n")
    assert isinstance(load_data(p), SeriesData)
    assert isinstance(load_data(_map_csv(tmp_path)), MapData)
    p.write_text("t,com,load,psr\n0,0,0,2e7\n0.001,0,0,2e7\n")
    with pytest.raises(ValueError, match="missing column.*x"):
        load_data(p)
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="neither a time series"):
        load_data(p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = load_data(_map_csv(tmp_path))
    assert len(d) == len(_noisy_map())


def test_cli_fails_fast_when_out_is_in_use(tmp_path, capsys, monkeypatch):
    """Another run holding OUT: fit says so at once (one line, exit 2), before
    reading the data or fitting, and leaves the other run's OUT alone."""
    from _crash import held

    out = tmp_path / "fit"
    with held(out, ["fit.json"], tmp_path) as holder:

        def no_fit(*a, **k):
            raise AssertionError("fitted although OUT is in use")

        monkeypatch.setattr("ehsvctl.twin.load_data", no_fit)
        with pytest.raises(SystemExit) as e:
            main(["fit", "--data", str(_map_csv(tmp_path)), "--out", str(out), "--force"])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"in use by another ehsvctl run (pid {holder.pid})" in err[0]
