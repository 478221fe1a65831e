"""The ``fork`` start method where the platform has one (the pool's and the
figures' helper processes)."""

from __future__ import annotations

import multiprocessing as mp

__all__ = ["fork_context"]


def fork_context():
    """multiprocessing's ``fork`` context, None where the platform has none."""
    return mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
