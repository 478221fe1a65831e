"""`ehsvctl bench`: the seed's EHA test bench over every valve model."""

from __future__ import annotations

import click

from ..bench import DT_MAX, REFERENCE
from ..eha import SimulationError
from ._common import (
    allow_invalid_option,
    force_option,
    main_group,
    max_time_option,
    models_option,
    out_option,
    parse_models,
    progress_option,
    provenance,
    report_invalid,
)
from ._scenario import ScenarioChoice, scenario_options


@main_group.command("bench")
@out_option
@models_option
@click.option(
    "--params",
    "params_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="EHA parameter TOML (default: built-in parameters).",
)
@scenario_options
@click.option(
    "--dt",
    default=1e-3,
    show_default=True,
    type=click.FloatRange(0.0, DT_MAX, min_open=True),
    help="Output grid step [s].",
)
@progress_option
@click.option(
    "--jit/--no-jit",
    default=False,
    show_default=True,
    help="Compile the models with the C compiler (falls back with a message); pays off "
    "over many runs, not one bench (README).",
)
@click.option(
    "--solver",
    default="auto",
    show_default=True,
    type=click.Choice(["auto", "rosenbrock"]),
    help="auto: CVODES (compact laws) and IDAS (HF); rosenbrock: CasADi's "
    "Rosenbrock-Wanner method, fastest with --jit (fails on C2: add --keep-going).",
)
@click.option(
    "--keep-going",
    is_flag=True,
    default=False,
    help="If a compact model's simulation fails, report it and go on without it.",
)
@force_option
@allow_invalid_option
@max_time_option
def bench(
    out: str,
    models: str | None,
    params_file: str | None,
    scenario: ScenarioChoice,
    dt: float,
    progress: bool | None,
    jit: bool,
    solver: str,
    keep_going: bool,
    force: bool,
    allow_invalid: bool,
) -> None:
    """Run the seed test bench (Figures 7-9) with every model against HF.

    HF is always run as the reference, even if --models omits it. Writes
    trajectories.csv (tidy, SI, common grid), nrmse.csv (NRMSE% of x, v, xs,
    p12 against HF), bench.png, signals.png, nrmse.png and run.json into OUT.
    The scenario options edit the seed's (or --scenario FILE's) inputs.
    """
    from ..bench import OUTPUT_NAMES, run_bench
    from ..io import file_record, reserve

    names = parse_models(models)
    sc = scenario.resolve()
    # OUT checked and locked before the simulation (no wasted run, no concurrent writer)
    with reserve(out, OUTPUT_NAMES, force):
        try:
            result = run_bench(
                models=names,
                params=params_file,
                scenario=sc,
                progress=progress,
                dt=dt,
                keep_going=keep_going,
                jit=jit,
                solver=solver,
            )
        except SimulationError as exc:
            if type(exc) is not SimulationError:  # e.g. a spent budget: its own message
                raise
            hint = _cli_hint(exc, solver, keep_going)
            raise SimulationError(exc.reason, model=exc.model, hint=hint) from None
        result.run_info["invocation"] = provenance(
            dict(params=params_file, scenario=scenario.file)
        )
        if scenario.file:  # the file the edits (if any) were applied to
            result.run_info["inputs"]["scenario"] = file_record(scenario.file)
        result.run_info["scenario_edits"] = dict(scenario.edits)
        path = result.save(out, force=force, progress=progress)
    table = result.nrmse_wide()
    plant = result.run_info.get("plant", "rigid")
    click.echo(f"NRMSE % against HF, {plant} plant (files in {path}):")
    click.echo(table.to_string(float_format=lambda v: f"{v:8.3f}"))
    for m, msg in result.run_info.get("skipped", {}).items():
        click.echo(f"ehsvctl: model {m} not run on the compressible plant: {msg}", err=True)
    for m, msg in result.run_info["failures"].items():
        click.echo(f"ehsvctl: warning: model {m} skipped: {msg}", err=True)
    walls = result.run_info["wall_time_s"]["per_model"]
    click.echo(
        "build + simulate [s]: "
        + ", ".join(f"{m} {w['build_s']:.3f} + {w['simulate_s']:.3f}" for m, w in walls.items())
    )
    report_invalid(result.invalid, allow_invalid, f" (written to {path}, flagged in run.json)")


def _cli_hint(exc: SimulationError, solver: str, keep_going: bool) -> str:
    """What the bench command line can do about a failed simulation."""
    hints = []
    if solver != "auto":
        hints.append("--solver auto (CVODES/IDAS)")
    if exc.model and exc.model != REFERENCE and not keep_going:
        hints.append(f"--keep-going to go on without {exc.model}")
    if solver == "auto":
        hints.append("other parameters (--params FILE; template: ehsvctl params --save FILE)")
    return "try " + ", or ".join(hints)
