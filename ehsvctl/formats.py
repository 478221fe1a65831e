"""File contents: CSV with a units line, plain-JSON values, run-record provenance.

CSV files carry their units in one leading comment line (see :func:`write_csv`)::

    # units: model=-, t=s, x=m, v=m/s, p12=Pa
    model,t,x,v,p12
    C5,0,0,0,0

``pandas.read_csv(path, comment="#")`` reads them; :func:`read_csv` also
returns the units in ``df.attrs["units"]``.  Every name here is re-exported
by :mod:`ehsvctl.io`, which commits whole output sets.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["NO_UNIT", "write_csv", "read_csv", "csv_units", "jsonable", "versions", "file_record"]

#: Unit of a column that holds names or labels (no physical unit).
NO_UNIT = "-"


def file_record(path) -> dict:
    """Path (absolute), size and SHA-256 of an input file, for run records."""
    import hashlib

    p = Path(path)
    h = hashlib.sha256()
    with p.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return dict(path=str(p.resolve()), bytes=p.stat().st_size, sha256=h.hexdigest())


def write_csv(df, path: str | Path, units: dict[str, str], float_format: str | None = None):
    """Write ``df`` (no index) under a ``# units: col=unit, ...`` line.

    Every column needs a unit (``"-"`` for names, labels and yes/no flags,
    ``"1"`` for ratios and counts, ``"%"`` for percentages); a missing one
    raises ValueError, so no file goes out unlabelled.
    """
    missing = [c for c in df.columns if c not in units]
    if missing:
        raise ValueError(f"write_csv: no unit for column(s) {', '.join(map(str, missing))}")
    line = "# units: " + ", ".join(f"{c}={units[c]}" for c in df.columns)
    with open(path, "w", newline="") as fh:
        fh.write(line + "\n")
        df.to_csv(fh, index=False, float_format=float_format)
    return Path(path)


def csv_units(path: str | Path) -> dict[str, str]:
    """The ``# units:`` line of a CSV written by :func:`write_csv` ({} if none)."""
    with open(path) as fh:
        first = fh.readline()
    if not first.startswith("# units:"):
        return {}
    pairs = (item.split("=", 1) for item in first[len("# units:") :].split(","))
    return {k.strip(): v.strip() for k, v in pairs}


def read_csv(path: str | Path):
    """``pandas.read_csv(path, comment="#")`` with ``df.attrs["units"]`` set."""
    import pandas as pd

    df = pd.read_csv(path, comment="#")
    df.attrs["units"] = csv_units(path)
    return df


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
    recorded in every run record and report.

    A module not imported yet is looked up in the installed metadata rather
    than imported (SciPy and matplotlib are ~0.14 s of a study's tail)."""
    import importlib
    import platform
    import sys
    from importlib.metadata import PackageNotFoundError, version

    from . import __version__

    out = {"ehsvctl": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "casadi", "matplotlib") + extra:
        if name in sys.modules:
            out[name] = sys.modules[name].__version__
            continue
        try:
            out[name] = version(name)
        except PackageNotFoundError:  # installed without metadata
            out[name] = importlib.import_module(name).__version__
    return out
