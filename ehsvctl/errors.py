"""Exceptions shared across ehsvctl (one place, so low-level modules can raise them).

``ValueError`` (bad input, named with its allowed range) and ``TypeError``
(wrong argument type, named) are Python's own; the solver-side failures are:
"""

from __future__ import annotations

__all__ = ["SimulationError", "BudgetExceeded", "InvalidResult", "ScenarioWarning"]


class ScenarioWarning(UserWarning):
    """A scenario was completed or adjusted (e.g. a timeline taken from the seed).

    Defined here (re-exported by :mod:`ehsvctl.eha.scenario`) so the scenario
    and its edits (:mod:`ehsvctl.eha.scenario_edit`) both raise it without
    importing each other."""


class SimulationError(RuntimeError):
    """The integrator failed; the message names model, time and solver message.

    Attributes
    ----------
    reason : str
        What failed, where and when (no advice).
    model : str or None
        Valve-law name of the failed run.
    hint : str
        What to try, in the API's terms (``str(exc)`` is reason; hint).  The
        command line replaces it with its own options.
    """

    def __init__(self, reason: str = "", *, model: str | None = None, hint: str = ""):
        self.reason, self.model, self.hint = reason, model, hint
        super().__init__(f"{reason}; {hint}" if hint else reason)


class BudgetExceeded(SimulationError):
    """A run passed its wall-clock budget (``max_wall_time`` / ``--max-time``).

    The message names the model, the work (simulate, trim, tune, sine dwell),
    the simulated time reached where there is one, and the budget.  Callers
    that retry or skip on :class:`SimulationError` must re-raise this one: the
    budget is spent.
    """


class InvalidResult(ValueError):
    """A run completed but its result leaves the physically valid region
    (:mod:`ehsvctl.plausibility`); the CLI raises it after writing the flagged
    outputs, unless ``--allow-invalid``."""
