"""Chunked, atomic study results: what a killed study keeps and --resume completes.

While a study runs, every finished chunk of runs is one Parquet file in
``OUT/.study-partial/`` written to a temporary name, flushed to disk and
renamed, so a file is either whole or absent.  The partial folder's
``manifest.json`` holds the spec digest: ``--resume`` refuses a folder
started from another spec.  At the end the final set (``results.parquet``,
``results.csv``, ``study.json``, ``sensitivity.csv``, figures) is committed
through :func:`ehsvctl.io.output_dir` (all files or none) and the partial
folder removed.  One study at a time per folder: ``OUT/.study.lock`` (an
``flock``) stops a second writer.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["ChunkStore", "PARTIAL", "LOCK"]

PARTIAL = ".study-partial"
LOCK = ".study.lock"


class ChunkStore:
    """The partial results of one study in ``out`` (see module docstring)."""

    def __init__(self, out: str | Path, digest: str, n_runs: int, chunk: int):
        self.out = Path(out)
        self.dir = self.out / PARTIAL
        self.digest, self.n_runs, self.chunk = digest, n_runs, chunk
        self._lock_fd: int | None = None

    # -- life cycle ------------------------------------------------------------------
    def open(self, final_names, *, resume: bool, force: bool) -> set[int]:
        """Check the folder, take the lock, start or resume; returns the done chunk ids.

        Nothing is created before every check passed.
        """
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
        out.mkdir(parents=True, exist_ok=True)
        self._lock()
        if self.dir.exists() and not (resume and old is not None):
            shutil.rmtree(self.dir)
        if resume and old is not None:
            # chunk ids depend on the chunk size: keep the one the study started with
            self.chunk = int(old["chunk"])
        else:
            self.dir.mkdir()
            head = dict(digest=self.digest, n_runs=self.n_runs, chunk=self.chunk)
            _atomic_write(manifest, json.dumps(head).encode())
        return self.done()

    def _lock(self):
        fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(f"another study is writing to {self.out} (lock {LOCK})") from None
        self._lock_fd = fd

    def close(self, *, finished: bool):
        """Release the lock; a finished study drops its partial folder and lock file."""
        if finished:
            shutil.rmtree(self.dir, ignore_errors=True)
            (self.out / LOCK).unlink(missing_ok=True)
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # -- chunks ----------------------------------------------------------------------------
    def path(self, k: int) -> Path:
        return self.dir / f"chunk-{k:06d}.parquet"

    def done(self) -> set[int]:
        return {int(p.stem.split("-")[1]) for p in self.dir.glob("chunk-*.parquet")}

    def write(self, k: int, df) -> None:
        """Write chunk ``k`` atomically (temporary file, fsync, rename)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        fd, tmp = tempfile.mkstemp(prefix=".chunk-", suffix=".tmp", dir=self.dir)
        try:
            with os.fdopen(fd, "wb") as fh:
                pq.write_table(pa.Table.from_pandas(df, preserve_index=False), fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path(k))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def read_all(self):
        """Every chunk as one table, sorted by run."""
        import pandas as pd

        parts = [pd.read_parquet(p) for p in sorted(self.dir.glob("chunk-*.parquet"))]
        if not parts:
            return None
        return pd.concat(parts, ignore_index=True).sort_values("run", ignore_index=True)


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
