"""Command-line interface: a thin layer over the public API.

Every command turns a ``ValueError`` (bad parameter, unknown model, malformed
TOML, existing output) into one line on stderr and exit code 2, and a
``SimulationError`` (solver failure: model, time, solver message) into one
line and exit code 1.
"""

from __future__ import annotations

import sys

import click

from ._common import main_group


def main(argv=None):
    """Console-script entry point."""
    from ..eha import SimulationError
    from . import (  # noqa: F401  (registers)
        bench_cmd,
        export_cmd,
        map_cmd,
        params_cmd,
        report_cmd,
        tune_cmd,
    )

    try:
        main_group.main(args=argv, prog_name="ehsvctl", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("ehsvctl: aborted", err=True)
        sys.exit(1)
    except click.ClickException as exc:
        click.echo(f"ehsvctl: {exc.format_message()}", err=True)
        sys.exit(2)
    except SimulationError as exc:
        click.echo(f"ehsvctl: simulation failed: {' '.join(str(exc).split())}", err=True)
        sys.exit(1)
    except ValueError as exc:
        click.echo(f"ehsvctl: error: {' '.join(str(exc).split())}", err=True)
        sys.exit(2)
    sys.exit(0)
