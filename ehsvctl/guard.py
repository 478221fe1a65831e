"""Bounded work: wall-clock budgets, interrupts and size limits.

Every simulation, trim, tune and sine dwell runs inside :func:`budget`::

    with guard.budget("simulate", eha.name, max_wall_time, horizon=t_end) as b:
        b.check(t)            # between native calls: raises BudgetExceeded past the deadline
        b.call(F, *args)      # a native (CasADi) call, stopped at the deadline or on Ctrl-C

``max_wall_time`` is seconds (``math.inf``: no limit); ``None`` takes the
enclosing budget (a simulate inside a tune, every call inside a CLI command
with ``--max-time``) or else :data:`DEFAULT_WALL_TIME` of the kind.  Past the
deadline the run raises :class:`~ehsvctl.errors.BudgetExceeded` (a
SimulationError) naming the model, the work, the simulated time reached and
the budget.

How a native call is stopped (measured; ``docs/robustness.md``): CasADi 3.8
calls Python's ``PyErr_CheckSignals`` before every right-hand-side, residual
and Jacobian evaluation of SUNDIALS and of its rootfinders.  On the main
thread an interval timer (``SIGALRM``) fires at the deadline; its handler
raises inside that check, CasADi aborts the call (reported as an
unrecoverable residual failure, text ``KeyboardInterrupt``) and
:meth:`Budget.native` turns it into BudgetExceeded.  Ctrl-C (SIGINT) takes
the same route and comes out as ``KeyboardInterrupt``.  Calls with no
callback (a JIT-compiled Rosenbrock integrator, gcc) and any call on another
thread (Python runs signal handlers on the main thread only) are bounded by
the checks between calls; the CLI's parent process bounds everything
(:mod:`ehsvctl.cli._supervise`).

Cost on the fast path: two ``setitimer`` calls per outermost budget and a
``sys.stderr`` swap per native call, ~2 us on a ~4 ms seed run; the handlers
are installed once, on first use, and only over Python's defaults.
"""

from __future__ import annotations

import importlib
import io
import math
import signal
import sys
import threading
import time

from .errors import BudgetExceeded

# the C getsignal: the public one converts to an enum, ~50x slower
_getsignal = getattr(importlib.import_module("_signal"), "getsignal", signal.getsignal)

__all__ = [
    "DEFAULT_WALL_TIME",
    "MAX_SAMPLES",
    "MAX_WALL_TIME",
    "budget",
    "remaining",
    "Budget",
    "check_count",
    "resolve_wall_time",
]

#: Default wall-clock budgets [s] of a top-level call.  Generous: the seed
#: bench takes ~0.1 s, a tune ~3 s, a report ~6 s on one core; a budget
#: bounds a stuck run, it does not pace a healthy one.
DEFAULT_WALL_TIME = {
    "simulate": 120.0,
    "trim": 30.0,
    "sine dwell": 300.0,
    "tune": 900.0,
    "bench": 900.0,
    "report": 1800.0,
}
_KINDS_OTHER = 600.0
#: Longest finite budget [s] (~116 days): a longer one is no budget (use inf), and
#: the interval timer cannot be set that far (OverflowError past ~9e9 s).
MAX_WALL_TIME = 1e7
#: Output samples of one simulation at most (t_end / dt), checked before any
#: array is made: 1e6 samples of ~15 signals are ~120 MB.
MAX_SAMPLES = 1e6

_MAIN_ID = threading.main_thread().ident
_get_ident = threading.get_ident


class _State(threading.local):
    def __init__(self):
        self.stack: list[Budget] = []
        self.in_native = False
        self.tripped = False  # the armed deadline passed (main thread: timer)
        self.interrupted = False  # SIGINT seen during a native call
        self.timer = False  # our interval timer is armed (main thread only)


_STATE = _State()
_INSTALLED = {"done": False}


class _Alarm(BaseException):
    """Raised by the timer handler inside a native call (never escapes this module)."""


def _on_alarm(signum, frame):
    st = _STATE  # the handler runs on the main thread
    if not st.timer:  # not our timer: the default action (terminate)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.raise_signal(signal.SIGALRM)
        return
    st.tripped = True
    if st.in_native:
        raise _Alarm()


def _on_sigint(signum, frame):
    # Python's default, plus a note: inside CasADi the KeyboardInterrupt is
    # swallowed into a solver failure, and this says what it was
    if _STATE.in_native:
        _STATE.interrupted = True
    raise KeyboardInterrupt


def _install() -> bool:
    """Install the handlers once, over Python's defaults only; True if the timer is ours."""
    if not _INSTALLED["done"]:
        _INSTALLED["done"] = True
        if _getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _on_sigint)
        if _getsignal(signal.SIGALRM) in (signal.SIG_DFL, None):
            signal.signal(signal.SIGALRM, _on_alarm)
    return _getsignal(signal.SIGALRM) is _on_alarm


def resolve_wall_time(
    max_wall_time, kind: str = "simulate", name: str = "max_wall_time"
) -> float | None:
    """Validated budget [s]; None stays None (inherit or default)."""
    if max_wall_time is None:
        return None
    if isinstance(max_wall_time, bool) or not isinstance(max_wall_time, (int, float)):
        raise TypeError(
            f"{name}={max_wall_time!r} must be a number of seconds (or None: default, "
            "math.inf: no limit)"
        )
    v = float(max_wall_time)
    if not (0 < v <= MAX_WALL_TIME or v == math.inf):
        raise ValueError(
            f"{name}={v:g} s; allowed range (0, {MAX_WALL_TIME:g}] s, or inf (no limit)"
        )
    return v


class Budget:
    """One budget: a context manager made by :func:`budget` (see there)."""

    __slots__ = (
        "kind", "model", "limit", "deadline", "source", "horizon", "reached", "t0", "_buf",
        "_max", "_owner",
    )  # fmt: skip

    def __init__(self, kind, model, max_wall_time, horizon, source):
        self.kind, self.model, self.horizon = kind, model, horizon
        name = source.split("=", 1)[0] if source else "max_wall_time"  # --max-time
        self._max, self.source = resolve_wall_time(max_wall_time, kind, name), source
        self.reached = 0.0 if horizon is not None else None  # simulated time reached [s]
        self._buf = None

    def __enter__(self) -> Budget:
        st = _STATE
        stack = st.stack
        outer = stack[-1] if stack else None
        self.t0 = now = time.perf_counter()
        limit = self._max
        self._owner = self  # the budget whose deadline binds (named in the message)
        if limit is None and outer is not None:
            self._owner = outer._owner
        else:
            if limit is None:
                limit = DEFAULT_WALL_TIME.get(self.kind, _KINDS_OTHER)
            self.deadline, self.limit = now + limit, limit
            if outer is not None and outer.deadline < self.deadline:
                self._owner = outer._owner
        if self._owner is not self:
            self.deadline, self.limit = self._owner.deadline, self._owner.limit
        if not stack:
            st.interrupted = False
            if _get_ident() == _MAIN_ID and self.deadline < math.inf:
                # our timer only where no one else's is running
                st.timer = _install() and signal.getitimer(signal.ITIMER_REAL)[0] == 0.0
        stack.append(self)
        _arm(st)
        return self

    def __exit__(self, *exc):
        st = _STATE
        st.stack.pop()
        st.tripped = False
        _arm(st)
        return False

    @property
    def remaining(self) -> float:
        return self.deadline - time.perf_counter()

    def exceeded(self, reached: float | None = None) -> BudgetExceeded:
        """The BudgetExceeded error of this budget, at simulated time ``reached``."""
        reached = self.reached if reached is None else reached
        where = ""
        if reached is not None:
            where = f" at simulated t = {reached:.6g} s"
            if self.horizon is not None:
                where += f" of {self.horizon:g} s"
        spent = time.perf_counter() - self.t0
        return BudgetExceeded(
            f"model {self.model}: {self.kind} stopped{where} after {spent:.3g} s of wall "
            f"time: budget {self._owner._name()} exceeded"
        )

    def _name(self) -> str:
        # formatted only when needed (~1 us)
        if self.source is None:
            default = " (default for " + self.kind + ")" if self._max is None else ""
            self.source = f"max_wall_time={self.limit:g} s{default}"
        return self.source

    def check(self, reached: float | None = None) -> None:
        """Raise BudgetExceeded if the deadline passed (or KeyboardInterrupt on Ctrl-C)."""
        if reached is not None:
            self.reached = reached
        st = _STATE
        if st.interrupted:
            st.interrupted = False
            raise KeyboardInterrupt
        if st.tripped or time.perf_counter() > self.deadline:
            raise self.exceeded()

    def native(self) -> _Native:
        """Context manager for a native call; ``as rec``: ``rec.text`` is what the
        call printed on ``sys.stderr`` (SUNDIALS' messages), kept off the terminal.

        A RuntimeError of the call is re-raised unchanged unless the deadline or
        Ctrl-C caused it (then BudgetExceeded / KeyboardInterrupt).
        """
        return _Native(self)

    def call(self, fn, *args, **kwargs):
        """``fn(*args, **kwargs)`` as a native call (see :meth:`native`)."""
        with _Native(self):
            return fn(*args, **kwargs)


class _Native:
    """A native call under a budget (one capture buffer per budget)."""

    __slots__ = ("budget", "old", "pos", "text")

    def __init__(self, budget):
        self.budget = budget
        self.text = ""

    def __enter__(self):
        b = self.budget
        if b._buf is None:
            b._buf = io.StringIO()
        self.pos = b._buf.tell()
        self.old, sys.stderr = sys.stderr, b._buf
        _STATE.in_native = True
        return self

    def __exit__(self, etype, exc, tb):
        st = _STATE
        st.in_native = False
        sys.stderr = self.old
        buf = self.budget._buf
        if buf.tell() != self.pos:
            self.text = buf.getvalue()[self.pos :]
        if etype is not None and not issubclass(etype, (RuntimeError, _Alarm)):
            return False
        text = self.text
        if st.interrupted or ("KeyboardInterrupt" in text and not st.tripped):
            st.interrupted = False
            raise KeyboardInterrupt
        if st.tripped or etype is _Alarm or "KeyboardInterrupt" in text:
            raise self.budget.exceeded() from None
        return False


def _arm(st) -> None:
    """Point the main thread's timer at the innermost deadline (or stop it)."""
    if not st.timer:
        return
    if st.stack:
        left = st.stack[-1].deadline - time.perf_counter()
        if left <= 0:
            st.tripped = True
        else:
            signal.setitimer(signal.ITIMER_REAL, left)
    else:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        st.timer = False


def budget(kind: str, model: str, max_wall_time=None, *, horizon=None, source=None) -> Budget:
    """A wall-clock budget for one piece of work (use as ``with budget(...) as b``).

    Parameters
    ----------
    kind : str
        What runs: ``"simulate"``, ``"trim"``, ``"tune"``, ``"sine dwell"``, ...
    model : str
        Model name for the message (valve law, or a command).
    max_wall_time : float, optional
        Seconds (``math.inf``: none); None inherits the enclosing budget, else
        :data:`DEFAULT_WALL_TIME` of ``kind``.  Validated here (TypeError,
        ValueError naming it).
    horizon : float, optional
        Simulated end time [s], quoted in the message with the time reached.
    source : str, optional
        How the budget is named in the message (default ``max_wall_time=...``;
        the CLI says ``--max-time=...``).
    """
    return Budget(kind, model, max_wall_time, horizon, source)


def remaining() -> float:
    """Seconds left in the innermost open budget of this thread (inf outside any).

    A caller that catches BudgetExceeded from work it bounds itself (a study
    run) re-raises where this is <= 0: the enclosing budget is spent.
    """
    stack = _STATE.stack
    return stack[-1].remaining if stack else math.inf


def check_count(name: str, n, limit: float, what: str = "samples") -> int:
    """Validate a grid size or sample count before anything is allocated."""
    try:
        v = float(n)
    except (TypeError, ValueError):
        raise TypeError(f"{name}={n!r} must be a number of {what}") from None
    if not (math.isfinite(v) and 1 <= v <= limit):
        raise ValueError(f"{name} = {v:.3g} {what}; allowed range [1, {limit:.3g}]")
    return int(v)
