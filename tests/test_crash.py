"""Crash injection: a writer killed at any step, or failing in the middle of a
write, leaves the old file whole (or the new one whole), never a mixture."""

import shutil
import signal
import sys

import pytest
from _crash import killed_at_step, killed_mid_write, snapshot

from ehsvctl.io import write_text

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and rlimits")

OLD = "# the user's own file\nmass = 1.0\n"
#: 200 kB: larger than any stdio buffer, so the kernel sees several writes
NEW = "x = 1\n" * 34000
WRITE_TEXT = """
from ehsvctl.io import write_text
# -- write --
write_text("f.toml", "x = 1\\n" * 34000, force=True)
print("done")
"""


def _fresh(tmp_path, name="f.toml"):
    (tmp_path / name).write_text(OLD)
    return tmp_path / name


def _non_hidden(tmp_path):
    return sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("."))


def test_write_text_killed_at_every_step_keeps_old_or_new(tmp_path):
    """SIGKILL before each file-system step of write_text: the target is always
    the old text or the whole new text; the last run completes."""
    write_text(_fresh(tmp_path), NEW, force=True)  # the same call, in this process
    assert (tmp_path / "f.toml").read_text() == NEW
    seen = []
    for k in range(1, 20):
        f = _fresh(tmp_path)
        out = killed_at_step(WRITE_TEXT, k, tmp_path)
        body = f.read_text()
        assert body in (OLD, NEW), (k, len(body))
        assert _non_hidden(tmp_path) == ["f.toml"]
        if out.returncode == 0:
            assert "done" in out.stdout and body == NEW
            break
        assert out.returncode == -signal.SIGKILL, out.stderr
        assert body == OLD  # killed before the commit: nothing of the new text
        seen.append(k)
    else:
        pytest.fail("write_text never completed")
    assert seen  # at least one step was interrupted


def test_write_text_stages_a_hidden_temporary_beside_the_target(tmp_path):
    """Killed just before its commit (the last step), write_text has put the whole
    new text in a hidden ``.f.toml.*`` file in the target's own directory (so the
    final rename stays on one file system), not in the working directory."""
    sub = tmp_path / "sub"
    sub.mkdir()
    write_text(sub / "f.toml", OLD)  # the same writer, in this process
    with pytest.raises(ValueError) as exc:
        write_text(sub, OLD)
    assert str(exc.value) == f"{sub} is a directory; give a file path"
    code = WRITE_TEXT.replace('"f.toml"', '"sub/f.toml"')
    last = None
    for k in range(1, 20):
        out = killed_at_step(code, k, tmp_path)
        if out.returncode == 0:
            break
        last = snapshot(tmp_path)
        for p in list(sub.iterdir()):
            if p.name != "f.toml":
                p.unlink()
        (sub / "f.toml").write_text(OLD)
    assert last is not None
    staged = {k: v for k, v in last.items() if k != "sub/f.toml"}
    assert len(staged) == 1, sorted(last)
    ((name, body),) = staged.items()
    assert name.startswith("sub/.f.toml.") and body == NEW.encode()
    assert last["sub/f.toml"] == OLD.encode()


@pytest.mark.parametrize("ignore", [False, True], ids=["killed", "disk-full"])
def test_write_text_crashing_mid_write_keeps_the_old_file(tmp_path, ignore):
    """The kernel stops the writer inside a write (SIGXFSZ at a 64 kB file-size
    limit), or the write fails as on a full disk (EFBIG): the old file is intact;
    a failure the writer sees raises and leaves no temporary file behind."""
    f = _fresh(tmp_path)
    with pytest.raises(ValueError, match="exists; use force"):
        write_text(f, NEW)  # in this process: the refusal comes before any write
    out = killed_mid_write(WRITE_TEXT, 64 * 1024, tmp_path, ignore=ignore)
    assert f.read_text() == OLD
    if ignore:
        assert out.returncode == 1 and "File too large" in out.stderr, out.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["f.toml"]
    else:
        assert out.returncode == -signal.SIGXFSZ, out.stderr
        assert "done" not in out.stdout


def test_to_toml_crashing_mid_write_keeps_the_old_file(tmp_path):
    """Parameter files go through the same atomic writer (256 B limit, ~450 B of TOML)."""
    f = _fresh(tmp_path, "eha.toml")
    code = """
    from ehsvctl import EHAParams
    p = EHAParams(mass=50.0)
    # -- write --
    p.to_toml("eha.toml", force=True)
    """
    out = killed_mid_write(code, 256, tmp_path, ignore=True)
    assert out.returncode == 1 and "File too large" in out.stderr, out.stderr
    assert f.read_text() == OLD
    assert snapshot(tmp_path) == {"eha.toml": OLD.encode()}


SET = ("a.csv", "fig.png", "run.json")
WRITE_SET = """
from ehsvctl.io import output_dir
# -- write --
with output_dir("out", ["a.csv", "fig.png", "run.json"], force=True) as tmp:
    for n in ("a.csv", "fig.png", "run.json"):
        (tmp / n).write_text("new " + n * 3000)
print("done")
"""


def _old_set(out):
    out.mkdir(exist_ok=True)
    for n in SET:
        (out / n).write_text("old " + n)
    (out / "notes.txt").write_text("the user's own file")


def _set_state(out):
    body = {n: (out / n).read_text() if (out / n).exists() else None for n in SET}
    if all(v == "old " + n for n, v in body.items()):
        return "old"
    if all(v == "new " + n * 3000 for n, v in body.items()):
        return "new"
    return body


def test_output_set_killed_at_every_step_is_old_or_new_after_recovery(tmp_path):
    """SIGKILL before each file-system step of an output-set commit (three files;
    between any two renames too): once the next run has recovered OUT
    (``io.recover``, which ``reserve``/``output_dir`` call first), the set is the
    whole old one or the whole new one, the user's other file is untouched and
    nothing of the killed run is left beside OUT."""
    from ehsvctl.io import output_dir, recover

    out = tmp_path / "out"
    _old_set(out)
    with output_dir(out, SET, force=True) as tmp:  # the same commit, in this process
        for n in SET:
            (tmp / n).write_text("new " + n * 3000)
    assert _set_state(out) == "new"
    states = []
    for k in range(1, 80):
        for p in tmp_path.iterdir():
            if p.name != "out":
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        _old_set(out)
        res = killed_at_step(WRITE_SET, k, tmp_path)
        recover(out)
        state = _set_state(out)
        assert state in ("old", "new"), (k, state)
        assert (out / "notes.txt").read_text() == "the user's own file"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out"], (k, list(tmp_path.iterdir()))
        states.append(state)
        if res.returncode == 0:
            assert state == "new" and "done" in res.stdout
            break
        assert res.returncode == -signal.SIGKILL, res.stderr
    else:
        pytest.fail("the output set was never committed")
    assert "old" in states and states[-1] == "new"


def test_output_set_crashing_mid_write_keeps_the_old_set(tmp_path):
    """The writer is stopped inside a write of the staged files (SIGXFSZ at a
    16 kB limit; each new file is ~25 kB): the old set is intact."""
    from ehsvctl.io import output_dir

    out = tmp_path / "out"
    _old_set(out)
    with pytest.raises(RuntimeError, match="boom"):  # in this process: a failure
        with output_dir(out, SET, force=True) as tmp:
            (tmp / "a.csv").write_text("half")
            raise RuntimeError("boom")
    assert _set_state(out) == "old"
    res = killed_mid_write(WRITE_SET, 16 * 1024, tmp_path)
    assert res.returncode == -signal.SIGXFSZ, res.stderr
    from ehsvctl.io import recover

    recover(out)
    assert _set_state(out) == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
