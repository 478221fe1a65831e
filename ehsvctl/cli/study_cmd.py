"""`ehsvctl study`: trade studies from a TOML spec (local cores or Dask)."""

from __future__ import annotations

import click

from ._common import force_option, main_group, max_time_option, out_option, progress_option


@main_group.group("study")
def study() -> None:
    """Trade studies: sample EHA/valve parameters, run, analyse (docs/study.md)."""


@study.command("run")
@click.argument("spec_file", metavar="STUDY.toml", type=click.Path(dir_okay=False))
@out_option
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
@progress_option
@force_option
@max_time_option
def run(
    spec_file: str,
    out: str,
    workers: int | None,
    scheduler: str | None,
    resume: bool,
    progress: bool | None,
    force: bool,
) -> None:
    """Run every design point of STUDY.toml and write the output set to OUT.

    OUT gets results.parquet and results.csv (one row per run: run, valve,
    factors, metrics, status, message, solver; SI), study.json (spec,
    versions, timings, failures), sensitivity.csv and figures.  Finished
    chunks are kept while it runs, so a killed study completes with --resume.
    """
    from ..study import Study

    st = Study.from_toml(spec_file)
    if workers is not None and workers < 1:
        raise ValueError(f"--workers {workers}; allowed: an integer >= 1")
    res = st.run(
        out, scheduler=scheduler, workers=workers, resume=resume, force=force, progress=progress
    )
    info = res.info
    t = info["timings"]
    click.echo(
        f"{info['n_runs']} runs ({info['n_failed']} failed) on {info['engine']['kind']} "
        f"x{info['engine']['workers']}: build {t['build_s']:.2f} s, runs {t['run_s']:.2f} s; "
        f"files in {out}"
    )
    if info["n_failed"]:
        first = info["failures"][0]
        click.echo(f"warning: run {first['run']} failed: {first['message'][:160]}", err=True)


@study.command("metrics")
def metrics() -> None:
    """List the metrics a study can ask for (name, unit, definition)."""
    from ..study import METRICS

    for m in METRICS.values():
        click.echo(f"{m.name:<14} {m.unit:<6} {m.doc}")
