"""Figures of the EHA test bench (seed Figures 7-9).

* :func:`plot_bench`: one panel of x_J per model with the command and HF's
  x_J, plus the load and supply timelines (the seed's Figures 7-8 layout).
* :func:`plot_signals`: every scored signal (x, v, xs, p12) of every model
  against HF, one row per model, with the panel's NRMSE.
* :func:`plot_nrmse`: grouped bars of NRMSE% per model and signal (Figure 9).

Data stay SI; only the axes convert (mm, MPa, kN), each labelled.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence

import numpy as np

from .metrics import NRMSE_SIGNALS

__all__ = ["plot_bench", "plot_signals", "plot_nrmse", "COLORS", "SIGNAL_LABELS", "REFERENCE"]

#: The reference model every other model is scored against.
REFERENCE = "HF"
COLORS = {
    "linear": "tab:purple",
    "A": "tab:red",
    "C1": "tab:orange",
    "C2": "tab:olive",
    "C3": "tab:green",
    "C5": "tab:blue",
    "C5LQ": "tab:cyan",
    "HF": "black",
}
#: CSV signal name -> (meaning, display scale, display unit).
SIGNAL_LABELS = {
    "x": ("jack position x_J", 1e3, "mm"),
    "v": ("jack velocity dx_J/dt", 1e3, "mm/s"),
    "xs": ("spool position x_S", 1e3, "mm"),
    "p12": ("load pressure P12", 1e-6, "MPa"),
}
_FONT = 9  # legends and panel titles: legible at the written size (100 dpi)
#: How the scores are normalised (figure notes; see :func:`ehsvctl.nrmse`).
NRMSE_NOTE = "NRMSE = 100 RMS(y - y_HF) / (max y_HF - min y_HF), whole run"


def _models(trajectories, models):
    present = list(dict.fromkeys(trajectories["model"]))
    models = present if models is None else list(models)
    bad = [m for m in models if m not in present]
    if bad:
        raise ValueError(
            f"model(s) {', '.join(bad)} not in trajectories; present: {', '.join(present)}"
        )
    return models, dict(tuple(trajectories.groupby("model", sort=False)))


def plot_bench(
    trajectories, models: Sequence[str] | None = None, ncols: int = 3, title: str | None = None
):
    """One panel per model (Com, x_J, HF's x_J in mm) plus F_R and P_SR panels.

    Parameters
    ----------
    trajectories : pandas.DataFrame
        Tidy bench table (see :class:`ehsvctl.BenchResult`).
    models : sequence of str, optional
        Panels to draw (default: every model in the table, HF last).
    ncols : int
        Panels per row.
    title : str, optional
        Figure title (e.g. naming the scenario and the parameter file).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    models, by = _models(trajectories, models)
    ref = by.get(REFERENCE)
    n = len(models) + 2
    ncols = max(1, min(int(ncols), n))
    nrows = math.ceil(n / ncols)
    width = 3.8 * ncols
    # wrap the title to the figure (~11 characters per inch at 10 pt)
    title = "\n".join(textwrap.fill(t, int(11 * width)) for t in (title or "").splitlines())
    lines = title.count("\n") + 1 if title else 0
    height = 2.7 * nrows + 0.2 * lines
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height), sharex=True, squeeze=False)
    # fixed margins in inches: constrained layout doubles the drawing time
    fig.subplots_adjust(
        left=0.65 / width,
        right=1 - 0.12 / width,
        bottom=0.5 / height,
        top=1 - (0.35 + 0.2 * lines + (0.15 if lines else 0.0)) / height,
        hspace=0.45,
        wspace=0.28,
    )
    flat = list(axes.ravel())
    for ax, m in zip(flat, models, strict=False):
        g = by[m]
        t = g["t"].to_numpy()
        ax.plot(t, 1e3 * g["com"].to_numpy(), "k--", lw=0.9, label="Com")
        if ref is not None and m != REFERENCE:
            ax.plot(ref["t"], 1e3 * ref["x"].to_numpy(), color="0.6", lw=1.8, label="HF")
        ax.plot(t, 1e3 * g["x"].to_numpy(), color=COLORS.get(m, "tab:blue"), lw=1.2, label=m)
        ax.set_title(f"model {m}", fontsize=_FONT + 1)
        ax.set_ylabel("x_J [mm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=_FONT, loc="best")
    g = by[models[0]]
    t = g["t"].to_numpy()
    ax_f, ax_p = flat[len(models)], flat[len(models) + 1]
    ax_f.plot(t, 1e-3 * g["load"].to_numpy(), color="tab:brown")
    ax_f.set_ylabel("F_R [kN]")
    ax_f.set_title("load (+ opposes extension)", fontsize=_FONT + 1)
    ax_p.plot(t, 1e-6 * g["psr"].to_numpy(), color="tab:cyan")
    ax_p.set_ylabel("P_SR [MPa]")
    ax_p.set_title("supply-return pressure", fontsize=_FONT + 1)
    for ax in (ax_f, ax_p):
        ax.grid(alpha=0.3)
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in flat[:n]:
        ax.tick_params(labelbottom=True, labelsize=8)
    for ax in flat[n - ncols : n]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=_FONT + 1)
    return fig


def plot_signals(
    trajectories, scores=None, models: Sequence[str] | None = None, title: str | None = None
):
    """Every scored signal against HF: one row per model, one column per signal.

    Parameters
    ----------
    trajectories : pandas.DataFrame
        Tidy bench table (see :class:`ehsvctl.BenchResult`), HF included.
    scores : pandas.DataFrame, optional
        ``model, signal, nrmse_pct`` (``BenchResult.nrmse``): each panel
        shows its score.
    models : sequence of str, optional
        Rows (default: every model but HF, in table order).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    models, by = _models(trajectories, models)
    if REFERENCE not in by:
        raise ValueError(f"trajectories lack the reference model {REFERENCE}")
    models = [m for m in models if m != REFERENCE] or [REFERENCE]
    ref = by[REFERENCE]
    score = {} if scores is None else scores.set_index(["model", "signal"])["nrmse_pct"]
    nrows, ncols = len(models), len(NRMSE_SIGNALS)
    height = 1.9 * nrows + 1.5
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(3.4 * ncols, height), sharex=True, squeeze=False
    )
    # fixed margins: constrained layout costs ~2 s on 24 panels
    fig.subplots_adjust(
        left=0.07, right=0.99, bottom=0.5 / height, top=1 - 1.2 / height, hspace=0.2, wspace=0.25
    )
    for r, m in enumerate(models):
        g = by[m]
        for c, s in enumerate(NRMSE_SIGNALS):
            ax = axes[r, c]
            what, k, unit = SIGNAL_LABELS[s]
            if s == "x":
                ax.plot(g["t"], k * g["com"].to_numpy(), "k--", lw=0.8, label="Com")
            if m != REFERENCE:
                ax.plot(ref["t"], k * ref[s].to_numpy(), color="0.6", lw=1.8, label="HF")
            ax.plot(g["t"], k * g[s].to_numpy(), color=COLORS.get(m, "tab:blue"), lw=1.0, label=m)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if (m, s) in score:
                ax.text(
                    0.98,
                    0.95,
                    f"NRMSE {score[(m, s)]:.1f} %",
                    transform=ax.transAxes,
                    ha="right",
                    va="top",
                    fontsize=8,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.8", alpha=0.85),
                )
            if r == 0:
                ax.set_title(f"{s}: {what} [{unit}]", fontsize=_FONT + 1)
            if c == 0:
                ax.set_ylabel(
                    f"{m}\n[{unit}]", fontsize=_FONT + 2, color=COLORS.get(m, "tab:blue")
                )
            else:
                ax.set_ylabel(f"[{unit}]", fontsize=8)
            if r == nrows - 1:
                ax.set_xlabel("time [s]")
    # one key for every panel instead of legends that would hide curves
    fig.suptitle(
        (title + "\n" if title else "")
        + "every scored signal against HF: grey HF (reference), colour the row's model, "
        f"dashed Com\n{NRMSE_NOTE}",
        fontsize=_FONT + 1,
    )
    return fig


def plot_nrmse(scores, title: str | None = None):
    """Seed Figure 9: grouped bar chart of NRMSE% per model for each signal.

    Legend entries are the signal names of ``nrmse.csv`` with their meaning;
    the subtitle states the normalisation.  The y axis is logarithmic when
    the scores span more than two decades, so small differences between good
    models stay readable.
    """
    import matplotlib.pyplot as plt

    models = list(dict.fromkeys(scores["model"]))
    signals = [s for s in NRMSE_SIGNALS if s in set(scores["signal"])]
    w = 0.8 / max(1, len(signals))
    fig, ax = plt.subplots(figsize=(8.0, 4.2), layout="constrained")
    pos = np.arange(len(models))
    vals = scores.set_index(["model", "signal"])["nrmse_pct"]
    for k, s in enumerate(signals):
        y = [float(vals.get((m, s), np.nan)) for m in models]
        label = f"{s}: {SIGNAL_LABELS[s][0]}" if s in SIGNAL_LABELS else s
        bars = ax.bar(pos + (k - (len(signals) - 1) / 2) * w, y, w, label=label)
        ax.bar_label(bars, fmt="%.1f", fontsize=7, padding=1)
    v = scores["nrmse_pct"].to_numpy()
    v = v[v > 0]
    if v.size and v.max() / v.min() > 100:
        ax.set_yscale("log")
    ax.set_xticks(pos, models)
    ax.set_xlabel("valve model")
    ax.set_ylabel("NRMSE vs HF [%]")
    head = "Normalised RMS error against HF (seed Figure 9)"
    ax.set_title(f"{title or head}\n{NRMSE_NOTE}", fontsize=_FONT)
    ax.grid(axis="y", alpha=0.3)
    ax.set_ylim(top=ax.get_ylim()[1] * (3 if ax.get_yscale() == "log" else 1.15))
    ax.legend(fontsize=8, ncols=2, loc="upper right", title="signal (nrmse.csv)")
    return fig
