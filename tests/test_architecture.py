"""The layers: the import contract (import-linter), no import cycles (grimp), the
study engine free of the twin through the plug-in registry, and the monitor
study's table unchanged by that move."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pytest

import ehsvctl
from ehsvctl import plugins

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]


def _graph():
    import grimp

    # annotation-only imports never run (the contract's exclude_type_checking_imports)
    return grimp.build_graph("ehsvctl", exclude_type_checking_imports=True)


def _layers():
    """The contract's layers as grimp layers (optional ones only where present)."""
    import grimp

    (contract,) = [c for c in CONFIG["contracts"] if c["type"] == "layers"]
    out = []
    for text in contract["layers"]:
        sep = ":" if ":" in text else "|"
        names = [n.strip() for n in text.split(sep)]
        names = [n.strip("()") for n in names if not n.startswith("(") or _exists(n.strip("()"))]
        if names:
            out.append(grimp.Layer(*names, independent=sep == "|" and len(names) > 1))
    return out


def _exists(tail: str) -> bool:
    return (ROOT / "ehsvctl" / tail).is_dir() or (ROOT / "ehsvctl" / f"{tail}.py").is_file()


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 5000))
    adj = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in sorted(graph.modules)}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in adj:
        if m not in index:
            visit(m)
    return out


# -- the contract ------------------------------------------------------------------------
def test_the_import_contract_is_kept_by_lint_imports():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    lint = Path(sys.executable).with_name("lint-imports")
    r = subprocess.run(
        [str(lint), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Contracts: 2 kept, 0 broken." in r.stdout, r.stdout


def test_no_upward_import_and_the_check_sees_one():
    g = _graph()
    layers = _layers()
    assert g.find_illegal_dependencies_for_layers(layers=layers, containers={"ehsvctl"}) == set()
    # the same check on the graph with one upward arrow (a valve law importing the EHA)
    g.add_import(importer="ehsvctl.valves.base", imported="ehsvctl.eha.model")
    bad = g.find_illegal_dependencies_for_layers(layers=layers, containers={"ehsvctl"})
    assert {(d.importer, d.imported) for d in bad} == {("ehsvctl.valves", "ehsvctl.eha")}


def test_no_import_cycles_between_modules_and_the_check_sees_one():
    g = _graph()
    assert _cycles(g) == []
    g.add_import(importer="ehsvctl.io", imported="ehsvctl._params")  # _params imports io
    assert _cycles(g) == [["ehsvctl._params", "ehsvctl.io"]]


def test_the_study_engine_imports_nothing_of_the_twin():
    g = _graph()
    study = {"ehsvctl.study", *g.find_descendants("ehsvctl.study")}
    twin = {"ehsvctl.twin", *g.find_descendants("ehsvctl.twin")}
    direct = {(a, b) for a in study for b in g.find_modules_directly_imported_by(a) if b in twin}
    assert direct == set()
    assert not g.chain_exists(importer="ehsvctl.study", imported="ehsvctl.twin", as_packages=True)
    # and the twin's plug-in is what fills the registry the study reads
    assert plugins.owner("fault").name == "twin" and ehsvctl.plugins.METRICS["alarm"].kind == (
        "monitor"
    )


# -- the monitor study, before and after the move ----------------------------------------
#: the study tests/data/monitor_study_27730b5.parquet was run with, on main 27730b5
#: (before the plug-in registry: ehsvctl.study.monitoring), Study.run(workers=1)
MONITOR_SPEC = {
    "study": {
        "valve": "C5",
        "method": "full",
        "solver": "auto",
        "metrics": ["alarm", "t_alarm", "delay", "channel", "isolated", "candidates",
                    "score_before", "score_after"],
    },
    "factors": {
        "scenario": {"levels": ["seed", "validation[4]"]},
        "fault": {"levels": ["none", "tm_gain:0.5@0.3", "sensor_bias:0.0005@0.3"]},
        "twin": {"levels": ["linear", "C5"]},
    },
    "monitor": {"calibration": ["calibration[3]", "calibration[13]", "calibration[27]"]},
}  # fmt: skip


def test_a_monitor_study_gives_the_table_it_gave_before_the_registry(tmp_path):
    """The same frame, bit for bit, as the engine that imported the twin itself
    (regenerate the reference only for a deliberate change of the plant or the
    monitor: run this spec on that commit, ``res.table.to_parquet(path, index=False)``)."""
    import pyarrow.parquet as pq

    from ehsvctl.study import Study

    before = pd.read_parquet(ROOT / "tests" / "data" / "monitor_study_27730b5.parquet")
    study = Study.from_dict(MONITOR_SPEC)
    res = study.run(tmp_path / "out", workers=1, progress=False)
    pd.testing.assert_frame_equal(res.table, before, check_exact=True)
    assert res.table["alarm"].any() and not res.table["alarm"].all()  # both outcomes occur
    # the files: plain CSV (pandas defaults), units in the CSVW sidecar and in Parquet
    out = tmp_path / "out"
    csv = pd.read_csv(out / "results.csv", keep_default_na=False)
    assert list(csv.columns) == list(before.columns)
    assert list(csv["candidates"]) == list(before["candidates"])
    schema = pq.read_schema(out / "results.parquet")
    units = {n: schema.field(n).metadata[b"unit"].decode() for n in schema.names}
    assert units == ehsvctl.io.csv_units(out / "results.csv") == res.units()
    assert (units["t_alarm"], units["score_after"], units["fault"]) == ("s", "1", "-")
    assert schema.metadata[b"ehsvctl.spec_digest"].decode() == study.spec.digest()


# -- a user's own plug-in ----------------------------------------------------------------
@pytest.fixture
def limits_plugin():
    """The plug-in of ehsvctl.plugins' module docstring, registered for one test."""
    from dataclasses import dataclass

    from ehsvctl.plugins import RunStage, StudyPlugin, register_plugin

    @dataclass(frozen=True)
    class Limit:
        x_max: float

        def to_dict(self):
            return {"x_max": self.x_max}

    class Limits(StudyPlugin):
        name, kind, tables = "limits", "limits", ("limits",)

        def parse(self, data, metrics, factors, dt):
            t = data.get("limits")
            return {} if t is None else {"limits": Limit(float(t["x_max"]))}

        def stage(self, spec):
            return LimitStage(spec.table("limits").x_max) if spec.table("limits") else None

    class LimitStage(RunStage):
        def __init__(self, x_max):
            self.x_max = x_max

        def result(self, run):
            return float(run.res["x"].max()) / self.x_max

    register_plugin(Limits())
    ehsvctl.register_metric("x_ratio", lambda r: r, unit="1", kind="limits")
    try:
        yield
    finally:
        del plugins._PLUGINS["limits"], plugins.METRICS["x_ratio"]


def test_a_users_plugin_adds_a_table_a_stage_and_its_metric(limits_plugin):
    from ehsvctl.study import Study, StudySpec

    d = {
        "study": {"valve": "C5", "method": "full", "metrics": ["x_max", "x_ratio"]},
        "factors": {"mass": {"levels": [300.0, 450.0]}},
        "scenario": {
            "t_end": 0.3,
            "com": [[0.0, 0.0], [0.05, 0.01]],
            "load": [[0.0, 0.0]],
            "psr": [[0.0, 2e7]],
        },  # fmt: skip
        "limits": {"x_max": 0.02},
    }
    t = Study.from_dict(d).run(workers=1, progress=False).table
    assert (t["status"] == "ok").all()
    assert list(t["x_ratio"]) == list(t["x_max"] / 0.02)  # the stage saw the same run
    spec = StudySpec.from_dict(d)
    again = StudySpec.from_dict(spec.to_dict())
    assert again == spec and again.digest() == spec.digest()  # the table round-trips
    del d["limits"]  # without its table the stage is off: its metric cannot be computed
    t = Study.from_dict(d).run(workers=1, progress=False).table
    assert set(t["message"]) == {"metric x_ratio: a limits metric needs the study's limits"}
    with pytest.raises(ValueError, match=r"plug-in 'twin' is already registered"):
        plugins.register_plugin(type(plugins.owner("fault"))())  # once per name
    with pytest.raises(ValueError, match="kind='nope'; allowed: sim, monitor, limits"):
        ehsvctl.register_metric("bad_kind", lambda r: 0.0, kind="nope")
