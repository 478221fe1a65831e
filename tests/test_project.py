"""Project habits: one version, a Keep a Changelog file that agrees with it, and the
pre-commit hooks pinned like the test extra."""

import importlib.metadata
import re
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
