"""Pressure-flow-spool position maps P12 = f(x_S, Q_J) (seed Figure 6).

One panel per valve law: P12 against x_S for a symmetric family of flows Q_J,
on common scales, at one supply pressure.  Data stay SI (tidy DataFrame);
only the figure converts to mm, MPa and L/min.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .plausibility import check_psr
from .valves import VALVE_MODELS, check_models, law_class
from .valves import valve as make_valve

if TYPE_CHECKING:
    from collections.abc import Iterable

    import pandas as pd
    from matplotlib.figure import Figure

    from ._typing import ArrayLike


__all__ = ["pressure_flow_map", "PressureFlowMap", "SEED_Q_FAMILY_LPM", "SEED_XS_RANGE"]

#: Flow family of the maps [L/min].  +-3 L/min puts the closed-valve water
#: hammer of the seed's parameters at G_PQ Q / (1 + G_PQ C_Lk) = 32 MPa, well
#: above P_SR = 20 MPa, while +-1 L/min stays below it (both regimes show).
SEED_Q_FAMILY_LPM = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
#: Spool range of the maps [m]: +-3 x_SS of the seed (x_SS = 0.1 mm).
SEED_XS_RANGE = 3e-4
_LPM = 6e4


#: Points of the (q, x_S) grid of one law at most, checked before anything is
#: computed (8 bytes each, ~80 MB per law); each axis at most MAX_N, as characterise's.
MAX_GRID = 10**7


def _check_grid(name, values, unit):
    from .characterise import MAX_N

    if np.size(values) > MAX_N:  # before a float copy of a huge input
        raise ValueError(f"{name} has {np.size(values)} values; allowed at most {MAX_N}")
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence of {unit} values")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf; allowed: finite values in {unit}")
    return a


@dataclass(frozen=True)
class PressureFlowMap:
    """P12 maps of several valve laws.

    Attributes
    ----------
    models : tuple of str
    psr : float
        Supply-return pressure [Pa].
    xs : ndarray
        Spool positions [m].
    q : ndarray
        Flow family Q_J [m^3/s].
    p12 : dict
        Model name -> array (len(q), len(xs)) of P12 [Pa].
    """

    models: tuple
    psr: float
    xs: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    p12: dict = field(repr=False)

    def to_pandas(self) -> pd.DataFrame:
        """Tidy table, columns ``model, xs, q, psr, p12`` (SI)."""
        import pandas as pd

        xx, qq = np.meshgrid(self.xs, self.q)
        frames = [
            pd.DataFrame(
                dict(model=m, xs=xx.ravel(), q=qq.ravel(), psr=self.psr, p12=self.p12[m].ravel())
            )
            for m in self.models
        ]
        return pd.concat(frames, ignore_index=True)

    def plot(self, clip: float | None = 40e6, ncols: int = 4) -> Figure:
        """One panel per model, common axes, legend Q_J [L/min].

        ``clip`` [Pa] limits the displayed P12 range (the data are not
        changed); the figure says so when some curve leaves that range.
        """
        import matplotlib.pyplot as plt

        n = len(self.models)
        ncols = min(ncols, n)
        nrows = -(-n // ncols)
        full = n == nrows * ncols  # no spare panel: legend and note go outside
        # one or two panels get more room, so the title and legend fit beside them
        w, h = (3.1, 2.7) if n > 2 else (4.2, 3.4)
        fig, axes = plt.subplots(
            nrows,
            ncols,
            figsize=(w * ncols + (1.3 if full else 0.0), h * nrows + 0.4),
            sharex=True,
            sharey=True,
            squeeze=False,
            layout="constrained",
        )
        colors = plt.cm.coolwarm(np.linspace(0, 1, len(self.q)))
        pmax = max(float(np.max(np.abs(v))) for v in self.p12.values())
        lim = pmax if clip is None else min(clip, pmax)
        for ax, m in zip(axes.flat, self.models, strict=False):
            for c, qv, row in zip(colors, self.q, self.p12[m], strict=True):
                ax.plot(
                    self.xs * 1e3,
                    row * 1e-6,
                    color=c if qv else "k",
                    lw=1.2,
                    label=f"{qv * _LPM:+g}" if qv else "0",
                )
            for s in (1, -1):
                ax.axhline(s * self.psr * 1e-6, color="k", ls=":", lw=0.8)
            ax.set_title(m, fontsize=10)
            ax.grid(alpha=0.3)
        for ax in axes.flat[n:]:
            ax.axis("off")
        axes[0, 0].set_ylim(-1.05 * lim * 1e-6, 1.05 * lim * 1e-6)
        axes[0, 0].set_xlim(self.xs[0] * 1e3, self.xs[-1] * 1e3)
        for ax in axes[-1, :]:
            ax.set_xlabel("x_S [mm]")
        for ax in axes[:, 0]:
            ax.set_ylabel("P12 [MPa]")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        note = f"P_SR = {self.psr * 1e-6:g} MPa (dotted: +-P_SR)"
        if clip is not None and pmax > clip:
            note += f"\ndisplay clipped at +-{clip * 1e-6:g} MPa"
        if not full:
            spare = axes.flat[n]
            spare.legend(
                handles, labels, title="Q_J [L/min]", loc="upper left", fontsize=8, ncols=2
            )
            spare.text(0.0, 0.05, note, transform=spare.transAxes, fontsize=8)
        else:
            fig.legend(
                handles, labels, title="Q_J [L/min]", loc="outside right center", fontsize=8
            )
        title = "Pressure-flow-spool position maps P12 = f(x_S, Q_J)"
        if full:
            title += "\n" + note.replace("\n", "; ")
        fig.suptitle(title, fontsize=9)
        return fig


def pressure_flow_map(
    models: Iterable[str] = VALVE_MODELS,
    psr: float = 20e6,
    xs: ArrayLike | None = None,
    q: ArrayLike | None = None,
    **params: Any,
) -> PressureFlowMap:
    """Compute P12 over a spool grid for a flow family, for several laws.

    Parameters
    ----------
    models : sequence of str
        Registry names (default: all seven, seed Figure 6 order).
    psr : float
        Supply-return pressure P_SR [Pa], finite and > 0.
    xs : array_like, optional
        Spool positions [m]; default 241 points over +-0.3 mm (+-3 x_SS).
    q : array_like, optional
        Flows Q_J [m^3/s]; default :data:`SEED_Q_FAMILY_LPM` converted to SI.
    **params
        Parameter overrides (e.g. ``xss``, ``gpq``, ``clk``, ``pvap``) applied to
        every law whose parameter set has that field; the seed's section 6
        values are the defaults.  A name no selected law knows raises
        ValueError.

    Returns
    -------
    PressureFlowMap
        ``.to_pandas()`` (tidy SI table) and ``.plot()``.

    Examples
    --------
    >>> import ehsvctl
    >>> m = ehsvctl.pressure_flow_map(["C5"], q=[0.0], xs=[0.0, 2e-4])
    >>> [round(float(v) / 1e6, 3) for v in m.p12["C5"][0]]
    [0.0, 18.622]
    """
    if isinstance(models, str):
        models = (models,)
    if not hasattr(models, "__iter__"):
        check_models(models, "models")  # TypeError naming it
    classes = [law_class(m) for m in models]  # unknown name -> ValueError
    models = check_models(models, "models")  # empty, repeated
    try:
        psr_f = float(psr)
    except (TypeError, ValueError):
        raise ValueError(f"psr={psr!r} is not a number; allowed range (0, inf) Pa") from None
    check_psr(psr_f, what="psr")  # vapour pressure < P_SR <= 51.7 MPa
    xs = (
        np.linspace(-SEED_XS_RANGE, SEED_XS_RANGE, 241)
        if xs is None
        else _check_grid("xs", xs, "m")
    )
    q = np.asarray(SEED_Q_FAMILY_LPM) / _LPM if q is None else _check_grid("q", q, "m^3/s")
    if xs.size * q.size > MAX_GRID:
        raise ValueError(
            f"xs x q = {xs.size} x {q.size} = {xs.size * q.size} points per law; allowed at "
            f"most {MAX_GRID:.0e}"
        )
    known = set().union(*({f.name for f in fields(c.Params)} for c in classes))
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for models "
            f"{', '.join(models)}; allowed: {', '.join(sorted(known))}"
        )
    out = {}
    for name, cls in zip(models, classes, strict=True):
        own = {f.name for f in fields(cls.Params)}
        law = make_valve(name, **{k: v for k, v in params.items() if k in own})
        out[name] = law.p12(xs[None, :], q[:, None], psr_f)
    return PressureFlowMap(models=models, psr=psr_f, xs=xs, q=q, p12=out)
