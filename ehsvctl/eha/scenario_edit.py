"""The bench's common scenario edits (:meth:`Scenario.edit`).

The seed's sequence has a recognisable shape: a supply level with one drop,
a load switched on once, a few command steps.  The edits change those
numbers and keep the rest; a timeline of another shape (or a sampled series)
is refused with a message saying so, rather than guessed at.  Messages start
with the argument they are about (``psr_drop=...``), so the command line can
re-spell it as its option.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._params import finite_number, toml_value
from .._warn import warn
from ..errors import ScenarioWarning
from .timeline import SIGNALS, _timeline

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = ["edit", "SEED_DROP_WINDOW"]

#: Drop window used when a drop is added to a timeline without one [s].
SEED_DROP_WINDOW = (0.35, 0.45)


_number = finite_number


def _mpa(p: float) -> str:
    return f"{p * 1e-6:g} MPa"


def _text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else toml_value(v) if isinstance(v, tuple) else repr(v)


def _given(**kw) -> str:
    return ", ".join(f"{k}={_text(v)}" for k, v in kw.items() if v is not None)


def edit(
    sc: Scenario,
    *,
    psr=None,
    psr_drop=None,
    drop_window=None,
    load=None,
    load_onset=None,
    com=None,
    t_end=None,
) -> Scenario:
    """Copy of ``sc`` with the bench's common inputs changed (None: unchanged).

    ``Scenario.edit`` calls this.

    Parameters
    ----------
    psr : float, optional
        Supply-return pressure level P_SR [Pa], > 0.
    psr_drop : float, optional
        Depth of the supply drop [Pa], in [0, psr); 0 removes the drop.
    drop_window : (float, float), optional
        Start and end of the supply drop [s], 0 < start < end, start < t_end.
    load : float, optional
        External load F_R after its onset [N] (+ opposes motion toward +x).
    load_onset : float, optional
        Time the load is applied [s], in [0, t_end); 0: from the start.
    com : sequence of (t, x), optional
        Position command steps [s, m]; the first at t = 0.
    t_end : float, optional
        End of the run [s], > 0.

    The supply and load edits need step timelines of the bench's shape (a
    level with at most one drop; zero then one step) and keep their other
    values.  Where a timeline has none: the seed's drop window
    (0.35-0.45 s) and a load from t = 0.

    Returns
    -------
    Scenario
        Named after this one plus the changes, e.g. ``"seed section 7,
        P_SR 20 MPa, drop 10 MPa 0.35-0.45 s"``.
    """
    changes = []
    modes = dict(zip(SIGNALS, sc.interp, strict=True))
    t_end_new = sc.t_end
    if t_end is not None:
        t_end_new = _number("t_end", t_end, "s")
        if t_end_new <= 0:
            raise ValueError(f"t_end={t_end!r} s is out of range; allowed range (0, inf) s")
        changes.append(f"t_end {t_end_new:g} s")
    lines: dict[str, Any] = {n: getattr(sc, n) for n in SIGNALS}
    if com is not None:
        try:
            lines["com"] = _timeline("com", com, "step")
        except ValueError as exc:
            raise ValueError(f"com={com!r}: {exc}") from None
        modes["com"] = "step"
        changes.append("Com " + ", ".join(f"{1e3 * x:g} mm at {t:g} s" for t, x in lines["com"]))
    if load is not None or load_onset is not None:
        if modes["load"] != "step":
            raise ValueError(f"{_given(load=load, load_onset=load_onset)} needs a step load")
        lines["load"], text = _edit_load(sc.load, load, load_onset, t_end_new)
        changes.append(text)
    if psr is not None or psr_drop is not None or drop_window is not None:
        if modes["psr"] != "step":
            given = _given(psr=psr, psr_drop=psr_drop, drop_window=drop_window)
            raise ValueError(f"{given} needs a step supply timeline")
        lines["psr"], text = _edit_supply(sc.psr, psr, psr_drop, drop_window, t_end_new)
        changes.append(text)
    name = ", ".join([sc.label, *changes]) if changes else sc.name
    interp = (modes["com"], modes["load"], modes["psr"])
    # the scenario's own class: this module does not import the one it edits
    return type(sc)(**lines, t_end=t_end_new, x0=sc.x0, interp=interp, name=name)


def _edit_supply(line, level, depth, window, t_end):
    """(timeline, description) of a supply level with at most one drop."""
    vals = [v for _, v in line]
    base: tuple[float, float, tuple[float, float] | None]
    if len(line) == 1:
        base = (vals[0], 0.0, None)
    elif len(line) == 3 and vals[0] == vals[2] and vals[1] < vals[0]:
        base = (vals[0], vals[0] - vals[1], (line[1][0], line[2][0]))
    else:
        raise ValueError(
            f"{_given(psr=level, psr_drop=depth, drop_window=window)} needs a supply "
            f"timeline that is a level with at most one drop; this one is "
            f"{toml_value(line)} Pa"
        )
    lev = base[0] if level is None else _number("psr", level, "Pa")
    if lev <= 0:
        raise ValueError(f"psr={level!r} Pa is out of range; allowed range (0, inf) Pa")
    d = base[1] if depth is None else _number("psr_drop", depth, "Pa")
    if not 0.0 <= d < lev:
        raise ValueError(
            f"psr_drop={d:g} Pa is out of range; allowed range [0, {lev:g}) Pa, "
            "below the supply level"
        )
    if window is not None:
        try:
            w = tuple(_number("drop_window", t, "s") for t in window)
        except TypeError:
            raise ValueError(f"drop_window={window!r} must be (start, end) in s") from None
        if len(w) != 2 or not 0.0 < w[0] < w[1]:
            raise ValueError(f"drop_window={window!r} s; allowed: 0 < start < end")
    else:
        w = base[2] or SEED_DROP_WINDOW
    if (depth is not None or window is not None) and d > 0 and not w[0] < t_end:
        raise ValueError(f"drop_window={w!r} s starts after the end of the run ({t_end:g} s)")
    if d == 0:
        return ((0.0, lev),), f"P_SR {_mpa(lev)}, no drop"
    out = ((0.0, lev), (w[0], lev - d), (w[1], lev))
    return out, f"P_SR {_mpa(lev)}, drop {_mpa(d)} {w[0]:g}-{w[1]:g} s"


def _edit_load(line, level, onset, t_end):
    """(timeline, description) of a load applied in one step."""
    if len(line) == 1:
        base = (line[0][1], 0.0)
    elif len(line) == 2 and line[0][1] == 0.0:
        base = (line[1][1], line[1][0])
    else:
        raise ValueError(
            f"{_given(load=level, load_onset=onset)} needs a load timeline that is zero "
            f"then one step; this one is {toml_value(line)} N"
        )
    f = base[0] if level is None else _number("load", level, "N")
    t_on = base[1] if onset is None else _number("load_onset", onset, "s")
    if onset is not None and not 0.0 <= t_on < t_end:
        raise ValueError(
            f"load_onset={t_on:g} s is out of range; allowed range [0, {t_end:g}) s, "
            "before the end of the run"
        )
    if f != 0.0 and t_on >= t_end:
        warn(
            f"load={f:g} N is applied at {t_on:g} s, after the end of the run "
            f"({t_end:g} s): it never acts",
            ScenarioWarning,
        )
    if f == 0.0:
        return ((0.0, 0.0),), "no load"
    text = f"load {f * 1e-3:g} kN" + (f" from {t_on:g} s" if t_on > 0 else "")
    if t_on == 0.0:
        return ((0.0, f),), text
    return ((0.0, 0.0), (t_on, f)), text
