"""Shared CLI pieces: the group and common options."""

from __future__ import annotations

import click

from .. import __version__
from ..valves import VALVE_MODELS


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ehsvctl")
def main_group():
    """ehsvctl: servovalve laws, EHA test bench and position-loop design.

    All quantities are SI (m, m^3/s, Pa, N, s, A); figures label display units.
    """


def parse_models(text: str | None, default=VALVE_MODELS) -> tuple[str, ...]:
    """Comma-separated model names, validated against the registry."""
    if not text:
        return tuple(default)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in VALVE_MODELS]
    if bad:
        raise ValueError(
            f"unknown valve model(s) {', '.join(bad)}; allowed: {', '.join(VALVE_MODELS)}"
        )
    return names


out_option = click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(file_okay=False),
    help="Output directory (created if missing).",
)
force_option = click.option(
    "--force", is_flag=True, default=False, help="Replace existing output files."
)
models_option = click.option(
    "--models",
    default=None,
    help=f"Comma-separated models (default: all of {','.join(VALVE_MODELS)}).",
)
