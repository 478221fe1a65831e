"""Chunked, atomic study results: what a killed study keeps and --resume completes.

While a study runs, every finished chunk of runs is one Parquet file in
``OUT/.study-partial/`` written to a temporary name, flushed to disk and
renamed, so a file is either whole or absent.  The partial folder's
``manifest.json`` holds the spec digest: ``--resume`` refuses a folder
started from another spec.  At the end the final set (``results.parquet``,
``results.csv``, ``study.json``, ``sensitivity.csv``, figures) is committed
through :func:`ehsvctl.io.output_dir` (all files or none) and the partial
folder removed.  One study at a time per folder: the folder is reserved
for the whole run (:func:`ehsvctl.io.reserve`, an ``flock`` on
``OUT/.ehsvctl.lock``).

A chunk proves what it holds: its Parquet metadata (``ehsvctl.chunk``)
records the chunk id, its run ids, the spec digest and a SHA-256 of its
rows.  ``--resume`` reads every chunk first and keeps only those whose
record matches the study (same spec, the run ids this chunk id must hold,
rows hashing to the recorded digest); an empty, truncated, foreign,
duplicated or extra chunk is dropped with a note and its runs run again,
and a manifest that does not describe this design (another run or chunk
count) drops the whole folder.  The runner checks the final table has run
ids 0..n-1, once each, before anything is committed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

__all__ = ["ChunkStore", "PARTIAL", "content_digest", "check_runs"]

PARTIAL = ".study-partial"
_META = b"ehsvctl.chunk"


class ChunkStore:
    """The partial results of one study in ``out`` (see module docstring)."""

    def __init__(self, out: str | Path, digest: str):
        self.out = Path(out)
        self.dir = self.out / PARTIAL
        self.digest = digest
        self.chunk = 0
        self._stack: contextlib.ExitStack | None = None
        #: verified chunks of an earlier call (k -> table), read once by :meth:`open`
        self.kept: dict = {}
        #: (file name, reason) of every chunk :meth:`open` did not keep
        self.dropped: list[tuple[str, str]] = []

    # -- life cycle ------------------------------------------------------------------
    def check(self, final_names, *, resume: bool, force: bool) -> tuple[Path, dict | None]:
        """ValueError if the study may not write here (nothing is created);
        returns the folder and the unfinished study's manifest, if any.  Cheap:
        the runner calls it first, before the design and the models' build."""
        from ..io import check_outputs

        out = check_outputs(self.out, final_names, force)
        manifest = self.dir / "manifest.json"
        old = None
        if self.dir.exists():
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError):
                old = None
            if not resume and not force:
                raise ValueError(
                    f"{out} holds an unfinished study; use --resume to complete it "
                    "or --force to start again"
                )
            if resume and old is not None and old.get("digest") != self.digest:
                raise ValueError(
                    f"the unfinished study in {out} was started from another spec "
                    f"(digest {old.get('digest')} vs {self.digest}); use --force to start again"
                )
        return out, old

    def open(self, final_names, runs, chunk: int, *, resume: bool, force: bool) -> set[int]:
        """Check the folder (:meth:`check`), reserve it, start or resume (the
        design's run ids ``runs``, an int ``n`` for ``range(n)``, in chunks of
        ``chunk``); returns the ids of the verified chunks kept (:attr:`kept`).

        Every check runs before anything is created; the folder stays reserved
        (:func:`ehsvctl.io.reserve`: its lock, "OUT is in use" for a second
        run) until :meth:`close`.
        """
        from ..io import reserve

        runs = list(range(runs)) if isinstance(runs, int) else [int(r) for r in runs]
        out, old = self.check(final_names, resume=resume, force=force)
        stack = contextlib.ExitStack()
        stack.enter_context(reserve(out, final_names, force))  # "in use": not ours
        self._stack = stack
        self.kept, self.dropped = {}, []
        if resume and self.dir.exists():
            why = _manifest_problem(old, len(runs))
            if why is None:
                assert old is not None
                # chunk ids depend on the chunk size: keep the one the study started with
                self.chunk = int(old["chunk"])
                self._verify(runs)
                self._note()
                return set(self.kept)
            self.dropped.append(("manifest.json", why))
            self._note()
        if self.dir.exists():
            shutil.rmtree(self.dir)
        self.dir.mkdir()
        self.chunk = chunk
        n_chunks = -(-len(runs) // chunk)
        head = dict(digest=self.digest, n_runs=len(runs), chunk=chunk, n_chunks=n_chunks)
        _atomic_write(self.dir / "manifest.json", json.dumps(head).encode())
        return set()

    def _verify(self, runs: list[int]) -> None:
        """Read every chunk file; keep those that prove they are this study's."""
        n_chunks = -(-len(runs) // self.chunk)
        for p in sorted(self.dir.glob("chunk-*.parquet")):
            k, frame, why = _read_chunk(p, self.digest)
            if why is None:
                assert k is not None
                want = runs[k * self.chunk : (k + 1) * self.chunk] if k < n_chunks else []
                if p.name != self.path(k).name:
                    why = f"holds chunk {k} (a copy)"
                elif not want:
                    why = f"chunk {k} is beyond this study's {n_chunks} chunks"
                elif frame["run"].tolist() != want:
                    why = "its run ids are not the ones of this chunk"
            if why is None:
                self.kept[k] = frame
            else:
                self.dropped.append((p.name, why))
                p.unlink(missing_ok=True)  # its runs run again; its file is rewritten

    def _note(self) -> None:
        from .._warn import warn

        if self.dropped:
            what = "; ".join(f"{name}: {why}" for name, why in self.dropped[:5])
            more = f" (and {len(self.dropped) - 5} more)" if len(self.dropped) > 5 else ""
            warn(f"--resume dropped {len(self.dropped)} file(s) of {self.dir}, "
                 f"their runs run again: {what}{more}")  # fmt: skip

    def close(self, *, finished: bool):
        """Release the folder.  A finished study drops its partial folder; an
        unfinished one keeps its chunks for --resume, or nothing if none is done.
        A store that never held the folder (refused, or in use by another run)
        touches nothing."""
        if self._stack is None:
            return
        if finished or (self.dir.exists() and not self.done()):
            shutil.rmtree(self.dir, ignore_errors=True)
        stack, self._stack = self._stack, None
        # the reserve sees the exception in flight (a failed first run leaves no OUT)
        stack.__exit__(*sys.exc_info())

    # -- chunks ----------------------------------------------------------------------------
    def path(self, k: int) -> Path:
        return self.dir / f"chunk-{k:06d}.parquet"

    def done(self) -> set[int]:
        """Ids of the chunk files present (verified or not)."""
        out = set()
        for p in self.dir.glob("chunk-*.parquet"):
            with contextlib.suppress(ValueError, IndexError):
                out.add(int(p.stem.split("-")[1]))
        return out

    def write(self, k: int, df) -> None:
        """Write chunk ``k`` atomically (temporary file, fsync, rename), with
        its record: chunk id, run ids, spec digest, rows' digest."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        record = dict(k=int(k), digest=self.digest, runs=[int(r) for r in df["run"]],
                      content=content_digest(df))  # fmt: skip
        meta = dict(table.schema.metadata or {})
        meta[_META] = json.dumps(record).encode()
        table = table.replace_schema_metadata(meta)
        fd, tmp = tempfile.mkstemp(prefix=".chunk-", suffix=".tmp", dir=self.dir)
        try:
            with os.fdopen(fd, "wb") as fh:
                pq.write_table(table, fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path(k))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def read_all(self, have=None):
        """Every chunk as one table, sorted by run: ``have`` (this call's chunks,
        k -> the frame written) and the verified chunks :meth:`open` kept."""
        from .engine import concat

        parts = {**self.kept, **(have or {})}
        return concat(parts[k] for k in sorted(parts)) if parts else None


def content_digest(df) -> str:
    """SHA-256 of a chunk's rows: column names, dtypes and every value."""
    import pandas as pd

    h = hashlib.sha256()
    h.update(json.dumps([[str(c), str(t)] for c, t in df.dtypes.items()]).encode())
    h.update(pd.util.hash_pandas_object(df, index=False).to_numpy().tobytes())
    return h.hexdigest()


def check_runs(table, runs) -> None:
    """ValueError unless ``table`` holds run ids ``runs`` (an int ``n``: 0..n-1), once each."""
    import numpy as np

    want = np.arange(runs) if isinstance(runs, int) else np.asarray(runs, dtype=np.int64)
    got = np.asarray([] if table is None else table["run"], dtype=np.int64)
    if got.shape != want.shape or not np.array_equal(np.sort(got), np.sort(want)):
        dup = int(len(got) - len(np.unique(got)))
        missing = int(len(np.setdiff1d(want, got)))
        raise ValueError(
            f"the study's table has {len(got)} rows for {len(want)} runs ({dup} duplicated, "
            f"{missing} missing); nothing was written"
        )


def _manifest_problem(old, n_runs: int) -> str | None:
    """Why an unfinished study's manifest does not describe this design, or None."""
    if not isinstance(old, dict):
        return "unreadable"
    try:
        chunk, n_old = int(old["chunk"]), int(old["n_runs"])
        n_chunks = int(old.get("n_chunks", -(-n_old // max(chunk, 1))))
    except (KeyError, TypeError, ValueError):
        return "no chunk size or run count"
    if chunk < 1:
        return f"chunk size {chunk}"
    if n_old != n_runs:
        return f"records {n_old} runs, the design has {n_runs}"
    want = -(-n_runs // chunk)
    if n_chunks != want:
        return f"records {n_chunks} chunks, {n_runs} runs in chunks of {chunk} are {want}"
    return None


def _read_chunk(path: Path, digest: str):
    """(chunk id, frame, None) for a chunk file whose record is intact, else
    (None, None, why).  Reads the whole file: a damaged one fails here."""
    import pyarrow.parquet as pq

    try:
        if path.stat().st_size == 0:
            return None, None, "empty"
        table = pq.read_table(path)
        record = json.loads((table.schema.metadata or {})[_META])
        k, runs, content = int(record["k"]), list(record["runs"]), str(record["content"])
        their = record["digest"]
    except KeyError:
        return None, None, "no chunk record (not written by this study)"
    except Exception as exc:  # truncated or garbage: pyarrow's ArrowInvalid, OSError...
        return None, None, f"unreadable ({type(exc).__name__})"
    if their != digest:
        return None, None, f"from another spec (digest {their})"
    frame = table.to_pandas()
    if frame["run"].tolist() != runs:
        return None, None, "its rows are not the runs it records"
    if content_digest(frame) != content:
        return None, None, "its rows do not match their recorded digest"
    return k, frame, None


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
