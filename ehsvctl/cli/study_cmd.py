"""`ehsvctl study`: trade studies from a TOML spec (local cores or Dask)."""

from __future__ import annotations

import click

from ._common import force_option, main_group, max_time_option, output_option, progress_option


@main_group.group("study")
def study() -> None:
    """Trade studies: sample EHA/valve parameters, run, analyse (docs/study.md)."""


@study.command("run")
@click.argument("spec_file", metavar="STUDY.toml", type=click.Path(dir_okay=False))
@output_option(required=False, when="unless --dry-run")
@click.option(
    "--workers", type=int, default=None, help="Local worker processes (default: every core)."
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDR",
    help="Run on the Dask scheduler at ADDR (e.g. tcp://10.0.0.5:8786).",
)
@click.option(
    "--resume", is_flag=True, default=False, help="Complete the unfinished study in --out."
)
@click.option(
    "--dry-run",
    is_flag=True,
    default=False,
    help="Print the runs, chunks and a time estimate; run nothing, write nothing.",
)
@click.option("--json", "as_json", is_flag=True, default=False, help="Print the record as JSON.")
@progress_option
@force_option
@max_time_option
def run(
    spec_file: str,
    out: str | None,
    workers: int | None,
    scheduler: str | None,
    resume: bool,
    dry_run: bool,
    as_json: bool,
    progress: bool | None,
    force: bool,
) -> None:
    """Run every design point of STUDY.toml and write the output set to OUT.

    OUT gets results.parquet and results.csv (one row per run: run, valve,
    factors, metrics, status, message, solver; SI), study.json (spec,
    versions, timings, failures), sensitivity.csv and figures.  Finished
    chunks are kept while it runs, so a killed study completes with --resume.
    """
    import json

    from ..formats import jsonable
    from ..study import Study

    st = Study.from_toml(spec_file)
    if workers is not None and workers < 1:
        raise ValueError(f"--workers {workers}; allowed: an integer >= 1")
    if dry_run:
        plan = st.plan(workers)
        if as_json:
            click.echo(json.dumps(jsonable(plan)))
            return
        click.echo(
            f"{plan['runs']} runs in {plan['chunks']} chunks of {plan['chunk']} on "
            f"{plan['workers']} local workers: about {_duration(plan['estimate_s'])} "
            f"(+ about {_duration(plan['build_s'])} of compilation on an empty cache); "
            "nothing run"
        )
        return
    if out is None:
        raise click.UsageError("Missing option '--out' (or give --dry-run).")
    res = st.run(
        out, scheduler=scheduler, workers=workers, resume=resume, force=force, progress=progress
    )
    info = res.info
    t = info["timings"]
    if as_json:
        keys = ("n_runs", "n_failed", "engine", "timings", "failures")
        click.echo(json.dumps(jsonable({"out": out, **{k: info.get(k) for k in keys}})))
        return
    click.echo(
        f"{info['n_runs']} runs ({info['n_failed']} failed) on {info['engine']['kind']} "
        f"x{info['engine']['workers']}: build {t['build_s']:.2f} s, runs {t['run_s']:.2f} s; "
        f"files in {out}"
    )
    if info["n_failed"]:
        first = info["failures"][0]
        click.echo(f"warning: run {first['run']} failed: {first['message'][:160]}", err=True)


def _duration(seconds: float) -> str:
    """A rounded duration for display (2 significant figures, s or min)."""
    if seconds < 60:
        return f"{seconds:.2g} s"
    return f"{seconds / 60:.2g} min"


@study.command("metrics")
def metrics() -> None:
    """List the metrics a study can ask for (name, unit, definition)."""
    from ..study import METRICS

    for m in METRICS.values():
        click.echo(f"{m.name:<14} {m.unit:<6} {m.doc}")
