"""A study on this machine's cores: forked workers, and imports that overlap.

The parent builds (and warms) the parametric models once, then forks one
worker per core, so every worker starts with them; each worker runs whole
chunks.  Where the platform has no ``fork`` each worker builds on its first
chunk.

A short study's wall time is as much imports as runs (measured by
``benchmarks/study_speed.py``, ``end_to_end``), so they take turns on the
cores instead of queueing on one:

* the design's sampler (SciPy's ``qmc``, SALib: ~0.57 s of imports) is drawn
  in a forked helper while the parent gets ready to run (:func:`before_runs`):
  it imports what writes the results (pandas, pyarrow: ~0.22 s) and, where
  figures will be written, pyplot (~0.3 s, else paid after the runs) and,
  where a figure labels with mathtext, its parser (a first drawing, ~60 ms),
  then builds and warms the models (~0.03 s from the JIT cache, gcc's ~0.7 s
  on an empty one);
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
from ._fork import fork_context

__all__ = ["design_overlapped", "before_runs", "run_pool", "fork_context"]

#: what the parent needs to write the results (chunks, tables) and the progress bar
WRITERS = ("pandas", "pyarrow.parquet", "pyarrow.pandas_compat", "tqdm")


def design_overlapped(spec, meanwhile):
    """The design table (:func:`~.sampling.design`) and ``meanwhile()``'s
    value: the design's values are drawn in a forked helper while this process
    calls ``meanwhile``; both in this process, one after the other, where SciPy
    is loaded already (nothing to overlap) or there is no fork."""
    from . import sampling

    ctx = fork_context()
    if ctx is None or not sampling.needs_scipy(spec) or "scipy.stats" in sys.modules:
        return sampling.design(spec), meanwhile()
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as helper:
        values = helper.submit(sampling.design_values, spec)
        ready = meanwhile()
        return sampling.design(spec, values=values.result()), ready


def before_runs(spec, figures: bool = False) -> float:
    """Get this process ready to run and write the study: import the writers
    (and, if ``figures``, pyplot, choosing Agg where no backend was chosen, and
    where a figure will label with mathtext, draw once:
    :func:`ehsvctl._mpl.warm_drawing`), then build and warm the models;
    returns the build seconds."""
    for name in WRITERS:
        importlib.import_module(name)
    if figures:
        from .._mpl import pyplot_for_files, warm_drawing
        from .figures import uses_mathtext

        pyplot_for_files()
        if uses_mathtext(spec):  # else its ~65 ms buy nothing
            warm_drawing()
    return en.engine(spec.to_dict(), spec.digest()).warm()


def run_pool(spec, todo, n_workers, finished) -> float:
    """Run the chunks ``todo`` on ``n_workers`` forked processes, calling
    ``finished(k, rows)`` as each arrives; returns the build seconds (the
    models are built and warmed first, unless :func:`before_runs` did).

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
