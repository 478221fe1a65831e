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
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

__all__ = ["ChunkStore", "PARTIAL"]

PARTIAL = ".study-partial"


class ChunkStore:
    """The partial results of one study in ``out`` (see module docstring)."""

    def __init__(self, out: str | Path, digest: str):
        self.out = Path(out)
        self.dir = self.out / PARTIAL
        self.digest = digest
        self.chunk = 0
        self._stack: contextlib.ExitStack | None = None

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

    def open(self, final_names, n_runs: int, chunk: int, *, resume: bool, force: bool) -> set[int]:
        """Check the folder (:meth:`check`), reserve it, start or resume (``n_runs``
        runs in chunks of ``chunk``); returns the done chunk ids.

        Every check runs before anything is created; the folder stays reserved
        (:func:`ehsvctl.io.reserve`: its lock, "OUT is in use" for a second
        run) until :meth:`close`.
        """
        from ..io import reserve

        out, old = self.check(final_names, resume=resume, force=force)
        stack = contextlib.ExitStack()
        stack.enter_context(reserve(out, final_names, force))  # "in use": not ours
        self._stack = stack
        if self.dir.exists() and not (resume and old is not None):
            shutil.rmtree(self.dir)
        if resume and old is not None:
            # chunk ids depend on the chunk size: keep the one the study started with
            self.chunk = int(old["chunk"])
        else:
            self.dir.mkdir()
            self.chunk = chunk
            head = dict(digest=self.digest, n_runs=n_runs, chunk=chunk)
            _atomic_write(self.dir / "manifest.json", json.dumps(head).encode())
        return self.done()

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

    def read_all(self, have=None):
        """Every chunk as one table, sorted by run; ``have``: chunks already in
        memory (k -> the frame written), read from disk only for the others."""
        import pandas as pd

        from .engine import concat

        have = have or {}
        parts = [
            have[k] if k in have else pd.read_parquet(self.path(k)) for k in sorted(self.done())
        ]
        return concat(parts) if parts else None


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
