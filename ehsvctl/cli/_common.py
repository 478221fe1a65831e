"""Shared CLI pieces: the group and common options."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import click

from .. import __version__
from ..valves import VALVE_MODELS, check_models


class _Group(click.Group):
    """A group whose command list shows each command's whole first line
    (its subgroups too: ``group_class = type`` makes them this class)."""

    group_class = type

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit=200)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ehsvctl")
def main_group() -> None:
    """ehsvctl: servovalve laws, EHA test bench and position-loop design.

    All quantities are SI (m, m^3/s, Pa, N, s, A); figures label display units.
    """


@contextlib.contextmanager
def warnings_as_notes() -> Iterator[None]:
    """Show Python warnings raised during a command as one stderr line each,
    ``ehsvctl: note: ...`` (scenario completed from the seed) or
    ``ehsvctl: warning: ...``, without file and line of the package."""
    from ..eha import ScenarioWarning

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: Any = None,
        line: str | None = None,
    ) -> None:
        kind = "note" if issubclass(category, ScenarioWarning) else "warning"
        click.echo(f"ehsvctl: {kind}: {' '.join(str(message).split())}", err=True)

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=FutureWarning)
        warnings.showwarning = show
        yield


#: longest stderr line of a failure [characters]: a 1 MB key is not echoed whole
MAX_LINE = 1000


def clip_line(text: str, limit: int = MAX_LINE) -> str:
    """``text`` on one line, at most ``limit`` characters: the middle of a longer
    line is replaced by an ellipsis (its start names the problem, its end often
    lists what is allowed)."""
    line = " ".join(str(text).split())
    if len(line) <= limit:
        return line
    tail = limit // 4
    return f"{line[: limit - tail - 3]} \u2026 {line[-tail:]}"


def parse_models(text: str | None, default: Iterable[str] = VALVE_MODELS) -> tuple[str, ...]:
    """Comma-separated model names, validated (known, distinct, at least one)."""
    if text is None:
        return tuple(default)
    return check_models([n.strip() for n in text.split(",") if n.strip()], "--models")


def _nonempty_path(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is not None and not str(value).strip():
        raise click.BadParameter("is empty; give a directory path", ctx=ctx, param=param)
    return value


def check_new_file(path: str, force: bool) -> None:
    """Refuse an existing ``path`` unless ``--force`` (before any work is done)."""
    from pathlib import Path

    from ..io import OutputExists

    if Path(path).exists() and not force:
        raise OutputExists(str(path), " exists")


def plural(n: int, word: str) -> str:
    """``1 model``, ``2 models``."""
    return f"{n} {word}" + ("" if n == 1 else "s")


def output_option(required: bool = True, when: str = "") -> Callable[..., Any]:
    """The ``--out DIR`` option; optional where ``when`` names the case that needs it."""
    need = f"required {when}; " if when else ""
    return click.option(
        "--out",
        "out",
        required=required,
        default=None,
        type=click.Path(file_okay=False),
        callback=_nonempty_path,
        help=f"Output directory ({need}created if missing; its whole output set is "
        "replaced at once, with --force).",
    )


out_option = output_option()
force_option = click.option(
    "--force", is_flag=True, default=False, help="Replace existing output files."
)
models_option = click.option(
    "--models",
    default=None,
    help=f"Comma-separated models (default: all of {','.join(VALVE_MODELS)}).",
)


def max_time_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--max-time SECONDS``: the command's wall-clock budget (see :mod:`ehsvctl.guard`).

    The command body runs inside the budget; every simulate/trim/tune/dwell in
    it takes the rest of it.  Past it: one line, exit 2.
    """
    import functools

    from ._supervise import DEFAULT_MAX_TIME

    @click.option(
        "--max-time",
        "max_time",
        type=click.FloatRange(min=0.0, min_open=True),
        default=DEFAULT_MAX_TIME,
        show_default=True,
        help="Wall-clock budget of the whole command [s] (inf: none).",
    )
    @functools.wraps(f)
    def wrapper(*args: Any, max_time: float, **kwargs: Any) -> Any:
        from .. import guard

        ctx = click.get_current_context()
        name = f"ehsvctl {ctx.info_name}"
        with guard.budget("command", name, max_time, source=f"--max-time={max_time:g} s"):
            return f(*args, **kwargs)

    return wrapper


allow_invalid_option = click.option(
    "--allow-invalid",
    is_flag=True,
    default=False,
    help="Exit 0 even if a result leaves the physically valid region (it is still "
    "flagged in the outputs and on stderr; see ehsvctl.plausibility).",
)


def report_invalid(lines: Sequence[str], allow: bool, where: str = "") -> None:
    """Warn about flagged results (``--allow-invalid``) or fail with one line."""
    from ..errors import InvalidResult

    if not lines:
        return
    if allow:
        for line in lines:
            click.echo(f"ehsvctl: warning: invalid result: {line}", err=True)
        return
    raise InvalidResult(f"invalid result{where}: {'; '.join(lines)} (--allow-invalid accepts it)")


#: the command line of this invocation (set by ehsvctl.cli.run)
INVOCATION: list[str] = []


def provenance(files: dict | None = None) -> dict:
    """Run record of this command: command line, every option, input files with hashes."""
    import os

    from ..io import file_record

    ctx = click.get_current_context()
    return dict(
        command=INVOCATION or ["ehsvctl", ctx.info_name],
        cwd=os.getcwd(),
        options=dict(ctx.params),
        files={k: file_record(v) for k, v in (files or {}).items() if v is not None},
    )


progress_option = click.option(
    "--progress/--no-progress",
    default=None,
    help="Progress bar on stderr (default: when stderr is a terminal).",
)
