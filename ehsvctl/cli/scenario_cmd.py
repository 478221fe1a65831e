"""`ehsvctl scenario`: print or save a scenario as a commented TOML template."""

from __future__ import annotations

import click

from ._common import check_new_file, main_group
from ._scenario import EDIT_OPTIONS, ScenarioChoice, scenario_options

_CLI_HEADER = """EHA test-bench scenario, SI units. Each timeline is a list of [time, value]
pairs: a value holds from its time until the next one, the first time is 0.
A timeline (or t_end) left out takes the seed's (section 7), with a note.
Use: ehsvctl bench --scenario THIS_FILE --out DIR. Common edits need no file:
{options}.""".format(options=", ".join(EDIT_OPTIONS.values()))


@main_group.command("scenario")
@scenario_options
@click.option(
    "--show",
    is_flag=True,
    default=False,
    help="Print the scenario as commented TOML (the default without --save).",
)
@click.option(
    "--save",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the scenario TOML to this file.",
)
@click.option("--force", is_flag=True, default=False, help="Replace an existing --save file.")
def scenario_cmd(scenario: ScenarioChoice, show: bool, save: str | None, force: bool) -> None:
    """Print or save a bench scenario as a commented TOML template (SI units).

    Without options: the seed's section-7 sequence (Com steps, a 10.4 kN load
    from 0.2 s, a supply drop from 20 to 12 MPa between 0.35 and 0.45 s).
    The edit options (--psr, --load, --com, ...) and --scenario FILE work as
    in `ehsvctl bench`, so the printed file is the scenario bench would run.
    """
    if save:
        check_new_file(save, force)
    sc = scenario.resolve()
    if save:
        sc.to_toml(save, force=force, header=_CLI_HEADER)
        click.echo(f"wrote {save}", err=show)
    if show or not save:
        click.echo(sc.to_toml(header=_CLI_HEADER), nl=False)
