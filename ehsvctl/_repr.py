"""Short, unit-bearing text for result reprs and notebook tables.

Values are SI; reprs show them with an SI prefix where one reads better
(``20 MPa``, ``-0.232 mm``), always with the unit.
"""

from __future__ import annotations

import html
import math

__all__ = ["si", "html_table"]

# units that take a prefix, and the prefixes tried (largest first)
_PREFIXABLE = {"m", "Pa", "N", "A", "s", "m/s", "W"}
_PREFIXES = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"))
_NO_BIG = {"m", "s", "m/s", "A"}  # no km or ks: mm and ms read better beside them


def si(value, unit: str = "", digits: int = 4) -> str:
    """``value`` (SI) as text with ``unit``: ``si(2e7, "Pa") == "20 MPa"``.

    Non-finite values print as ``inf``/``nan``; units outside the prefixable
    set (``rad/s``, ``dB``, ``m^3/s`` ...) keep ``digits`` significant digits.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f"{value} {unit}".strip()
    if not math.isfinite(v) or v == 0.0 or unit not in _PREFIXABLE:
        return f"{v:.{digits}g} {unit}".strip()
    for scale, prefix in _PREFIXES:
        if scale > 1.0 and unit in _NO_BIG:
            continue
        if abs(v) >= scale * 0.9999:
            return f"{v / scale:.{digits}g} {prefix}{unit}"
    return f"{v:.{digits}g} {unit}"  # below nano: round-off, shown as it is


def html_table(rows, header, caption: str = "") -> str:
    """A small HTML table (notebook ``_repr_html_``) from rows of cells."""
    esc = html.escape
    head = "".join(f"<th>{esc(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
