"""The Pareto front of two metrics (the result's table and the figures read it)."""

from __future__ import annotations

import numpy as np

__all__ = ["pareto_mask"]


def pareto_mask(a: np.ndarray, b: np.ndarray, senses=("min", "min")) -> np.ndarray:
    """Rows not dominated in (a, b) under each metric's better direction.

    A row is dominated if another is at least as good in both and better in
    one.  NaN rows are never on the front.
    """
    a = np.asarray(a, float) * (1 if senses[0] == "min" else -1)
    b = np.asarray(b, float) * (1 if senses[1] == "min" else -1)
    ok = np.isfinite(a) & np.isfinite(b)
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((b[idx], a[idx]))]  # by a, then b
    front = np.zeros(a.size, bool)
    best_a, best_b = np.nan, np.inf
    for i in order:
        if b[i] < best_b:
            front[i], best_a, best_b = True, a[i], b[i]
        elif b[i] == best_b and a[i] == best_a:  # a duplicate of a front point
            front[i] = True
    return front
