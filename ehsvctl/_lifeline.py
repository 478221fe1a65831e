"""A forked process that cannot outlive its parent or its deadline.

The CLI runs each command in a child of the ``ehsvctl`` process
(:mod:`ehsvctl.cli._supervise`), a study in worker processes forked from it.
If the parent is SIGKILLed, nothing would stop such a child: it would run
on, commit its outputs later and ignore ``--max-time``, which only the
parent enforced for native calls.  So a child calls:

* :func:`die_with_parent`: on Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``,
  the kernel kills it when its parent ends; elsewhere a daemon thread polls
  ``getppid()`` every 0.2 s and kills the process once it changes.  Either
  way, if the parent already died during the fork, it ends at once.
* :func:`hard_deadline`: a POSIX timer (``timer_create`` on
  ``CLOCK_MONOTONIC``) that sends SIGKILL to the process itself at the
  deadline, delivered by the kernel whatever the process is doing (a native
  call holding the GIL included); where there is no such timer, a daemon
  thread.  Not inherited by forked children.

A process killed so leaves its outputs uncommitted (they are written into a
temporary folder, committed at the end, :mod:`ehsvctl.io`); the next ehsvctl
process sweeps them (:func:`ehsvctl._scratch.sweep`).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent", "hard_deadline", "signal_point"]

_PR_SET_PDEATHSIG = 1
_CLOCK_MONOTONIC = 1
_SIGEV_SIGNAL = 0
_DONE: dict[str, int] = {}  # what is set up, per pid


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no dynamic loader
        return None


def die_with_parent(parent: int | None = None) -> None:
    """End this process (SIGKILL) when its parent ``parent`` (default: the
    current one) ends.  Once per process; a no-op in the process that started
    Python unless asked (``parent``) -- never call it in a user's own process."""
    pid = os.getpid()
    if _DONE.get("parent") == pid:
        return
    _DONE["parent"] = pid
    parent = os.getppid() if parent is None else parent
    libc = _libc() if sys.platform.startswith("linux") else None
    armed = False
    if libc is not None:
        with contextlib.suppress(AttributeError, OSError):
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    if os.getppid() != parent:  # the parent died before the prctl
        _kill_self()
    if not armed:

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.2)
            _kill_self()

        threading.Thread(target=watch, name="ehsvctl-lifeline", daemon=True).start()


class _SigEvent(ctypes.Structure):  # struct sigevent (64 bytes, Linux)
    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int),
                ("notify", ctypes.c_int), ("pad", ctypes.c_int * 12)]  # fmt: skip


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("interval_s", ctypes.c_long), ("interval_ns", ctypes.c_long),
                ("value_s", ctypes.c_long), ("value_ns", ctypes.c_long)]  # fmt: skip


def _posix_timer(seconds: float) -> bool:
    """A kernel timer sending SIGKILL in ``seconds``; False where there is none."""
    lib = _libc()
    if lib is None or not hasattr(lib, "timer_create"):  # glibc < 2.34: in librt
        lib = ctypes.CDLL("librt.so.1", use_errno=True)
    ev = _SigEvent(value=None, signo=int(signal.SIGKILL), notify=_SIGEV_SIGNAL)
    timer = ctypes.c_void_p()
    if lib.timer_create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
        return False
    whole = int(seconds)
    spec = _ITimerSpec(0, 0, whole, int((seconds - whole) * 1e9))
    return lib.timer_settime(timer, 0, ctypes.byref(spec), None) == 0


def hard_deadline(seconds: float) -> None:
    """SIGKILL this process ``seconds`` from now, whatever it is doing (see module doc)."""
    if not (seconds > 0) or not math.isfinite(seconds):
        return
    armed = False
    if sys.platform.startswith("linux"):
        with contextlib.suppress(AttributeError, OSError):
            armed = _posix_timer(seconds)
    if not armed:
        end = time.monotonic() + seconds

        def watch() -> None:
            while time.monotonic() < end:
                time.sleep(min(0.5, max(end - time.monotonic(), 0.0)))
            _kill_self()

        threading.Thread(target=watch, name="ehsvctl-deadline", daemon=True).start()


def signal_point(name: str) -> None:
    """Test hook: SIGINT to this process at the named point if ``EHSVCTL_SIGINT_AT``
    names it (Ctrl-C at a moment a test cannot hit by timing; ``docs/robustness.md``).
    Points: ``startup`` (:mod:`ehsvctl._startup`), ``import`` (``ehsvctl.cli``),
    ``command`` (the child, before parsing), ``supervise`` and ``reaped`` (the parent)."""
    if os.environ.get("EHSVCTL_SIGINT_AT") == name:
        signal.raise_signal(signal.SIGINT)
