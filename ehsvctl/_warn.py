"""Warnings that point at the user's line, optionally once per object.

``warnings.warn(stacklevel=2)`` points inside the package as soon as a public
function calls another one (``loop_transfer`` -> ``linearize``), and the
default filter then shows the same message again from the package's line.
:func:`warn` walks up to the first frame outside ``ehsvctl`` instead.
"""

from __future__ import annotations

import sys
import warnings
import weakref
from types import FrameType

__all__ = ["warn"]

_PKG = __name__.split(".")[0]
_SEEN: dict[int, set] = {}


def _user_stacklevel() -> int:
    """``stacklevel`` for :func:`warnings.warn` called from :func:`warn`."""
    frame: FrameType | None = sys._getframe(1)  # warn() itself: stacklevel 1
    level = 1
    while frame is not None:
        mod = frame.f_globals.get("__name__") or ""
        if mod != _PKG and not mod.startswith(_PKG + "."):
            break
        frame, level = frame.f_back, level + 1
    return level


def warn(message: str, category: type[Warning] = UserWarning, *, once_for=None) -> None:
    """Issue ``message`` at the caller's first line outside ehsvctl.

    ``once_for``: an object (e.g. an operating point); the same message about
    the same object is issued only once in its lifetime.
    """
    if once_for is not None:
        key = id(once_for)
        seen = _SEEN.get(key)
        if seen is None:
            seen = _SEEN[key] = set()
            try:
                weakref.finalize(once_for, _SEEN.pop, key, None)
            except TypeError:  # not weak-referenceable: remember for the session
                pass
        if message in seen:
            return
        seen.add(message)
    warnings.warn(message, category, stacklevel=_user_stacklevel())
