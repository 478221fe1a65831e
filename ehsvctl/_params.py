"""Frozen, validated parameter sets.

Every parameter set in ehsvctl is a frozen dataclass whose fields carry their
unit, allowed range and provenance in ``metadata``.  Validation lives here, in
one place: :class:`Params.__post_init__` checks every field, so a bad value can
never reach a model.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from os import PathLike
from pathlib import Path
from typing import Any

from ._args import clip, is_bool, show

#: Largest TOML file read [bytes]: configs are a few kB; this bounds the parser.
MAX_TOML_BYTES = 16 * 2**20

__all__ = [
    "Params",
    "param",
    "load_toml",
    "dumps_toml",
    "read_table",
    "write_table",
    "toml_value",
    "finite_number",
    "read_regular",
]


def param(
    default: float,
    unit: str,
    doc: str,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
    source: str = "chosen",
):
    """A float field with unit, allowed range and provenance.

    ``lo_open``/``hi_open`` make the bound strict (``lo < value``).
    ``source`` is ``"seed"``, ``"textbook"``, ``"chosen"`` or ``"fitted"``
    (fitted once to the HF reference and frozen; docs list it).
    """
    return field(
        default=default,
        metadata=dict(
            unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, source=source
        ),
    )


def _range_text(m: Mapping[str, Any]) -> str:
    left = "(" if m["lo_open"] else "["
    right = ")" if m["hi_open"] else "]"
    return f"{left}{m['lo']:g}, {m['hi']:g}{right} {m['unit']}".rstrip()


def finite_number(name: str, value: Any, unit: str) -> float:
    """``value`` as a finite float, or ValueError naming ``name=value`` and the unit
    (a boolean is not a number)."""
    if is_bool(value):
        raise ValueError(f"{clip(name)}={value!r} is a boolean, not a number [{unit}]")
    try:
        v = float(value)
    except OverflowError:
        raise ValueError(
            f"{clip(name)}={show(value)} is beyond the float range [{unit}]"
        ) from None
    except (TypeError, ValueError):
        raise ValueError(f"{clip(name)}={show(value)} is not a number [{unit}]") from None
    if not math.isfinite(v):
        raise ValueError(f"{clip(name)}={show(value)} must be finite [{unit}]")
    return v


def check_value(name: str, value: Any, m: Mapping[str, Any]) -> float:
    """Return ``value`` as float or raise ValueError naming it and its range."""
    why = None
    if is_bool(value):
        why = "is a boolean, not a number"
    else:
        try:
            v = float(value)
        except OverflowError:
            why = "is beyond the float range"
        except (TypeError, ValueError):
            why = "is not a number"
    if why:
        raise ValueError(f"parameter {name}={show(value)} {why}; allowed range {_range_text(m)}")
    bad = (
        not math.isfinite(v)
        or (v <= m["lo"] if m["lo_open"] else v < m["lo"])
        or (v >= m["hi"] if m["hi_open"] else v > m["hi"])
    )
    if bad:
        raise ValueError(
            f"parameter {name}={show(value)} is out of range; allowed range {_range_text(m)}"
        )
    return v


#: per Params class: (validated fields as (name, metadata), init field names),
#: worked out once (``dataclasses.fields`` was a third of a design point's cost)
_FIELDS: dict[type, tuple[tuple[tuple[str, Mapping[str, Any]], ...], frozenset[str]]] = {}


def _fields_of(cls: type) -> tuple[tuple[tuple[str, Mapping[str, Any]], ...], frozenset[str]]:
    hit = _FIELDS.get(cls)
    if hit is None:
        fs = fields(cls)
        hit = _FIELDS[cls] = (
            tuple((f.name, f.metadata) for f in fs if "unit" in f.metadata),
            frozenset(f.name for f in fs if f.init),
        )
    return hit


@dataclass(frozen=True)
class Params:
    """Base class: float fields validated against their metadata."""

    def __post_init__(self):
        for name, m in _fields_of(type(self))[0]:
            object.__setattr__(self, name, check_value(name, getattr(self, name), m))
        self._check()

    def _check(self):
        """Cross-field checks; subclasses override."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = ""):
        """Build from a mapping, rejecting unknown keys by name."""
        known = {f.name for f in fields(cls) if f.init}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {', '.join(clip(u, 60) for u in unknown)}{where}; "
                f"allowed: {', '.join(sorted(known))}"
            )
        return cls(**dict(data))

    def replace(self, **changes):
        """Copy with some fields changed: the changed fields are checked against
        their ranges, then the cross-field rules of the whole set (the others
        were checked when this set was made, and a frozen set keeps them)."""
        cls = type(self)
        checked, known = _fields_of(cls)
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {', '.join(clip(u, 60) for u in unknown)} for "
                f"{cls.__name__}; allowed: {', '.join(sorted(known))}"
            )
        # a study's design point is a replace: __init__ re-checking every field
        # was ~20 us of its ~30.  Field order, as __post_init__: the same error
        # for the same changes.
        new = object.__new__(cls)
        new.__dict__.update({n: self.__dict__[n] for n in known}, **changes)  # fields only
        for name, m in checked:
            if name in changes:
                object.__setattr__(new, name, check_value(name, changes[name], m))
        new._check()
        return new

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}

    @classmethod
    def describe(cls) -> list[dict[str, Any]]:
        """One row per field: name, default, unit, range, source, doc."""
        rows = []
        for f in fields(cls):
            if "unit" in f.metadata:
                m = f.metadata
                rows.append(
                    dict(
                        name=f.name,
                        default=f.default,
                        unit=m["unit"],
                        range=_range_text(m),
                        source=m["source"],
                        doc=m["doc"],
                    )
                )
        return rows

    @classmethod
    def table(cls) -> list[dict[str, Any]]:
        """Rows of :meth:`describe` plus any non-float fields (subclasses add them)."""
        return cls.describe()

    @classmethod
    def toml_comments(cls) -> dict[str, str]:
        """Comment per field for saved TOML: ``[unit] meaning; allowed range; provenance``."""
        out = {}
        for r in cls.table():
            rng = r["range"].removesuffix(r["unit"]).strip()
            out[r["name"]] = f"[{r['unit'] or '-'}] {r['doc']}; {rng}; {r['source']}"
        return out


def read_regular(path: str | PathLike, limit: int = MAX_TOML_BYTES, what: str = "config") -> bytes:
    """The bytes of a regular file (at most ``limit``), or ValueError naming it.

    A FIFO, device or socket is refused before it is opened (a FIFO would block
    in ``open()``), and again after (opened ``O_NONBLOCK``, so a file swapped
    for a FIFO in between cannot block either).
    """
    import os
    import stat

    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise ValueError(f"{what} file not found: {clip(p)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{clip(p)} is a directory, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(
            f"{clip(p)} is not a regular file ({_kind(st.st_mode)}); give a {what} file"
        )
    fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    with os.fdopen(fd, "rb") as fh:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise ValueError(
                f"{clip(p)} is not a regular file ({_kind(mode)}); give a {what} file"
            )
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{clip(p)} is larger than {limit // 2**20} MiB; not a {what} file")
    return data


def _kind(mode: int) -> str:
    import stat

    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):  # fmt: skip
        if test(mode):
            return name
    return "not a regular file"


#: the largest integer a float holds (TOML integers beyond it cannot be SI values)
_FLOAT_MAX = 2**1024 - 2**971


def _check_ints(data: Any, where: str, p: Path) -> None:
    """ValueError naming the key of an integer beyond the float range."""
    if isinstance(data, dict):
        for k, v in data.items():
            _check_ints(v, f"{where}.{k}" if where else str(k), p)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            _check_ints(v, f"{where}[{i}]", p)
    elif isinstance(data, int) and not isinstance(data, bool) and abs(data) > _FLOAT_MAX:
        raise ValueError(
            f"{clip(p)}: {clip(where)} = an integer of {len(str(data))} digits is beyond the "
            "float range (|x| <= 1.8e308)"
        )


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing, oversized, non-regular or malformed file raises
    ValueError naming it (also for non-UTF-8 bytes, nesting too deep for the parser
    and integers beyond the float range, named by key).  A UTF-8 byte-order mark
    is skipped."""
    if not isinstance(path, (str, PathLike)):
        raise TypeError(f"path={clip(repr(path))} must be a file path (str or os.PathLike)")
    p = Path(path)
    data = read_regular(p, MAX_TOML_BYTES, "TOML")
    data = data.removeprefix(b"\xef\xbb\xbf")  # editors on Windows write one
    try:
        out = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{clip(p)} is not UTF-8 text (byte {exc.start}); TOML files must be UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"malformed TOML in {clip(p)}: {clip(exc)}") from None
    except RecursionError:
        raise ValueError(f"{clip(p)}: TOML nested too deeply to parse") from None
    except ValueError as exc:  # Python's limit on digits of an integer literal
        raise ValueError(f"malformed TOML in {clip(p)}: {clip(exc, 120)}") from None
    _check_ints(out, "", p)
    return out


def dumps_toml(data: Mapping[str, Any]) -> str:
    import tomli_w

    return tomli_w.dumps(dict(data))


def read_table(path: str | Path, name: str, *, bare_ok: bool = False) -> dict[str, Any]:
    """The ``[name]`` table of a TOML file (or the whole file if ``bare_ok``)."""
    data = load_toml(path)
    table = data.get(name, data if bare_ok else None)
    if not isinstance(table, dict):
        raise ValueError(
            f"{path}: no [{name}] table of key = value pairs (see docs/eha.md for the format)"
        )
    return table


def _toml_float(v: float) -> str:
    """Shortest exact TOML float: ``2e7`` rather than ``20000000.0``."""
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    text = repr(v)
    if v != 0.0 and not 1e-3 <= abs(v) < 1e5:
        for digits in range(17):
            e = f"{v:.{digits}e}"
            if float(e) == v:
                mant, exp = e.split("e")
                text = f"{mant}e{int(exp)}"
                break
    return text


def toml_value(v: Any) -> str:
    """One TOML value on one line (arrays inline, floats shortest exact)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _toml_float(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    return dumps_toml({"v": v})[4:].strip()  # strings: tomli_w's quoting


def write_table(
    name: str,
    data: Mapping[str, Any],
    path: str | Path | None = None,
    force: bool = False,
    *,
    comments: Mapping[str, str] | None = None,
    header: str = "",
) -> str:
    """TOML text of one ``[name]`` table; written atomically to ``path`` if given
    (an existing file needs ``force``).

    ``comments`` (key -> text) go after the values as ``# text``, aligned;
    ``header`` (lines) goes above the table as comment lines.
    """
    comments = comments or {}
    rows = [(f"{k} = {toml_value(v)}", comments.get(k, "")) for k, v in data.items()]
    width = min(44, max((len(a) for a, c in rows if c), default=0))
    lines = [f"# {h}".rstrip() for h in header.splitlines()] + [f"[{name}]"]
    lines += [f"{a:<{width}}  # {c}" if c else a for a, c in rows]
    text = "\n".join(lines) + "\n"
    if path is not None:
        from .io import write_text

        write_text(path, text, force=force)
    return text
