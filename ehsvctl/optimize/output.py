"""The output set of an optimisation, written all at once (:func:`ehsvctl.io.output_dir`).

* ``optimum.toml``: a params file (``[eha]``, the whole EHAParams set with the
  optimum applied, plus ``[valve.<law>]`` overrides where valve-law fields were
  free) that ``bench``, ``tune --params`` and ``report --params`` read;
* ``optimum.json``: design, objective, constraints (value, min, max, margin,
  held), success, n_evals, n_starts, wall_s, every start, the re-check;
* ``history.parquet``: one row per IPOPT iteration of every start;
* ``convergence.png``: objective and constraint violation per iteration;
* two objectives: ``pareto.csv`` (one row per front point, units in the
  header line) and ``pareto.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

from .catalog import unit

__all__ = ["output_names", "write_outputs", "optimum_toml", "plot_convergence", "plot_pareto"]

BASE = ("optimum.toml", "optimum.json", "history.parquet", "convergence.png")
PARETO = ("pareto.csv", "pareto.png")


def output_names(spec) -> tuple[str, ...]:
    return BASE + (PARETO if len(spec.objectives) == 2 else ())


def optimum_toml(res) -> str:
    """The params file of the optimum."""
    from .._params import write_table

    text = res.params().to_toml()
    head = f"# ehsvctl optimize: the optimum of {res.spec.source or 'a spec'}\n"
    for law, table in res.valve_params().items():
        text += "\n" + write_table(f"valve.{law}", table)
    return head + text


def plot_convergence(res):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    name = res.spec.objectives[0]
    ends = {r.start: len(r.history) for r in res.runs if r.history}
    for r in res.runs:
        if r.status.startswith("polished"):  # one point after its start's last iteration
            x = ends.get(r.start, 0)
            ax1.plot([x], [r.objective], "*", ms=10, color="k", label=f"start {r.start} polished")
            continue
        it = [h["iteration"] for h in r.history]
        lab = f"start {r.start}" + ("" if r.feasible else " (infeasible)")
        ax1.plot(it, [h["objective"] for h in r.history], marker=".", label=lab)
        ax2.semilogy(it, [max(h["inf_pr"], 1e-16) for h in r.history], marker=".")
    ax1.set_ylabel(f"{name} [{unit(name)}]")
    ax1.set_title(
        f"IPOPT per start (*: polished on the true margins); optimum {name} = "
        f"{res.objective:.4g} {unit(name)}",
        fontsize=10,
    )
    if len(res.runs) <= 12:
        ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.set_ylabel("constraint violation [scaled]")
    ax2.set_xlabel("iteration")
    ax2.grid(True, alpha=0.3)
    return fig


def plot_pareto(res):
    from matplotlib.figure import Figure

    a, b = res.spec.objectives
    fig = Figure(figsize=(6.0, 4.5), layout="constrained")
    ax = fig.subplots()
    pts = res.pareto
    good = [p for p in pts if p["feasible"] and not p["dominated"]]
    ax.plot([p[a] for p in good], [p[b] for p in good], "o-", label="front (NLP)")
    rc = [p for p in pts if f"recheck.{a}" in p and f"recheck.{b}" in p]
    ax.plot(
        [p[f"recheck.{a}"] for p in rc],
        [p[f"recheck.{b}"] for p in rc],
        "x",
        color="k",
        label="re-checked",
    )
    bad = [p for p in pts if not p["feasible"] or p["dominated"]]
    if bad:
        ax.plot(
            [p[a] for p in bad],
            [p[b] for p in bad],
            "s",
            mfc="none",
            color="grey",
            label="infeasible or dominated",
        )
    ax.set_xlabel(f"{a} [{unit(a)}] ({res.spec.senses[0]})")
    ax.set_ylabel(f"{b} [{unit(b)}] ({res.spec.senses[1]})")
    ax.set_title("Pareto front by epsilon-constraint", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def write_outputs(res, out: str | Path, force: bool = False) -> Path:
    """Write the output set of ``res`` into ``out`` (nothing half-written)."""
    import pandas as pd

    from .._mpl import pyplot_for_files
    from ..io import NO_UNIT, output_dir, write_csv

    pyplot_for_files()
    names = output_names(res.spec)
    with output_dir(out, names, force=force) as tmp:
        (tmp / "optimum.toml").write_text(optimum_toml(res))
        (tmp / "optimum.json").write_text(json.dumps(res.to_dict(), indent=2) + "\n")
        hist = pd.DataFrame(
            [h for r in res.runs for h in r.history],
            columns=["start", "iteration", "objective", "inf_pr"],
        )
        hist.to_parquet(tmp / "history.parquet", index=False)
        plot_convergence(res).savefig(tmp / "convergence.png", dpi=100)
        if res.pareto is not None:
            df = pd.DataFrame(res.pareto)
            units = {}
            for c in df.columns:
                base = c.split(".", 1)[1] if "." in c else c
                units[c] = (
                    NO_UNIT if c in ("feasible", "passed", "dominated") else (unit(base) or "1")
                )
            write_csv(df, tmp / "pareto.csv", units, float_format="%.9g")
            plot_pareto(res).savefig(tmp / "pareto.png", dpi=100)
    return Path(out)
