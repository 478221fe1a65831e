"""File contents: plain CSV with a units sidecar, Parquet with units, JSON values,
run-record provenance.

A CSV file written here is plain: one header row, then the data, so every
reader opens it with its defaults (``pandas.read_csv(path)``, polars, duckdb,
Excel, :mod:`csv`).  Its units live beside it in a W3C CSVW metadata file
(`CSV on the Web <https://www.w3.org/TR/tabular-metadata/>`_),
``<name>.csv-metadata.json`` (:func:`write_csv`)::

    {"@context": "http://www.w3.org/ns/csvw", "url": "map.csv",
     "dialect": {"header": true},
     "tableSchema": {"columns": [
        {"name": "psr", "titles": "psr", "datatype": "number",
         "schema:unitText": "Pa"}, ...]}}

A Parquet file (:func:`write_parquet`) carries each column's unit in its
field metadata (``b"unit"``) and ``ehsvctl.*`` keys (a study's spec digest)
in its schema metadata.  :func:`read_csv` and :func:`csv_units` also read the
files of earlier ehsvctl versions, whose units were a leading ``# units: ...`` line.
Every name here is re-exported by :mod:`ehsvctl.io`, which commits whole
output sets (a CSV's sidecar goes with it).
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = [
    "NO_UNIT",
    "SIDECAR_SUFFIX",
    "write_csv",
    "read_csv",
    "csv_units",
    "sidecar_of",
    "csvw_metadata",
    "write_parquet",
    "parquet_units",
    "jsonable",
    "versions",
    "file_record",
]

#: Unit of a column that holds names or labels (no physical unit).
NO_UNIT = "-"
#: a CSV's CSVW metadata file is the CSV's name plus this (W3C's sidecar name)
SIDECAR_SUFFIX = "-metadata.json"
#: the first line of a CSV written by earlier versions (units before the header)
_LEGACY = "# units:"


def file_record(path) -> dict:
    """Path (absolute), size and SHA-256 of an input file, for run records."""
    import hashlib

    p = Path(path)
    h = hashlib.sha256()
    with p.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return dict(path=str(p.resolve()), bytes=p.stat().st_size, sha256=h.hexdigest())


def sidecar_of(path: str | Path) -> Path:
    """The CSVW metadata file of a CSV: ``<path>-metadata.json`` (W3C's name for it)."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def _csvw_name(col: str) -> str:
    """A CSVW column name: letters, digits, ``_`` and ``.`` kept, the rest %-encoded."""
    return (
        "".join(
            ch
            if ch.isascii() and (ch.isalnum() or ch in "_.")
            else "".join(f"%{b:02X}" for b in ch.encode())
            for ch in str(col)
        ).lstrip(".")
        or "_col"
    )


def _csvw_datatype(dtype) -> str | dict:
    kind = getattr(dtype, "kind", "O")
    if kind == "b" or str(dtype) == "boolean":
        return {"base": "boolean", "format": "True|False"}  # pandas writes True/False
    if kind in "iu":
        return "integer"
    if kind == "f":
        return "number"
    return "string"


def csvw_metadata(df, name: str, units: dict[str, str]) -> dict:
    """The W3C CSVW table description of ``df`` written as ``name`` (units as
    ``schema:unitText``, SI; ``-`` for labels)."""
    cols = [
        {
            "name": _csvw_name(c),
            "titles": str(c),
            "datatype": _csvw_datatype(df[c].dtype),
            "schema:unitText": units[c],
        }
        for c in df.columns
    ]
    return {
        "@context": "http://www.w3.org/ns/csvw",
        "url": name,
        "dialect": {"header": True, "encoding": "utf-8"},
        "tableSchema": {"columns": cols},
    }


def write_csv(df, path: str | Path, units: dict[str, str], float_format: str | None = None):
    """Write ``df`` (no index) as plain CSV, its units in the CSVW sidecar
    (:func:`sidecar_of`).

    Every column needs a unit (``"-"`` for names, labels and yes/no flags,
    ``"1"`` for ratios and counts, ``"%"`` for percentages); a missing one
    raises ValueError, so no file goes out unlabelled.
    """
    import json

    missing = [c for c in df.columns if c not in units]
    if missing:
        raise ValueError(f"write_csv: no unit for column(s) {', '.join(map(str, missing))}")
    path = Path(path)
    df.to_csv(path, index=False, float_format=float_format)
    meta = csvw_metadata(df, path.name, units)
    sidecar_of(path).write_text(json.dumps(meta, indent=1) + "\n")
    return path


def csv_units(path: str | Path) -> dict[str, str]:
    """Column -> unit of a CSV: from its CSVW sidecar, else from the ``# units:``
    line of an older file ({} if neither)."""
    import json

    side = sidecar_of(path)
    if side.is_file():
        cols = json.loads(side.read_text())["tableSchema"]["columns"]
        return {c["titles"]: c.get("schema:unitText", "") for c in cols}
    with open(path) as fh:
        first = fh.readline()
    if not first.startswith(_LEGACY):
        return {}
    pairs = (item.split("=", 1) for item in first[len(_LEGACY) :].split(","))
    return {k.strip(): v.strip() for k, v in pairs}


def read_csv(path: str | Path):
    """``pandas.read_csv(path)`` with ``df.attrs["units"]`` set; an older file's
    ``# units:`` line is skipped."""
    import pandas as pd

    with open(path) as fh:
        legacy = fh.readline().startswith(_LEGACY)
    df = pd.read_csv(path, skiprows=1 if legacy else None)
    df.attrs["units"] = csv_units(path)
    return df


def write_parquet(df, path: str | Path, units: dict[str, str], meta: dict[str, str] | None = None):
    """Write ``df`` (no index) as Parquet: each column's unit in its field
    metadata (``b"unit"``), ``meta`` in the schema metadata (keys prefixed
    ``ehsvctl.``).  ``pandas.read_parquet`` reads back the same frame."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    missing = [c for c in df.columns if c not in units]
    if missing:
        raise ValueError(f"write_parquet: no unit for column(s) {', '.join(map(str, missing))}")
    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [f.with_metadata({b"unit": units[f.name].encode()}) for f in table.schema]
    extra = {f"ehsvctl.{k}".encode(): str(v).encode() for k, v in (meta or {}).items()}
    schema = pa.schema(fields, metadata={**(table.schema.metadata or {}), **extra})
    pq.write_table(table.cast(schema), path)
    return Path(path)


def parquet_units(path: str | Path) -> dict[str, str]:
    """Column -> unit of a Parquet file written by :func:`write_parquet` ({} if none)."""
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    return {
        f.name: f.metadata[b"unit"].decode()
        for f in schema
        if f.metadata and b"unit" in f.metadata
    }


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

    from ._version import __version__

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
