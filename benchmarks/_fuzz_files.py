"""Fuzzed input files: study specs, fit data and export parameters (issue 28),
shared by tests/test_fuzz.py and ``benchmarks/fuzz_envelope.py --kind files``.

Cases
-----
Each case takes a valid base file of one kind and makes one mutation, drawn
from its seed:

* a leaf value (TOML) or a cell (CSV) replaced by a boolean, a string, an
  empty array or table, an integer beyond the float range, NaN/inf, a
  negative number, zero, a 10,000-character string or a nested array;
* a key deleted, or an unknown key added (sometimes 100,000 characters long);
* a CSV column renamed, dropped or duplicated, time made to decrease;
* the file truncated at a random byte, a garbage or NUL byte inserted, a
  UTF-8 byte-order mark or non-UTF-8 bytes prepended, a line duplicated.

The kinds: ``study`` (``StudySpec.from_toml``), ``fit`` (``twin.data.load_data``
on a valve map or a time series CSV) and ``export`` (``load_params_file`` and
the EHA it builds, whose exported parameter rows must be finite and in range).

Outcomes (:func:`run_file_case`)
--------------------------------
``accepted``: the loader accepted the file (then no boolean may have been read
as a number: a boolean put where the base had a number must be refused, else
``silent_bool``); ``value_error``: a ValueError whose CLI line
(``ehsvctl.cli.failure_line``) is one line, exit 2, not an internal error, at
most ``MAX_LINE`` characters plus the prefix, and names the mutated key or
column, or the file.  Failures of the bar: ``silent_bool``, ``bad_error`` (any
other exception, a TypeError included: file values are ValueErrors, or a
message naming nothing), ``hang`` (longer than the budget).
"""

from __future__ import annotations

import math
import random
import time
import warnings
from pathlib import Path

import tomli_w

KINDS = ("study", "fit", "export")
FILE_OUTCOMES = ("accepted", "value_error", "silent_bool", "bad_error", "hang")
FILE_FAILURES = ("silent_bool", "bad_error", "hang")

STUDY = {
    "study": {
        "valve": "C5",
        "method": "lhs",
        "samples": 8,
        "seed": 3,
        "metrics": ["x_max", "p12_max"],
        "rtol": 1e-5,
        "dt": 1e-3,
    },
    "factors": {"mass": {"range": [150.0, 600.0]}, "kp": {"range": [1.0, 3.0]}},
    "eha": {"compressible": True, "area": 1.1e-3},
    "scenario": {"t_end": 0.3, "com": [[0.0, 0.02], [0.1, 0.03]], "load": [[0.0, 0.0]]},
}
EXPORT = {"eha": {"mass": 350.0, "kp": 2.0, "tm_gain": 0.9}, "valve": {"clk": 2e-13}}
MAP_ROWS = [(x * 1e-5, x * 1e-5, 2e7, x * 4e6) for x in range(-4, 6)]
SERIES_ROWS = [(k * 1e-3, 0.02, 0.0, 2e7, 0.02 * (1 - math.exp(-k / 5))) for k in range(20)]

_BASE_KEYS = {
    "study": [],  # filled below from the base files
    "fit": ["t", "com", "load", "psr", "x", "xs", "q", "p12"],
    "export": [],
}
_BAD_VALUES = [True, False, "text", [], {}, 10**400, -1.0, 0, 1e308, math.nan, math.inf,
               -math.inf, [True, 1.0], "k" * 10_000, [[1.0, [2.0]]]]  # fmt: skip
_BAD_CELLS = ["true", "nan", "inf", "", "1e400", "abc", "-0", "1,2", '"3"', "0x10"]


def _leaves(data, path=()):
    """(path, value) of every leaf of nested dicts/lists."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(data, list) and data:
        for i, v in enumerate(data):
            yield from _leaves(v, (*path, i))
    else:
        yield path, data


def _keys(data) -> list[str]:
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out += [k, *_keys(v)]
    return out


def _set(data, path, value):
    for p in path[:-1]:
        data = data[p]
    if value is _DELETE:
        del data[path[-1]]
    else:
        data[path[-1]] = value


_DELETE = object()


_BASE_KEYS["study"] = _keys(STUDY)
_BASE_KEYS["export"] = _keys(EXPORT)


def _toml_text(data) -> str:
    """TOML of ``data``; NaN/inf and huge integers written by hand (tomli_w refuses)."""
    try:
        return tomli_w.dumps(data)
    except (TypeError, ValueError, OverflowError):
        return "\n".join(_lines(data, ())) + "\n"


def _lit(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, int) or v.bit_length() < 4000 else "1" + "0" * 401
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_lit(x) for x in v) + "]"
    return "{" + ", ".join(f'"{k}" = {_lit(x)}' for k, x in v.items()) + "}"


def _lines(data, prefix):
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    if prefix:
        yield "[" + ".".join(f'"{p}"' for p in prefix) + "]"
    for k, v in scalars.items():
        yield f'"{k}" = {_lit(v)}'
    for k, v in tables.items():
        yield from _lines(v, (*prefix, k))


def _mutate_toml(rng, base):
    import copy

    data = copy.deepcopy(base)
    leaves = list(_leaves(data))
    path, old = leaves[rng.randrange(len(leaves))]
    op = rng.random()
    if op < 0.6:
        new = rng.choice(_BAD_VALUES)
        _set(data, path, new)
        numeric = isinstance(old, (int, float)) and not isinstance(old, bool)
        return (
            data,
            str(path[-1]) if isinstance(path[-1], str) else str(path[-2]),
            (numeric and isinstance(new, bool)),
        )
    if op < 0.75 and isinstance(path[-1], str):
        _set(data, path, _DELETE)
        return data, str(path[-1]), False
    key = "unknown_" + ("q" * 100_000 if rng.random() < 0.1 else str(rng.randrange(99)))
    _set(data, (*path[:-1], key) if isinstance(path[-1], str) else (path[0], key), 1.0)
    return data, key[:40], False


def _csv(rows, header) -> str:
    return ",".join(header) + "\n" + "\n".join(",".join(repr(v) for v in r) for r in rows) + "\n"


def _mutate_csv(rng, rows, header):
    rows = [list(map(repr, r)) for r in rows]
    header = list(header)
    op = rng.random()
    key = ""
    if op < 0.5:
        i, j = rng.randrange(len(rows)), rng.randrange(len(header))
        rows[i][j], key = rng.choice(_BAD_CELLS), header[j]
    elif op < 0.65:
        j = rng.randrange(len(header))
        key, header[j] = header[j], rng.choice(["", "X", header[j].upper(), "k" * 100_000])
    elif op < 0.75:
        j = rng.randrange(len(header))
        key = header.pop(j)
        rows = [r[:j] + r[j + 1 :] for r in rows]
    elif op < 0.85:
        j = rng.randrange(len(header))
        header.append(header[j])
        rows = [[*r, r[j]] for r in rows]
        key = header[j]
    else:
        i = rng.randrange(1, len(rows))
        rows[i][0], key = rows[0][0], header[0]  # time not increasing (map: a repeat)
    return ",".join(header) + "\n" + "\n".join(",".join(r) for r in rows) + "\n", key


def _damage_bytes(rng, raw: bytes) -> bytes:
    op = rng.random()
    if op < 0.3:
        return raw[: rng.randrange(len(raw))]
    if op < 0.5:
        i = rng.randrange(len(raw))
        return raw[:i] + bytes([rng.choice([0, 0xFF, 0x80, ord("["), ord("=")])]) + raw[i:]
    if op < 0.65:
        return b"\xef\xbb\xbf" + raw  # a BOM: must be accepted where the base is
    if op < 0.8:
        return b"\xff\xfe" + raw
    lines = raw.split(b"\n")
    i = rng.randrange(len(lines))
    return b"\n".join([*lines[: i + 1], lines[i], *lines[i + 1 :]])


def sample_file_case(seed: int, directory: Path) -> dict:
    """Write the file of case ``seed`` into ``directory``; its description."""
    rng = random.Random(seed)
    kind = KINDS[seed % len(KINDS)]
    damaged = rng.random() < 0.25
    bool_injected, key = False, ""
    if kind == "fit":
        series = rng.random() < 0.5
        rows, header = (SERIES_ROWS, ("t", "com", "load", "psr", "x")) if series else (
            MAP_ROWS, ("xs", "q", "psr", "p12"))  # fmt: skip
        text, key = (_csv(rows, header), "") if damaged else _mutate_csv(rng, rows, header)
        name = "data.csv"
    else:
        base = STUDY if kind == "study" else EXPORT
        data, key, bool_injected = (base, "", False) if damaged else _mutate_toml(rng, base)
        text = _toml_text(data)
        name = f"{kind}.toml"
    raw = text.encode()
    if damaged:
        raw = _damage_bytes(rng, raw)
    path = directory / f"{seed}-{name}"
    path.write_bytes(raw)
    return dict(seed=seed, kind=kind, path=str(path), key=key, bool_injected=bool_injected,
                damaged=damaged)  # fmt: skip


def _load(kind: str, path: str):
    if kind == "study":
        from ehsvctl.study.spec import StudySpec

        return StudySpec.from_toml(path)
    if kind == "fit":
        from ehsvctl.twin.data import load_data

        return load_data(path)
    from ehsvctl import EHA
    from ehsvctl.twin import ccode
    from ehsvctl.twin.export import load_params_file

    params, valve = load_params_file(path)
    eha = EHA("C5", params=params, valve_params=valve)
    # what the export writes into eha.h / the FMU: finite values inside their ranges
    for r in ccode.parameter_rows(ccode.parametric_point(eha)):
        v = r["value"]
        if not (math.isfinite(v) and r["lo"] <= v <= r["hi"]) or isinstance(v, bool):
            raise AssertionError(f"exported parameter {r['name']} = {v!r} outside its range")
    return eha


def run_file_case(case: dict, budget: float = 5.0) -> dict:
    """Load the case's file; its outcome record (see the module doc)."""
    from ehsvctl.cli import failure_line
    from ehsvctl.cli._common import MAX_LINE

    t0 = time.perf_counter()
    rec = {k: case[k] for k in ("seed", "kind", "key", "damaged")}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # notes (timelines from the seed) are not errors
            _load(case["kind"], case["path"])
    except ValueError as exc:
        code, line = failure_line(exc)
        names = [case["key"][:40], Path(case["path"]).name]
        if case["damaged"]:  # a damaged byte may land in any key
            names += _BASE_KEYS[case["kind"]]
        named = any(s and s in line for s in names)
        ok = code == 2 and "\n" not in line and "internal error" not in line
        ok = ok and len(line) <= MAX_LINE + 40 and named
        outcome, msg = ("value_error" if ok else "bad_error"), line
    except Exception as exc:
        outcome, msg = "bad_error", f"{type(exc).__name__}: {str(exc)[:300]}"
    else:
        outcome, msg = ("silent_bool" if case["bool_injected"] else "accepted"), ""
    wall = time.perf_counter() - t0
    if wall > budget:
        outcome = "hang"
    return dict(rec, outcome=outcome, message=msg[:300], wall_s=round(wall, 4))


def summarise_files(records) -> dict:
    counts = dict.fromkeys(FILE_OUTCOMES, 0)
    per_kind = {k: dict.fromkeys(FILE_OUTCOMES, 0) for k in KINDS}
    for r in records:
        counts[r["outcome"]] += 1
        per_kind[r["kind"]][r["outcome"]] += 1
    return dict(cases=len(records), counts=counts, per_kind=per_kind,
                failures=sum(counts[o] for o in FILE_FAILURES))  # fmt: skip
