"""A study on this machine's cores: forked workers, and imports that overlap.

The parent builds (and warms) the parametric models once, then forks one
worker per core, so every worker starts with them; each worker runs whole
chunks.  Where the platform has no ``fork`` each worker builds on its first
chunk.

A short study's wall time is as much imports as runs (measured by
``benchmarks/study_speed.py``, ``end_to_end``), so they take turns on the
cores instead of queueing on one:

* the design's sampler (SciPy's ``qmc``, SALib: ~0.5 s of imports) is drawn
  in a forked helper while the parent imports what writes the results
  (pandas, pyarrow: ~0.45 s);
* a forked helper, which inherits the parent's matplotlib, draws every other
  figure while the parent writes the tables and its own figures
  (:func:`~.figures.write_figures`).
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from . import engine as en

__all__ = ["design_overlapped", "run_pool", "fork_context"]

#: what the parent needs to write the results (chunks, tables)
WRITERS = ("pandas", "pyarrow.parquet")


def fork_context():
    """multiprocessing's ``fork`` context, None where the platform has none."""
    return mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None


def design_overlapped(spec, modules=WRITERS):
    """The design table (:func:`~.sampling.design`), its values drawn in a
    forked helper while this process imports ``modules``; in this process
    where SciPy is loaded already (nothing to overlap) or there is no fork."""
    from . import sampling

    ctx = fork_context()
    if ctx is None or not sampling.needs_scipy(spec) or "scipy.stats" in sys.modules:
        return sampling.design(spec)
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as helper:
        values = helper.submit(sampling.design_values, spec)
        for name in modules:
            importlib.import_module(name)
        return sampling.design(spec, values=values.result())


def run_pool(spec, todo, n_workers, finished) -> float:
    """Run the chunks ``todo`` on ``n_workers`` forked processes, calling
    ``finished(k, rows)`` as each arrives; returns the build seconds.

    The parent imports nothing meanwhile: a third busy process slows the
    workers by more than its own CPU time (importing matplotlib during the
    1000-run study's runs: 1.94-2.01 s of running instead of 1.54 s, 2 rounds
    each, for a 0.3 s import)."""
    spec_dict, digest = spec.to_dict(), spec.digest()
    build = en.engine(spec_dict, digest).warm()
    ctx = fork_context() or mp.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx)
    try:
        pending = {pool.submit(en.run_chunk, spec_dict, digest, k, r) for k, r in todo}
        while pending:
            ready, pending = wait(pending, return_when=FIRST_COMPLETED, timeout=1.0)
            guard_check()
            for f in ready:
                k, rows, _ = f.result()
                finished(k, rows)
    except BaseException:
        # Ctrl-C, the command's budget, a failed write: stop the workers now
        # (finished chunks are on disk for --resume)
        for p in list(getattr(pool, "_processes", {}).values()):
            p.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return build


def guard_check():
    """Raise the enclosing budget's BudgetExceeded once it is spent."""
    from .. import guard

    if guard.remaining() <= 0:
        with guard.budget("study", "study") as b:
            b.check()
