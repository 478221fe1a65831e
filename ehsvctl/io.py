"""Safe output writing: whole output sets committed at once, never a silent overwrite.

Output sets (the contract every command that writes files follows)::

    with io.reserve(out, NAMES, force):          # CLI, before any work: fail fast
        result = compute()
        with io.output_dir(out, NAMES, force) as tmp:
            write every name into tmp            # then committed all at once

``reserve`` validates OUT (not a file, no directory in the way of a name,
existing names need ``force``), takes an exclusive lock on ``OUT/.ehsvctl.lock``
(a POSIX record lock: held by this process alone, not by the workers it forks,
released by the kernel even if the process is killed; the file is removed at
the end), so a concurrent run fails at once with "OUT is in use",
and cleans what killed runs left next to OUT.  ``output_dir`` (which reserves
by itself when called alone) gives a temporary folder *next to* OUT; on
success every name is moved in by renames: old files first into a backup
folder with a manifest, then the new ones into place, then the backup
dropped.  A failure, or Ctrl-C during the commit, puts the old set back; a
process killed mid-commit is rolled back by the next run (:func:`recover`).
Names not in the set are never touched.

A CSV name in a set brings its CSVW units sidecar ``NAME-metadata.json``
(:func:`write_csv`) along: checked, committed or, if the new set has none,
removed with it.  CSV and Parquet writers with units (:func:`write_csv`,
:func:`read_csv`, :func:`write_parquet`) and the run-record helpers
(:func:`jsonable`, :func:`versions`, :func:`file_record`) live in
:mod:`ehsvctl.formats` and are re-exported here.  An existing output
without ``force`` raises :class:`OutputExists` (the CLI prints it as
``--force``).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from . import _scratch

# CSV and run-record helpers live in .formats; re-exported (NO_UNIT too)
from .formats import (  # noqa: F401
    NO_UNIT,
    SIDECAR_SUFFIX,
    csv_units,
    file_record,
    jsonable,
    parquet_units,
    read_csv,
    sidecar_of,
    versions,
    write_csv,
    write_parquet,
)

__all__ = [
    "OutputExists",
    "check_outputs",
    "with_sidecars",
    "reserve",
    "output_dir",
    "recover",
    "write_text",
    "save_csv",
    "write_csv",
    "read_csv",
    "csv_units",
    "sidecar_of",
    "write_parquet",
    "parquet_units",
    "jsonable",
    "versions",
    "file_record",
    "LOCK_NAME",
]

#: Lock file inside OUT while a run holds it (removed when it ends; a killed
#: run's file is harmless: the lock is the kernel's, not the file).
LOCK_NAME = ".ehsvctl.lock"
_HELD: dict[str, tuple[int, int, int]] = {}  # realpath -> (fd, depth, thread)
_HELD_LOCK = threading.Lock()


class OutputExists(ValueError):
    """Outputs exist and ``force`` is off.  The message speaks the API
    (``force=True``); :meth:`cli_message` the command line (``--force``)."""

    def __init__(self, where: str, what: str):
        self.where, self.what = where, what
        super().__init__(f"{where}{what}; use force=True to replace {self._them}")

    @property
    def _them(self) -> str:
        return "it" if self.what == " exists" else "existing outputs"

    def cli_message(self) -> str:
        return f"{self.where}{self.what}; use --force to replace {self._them}"


def _out_path(out) -> Path:
    if not isinstance(out, (str, os.PathLike)):
        raise TypeError(f"out={out!r} must be a path (str or os.PathLike)")
    if str(out).strip() == "":
        raise ValueError("output directory is empty ('--out \"\"'); give a directory path")
    return Path(out)


def with_sidecars(names: Iterable[str]) -> list[str]:
    """``names`` and the CSVW sidecar of every CSV among them (a set's whole names)."""
    names = list(names)
    return names + [
        side for n in names if n.endswith(".csv") and (side := n + SIDECAR_SUFFIX) not in names
    ]


def check_outputs(out: str | Path, names: Iterable[str], force: bool) -> Path:
    """Raise ValueError if OUT is a file, a name (or a CSV's sidecar) is a
    directory, or one exists and ``force`` is false (nothing is created)."""
    out = _out_path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output path {out} exists and is not a directory")
    names = with_sidecars(names)
    blocked = [n for n in names if (out / n).is_dir()]
    if blocked:
        raise ValueError(
            f"{out}: {', '.join(blocked)} is a directory in the way of an output file; "
            "remove or rename it"
        )
    existing = [n for n in names if (out / n).exists() or (out / n).is_symlink()]
    if existing and not force:
        raise OutputExists(f"{out}:", f" would overwrite {', '.join(existing)}")
    return out


def _siblings(out: Path, kind: str) -> list[Path]:
    parent = out.parent
    prefix = f".{out.name}.ehsvctl-{kind}-"
    try:
        return [p for p in parent.iterdir() if p.name.startswith(prefix)]
    except OSError:
        return []


def recover(out) -> list[str]:
    """Finish what a killed run left at OUT: roll back a half-done commit, remove
    its temporary folders.  Needs OUT's lock (skipped, returning [], if held by a
    live run).  Returns one note per action."""
    out = Path(out)
    if not out.is_dir():
        return []
    try:
        with _locked(out, wait=False, tag="recovering"):
            return _recover_locked(out)
    except (OSError, ValueError):
        return []


# a dead process's open output sets, found by the scratch sweep, are ours to recover
_scratch.on_dead_outputs(recover)


def _owner(folder: Path) -> int | None:
    """The pid in a temporary folder's name ``.OUT.ehsvctl-KIND-PID-...`` (None: legacy)."""
    try:
        return int(folder.name.rsplit(".ehsvctl-", 1)[1].split("-")[1])
    except (IndexError, ValueError):
        return None


def _restore(bak: Path, out: Path) -> bool:
    """Undo a commit from its backup folder; True if one was in progress."""
    man = bak / "MANIFEST.json"
    done = False
    if man.exists():  # the commit did not finish: put the old set back
        data = json.loads(man.read_text())
        for n in data["names"]:
            if n in data["existed"]:
                if (bak / n).exists():
                    os.replace(bak / n, out / n)
            else:
                (out / n).unlink(missing_ok=True)
        done = True
    shutil.rmtree(bak, ignore_errors=True)
    return done


def _recover_locked(out: Path) -> list[str]:
    """What dead runs left next to OUT (folders of live processes are theirs)."""
    notes = []
    for b in _siblings(out, "old"):
        pid = _owner(b)
        if pid is not None and not _gone(pid):
            continue
        if _restore(b, out):
            notes.append(f"restored the previous outputs in {out} (a run was killed committing)")
    stale = [t for t in _siblings(out, "tmp") if (pid := _owner(t)) is None or _gone(pid)]
    stale += [p for p in out.glob(".ehsvctl-*") if p.is_dir()]  # the previous writer's
    for t in stale:
        shutil.rmtree(t, ignore_errors=True)
        notes.append(f"removed {t} left by a killed run")
    return notes


def _gone(pid: int) -> bool:
    """True if process ``pid`` no longer runs or is on its way out: exited, a zombie,
    exiting (the kernel's PF_EXITING), or with a SIGKILL pending (Linux /proc)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:
            f = fh.read().rsplit(")", 1)[1].split()
        if f[0] in "ZX" or int(f[6]) & 0x4:
            return True
        with open(f"/proc/{pid}/status") as fh:
            pending = [ln.split()[1] for ln in fh if ln.startswith(("SigPnd:", "ShdPnd:"))]
        return any(int(m, 16) & (1 << (signal.SIGKILL - 1)) for m in pending)
    except (OSError, IndexError, ValueError):
        return False


@contextmanager
def _locked(out: Path, wait: bool = False, tag: str = "") -> Iterator[None]:
    """Exclusive lock on OUT (re-entrant within a thread); ValueError if in use.

    The lock file holds the holder's pid (and ``tag``: ``recovering`` for a
    clean-up on behalf of a dead run, which a starting run waits for).
    """
    key = os.path.realpath(out)
    me = threading.get_ident()
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is not None:
            if held[2] != me:
                raise ValueError(f"{out} is in use by another thread of this process")
            _HELD[key] = (held[0], held[1] + 1, me)
    if held is not None:
        try:
            yield
        finally:
            with _HELD_LOCK:
                fd, depth, _ = _HELD[key]
                _HELD[key] = (fd, depth - 1, me)
        return
    try:
        import fcntl
    except ImportError:  # Windows: no advisory locks here (documented)
        yield
        return
    path = out / LOCK_NAME
    give_up = time.monotonic() + 2.0  # for a holder that is not a run (see below)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            # a POSIX record lock: owned by this process only (a forked worker does
            # not inherit it), released by the kernel when the process dies
            fcntl.lockf(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except OSError as exc:
            if exc.errno not in (errno.EACCES, errno.EAGAIN):
                os.close(fd)
                raise
            other = os.pread(fd, 64, 0).decode(errors="replace").split()
            os.close(fd)
            pid = int(other[0]) if other and other[0].isdigit() else None
            # wait (briefly) for a holder that is not a run: one that has not written
            # its pid yet, one cleaning up after a dead run, one that is dying
            passing = pid is None or "recovering" in other or _gone(pid)
            if passing and time.monotonic() < give_up:
                time.sleep(0.02)
                continue
            raise ValueError(
                f"{out} is in use by another ehsvctl run"
                + (f" (pid {pid})" if pid is not None else "")
                + "; wait for it to finish or choose another output directory"
            ) from None
        # the holder before us may have removed the file after we opened it
        with contextlib.suppress(FileNotFoundError):
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {tag}".strip().encode(), 0)
        with _HELD_LOCK:
            _HELD[key] = (fd, 1, me)
        try:
            yield
        finally:
            with _HELD_LOCK:
                del _HELD[key]
            with contextlib.suppress(OSError):
                os.unlink(path)  # while still locked: OUT keeps only the outputs
    finally:
        os.close(fd)  # releases the lock


@contextmanager
def reserve(out: str | Path, names: Iterable[str], force: bool = False) -> Iterator[Path]:
    """Hold OUT for the whole run: checks, lock, stale clean-up (see the module doc).

    Creates OUT (and missing parents).  Raises ValueError (OUT is a file, a name
    is a directory, a name exists without ``force``, OUT is in use) or OSError
    (permission, not a directory) before any work is done.
    """
    names = list(names)
    out = check_outputs(out, names, force)
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with _locked(out):
            for note in _recover_locked(out):
                import warnings

                warnings.warn(note, RuntimeWarning, stacklevel=3)
            check_outputs(out, names, force)  # the clean-up may have restored files
            _scratch.note_output(out, made)
            yield out
    except BaseException:
        if made:  # a failed first run leaves no empty OUT behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise


@contextmanager
def output_dir(out: str | Path, names: Iterable[str], force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder next to OUT; on success commit ``names`` into OUT.

    Reserves OUT first if this thread does not hold it already.  Every name
    must be written into the folder; the whole set is committed at once, and
    a failure anywhere leaves OUT as it was.
    """
    names = list(names)
    with reserve(out, names, force) as out_p:
        tmp = Path(
            tempfile.mkdtemp(prefix=f".{out_p.name}.ehsvctl-tmp-{os.getpid()}-", dir=out_p.parent)
        )
        try:
            yield tmp
            missing = [n for n in names if not (tmp / n).is_file()]
            if missing:
                raise RuntimeError(f"internal error: {', '.join(missing)} not produced")
            _commit(tmp, out_p, with_sidecars(names), force)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def _no_sigint() -> Iterator[None]:
    """Hold SIGINT back during a commit (main thread); the commit is undone if one came."""
    main = threading.current_thread() is threading.main_thread()
    if main and hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    else:
        yield


def _commit(tmp: Path, out: Path, names: list[str], force: bool) -> None:
    existed = [n for n in names if (out / n).exists() or (out / n).is_symlink()]
    if existed and not force:
        raise OutputExists(f"{out}:", f" would overwrite {', '.join(existed)}")
    bak = out.parent / f".{out.name}.ehsvctl-old-{os.getpid()}-{secrets.token_hex(4)}"
    with _no_sigint():
        bak.mkdir()
        (bak / "MANIFEST.json").write_text(json.dumps(dict(names=names, existed=existed)))
        try:
            for n in existed:
                os.replace(out / n, bak / n)
            for n in names:
                if (tmp / n).exists():  # a sidecar the new set lacks: the old one goes
                    os.replace(tmp / n, out / n)
            if hasattr(signal, "sigpending") and signal.SIGINT in signal.sigpending():
                raise KeyboardInterrupt
        except BaseException:
            _restore(bak, out)  # the manifest is still there: roll back
            raise
        (bak / "MANIFEST.json").unlink()  # the commit point
        shutil.rmtree(bak, ignore_errors=True)


def _new_file_mode(path: Path) -> int:
    """The mode ``open()`` would give a new file (0666 less the umask), or the mode of
    the file being replaced."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0o022)  # read the umask (no call returns it without setting it)
        os.umask(mask)
        return 0o666 & ~mask


def write_text(path: str | Path, text: str, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically; an existing file needs ``force``
    (:class:`OutputExists` otherwise)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory; give a file path")
    if path.exists() and not force:
        raise OutputExists(str(path), " exists")
    if not path.parent.is_dir():
        raise ValueError(f"directory {path.parent} does not exist; create it first")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        os.fchmod(fd, _new_file_mode(path))  # mkstemp makes 0600; a saved file is 0644
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_csv(
    path: str | Path,
    df,
    units: dict[str, str],
    force: bool = False,
    float_format: str | None = None,
) -> Path:
    """Write one table as ``path`` (plain CSV) and its CSVW units sidecar beside it,
    both or neither (:func:`write_csv` through an output set of the folder); an
    existing file needs ``force`` (:class:`OutputExists` otherwise)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory; give a file path")
    if not path.parent.is_dir():
        raise ValueError(f"directory {path.parent} does not exist; create it first")
    with output_dir(path.parent, [path.name], force=force) as tmp:
        write_csv(df, tmp / path.name, units, float_format=float_format)
    return path
