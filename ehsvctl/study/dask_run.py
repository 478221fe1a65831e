"""Study chunks on a Dask cluster, bounded: the connection and a cluster with no worker.

``distributed.Client(address, timeout=...)`` does not bound the handshake: a
server that accepts TCP but never answers held it for minutes, so
:func:`connect` makes the Client on a helper thread it stops waiting for.
While chunks run, :func:`run` checks the study's budget (``--max-time``) and
the cluster's workers every second: a cluster whose workers all died would
otherwise be waited on forever.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from .._warn import warn
from ..errors import BudgetExceeded
from . import engine as en
from . import local

__all__ = ["connect", "run", "SCHEDULER_TIMEOUT", "NO_WORKERS_WAIT"]

SCHEDULER_TIMEOUT = 5.0  # s to connect: with import and spec checks the CLI answers in < 10 s
#: s a Dask study waits with no live worker before it fails, naming the cause
NO_WORKERS_WAIT = 30.0


def connect(address: str):
    """A Client of the scheduler at ``address``, or ValueError within
    SCHEDULER_TIMEOUT + 0.5 s: distributed's own timeout does not bound the
    handshake (a server that accepts TCP but never answers held it 120 s and
    more), so the Client is made on a helper thread the caller stops waiting for."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a core dependency
        raise ValueError("--scheduler needs dask distributed") from None
    box: dict[str, Any] = {}

    def make():
        try:
            box["client"] = Client(address, timeout=SCHEDULER_TIMEOUT, set_as_default=False)
        except BaseException as exc:  # reported on the caller's thread
            box["error"] = exc

    helper = threading.Thread(target=make, name="ehsvctl-dask-connect", daemon=True)
    helper.start()
    helper.join(SCHEDULER_TIMEOUT + 0.5)  # its own OSError comes at SCHEDULER_TIMEOUT
    exc = box.get("error")
    if helper.is_alive():  # TCP accepted (or still trying) but no Dask handshake
        raise ValueError(
            f"cannot reach the Dask scheduler at {address} within {SCHEDULER_TIMEOUT + 0.5:g} s "
            "(no answer to the Dask handshake: not a Dask scheduler, or stuck)"
        )
    if isinstance(exc, (OSError, TimeoutError, ValueError)):
        raise ValueError(
            f"cannot reach the Dask scheduler at {address} within {SCHEDULER_TIMEOUT:g} s "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})"
        ) from None
    if exc is not None:
        raise exc
    return box["client"]


def warn_threads(client) -> None:
    """One chunk at a time per worker process (the cached integrators share
    buffers): a worker's other threads idle."""
    workers = client.scheduler_info().get("workers", {})
    many = sorted(a for a, w in workers.items() if int(w.get("nthreads", 1)) > 1)
    if many:
        warn(f"{len(many)} Dask worker(s) have more than one thread (e.g. {many[0]}); each "
             "process runs one chunk at a time: start workers with --nthreads 1 "
             "--nworkers N (docs/study.md)")  # fmt: skip


def run(client, spec, todo, finished):
    """Run the chunks on Dask as they finish; the study's budget and the
    cluster's workers are checked every second (a cluster whose workers all
    died would otherwise be waited on forever)."""
    from distributed import as_completed

    warn_threads(client)

    spec_dict, digest = spec.to_dict(), spec.digest()
    metrics = en.user_metrics(spec.metrics)
    futures = [
        client.submit(
            en.run_chunk, spec_dict, digest, k, r, metrics, pure=False, key=f"study-{digest}-{k}"
        )
        for k, r in todo
    ]
    ready = as_completed(futures, loop=client.loop)
    no_workers_since, checked = None, time.monotonic()
    try:
        while not ready.is_empty():
            if ready.has_ready():
                for fut in ready.next_batch(block=False):
                    k, rows, _ = fut.result()
                    finished(k, rows)
                continue
            with ready.thread_condition:  # notified as a future finishes
                ready.thread_condition.wait(0.2)
            now = time.monotonic()
            if now - checked < 1.0:
                continue
            checked = now
            idle = not client.scheduler_info().get("workers")
            no_workers_since = (no_workers_since or now) if idle else None
            idle_s = now - no_workers_since if no_workers_since is not None else 0.0
            try:
                local.guard_check()  # the study's budget (--max-time)
            except BudgetExceeded as exc:
                if not idle:
                    raise
                raise BudgetExceeded(
                    f"{exc}; the Dask cluster{_where(client)} has had no live workers for "
                    f"{idle_s:.3g} s"
                ) from None
            if not idle:
                continue
            if idle_s >= NO_WORKERS_WAIT:
                raise ValueError(
                    f"the Dask cluster{_where(client)} has had no live workers for "
                    f"{NO_WORKERS_WAIT:g} s, {ready.count()} chunk(s) of the study not run "
                    "(finished chunks are kept for --resume)"
                )
    finally:
        client.cancel(futures)


def _where(client) -> str:
    address = getattr(getattr(client, "scheduler", None), "address", None)
    return f" at {address}" if address else ""
