"""Study figures: sensitivity bars, factor-metric scatter matrix, Pareto front.

Values stay SI; axis labels carry the unit.  Log factors get log axes.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any

import numpy as np

from .. import plugins

__all__ = ["plot_indices", "plot_scatter", "plot_pareto", "figure_names", "write_figures"]

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "k")


def numeric_factors(spec) -> list[str]:
    """Factors with a numeric axis (not the categorical ones)."""
    return [f.name for f in spec.factors if not f.categorical]


def numeric_metrics(spec) -> list[str]:
    """Metrics with a numeric value (not the text ones)."""
    from .metrics import METRICS

    return [m for m in spec.metrics if METRICS[m].numeric]


def figure_names(spec) -> tuple[str, ...]:
    """Figures of a finished study: sensitivity bars and scatter matrix where
    there are numeric factors and metrics, the Pareto front with ``pareto``,
    then the plug-ins' (the twin's ROC with the monitor scores)."""
    out: tuple[str, ...] = ()
    metrics = numeric_metrics(spec)
    if metrics and (numeric_factors(spec) or spec.method in ("sobol", "morris")):
        out += ("indices.png",)
    if metrics and numeric_factors(spec):
        out += ("scatter.png",)
    if spec.pareto:
        out += ("pareto.png",)
    out += tuple(f"{k}.png" for p in plugins.plugins() for k in p.figures(spec))
    return out


#: the engine's figures, in the order they are drawn (the plug-ins' after them)
KINDS = ("indices", "scatter", "pareto")


def plot_kinds() -> dict[str, Any]:
    """Figure kind -> ``plot(result, **kw)``: the engine's, then the plug-ins'."""
    out: dict[str, Any] = {
        "scatter": plot_scatter,
        "indices": plot_indices,
        "pareto": plot_pareto,
    }
    for p in plugins.plugins():
        out.update(p.plots())
    return out


#: a log factor over at most this ratio is marked at 1, 2, 5 per decade (plain
#: text); a wider one gets matplotlib's decades, labelled with mathtext
LOG_125_SPAN = 100.0


def uses_mathtext(spec) -> bool:
    """Whether the scatter matrix labels a log axis with mathtext (``$10^{k}$``):
    a log factor spanning more than :data:`LOG_125_SPAN`."""
    return any(
        f.scale == "log" and f.lo is not None and f.hi > LOG_125_SPAN * f.lo for f in spec.factors
    )


def write_figures(result, folder, parallel: bool = False, meanwhile=None) -> None:
    """Draw the study's figures (:func:`figure_names`) into ``folder``.

    ``parallel`` (where there is ``fork``): a forked helper draws every other
    figure (each is ~0.2 s of drawing), inheriting the loaded matplotlib and
    the sensitivity table, which is computed once, first.  ``meanwhile``: a
    callable run before this process draws (while the helper draws).
    """
    from concurrent.futures import ProcessPoolExecutor

    from .._mpl import pyplot_for_files
    from ._fork import fork_context

    names = figure_names(result.spec)
    kinds = [k for k in (*KINDS, *plot_kinds()) if f"{k}.png" in names]
    kinds = list(dict.fromkeys(kinds))
    pyplot_for_files()
    if "indices" in kinds:
        result.sensitivity()
    ctx = fork_context() if parallel and len(kinds) > 1 else None
    with contextlib.ExitStack() as stack:
        theirs = None
        if ctx is not None:
            helper = stack.enter_context(ProcessPoolExecutor(max_workers=1, mp_context=ctx))
            theirs = helper.submit(_draw, result, kinds[1::2], folder)
            kinds = kinds[::2]
        if meanwhile is not None:
            meanwhile()
        _draw(result, kinds, folder)
        if theirs is not None:
            theirs.result()


def _draw(result, kinds, folder) -> None:
    from .._mpl import pyplot_for_files

    plt = pyplot_for_files()
    for kind in kinds:
        fig = result.plot(kind)
        fig.savefig(folder / f"{kind}.png", dpi=110)
        plt.close(fig)


def factor_unit(name: str, valves, spec=None) -> str:
    """SI unit of a factor (an EHAParams or valve-law field; 1 for a scenario
    multiplier; "-" for a categorical one; a plug-in's factor: its unit, such
    as a fault severity's)."""
    if name.startswith("scenario."):
        return "1"
    if name in plugins.categorical_names():
        return "-"
    for p in plugins.plugins():
        unit = p.factor_unit(name, spec)
        if unit is not None:
            return unit
    from ..eha import EHAParams
    from ..valves.registry import law_class

    classes: list[Any] = [EHAParams, *(law_class(v).Params for v in valves)]
    for cls in classes:
        for f in dataclasses.fields(cls):
            if f.name == name and "unit" in f.metadata:
                return f.metadata["unit"]
    return ""


def _label(name, unit):
    return f"{name} [{unit}]" if unit else name


def _metric_label(name):
    from .metrics import METRICS

    return _label(name, METRICS[name].unit)


def plot_scatter(result, factors=None, metrics=None, max_points: int = 5000):
    """Every metric (rows) against every factor (columns), one colour per law.

    A row shares its metric's axis and a column its factor's, labelled on the
    outer panels only; a log factor over two decades or less is marked at 1,
    2 and 5 per decade.
    """
    import matplotlib.pyplot as plt

    spec = result.spec
    factors = list(factors or numeric_factors(spec))
    metrics = list(metrics or numeric_metrics(spec))
    t = result.table[result.table["status"] == "ok"]
    if len(t) > max_points:  # a readable cloud, the same rows every time
        t = t.iloc[np.linspace(0, len(t) - 1, max_points).astype(int)]
    nr, nc = len(metrics), len(factors)
    # a fixed grid: constrained layout costs seconds per figure at 30+ panels
    fig, axes = plt.subplots(
        nr, nc, figsize=(2.3 * nc + 0.9, 1.7 * nr + 0.8), squeeze=False,
        sharex="col", sharey="row",
    )  # fmt: skip
    fig.subplots_adjust(
        left=0.75 / (2.3 * nc + 0.9) * 1.4,
        right=0.98,
        bottom=0.5 / (1.7 * nr + 0.8) * 1.3,
        top=1 - 0.55 / (1.7 * nr + 0.8),
        wspace=0.12,
        hspace=0.3,
    )
    logs = {f.name for f in spec.factors if f.scale == "log"}
    for j, f in enumerate(factors):
        for i, m in enumerate(metrics):
            ax = axes[i, j]
            for c, law in zip(_COLORS, spec.valves, strict=False):
                g = t[t["valve"] == law]
                ax.scatter(g[f], g[m], s=4, alpha=0.5, color=c, label=law, linewidths=0)
            ax.grid(True, alpha=0.3)
        top = axes[0, j]  # the column's shared axis
        if f in logs:
            top.set_xscale("log")
            x = t[f].to_numpy(float)
            if len(x) and x.min() > 0 and x.max() <= LOG_125_SPAN * x.min():
                _log_ticks(top.xaxis)  # else matplotlib's decades read well
        else:
            top.locator_params(axis="x", nbins=4)
        axes[-1, j].set_xlabel(_label(f, factor_unit(f, spec.valves, spec)), fontsize=8)
    for i, m in enumerate(metrics):
        axes[i, 0].locator_params(axis="y", nbins=4)
        axes[i, 0].set_ylabel(_metric_label(m), fontsize=8)
    for ax in axes.flat:
        ax.tick_params(which="both", labelsize=7)
        ax.xaxis.get_offset_text().set_fontsize(7)
        ax.yaxis.get_offset_text().set_fontsize(7)
    if len(spec.valves) > 1:
        axes[0, -1].legend(fontsize=7, markerscale=3)
    fig.suptitle(f"{'/'.join(spec.valves)}: {len(t)} runs ({spec.method})", fontsize=9, y=0.997)
    return fig


def _log_ticks(axis) -> None:
    """A log axis marked and labelled at 1, 2 and 5 per decade (``2e-13``),
    no minor ticks: over a decade or two, matplotlib's default labels one
    tick or none."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}".replace("e-0", "e-")))
    axis.set_minor_locator(NullLocator())


def plot_indices(result, metrics=None):
    """Sensitivity indices per metric: bars per factor with their confidence.

    The panels share the factor axis (named on the left), and Spearman's
    correlations a [-1, 1] value axis, so bars compare across metrics.
    """
    import matplotlib.pyplot as plt

    spec = result.spec
    sens = result.sensitivity()
    sens = sens[sens["index"] != "S2"]  # pairs: in sensitivity.csv, not as bars
    metrics = list(metrics or numeric_metrics(spec))
    names = list(dict.fromkeys(sens["factor"])) or list(spec.factor_names)
    ncol = min(3, len(metrics))
    nrow = -(-len(metrics) // ncol)
    nf = len(names)
    fig, axes = plt.subplots(
        nrow,
        ncol,
        figsize=(3.6 * ncol + 0.4, (0.42 * nf + 1.3) * nrow),
        squeeze=False,
        sharey=True,
        layout="constrained",
    )
    groups = [(law, idx) for law in spec.valves for idx in sens["index"].unique()]
    h = 0.8 / len(groups)
    y = np.arange(nf)
    for k, (ax, m) in enumerate(zip(axes.flat, metrics, strict=False)):
        s = sens[sens["metric"] == m]
        for g, (law, idx) in enumerate(groups):
            r = s[(s["valve"] == law) & (s["index"] == idx)].set_index("factor")
            r = r.reindex(names)
            err = np.nan_to_num(r["conf"].to_numpy(float), nan=0.0)
            ax.barh(
                y + (g - (len(groups) - 1) / 2) * h,
                r["value"].to_numpy(float),
                height=h,
                xerr=err,
                color=_COLORS[g % len(_COLORS)],
                label=f"{law} {idx}" if len(spec.valves) > 1 else idx,
                error_kw=dict(lw=0.8, capsize=2),
            )
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_title(_metric_label(m), fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="x", alpha=0.3)
        if spec.method not in ("sobol", "morris"):
            ax.set_xlim(-1.05, 1.05)  # a correlation
        if k == 0 and len(groups) > 1:  # the same groups in every panel
            ax.legend(fontsize=7, loc="best")
    first = axes[0, 0]
    first.set_yticks(y, names, fontsize=8)
    first.invert_yaxis()  # shared: every panel's first factor on top
    for ax in list(axes.flat)[len(metrics) :]:
        ax.set_visible(False)
    what = {"sobol": "Sobol' indices", "morris": "Morris elementary effects"}.get(
        spec.method, "Spearman rank correlation"
    )
    laws = "/".join(spec.valves)
    fig.suptitle(f"{what} ({laws}, {spec.method}, {len(result.table)} runs)", fontsize=9)
    return fig


def plot_pareto(result, metrics=None):
    """Every run in the plane of two metrics, the Pareto front of each law marked."""
    import matplotlib.pyplot as plt

    from .metrics import METRICS
    from .pareto import pareto_mask

    spec = result.spec
    m = tuple(metrics or spec.pareto or spec.metrics[:2])
    t = result.table[result.table["status"] == "ok"]
    fig, ax = plt.subplots(figsize=(5.6, 4.2), layout="constrained")
    senses = tuple(METRICS[k].sense for k in m)
    for c, law in zip(_COLORS, spec.valves, strict=False):
        g = t[t["valve"] == law]
        ax.scatter(g[m[0]], g[m[1]], s=5, alpha=0.35, color=c, linewidths=0, label=f"{law} runs")
        f = g[pareto_mask(g[m[0]], g[m[1]], senses)].sort_values(m[0])
        ax.plot(f[m[0]], f[m[1]], "-o", color=c, ms=3.5, lw=1.2, mec="k", mew=0.4,
                label=f"{law} Pareto front ({len(f)})")  # fmt: skip
    better = {"max": "higher", "min": "lower"}
    ax.set_xlabel(f"{_metric_label(m[0])} ({better[senses[0]]} is better)")
    ax.set_ylabel(f"{_metric_label(m[1])} ({better[senses[1]]} is better)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Pareto front: {m[0]} against {m[1]}", fontsize=10)
    return fig
