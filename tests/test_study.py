"""Trade studies: spec validation, samplers, metrics against direct computation,
runner (local, Dask), chunked results and resume after SIGKILL, sensitivity."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.study import METRICS, Study, StudySpec, register_metric
from ehsvctl.study.result import pareto_mask
from ehsvctl.study.sampling import design, unit_sample

#: a short bench: a step, an opposing load, a supply drop (every metric defined)
SCENARIO = dict(
    t_end=0.5,
    x0=0.0,
    com=[[0.0, 0.01], [0.25, 0.02]],
    load=[[0.0, 0.0], [0.15, 9000.0]],  # above the stall force at 10 MPa (7.05 kN)
    psr=[[0.0, 20e6], [0.3, 10e6], [0.4, 20e6]],
)
SIM_METRICS = ["x_max", "x_min", "v_max", "p12_max", "track_nrmse", "overshoot",
               "settling_time", "back_travel", "stall_margin"]  # fmt: skip


def spec_dict(**study):
    d = {
        "study": {
            # CVODES: the runner's semantics, without a JIT build per test
            **dict(valve="C5", method="lhs", samples=6, seed=11, metrics=["x_max"], solver="auto"),
            **study,
        },
        "factors": {
            "mass": {"range": [150.0, 600.0]},
            "kp": {"range": [1.0, 3.0]},
            "clk": {"range": [2e-13, 2e-12], "scale": "log"},
        },
        "scenario": dict(SCENARIO),
    }
    return d


def write_spec(path, d):
    import tomli_w

    path.write_text(tomli_w.dumps(d))
    return path


# -- spec and bad input -----------------------------------------------------------------
def _bad(d, section, key, value):
    d[section][key] = value
    return d


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d["factors"].update(masss={"range": [1.0, 2.0]}), "masss: unknown factor"),
        (lambda d: _bad(d, "study", "metrics", ["x_max", "nope"]), "unknown metric.*nope"),
        (lambda d: _bad(d, "study", "method", "grid"), "method = 'grid'; allowed"),
        (lambda d: _bad(d, "factors", "mass", {"range": [600.0, 150.0]}), "mass.range.*lo must"),
        (
            lambda d: _bad(d, "factors", "clk", {"range": [0.0, 1e-12], "scale": "log"}),
            "lo must be > 0",
        ),
        (lambda d: _bad(d, "study", "samples", 0), "samples = 0: must be > 0"),
        (lambda d: _bad(d, "study", "samples", -3), "samples = -3"),
        (lambda d: d["study"].update(method="sobol", samples=1000), "power of 2.*512 or 1024"),
        (lambda d: d["factors"].update(compressible={"range": [0, 1]}), "compressible"),
        (lambda d: d["study"].update(wrong=1), r"\[study\]: unknown key"),
        (
            lambda d: d["factors"].update(fault={"levels": ["seized:1@0.1"]}),
            r"\[factors\] fault.levels: unknown fault 'seized'; allowed: leakage, friction",
        ),
        (
            lambda d: d["factors"].update(twin={"levels": ["C5", "C9"]}),
            r"\[factors\] twin.levels: unknown law\(s\) C9; allowed: linear, A",
        ),
        (
            lambda d: d["factors"].update(fault={"levels": ["tm_gain:0.5@0.7"]}),
            r"tm_gain:0.5@0.7 onset 0.7 s is outside the scenario; allowed range \[0, 0.5\) s",
        ),
        # errors every run would hit: refused before any run
        (
            lambda d: _bad(d, "study", "dt", 0.6),
            r"\[study\] dt = 0.6 s is longer than the "
            r"scenario's t_end = 0.5 s",
        ),  # fmt: skip
        (
            lambda d: _bad(d, "study", "dt", 1e-7),
            r"\[study\] dt = 1e-07 s gives t_end/dt = "
            r"5e\+06 samples per run; allowed at most 1e\+06",
        ),  # fmt: skip
        (
            lambda d: _bad(d, "scenario", "psr", [[0.0, 20.0], [0.3, 10.0]]),
            r"\[scenario\] psr = 20 Pa is at or below the vapour pressure.*in MPa",
        ),  # fmt: skip
        (
            lambda d: d["factors"].update(x_max={"range": [0.02, 0.03]}),
            r"\[factors\] x_max: the name of a metric of the results table",
        ),  # fmt: skip
    ],
)
def test_bad_spec_one_line_exit_2_nothing_written(tmp_path, capsys, edit, words):
    d = spec_dict()
    edit(d)
    with pytest.raises(ValueError, match=words):
        StudySpec.from_dict(d)
    path = write_spec(tmp_path / "s.toml", d)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as ex:
        main(["study", "run", str(path), "--out", str(out), "--no-progress"])
    assert ex.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehsvctl: error:") and "s.toml" in lines[0]
    assert not out.exists()


def test_api_type_errors_name_the_argument(tmp_path):
    with pytest.raises(TypeError, match=r"from_dict\(data\): data must be a mapping.*got list"):
        StudySpec.from_dict([])
    with pytest.raises(TypeError, match=r"data must be a mapping"):
        Study.from_dict("study.toml")
    st = Study.from_dict(spec_dict(samples=2))
    for kw, words in [
        (dict(client=5), r"client=5 must be a distributed.Client"),
        (dict(scheduler=8786), r"scheduler=8786 must be an address string"),
        (dict(workers=2.0), r"workers=2.0 must be an integer"),
        (dict(workers=True), r"workers=True must be an integer"),
    ]:
        with pytest.raises(TypeError, match=words):
            st.run(tmp_path / "out", progress=False, **kw)
    assert not (tmp_path / "out").exists()


def test_worker_count_is_capped_with_a_reason(tmp_path, capsys):
    from ehsvctl.study.runner import max_workers

    st = Study.from_dict(spec_dict(samples=2))
    cap = max_workers()
    for n in (0, cap + 1, 10**6):
        with pytest.raises(ValueError, match=rf"workers={n}; allowed: 1 \.\. {cap} \(4 processes"):
            st.run(tmp_path / "out", workers=n, progress=False)
    path = write_spec(tmp_path / "s.toml", spec_dict(samples=2))
    with pytest.raises(SystemExit) as ex:
        main(["study", "run", str(path), "--out", str(tmp_path / "out"), "--workers", "1000000"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert ex.value.code == 2 and len(lines) == 1 and "allowed: 1 .." in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler_is_a_value_error_naming_it(tmp_path, monkeypatch):
    from ehsvctl.study import dask_run

    monkeypatch.setattr(dask_run, "SCHEDULER_TIMEOUT", 1.0)  # the CLI's is 10 s
    st = Study.from_dict(spec_dict())
    with pytest.raises(ValueError, match=r"cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        st.run(tmp_path / "out", scheduler="tcp://127.0.0.1:9", progress=False)
    assert not (tmp_path / "out").exists()


def test_spec_round_trips_and_digest_follows_the_results():
    s = StudySpec.from_dict(spec_dict())
    again = StudySpec.from_dict(s.to_dict())
    assert again == s and again.digest() == s.digest()
    assert StudySpec.from_dict(spec_dict(seed=12)).digest() != s.digest()
    assert StudySpec.from_dict(spec_dict(chunk=3)).digest() == s.digest()  # layout only


# -- samplers ---------------------------------------------------------------------------
def test_lhs_is_stratified_seeded_and_mapped_to_the_factor_scales():
    s = StudySpec.from_dict(spec_dict(samples=50))
    U = unit_sample(s)
    for k in range(3):  # one point per 1/N stratum in every dimension
        assert sorted(np.floor(U[:, k] * 50).astype(int)) == list(range(50))
    a, b = design(s), design(s)
    pd.testing.assert_frame_equal(a, b)
    c = design(StudySpec.from_dict(spec_dict(samples=50, seed=12)))
    assert not np.allclose(a["mass"], c["mass"])
    # log factor: log-uniform, so the unit coordinate is linear in log(clk)
    u = (np.log(a["clk"]) - np.log(2e-13)) / (np.log(2e-12) - np.log(2e-13))
    np.testing.assert_allclose(np.sort(u), np.sort(U[:, 2]), rtol=1e-12)
    np.testing.assert_allclose(a["mass"], 150.0 + U[:, 0] * 450.0, rtol=1e-14)
    assert list(a["run"]) == list(range(50))


def test_sobol_morris_full_and_normal_designs():
    d = spec_dict(method="sobol", samples=8)
    assert len(design(StudySpec.from_dict(d))) == 8 * (3 + 2)
    d = spec_dict(method="morris", samples=5)
    assert len(design(StudySpec.from_dict(d))) == 5 * (3 + 1)
    d = spec_dict(method="full")
    d["factors"] = {"mass": {"levels": [200.0, 400.0]}, "kp": {"range": [1.0, 3.0], "levels": 3}}
    df = design(StudySpec.from_dict(d))
    assert len(df) == 6 and sorted(set(df["kp"])) == [1.0, 2.0, 3.0]
    d = spec_dict(method="mc", samples=4000)
    d["factors"] = {"beta": {"dist": "normal", "mean": 1.2e9, "std": 1e8}}
    b = design(StudySpec.from_dict(d))["beta"]
    assert abs(b.mean() - 1.2e9) < 4 * 1e8 / math.sqrt(4000) and abs(b.std() / 1e8 - 1) < 0.05
    d["factors"] = {"beta": {"dist": "normal", "mean": 1.2e9, "std": 1e8, "range": [1.1e9, 1.3e9]}}
    b = design(StudySpec.from_dict(d))["beta"]
    assert b.min() >= 1.1e9 and b.max() <= 1.3e9
    d = spec_dict(valve=["C5", "A"])
    df = design(StudySpec.from_dict(d))
    assert list(df["valve"]) == ["C5"] * 6 + ["A"] * 6 and list(df["run"]) == list(range(12))


def test_pareto_mask_equals_brute_force():
    rng = np.random.default_rng(5)
    a, b = rng.integers(0, 8, 200).astype(float), rng.integers(0, 8, 200).astype(float)
    a[3] = np.nan
    for senses in (("min", "min"), ("max", "min")):
        sa = a if senses[0] == "min" else -a
        brute = np.array(
            [
                np.isfinite(sa[i])
                and not np.any((sa <= sa[i]) & (b <= b[i]) & ((sa < sa[i]) | (b < b[i])))
                for i in range(200)
            ]
        )
        np.testing.assert_array_equal(pareto_mask(a, b, senses), brute)


# -- metrics against direct computation -------------------------------------------------
def test_every_trajectory_metric_equals_a_direct_computation():
    sc = ehsvctl.Scenario.from_dict(SCENARIO)
    eha = ehsvctl.EHA("C5", mass=450.0)
    r = eha.simulate(sc)
    t, x, v, com, psr, load = r.t, r["x"], r["v"], r["com"], r["psr"], r["load"]
    direct = dict(x_max=x.max(), x_min=x.min(), v_max=abs(v).max(), p12_max=abs(r["p12"]).max())
    direct["track_nrmse"] = 100 * np.sqrt(np.mean((x - com) ** 2)) / (0.02 - 0.0)
    s1, s2 = t < 0.25 - 1e-9, t >= 0.25 - 1e-9
    direct["overshoot"] = max(0.0, (x[s1] - 0.01).max(), (x[s2] - 0.02).max())
    settle = []
    for sel in (s1, s2):
        ts, xs = t[sel], x[sel]
        band = 0.02 * abs(com[sel][0] - xs[0])
        bad = np.abs(xs - xs[-1]) > band
        settle.append(ts[np.nonzero(bad)[0][-1] + 1] - ts[0] if bad.any() else 0.0)
    direct["settling_time"] = max(settle)
    drop = (t >= 0.3 - 1e-9) & (t < 0.4 - 1e-9)  # load +9 kN pushes toward -x
    direct["back_travel"] = max(0.0, (x[drop][0] - x[drop]).max())
    # stall: A P12 at the spool's full travel (|x_S| <= x_SM), zero flow, per supply level
    law, p = eha.valve, eha.params
    xs_grid = np.linspace(-p.x_sm, p.x_sm, 2001)
    fmax = {q: p.area * law.p12(xs_grid, 0.0, q).max() for q in (20e6, 10e6)}
    direct["stall_margin"] = min(fmax[q] - f for q, f in zip(psr, load, strict=True))
    for name, want in direct.items():
        got = METRICS[name].fn(eha, r) if METRICS[name].kind == "design" else METRICS[name].fn(r)
        rel = 2e-3 if name == "stall_margin" else 1e-12  # the grid of stall_force is 801 points
        assert got == pytest.approx(want, rel=rel, abs=1e-12), name
    assert direct["back_travel"] > 1e-4 and direct["overshoot"] >= 0.0


def test_linear_metrics_equal_direct_loop_analysis_and_wh_the_hand_formula():
    from ehsvctl.study.metrics import linear_metrics
    from ehsvctl.study.spec import OperatingPointSpec

    eha = ehsvctl.EHA("C5", compressible=True)
    pts = (OperatingPointSpec(com=0.0), OperatingPointSpec(com=0.03, load=3000.0))
    got = linear_metrics(eha, pts)
    ms = []
    for q in pts:
        with pytest.warns(ehsvctl.LinearizationWarning):
            op = ehsvctl.trim(eha, com=q.com, load=q.load)
            ms.append((op, ehsvctl.loop_metrics(ehsvctl.loop_transfer(eha, op))))
    assert got["gm_db"] == min(m.gm_db for _, m in ms)
    assert got["pm_deg"] == min(m.pm_deg for _, m in ms)
    assert got["bandwidth"] == min(m.bandwidth for _, m in ms)
    p = eha.params

    def beta_eff(pa):  # docs/eha.md "Fluid": liquid + isothermal air at pa - p_vap
        pg, pg0 = pa - p.p_vap, 101325.0 - p.p_vap
        r = p.air_fraction / (1 - p.air_fraction) * (pg0 / pg) ** (1 / p.polytropic)
        r /= math.exp(-(pa - 101325.0) / p.beta)  # V_a / V_l: the liquid compressed too
        return (1 + r) / (1 / p.beta + r / (p.polytropic * pg))

    wh = []
    for op, _ in ms:
        v1, v2 = p.v_dead + p.area * (op["x"] - p.x_min), p.v_dead + p.area * (p.x_max - op["x"])
        k = p.area**2 * (beta_eff(op["p1"]) / v1 + beta_eff(op["p2"]) / v2)
        wh.append(math.sqrt(k / p.mass))
    assert got["wh"] == pytest.approx(min(wh), rel=1e-12)
    # the air softens the spring: below the air-free beta's frequency
    v1, v2 = p.chamber_volumes(ms[0][0]["x"])
    assert wh[0] < 0.999 * math.sqrt(p.beta * p.area**2 * (1 / v1 + 1 / v2) / p.mass)
    # the hand formula is the plant's lightly damped pair (43 Hz at mid-stroke)
    assert wh[0] / (2 * math.pi) == pytest.approx(43.0, rel=0.05)
    assert math.isnan(linear_metrics(ehsvctl.EHA("C5"), pts[:1])["wh"])


def test_study_rows_equal_plain_simulations_at_the_design_points():
    d = spec_dict(samples=3, metrics=SIM_METRICS + ["gm_db", "bandwidth"], rtol=1e-10, atol=1e-12)
    res = Study.from_dict(d).run(workers=1, progress=False)
    sc = ehsvctl.Scenario.from_dict(SCENARIO)
    for row in res.table.itertuples():
        assert row.status == "ok" and row.solver == "cvodes"
        eha = ehsvctl.EHA("C5", mass=row.mass, kp=row.kp, valve_params=dict(clk=row.clk))
        r = eha.simulate(sc, rtol=1e-10, atol=1e-12)
        for n in SIM_METRICS:
            m = METRICS[n]
            want = m.fn(eha, r) if m.kind == "design" else m.fn(r)
            assert getattr(row, n) == pytest.approx(want, rel=1e-6, abs=1e-9), n
        with pytest.warns(ehsvctl.LinearizationWarning):
            lm = ehsvctl.loop_metrics(ehsvctl.loop_transfer(eha, ehsvctl.trim(eha, com=0.0)))
        assert row.gm_db == pytest.approx(lm.gm_db, rel=1e-9)
        assert row.bandwidth == pytest.approx(lm.bandwidth, rel=1e-9)


def test_user_metric_and_failed_runs_get_status_and_message():
    if "x_end" not in METRICS:
        register_metric("x_end", lambda r: float(r["x"][-1]), "m", "x_J at the end")
    with pytest.raises(ValueError, match="already registered"):
        register_metric("x_end", lambda r: 0.0)
    d = spec_dict(samples=6, metrics=["x_end", "x_max"])
    d["factors"]["f_dynamic"] = {"range": [100.0, 700.0]}  # above f_static = 400 N: invalid
    res = Study.from_dict(d).run(workers=1, progress=False)
    t = res.table
    bad = t["f_dynamic"] > 400.0
    assert bad.any() and (~bad).any()
    assert (t.loc[bad, "status"] == "failed").all() and (t.loc[~bad, "status"] == "ok").all()
    assert t.loc[bad, "message"].str.contains("design point: parameter f_dynamic").all()
    assert t.loc[bad, "x_end"].isna().all() and t.loc[~bad, "x_end"].notna().all()
    assert res.info["n_failed"] == int(bad.sum()) and len(res.info["failures"]) == bad.sum()


# -- output set, local pool, Dask, resume -----------------------------------------------
def test_output_set_and_processes_match_one_process(tmp_path):
    d = spec_dict(
        samples=8, metrics=["x_max", "p12_max", "bandwidth"], pareto=["bandwidth", "p12_max"]
    )
    st = Study.from_dict(d)
    res = st.run(tmp_path / "out", workers=2, progress=False)
    files = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert files == sorted(st.output_names()) and ".study-partial" not in files
    t = pd.read_parquet(tmp_path / "out" / "results.parquet")
    pd.testing.assert_frame_equal(t, res.table)
    csv = pd.read_csv(tmp_path / "out" / "results.csv", keep_default_na=False)
    units = ehsvctl.io.csv_units(tmp_path / "out" / "results.csv")
    assert units["mass"] == "kg" and units["p12_max"] == "Pa" and units["bandwidth"] == "rad/s"
    np.testing.assert_array_equal(csv["p12_max"].to_numpy(float), t["p12_max"].to_numpy())
    info = json.loads((tmp_path / "out" / "study.json").read_text())
    assert info["engine"]["kind"] == "processes" and info["n_runs"] == 8
    assert set(info["versions"]) >= {"casadi", "pyarrow", "dask", "SALib"}
    serial = st.run(workers=1, progress=False)
    pd.testing.assert_frame_equal(serial.table, res.table)
    sens = pd.read_csv(tmp_path / "out" / "sensitivity.csv")
    assert list(sens.columns) == ["metric", "factor", "index", "value", "conf", "valve"]
    # bandwidth rises with the loop gain: the strongest rank correlation
    bw = sens[sens["metric"] == "bandwidth"].set_index("factor")["value"]
    assert bw["kp"] > 0.8 and bw.abs().idxmax() == "kp"
    with pytest.raises(ValueError, match="use force=True"):  # the API's voice
        st.run(tmp_path / "out", workers=1, progress=False)


def test_design_drawn_in_the_helper_equals_the_in_process_design(tmp_path):
    """The pooled runner draws the design in a forked helper while the parent
    gets ready to run (:func:`local.before_runs`): the parent never loads
    SciPy's samplers, it has the writers, pyplot and the warm models, and the
    table is the in-process design's, bit for bit (LHS and Sobol')."""
    for method, samples in (("lhs", 7), ("sobol", 4)):
        spec = StudySpec.from_dict(spec_dict(method=method, samples=samples))
        prog = (
            "import json, sys\n"
            "from ehsvctl.study import StudySpec, engine, local\n"
            f"spec = StudySpec.from_dict(json.loads({json.dumps(json.dumps(spec.to_dict()))}))\n"
            "assert 'scipy.stats' not in sys.modules and 'pandas' not in sys.modules\n"
            "assert 'matplotlib.pyplot' not in sys.modules and not engine._ENGINES\n"
            "d, build = local.design_overlapped(spec, lambda: local.before_runs(spec, True))\n"
            "assert 'scipy.stats' not in sys.modules, 'the parent imported the sampler'\n"
            "assert 'pandas' in sys.modules and 'pyarrow.parquet' in sys.modules\n"
            "assert 'matplotlib.pyplot' in sys.modules\n"
            "(eng,) = engine._ENGINES.values()\n"
            "assert eng.warmed and build == eng.build_time > 0\n"
            f"d.to_parquet({str(tmp_path / 'd.parquet')!r})\n"
        )
        r = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "d.parquet"), design(spec))


def test_spearman_equals_scipy_with_ties():
    """The rank correlation without SciPy (pandas' average ranks) is scipy's
    ``spearmanr``, ties included (a metric that saturates)."""
    from scipy.stats import spearmanr

    from ehsvctl.study.sensitivity import sensitivity

    st = Study.from_dict(spec_dict(samples=40))
    t = st.design()
    rng = np.random.default_rng(3)
    t["x_max"] = np.minimum(t["kp"] + 0.3 * rng.standard_normal(len(t)), 2.2)  # ties at 2.2
    assert (t["x_max"] == 2.2).sum() > 5
    sens, skipped = sensitivity(t, st.spec)
    assert not skipped
    for f in ("mass", "kp", "clk"):
        rho = sens.set_index("factor").loc[f, "value"]
        assert rho == pytest.approx(spearmanr(t[f], t["x_max"]).statistic, abs=1e-14)


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="the figure helper is forked")  # fmt: skip
def test_figures_drawn_on_two_processes_equal_one_process(tmp_path):
    import matplotlib.image as mpimg

    from ehsvctl.study.figures import write_figures

    st = Study.from_dict(spec_dict(samples=8, metrics=["x_max", "p12_max"],
                                   pareto=["x_max", "p12_max"]))  # fmt: skip
    res = st.run(workers=1, progress=False)
    for n in (1, 2):
        (tmp_path / str(n)).mkdir()
        write_figures(res, tmp_path / str(n), parallel=n == 2)
    names = sorted(p.name for p in (tmp_path / "1").iterdir())
    assert names == ["indices.png", "pareto.png", "scatter.png"]
    assert sorted(p.name for p in (tmp_path / "2").iterdir()) == names
    for name in names:
        a, b = (mpimg.imread(tmp_path / str(n) / name) for n in (1, 2))
        assert a.shape == b.shape and np.array_equal(a, b), name


def test_drawing_warmed_ahead_gives_the_same_figures(tmp_path):
    """The runner draws once ahead where a figure labels with mathtext
    (``_mpl.warm_drawing``: fonts, mathtext's parser for the decades of a
    wide log factor): no pixel of the figures changes against a fresh
    process, and pyplot is left without a figure."""
    import matplotlib.image as mpimg

    from ehsvctl.study.figures import uses_mathtext

    d = spec_dict(samples=8, metrics=["x_max", "p12_max"])
    d["factors"]["clk"]["range"] = [2e-14, 2e-11]  # three decades: labelled 10^k
    st = Study.from_dict(d)
    assert uses_mathtext(st.spec)
    st.run(tmp_path / "study", workers=1, progress=False)
    prog = textwrap.dedent(
        """
        import pathlib, sys
        from ehsvctl._mpl import pyplot_for_files, warm_drawing
        from ehsvctl.study.figures import write_figures
        from ehsvctl.study.result import StudyResult
        plt = pyplot_for_files()
        if sys.argv[2] == "warm":
            warm_drawing()
            assert plt.get_fignums() == [], plt.get_fignums()
        out = pathlib.Path(sys.argv[3])
        out.mkdir()
        write_figures(StudyResult.load(sys.argv[1]), out)
        """
    )
    for how in ("fresh", "warm"):
        r = subprocess.run(
            [sys.executable, "-c", prog, str(tmp_path / "study"), how, str(tmp_path / how)],
            capture_output=True, text=True,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "fresh").iterdir())
    assert names == ["indices.png", "scatter.png"]
    for name in names:
        a, b = (mpimg.imread(tmp_path / how / name) for how in ("fresh", "warm"))
        assert a.shape == b.shape and np.array_equal(a, b), name


def _drawn_labels(axis):
    """The tick labels a drawn axis shows (inside its view, visible, not empty)."""
    lo, hi = sorted(axis.get_view_interval())
    return [
        t.label1.get_text()
        for t in axis.get_major_ticks(len(axis.get_majorticklocs()))
        if lo <= t.get_loc() <= hi and t.label1.get_visible() and t.label1.get_text()
    ]


def test_scatter_shares_axes_and_labels_a_narrow_log_factor_at_1_2_5():
    """Rows share a metric's axis and columns a factor's; clk over one decade
    is labelled 2e-13 ... 2e-12 (matplotlib's default labels only 1e-12), a
    factor over three decades keeps the default decades (mathtext)."""
    import matplotlib.pyplot as plt

    from ehsvctl.study.figures import uses_mathtext
    from ehsvctl.study.result import StudyResult

    for lo, labels in ((2e-13, {"2e-13", "5e-13", "1e-12", "2e-12"}), (2e-14, None)):
        d = spec_dict(samples=40, metrics=["x_max", "p12_max"])
        d["factors"]["clk"]["range"] = [lo, 2e-12 if labels else 2e-11]
        st = Study.from_dict(d)
        t = st.design()
        rng = np.random.default_rng(0)
        t["x_max"], t["p12_max"] = rng.uniform(0.02, 0.03, len(t)), rng.uniform(2e7, 4e7, len(t))
        t["status"] = "ok"
        fig = StudyResult(t, st.spec, {}).plot("scatter")
        fig.canvas.draw()
        axes = np.array(fig.axes).reshape(2, 3)
        for i in range(2):
            assert all(axes[i, 0].get_shared_y_axes().joined(axes[i, 0], a) for a in axes[i])
            assert _drawn_labels(axes[i, 0].yaxis) and not _drawn_labels(axes[i, 1].yaxis)
        assert all(axes[0, j].get_shared_x_axes().joined(axes[0, j], axes[1, j]) for j in range(3))
        clk = axes[1, 2].xaxis
        assert not _drawn_labels(axes[0, 2].xaxis)
        if labels:
            assert not uses_mathtext(st.spec)
            assert set(_drawn_labels(clk)) == labels
            assert len(clk.get_minorticklocs()) == 0
        else:
            assert uses_mathtext(st.spec)
            assert all(s.startswith("$") and "10^" in s for s in _drawn_labels(clk))
        plt.close(fig)


def test_spearman_bars_share_factors_and_the_correlation_range(tmp_path):
    import matplotlib.pyplot as plt

    from ehsvctl.study.result import StudyResult

    st = Study.from_dict(spec_dict(samples=30, metrics=["x_max", "p12_max"]))
    t = st.design()
    t["x_max"], t["p12_max"] = t["kp"] * 0.01, -t["mass"]
    t["status"] = "ok"
    fig = StudyResult(t, st.spec, {}).plot("indices")
    fig.canvas.draw()
    a, b = fig.axes[:2]
    assert a.get_shared_y_axes().joined(a, b)
    assert _drawn_labels(a.yaxis) == ["mass", "kp", "clk"] and not _drawn_labels(b.yaxis)
    assert a.get_xlim() == b.get_xlim() == (-1.05, 1.05)
    assert a.get_legend() is None  # one index: the title names it
    plt.close(fig)


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
    )
    client = distributed.Client(cluster, set_as_default=False)
    yield client
    client.close()
    cluster.close(timeout=20)


def test_dask_cluster_gives_the_local_table(dask_client, tmp_path):
    d = spec_dict(samples=8, metrics=["x_max", "track_nrmse"], chunk=2)
    st = Study.from_dict(d)
    local = st.run(workers=1, progress=False)
    res = st.run(tmp_path / "out", client=dask_client, progress=False)
    assert res.info["engine"]["kind"] == "dask" and res.info["engine"]["workers"] == 2
    pd.testing.assert_frame_equal(res.table, local.table)


def test_dask_monitor_study_gives_the_local_table(dask_client, tmp_path):
    # categorical factors and monitor metrics on Dask: each worker builds its engine,
    # calibrates its monitor and runs its twins; the table equals one process's
    d = {
        "study": dict(valve="C5", method="full", solver="auto", chunk=2,
                      metrics=["alarm", "delay", "channel", "isolated", "score_before"]),
        "factors": {
            "scenario": {"levels": ["seed", "validation[2]"]},
            "fault": {"levels": ["none", "sensor_bias:0.002@0.5"]},
            "twin": {"levels": ["linear", "C5"]},
        },
        "monitor": {"calibration": ["calibration[3]", "calibration[13]", "calibration[27]"]},
    }  # fmt: skip
    st = Study.from_dict(d)
    local = st.run(workers=1, progress=False)
    res = st.run(tmp_path / "out", client=dask_client, progress=False)
    assert res.info["engine"]["kind"] == "dask" and len(res.table) == 8
    pd.testing.assert_frame_equal(res.table, local.table)
    faulty = res.table[res.table["fault"] != "none"]
    assert faulty["alarm"].all() and set(faulty["isolated"]) == {"sensor_bias"}


def test_a_server_that_accepts_but_never_answers_fails_within_seconds(tmp_path, monkeypatch):
    """Not a Dask scheduler: TCP accepted, no handshake.  distributed's own
    timeout never fires here (it waited 120 s and more)."""
    import socket

    from ehsvctl.study import dask_run

    monkeypatch.setattr(dask_run, "SCHEDULER_TIMEOUT", 1.0)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    address = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    try:
        st = Study.from_dict(spec_dict(samples=2))
        with pytest.raises(ValueError, match=rf"cannot reach the Dask scheduler at {address} "
                           r"within 1.5 s \(no answer to the Dask handshake"):  # fmt: skip
            st.run(tmp_path / "out", scheduler=address, progress=False)
        assert held, "the server saw the connection"
    finally:
        stop.set()
        th.join()
        for c in held:
            c.close()
        srv.close()
    assert not (tmp_path / "out").exists()


def test_a_dask_study_with_no_live_worker_fails_naming_the_cause(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from ehsvctl.study import dask_run

    monkeypatch.setattr(dask_run, "NO_WORKERS_WAIT", 1.0)
    cluster = distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    client = distributed.Client(cluster, set_as_default=False)
    try:
        st = Study.from_dict(spec_dict(samples=4, chunk=2))
        with pytest.raises(ValueError, match=r"the Dask cluster at \S+ has had no live "
                           r"workers for 1 s, 2 chunk\(s\) of the study not run"):  # fmt: skip
            st.run(tmp_path / "out", client=client, progress=False)
        # a budget shorter than the wait: the budget's message, with the cause
        monkeypatch.setattr(dask_run, "NO_WORKERS_WAIT", 600.0)
        from ehsvctl import guard
        from ehsvctl.errors import BudgetExceeded

        with guard.budget("command", "ehsvctl study", 2.0, source="--max-time=2 s"):
            with pytest.raises(BudgetExceeded, match=r"--max-time=2 s exceeded; the Dask cluster "
                               r"at \S+ has had no live workers for"):  # fmt: skip
                st.run(tmp_path / "out", client=client, progress=False, force=True)
    finally:
        client.close()
        cluster.close(timeout=20)
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path, capsys):
    # 32 chunks of 2 runs: the kill lands part-way even on a quiet machine
    d = spec_dict(samples=64, metrics=["x_max", "back_travel"], chunk=2)
    path = write_spec(tmp_path / "s.toml", d)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ehsvctl",
            "study",
            "run",
            str(path),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
        ],  # fmt: skip
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,  # a pipe nobody reads: left open, its ResourceWarning
        start_new_session=True,  # surfaced in a later in-process CLI test's stderr
    )
    partial = out / ".study-partial"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(partial.glob("chunk-*.parquet"))) < 2:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = sorted(p.name for p in partial.glob("chunk-*.parquet"))
    assert 2 <= len(kept) < 32, kept  # killed part-way
    assert not (out / "results.parquet").exists()
    with pytest.raises(SystemExit) as ex:  # refuses to touch it unasked
        main(["study", "run", str(path), "--out", str(out), "--no-progress"])
    assert ex.value.code == 2 and "--resume" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ex:
        main(["study", "run", str(path), "--out", str(out), "--resume", "--no-progress"])
    assert ex.value.code == 0
    resumed = pd.read_parquet(out / "results.parquet")
    info = json.loads((out / "study.json").read_text())
    assert info["resumed_chunks"] == len(kept) and info["timings"]["runs_this_call"] < 64
    whole = Study.from_dict(d).run(workers=1, progress=False).table
    pd.testing.assert_frame_equal(resumed, whole)
    assert list(resumed["run"]) == list(range(64)) and not partial.exists()


def test_resume_refuses_another_spec(tmp_path):
    out = tmp_path / "out"
    from ehsvctl.study.store import ChunkStore

    ChunkStore(out, "aaaa").open((), 4, 2, resume=False, force=False)
    st = Study.from_dict(spec_dict(samples=4))
    with pytest.raises(ValueError, match="another spec"):
        st.run(out, resume=True, progress=False)


def test_a_folder_is_refused_before_the_design_and_the_build(tmp_path, monkeypatch):
    """An output folder the study may not write is refused first: no design
    drawn, no model built (a build may be seconds of gcc on an empty cache)."""
    from ehsvctl.study import engine, sampling

    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("a user's file\n")
    st = Study.from_dict(spec_dict(samples=4))
    engine._ENGINES.clear()
    drawn = []
    real = sampling.design_values
    monkeypatch.setattr(sampling, "design_values", lambda spec: drawn.append(1) or real(spec))
    with pytest.raises(ValueError, match="would overwrite results.csv"):
        st.run(out, workers=2, progress=False)
    assert not drawn and not engine._ENGINES
    assert (out / "results.csv").read_text() == "a user's file\n"


def test_a_run_refused_as_in_use_leaves_the_other_run_alone(tmp_path):
    """A second run on a folder a live study holds (``--resume`` or ``--force``)
    is refused, and the live study's partial folder, not yet with a chunk,
    stays: the refused run removes nothing it did not create."""
    from ehsvctl.study.runner import FINAL_NAMES
    from ehsvctl.study.store import ChunkStore

    st = Study.from_dict(spec_dict(samples=4))
    out = tmp_path / "out"
    live = ChunkStore(out, st.spec.digest())
    opened, stop = threading.Event(), threading.Event()

    def other_run():  # the lock is re-entrant within a thread: hold it from another
        live.open(st.output_names(), 4, 2, resume=False, force=False)
        opened.set()
        stop.wait(60)
        live.close(finished=False)

    holder = threading.Thread(target=other_run)
    holder.start()
    try:
        assert opened.wait(60)
        for kw in (dict(resume=True), dict(force=True)):
            with pytest.raises(ValueError, match="in use"):
                st.run(out, workers=1, progress=False, **kw)
            assert (live.dir / "manifest.json").exists(), kw
    finally:
        stop.set()
        holder.join()
    assert FINAL_NAMES[0] not in {p.name for p in out.iterdir()}


# -- sensitivity ------------------------------------------------------------------------
def test_sobol_and_morris_indices_find_the_factor_that_matters():
    """k_stop (end-stop stiffness) never acts at mid-stroke; kp sets the bandwidth."""
    base = spec_dict(metrics=["bandwidth"], samples=32, method="sobol")
    base["scenario"]["t_end"] = 0.05  # the linear metric does not need the whole bench
    base["factors"] = {"kp": {"range": [1.0, 3.0]}, "k_stop": {"range": [5e7, 2e8]}}
    res = Study.from_dict(base).run(workers=1, progress=False)
    assert len(res.table) == 32 * 4
    s = res.sensitivity().set_index(["factor", "index"])["value"]
    assert abs(s["kp", "ST"] - 1) < 0.15 and abs(s["kp", "S1"] - 1) < 0.15
    assert abs(s["k_stop", "ST"]) < 1e-6 and abs(s["k_stop", "S1"]) < 1e-6
    base["study"].update(method="morris", samples=6)
    res = Study.from_dict(base).run(workers=1, progress=False)
    s = res.sensitivity().set_index(["factor", "index"])["value"]
    assert s["kp", "mu_star"] > 10.0 and s["k_stop", "mu_star"] < 1e-6 * s["kp", "mu_star"]


# -- fast solver ------------------------------------------------------------------------
def test_fast_solver_falls_back_to_cvodes_where_rosenbrock_fails(monkeypatch):
    from ehsvctl.eha import integrators as ig

    sc = ehsvctl.seed_scenario()
    eha = ehsvctl.EHA("C2")
    # Rosenbrock on C2's exact graph fails at the seed bench (CasADi's QR and the
    # exp tails: integrators.cut_exp_tails); on the cut graph it completes
    monkeypatch.setattr(ig, "EXP_FLOOR", None)
    r = eha.simulate(sc, solver="fast", jit=False)
    assert r.stats["solver"] == "cvodes" and "Rosenbrock failed" in r.stats["fallback"]
    np.testing.assert_array_equal(r["x"], eha.simulate(sc)["x"])
    monkeypatch.undo()
    c2 = eha.simulate(sc, solver="fast", jit=False)
    assert c2.stats["solver"] == "rosenbrock" and c2.stats["fallback"] is None
    assert np.max(np.abs(c2["x"] - r["x"])) < 1e-6  # both within their tolerances
    c5 = ehsvctl.EHA("C5").simulate(sc, solver="fast", jit=False)
    assert c5.stats["solver"] == "rosenbrock" and c5.stats["fallback"] is None
    ref = ehsvctl.EHA("C5").simulate(sc)
    assert np.max(np.abs(c5["x"] - ref["x"])) < 1e-4  # both within their tolerances


def test_fast_study_runs_rosenbrock_where_it_used_to_fall_back():
    """kp 2.3-3 A/m: the corner of the benchmark design where every Rosenbrock run
    failed on the exact graph (the current saturated far past its corner); the cut
    graph completes each, and the rows agree with CVODES's."""
    d = spec_dict(samples=6, metrics=["x_max", "p12_max", "track_nrmse"])
    d["factors"]["kp"] = {"range": [2.3, 3.0]}
    # the seed bench's first 0.1 s (its 20 mm step): the failures were all before 31 ms
    d["scenario"] = dict(t_end=0.1, x0=0.0, com=[[0.0, 0.02]], load=[[0.0, 0.0]],
                         psr=[[0.0, 20e6]])  # fmt: skip
    auto = Study.from_dict(d).run(workers=1, progress=False).table
    d["study"].update(solver="fast", jit=False)
    fast = Study.from_dict(d).run(workers=1, progress=False).table
    assert (fast["solver"] == "rosenbrock").all() and (fast["status"] == "ok").all()
    assert (auto["solver"] == "cvodes").all()
    np.testing.assert_allclose(fast["x_max"], auto["x_max"], rtol=0, atol=1e-6)  # m
    np.testing.assert_allclose(fast["p12_max"], auto["p12_max"], rtol=1e-4)
    np.testing.assert_allclose(fast["track_nrmse"], auto["track_nrmse"], rtol=1e-4)


def test_scenario_multipliers_scale_the_timelines():
    d = spec_dict(method="full", metrics=["p12_max", "back_travel"])
    d["factors"] = {"scenario.psr": {"levels": [0.6, 1.0]}, "scenario.load": {"levels": [1.3]}}
    res = Study.from_dict(d).run(workers=1, progress=False)
    sc = ehsvctl.Scenario.from_dict(SCENARIO)
    for row in res.table.itertuples():
        k_psr = row._3  # scenario.psr (not an identifier)
        r = ehsvctl.EHA("C5").simulate(sc.scaled(psr=k_psr, load=1.3), rtol=1e-5)
        assert row.p12_max == pytest.approx(METRICS["p12_max"].fn(r), rel=1e-3)
    lo, hi = res.table.sort_values("scenario.psr")["back_travel"]
    assert lo > hi  # a weaker supply gives way more under the same load


def test_hf_clearance_for_a_leakage_multiple_solves_hf_own_leakage():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
    from leakage_wear import hf_clearance, hf_null_leakage

    c0 = ehsvctl.valve("HF").params.c
    ratios = []
    for k in (1.5, 10.0):
        c = hf_clearance(k)
        assert hf_null_leakage(c) == pytest.approx(k * hf_null_leakage(c0), rel=1e-6)
        ratios.append(np.log(k) / np.log(c / c0))  # local exponent of Q ~ c^n
    # laminar land flow (n = 3) in series with the ports' orifice terms: n falls
    # below 3 as the clearance opens (measured 2.70 at x1.5, 2.11 at x10)
    assert 2.5 < ratios[0] < 3.0 and 1.8 < ratios[1] < ratios[0]


def test_default_study_solver_is_fast_and_records_which_solver_ran():
    d = spec_dict(samples=3, metrics=["x_max"])
    del d["study"]["solver"]
    d["scenario"]["t_end"] = 0.1
    spec = StudySpec.from_dict(d)
    assert spec.solver == "fast"
    t = Study(spec).run(workers=1, progress=False).table
    assert (t["status"] == "ok").all()
    assert set(t["solver"]) <= {"rosenbrock", "cvodes (fallback)"} and len(t) == 3


# -- resume keeps only chunks that prove they are this study's ----------------------------
@pytest.fixture(scope="module")
def resume_case(tmp_path_factory):
    """A 10-run study in chunks of 2 and its uninterrupted table."""
    d = spec_dict(samples=10, chunk=2)
    st = Study.from_dict(d)
    return d, st, st.run(workers=1, progress=False).table


def _partial(out, st, table, chunks, digest=None):
    """An unfinished study in ``out`` with ``chunks`` of ``table`` (as a killed run leaves it)."""
    from ehsvctl.study.store import ChunkStore

    store = ChunkStore(out, digest or st.spec.digest())
    store.open(st.output_names(), len(table), 2, resume=False, force=False)
    for k in chunks:
        store.write(k, table.iloc[2 * k : 2 * k + 2].reset_index(drop=True))
    store.close(finished=False)
    return out / ".study-partial"


def _tamper_copy(p, st, table):
    (p / "chunk-000003.parquet").write_bytes((p / "chunk-000001.parquet").read_bytes())


def _tamper_foreign(p, st, table):
    other = _partial(p.parent.parent / "other", st, table, [3], digest="f" * 16)
    os.replace(other / "chunk-000003.parquet", p / "chunk-000003.parquet")


def _tamper_empty(p, st, table):
    (p / "chunk-000001.parquet").write_bytes(b"")


def _tamper_truncated(p, st, table):
    data = (p / "chunk-000001.parquet").read_bytes()
    (p / "chunk-000001.parquet").write_bytes(data[: len(data) // 2])


def _tamper_garbage(p, st, table):
    (p / "chunk-000001.parquet").write_bytes(os.urandom(4000))


def _tamper_extra(p, st, table):
    from ehsvctl.study.store import ChunkStore

    store = ChunkStore(p.parent, st.spec.digest())
    store.dir = p
    store.write(7, table.iloc[0:2].reset_index(drop=True))


def _tamper_rows(p, st, table):
    import pyarrow.parquet as pq

    f = p / "chunk-000001.parquet"
    t = pq.read_table(f)
    df = t.to_pandas()
    df["x_max"] = df["x_max"] * 2.0  # another result under the same record
    import pyarrow as pa

    pq.write_table(pa.Table.from_pandas(df, preserve_index=False).replace_schema_metadata(
        t.schema.metadata), f)  # fmt: skip


def _tamper_unrecorded(p, st, table):
    table.iloc[2:4].to_parquet(p / "chunk-000001.parquet", index=False)


@pytest.mark.parametrize(
    "tamper, words, rerun",
    [
        (_tamper_copy, "chunk-000003.parquet: holds chunk 1", 2 * 2),
        (_tamper_foreign, "chunk-000003.parquet: from another spec", 2 * 2),
        (_tamper_empty, "chunk-000001.parquet: empty", 2 * 3),
        (_tamper_truncated, "chunk-000001.parquet: unreadable", 2 * 3),
        (_tamper_garbage, "chunk-000001.parquet: unreadable", 2 * 3),
        (_tamper_extra, "chunk-000007.parquet: chunk 7 is beyond this study's 5 chunks", 2 * 2),
        (_tamper_rows, "chunk-000001.parquet: its rows do not match", 2 * 3),
        (_tamper_unrecorded, "chunk-000001.parquet: no chunk record", 2 * 3),
    ],
)
def test_resume_drops_what_does_not_prove_itself_and_reruns_it(
    tmp_path, capsys, resume_case, tamper, words, rerun
):
    """Chunks 0, 1 and 4 done, then one file tampered with: --resume names
    what it dropped (before any run), re-runs those runs and chunks 2, 3, and the
    table equals the uninterrupted one, run ids 0..9 once each."""
    d, st, whole = resume_case
    out = tmp_path / "out"
    partial = _partial(out, st, whole, [0, 1, 4])
    tamper(partial, st, whole)
    path = write_spec(tmp_path / "s.toml", d)
    with pytest.raises(SystemExit) as ex:
        main(["study", "run", str(path), "--out", str(out), "--resume", "--workers", "1",
              "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert ex.value.code == 0, err
    assert "ehsvctl: warning: --resume dropped 1 file(s)" in err and words in err, err
    info = json.loads((out / "study.json").read_text())
    assert info["timings"]["runs_this_call"] == rerun
    assert [x["file"] for x in info["dropped_chunks"]] == [words.split(":")[0]]
    resumed = pd.read_parquet(out / "results.parquet")
    assert resumed["run"].tolist() == list(range(10))
    pd.testing.assert_frame_equal(resumed, whole)


def test_resume_with_a_manifest_of_another_chunk_count_starts_again(tmp_path, resume_case):
    d, st, whole = resume_case
    out = tmp_path / "out"
    partial = _partial(out, st, whole, [0, 1])
    m = json.loads((partial / "manifest.json").read_text())
    (partial / "manifest.json").write_text(json.dumps(dict(m, n_chunks=9)))
    with pytest.warns(UserWarning, match=r"manifest.json: records 9 chunks, 10 runs in chunks "
                      r"of 2 are 5"):  # fmt: skip
        res = st.run(out, workers=1, resume=True, progress=False)
    assert res.info["timings"]["runs_this_call"] == 10 and res.info["resumed_chunks"] == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), whole)


def test_a_table_with_a_run_twice_or_missing_is_never_committed(tmp_path, resume_case):
    from ehsvctl.study.store import check_runs

    _, _, whole = resume_case
    check_runs(whole, 10)
    dup = pd.concat([whole, whole.iloc[:1]], ignore_index=True)
    with pytest.raises(ValueError, match=r"11 rows for 10 runs \(1 duplicated, 0 missing\)"):
        check_runs(dup, 10)
    with pytest.raises(ValueError, match=r"9 rows for 10 runs \(0 duplicated, 1 missing\)"):
        check_runs(whole.iloc[1:], 10)
    swapped = whole.copy()
    swapped.loc[0, "run"] = 1
    with pytest.raises(ValueError, match=r"1 duplicated, 1 missing"):
        check_runs(swapped, 10)
