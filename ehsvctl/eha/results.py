"""Simulation result: time, named signals (SI), solver statistics, plot."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._repr import html_table, si

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure


__all__ = ["SimResult", "COLUMNS", "UNITS"]

#: Columns of :meth:`SimResult.to_pandas` (SI units).
COLUMNS = ("t", "com", "x", "v", "xs", "p12", "q", "i", "psr", "load")
#: SI unit of every signal (CSV unit lines, reprs).
UNITS = {
    "t": "s",
    "com": "m",
    "x": "m",
    "v": "m/s",
    "xs": "m",
    "p12": "Pa",
    "q": "m^3/s",
    "i": "A",
    "psr": "Pa",
    "load": "N",
    "i_f": "A",
    "vs": "m/s",
    "x_load": "m",
    "f_fric": "N",
    "p1": "Pa",
    "p2": "Pa",
}


@dataclass
class SimResult:
    """Trajectories of one EHA simulation.

    Attributes
    ----------
    t : ndarray
        Output times [s].
    signals : dict of ndarray
        ``com, load, psr`` (inputs) and ``x, v, xs, p12, q, i, i_f, x_load,
        f_fric`` (plus the absolute chamber pressures ``p1, p2`` of every
        compressible run), SI units.
    model : str
        Valve-law name.
    stats : dict
        Solver name and counters (``nsteps``, ``nfevals``, ``netfails``, ...),
        ``wall_time`` of the integration and ``build_time`` (0 when cached).
    """

    t: np.ndarray
    signals: dict
    model: str
    stats: dict = field(default_factory=dict)
    params: object = None
    scenario: object = None
    #: why the result leaves the physically valid region (empty: valid);
    #: see :mod:`ehsvctl.plausibility`
    invalid: tuple = ()

    @property
    def valid(self) -> bool:
        """True unless a plausibility check flagged the result (``invalid``)."""
        return not self.invalid

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(
                f"no signal {name!r}; available: {', '.join(['t', *self.signals])}"
            ) from None

    def __getattr__(self, name):
        sig = self.__dict__.get("signals")
        if sig is not None and name in sig:
            return sig[name]
        raise AttributeError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.signals)

    def _summary_rows(self) -> Iterator[tuple[str, str, str, str, str]]:
        for n in COLUMNS[1:]:
            y = self.signals.get(n)
            if y is not None and len(y):
                u = UNITS.get(n, "")
                yield n, u, si(np.min(y), u), si(np.max(y), u), si(y[-1], u)

    def __repr__(self) -> str:
        st = self.stats or {}
        n = len(self.t)
        span = f"{n} samples, t {si(self.t[0], 's')} to {si(self.t[-1], 's')}" if n else "empty"
        ranges = "; ".join(
            f"{name} {lo} to {hi}"
            for name, _, lo, hi, _ in self._summary_rows()
            if name in ("x", "xs", "p12")
        )
        solver = st.get("solver", "?")
        steps = st.get("nsteps")
        wall = st.get("wall_time")
        run = ", ".join(
            filter(
                None,
                [
                    solver,
                    f"{steps} steps" if steps else "",
                    si(wall, "s") if wall is not None else "",
                ],
            )
        )
        return f"<SimResult {self.model}: {span}; {ranges}; {run}>"

    def _repr_html_(self) -> str:
        rows = list(self._summary_rows())
        cap = f"SimResult {self.model}: {len(self.t)} samples to t = {si(self.t[-1], 's')}"
        return html_table(rows, ("signal", "unit", "min", "max", "final"), cap)

    def to_pandas(self, extra: bool = False) -> pd.DataFrame:
        """DataFrame with columns ``t,com,x,v,xs,p12,q,i,psr,load`` (SI).

        ``extra=True`` appends the other signals (``i_f``, ``x_load``, ...).
        """
        import pandas as pd

        cols = {"t": self.t}
        cols.update({n: self.signals[n] for n in COLUMNS[1:]})
        if extra:
            cols.update({n: s for n, s in self.signals.items() if n not in cols})
        return pd.DataFrame(cols)

    def plot(self, axes: Any = None, label: str | None = None) -> Figure:
        """Four panels: x_J and Com [mm], x_S [mm], P12 and P_SR [MPa], F_R [kN].

        Returns the figure.  Pass the ``axes`` of a previous call to overlay
        several models.
        """
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7, 8))
        else:
            fig = axes[0].figure
        label = label or self.model
        ax = axes[0]
        ax.plot(self.t, 1e3 * self["x"], label=f"x_J {label}")
        if not any(line.get_label() == "Com" for line in ax.lines):
            ax.plot(self.t, 1e3 * self["com"], "k--", lw=0.8, label="Com")
        ax.set_ylabel("x_J [mm]")
        axes[1].plot(self.t, 1e3 * self["xs"], label=label)
        axes[1].set_ylabel("x_S [mm]")
        axes[2].plot(self.t, 1e-6 * self["p12"], label=f"P12 {label}")
        if not any(line.get_label() == "P_SR" for line in axes[2].lines):
            axes[2].plot(self.t, 1e-6 * self["psr"], "k--", lw=0.8, label="P_SR")
        axes[2].set_ylabel("P12, P_SR [MPa]")
        axes[3].plot(self.t, 1e-3 * self["load"], "k", lw=0.8)
        axes[3].set_ylabel("F_R [kN]")
        axes[3].set_xlabel("t [s]")
        for a in axes:
            a.grid(True, alpha=0.3)
        for a in axes[:3:2]:  # x_J with Com, P12 with P_SR
            a.legend(loc="best", fontsize="small")
        fig.tight_layout()
        return fig
