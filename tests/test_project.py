"""Project habits: one version, a Keep a Changelog file that agrees with it, and the
pre-commit hooks pinned like the test extra."""

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import ehsvctl

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
CHANGELOG = (ROOT / "CHANGELOG.md").read_text()
SECTIONS = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
RELEASE = re.compile(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$")


def test_version_has_one_source():
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    attr = PYPROJECT["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "ehsvctl._version.__version__"  # read without importing the package
    assert importlib.metadata.version("ehsvctl") == ehsvctl.__version__, (
        "installed metadata is stale: re-run pip install -e '.[test]'"
    )
    assert re.fullmatch(r"\d+\.\d+\.\d+(\.dev\d+)?", ehsvctl.__version__)


def _headings():
    return [line for line in CHANGELOG.splitlines() if line.startswith("## ")]


def test_changelog_is_keep_a_changelog():
    lines = CHANGELOG.splitlines()
    assert lines[0] == "# Changelog"
    heads = _headings()
    assert heads[0] == "## [Unreleased]", heads[:1]
    releases = [RELEASE.match(h) for h in heads[1:]]
    assert all(releases), [h for h, m in zip(heads[1:], releases, strict=True) if not m]
    versions = [tuple(int(x) for x in m.group(1).split(".")) for m in releases]
    dates = [m.group(2) for m in releases]
    assert versions == sorted(versions, reverse=True) and len(set(versions)) == len(versions)
    assert dates == sorted(dates, reverse=True)
    subs = {line[4:] for line in lines if line.startswith("### ")}
    assert subs <= SECTIONS, subs - SECTIONS
    # every section holds at least one entry
    for block in re.split(r"^### .*$", CHANGELOG, flags=re.M)[1:]:
        body = block.split("\n## ")[0]
        assert re.search(r"^- \S", body, flags=re.M), body[:200]


def test_changelog_latest_release_is_the_version():
    """The package is at the newest release, or ahead of it with a .dev version."""
    latest = tuple(int(x) for x in RELEASE.match(_headings()[1]).group(1).split("."))
    base, dev, _ = ehsvctl.__version__.partition(".dev")
    current = tuple(int(x) for x in base.split("."))
    assert current > latest if dev else current == latest, (ehsvctl.__version__, latest)


def test_pre_commit_runs_the_pinned_ruff_and_mypy():
    cfg = (ROOT / ".pre-commit-config.yaml").read_text()
    pins = {
        re.match(r"[A-Za-z0-9_.-]+", d).group(0): d
        for d in PYPROJECT["project"]["optional-dependencies"]["test"]
    }
    hooked = set(re.findall(r'"(ruff==[^"]+)"', cfg))
    assert hooked == {pins["ruff"]}, (hooked, pins["ruff"])
    for hook in ("ruff check", "ruff format", "python -m mypy"):
        assert f"entry: {hook}" in cfg, hook


def test_ci_runs_the_readme_command_and_a_run_without_tests_fails():
    """.ci/run is the README's install-and-test line under ``set -e``, with nothing
    after it that could hide pytest's exit code; and pytest, with this project's
    options (pytest-xdist workers), exits 5 when it collects no test, so an empty
    or mis-configured run fails CI instead of passing silently."""
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    line = next(s for s in readme.splitlines() if s.endswith("-m pytest -q"))
    assert line in ci.splitlines(), line
    assert "set -euo pipefail" in ci.splitlines()
    after = ci.split(line, 1)[1]
    assert after.strip() == "", after  # pytest's code is the script's code
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-c",
         str(ROOT / "pyproject.toml"), "--rootdir", str(ROOT), "-k", "no_test_has_this_name",
         str(ROOT / "tests" / "test_project.py")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    # (4, a usage error, if pytest-xdist were missing: -n comes from addopts)
    assert r.returncode == 5, r.stdout + r.stderr
