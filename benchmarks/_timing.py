"""Wall-clock helpers shared by the benchmark scripts."""

from __future__ import annotations

import time


def times(fn, n: int) -> list[float]:
    """Seconds of each of ``n`` calls of ``fn``."""
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def interleaved(fns: dict, rounds: int, inner: dict | None = None) -> dict:
    """Time each fn in rounds (``inner[k]`` calls per round) so all share the load."""
    inner = inner or {}
    out = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            out[k] += times(fn, inner.get(k, 1))
    return out
