"""`ehsvctl optimize`: design optimisation with exact sensitivities (docs/optimize.md)."""

from __future__ import annotations

import click

from ._common import (
    allow_invalid_option,
    force_option,
    main_group,
    max_time_option,
    out_option,
    progress_option,
    report_invalid,
)


@main_group.command("optimize")
@click.argument("spec_file", metavar="SPEC.toml", type=click.Path(dir_okay=False))
@out_option
@click.option(
    "--starts",
    type=int,
    default=None,
    help="Multi-start count (default: the spec's [optimize] starts, else 4).",
)
@click.option(
    "--workers",
    type=int,
    default=None,
    help="Processes running the starts (default: one per core, at most 2).",
)
@progress_option
@force_option
@allow_invalid_option
@max_time_option
def optimize_cmd(
    spec_file: str,
    out: str,
    starts: int | None,
    workers: int | None,
    progress: bool | None,
    force: bool,
    allow_invalid: bool,
) -> None:
    """Solve the design problem in SPEC.toml and write the output set to OUT.

    OUT gets optimum.toml (a params file bench, tune --params and report
    --params read), optimum.json (design, objective, constraints with value
    and margin, success, n_evals, n_starts, wall_s), history.parquet and
    convergence.png; with two objectives also pareto.csv and pareto.png.  The
    optimum is re-checked by nonlinear simulation and exact envelope margins;
    if the re-check fails the set is written and the command exits 2 (unless
    --allow-invalid).
    """
    from ..io import check_outputs
    from ..optimize import load_spec, optimize
    from ..optimize.output import output_names, write_outputs

    spec = load_spec(spec_file)
    if starts is not None:
        spec = spec.with_starts(starts)
    if workers is not None and workers < 1:
        raise ValueError(f"--workers {workers}; allowed: an integer >= 1")
    check_outputs(out, output_names(spec), force)  # before the work, not after
    res = optimize(spec, workers=workers, progress=progress)
    write_outputs(res, out, force=force)
    obj = ", ".join(f"{n} {res.recheck['metrics'][n]['value']:.5g}" for n in spec.objectives)
    des = ", ".join(f"{k} {v:.5g}" for k, v in res.design.items())
    click.echo(
        f"optimum: {des}; {obj} (re-checked); {res.n_starts} starts, "
        f"{res.n_evals} model evaluations, {res.wall_s:.1f} s; files in {out}"
    )
    bad = [
        f"{n} = {c['value']:.5g} misses its bound (margin {c['margin']:.3g})"
        for n, c in res.recheck["constraints"].items()
        if not c["held"]
    ]
    bad += list(res.notes) if not res.success else []
    if not res.success and not bad:
        bad = ["the optimum did not pass its re-check"]
    report_invalid(bad, allow_invalid, " of the optimisation")
