"""All-or-nothing output sets (ehsvctl.io) and the per-process scratch directory.

Kills are real signals in child processes (tests/_crash.py kills before every
file-system step); concurrent runs are two processes.
"""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import warnings

import pytest
from _crash import held, killed_at_step

from ehsvctl import _scratch
from ehsvctl.io import output_dir, recover, reserve

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and flock")

OLD = {"a.csv": "old a", "b.csv": "old b"}
NEW = {"a.csv": "new a", "b.csv": "new b"}


def _old_set(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for n, t in OLD.items():
        (out / n).write_text(t)
    (out / "mine.txt").write_text("the user's own file")  # not in the set: never touched
    return out


def _siblings(tmp_path):
    return sorted(p.name for p in tmp_path.iterdir() if p.name != "out")


def test_failure_keeps_the_old_set_and_force_replaces_it_whole(tmp_path):
    out = _old_set(tmp_path)
    # the API's voice (force=True); the CLI prints --force (tests/test_cli_errors.py)
    with pytest.raises(ValueError, match="would overwrite a.csv, b.csv; use force=True"):
        with output_dir(out, NEW):
            pass
    with pytest.raises(RuntimeError, match="boom"):
        with output_dir(out, NEW, force=True) as tmp:
            (tmp / "a.csv").write_text("new a")
            raise RuntimeError("boom")
    assert {n: (out / n).read_text() for n in OLD} == OLD
    with output_dir(out, NEW, force=True) as tmp:
        for n, t in NEW.items():
            (tmp / n).write_text(t)
    assert {n: (out / n).read_text() for n in NEW} == NEW
    assert (out / "mine.txt").read_text() == "the user's own file"
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "b.csv", "mine.txt"]  # no lock
    assert _siblings(tmp_path) == []  # no temporary folder left next to OUT


def test_a_directory_in_the_way_fails_before_any_work(tmp_path):
    out = _old_set(tmp_path)
    (out / "c.png").mkdir()
    with pytest.raises(ValueError, match="c.png is a directory in the way"):
        with reserve(out, ["a.csv", "c.png"], force=True):
            pytest.fail("the body must not run")
    assert {n: (out / n).read_text() for n in OLD} == OLD


def test_ctrl_c_during_the_commit_rolls_it_back(tmp_path, monkeypatch):
    """A SIGINT that arrives while the renames run (held back by the signal
    mask) undoes the commit: the old set stays, KeyboardInterrupt is raised."""
    out = _old_set(tmp_path)
    import ehsvctl.io as eio

    monkeypatch.setattr(eio.signal, "sigpending", lambda: {signal.SIGINT})
    with pytest.raises(KeyboardInterrupt):
        with output_dir(out, NEW, force=True) as tmp:
            for n, t in NEW.items():
                (tmp / n).write_text(t)
    assert {n: (out / n).read_text() for n in OLD} == OLD
    assert _siblings(tmp_path) == []


#: the package without its __init__ (casadi, numpy): ehsvctl.io alone starts in ~50 ms
_PKG = importlib.util.find_spec("ehsvctl").submodule_search_locations[0]
WRITE = f"""
import sys, types
pkg = types.ModuleType("ehsvctl")
pkg.__path__ = [{_PKG!r}]
sys.modules["ehsvctl"] = pkg
from ehsvctl.io import output_dir
# -- write --
with output_dir("out", ["a.csv", "b.csv"], force=True) as tmp:
    (tmp / "a.csv").write_text("new a")
    (tmp / "b.csv").write_text("new b")
print("done")
"""


def test_killed_at_every_step_the_next_run_finds_old_or_new(tmp_path):
    """SIGKILL before each file-system step of a whole write (lock, temporary
    folder, files, backup, renames): after the next run's recovery OUT holds the
    old set or the new set, never a mixture, and nothing is left beside it."""
    seen = 0
    for k in range(1, 40):
        for p in tmp_path.iterdir():
            if p.name != "out":
                subprocess.run(["rm", "-rf", str(p)], check=True)
        if (tmp_path / "out").exists():
            subprocess.run(["rm", "-rf", str(tmp_path / "out")], check=True)
        out = _old_set(tmp_path)
        r = killed_at_step(WRITE, k, tmp_path)
        notes = recover(out)
        files = {n: (out / n).read_text() for n in OLD if (out / n).exists()}
        assert files in (OLD, NEW), (k, files, notes)
        assert (out / "mine.txt").read_text() == "the user's own file"
        assert _siblings(tmp_path) == [], (k, _siblings(tmp_path))
        if r.returncode == 0:
            assert files == NEW and "done" in r.stdout
            break
        assert r.returncode == -signal.SIGKILL, r.stderr
        seen += 1
    else:
        pytest.fail("the write never completed")
    assert seen >= 8  # the commit has that many steps to be killed at


def test_a_concurrent_run_fails_fast_out_is_in_use(tmp_path):
    out = tmp_path / "out"
    with held(out, ["a.csv"], tmp_path) as a:
        b = subprocess.run(
            [sys.executable, "-m", "ehsvctl", "map", "--out", str(out), "--force"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert b.returncode == 2
        lines = b.stderr.strip().splitlines()
        assert len(lines) == 1 and f"is in use by another ehsvctl run (pid {a.pid})" in lines[0]
    assert a.returncode == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.csv"]  # b wrote nothing


def test_stale_folders_of_killed_runs_are_removed_and_reported(tmp_path):
    out = _old_set(tmp_path)
    tmp = tmp_path / ".out.ehsvctl-tmp-99999999-x"
    tmp.mkdir()
    (tmp / "a.csv").write_text("half")
    legacy = out / ".ehsvctl-abc"  # the folders of the previous writer, inside OUT
    legacy.mkdir()
    bak = tmp_path / ".out.ehsvctl-old-99999999-y"  # killed between two renames
    bak.mkdir()
    (bak / "MANIFEST.json").write_text(
        json.dumps(dict(names=["a.csv", "b.csv"], existed=["a.csv", "b.csv"]))
    )
    os.replace(out / "a.csv", bak / "a.csv")
    (out / "a.csv").write_text("new a")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        with reserve(out, ["a.csv", "b.csv"], force=True):
            pass
    text = " ".join(str(x.message) for x in w)
    assert "restored the previous outputs" in text and "left by a killed run" in text
    assert {n: (out / n).read_text() for n in OLD} == OLD
    assert _siblings(tmp_path) == [] and not legacy.exists()


JIT_KILLED = """
import os, signal, casadi as ca
from ehsvctl import _scratch
from ehsvctl.eha.integrators import jit_options
x = ca.SX.sym("x")
with _scratch.jit_workdir() as d:
    f = ca.Function("f", [x], [ca.sin(x) * x], jit_options())
print(d, flush=True)
assert float(f(1.0)) > 0
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_jit_temporaries_stay_out_of_cwd_and_a_killed_process_is_swept(
    tmp_path, tmp_path_factory, monkeypatch
):
    # a private temp base: any other ehsvctl process starting meanwhile (another
    # test worker, another user of the machine) would sweep the dead child's folder
    private = tmp_path_factory.mktemp("scratch-base")
    r = subprocess.run(
        [sys.executable, "-c", JIT_KILLED], cwd=tmp_path, capture_output=True, text=True,
        env=dict(os.environ, TMPDIR=str(private)),
    )  # fmt: skip
    assert r.returncode == -signal.SIGKILL, r.stderr
    d = r.stdout.strip()
    assert d.startswith(str(private)), d
    if not os.path.isdir(d):
        pytest.skip("no working C compiler (CasADi fell back)")
    assert list(tmp_path.iterdir()) == []  # nothing in the working directory
    assert any(n.endswith((".c", ".so")) for n in os.listdir(d))
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    _scratch.sweep()  # what the next ehsvctl process does on start
    assert not os.path.exists(d)


def test_scratch_dir_is_removed_at_exit(tmp_path):
    code = textwrap.dedent(
        """
        from ehsvctl import _scratch
        print(_scratch.scratch_dir())
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() and not os.path.exists(r.stdout.strip())


def test_a_nested_reserve_keeps_this_runs_temporary_folder(tmp_path):
    """Stale-folder clean-up skips folders of live processes: a writer that reserves
    OUT again mid-write (a study's store, a helper) keeps its own staging folder."""
    out = tmp_path / "out"
    with output_dir(out, ["a.csv"]) as tmp:
        (tmp / "a.csv").write_text("x")
        with reserve(out, ["b.csv"]):
            pass
        assert tmp.exists()
    assert (out / "a.csv").read_text() == "x"
