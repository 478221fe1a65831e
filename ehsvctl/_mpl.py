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

__all__ = ["pyplot_for_files", "warm_drawing"]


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


def warm_drawing() -> None:
    """Draw a small log-scale axes once, off screen and outside pyplot.

    The first drawing in a process loads the fonts and builds mathtext's
    parser (a log axis labels its decades as ``$10^{k}$``): ~60 ms that a
    process about to draw figures, and the helpers it forks to draw them
    (:func:`ehsvctl.study.figures.write_figures`), can pay ahead of time.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1.0, 1.0), dpi=50)
    ax = fig.add_subplot()
    ax.set_xscale("log")
    ax.set_xlim(1e-13, 1e-11)
    ax.set_xlabel("x [m]")
    FigureCanvasAgg(fig).draw()
