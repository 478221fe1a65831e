"""Reading measured time series from CSV: SI columns, checked line by line.

One reader serves measured scenario inputs (``t, com, load, psr``) and the
time-series data of :func:`ehsvctl.fit` (plus ``x``, and optionally ``xs``,
``p12``).  A header may carry its unit in brackets (``psr [Pa]``); a unit
other than the SI one is refused.  Lines starting with ``#`` are comments.
Every problem raises a ValueError that names the file, the column and the
line: a missing column, a cell that is not a number, a NaN or empty cell,
time that decreases (a time given twice is a jump of the inputs), and values
whose size says they are in other units (P_SR in MPa or bar, positions in mm).

A tidy file of several models (a ``model`` column, as ehsvctl's own
``trajectories.csv`` and ``map.csv``) is read one model at a time: name it
with ``model=``; a file holding several models without it is refused (their
rows are never pooled).
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

__all__ = ["read_series", "header_names", "COLUMN_UNITS", "PLAUSIBLE"]

#: SI unit of every known column.
COLUMN_UNITS = {
    "t": "s",
    "com": "m",
    "load": "N",
    "psr": "Pa",
    "x": "m",
    "xs": "m",
    "p12": "Pa",
    "v": "m/s",
    "q": "m^3/s",
    "model": "-",
}

#: Magnitudes outside which a column is taken to be in other units (SI
#: bounds, with the likely mistake).  A flight-control jack strokes well under
#: 1 m, its spool under 1 cm; supply pressures lie in 0.1-100 MPa.
PLAUSIBLE = {
    "com": (1.0, "mm"),
    "x": (1.0, "mm"),
    "xs": (0.01, "mm or um"),
    "load": (1e7, "a wrong unit"),
    "p12": (1e9, "a wrong unit"),
    "q": (0.01, "L/min (1 L/min = 1/60000 m^3/s)"),  # 600 L/min: no servovalve flows that
}
#: Largest |P12| [Pa] taken for a value in MPa or bar when P_SR is in Pa.
_P12_TYPO = 1e3

_PSR_MIN, _PSR_MAX = 1e5, 1e9


def _header(path, raw: list[str]) -> list[str]:
    names = []
    for cell in raw:
        m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*([^\]]*?)\s*\])?\s*", cell)
        if not m:
            raise ValueError(f"{path}: header cell {cell!r} is not a column name")
        name, unit = m.group(1), m.group(2)
        want = COLUMN_UNITS.get(name)
        if unit is not None and want is not None and unit != want:
            raise ValueError(f"{path}: column {name} is in [{unit}]; give it in SI, [{want}]")
        names.append(name)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{path}: column(s) {', '.join(dup)} appear more than once")
    return names


def _rows(path):
    """(line number, cells) of the non-comment, non-blank lines."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        lineno = 0
        try:
            for lineno, cells in enumerate(csv.reader(fh), start=1):
                if not cells or all(not c.strip() for c in cells):
                    continue
                if cells[0].lstrip().startswith("#"):
                    continue
                yield lineno, cells
        except UnicodeDecodeError:
            raise ValueError(f"{path} is not UTF-8 text (near line {lineno + 1})") from None
        except csv.Error as exc:
            raise ValueError(f"{path} line {lineno + 1}: malformed CSV ({exc})") from None


def header_names(path: str | Path) -> list[str]:
    """The column names of a CSV's header (ValueError if missing or malformed)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"CSV file not found: {path}")
    for _, cells in _rows(path):
        return _header(path, cells)
    raise ValueError(f"{path}: empty file; expected a header line")


def read_series(
    path: str | Path,
    required=("t",),
    optional=(),
    shift_time: bool = True,
    model: str | None = None,
) -> dict[str, np.ndarray]:
    """Columns ``required`` (and those of ``optional`` present) of a CSV, SI floats.

    Parameters
    ----------
    path : str or Path
    required, optional : sequence of str
        Column names; other columns are ignored.
    shift_time : bool
        Shift ``t`` so that the first row is t = 0.
    model : str, optional
        Keep the rows whose ``model`` column is this name (needed when the
        file holds several models).

    Returns
    -------
    dict of ndarray
        One array per column read, plus ``"lines"``: the file line of each row.

    Raises
    ------
    ValueError
        Missing file or columns, non-numeric or NaN cells, time decreasing or
        given three times, implausible units (each naming column and line),
        several models without ``model``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"CSV file not found: {path}")
    rows = _rows(path)
    try:
        _, head = next(rows)
    except StopIteration:
        raise ValueError(f"{path}: empty file; expected a header {', '.join(required)}") from None
    names = _header(path, head)
    missing = [c for c in required if c not in names]
    if missing:
        units = ", ".join(f"{c} [{COLUMN_UNITS.get(c, '?')}]" for c in required)
        raise ValueError(
            f"{path}: missing column(s) {', '.join(missing)}; required: {units} "
            f"(found: {', '.join(names)})"
        )
    cols = [c for c in (*required, *optional) if c in names and c != "model"]
    idx = {c: names.index(c) for c in cols}
    data: dict[str, list[float]] = {c: [] for c in cols}
    lines = []
    if model is not None and "model" not in names:
        raise ValueError(f"{path}: model={model!r} given but the file has no model column")
    im = names.index("model") if "model" in names else None
    seen: dict[str, None] = {}
    for lineno, cells in rows:
        if len(cells) != len(names):
            raise ValueError(
                f"{path} line {lineno}: {len(cells)} cells, the header has {len(names)}"
            )
        if im is not None:
            name = cells[im].strip()
            seen[name] = None
            if model is not None and name != model:
                continue
        for c in cols:
            cell = cells[idx[c]].strip()
            if not cell:
                raise ValueError(
                    f"{path} line {lineno}: column {c} is empty; "
                    "allowed: finite numbers (drop or fill the row)"
                )
            try:
                v = float(cell)
            except ValueError:
                raise ValueError(
                    f"{path} line {lineno}: column {c} value {cell!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise ValueError(
                    f"{path} line {lineno}: column {c} is {cell}; "
                    "allowed: finite numbers (drop or fill the row)"
                )
            data[c].append(v)
        lines.append(lineno)
    if model is not None and model not in seen:
        raise ValueError(
            f"{path}: no rows of model {model!r}; the file holds {', '.join(seen) or 'none'}"
        )
    if model is None and len(seen) > 1:
        raise ValueError(
            f"{path} holds {len(seen)} models ({', '.join(seen)}); choose one with "
            "model=NAME (CLI: --model NAME): their rows are not pooled"
        )
    if len(lines) < 2:
        raise ValueError(f"{path}: {len(lines)} data row(s); a series needs at least 2")
    out = {c: np.array(v) for c, v in data.items()}
    out["lines"] = np.array(lines)
    _check(path, out)
    if shift_time and "t" in out:
        out["t"] = out["t"] - out["t"][0]
    return out


def _check(path, d):
    lines = d["lines"]
    if "t" in d:
        dt = np.diff(d["t"])
        bad = np.flatnonzero(dt < 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise ValueError(
                f"{path} line {lines[k]}: column t decreases "
                f"({d['t'][k]:g} s after {d['t'][k - 1]:g} s); allowed: increasing "
                "(a time given twice is a jump of the inputs)"
            )
        bad = np.flatnonzero((dt[1:] == 0) & (dt[:-1] == 0))
        if bad.size:
            k = int(bad[0]) + 2
            raise ValueError(
                f"{path} line {lines[k]}: t = {d['t'][k]:g} s is given three times; "
                "a jump is one time given twice"
            )
    if "psr" in d:
        p = d["psr"]
        if np.any(p <= 0):
            k = int(np.argmax(p <= 0))
            raise ValueError(
                f"{path} line {lines[k]}: column psr = {p[k]:g} Pa is not positive; "
                "allowed range (0, inf) Pa"
            )
        if p.max() < _PSR_MIN:
            k = int(np.argmax(p))
            raise ValueError(
                f"{path} line {lines[k]}: column psr peaks at {p[k]:g} Pa, below "
                f"{_PSR_MIN:g} Pa: it looks like MPa or bar; give P_SR in Pa (e.g. 2e7)"
            )
        if p.max() > _PSR_MAX:
            k = int(np.argmax(p))
            raise ValueError(
                f"{path} line {lines[k]}: column psr = {p[k]:g} Pa exceeds "
                f"{_PSR_MAX:g} Pa; give P_SR in Pa"
            )
    if "p12" in d and "psr" in d:
        top = float(np.max(np.abs(d["p12"])))
        if 0 < top < _P12_TYPO:
            k = int(np.argmax(np.abs(d["p12"])))
            raise ValueError(
                f"{path} line {lines[k]}: column p12 peaks at {top:g} Pa while psr is "
                f"{np.max(d['psr']):g} Pa: it looks like MPa or bar; give P12 in Pa"
            )
    for c, (limit, unit) in PLAUSIBLE.items():
        if c in d and np.max(np.abs(d[c])) > limit:
            k = int(np.argmax(np.abs(d[c])))
            raise ValueError(
                f"{path} line {lines[k]}: column {c} = {d[c][k]:g} {COLUMN_UNITS[c]} "
                f"exceeds {limit:g} {COLUMN_UNITS[c]}: it looks like {unit}; give it in "
                f"{COLUMN_UNITS[c]}"
            )
