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

A cached library is verified before it is loaded: beside each one a sidecar
``NAME.so.sha256`` written at build records its cache key and the SHA-256 of
its bytes.  A library without a sidecar, with another key's sidecar (a file
swapped for another parameter set's library) or whose bytes differ
(truncated, flipped) is never handed to ``dlopen``, where a damaged ELF file
crashes the process with SIGBUS or SIGSEGV: it is moved aside as
``.bad-NAME.so`` (with a warning) and compiled again, once.  A process keeps a
marker ``.loading-NAME.so.PID`` beside the library while it loads it; a marker
of a dead process means that load crashed it, and the next process moves the
library aside the same way instead of crashing too.  A cache folder
that is not the user's own or that group or others may write is refused
(ValueError, one line): anybody who can write there could plant code this
process would run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import platform
import signal
import stat
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

from .. import guard

__all__ = ["compiled", "cache_dir", "check_cache", "CompileError", "KEEP", "FLAGS"]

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
    """Compile ``src`` (Function ``name``) into ``target`` through a temporary file
    beside it, with its sidecar (key and SHA-256, :func:`_verify`)."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".so", dir=target.parent)
    os.close(fd)
    c_file = tmp[:-3] + ".c"
    side_tmp = tmp[:-3] + ".sha256"
    try:
        Path(c_file).write_text(src)
        code, err = _run(cmd + [*FLAGS, c_file, "-o", tmp, "-lm"], name)
        if code != 0:
            last = (err.strip().splitlines() or ["(no message)"])[-1]
            raise CompileError(f"{cmd[0]} exited {code}: {last}")
        record = dict(key=_lib_key(target), sha256=_sha256(Path(tmp)))
        Path(side_tmp).write_text(json.dumps(record))
        # the sidecar first: a reader finding the new library finds its record (a
        # concurrent compile's pair mismatching for a moment only costs a rebuild)
        os.replace(side_tmp, _sidecar(target))
        os.replace(tmp, target)  # atomic: a reader sees no library or the whole one
    finally:
        for p in (tmp, c_file, side_tmp):
            with contextlib.suppress(OSError):
                os.remove(p)


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _lib_key(lib: Path) -> str:
    """The cache key in a library's name (``cf-NAME-KEY.so``)."""
    return lib.stem.rsplit("-", 1)[-1]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _verify(lib: Path) -> str | None:
    """Why ``lib`` may not be loaded (no record, another key's, other bytes), or None."""
    try:
        record = json.loads(_sidecar(lib).read_text())
        key, digest = str(record["key"]), str(record["sha256"])
    except FileNotFoundError:
        return "no recorded digest"
    except (OSError, ValueError, KeyError, TypeError):
        return "an unreadable digest record"
    if key != _lib_key(lib):
        return f"the record of another build (key {key[:12]})"
    try:
        if _sha256(lib) != digest:
            return "bytes that differ from the build's (truncated, changed or swapped)"
    except OSError as exc:
        return f"an unreadable file ({exc.strerror or exc})"
    return None


def _marker(lib: Path, pid: int) -> Path:
    """The file a process keeps beside ``lib`` while it loads it."""
    return lib.with_name(f".loading-{lib.name}.{pid}")


def _crashed_loading(lib: Path) -> str | None:
    """A process that died while loading ``lib`` (its marker left behind), or None.

    The load itself crashed it (SIGSEGV, SIGBUS), or it was killed just then
    (a rebuild too many, never a crash the next time)."""
    from .._scratch import alive

    for m in lib.parent.glob(f".loading-{lib.name}.*"):
        try:
            pid = int(m.name.rsplit(".", 1)[1])
        except ValueError:
            continue
        if pid != os.getpid() and not alive(pid):
            with contextlib.suppress(OSError):
                m.unlink()
            return f"crashed process {pid} that was loading it"
    return None


def _quarantine(lib: Path, why: str) -> None:
    """Move a library that failed its check aside (``.bad-NAME``), with a warning."""
    from .._warn import warn

    with contextlib.suppress(OSError):
        os.replace(lib, lib.with_name(f".bad-{lib.name}"))
    with contextlib.suppress(OSError):
        _sidecar(lib).unlink()
    warn(f"the cached library {lib} has {why}; moved aside and compiled again", RuntimeWarning)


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
    bad = [p for p in folder.glob(f".bad-{_PREFIX}*.so") if 0.0 < mtime(p) < stale]
    bad += [p for p in folder.glob(f".loading-{_PREFIX}*") if 0.0 < mtime(p) < stale]
    for p in [*libs[KEEP:], *(_sidecar(p) for p in libs[KEEP:]), *leftovers, *bad]:
        with contextlib.suppress(OSError):
            p.unlink()


def _folder() -> tuple[Path, bool]:
    """(folder, persistent): the cache folder, or the scratch directory."""
    d = cache_dir()
    if d is not None:
        try:
            d.mkdir(mode=0o700, parents=True, exist_ok=True)
            _check_private(d)
            if os.access(d, os.W_OK):
                return d, True
        except OSError:
            pass  # read-only home, say: compile per process
    from .._scratch import scratch_dir

    return scratch_dir(), False


def check_cache() -> None:
    """ValueError if the persistent cache folder exists but may not be used (not
    the user's own, or others may write it); a caller about to compile many
    times (a study) asks once, up front."""
    d = cache_dir()
    if d is not None and d.is_dir():
        _check_private(d)


def _check_private(d: Path) -> None:
    """ValueError unless ``d`` is the user's own folder that nobody else may write."""
    st = d.stat()
    uid = getattr(os, "getuid", lambda: st.st_uid)()
    if not stat.S_ISDIR(st.st_mode):
        raise NotADirectoryError(20, "not a directory", str(d))  # the caller falls back
    if st.st_uid != uid or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        who = "owned by another user" if st.st_uid != uid else (
            f"writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})")  # fmt: skip
        raise ValueError(
            f"the JIT cache folder {d} is {who}: anybody who can write there could plant "
            f"code this process would run; chmod go-w {d} (or set EHSVCTL_CACHE_DIR)"
        )


def _load(name: str, lib: Path, f: ca.Function) -> ca.Function | None:
    """The library's Function if it loads with ``f``'s inputs and outputs, else None."""
    if not lib.exists():
        return None
    why = _verify(lib) or _crashed_loading(lib)  # before dlopen, where a bad file crashes
    if why is not None:
        _quarantine(lib, why)
        return None
    marker = _marker(lib, os.getpid())
    try:
        with contextlib.suppress(OSError):  # a read-only folder: no crash record
            marker.touch()
        g = ca.external(name, str(lib))
    except RuntimeError:
        _quarantine(lib, "a digest that matches but does not load")
        return None
    finally:
        with contextlib.suppress(OSError):
            marker.unlink()
    if not _same_signature(f, g):
        _quarantine(lib, f"another signature than {name}'s")
        return None
    return g


def _load_or_compile(f: ca.Function, src: str, cmd: list[str], lib: Path) -> ca.Function:
    """``lib`` loaded as ``f``, compiled first if absent or damaged."""
    name = f.name()
    g = _load(name, lib, f)
    if g is None:  # absent, damaged or foreign: compile it (again), once
        for p in (lib, _sidecar(lib)):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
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
