"""Progress bars on stderr (tqdm) for the steps of a long command.

One place for the bars' look: they go to stderr, clear themselves when done
and are absent when ``progress`` is off (``--no-progress``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any

__all__ = ["bar", "stages"]


def bar(items: Iterable[Any], desc: str, unit: str, progress: bool) -> Any:
    """A tqdm bar over ``items`` (none when ``progress`` is off)."""
    from tqdm.auto import tqdm

    return tqdm(items, desc=desc, unit=unit, file=sys.stderr, disable=not progress, leave=False)


def stages(names: Iterable[str], desc: str, progress: bool) -> Iterator[str]:
    """Iterate the named steps of a job, showing the current one on the bar."""
    b = bar(list(names), desc, "step", progress)
    for name in b:
        b.set_postfix_str(name)
        yield name
