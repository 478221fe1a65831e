"""The CLI error policy, walked through every command (README "Command line").

Every failure is ONE line on stderr and exit code 2; Ctrl-C is exit code 130.
The walk is a table: one row per (command, kind of failure).  A new command
adds its rows here; ``test_every_command_is_walked`` fails until it has a row
of every kind in ``KINDS`` that applies to it (and lists in ``NOT_APPLICABLE``
the kinds that do not, with the reason).

Placeholders in argv: {tmp} (a fresh directory), {file} (an existing plain
file), {deep} (a TOML nested 100,000 levels), {binary} (non-UTF-8 bytes),
{missing} (a path that does not exist), {mapcsv} (a small valve-map CSV),
{full} (an OUT already holding the
command's outputs), {blocked} (an OUT with a directory where an output file
goes), {long} (a 200 s scenario).
"""

from __future__ import annotations

import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import ehsvctl
from ehsvctl.errors import SimulationError

KINDS = (
    "bad value",
    "missing file",
    "not a directory",
    "permission",
    "existing output",
    "directory in the way",
    "recursion",
    "non-utf8",
    "solver failure",
    "budget",
    "memory",
    "interrupt",
)

# (command, kind, argv, stderr regex, patch) -- patch: None, or (target, exception)
# raised by the named callable, for failures the test cannot cause for real
WALK = [
    # -- bench
    (
        "bench",
        "bad value",
        ["bench", "--out", "{tmp}/o", "--dt", "-1"],
        r"Invalid value for '--dt': -1.0 is not in the range",  # the CLI names its option
    ),
    (
        "bench",
        "missing file",
        ["bench", "--out", "{tmp}/o", "--params", "{missing}"],
        r"TOML file not found",
    ),
    ("bench", "not a directory", ["bench", "--out", "{file}/o"], r"Not a directory: .*/o"),
    (
        "bench",
        "permission",
        ["bench", "--out", "{tmp}/o"],
        r"Permission denied: .*o",
        ("pathlib.Path.mkdir", PermissionError(13, "Permission denied", "o")),
    ),
    (
        "bench",
        "existing output",
        ["bench", "--out", "{full}", "--models", "C5"],
        r"would overwrite .*run\.json.*--force",
    ),
    (
        "bench",
        "directory in the way",
        ["bench", "--out", "{blocked}", "--force"],
        r"nrmse\.csv is a directory in the way",
    ),
    (
        "bench",
        "recursion",
        ["bench", "--out", "{tmp}/o", "--params", "{deep}"],
        r"nested too deeply",
    ),
    (
        "bench",
        "non-utf8",
        ["bench", "--out", "{tmp}/o", "--params", "{binary}"],
        r"binary\.toml is not UTF-8",
    ),
    (
        "bench",
        "solver failure",
        ["bench", "--out", "{tmp}/o", "--models", "C5", "--no-progress"],
        r"simulation failed: model HF: injected",
        ("ehsvctl.EHA.simulate", SimulationError("model HF: injected")),
    ),
    (
        "bench",
        "budget",
        [
            "bench",
            "--out",
            "{tmp}/o",
            "--scenario",
            "{long}",
            "--max-time",
            "0.2",
            "--no-progress",
        ],
        r"simulation failed: model HF: simulate stopped at simulated t = [0-9.e+-]+ s "
        r"of 200 s .*budget --max-time=0.2 s exceeded",
    ),
    (
        "bench",
        "memory",
        ["bench", "--out", "{tmp}/o", "--no-progress"],
        r"out of memory",
        ("ehsvctl.bench.run_bench", MemoryError()),
    ),
    (
        "bench",
        "interrupt",
        ["bench", "--out", "{tmp}/o", "--no-progress"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.bench.run_bench", KeyboardInterrupt()),
    ),
    # -- map
    ("map", "bad value", ["map", "--out", "{tmp}/o", "--psr", "-5"], r"P_SR|psr"),
    ("map", "not a directory", ["map", "--out", "{file}/o"], r"Not a directory"),
    (
        "map",
        "permission",
        ["map", "--out", "{tmp}/o"],
        r"Permission denied",
        ("pathlib.Path.mkdir", PermissionError(13, "Permission denied", "o")),
    ),
    ("map", "existing output", ["map", "--out", "{full}"], r"would overwrite map\.csv"),
    (
        "map",
        "directory in the way",
        ["map", "--out", "{blocked}", "--force"],
        r"map\.png is a directory in the way",
    ),
    (
        "map",
        "memory",
        ["map", "--out", "{tmp}/o"],
        r"out of memory",
        ("ehsvctl.maps.pressure_flow_map", MemoryError()),
    ),
    (
        "map",
        "interrupt",
        ["map", "--out", "{tmp}/o"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.maps.pressure_flow_map", KeyboardInterrupt()),
    ),
    # -- params
    ("params", "missing file", ["params", "--file", "{missing}"], r"TOML file not found"),
    (
        "params",
        "not a directory",
        ["params", "--save", "{file}/x.toml"],
        r"does not exist|Not a directory",
    ),
    (
        "params",
        "permission",
        ["params", "--save", "{tmp}/x.toml"],
        r"Permission denied",
        ("tempfile.mkstemp", PermissionError(13, "Permission denied", "x.toml")),
    ),
    ("params", "existing output", ["params", "--save", "{file}"], r"exists; use --force"),
    ("params", "directory in the way", ["params", "--save", "{tmp}"], r"is a directory"),
    (
        "params",
        "bad value",
        ["params", "--file", "{badparam}"],
        r"parameter mass=-1.0 is out of range",
    ),
    ("params", "recursion", ["params", "--file", "{deep}"], r"nested too deeply"),
    ("params", "non-utf8", ["params", "--file", "{binary}"], r"not UTF-8"),
    (
        "params",
        "interrupt",
        ["params", "--show"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.cli.params_cmd._table", KeyboardInterrupt()),
    ),
    # -- scenario (issue 13)
    ("scenario", "missing file", ["scenario", "--scenario", "{missing}"], r"TOML file not found"),
    (
        "scenario",
        "not a directory",
        ["scenario", "--save", "{file}/x.toml"],
        r"does not exist|Not a directory",
    ),
    (
        "scenario",
        "permission",
        ["scenario", "--save", "{tmp}/x.toml"],
        r"Permission denied",
        ("tempfile.mkstemp", PermissionError(13, "Permission denied", "x.toml")),
    ),
    ("scenario", "existing output", ["scenario", "--save", "{file}"], r"exists; use --force"),
    ("scenario", "directory in the way", ["scenario", "--save", "{tmp}"], r"is a directory"),
    (
        "scenario",
        "bad value",
        ["scenario", "--psr-drop", "3e7"],
        r"--psr-drop 3e\+07 Pa is out of range; allowed range \[0, 2e\+07\) Pa",
    ),
    ("scenario", "recursion", ["scenario", "--scenario", "{deep}"], r"nested too deeply"),
    ("scenario", "non-utf8", ["scenario", "--scenario", "{binary}"], r"not UTF-8"),
    (
        "scenario",
        "interrupt",
        ["scenario", "--psr", "1e7"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.eha.scenario_edit.edit", KeyboardInterrupt()),
    ),
    # -- tune
    (
        "tune",
        "bad value",
        ["tune", "--gm", "100", "--no-verify"],
        r"Invalid value for '--gm': 100.0 is not in the range 0.0<=x<60.0",  # names its option
    ),
    ("tune", "missing file", ["tune", "--params", "{missing}"], r"TOML file not found"),
    ("tune", "recursion", ["tune", "--params", "{deep}"], r"nested too deeply"),
    ("tune", "non-utf8", ["tune", "--params", "{binary}"], r"not UTF-8"),
    (
        "tune",
        "solver failure",
        ["tune", "--no-verify"],
        r"simulation failed: model C5: injected",
        ("ehsvctl.linear.tune._tune", SimulationError("model C5: injected")),
    ),
    (
        "tune",
        "budget",
        ["tune", "--max-time", "0.001"],
        r"simulation failed: model .*stopped .*budget --max-time=0.001 s exceeded",
    ),
    (
        "tune",
        "memory",
        ["tune", "--no-verify"],
        r"out of memory",
        ("ehsvctl.linear.tune._tune", MemoryError()),
    ),
    (
        "tune",
        "interrupt",
        ["tune"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.linear.tune._tune", KeyboardInterrupt()),
    ),
    # -- report
    (
        "report",
        "bad value",
        ["report", "--out", "{tmp}/o", "--gm", "100"],
        r"Invalid value for '--gm': 100.0 is not in the range 0.0<=x<60.0",
    ),
    (
        "report",
        "missing file",
        ["report", "--out", "{tmp}/o", "--params", "{missing}"],
        r"TOML file not found",
    ),
    ("report", "not a directory", ["report", "--out", "{file}/o"], r"Not a directory"),
    (
        "report",
        "permission",
        ["report", "--out", "{tmp}/o"],
        r"Permission denied",
        ("pathlib.Path.mkdir", PermissionError(13, "Permission denied", "o")),
    ),
    ("report", "existing output", ["report", "--out", "{full}"], r"would overwrite report\.html"),
    (
        "report",
        "directory in the way",
        ["report", "--out", "{blocked}", "--force"],
        r"report\.md is a directory in the way",
    ),
    (
        "report",
        "recursion",
        ["report", "--out", "{tmp}/o", "--params", "{deep}"],
        r"nested too deeply",
    ),
    ("report", "non-utf8", ["report", "--out", "{tmp}/o", "--params", "{binary}"], r"not UTF-8"),
    (
        "report",
        "solver failure",
        ["report", "--out", "{tmp}/o"],
        r"simulation failed: model C5: injected",
        ("ehsvctl.linear.tune._tune", SimulationError("model C5: injected")),
    ),
    (
        "report",
        "budget",
        ["report", "--out", "{tmp}/o", "--max-time", "0.001"],
        r"simulation failed: .*budget --max-time=0.001 s exceeded",
    ),
    (
        "report",
        "memory",
        ["report", "--out", "{tmp}/o"],
        r"out of memory",
        ("ehsvctl.linear.tune._tune", MemoryError()),
    ),
    (
        "report",
        "interrupt",
        ["report", "--out", "{tmp}/o"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.linear.tune._tune", KeyboardInterrupt()),
    ),
    # -- export
    ("export", "bad value", ["export", "--out", "{tmp}/o", "--law", "HF"], r"explicit|HF"),
    (
        "export",
        "missing file",
        ["export", "--out", "{tmp}/o", "--params", "{missing}"],
        r"TOML file not found",
    ),
    ("export", "not a directory", ["export", "--out", "{file}/o"], r"Not a directory"),
    ("export", "existing output", ["export", "--out", "{full}"], r"would overwrite"),
    (
        "export",
        "recursion",
        ["export", "--out", "{tmp}/o", "--params", "{deep}"],
        r"nested too deeply",
    ),
    ("export", "non-utf8", ["export", "--out", "{tmp}/o", "--params", "{binary}"], r"not UTF-8"),
    (
        "export",
        "interrupt",
        ["export", "--out", "{tmp}/o"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.twin.export.export", KeyboardInterrupt()),
    ),
    # -- monitor
    ("monitor", "bad value", ["monitor", "--fault", "seized:1@0.3"], r"unknown fault 'seized'"),
    (
        "monitor",
        "missing file",
        ["monitor", "--scenario", "{missing}"],
        r"TOML file not found",
    ),
    ("monitor", "not a directory", ["monitor", "--out", "{file}/o"], r"Not a directory"),
    ("monitor", "existing output", ["monitor", "--out", "{full}"], r"would overwrite"),
    ("monitor", "recursion", ["monitor", "--scenario", "{deep}"], r"nested too deeply"),
    ("monitor", "non-utf8", ["monitor", "--scenario", "{binary}"], r"not UTF-8"),
    (
        "monitor",
        "solver failure",
        ["monitor"],
        r"simulation failed: model HF: injected",
        ("ehsvctl.twin.monitor.calibrate", SimulationError("model HF: injected")),
    ),
    (
        "monitor",
        "budget",
        ["monitor", "--scenario", "{long}", "--max-time", "0.2", "--no-progress"],
        r"simulation failed: .*budget --max-time=0.2 s exceeded",
    ),
    (
        "monitor",
        "memory",
        ["monitor"],
        r"out of memory",
        ("ehsvctl.twin.monitor.calibrate", MemoryError()),
    ),
    (
        "monitor",
        "interrupt",
        ["monitor"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.twin.monitor.calibrate", KeyboardInterrupt()),
    ),
]

WALK += [
    # -- study (ehsvctl study run STUDY.toml --out OUT)
    (
        "study",
        "bad value",
        ["study", "run", "{badstudy}", "--out", "{tmp}/o"],
        r"badstudy\.toml: \[study\] samples = 0: must be > 0",
    ),
    (
        "study",
        "missing file",
        ["study", "run", "{missing}", "--out", "{tmp}/o"],
        r"TOML file not found",
    ),
    (
        "study",
        "not a directory",
        ["study", "run", "{study}", "--out", "{file}/o"],
        r"Not a directory: .*/o|afile/o exists and is not a directory",
    ),
    (
        "study",
        "permission",
        ["study", "run", "{study}", "--out", "{tmp}/o", "--no-progress"],
        r"Permission denied: .*o",
        ("pathlib.Path.mkdir", PermissionError(13, "Permission denied", "o")),
    ),
    (
        "study",
        "existing output",
        ["study", "run", "{study}", "--out", "{full}"],
        r"would overwrite .*results\.parquet.*--force",
    ),
    (
        "study",
        "directory in the way",
        ["study", "run", "{study}", "--out", "{blocked}", "--force"],
        r"study\.json is a directory in the way",
    ),
    ("study", "recursion", ["study", "run", "{deep}", "--out", "{tmp}/o"], r"nested too deeply"),
    ("study", "non-utf8", ["study", "run", "{binary}", "--out", "{tmp}/o"], r"not UTF-8"),
    (
        "study",
        "budget",
        [
            "study",
            "run",
            "{study}",
            "--out",
            "{tmp}/o",
            "--workers",
            "1",
            "--no-progress",
            "--max-time",
            "1e-9",  # spent before the first run: a cached engine can finish in 50 ms
        ],  # fmt: skip
        r"stopped .*budget --max-time=1e-09 s exceeded",
    ),
    (
        "study",
        "memory",
        ["study", "run", "{study}", "--out", "{tmp}/o", "--no-progress"],
        r"out of memory",
        ("ehsvctl.study.sampling.design", MemoryError()),
    ),
    (
        "study",
        "interrupt",
        ["study", "run", "{study}", "--out", "{tmp}/o", "--no-progress"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.study.sampling.design", KeyboardInterrupt()),
    ),
]

# -- fit (rows added with the command)
WALK += [
    (
        "fit",
        "bad value",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o", "--params", "gpq,nope"],
        r"unknown fit parameter 'nope'",
    ),
    (
        "fit",
        "missing file",
        ["fit", "--no-progress", "--data", "{missing}", "--out", "{tmp}/o"],
        r"not found",
    ),
    (
        "fit",
        "not a directory",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{file}/o"],
        r"Not a dir",
    ),
    (
        "fit",
        "permission",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o"],
        r"Permission denied",
        ("pathlib.Path.mkdir", PermissionError(13, "Permission denied", "o")),
    ),
    (
        "fit",
        "existing output",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{full}"],
        r"would overwrite fit\.json",
    ),
    (
        "fit",
        "directory in the way",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{blocked}", "--force"],
        r"params\.toml is a directory in the way",
    ),
    (
        "fit",
        "recursion",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o", "--eha", "{deep}"],
        r"nested too deeply",
    ),
    (
        "fit",
        "non-utf8",
        ["fit", "--no-progress", "--data", "{binary}", "--out", "{tmp}/o"],
        r"not UTF-8",
    ),
    (
        "fit",
        "solver failure",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o"],
        r"simulation failed: model C5: injected",
        ("ehsvctl.twin.fit", SimulationError("model C5: injected")),
    ),
    (
        "fit",
        "budget",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o", "--max-time", "0.001"],
        r"simulation failed: model C5: fit stopped .*budget --max-time=0.001 s exceeded",
    ),
    (
        "fit",
        "memory",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o"],
        r"out of memory",
        ("ehsvctl.twin.fit", MemoryError()),
    ),
    (
        "fit",
        "interrupt",
        ["fit", "--no-progress", "--data", "{mapcsv}", "--out", "{tmp}/o"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.twin.fit", KeyboardInterrupt()),
    ),
]

# -- optimize (ehsvctl optimize SPEC.toml --out OUT)
WALK += [
    (
        "optimize",
        "bad value",
        ["optimize", "{opt}", "--out", "{tmp}/o", "--starts", "0"],
        r"starts = 0",
    ),
    ("optimize", "missing file", ["optimize", "{missing}", "--out", "{tmp}/o"], r"not found"),
    (
        "optimize",
        "not a directory",
        ["optimize", "{opt}", "--out", "{file}/o"],
        r"Not a directory: .*/o|afile/o exists and is not a directory|not a dir",
    ),
    (
        "optimize",
        "existing output",
        ["optimize", "{opt}", "--out", "{full}"],
        r"would overwrite .*optimum.*--force",
    ),
    ("optimize", "recursion", ["optimize", "{deep}", "--out", "{tmp}/o"], r"nested too deeply"),
    ("optimize", "non-utf8", ["optimize", "{binary}", "--out", "{tmp}/o"], r"not UTF-8"),
    (
        "optimize",
        "solver failure",
        ["optimize", "{opt}", "--out", "{tmp}/o", "--no-progress"],
        r"simulation failed: .*injected",
        ("ehsvctl.optimize.api.solve_one", SimulationError("IPOPT's integrator: injected")),
    ),
    (
        "optimize",
        "budget",
        ["optimize", "{opt}", "--out", "{tmp}/o", "--no-progress", "--max-time", "1e-9"],
        r"budget --max-time=1e-09 s exceeded",
    ),
    (
        "optimize",
        "memory",
        ["optimize", "{opt}", "--out", "{tmp}/o", "--no-progress"],
        r"out of memory",
        ("ehsvctl.optimize.api.solve_one", MemoryError()),
    ),
    (
        "optimize",
        "interrupt",
        ["optimize", "{opt}", "--out", "{tmp}/o", "--no-progress"],
        r"^ehsvctl: interrupted$",
        ("ehsvctl.optimize.api.solve_one", KeyboardInterrupt()),
    ),
]

#: kinds that cannot happen for a command, with the reason
NOT_APPLICABLE = {
    "optimize": {
        "permission": "same output-set path as bench (ehsvctl.io)",
        "directory in the way": "same output-set path as bench (ehsvctl.io)",
    },
    "study": {
        "solver failure": "a failed run is a row with status 'failed' and the study goes on "
        "(tests/test_study.py)",
    },
    "map": {
        "missing file": "reads no file",
        "recursion": "reads no file",
        "non-utf8": "reads no file",
        "solver failure": "no solver (closed-form laws)",
        "budget": "closed-form evaluation, bounded by its grid size",
    },
    "params": {
        "solver failure": "no solver",
        "budget": "no solver",
        "memory": "a parameter table",
    },
    "scenario": {
        "solver failure": "no solver (writes a template)",
        "budget": "no solver",
        "memory": "a few timelines",
    },
    "tune": {
        "not a directory": "writes no file",
        "permission": "writes no file",
        "existing output": "writes no file",
        "directory in the way": "writes no file",
    },
    "export": {
        "permission": "same output-set path as bench (ehsvctl.io)",
        "directory in the way": "same output-set path as bench (ehsvctl.io)",
        "solver failure": "its check run is covered by tests/test_export.py",
        "budget": "code generation; the check run is a simulate under the default budget",
        "memory": "code generation",
    },
    "monitor": {
        "permission": "same output-set path as bench (ehsvctl.io)",
        "directory in the way": "same output-set path as bench (ehsvctl.io)",
    },
}

LONG_SCENARIO = """[scenario]
t_end = 200.0
com = [[0.0, 0.02], [60.0, -0.02], [140.0, 0.01]]
load = [[0.0, 0.0], [100.0, 5000.0]]
psr = [[0.0, 20e6]]
"""

_OUTPUTS = {
    "bench": ("run.json", "nrmse.csv"),
    "map": ("map.csv", "map.png"),
    "report": ("report.html", "report.md"),
    "export": ("export.json", "scenario.csv", "eha.c", "eha.h"),
    "study": ("results.parquet", "study.json"),
    "optimize": ("optimum.toml", "optimum.json"),
    "monitor": ("monitor.json", "report.md"),
    "fit": ("fit.json", "fit.png", "params.toml"),
}

OPTIMIZE = """[optimize]
valve = "C5"
objective = "track_nrmse"
[design]
kp = { range = [0.5, 10.0] }
[constraints]
gm_db = { min = 6.0 }
pm_deg = { min = 45.0 }
[scenario]
t_end = 0.05
com = [[0.0, 0.01]]
load = [[0.0, 0.0]]
psr = [[0.0, 20e6]]
"""

STUDY = """[study]
method = "lhs"
samples = 2
seed = 1
metrics = ["x_max"]
solver = "auto"
[factors]
mass = { range = [200.0, 400.0] }
[scenario]
t_end = 0.05
com = [[0.0, 0.01]]
load = [[0.0, 0.0]]
psr = [[0.0, 20e6]]
"""


@pytest.fixture
def places(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe[eha]\nmass = 1.0\n")
    (tmp_path / "bad.toml").write_text("[eha]\nmass = -1.0\n")
    (tmp_path / "long.toml").write_text(LONG_SCENARIO)
    (tmp_path / "study.toml").write_text(STUDY)
    (tmp_path / "badstudy.toml").write_text(STUDY.replace("samples = 2", "samples = 0"))
    (tmp_path / "opt.toml").write_text(OPTIMIZE)
    mapcsv = tmp_path / "map.csv"
    rows = (f"{x:g},0,2e7,{2e7 * x / 1.148e-4:g}" for x in (-5e-5, 0.0, 2e-5, 5e-5))
    mapcsv.write_text("xs,q,psr,p12\n" + "\n".join(rows) + "\n")
    return dict(
        study=str(tmp_path / "study.toml"),
        badstudy=str(tmp_path / "badstudy.toml"),
        opt=str(tmp_path / "opt.toml"),
        mapcsv=str(mapcsv),
        tmp=str(tmp_path),
        file=str(tmp_path / "afile"),
        deep=str(tmp_path / "deep.toml"),
        binary=str(tmp_path / "binary.toml"),
        badparam=str(tmp_path / "bad.toml"),
        long=str(tmp_path / "long.toml"),
        missing=str(tmp_path / "nothing.toml"),
    )


def _out_dirs(tmp_path, cmd):
    full, blocked = tmp_path / "full", tmp_path / "blocked"
    for d in (full, blocked):
        d.mkdir()
    for n in _OUTPUTS.get(cmd, ()):
        (full / n).write_text("old")
    names = _OUTPUTS.get(cmd, ("x",))
    (blocked / names[-1]).mkdir()
    return dict(full=str(full), blocked=str(blocked))


def _patch(monkeypatch, target, exc):
    def boom(*a, **k):
        raise exc

    if target.startswith("pathlib.Path."):
        monkeypatch.setattr(pathlib.Path, target.rsplit(".", 1)[1], boom)
        return
    module, name = target.rsplit(".", 1)
    if module == "ehsvctl.EHA":
        monkeypatch.setattr(ehsvctl.EHA, name, boom)
        return
    __import__(module)
    monkeypatch.setattr(sys.modules[module], name, boom)


def run_cli(argv, capsys):
    from ehsvctl.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.mark.parametrize("row", WALK, ids=[f"{r[0]}-{r[1].replace(' ', '_')}" for r in WALK])
def test_failure_is_one_line_exit_2(row, places, tmp_path, capsys, monkeypatch):
    cmd, kind, argv, pattern, *patch = row
    values = dict(places, **_out_dirs(tmp_path, cmd))
    argv = [a.format(**values) for a in argv]
    if patch:
        _patch(monkeypatch, *patch[0])
    if kind == "permission" and "mkdir" in patch[0][0]:
        argv = [a.replace("/o", "/new/o") for a in argv]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code, out, err = run_cli(argv, capsys)
    lines = err.strip().splitlines()
    assert code == (130 if kind == "interrupt" else 2), (argv, err)
    assert len(lines) == 1, err
    assert re.search(pattern, lines[0]), lines[0]
    assert lines[0].startswith("ehsvctl: ")
    # nothing written: no new file or folder anywhere under tmp_path
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_every_command_is_walked():
    from ehsvctl.cli import _register
    from ehsvctl.cli._common import main_group

    _register()
    covered: dict[str, set] = {}
    for cmd, kind, *_ in WALK:
        covered.setdefault(cmd, set()).add(kind)
    for cmd in main_group.commands:
        missing = set(KINDS) - covered.get(cmd, set()) - set(NOT_APPLICABLE.get(cmd, {}))
        assert not missing, f"command {cmd!r} has no error-walk row for: {sorted(missing)}"


# -- real signals through the supervised CLI (a child process, killed by its parent)
def _start(args, cwd):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.Popen(
        [sys.executable, "-m", "ehsvctl", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _descendants(pid):
    """Processes below ``pid`` (from /proc), nearest first."""
    children = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue  # gone meanwhile
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(0), []):
            out.append(c)
            todo.append(c)
    return out


def _catches(pid, signum):
    """True once process ``pid`` has its own handler for ``signum`` (SigCgt)."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


def _maps(pid, name):
    try:
        with open(f"/proc/{pid}/maps") as fh:
            return name in fh.read()
    except OSError:
        return False


def _wait_for(proc, what, ready, timeout=600.0):
    """Poll the child's state until ``ready()``: a marker, not a guess of how long
    its imports take (at a load of 20 on 2 cores they take tens of seconds)."""
    end = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            pytest.fail(
                f"the command ended ({proc.returncode}) before {what}: {proc.stderr.read()}"
            )
        if time.monotonic() > end:
            proc.kill()
            pytest.fail(f"no {what} after {timeout:g} s")
        time.sleep(0.005)


def _in_command(proc, where):
    """Wait until the supervisor handles SIGTERM (its SIGINT handler is set just
    before) and its forked command is ``where``: in SUNDIALS (the CVODES/IDAS
    plugin loaded: the integrator exists, the 200 s scenario is integrating) or
    in gcc (a process below the command: the compiler's shell under
    ``system()``).  Returns the command's pid."""
    pid = []

    def ready():
        if not _catches(proc.pid, signal.SIGTERM):
            return False
        below = _descendants(proc.pid)
        if not below:
            return False
        cmd = below[0]
        pid[:] = [cmd]
        if where == "gcc":
            return bool(_descendants(cmd))
        return _maps(cmd, "libcasadi_integrator_cvodes") or _maps(cmd, "libcasadi_integrator_idas")

    _wait_for(proc, f"the command {where}", ready)
    return pid[0]


def _interrupt(proc):
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=120)
    return proc.returncode, err, time.monotonic() - t0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(
    "args, where",
    [
        (["--scenario", "long.toml", "--models", "C5"], "sundials"),
        (["--jit", "--models", "C5"], "gcc"),
    ],
    ids=["in-sundials", "in-gcc"],
)
def test_sigint_ends_the_command_with_130_and_writes_nothing(
    tmp_path, tmp_path_factory, monkeypatch, args, where
):
    """Ctrl-C while CVODES integrates a 200 s scenario, or while gcc compiles the
    JIT model (the signal sent once the child is there, read from /proc): exit
    130, one line, no OUT, nothing in the working directory, the scratch
    directories of the supervisor and of its command removed."""
    from ehsvctl import _scratch

    if where == "gcc" and shutil.which("gcc") is None:
        pytest.skip("no gcc")
    # an empty compiled-library cache: the JIT build must run gcc in this command
    monkeypatch.setenv("EHSVCTL_CACHE_DIR", str(tmp_path_factory.mktemp("jit")))
    monkeypatch.delenv("EHSVCTL_NO_SUPERVISE", raising=False)
    (tmp_path / "long.toml").write_text(LONG_SCENARIO)
    proc = _start(["bench", "--out", "o", "--no-progress", *args], tmp_path)
    cmd = _in_command(proc, where)
    code, err, took = _interrupt(proc)
    assert code == 130, err
    assert err.strip().splitlines()[-1] == "ehsvctl: interrupted", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml"]
    left = [d for d in _scratch._base().iterdir() if _scratch._pid_of(d) in (proc.pid, cmd)]
    assert not left
    # (the 2 s bound is measured by benchmarks/robustness.py, not asserted here)
    print(f"{where}: stopped {took:.2f} s after SIGINT")


def test_parent_kills_a_command_that_ignores_its_budget(tmp_path):
    """A native call with no signal check (here: SIGINT and SIGALRM ignored)
    past --max-time plus the grace: the parent kills it, one line, exit 2."""
    code = textwrap.dedent(
        """
        import os, signal, sys, time
        from ehsvctl.cli import _supervise
        _supervise.GRACE = (0.0, 0.3)
        # ignored by the command from its set-up on, whatever the load: the
        # supervisor holds every stop signal blocked from before the fork until
        # the child's handlers are set, so none can land before this
        child = _supervise._child
        def deaf_child(parent, limit):
            child(parent, limit)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGALRM, signal.SIG_IGN)
        _supervise._child = deaf_child
        def stuck(argv):
            time.sleep(60)
            return 0
        sys.exit(_supervise.supervised(["bench", "--max-time", "0.2"], stuck))
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=90)
    assert r.returncode == 2, r.stderr  # the 60 s sleep would have returned 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "past its --max-time budget" in lines[0], r.stderr


@pytest.mark.parametrize("code", [0, 3])
def test_the_supervised_command_ends_with_python_s_clean_up(tmp_path, code):
    """The command's child leaves with ``os._exit`` (no module teardown), but
    only after what ``Py_Finalize`` would do first: a non-daemon thread is
    joined (its file written), atexit handlers run, buffered stdout is
    flushed; the exit code is the command's."""
    prog = textwrap.dedent(
        f"""
        import atexit, pathlib, sys, threading, time
        from ehsvctl.cli import _supervise
        out = pathlib.Path({str(tmp_path)!r})
        def command(argv):
            def late():
                time.sleep(0.3)
                (out / "thread").write_text("joined")
            threading.Thread(target=late).start()
            atexit.register(lambda: (out / "atexit").write_text("ran"))
            sys.stdout.write("buffered, no newline")
            return {code}
        sys.exit(_supervise.supervised([], command))
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "EHSVCTL_NO_SUPERVISE"}
    r = subprocess.run(
        [sys.executable, "-c", prog], capture_output=True, text=True, timeout=60, env=env
    )
    assert r.returncode == code, r.stderr
    assert r.stdout == "buffered, no newline"
    assert (tmp_path / "thread").read_text() == "joined"
    assert (tmp_path / "atexit").read_text() == "ran"


def test_the_supervisor_leaves_the_same_way(tmp_path):
    """``main()`` (the console script): once the command's child is reaped,
    the parent leaves with its atexit handlers run and stdout flushed, but
    without module teardown (a module global's ``__del__`` never runs); the
    exit code is the command's."""
    prog = textwrap.dedent(
        f"""
        import atexit, pathlib, sys
        from ehsvctl.cli import main
        out = pathlib.Path({str(tmp_path)!r})
        class Teardown:
            def __del__(self):
                (out / "teardown").write_text("ran")
        keep = Teardown()
        atexit.register(lambda: (out / "atexit").write_text(str(__import__("os").getpid())))
        sys.stdout.write("parent, buffered;")
        sys.argv = ["ehsvctl", "params", "--toml"]
        main()
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "EHSVCTL_NO_SUPERVISE"}
    proc = subprocess.Popen(
        [sys.executable, "-c", prog], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env,
    )  # fmt: skip
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert stdout.startswith("parent, buffered;") and "[eha]" in stdout, stdout
    # the child ran the inherited handler first; the parent's ran last
    assert (tmp_path / "atexit").read_text() == str(proc.pid)
    assert not (tmp_path / "teardown").exists()
    bad = prog.replace("main()", "sys.exit(main(sys.argv[1:]))")  # in-process: teardown
    r = subprocess.run([sys.executable, "-c", bad], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and (tmp_path / "teardown").read_text() == "ran", r.stderr


def test_a_reader_that_goes_away_is_not_a_failure(tmp_path):
    """``ehsvctl params --toml | head -0``: the reader closes stdout before the
    command writes.  Quiet exit 141 (what a shell reports for SIGPIPE), not the
    failure line 'ehsvctl: error: Broken pipe' with exit 2.  The reader is gone
    before the command starts (not a race with its imports)."""
    r, w = os.pipe()
    os.close(r)
    proc = subprocess.Popen(
        [sys.executable, "-m", "ehsvctl", "params", "--toml"],
        cwd=tmp_path, env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"),
        stdout=w, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    os.close(w)
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 141, err
    assert err == ""


def test_a_broken_pipe_elsewhere_is_still_one_failure_line(monkeypatch, capsys):
    """Only stdout's reader leaving is quiet: an EPIPE from anything else (a
    socket, a child's pipe) stays a failure, one line, exit 2."""
    from ehsvctl import cli

    def broken(*a, **k):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(ehsvctl.EHAParams, "to_toml", broken)
    assert cli.run(["params", "--toml"]) == 2
    assert capsys.readouterr().err.strip() == "ehsvctl: error: Broken pipe"
