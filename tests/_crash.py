"""Crash injection for the writers: run a write in a child process and kill it.

Two ways to crash, both independent of how the writer is implemented:

* ``killed_at_step(code, k)``: an audit hook (``sys.addaudithook``) SIGKILLs the
  child just before its k-th file-system mutation (open for writing, rename or
  replace, remove, mkdir, rmdir, rmtree, link), i.e. between any two steps of
  the write, e.g. between the files of an output set;
* ``killed_mid_write(code, limit)``: ``RLIMIT_FSIZE`` makes the kernel stop the
  child (SIGXFSZ) in the middle of a ``write`` that would take any file past
  ``limit`` bytes, or, with ``ignore=True``, makes that write fail with EFBIG
  (disk full, as the writer sees it).

And ``held(out, names, scratch)``: another process holding an output set
(inside ``io.output_dir``) while the block runs, for the concurrent-run tests.

POSIX only (the audit hook is portable, the file-size limit is not).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

_HOOK = """
import os, signal, sys
_K = {k}
_n = [0]
_WRITE = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
_EVENTS = ("os.rename", "os.remove", "os.rmdir", "os.mkdir", "shutil.rmtree",
           "os.link", "os.symlink", "os.truncate", "shutil.move", "shutil.copyfile")

def _mutates(event, args):
    if event == "open":
        mode, flags = args[1], args[2]
        if isinstance(mode, str):
            return any(c in mode for c in "wax+")
        return bool(isinstance(flags, int) and flags & _WRITE)
    return event in _EVENTS

def _hook(event, args):
    if _mutates(event, args):
        _n[0] += 1
        if _n[0] == _K:
            os.kill(os.getpid(), signal.SIGKILL)

sys.addaudithook(_hook)
"""

_LIMIT = """
import resource, signal
{ignore}resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.RLIM_INFINITY))
"""


def _run(prelude: str, code: str, cwd) -> subprocess.CompletedProcess:
    import ehsvctl

    # the child imports the very ehsvctl this process runs (a mutation tool's copy too)
    root = os.path.dirname(os.path.dirname(os.path.abspath(ehsvctl.__file__)))
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=path)
    # under mutmut the mutated copy reads mutmut's config from its own root once
    first = (
        "import os\n"
        "if os.environ.get('MUTANT_UNDER_TEST'):\n"
        "    from mutmut.configuration import config; config()\n"
        f"os.chdir({os.fspath(cwd)!r})\n"
    )
    start = root if os.environ.get("MUTANT_UNDER_TEST") else cwd
    # a private temp base: the child's start-up sweep of dead processes' scratch
    # folders (ehsvctl._scratch) would otherwise add steps whenever another
    # process has died meanwhile, and shift the step the hook kills at
    with tempfile.TemporaryDirectory(prefix="crash-tmp-") as private:
        return subprocess.run(
            [sys.executable, "-c", first + prelude + "\n" + textwrap.dedent(code)],
            cwd=start,
            env=dict(env, TMPDIR=private),
            capture_output=True,
            text=True,
            timeout=300,
        )


def killed_at_step(code: str, k: int, cwd) -> subprocess.CompletedProcess:
    """Run ``code`` in a child that is SIGKILLed before its k-th file-system mutation.

    Lines of ``code`` above the marker ``# -- write --`` (imports, set-up) run
    before the hook is installed, so only the write below it counts steps.
    """
    setup, _, write = textwrap.dedent(code).partition("# -- write --")
    return _run(setup, _HOOK.format(k=k) + write, cwd)


def killed_mid_write(code: str, limit: int, cwd, ignore: bool = False):
    """Run ``code`` in a child whose files may not grow past ``limit`` bytes."""
    setup, _, write = textwrap.dedent(code).partition("# -- write --")
    # Python starts with SIGXFSZ ignored; the default action kills the process
    pre = "" if ignore else "signal.signal(signal.SIGXFSZ, signal.SIG_DFL)\n"
    return _run(setup, _LIMIT.format(limit=int(limit), ignore=pre) + write, cwd)


def snapshot(root) -> dict:
    """{relative path: bytes} of every file under ``root``."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = os.path.join(dirpath, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = fh.read()
    return out


_HOLD = """
import sys, time
from pathlib import Path
from ehsvctl.io import output_dir
with output_dir(sys.argv[1], sys.argv[4].split(","), force=True) as tmp:
    (tmp / sys.argv[4].split(",")[0]).write_text("first")
    Path(sys.argv[2]).write_text("holding")
    for _ in range(1200):
        if Path(sys.argv[3]).exists():
            break
        time.sleep(0.05)
"""


@contextlib.contextmanager
def held(out, names, scratch) -> Iterator[subprocess.Popen]:
    """Another process inside ``io.output_dir(out, names)`` for the block's length:
    it holds OUT's lock, then commits its first name.  Yields the holder; after
    the block it has exited (check ``returncode``).  ``scratch``: a folder for
    its ready/go files."""
    ready, go = Path(scratch) / "ready", Path(scratch) / "go"
    args = [str(out), str(ready), str(go), ",".join(names)]
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, *args])
    try:
        for _ in range(1200):
            if ready.exists() or holder.poll() is not None:
                break
            time.sleep(0.05)
        assert ready.exists(), "the holder never took OUT"
        yield holder
    finally:
        go.write_text("go")
        holder.wait(timeout=60)
