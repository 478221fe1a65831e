"""Shared fixtures."""

import atexit
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# compiled libraries (ehsvctl.eha.jitcache) go to this session's own cache, also
# for the CLI processes the tests start: nothing in the user's ~/.cache.  The
# pytest-xdist workers inherit the controller's environment and share its cache
# (a library is compiled once per session; the cache is safe for concurrent
# processes, tests/test_jitcache.py); the controller removes it at exit.
if os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get("EHSVCTL_TEST_SESSION_CACHE"):
    _JIT_CACHE = os.environ["EHSVCTL_TEST_SESSION_CACHE"]
else:
    _JIT_CACHE = tempfile.mkdtemp(prefix="ehsvctl-test-cache-")
    os.environ["EHSVCTL_TEST_SESSION_CACHE"] = _JIT_CACHE
    atexit.register(shutil.rmtree, _JIT_CACHE, True)
os.environ["EHSVCTL_CACHE_DIR"] = _JIT_CACHE


def _under_a_mutant() -> bool:
    return os.environ.get("MUTANT_UNDER_TEST", "") not in ("", "stats", "fail")


_SHARED_SCOPES = ("module", "class", "package")
#: costly session fixtures of this file: their users share one worker
_COSTLY_SESSION = ("default_tune",)


def _group_by_shared_fixture(items):
    """pytest-xdist (``--dist loadgroup``, pyproject.toml): the tests of a file that
    use one of its module- or class-scoped fixtures (a tuned design, an export, a
    bench run) go to one worker, so that fixture is built once, not once per
    worker, and so do all users of a costly session fixture of this file; every
    other test is handed to whichever worker is free."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        group = None
        for name in info.names_closure:
            defs = info.name2fixturedefs.get(name, ())
            if name in _COSTLY_SESSION and defs and defs[-1].scope == "session":
                group = name
                break
            if group is None and any(d.scope in _SHARED_SCOPES for d in defs):
                group = item.nodeid.split("::", 1)[0]
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))


def pytest_collection_modifyitems(config, items):
    """Group the tests that share a costly fixture (above).  Under a mutation tool,
    also the cheapest tests first (their durations from mutmut's stats pass):
    mutmut stops a mutant's run at its first failure, so a kill comes sooner; the
    tests run are the same."""
    _group_by_shared_fixture(items)
    if not _under_a_mutant():
        return
    try:
        dur = json.loads(Path("mutmut-stats.json").read_text())["duration_by_test"]
    except (OSError, ValueError, KeyError):
        return
    items.sort(key=lambda item: dur.get(item.nodeid, 0.0))


@pytest.fixture()
def cli(capsys):
    """Run ``ehsvctl ARGS`` in-process: ``cli([...]) -> (exit code, stdout, stderr)``."""
    from ehsvctl.cli import main

    def run(args):
        with pytest.raises(SystemExit) as exc:
            main(args)
        cap = capsys.readouterr()
        return exc.value.code, cap.out, cap.err

    return run


@pytest.fixture(autouse=True, scope="session")
def _fresh_model_caches_for_a_mutant():
    """Under a mutation tool (mutmut forks each mutant's test run from a process that
    already ran the suite), start from empty model caches: a mutant of the model code
    must be rebuilt, not read back from an integrator or compiled model its parent built
    from the original code.  A no-op in ordinary runs."""
    if _under_a_mutant():
        from ehsvctl.eha import clear_cache
        from ehsvctl.linear import _model

        clear_cache()
        _model._CACHE.clear()
    yield


@pytest.fixture(scope="session")
def default_tune():
    """``tune_gain()`` with its defaults (compressible plant, P + pressure feedback,
    nonlinear verification): the package's default design, built once per session
    for every test that reads it (tests/test_oracles.py; a test file's own fixture
    of this name takes precedence in that file)."""
    from ehsvctl import tune_gain

    return tune_gain()
