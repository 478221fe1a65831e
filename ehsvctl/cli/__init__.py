"""Command-line interface: a thin layer over the public API.

Error policy (README "Command line"; walked for every command by
``tests/test_cli_errors.py``): a failure is ONE line on stderr,
``ehsvctl: error: ...`` (``ehsvctl: simulation failed: ...`` for a solver
failure or an exceeded budget), and exit code 2: bad input (ValueError, a
usage error), a file-system error (permission, not a directory, missing
parent), a solver failure, a budget past ``--max-time``, a parser recursion
or memory error, an invalid result without ``--allow-invalid``.  Ctrl-C
(SIGINT) ends any command within 2 s with exit code 130 and nothing written.
Anything else is a bug: one line ``ehsvctl: internal error: ...``, exit 2
(``EHSVCTL_TRACEBACK=1`` shows the traceback).  A reader of stdout that goes
away (``ehsvctl tune | head``) is not a failure: the command stops quietly
with 141, what a shell reports for a tool ended by SIGPIPE.

Run as ``ehsvctl`` (or ``python -m ehsvctl``) a command runs in a child
process its parent stops on Ctrl-C or past the budget, even inside gcc or a
compiled solver (:mod:`._supervise`); ``main(argv)`` from Python runs in-process.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

import click

from .._lifeline import signal_point
from ._common import main_group, warnings_as_notes

signal_point("import")  # a Ctrl-C during start-up imports (tests)

#: command modules, each registering one command on import (add yours here)
COMMAND_MODULES = (
    "bench_cmd",
    "export_cmd",
    "fit_cmd",
    "map_cmd",
    "monitor_cmd",
    "optimize_cmd",
    "params_cmd",
    "report_cmd",
    "scenario_cmd",
    "study_cmd",
    "tune_cmd",
)

#: exit codes
EXIT_OK, EXIT_FAIL, EXIT_INTERRUPT, EXIT_PIPE = 0, 2, 130, 141


def _register() -> None:
    import importlib

    for m in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{m}")


def _one_line(text: object) -> str:
    from ._common import clip_line

    return clip_line(str(text))


def failure_line(exc: BaseException) -> tuple[int, str]:
    """(exit code, stderr line) for an exception escaping a command."""
    from ..errors import SimulationError
    from ..io import OutputExists

    if isinstance(exc, KeyboardInterrupt) or (
        isinstance(exc, click.exceptions.Abort) and isinstance(exc.__context__, KeyboardInterrupt)
    ):
        return EXIT_INTERRUPT, "ehsvctl: interrupted"
    if isinstance(exc, click.ClickException):
        return EXIT_FAIL, f"ehsvctl: error: {_one_line(exc.format_message())}"
    if isinstance(exc, SimulationError):
        return EXIT_FAIL, f"ehsvctl: simulation failed: {_one_line(exc)}"
    if isinstance(exc, OutputExists):  # the API says force=True; here it is --force
        return EXIT_FAIL, f"ehsvctl: error: {_one_line(exc.cli_message())}"
    if isinstance(exc, ValueError):
        return EXIT_FAIL, f"ehsvctl: error: {_one_line(exc)}"
    if isinstance(exc, OSError):
        what = exc.strerror or type(exc).__name__
        where = exc.filename if exc.filename is not None else ""
        return EXIT_FAIL, _one_line(f"ehsvctl: error: {what}: {where}".rstrip(": "))
    if isinstance(exc, RecursionError):
        return EXIT_FAIL, "ehsvctl: error: input nested too deeply (RecursionError)"
    if isinstance(exc, MemoryError):
        return EXIT_FAIL, "ehsvctl: error: out of memory (the run asked for more than is free)"
    return EXIT_FAIL, _one_line(
        f"ehsvctl: internal error: {type(exc).__name__}: {exc} "
        "(EHSVCTL_TRACEBACK=1 shows the traceback)"
    )


def _stdout_gone() -> bool:
    """True if stdout is a pipe whose reader has closed it (POLLERR on our end)."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _quiet_exit() -> int:
    # later writes and the interpreter's final flush go nowhere instead of raising
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_PIPE


def run(argv: Sequence[str] | None = None) -> int:
    """Run one command in this process; returns the exit code (see the module doc)."""
    try:
        from . import _common

        _register()  # the command modules' imports: a Ctrl-C here is one line too
        args = list(sys.argv[1:] if argv is None else argv)
        _common.INVOCATION[:] = ["ehsvctl", *args]
        signal_point("command")
        # not main_group.main(): it prints a blank line on Ctrl-C before raising Abort
        with warnings_as_notes(), main_group.make_context("ehsvctl", args) as ctx:
            main_group.invoke(ctx)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code or 0)
    except SystemExit:
        raise
    except BaseException as exc:  # the policy: one line per failure
        if isinstance(exc, BrokenPipeError) and _stdout_gone():
            return _quiet_exit()
        code, line = failure_line(exc)
        if os.environ.get("EHSVCTL_TRACEBACK") and code != EXIT_INTERRUPT:
            import traceback

            traceback.print_exc()
        click.echo(line, err=True)
        return code
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return _quiet_exit()
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> NoReturn:
    """Console-script entry point (``ehsvctl``, ``python -m ehsvctl``).

    Without ``argv`` the command runs supervised in a child process, and the
    process ends with :func:`~._supervise.leave` (no module teardown); with
    ``argv`` (tests, scripts) in this process, raising SystemExit.  Exits
    with the command's code.
    """
    if argv is None:
        from ._supervise import leave, supervised

        leave(supervised(sys.argv[1:], run))
    sys.exit(run(argv))
