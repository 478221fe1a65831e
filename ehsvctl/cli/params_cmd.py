"""`ehsvctl params`: show, check and save EHA parameter sets (TOML)."""

from __future__ import annotations

import click

from ..eha import EHAParams
from ._common import check_new_file, main_group


def _table(params: EHAParams) -> str:
    rows = EHAParams.table()
    values = params.to_dict()
    lines = [f"{'name':<17} {'value':>12} {'unit':<9} {'source':<9} description"]
    for r in rows:
        val = values[r["name"]]
        text = str(val).lower() if isinstance(val, bool) else f"{val:.6g}"
        lines.append(
            f"{r['name']:<17} {text:>12} {r['unit']:<9} {r['source']:<9} "
            f"{r['doc']} (range {r['range']})"
        )
    return "\n".join(lines)


@main_group.command("params")
@click.option(
    "--show",
    is_flag=True,
    default=False,
    help="Print the parameter table (defaults, or FILE's values).",
)
@click.option(
    "--toml",
    "as_toml",
    is_flag=True,
    default=False,
    help="Print the parameters as TOML ([eha] table).",
)
@click.option(
    "--file",
    "path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Load and validate an [eha] TOML file instead of the defaults.",
)
@click.option(
    "--save",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the parameters to this TOML file.",
)
@click.option("--force", is_flag=True, default=False, help="Replace an existing --save file.")
def params_cmd(show: bool, as_toml: bool, path: str | None, save: str | None, force: bool) -> None:
    """EHA parameter set: defaults with unit, range and provenance (SI units)."""
    if save:
        check_new_file(save, force)
    params = EHAParams.from_toml(path) if path else EHAParams()
    if save:
        params.to_toml(save, force=force)
        click.echo(f"wrote {save}")
    if as_toml:
        click.echo(params.to_toml(), nl=False)
    if show or not (as_toml or save):
        click.echo(_table(params))
