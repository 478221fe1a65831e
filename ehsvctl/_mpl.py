"""matplotlib for writing figure files, without overriding a user's backend.

A function that writes PNGs needs a backend that draws off screen.  It asks
for Agg only where nothing was chosen yet (matplotlib's automatic choice
could load a GUI toolkit, or fail on a headless machine with DISPLAY set).
A notebook's inline backend, ``matplotlib.use(...)``, ``MPLBACKEND`` or a
matplotlibrc setting stay as they are: they all save files as well.
Plotting functions (``.plot()``) never choose a backend.
"""

from __future__ import annotations

from typing import Any

__all__ = ["pyplot_for_files"]


def _chosen() -> str | None:
    import matplotlib

    try:
        return matplotlib.get_backend(auto_select=False)  # matplotlib >= 3.10
    except TypeError:  # matplotlib 3.8, 3.9
        return matplotlib.rcParams._get_backend_or_none()  # type: ignore[attr-defined]


def pyplot_for_files() -> Any:
    """``matplotlib.pyplot``, with Agg selected if no backend was chosen."""
    import matplotlib

    if _chosen() is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
