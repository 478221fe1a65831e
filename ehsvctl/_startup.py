"""Ctrl-C during the CLI's start-up: one line and exit 130, not a traceback.

Importing ehsvctl (CasADi, NumPy, click...) takes 1-2 s under load, before
any of the CLI's code runs; Python's default handler would print a
``KeyboardInterrupt`` traceback from whatever import it hit.  Imported first
by ``ehsvctl/__init__.py``: when the process is the ``ehsvctl`` command
(``sys.orig_argv`` is ``python -m ehsvctl ...`` or the console script), SIGINT
prints ``ehsvctl: interrupted`` and exits 130 -- nothing is written yet.  The
CLI replaces the handler once start-up is over (:mod:`ehsvctl.cli._supervise`).
A program that imports ehsvctl keeps its own handler.
"""

from __future__ import annotations

import os
import signal
import sys

__all__: list[str] = []


def _is_cli() -> bool:
    argv = list(getattr(sys, "orig_argv", ()))
    return argv[1:3] == ["-m", "ehsvctl"] or os.path.basename(sys.argv[0] if sys.argv else "") in (
        "ehsvctl",
        "ehsvctl.exe",
    )


def _interrupted(signum, frame):  # pragma: no cover - exits
    try:
        os.write(2, b"ehsvctl: interrupted\n")
    finally:
        os._exit(130)


if _is_cli() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _interrupted)
    if os.environ.get("EHSVCTL_SIGINT_AT") == "startup":  # test hook (ehsvctl._lifeline)
        signal.raise_signal(signal.SIGINT)  # before CasADi, NumPy... are imported
