"""Per-process scratch directory: JIT temporaries and the record of open output sets.

CasADi's ``shell`` JIT writes its generated C, objects and shared libraries
into the working directory (with a ``directory`` option it still writes an
integrator's C file there).  :func:`jit_workdir` makes the process's private
scratch directory the working directory while a JIT Function is built, so
nothing lands in the user's folder; CasADi removes its files when it unloads
them, and the directory itself is removed at exit.

A process killed before exit (SIGKILL, a crash) leaves its directory behind:
:func:`sweep` (run by the next ehsvctl process that needs a scratch directory,
and by the CLI's parent when it kills its child) removes the directories of
dead processes and rolls back any output set they were committing, whose
paths they recorded here, with the recovery :mod:`ehsvctl.io` registers
(:func:`on_dead_outputs`; this module imports nothing of ehsvctl).  Without
one (a process that never imported ``ehsvctl.io``) such a directory is left
for the next process that has it.

Layout: ``<tempdir>/ehsvctl-<uid>/p<pid>-<token>/`` (mode 0700), with
``outputs`` listing one OUT path per line (``made <path>`` if the process
created it, ``kept <path>`` otherwise).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import secrets
import shutil
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["scratch_dir", "jit_workdir", "note_output", "sweep", "alive", "on_dead_outputs"]

_DIR: dict[int, Path] = {}  # pid -> directory (a forked child makes its own)
_CHDIR = threading.Lock()
#: recover(out) -> notes, for the output sets of dead processes (io's)
_RECOVER: list[Callable[[str], list[str]]] = []


def on_dead_outputs(recover: Callable[[str], list[str]]) -> None:
    """Register how an output set a dead process was committing is recovered
    (:func:`ehsvctl.io.recover`, registered when :mod:`ehsvctl.io` is imported)."""
    _RECOVER[:] = [recover]


def _base() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    base = Path(tempfile.gettempdir()) / f"ehsvctl-{uid}"
    base.mkdir(mode=0o700, exist_ok=True)
    return base


def alive(pid: int) -> bool:
    """True unless process ``pid`` is known to be gone (reused PIDs count as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _pid_of(path: Path) -> int | None:
    name = path.name
    if not name.startswith("p") or "-" not in name:
        return None
    try:
        return int(name[1:].split("-", 1)[0])
    except ValueError:
        return None


def sweep(pid: int | None = None) -> list[str]:
    """Clean up after dead processes (or only ``pid``, once it has exited).

    Their open output sets are recovered (:func:`on_dead_outputs`), then
    their scratch directories removed.  Returns one note per action.
    """
    notes: list[str] = []
    try:
        entries = list(_base().iterdir())
    except OSError:
        return notes
    for d in entries:
        p = _pid_of(d)
        if p is None or p == os.getpid() or (pid is not None and p != pid) or alive(p):
            continue
        with contextlib.suppress(OSError):
            lines = (d / "outputs").read_text().splitlines()
            if lines and not _RECOVER:
                continue  # its output sets need io's recovery: left for a process with it
            for line in lines:
                made, _, out = line.partition(" ")
                if out:
                    notes += _RECOVER[0](out)
                    if made == "made":  # it created OUT: leave no empty folder
                        with contextlib.suppress(OSError):
                            Path(out).rmdir()
        shutil.rmtree(d, ignore_errors=True)
    return notes


def scratch_dir() -> Path:
    """This process's private scratch directory (made, and stale ones swept, on first use)."""
    pid = os.getpid()
    d = _DIR.get(pid)
    if d is None:
        sweep()
        d = _base() / f"p{pid}-{secrets.token_hex(4)}"
        d.mkdir(mode=0o700)
        _DIR[pid] = d
        atexit.register(_remove, d, pid)
    return d


def _remove(d: Path, pid: int) -> None:
    if os.getpid() == pid:  # not from a forked child's exit
        shutil.rmtree(d, ignore_errors=True)


def note_output(out: Path, made: bool = False) -> None:
    """Record that this process is writing output set ``out`` (for recovery after a
    kill); ``made``: this process created the folder."""
    with (scratch_dir() / "outputs").open("a") as fh:
        fh.write(f"{'made' if made else 'kept'} {Path(out).resolve()}\n")


@contextlib.contextmanager
def jit_workdir() -> Iterator[Path]:
    """Build JIT Functions with the scratch directory as working directory.

    The working directory is process-wide: builds are serialised by a lock,
    and another thread resolving relative paths during a build (~0.2 s per
    integrator) would see the scratch directory.
    """
    d = scratch_dir()
    with _CHDIR:
        cwd = os.getcwd()
        os.chdir(d)
        try:
            yield d
        finally:
            os.chdir(cwd)
