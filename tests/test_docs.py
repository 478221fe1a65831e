"""The documentation: the site builds without warnings and runs its tutorials (docs/conf.py),
and every docstring Examples section is a doctest that pytest runs (--doctest-modules)."""

import inspect
import re
import shutil
import subprocess
import sys
from pathlib import Path

import ehsvctl

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _sphinx(src, out):
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    cmd += ["-d", str(out / "doctrees"), str(src), str(out / "html")]
    return subprocess.run(cmd, capture_output=True, text=True)


def test_site_builds_without_warnings_and_runs_the_tutorials(tmp_path):
    r = _sphinx(DOCS, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    html = tmp_path / "html"
    for page in ("index", "tutorial_tuning", "cli", "api/index", "api/generated/ehsvctl.EHA"):
        assert (html / f"{page}.html").is_file(), page
    assert "ehsvctl bench" in (html / "cli.html").read_text()
    # the tutorials' examples ran and passed
    report = (tmp_path / "doctest" / "output.txt").read_text()
    m = re.search(r"(\d+) tests\n\s+0 failures in tests", report)
    assert m and int(m.group(1)) >= 10, report


def test_site_build_fails_on_a_stale_example_and_an_undocumented_name(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(DOCS / "conf.py", src / "conf.py")
    shutil.copytree(DOCS / "_ext", src / "_ext")
    (src / "index.md").write_text("# t\n\n```{doctest}\n>>> 1 + 1\n3\n```\n")
    r = _sphinx(src, tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode != 0, out
    assert "a docs example is stale" in out and "Expected:\n    3" in out, out
    assert "ehsvctl.EHA is exported in ehsvctl.__all__ but not documented" in out, out


def _public_docstrings():
    """(qualified name, docstring) of every ehsvctl export and its public members."""
    for name in ehsvctl.__all__:
        obj = getattr(ehsvctl, name)
        if not (inspect.isclass(obj) or callable(obj)):
            continue
        yield f"ehsvctl.{name}", inspect.getdoc(obj) or ""
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_") or not (callable(member) or isinstance(member, property)):
                    continue
                yield f"ehsvctl.{name}.{attr}", inspect.getdoc(member) or ""


def _examples(doc):
    m = re.search(r"^Examples\n-{8}\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", doc, flags=re.M | re.S)
    return m.group(1) if m else None


def test_every_examples_section_is_a_doctest_or_skipped_with_a_reason():
    n = 0
    for name, doc in _public_docstrings():
        ex = _examples(doc)
        if ex is None:
            continue
        n += 1
        assert ">>>" in ex, f"{name}: Examples section has no >>> lines, so nothing runs"
        if "+SKIP" in ex:
            assert "skipped:" in ex.lower(), (
                f"{name}: a +SKIP example needs its reason in the section "
                "(e.g. '>>> # skipped: needs a C compiler')"
            )
    assert n >= 5  # the collector sees the package's examples


def test_examples_parser_sees_sections():
    doc = "Summary.\n\nExamples\n--------\n>>> 1\n1\n\nNotes\n-----\nx\n"
    assert _examples(doc).strip() == ">>> 1\n1"
    assert _examples("Summary only.") is None
