"""The CLI's parent process: stops its command on Ctrl-C or past the budget.

Inside Python and SUNDIALS a command stops by itself (:mod:`ehsvctl.guard`),
but some native calls never look at signals: gcc run by CasADi's JIT (through
``system()``, which ignores SIGINT), a compiled Rosenbrock integrator.  So
``ehsvctl`` forks after start-up (~1 ms, the imports are shared) and the
command runs in the child, the parent waiting:

* SIGINT or SIGTERM to the parent: the child gets SIGINT (it also got the
  terminal's), 0.8 s to stop cleanly, then SIGKILL with whatever it started
  (gcc); the parent rolls back what
  the child was writing and removes its scratch directory
  (:func:`ehsvctl._scratch.sweep`), then exits 130 (143 for SIGTERM).
* Past ``--max-time`` plus a grace of 5 s + 5 % (the command's own budget
  fires first and exits 2 with its message): SIGKILL, clean-up, exit 2.

The child ends with ``os._exit`` once its outputs are committed, after
Python's own clean-up (threads joined, atexit handlers, stdout flushed):
the interpreter's module teardown would add ~0.3 s to every command.  The
parent, once the child is reaped, leaves the same way (:func:`leave`; its
teardown, with CasADi and NumPy loaded, is another ~0.05 s).

Where there is no ``fork`` (Windows) or ``EHSVCTL_NO_SUPERVISE`` is set, the
command runs in-process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import NoReturn

__all__ = ["supervised", "leave", "DEFAULT_MAX_TIME", "backstop"]

#: Default ``--max-time`` of a command [s].
DEFAULT_MAX_TIME = 600.0
_STOP_GRACE = 0.8  # s a stopping child gets before SIGKILL
#: (fraction, seconds) the parent waits past --max-time before killing
GRACE = (0.05, 5.0)
#: s after the parent's kill at which the child kills itself (no parent left to)
_CHILD_EXTRA = 2.0


class _Stop(BaseException):
    def __init__(self, signum: int) -> None:
        self.signum = signum


def _raise_stop(signum: int, frame: FrameType | None) -> NoReturn:
    raise _Stop(signum)


def backstop(argv: Sequence[str]) -> float:
    """Seconds after which the parent kills the command: ``--max-time`` + grace."""
    limit = DEFAULT_MAX_TIME
    for k, a in enumerate(argv):
        val = None
        if a == "--max-time" and k + 1 < len(argv):
            val = argv[k + 1]
        elif a.startswith("--max-time="):
            val = a.split("=", 1)[1]
        if val is not None:
            try:
                limit = float(val)
            except ValueError:
                pass  # click reports the bad value
    from ..guard import MAX_WALL_TIME

    if not (0 < limit <= MAX_WALL_TIME):
        return 0.0  # no backstop (math.inf: unlimited, or a value the command rejects)
    return limit * (1.0 + GRACE[0]) + GRACE[1]


def _reap(pid: int, grace: float) -> int | None:
    """Wait up to ``grace`` s for the child; its wait status, or None if still running."""
    end = time.monotonic() + grace
    while True:
        try:
            done, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # reaped already: the signal came as it ended
            return 0
        if done:
            return status
        if time.monotonic() >= end:
            return None
        time.sleep(0.01)


def _descendants(pid: int) -> list[int]:
    """Processes below ``pid`` (Linux /proc; empty elsewhere)."""
    children: dict[int, list[int]] = {}
    with contextlib.suppress(OSError):
        for d in os.listdir("/proc"):
            if d.isdigit():
                with contextlib.suppress(OSError, ValueError, IndexError):
                    with open(f"/proc/{d}/stat") as fh:
                        ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
                    children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _clean(pid: int) -> None:
    from .. import _scratch

    for note in _scratch.sweep(pid):
        print(f"ehsvctl: {note}", file=sys.stderr)


def leave(code: int) -> NoReturn:
    """End the process (the forked command, or its parent once the command
    is reaped): Python's clean-up, then ``os._exit``.

    By now the command's outputs are committed and closed.  What the
    interpreter's own teardown would add is freeing every module, ~0.3 s
    with SciPy, pandas and matplotlib loaded, for nothing.  First, as
    ``Py_Finalize`` does: join the threads (``threading._shutdown``; not when
    interrupted, a thread may be the one stuck), run the atexit handlers,
    flush stdout and stderr.
    """
    import atexit
    import threading

    shutdown = getattr(threading, "_shutdown", None)
    if code != 130 and shutdown is not None:
        shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def _child(parent: int, limit: float) -> None:
    """Set up the forked command: its own signal handlers, tied to its parent
    (:mod:`ehsvctl._lifeline`), and its own deadline after the parent's kill."""
    from .._lifeline import die_with_parent, hard_deadline

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    die_with_parent(parent)
    if limit:
        hard_deadline(limit + _CHILD_EXTRA)


def supervised(argv: list[str], run: Callable[[list[str]], int]) -> int:
    """Run ``run(argv)`` in a child process; returns the exit code (see module doc)."""
    from .._lifeline import signal_point

    if not hasattr(os, "fork") or os.environ.get("EHSVCTL_NO_SUPERVISE"):
        signal.signal(signal.SIGINT, signal.default_int_handler)  # past start-up
        return run(argv)
    limit = backstop(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    stops = (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)
    # no signal between the fork and the handlers: each side sets its own first
    signal.pthread_sigmask(signal.SIG_BLOCK, stops)
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the command
        _child(parent, limit)
        try:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)  # a pending Ctrl-C lands here
        except KeyboardInterrupt:
            print("ehsvctl: interrupted", file=sys.stderr)
            leave(130)
        leave(run(argv))
    for s in stops:
        signal.signal(s, _raise_stop)
    status = None
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)  # a pending Ctrl-C: _Stop here
        if limit:
            signal.setitimer(signal.ITIMER_REAL, limit)
        signal_point("supervise")
        _, status = os.waitpid(pid, 0)
        signal_point("reaped")  # the Ctrl-C that lands as the child ends
    except _Stop as stop:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        for s in stops:
            signal.signal(s, signal.SIG_IGN)
        if status is None:
            return _stopped(pid, stop.signum, limit)
        # the child had ended (and said why, a Ctrl-C reaching it too): its code
    finally:
        # the command is over: the parent only reports and leaves
        for s in stops:
            signal.signal(s, signal.SIG_IGN)
    signal.setitimer(signal.ITIMER_REAL, 0.0)
    if os.WIFEXITED(status):
        return os.WEXITSTATUS(status)
    sig = os.WTERMSIG(status)
    _clean(pid)
    print(f"ehsvctl: error: the command was killed by signal {sig}", file=sys.stderr)
    return 2


def _stopped(pid: int, signum: int, limit: float) -> int:
    """Stop the child after Ctrl-C, SIGTERM or the backstop; the exit code."""
    if signum != signal.SIGALRM:
        time.sleep(0.05)  # a terminal's Ctrl-C reached the child as well
    status = _reap(pid, 0.0)
    if status is not None and os.WIFEXITED(status):
        # it ended by itself (finished, or stopped on the terminal's Ctrl-C with its line)
        return os.WEXITSTATUS(status)
    if status is None:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGINT)
    killed = _reap(pid, _STOP_GRACE) is None
    if killed:
        for p in [pid, *_descendants(pid)]:  # gcc under system() ignores SIGINT
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
    _clean(pid)
    if signum == signal.SIGALRM:
        print(
            f"ehsvctl: error: the command ran {limit:.3g} s, past its --max-time budget "
            "and the grace, without stopping at its own deadline, and was killed",
            file=sys.stderr,
        )
        return 2
    if killed:
        print("ehsvctl: interrupted", file=sys.stderr)
    return 130 if signum == signal.SIGINT else 143
