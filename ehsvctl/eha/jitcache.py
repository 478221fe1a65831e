"""Compiled CasADi Functions, kept on disk between processes.

CasADi's own JIT (``jit=True``) compiles a Function's generated C with gcc in
every process that builds it: ~0.7 s for the C5 seed-bench Rosenbrock
integrator, ~5 s for HF's six, paid again by every ``ehsvctl`` command and
every study.  :func:`compiled` does the same compilation once: it generates
the C (``casadi.CodeGenerator``), names the shared library after the SHA-256
of that source, the compiler command and the platform, and loads it with
``casadi.external``.  A later process that generates the same source (the
same model graph, output grid, options and solver; a study's factor values
are parameters, not part of the source) loads the library in milliseconds.

Where: ``$EHSVCTL_CACHE_DIR/jit`` if that variable is set (``off`` or the
empty string: no persistent cache, each library is compiled into the
process's scratch directory), else ``$XDG_CACHE_HOME/ehsvctl/jit``, else
``~/.cache/ehsvctl/jit``; where that folder cannot be written (read-only, full),
the process's scratch directory.  The compiler is ``$EHSVCTL_CC`` (default
gcc).  A library is compiled in a private temporary file and renamed into
place, so concurrent processes never see a partial one; a library that does
not load, or whose signature differs from the Function's, is compiled again.
The folder keeps the :data:`KEEP` most recently used libraries (70-300 kB
each).  Only files of this name scheme are ever removed.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import platform
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

from .. import guard

__all__ = ["compiled", "cache_dir", "CompileError", "KEEP", "FLAGS"]

#: gcc flags of every compiled Function: -O2 as CasADi's JIT; -fno-math-errno lets
#: sqrt compile to one instruction (9 % off the C5 Rosenbrock run);
#: -fno-semantic-interposition lets gcc inline and call directly the generated
#: runtime helpers (axpy, copy, the linear solve...), which are global symbols:
#: with -fPIC each call went through the PLT, never inlined (25 % off the C5
#: Rosenbrock run).  Both keep the IEEE results, bit for bit (tests/test_jitcache.py).
#: -w: gcc's warnings on generated code are noise
FLAGS = ("-O2", "-fno-math-errno", "-fno-semantic-interposition", "-w", "-fPIC", "-shared")
#: most recently used libraries kept in the cache folder
KEEP = 200
_PREFIX = "cf-"


class CompileError(RuntimeError):
    """No working C compiler (or it rejected the generated code)."""


def cache_dir() -> Path | None:
    """The persistent cache folder, or None where it is switched off."""
    env = os.environ.get("EHSVCTL_CACHE_DIR")
    if env is not None:
        if env.strip() in ("", "off"):
            return None
        return Path(env).expanduser() / "jit"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "ehsvctl" / "jit"


def _compiler() -> list[str]:
    """The C compiler: ``$EHSVCTL_CC``, else gcc (as CasADi's ``shell`` JIT)."""
    return [os.environ.get("EHSVCTL_CC", "gcc")]


def _key(src: str, cmd: list[str]) -> str:
    h = hashlib.sha256()
    what = (
        src,
        " ".join([*cmd, *FLAGS]),
        ca.CasadiMeta.version(),
        platform.platform(),
        platform.machine(),
    )
    for part in what:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def _same_signature(a: ca.Function, b: ca.Function) -> bool:
    if (a.n_in(), a.n_out()) != (b.n_in(), b.n_out()):
        return False
    ins = all(
        a.name_in(i) == b.name_in(i) and a.sparsity_in(i) == b.sparsity_in(i)
        for i in range(a.n_in())
    )
    return ins and all(
        a.name_out(i) == b.name_out(i) and a.sparsity_out(i) == b.sparsity_out(i)
        for i in range(a.n_out())
    )


def _run(argv: list[str], name: str) -> tuple[int, str]:
    """Run the compiler; (exit code, stderr).  Bounded by the enclosing budget.

    gcc runs its passes (cc1, as, ld) as children: it gets a process group of
    its own, and the whole group is killed if the budget runs out, on Ctrl-C or
    on any other exception, so no compiler pass outlives the call.
    """
    left = guard.remaining()  # the enclosing budget (--max-time) bounds gcc too
    try:
        proc = subprocess.Popen(
            argv,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
    except OSError as exc:  # no compiler on PATH
        raise CompileError(f"{argv[0]}: {exc.strerror or exc}") from None
    with proc:  # closes the pipe and reaps gcc whatever happens
        try:
            _, err = proc.communicate(timeout=max(left, 0.01) if left < math.inf else None)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, signal.SIGKILL)
            if isinstance(exc, subprocess.TimeoutExpired):  # the budget names itself
                with guard.budget("compile", name) as b:
                    b.check()
            raise
    return proc.returncode, err


def _compile(src: str, cmd: list[str], target: Path, name: str) -> None:
    """Compile ``src`` (Function ``name``) into ``target`` through a temporary file beside it."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".so", dir=target.parent)
    os.close(fd)
    c_file = tmp[:-3] + ".c"
    try:
        Path(c_file).write_text(src)
        code, err = _run(cmd + [*FLAGS, c_file, "-o", tmp, "-lm"], name)
        if code != 0:
            last = (err.strip().splitlines() or ["(no message)"])[-1]
            raise CompileError(f"{cmd[0]} exited {code}: {last}")
        os.replace(tmp, target)  # atomic: a reader sees no library or the whole one
    finally:
        for p in (tmp, c_file):
            with contextlib.suppress(OSError):
                os.remove(p)


def _prune(folder: Path) -> None:
    """Keep the KEEP most recently used libraries; drop a killed compile's leftovers."""

    def mtime(p: Path) -> float:
        try:
            return p.stat().st_mtime
        except OSError:  # removed meanwhile by another process
            return 0.0

    libs = sorted(folder.glob(f"{_PREFIX}*.so"), key=mtime, reverse=True)
    stale = time.time() - 3600.0  # a compile takes seconds: older ones were killed
    leftovers = [p for p in folder.glob(".tmp-*") if 0.0 < mtime(p) < stale]
    for p in libs[KEEP:] + leftovers:
        with contextlib.suppress(OSError):
            p.unlink()


def _folder() -> tuple[Path, bool]:
    """(folder, persistent): the cache folder, or the scratch directory."""
    d = cache_dir()
    if d is not None:
        try:
            d.mkdir(mode=0o700, parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d, True
        except OSError:
            pass  # read-only home, say: compile per process
    from .._scratch import scratch_dir

    return scratch_dir(), False


def _load(name: str, lib: Path, f: ca.Function) -> ca.Function | None:
    """The library's Function if it loads with ``f``'s inputs and outputs, else None."""
    if not lib.exists():
        return None
    try:
        g = ca.external(name, str(lib))
    except RuntimeError:
        return None
    return g if _same_signature(f, g) else None


def _load_or_compile(f: ca.Function, src: str, cmd: list[str], lib: Path) -> ca.Function:
    """``lib`` loaded as ``f``, compiled first if absent or damaged."""
    name = f.name()
    g = _load(name, lib, f)
    if g is None:  # absent, damaged or foreign: compile it (again)
        with contextlib.suppress(FileNotFoundError):
            lib.unlink()
        _compile(src, cmd, lib, name)
        g = _load(name, lib, f)
        if g is None:
            raise CompileError(f"the compiled library {lib} does not load as {name}")
    return g


def compiled(f: ca.Function) -> ca.Function:
    """``f`` as a compiled shared library (from the disk cache when there).

    Raises :class:`CompileError` when no C compiler works; the caller keeps
    ``f`` on CasADi's virtual machine.
    """
    name = f.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(f)
    src = cg.dump()
    cmd = _compiler()
    lib_name = f"{_PREFIX}{name}-{_key(src, cmd)}.so"
    folder, persistent = _folder()
    while True:
        try:
            g = _load_or_compile(f, src, cmd, folder / lib_name)
            break
        except OSError as exc:  # a full or read-only cache folder: this process only
            if not persistent:
                raise CompileError(f"cannot write the compiled library: {exc}") from None
            from .._scratch import scratch_dir

            folder, persistent = scratch_dir(), False
    if persistent:
        with contextlib.suppress(OSError):
            now = time.time()
            os.utime(folder / lib_name, (now, now))  # most recently used
            _prune(folder)
    return g
