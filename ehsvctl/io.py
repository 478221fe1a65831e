"""Safe output writing: temporary path then rename, never a silent overwrite."""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["check_outputs", "output_dir", "write_text", "jsonable", "versions"]


def check_outputs(out: str | Path, names: Iterable[str], force: bool) -> Path:
    """Raise ValueError if any ``out/name`` exists and ``force`` is false."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output path {out} exists and is not a directory")
    existing = [n for n in names if (out / n).exists()]
    if existing and not force:
        raise ValueError(
            f"{out}: would overwrite {', '.join(existing)}; "
            "use --force to replace existing outputs"
        )
    return out


@contextmanager
def output_dir(out: str | Path, names: Iterable[str], force: bool = False) -> Iterator[Path]:
    """Yield a temporary directory; on success move ``names`` into ``out``.

    Every file is written under a temporary directory next to ``out`` and
    renamed into place only when the whole job succeeded, so a failure
    leaves nothing half-written.
    """
    names = list(names)
    out = check_outputs(out, names, force)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".ehsvctl-", dir=out))
    try:
        yield tmp
        missing = [n for n in names if not (tmp / n).exists()]
        if missing:
            raise RuntimeError(f"internal error: {', '.join(missing)} not produced")
        for n in names:
            os.replace(tmp / n, out / n)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_text(path: str | Path, text: str, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically; an existing file needs ``force``."""
    path = Path(path)
    if path.exists() and not force:
        raise ValueError(f"{path} exists; use force=True (CLI: --force) to replace it")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def jsonable(obj):
    """Plain JSON types from numpy values, mappings and objects with ``to_dict``.

    Non-finite floats become ``None``: JSON has no infinity or NaN.
    """
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if hasattr(obj, "to_dict"):
        return jsonable(obj.to_dict())
    return str(obj)


def versions(*extra: str) -> dict[str, str]:
    """Versions of Python, ehsvctl and its core libraries (plus ``extra`` modules),
    recorded in every run record and report."""
    import importlib
    import platform

    from . import __version__

    out = {"ehsvctl": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "casadi", "matplotlib") + extra:
        out[name] = importlib.import_module(name).__version__
    return out
