"""Studies out of the box: the shipped examples, the dry run, every EHA field as a
factor (the pressure feedback's included), factors without effect, second-order
Sobol' indices, Dask worker threads."""

import json
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl.eha.parametric import ParametricEHA
from ehsvctl.study import Study

ROOT = Path(__file__).resolve().parents[1]
#: the study specs among studies/*.toml (the optimize_*.toml are optimisation problems)
EXAMPLES = sorted(
    p.name for p in (ROOT / "studies").glob("*.toml") if "study" in tomllib.loads(p.read_text())
)
SHORT = dict(t_end=0.3, x0=0.0, com=[[0.0, 0.01]], load=[[0.0, 0.0], [0.15, 4000.0]],
             psr=[[0.0, 20e6]])  # fmt: skip


def _shortened(name, samples):
    d = tomllib.loads((ROOT / "studies" / name).read_text())
    d["study"]["solver"] = "auto"  # no JIT build per test
    if d["study"].get("method") == "sobol":
        d["study"]["samples"] = 2
    elif "samples" in d["study"]:
        d["study"]["samples"] = samples
    if "scenario" not in d and "scenario" not in d.get("factors", {}):
        d["scenario"] = dict(SHORT)
    return d


def test_readme_and_docs_name_the_shipped_examples():
    assert {"lhs_1000.toml", "pressure_feedback.toml", "sobol_c5.toml"} <= set(EXAMPLES)
    text = (ROOT / "docs" / "study.md").read_text() + (ROOT / "README.md").read_text()
    for name in ("lhs_1000.toml", "pressure_feedback.toml", "sobol_c5.toml"):
        assert f"studies/{name}" in text, name


@pytest.mark.parametrize("name", [n for n in EXAMPLES if n != "twin_monitoring.toml"])
def test_every_shipped_study_runs_shortened(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no inert factor in a shipped example
        st = Study.from_dict(_shortened(name, samples=3))
    res = st.run(workers=1, progress=False)
    t = res.to_pandas()
    assert len(t) == st.n_runs and (t["status"] == "ok").all(), t["message"].tolist()
    for m in st.spec.metrics:
        assert np.isfinite(t[m].to_numpy(float)).all(), m


def test_the_shipped_specs_parse_as_written():
    for name in EXAMPLES:
        st = Study.from_toml(ROOT / "studies" / name)
        assert st.n_runs > 0
    assert Study.from_toml(ROOT / "studies" / "lhs_1000.toml").n_runs == 1000
    # Saltelli with second order: N (2 D + 2) runs
    assert Study.from_toml(ROOT / "studies" / "sobol_c5.toml").n_runs == 64 * (2 * 3 + 2)


def test_dry_run_prints_the_plan_and_writes_nothing(cli, tmp_path):
    spec = ROOT / "studies" / "lhs_1000.toml"
    code, out, err = cli(["study", "run", str(spec), "--dry-run", "--workers", "2"])
    assert code == 0, err
    assert out.startswith("1000 runs in 16 chunks of 63 on 2 local workers")
    assert "nothing run" in out
    code, out, _ = cli(["study", "run", str(spec), "--dry-run", "--json", "--workers", "3",
                        "--out", str(tmp_path / "o")])  # fmt: skip
    plan = json.loads(out)
    assert plan["runs"] == 1000 and plan["workers"] == 3
    assert plan["chunk"] == 42 and plan["chunks"] == 24  # ceil(1000 / (8 * 3)); ceil(1000 / 42)
    assert plan["estimate_s"] > 0 and plan["build_s"] > 0
    assert not (tmp_path / "o").exists()
    code, _, err = cli(["study", "run", str(spec)])
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1


def test_plan_estimate_scales_with_runs_workers_and_operating_points():
    base = _shortened("lhs_1000.toml", samples=100)
    one, two = Study.from_dict(base).plan(1), Study.from_dict(base).plan(2)
    assert one["estimate_s"] == pytest.approx(2 * two["estimate_s"])
    lin = dict(base, study=dict(base["study"], metrics=["gm_db"]))
    three = dict(lin, operating_points=[dict(com=0.0), dict(com=0.01), dict(com=0.02)])
    assert (
        Study.from_dict(three).plan(1)["estimate_s"] > Study.from_dict(lin).plan(1)["estimate_s"]
    )


# -- every field a factor -----------------------------------------------------------
@pytest.mark.parametrize("compressible", [False, True])
def test_free_pressure_feedback_equals_the_plain_actuator(compressible):
    sc = ehsvctl.Scenario.from_dict(SHORT)
    pm = ParametricEHA(ehsvctl.EHA("C5", compressible=compressible), ["k_pf", "w_pf"])
    assert pm.inert() == ()
    tight = dict(rtol=1e-9, atol=1e-11)  # two graphs of one model: only round-off apart
    for vals in (dict(k_pf=6e-10, w_pf=40.0), dict(k_pf=0.0, w_pf=50.0)):
        got = pm.simulate(vals, sc, **tight)
        ref = ehsvctl.EHA("C5", compressible=compressible, **vals).simulate(sc, **tight)
        assert np.max(np.abs(got["x"] - ref["x"])) < 1e-8
        assert np.max(np.abs(got["p12"] - ref["p12"])) < 1e-6 * np.max(np.abs(ref["p12"]))
    # the feedback changes the run: the comparison above can fail
    a, b = pm.simulate(dict(k_pf=9e-10), sc), pm.simulate(dict(k_pf=0.0), sc)
    assert np.max(np.abs(a["x"] - b["x"])) > 1e-5


def test_a_study_can_sample_the_pressure_feedback_from_zero():
    d = _shortened("pressure_feedback.toml", samples=4)
    d["study"]["metrics"] = ["track_nrmse"]
    t = Study.from_dict(d).run(workers=1, progress=False).to_pandas()
    for _, row in t.iterrows():  # every row equals its own plain EHA
        eha = ehsvctl.EHA("C5", compressible=True, kp=row.kp, k_pf=row.k_pf, w_pf=row.w_pf)
        res = eha.simulate(ehsvctl.Scenario.from_dict(SHORT))
        com = np.asarray(res["com"])
        span = max(com.max(), 0.0) - min(com.min(), 0.0)  # the command excursion, x0 = 0
        ref = 100 * np.sqrt(np.mean((res["x"] - com) ** 2)) / span
        assert row.track_nrmse == pytest.approx(ref, rel=1e-3)


def test_inert_factor_warns_once_and_names_the_cause():
    d = _shortened("lhs_1000.toml", samples=3)
    d["factors"]["beta"] = {"range": [1e9, 1.6e9]}
    with pytest.warns(UserWarning, match=r"\[factors\] beta: no equation .* rigid plant"):
        Study.from_dict(d)
    d["eha"] = {"compressible": True}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Study.from_dict(d)  # beta acts on the compressible plant
    d = _shortened("lhs_1000.toml", samples=3)
    d["factors"]["w_pf"] = {"range": [10.0, 100.0]}
    with pytest.warns(UserWarning, match=r"w_pf: no equation .*\(k_pf is 0 and fixed"):
        Study.from_dict(d)


# -- second-order Sobol' ------------------------------------------------------------
def test_sobol_second_order_indices_are_written_and_equal_salib():
    from SALib.analyze import sobol

    d = _shortened("sobol_c5.toml", samples=0)
    d["study"]["metrics"] = ["track_nrmse"]
    st = Study.from_dict(d)
    res = st.run(workers=1, progress=False)
    sens = res.sensitivity()
    s2 = sens[sens["index"] == "S2"]
    assert list(s2["factor"]) == ["mass:kp", "mass:gpq", "kp:gpq"]
    problem = dict(
        num_vars=3, names=["mass", "kp", "gpq"], bounds=[[0, 1]] * 3
    )  # SALib's estimators read the outputs only
    y = res.to_pandas().sort_values("run")["track_nrmse"].to_numpy(float)
    ref = sobol.analyze(problem, y, calc_second_order=True, seed=st.spec.seed)
    assert s2["value"].to_numpy() == pytest.approx([ref["S2"][0, 1], ref["S2"][0, 2],
                                                    ref["S2"][1, 2]])  # fmt: skip
    first = sens[sens["index"] == "S1"].set_index("factor")["value"]
    assert first.to_numpy() == pytest.approx(ref["S1"])


# -- Dask workers --------------------------------------------------------------------
class _Client:
    def __init__(self, threads):
        self._w = {f"tcp://127.0.0.1:{4000 + k}": {"nthreads": n} for k, n in enumerate(threads)}

    def scheduler_info(self):
        return {"workers": self._w}


def test_threaded_dask_workers_get_a_warning():
    from ehsvctl.study.dask_run import warn_threads

    with pytest.warns(UserWarning, match=r"1 Dask worker\(s\) .* --nthreads 1"):
        warn_threads(_Client([1, 2]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_threads(_Client([1, 1]))


def test_dashboard_extra_brings_bokeh():
    text = (ROOT / "pyproject.toml").read_text()
    extras = tomllib.loads(text)["project"]["optional-dependencies"]
    assert any(r.startswith("bokeh") for r in extras["dashboard"])


def test_plan_table_frame_is_the_design():
    st = Study.from_dict(_shortened("lhs_1000.toml", samples=5))
    assert isinstance(st.design(), pd.DataFrame) and st.plan(1)["runs"] == len(st.design())


# -- issue 28: API and spec values of the wrong type ----------------------------------
def test_a_metric_that_is_not_a_name_is_refused_naming_the_key():
    d = _shortened("lhs_1000.toml", samples=3)
    for bad in ([{}], [["x_max"]], [1.5]):
        d["study"]["metrics"] = bad
        with pytest.raises(ValueError, match=r"\[study\] metrics: .* is not a metric name"):
            Study.from_dict(d)


def test_monitor_settings_of_the_wrong_type_are_a_type_error():
    with pytest.raises(TypeError, match=r"settings=5 must be a MonitorSettings"):
        ehsvctl.monitor(settings=5)
