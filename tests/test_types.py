"""ehsvctl type-checks clean with mypy (config and strictness in pyproject.toml [tool.mypy])."""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _mypy(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "mypy", *args], cwd=cwd, capture_output=True, text=True
    )


def test_mypy_is_clean():
    r = _mypy()  # files and flags from pyproject.toml
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_test_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('def f(x: int) -> int:\n    return x\n\n\nf("1")\n')
    r = _mypy("--config-file", str(ROOT / "pyproject.toml"), "--no-incremental", str(bad))
    assert r.returncode == 1 and "arg-type" in r.stdout, r.stdout + r.stderr


def test_no_blanket_ignores():
    """Missing stubs are handled per module, with a reason; no global switch-offs."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    for key in ("ignore_missing_imports", "ignore_errors", "follow_imports"):
        assert key not in cfg, key
    for ov in cfg.get("overrides", []):
        mods = ov["module"] if isinstance(ov["module"], list) else [ov["module"]]
        assert all(m.split(".")[0] not in ("*", "ehsvctl") for m in mods), mods
        assert "ignore_errors" not in ov, ov
    assert (ROOT / "ehsvctl" / "py.typed").is_file()
