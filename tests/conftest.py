"""Shared fixtures."""

import os

import pytest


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
    if os.environ.get("MUTANT_UNDER_TEST", "") not in ("", "stats", "fail"):
        from ehsvctl.eha import clear_cache
        from ehsvctl.linear import _model

        clear_cache()
        _model._CACHE.clear()
    yield
