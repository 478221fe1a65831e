"""ehsvctl type-checks clean with mypy (config and strictness in pyproject.toml [tool.mypy])."""

import dataclasses
import inspect
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mypy(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "mypy", *args], cwd=cwd, capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def package_check():
    """mypy on the package (files and flags from pyproject.toml), run once: its
    incremental cache (ROOT/.mypy_cache) then holds the whole package and its
    dependencies, which the user-script check below starts from."""
    return _mypy()


def test_mypy_is_clean(package_check):
    r = package_check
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
        assert "ignore_errors" not in ov and "disable_error_code" not in ov, ov
        if ov.get("ignore_missing_imports"):  # third-party packages only, by name
            assert all(m.split(".")[0] not in ("*", "ehsvctl") for m in mods), mods
    assert (ROOT / "ehsvctl" / "py.typed").is_file()


def _unannotated(qual, f):
    try:
        sig = inspect.signature(f)
    except (TypeError, ValueError):
        return []
    out = [
        f"{qual}({p.name})"
        for p in sig.parameters.values()
        if p.name not in ("self", "cls") and p.annotation is inspect.Parameter.empty
    ]
    if sig.return_annotation is inspect.Signature.empty and f.__name__ != "__init__":
        out.append(f"{qual} -> return")
    return out


def test_public_api_is_fully_annotated():
    """Every name in ehsvctl.__all__ (lazy ones too), the valve-law base class and the
    plug-in classes, and their public methods, properties and constructors carry
    complete annotations (mypy then checks them)."""
    import ehsvctl
    from ehsvctl import plugins, valves

    objects = {name: getattr(ehsvctl, name) for name in ehsvctl.__all__}
    objects.update(ValveLaw=valves.ValveLaw, StudyPlugin=plugins.StudyPlugin)
    objects.update(RunStage=plugins.RunStage, register_plugin=plugins.register_plugin)
    missing = []
    for name, obj in objects.items():
        if inspect.isfunction(obj):
            missing += _unannotated(name, obj)
        elif inspect.isclass(obj):
            members = dict(vars(obj))
            if not dataclasses.is_dataclass(obj) and "__init__" in members:
                missing += _unannotated(f"{name}.__init__", members["__init__"])
            for attr, m in members.items():
                if attr.startswith("_"):
                    continue
                m = m.__func__ if isinstance(m, (staticmethod, classmethod)) else m
                m = m.fget if isinstance(m, property) else m
                if inspect.isfunction(m):
                    missing += _unannotated(f"{name}.{attr}", m)
    assert not missing, "annotate these public signatures: " + ", ".join(missing)


def test_cli_modules_are_checked_strictly():
    """The CLI entry points sit under disallow_untyped_defs (pyproject)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    strict = [ov for ov in cfg["overrides"] if ov.get("disallow_untyped_defs") is True]
    assert any("ehsvctl.cli.*" in ov["module"] for ov in strict)
    assert any("ehsvctl" in ov["module"] for ov in strict)


def test_lazy_names_are_typed_and_a_typo_fails_mypy(tmp_path, package_check):
    """The lazily loaded names are real to mypy (TYPE_CHECKING imports in the package
    root, the same list as its _LAZY table), and a misspelt public name is an error."""
    import ast

    import ehsvctl

    tree = ast.parse((ROOT / "ehsvctl" / "__init__.py").read_text())
    (guard,) = [
        n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"
    ]
    typed = {a.asname or a.name for n in guard.body if isinstance(n, ast.ImportFrom)
             for a in n.names}  # fmt: skip
    assert typed == set(ehsvctl._LAZY)
    script = tmp_path / "user.py"
    script.write_text(
        "import ehsvctl\n\n"
        "eha = ehsvctl.EHA('C5')\n"
        "op = ehsvctl.trim(eha, com=0.01)\n"
        "n: int = ehsvctl.loop_metrics\n"  # a function is no int: the name is typed
        "ehsvctl.linearise(eha, op)\n"  # British spelling: no such name
        "ehsvctl.valve('C5').p12(0.0, 0.0, 'x')\n"
    )
    # from a copy of the package check's cache (the package is not re-analysed; the
    # project's cache gets no entry for this script), or from scratch without one
    cache = ROOT / ".mypy_cache"
    if cache.is_dir():
        shutil.copytree(cache, tmp_path / "cache")
        flags = ("--cache-dir", str(tmp_path / "cache"))
    else:
        flags = ("--no-incremental",)
    r = _mypy("--config-file", str(ROOT / "pyproject.toml"), *flags, str(script))
    out = r.stdout
    assert r.returncode == 1, out + r.stderr
    assert 'Module has no attribute "linearise"' in out, out
    assert "user.py:5: error: Incompatible types in assignment" in out, out
    assert out.count("error:") == 2, out  # trim's call and p12's ArrayLike accept the rest
