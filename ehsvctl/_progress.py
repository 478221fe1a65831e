"""Progress bars on stderr (tqdm) for the steps of a long command.

One place for the bars' look: they go to stderr, clear themselves when done
and are absent when ``progress`` is off (``--no-progress``); the command
line's default (None) shows them only on a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any

__all__ = ["bar", "stages", "shown"]


def shown(progress: bool | None) -> bool:
    """``progress`` (True/False), or None: only when stderr is a terminal (so logs,
    pipes and captured output keep one line per message)."""
    if progress is None:
        isatty = getattr(sys.stderr, "isatty", None)
        return bool(isatty and isatty())
    return bool(progress)


def bar(items: Iterable[Any], desc: str, unit: str, progress: bool | None) -> Any:
    """A tqdm bar over ``items`` (none when :func:`shown` says no)."""
    from tqdm.auto import tqdm

    return tqdm(
        items, desc=desc, unit=unit, file=sys.stderr, disable=not shown(progress), leave=False
    )


def stages(names: Iterable[str], desc: str, progress: bool | None) -> Iterator[str]:
    """Iterate the named steps of a job, showing the current one on the bar."""
    b = bar(list(names), desc, "step", progress)
    for name in b:
        b.set_postfix_str(name)
        yield name
