"""The tree stays lint-clean and formatted (rules in pyproject.toml [tool.ruff])."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _ruff(*args):
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args], cwd=ROOT, capture_output=True, text=True
    )


def test_ruff_check_is_clean():
    r = _ruff("check", "--no-cache", "--output-format", "concise", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_ruff_format_is_clean():
    r = _ruff("format", "--no-cache", "--check", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_lint_test_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nx = [1,2]\n")
    r = _ruff("check", "--no-cache", "--isolated", "--select", "F401", str(bad))
    assert r.returncode == 1 and "F401" in r.stdout
    r = _ruff("format", "--no-cache", "--isolated", "--check", str(bad))
    assert r.returncode == 1
