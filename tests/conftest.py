"""Shared fixtures."""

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
