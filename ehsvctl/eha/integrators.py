"""The simulator's CasADi integrators: solver choice, options, JIT and cache.

Solvers (``simulate(..., solver=...)``):

``"auto"`` (default)
    CVODES (BDF, Newton, dense LU) for the explicit laws, IDAS for HF with its
    port pressures as algebraic states: one integrator per segment of constant
    inputs.
``"rosenbrock"``
    CasADi's Rosenbrock-Wanner method: 8 stages, L-stable, stiffly accurate,
    order 5 with an embedded order 4, linearly implicit (one Jacobian and one
    sparse QR per step, no Newton iterations), for ODEs and semi-explicit
    index-1 DAEs alike.  On an ODE one integrator covers the whole scenario:
    each segment is a *control group*, a run of steps that starts afresh at the
    switch time, so no step straddles an input discontinuity (the HF DAE keeps
    one integrator per segment; see ``runner._Runner``).  With ``jit=True`` the whole
    integrator is generated as C and compiled (once per machine: the library
    is kept on disk, :mod:`ehsvctl.eha.jitcache`), so its rhs and Jacobian
    calls cost no per-call overhead; step counters are then not recorded.  Its graph
    has every ``exp`` tail below ``exp(-EXP_FLOOR)`` set to zero
    (:func:`cut_exp_tails`): the only difference from CVODES's graph.
"""

from __future__ import annotations

import time
from collections import OrderedDict

import casadi as ca
import numpy as np

from .._scratch import jit_workdir
from .._warn import warn
from . import jitcache

__all__ = [
    "SOLVERS",
    "resolve_solver",
    "build",
    "ramped",
    "counters",
    "cut_exp_tails",
    "EXP_FLOOR",
    "Buffered",
    "jit_options",
    "compile_or_vm",
    "jit_broken",
    "mark_jit_broken",
    "cached",
    "remember",
    "clear",
]

SOLVERS = ("auto", "cvodes", "idas", "rosenbrock", "fast")
COUNTERS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")
#: Rosenbrock statistics under the CVODES/IDAS counter names (no Newton iterations)
_ROSENBROCK_NAMES = dict(
    nsteps="n_steps", nfevals="n_rhs", nlinsetups="n_jac", netfails="n_reject"
)

#: exp(y) is taken as 0 for y < -EXP_FLOOR in Rosenbrock's graph (None: off)
EXP_FLOOR: float | None = 100.0

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 256
#: set once a JIT compilation failed (no working C compiler): warn once, then skip
_JIT = {"broken": False}


def clear() -> None:
    _CACHE.clear()


def cached(key):
    """The cached value for ``key`` (marked recently used), or None."""
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
    return hit


def remember(key, value):
    """Store in the bounded LRU cache; returns ``value``."""
    _CACHE[key] = value
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def jit_broken() -> bool:
    return _JIT["broken"]


def mark_jit_broken() -> None:
    _JIT["broken"] = True


def resolve_solver(eha, solver: str) -> str:
    """The CasADi plugin for ``solver`` on this model (ValueError if it cannot run it)."""
    if solver not in SOLVERS:
        raise ValueError(f"solver={solver!r}; allowed: {', '.join(map(repr, SOLVERS))}")
    if solver == "fast":  # tried first; simulate() falls back to "auto"
        return "rosenbrock"
    if solver == "auto":
        return "idas" if eha.implicit else "cvodes"
    if solver == "cvodes" and eha.implicit:
        raise ValueError(
            f"solver='cvodes' cannot integrate {eha.name} (a DAE: its port "
            "pressures are algebraic); allowed: 'auto', 'idas', 'rosenbrock'"
        )
    if solver == "idas" and not eha.implicit:
        raise ValueError(
            f"solver='idas' is for the HF DAE; {eha.name} here is an ODE; "
            "allowed: 'auto', 'cvodes', 'rosenbrock'"
        )
    return solver


def jit_options() -> dict:
    """CasADi JIT through gcc (``shell`` compiler, ``-O2``).

    No ``directory`` option: with it, CasADi 3.8 still writes an integrator's
    generated C file to the working directory but deletes it from the other
    place, so the file would be left behind.  Instead every JIT build runs in
    :func:`ehsvctl._scratch.jit_workdir` (the process's private directory as
    working directory): nothing lands in the user's folder, and what a killed
    process leaves is removed by the next one.
    """
    # CasADi would delete its files at unload, i.e. after our atexit removal of
    # the whole scratch dir (a warning per file): we remove them instead
    return dict(
        jit=True,
        compiler="shell",
        jit_cleanup=False,
        # -w: gcc's warnings on CasADi's generated code are noise on the user's stderr
        jit_options={"flags": ["-O2", "-w"], "verbose": False, "cleanup": False},
    )


def _no_jit(sopts: dict) -> dict:
    return {k: v for k, v in sopts.items() if k not in ("jit", "compiler", "jit_options")}


def _options(eha, plugin: str, opts: dict, groups) -> dict:
    o = {
        "reltol": opts["rtol"],
        "abstol": opts["atol"],
        "max_num_steps": int(opts["max_num_steps"]),
    }
    if plugin == "rosenbrock":
        o["control_group_size"] = [int(g) for g in groups]
        # a trial stage that overflows is reported once, as our SimulationError
        o["show_eval_warnings"] = False
    else:
        # Dense LAPACK LU: the system is small, and CasADi's sparse LU (csparse,
        # qr) stalled Newton on grid corners where Jacobian entries span 1e-150..1e4.
        o["linear_solver"] = "lapacklu"
        if eha.implicit:
            o["calc_ic"] = True
    if opts.get("jit") and not _JIT["broken"]:
        o.update(jit_options())
    return o


class Buffered:
    """A casadi.Function evaluated through persistent zero-copy numpy buffers.

    Converting DM results to numpy costs more than integrating a short
    segment; ``Function.buffer`` writes straight into these arrays
    (``args``/``res``: name -> (flat array, shape), column-major).
    """

    def __init__(self, f: ca.Function, names_in, names_out, compiled: bool = False):
        self.f = f
        #: generated and compiled as a whole (JIT Rosenbrock): it records no counters
        self.compiled = compiled
        self.buf, self._eval = f.buffer()
        # CasADi 3.8's stub declares set_arg/set_res(i, a, size); the binding takes
        # (i, a) only and reads the size off the buffer (a third argument raises).
        # warn_unused_ignores flags the ignores once a CasADi release fixes the stub.
        self.args, self.res = {}, {}
        for n in names_in:
            i = f.index_in(n)
            a = np.zeros(f.nnz_in(i))
            self.buf.set_arg(i, a.data)  # type: ignore[call-arg]  # stub: see above
            self.args[n] = (a, f.size_in(i))
        for n in names_out:
            i = f.index_out(n)
            a = np.zeros(f.nnz_out(i))
            self.buf.set_res(i, a.data)  # type: ignore[call-arg]  # stub: see above
            self.res[n] = (a, f.size_out(i))

    def stats(self) -> dict:
        return self.buf.stats()


def ramped(dae: dict) -> dict:
    """The DAE with inputs ``u(t) = a + b t`` on each control interval.

    The integrator's controls become ``(a, b)`` (twice the model's inputs) and
    the right-hand sides see ``a + b t``, with ``t`` the integrator's time, so
    the model keeps its own input contract.
    """
    u = dae["u"]
    sym = type(u)
    t, w = sym.sym("t"), sym.sym("w", 2 * u.numel())
    n = u.numel()
    out = dict(dae, t=t, u=w)
    for k in ("ode", "alg"):
        if k in dae:
            out[k] = ca.substitute(dae[k], u, w[:n] + w[n:] * t)
    return out


_DAE_IN = ("t", "x", "z", "p", "u")
_DAE_OUT = ("ode", "alg", "quad")


def cut_exp_tails(dae: dict, floor: float) -> dict:
    """The DAE with every ``exp(y)`` of its graph replaced by 0 where ``y < -floor``.

    Why: CasADi 3.8's Rosenbrock factorises ``I - gamma h J`` by its sparse QR,
    whose Householder step returns NaN for a column whose entries below the
    diagonal have a subnormal squared norm (entries of ~2e-162 to 1.5e-154:
    ``casadi.Linsol('qr')`` on ``[[1, 0], [1e-158, 1]]`` gives NaN).  The
    regularised kinks put exactly such entries in J: the derivative of a
    corner ``w log1p(exp(-|u|/w))`` is ``exp(-|u|/w)``, 1e-158 where a
    saturated current sits 364 corner widths past its limit.  Every trial
    stage is then NaN, the step shrinks to the minimum and the run fails
    (338 of the 1000 C5 points of the study benchmark; C2 at the seed bench).
    Below ``exp(-floor)`` (3.7e-44 for 100) the tails are zero in value and
    derivative, so J holds no entry between 0 and ~1e-44 times its chain
    factors; the values change by less than ``exp(-floor)`` times the corner
    width, far below the solver tolerances.  CVODES/IDAS keep the exact graph.
    A graph without ``exp``, or with operations other than SX's unary and
    binary ones, is returned unchanged.
    """
    ins = [k for k in _DAE_IN if k in dae]
    outs = [k for k in _DAE_OUT if k in dae]
    syms = [dae[k] for k in ins]
    if not all(isinstance(s, ca.SX) for s in syms):
        return dae
    f = ca.Function("cut", syms, [dae[k] for k in outs])
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    if ca.OP_EXP not in ops:
        return dae
    w: dict = {}  # the rebuilt graph, instruction by instruction
    res: list[list] = [[None] * f.nnz_out(i) for i in range(f.n_out())]
    for k, op in enumerate(ops):
        a, o = f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            w[o[0]] = syms[a[0]].nz[a[1]]
        elif op == ca.OP_OUTPUT:
            res[o[0]][o[1]] = w[a[0]]
        elif op == ca.OP_CONST:
            w[o[0]] = ca.SX(f.instruction_constant(k))
        elif op == ca.OP_EXP:
            y = w[a[0]]
            w[o[0]] = ca.if_else(y < -floor, 0.0, ca.exp(y))
        elif len(a) == 1:
            w[o[0]] = ca.SX.unary(op, w[a[0]])
        elif len(a) == 2:
            w[o[0]] = ca.SX.binary(op, w[a[0]], w[a[1]])
        else:  # pragma: no cover - SX graphs of the models hold none
            return dae
    out = dict(dae)
    for i, key in enumerate(outs):
        sp = f.sparsity_out(i)
        out[key] = ca.SX(sp, ca.vertcat(*res[i])) if res[i] else ca.SX(sp)
    return out


def build(eha, plugin: str, tout: np.ndarray, opts: dict, groups=None, ramp: bool = False):
    """Integrator over output times ``tout`` from t = 0 (cached): (Buffered, build s).

    ``groups``: Rosenbrock control-group sizes (outputs per segment).
    ``ramp``: controls are (a, b) with inputs a + b t (:func:`ramped`).
    """
    key = (
        eha.cache_key,
        plugin,
        tout.tobytes(),
        tuple(groups or ()),
        tuple(sorted(opts.items())),
        _JIT["broken"],
        ramp,
        EXP_FLOOR if plugin == "rosenbrock" else None,
    )
    hit = cached(key)
    if hit is not None:
        return hit, 0.0
    t0 = time.perf_counter()
    sopts = _options(eha, plugin, opts, groups)
    dae = eha.dae("closed").dae_dict()
    if ramp:
        dae = ramped(dae)
    if plugin == "rosenbrock" and EXP_FLOOR is not None:
        dae = cut_exp_tails(dae, EXP_FLOOR)
    name = f"eha_{eha.name}"
    if "jit" in sopts and plugin == "rosenbrock":
        # generated as a whole: compiled once per machine (jitcache)
        F = compile_or_vm(ca.integrator(name, plugin, dae, 0.0, tout, _no_jit(sopts)))
    elif "jit" in sopts:  # SUNDIALS: CasADi JITs its rhs and Jacobians
        try:
            with jit_workdir():  # gcc's temporaries in the private scratch dir
                F = ca.integrator(name, plugin, dae, 0.0, tout, sopts)
        except RuntimeError as exc:
            _broken(exc)
            F = ca.integrator(name, plugin, dae, 0.0, tout, _no_jit(sopts))
    else:
        F = ca.integrator(name, plugin, dae, 0.0, tout, sopts)
    names_in: tuple[str, ...] = ("x0", "u", "z0") if eha.implicit else ("x0", "u")
    if "p" in dae:
        names_in += ("p",)
    names_out = ("xf", "zf") if eha.implicit else ("xf",)
    compiled = plugin == "rosenbrock" and "jit" in sopts and not _JIT["broken"]
    return remember(key, Buffered(F, names_in, names_out, compiled)), time.perf_counter() - t0


def _broken(exc: Exception) -> None:
    mark_jit_broken()
    warn(
        f"JIT compilation unavailable ({str(exc).splitlines()[-1]}); "
        "using the CasADi virtual machine from now on",
        RuntimeWarning,
    )


def compile_or_vm(f: ca.Function) -> ca.Function:
    """``f`` compiled (:func:`ehsvctl.eha.jitcache.compiled`), or ``f`` itself on
    CasADi's virtual machine where no C compiler works (warned once)."""
    if _JIT["broken"]:
        return f
    try:
        return jitcache.compiled(f)
    except jitcache.CompileError as exc:
        _broken(exc)
        return f


def counters(B: Buffered, plugin: str) -> dict | None:
    """Step counters of the last run under CVODES names, or None where the
    integrator is compiled (Rosenbrock with JIT records none)."""
    if B.compiled:  # known without asking: stats() costs ~2 % of a compiled run
        return None
    try:
        st = B.stats()
    except RuntimeError:
        return None
    if plugin != "rosenbrock":
        return {k: int(st.get(k, 0)) for k in COUNTERS}
    out = {k: int(st.get(v, 0)) for k, v in _ROSENBROCK_NAMES.items()}
    if out["nsteps"] == 0:
        return None
    return dict(out, nniters=0, nncfails=0)
