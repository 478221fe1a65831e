"""Studies of faults and monitors: categorical factors, fault factors, monitor metrics,
the detection analysers, and the runner's rows against the monitor run by hand."""

import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl.eha.parametric import EHAPoint
from ehsvctl.study import Study, StudyResult, StudySpec
from ehsvctl.study.sampling import design, unit_sample
from ehsvctl.twin import detection
from ehsvctl.twin import faults as flt
from ehsvctl.twin.scenarios import calibration_scenarios, scenario_named
from ehsvctl.twin.study import faulted

MONITOR = ["alarm", "t_alarm", "delay", "channel", "isolated", "candidates",
           "score_before", "score_after"]  # fmt: skip
SHORT = dict(t_end=0.4, com=[[0.0, 0.0], [0.1, 0.01]], load=[[0.0, 0.0]], psr=[[0.0, 2e7]])


def monitor_spec(**factors):
    return {
        "study": {"valve": "HF", "method": "full", "solver": "auto", "metrics": MONITOR},
        "factors": {
            "scenario": {"levels": ["seed", "validation[4]"]},
            "fault": {"levels": ["none", "tm_gain:0.5@0.3", "sensor_bias:0.0005@0.3"]},
            "twin": {"levels": ["linear", "C5"]},
            **factors,
        },
    }


def fault_spec(levels, **factors):
    return {
        "study": {"valve": "C5", "method": "full", "solver": "auto", "metrics": ["track_nrmse"]},
        "factors": {"fault": {"levels": levels}, **factors},
        "scenario": dict(SHORT),
    }


def _set(d, *path_value):
    *path, value = path_value
    t = d
    for k in path[:-1]:
        t = t.setdefault(k, {})
    t[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: _set(d, "factors", "scenario", {"levels": ["validation[99]"]}),
         r"\[factors\] scenario.levels: scenario 'validation\[99\]': family validation has 18"),
        (lambda d: _set(d, "factors", "scenario", {"levels": ["nope"]}),
         r"scenario.levels: unknown scenario 'nope'; allowed: seed, a family"),
        (lambda d: _set(d, "factors", "scenario", {"levels": ["validation", "validation[2]"]}),
         r"validation\[2\] listed twice"),
        (lambda d: _set(d, "factors", "fault", {"levels": ["friction:100@0.3"]}),
         r"fault.levels: fault friction severity=100.* allowed range \[1, 50\]"),
        (lambda d: _set(d, "factors", "fault", {"levels": ["seized:1@0.3"]}),
         r"fault.levels: unknown fault 'seized'"),
        (lambda d: _set(d, "factors", "fault", {"levels": ["tm_gain:0.5@1.5"]}),
         r"tm_gain:0.5@1.5 onset 1.5 s is outside the scenario; allowed range \[0, 1.2\) s"),
        (lambda d: _set(d, "factors", "fault", {"levels": ["tm_gain"]}),
         r"fault levels tm_gain need a \[factors\] fault.severity"),
        (lambda d: _set(d, "factors", "fault.severity", {"levels": [0.5, 0.9]}),
         r"fault.severity applies to bare fault names"),
        (lambda d: _set(d, "factors", "fault", {"levels": ["x"], "severity": {"range": [0, 1]}}),
         r'TOML reads fault.severity = ... as a key of fault: quote it, "fault.severity"'),
        (lambda d: _set(d, "factors", "twin", {"levels": ["C9"]}), r"twin.levels: unknown law"),
        (lambda d: _set(d, "factors", "mass", {"levels": ["heavy"]}),
         r"mass.levels = \['heavy'\]: numbers for a parameter"),
        (lambda d: _set(d, "study", "metrics", ["x_max"]),
         r"\[factors\] twin needs a monitor metric"),
        (lambda d: _set(d, "monitor", "dt", 1e-3),
         r"\[monitor\]: unknown key\(s\) dt \(\[study\] dt"),
        (lambda d: _set(d, "monitor", "calibration", ["seed"]),
         r"\[monitor\] calibration.*at least 2"),
        (lambda d: _set(d, "monitor", "margin", 0.5), r"\[monitor\]: monitor settings margin"),
        (lambda d: _set(d, "monitor", "twin", "C5"), r"\[monitor\] twin and a \[factors\] twin"),
        (lambda d: _set(d, "scenario", dict(SHORT)), r"\[factors\] scenario and a \[scenario\]"),
    ],
)  # fmt: skip
def test_bad_monitor_and_fault_specs_name_the_key(edit, words):
    d = edit(monitor_spec())
    with pytest.raises(ValueError, match=words):
        StudySpec.from_dict(d)


@pytest.mark.parametrize(
    "levels, factors, words",
    [
        (["tm_gain"], {"fault.severity": {"range": [0.0, 0.5], "levels": 3}},
         r"fault.severity for tm_gain: fault tm_gain severity=0.0 is out of range"),
        (["friction"], {"fault.severity": {"levels": [2.0]}, "fault.onset": {"levels": [0.5]}},
         r"fault.onset reaches 0.5 s; allowed range \[0, 0.4\) s"),
    ],
)  # fmt: skip
def test_bad_fault_factor_ranges(levels, factors, words):
    with pytest.raises(ValueError, match=words):
        StudySpec.from_dict(fault_spec(levels, **factors))


def test_categorical_designs_cross_or_sample_the_levels_and_round_trip():
    s = StudySpec.from_dict(monitor_spec(scenario={"levels": ["seed", "validation"]}))
    assert s.factors[0].levels == ("seed", *(f"validation[{k}]" for k in range(18)))
    assert s.model_factors == () and faulted(s)
    d = design(s)
    assert len(d) == 19 * 3 * 2 and list(d["twin"][:4]) == ["linear", "C5"] * 2  # twin fastest
    assert d.groupby(["scenario", "fault", "twin"]).size().eq(1).all()
    again = StudySpec.from_dict(s.to_dict())
    assert again == s and again.digest() == s.digest()
    # a sampled design: level floor(u n) of the unit coordinate, strata balanced by LHS
    lhs = fault_spec(["none", "tm_gain:0.5@0.1", "friction:5@0.1"], mass={"range": [200.0, 400.0]})
    lhs["study"].update(method="lhs", samples=30, seed=3)
    s = StudySpec.from_dict(lhs)
    d, U = design(s), unit_sample(s)
    levels = np.array(s.factors[0].levels)
    assert list(d["fault"]) == list(levels[np.floor(U[:, 0] * 3).astype(int)])
    assert d["fault"].value_counts().eq(10).all() and d["mass"].dtype == float


def test_fault_factors_on_a_design_point_equal_fault_injection_by_hand():
    # a bare fault with a severity factor and a design factor (mass): the study's model
    # frees both, and every row is faults.simulate on an EHA with that mass
    d = fault_spec(
        ["friction", "tm_gain"],
        mass={"levels": [250.0]},
        **{"fault.severity": {"levels": [0.5]}, "fault.onset": {"levels": [0.05]}},
    )
    d["study"]["metrics"] = ["track_nrmse", "x_max"]
    with pytest.raises(
        ValueError, match=r"fault.severity for friction: .*allowed range \[1, 50\]"
    ):
        StudySpec.from_dict(d)
    d["factors"]["fault"] = {"levels": ["tm_gain"]}
    st = Study.from_dict(d)
    assert faulted(st.spec) and st.spec.model_factors == ("mass",)
    res = st.run(workers=1, progress=False)
    row = res.table.iloc[0]
    assert row["status"] == "ok", row["message"]
    sc = ehsvctl.Scenario.from_dict(SHORT)
    hand = flt.simulate(ehsvctl.EHA("C5", mass=250.0), sc, ["tm_gain:0.5@0.05"])
    healthy = ehsvctl.EHA("C5", mass=250.0).simulate(sc)
    from ehsvctl.study.metrics import track_nrmse

    assert row["track_nrmse"] == pytest.approx(track_nrmse(hand), rel=1e-6)
    assert row["track_nrmse"] > track_nrmse(healthy) * 1.05  # the fault acted
    assert row["x_max"] == pytest.approx(float(hand["x"].max()), abs=1e-8)


@pytest.fixture(scope="module")
def monitor_study():
    """HF plant, 2 scenarios x 3 fault cases x 2 twins, run by the study runner."""
    calls = []
    real = flt.simulate

    def counted(*a, **k):
        if isinstance(a[0], EHAPoint):  # the study's plant runs (not the calibrations)
            calls.append(a[2])
        return real(*a, **k)

    flt.simulate = counted
    try:
        res = Study.from_dict(monitor_spec()).run(workers=1, progress=False)
    finally:
        flt.simulate = real
    return res, calls


def test_monitor_study_rows_equal_the_monitor_run_by_hand(monitor_study):
    res, calls = monitor_study
    t = res.table
    assert (t["status"] == "ok").all() and len(t) == 12
    # one plant run per scenario and fault, not per twin (the warm-up run is the first)
    assert len(calls) == 6 and len(set(calls)) == 3
    for r in t.itertuples():
        sc = scenario_named(r.scenario)
        faults = [] if r.fault == "none" else [r.fault]
        hand = ehsvctl.monitor("HF", r.twin, sc, faults=faults)  # the public API, row by row
        assert r.alarm == hand.alarm and r.channel == (hand.channel or "")
        assert r.isolated == (hand.isolated or "") and r.candidates == " ".join(hand.candidates)
        assert (np.isnan(r.t_alarm) and hand.t_alarm is None) or r.t_alarm == hand.t_alarm
        assert (np.isnan(r.delay) and hand.delay is None) or r.delay == hand.delay
        onset = 0.3 if faults else np.inf
        assert r.score_before == max(np.max(v[hand.t < onset]) for v in hand.score.values())
        after = [v[hand.t >= onset] for v in hand.score.values()]
        assert r.score_after == max((np.max(v) for v in after if v.size), default=0.0)
    # the case and the nominal runs
    seed = t[(t.scenario == "seed") & (t.fault == "tm_gain:0.5@0.3") & (t.twin == "C5")].iloc[0]
    assert seed.alarm and 0.0 <= seed.delay <= 0.15 and seed.channel == "flow"
    assert not t[t.fault == "none"]["alarm"].any()


def test_detection_tables_and_roc_count_the_cases(monitor_study):
    res, _ = monitor_study
    c = detection.cases(res)
    assert set(c["set"]) == {"validation"} and set(c["fault"]) == {"nominal", "tm_gain",
                                                                     "sensor_bias"}  # fmt: skip
    fa = detection.false_alarms(res)
    assert list(fa["nominal_runs"]) == [2, 2] and fa["false_alarms"].sum() == 0
    det = detection.detection(res).set_index(["twin", "fault"])
    sensor = det.loc[("C5", "sensor_bias")]
    assert sensor.runs == 2 and sensor.detected == 2 and sensor.isolated == 2
    assert sensor.median_delay == pytest.approx(0.0, abs=1.5e-3)
    r = detection.roc(res, np.array([1.0, 1e6]))
    at1 = r[(r.twin == "C5") & (r.kappa == 1.0)].iloc[0]
    hits = c[(c.twin == "C5") & (c.fault != "nominal")]
    assert at1.detection_rate == pytest.approx(hits["detected"].mean())
    assert r[r.kappa == 1e6][["false_alarm_rate", "detection_rate"]].eq(0).all().all()


def test_roc_and_auc_equal_counting_by_hand(monitor_study):
    res, _ = monitor_study
    c = detection.cases(res)
    r = detection.roc(res)
    a = detection.auc(res).set_index(["twin", "set"])
    for twin, g in c.groupby("twin"):
        bad = g[g.fault != "nominal"]
        pos, neg = bad["score_after"].to_numpy(), g["score_before"].to_numpy()
        pairs = [(p > n) + 0.5 * (p == n) for p in pos for n in neg]
        assert a.loc[(twin, "validation"), "auc"] == pytest.approx(np.mean(pairs), abs=1e-12)
        curve = r[r.twin == twin]
        # the exact curve: every score is a corner, evaluated by its definition
        assert set(np.concatenate([pos, neg])) <= set(curve["kappa"])
        for k in np.unique(np.concatenate([pos, neg])):
            row = curve[curve.kappa == k].iloc[0]
            assert row.false_alarm_rate == np.mean(neg > k)
            hit = (bad["score_after"] > k) & (bad["score_before"] <= k)
            assert row.detection_rate == hit.mean()
        best = curve[curve.false_alarm_rate <= 0.05]["detection_rate"].max()
        assert a.loc[(twin, "validation"), "detection_at_5pct"] == best
    # the seed's argument on this small grid: C5 separates faulty from healthy runs
    # (a 50 % gain loss slows HF below every healthy C5 ratio), the linear twin does not
    assert a.loc[("C5", "validation"), "auc"] > a.loc[("linear", "validation"), "auc"]


def test_monitor_study_output_set_keeps_text_and_flag_columns(tmp_path):
    d = monitor_spec(
        scenario={"levels": ["calibration[3]", "validation[1]"]},
        fault={"levels": ["none", "sensor_bias:0.002@0.5"]},
    )
    del d["factors"]["twin"]
    d["monitor"] = {"twin": "C5", "calibration": [f"calibration[{k}]" for k in (3, 13, 27)]}
    res = Study.from_dict(d).run(tmp_path / "out", workers=1, progress=False)
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["results.csv", "results.csv-metadata.json", "results.parquet", "roc.png",
                     "sensitivity.csv", "sensitivity.csv-metadata.json", "study.json"]  # fmt: skip
    back = StudyResult.load(tmp_path / "out")
    pd.testing.assert_frame_equal(back.table, res.table)
    assert str(back.table["alarm"].dtype) == "boolean"
    assert back.spec.table("monitor").calibration == tuple(d["monitor"]["calibration"])
    units = ehsvctl.io.csv_units(tmp_path / "out" / "results.csv")  # from the CSVW sidecar
    assert units["scenario"] == "-" and units["delay"] == "s" and units["alarm"] == "-"
    c = detection.cases(back)
    assert dict(zip(c["scenario"], c["set"], strict=True)) == {
        "calibration[3]": "calibration", "validation[1]": "validation"}  # fmt: skip
    assert c.loc[c.fault == "sensor_bias", "detected"].all()
    assert len(calibration_scenarios()) == 48
