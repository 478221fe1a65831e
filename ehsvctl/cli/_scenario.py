"""Scenario options shared by every command that simulates the bench.

``@scenario_options`` adds ``--scenario FILE`` and the common edits
(``--psr``, ``--psr-drop``, ``--drop-window``, ``--load``, ``--load-onset``,
``--com``, ``--t-end``) to a click command and hands it one ``scenario``
argument, a :class:`ScenarioChoice`; ``scenario.resolve()`` gives the
:class:`~ehsvctl.Scenario` (the file or the seed's, with the edits applied).
Errors name the options, not the API's arguments.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import click

if TYPE_CHECKING:
    from ..eha import Scenario

__all__ = ["scenario_options", "ScenarioChoice", "EDIT_OPTIONS"]

#: API argument of :meth:`Scenario.edit` -> command-line option.
EDIT_OPTIONS = {
    "psr": "--psr",
    "psr_drop": "--psr-drop",
    "drop_window": "--drop-window",
    "load": "--load",
    "load_onset": "--load-onset",
    "com": "--com",
    "t_end": "--t-end",
}


class _Steps(click.ParamType):
    """``T:X,T:X,...`` -> ((t, x), ...)."""

    name = "T:X,..."

    def convert(
        self, value: Any, param: click.Parameter | None, ctx: click.Context | None
    ) -> tuple[tuple[float, float], ...]:
        if isinstance(value, tuple):
            return value
        try:
            pairs = tuple(
                tuple(float(v) for v in item.split(":", 1))
                for item in str(value).split(",")
                if item.strip()
            )
            if not pairs or any(len(p) != 2 for p in pairs):
                raise ValueError
        except ValueError:
            self.fail(
                f"{value!r} is not a list of TIME:POSITION steps [s:m], e.g. 0:0.02,0.3:0.03",
                param,
                ctx,
            )
        return tuple((t, x) for t, x in pairs)


class _Window(click.ParamType):
    """``T0,T1`` -> (t0, t1)."""

    name = "T0,T1"

    def convert(
        self, value: Any, param: click.Parameter | None, ctx: click.Context | None
    ) -> tuple[float, ...]:
        if isinstance(value, tuple):
            return value
        try:
            w = tuple(float(v) for v in str(value).split(","))
            if len(w) != 2:
                raise ValueError
        except ValueError:
            self.fail(f"{value!r} is not START,END in s, e.g. 0.35,0.45", param, ctx)
        return w


_OPTIONS = (
    click.option(
        "--scenario",
        "scenario_file",
        default=None,
        type=click.Path(dir_okay=False),
        help="Scenario TOML with com/load/psr timelines (default: the seed's section 7; "
        "timelines it leaves out are the seed's). Template: ehsvctl scenario --show.",
    ),
    click.option(
        "--psr",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Supply-return pressure level P_SR [Pa] (seed: 20e6).",
    ),
    click.option(
        "--psr-drop",
        type=click.FloatRange(min=0.0),
        default=None,
        help="Depth of the supply drop [Pa] below the level (seed: 8e6, to 12 MPa); 0: no drop.",
    ),
    click.option(
        "--drop-window",
        type=_Window(),
        default=None,
        help="Start and end of the supply drop [s] (seed: 0.35,0.45).",
    ),
    click.option(
        "--load",
        type=float,
        default=None,
        help="External load F_R after its onset [N], positive opposes extension (seed: 10400).",
    ),
    click.option(
        "--load-onset",
        type=click.FloatRange(min=0.0),
        default=None,
        help="Time the load is applied [s] (seed: 0.2); 0: from the start.",
    ),
    click.option(
        "--com",
        type=_Steps(),
        default=None,
        help="Position command steps TIME:POSITION [s:m], the first at 0 "
        "(seed: 0:0.02,0.3:0.03,0.75:0.02).",
    ),
    click.option(
        "--t-end",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="End of the run [s] (seed: 1.2).",
    ),
)


@dataclass(frozen=True)
class ScenarioChoice:
    """The scenario options of one command call.

    Attributes
    ----------
    file : str or None
        ``--scenario`` path.
    edits : dict
        :meth:`Scenario.edit` arguments given on the command line.
    """

    file: str | None = None
    edits: dict = field(default_factory=dict)

    @property
    def given(self) -> bool:
        """True if any scenario option was given."""
        return bool(self.file or self.edits)

    def resolve(self, default: Scenario | None = None) -> Scenario:
        """The scenario: ``--scenario`` (else ``default``, else the seed's) with
        the edits applied; ValueError messages name the options."""
        from ..eha import Scenario, seed_scenario

        base = Scenario.from_toml(self.file) if self.file else (default or seed_scenario())
        if self.file:
            from ..twin.faults import unused_faults

            unused_faults(self.file, f"ehsvctl {click.get_current_context().info_name}")
        if not self.edits:
            return base
        try:
            return base.edit(**self.edits)
        except ValueError as exc:
            raise ValueError(_cli_voice(str(exc))) from None


_ARG = re.compile(r"\b(" + "|".join(sorted(EDIT_OPTIONS, key=len, reverse=True)) + r")=")


def _cli_voice(text: str) -> str:
    """``psr_drop=2e7 Pa ...`` -> ``--psr-drop 2e7 Pa ...`` (the edit messages
    start with the argument they are about)."""
    return _ARG.sub(lambda m: EDIT_OPTIONS[m.group(1)] + " ", text)


def scenario_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator: add the scenario options; the command gets ``scenario``."""

    @functools.wraps(command)
    def wrapper(*args: Any, scenario_file: str | None = None, **kwargs: Any) -> Any:
        edits = {k: kwargs.pop(k) for k in EDIT_OPTIONS if kwargs.get(k) is not None}
        for k in EDIT_OPTIONS:
            kwargs.pop(k, None)
        return command(*args, scenario=ScenarioChoice(scenario_file, edits), **kwargs)

    for option in reversed(_OPTIONS):
        wrapper = option(wrapper)
    return wrapper
