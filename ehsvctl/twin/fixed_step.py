"""Fixed-step integration of the EHA for real-time use (and its export to C).

A real-time target advances the model by one fixed step per frame, so the
step must stay stable at the actuator's stiffness (dry friction regularised
over v_eps = 0.1 mm/s, the play's 0.1 ms take-up, the spool end-stops: real
eigenvalues down to about -1e4 1/s) with a step of milliseconds.  Explicit
methods would need h < ~0.2 ms.  Here the step is implicit:

``"sdirk2"`` (default)
    Alexander's two-stage, L-stable, stiffly accurate singly diagonally
    implicit Runge-Kutta method of order 2, gamma = 1 - 1/sqrt(2)::

        Y1 = x + gamma h f(Y1)
        Y2 = x + (1 - gamma) h f(Y1) + gamma h f(Y2),     x_next = Y2

``"euler"``
    Backward (implicit) Euler, order 1, L-stable.

Each stage equation is solved by a fixed number of Newton iterations with the
exact AD Jacobian evaluated at every iterate and a symbolic QR solve, all
inside one CasADi SX graph, so the generated C step has no loop, no branch
and no allocation: its cost is the same every frame (what a real-time
scheduler needs).  The step also returns the max-norm of the last stage
residual (scaled states) so a caller can see a step that did not converge.

Inputs are held over each step at their value at its start (zero-order
hold, right-continuous like :class:`~ehsvctl.eha.Scenario`); with the
scenario's switch times on the step grid this is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..eha import integrators as ig

__all__ = [
    "METHODS",
    "step_function",
    "run_fixed",
    "FixedStepResult",
    "simulate_fixed",
    "input_samples",
    "p_values",
]

#: fixed-step methods and their order
METHODS = {"sdirk2": 2, "euler": 1}
_GAMMA = 1.0 - 1.0 / math.sqrt(2.0)


def _newton(f, J, x, y0, c, h, gamma, n_iter):
    """Solve y = x + c + gamma h f(y) from y0 by ``n_iter`` Newton iterations.

    Returns the iterate and the residual at it (both SX).
    """
    n = x.numel()
    eye = ca.SX.eye(n)
    y = y0
    for _ in range(n_iter):
        r = y - x - c - gamma * h * f(y)
        y = y - ca.solve(eye - gamma * h * J(y), r)
    return y, y - x - c - gamma * h * f(y)


def p_values(eha) -> np.ndarray:
    """Parameter vector of an EHA point (empty for a plain EHA)."""
    return np.asarray(getattr(eha, "p_values", np.zeros(0)), dtype=float)


def step_function(
    eha, method: str = "sdirk2", n_newton: int = 2, name: str = "eha_step", loop: str = "closed"
):
    """``Function(name, [x, u, p, h], [x_next, resid])`` for the EHA.

    Parameters
    ----------
    eha : EHA or EHAPoint
        An explicit-law EHA (the HF DAE needs its port-pressure solve); for a
        point of a :class:`~ehsvctl.eha.parametric.ParametricEHA` the free
        parameters are the input ``p`` (empty otherwise).
    method : {"sdirk2", "euler"}
    n_newton : int
        Newton iterations per implicit stage (>= 1).
    name : str
        Function name (the C symbol after code generation).
    loop : {"closed", "current"}
        Inputs (com, load, psr), or (i, load, psr) for the actuator driven by
        a given servo current (:meth:`ehsvctl.EHA.dae`).

    Returns
    -------
    casadi.Function
        Scaled state ``x`` (see ``eha.x_scale()``), inputs ``u`` held over the
        step, parameters ``p``, step ``h`` [s] -> next scaled state and the
        max-norm of the final stage residual.
    """
    if method not in METHODS:
        raise ValueError(f"method={method!r}; allowed: {', '.join(map(repr, METHODS))}")
    if not (isinstance(n_newton, int) and 1 <= n_newton <= 10):
        raise ValueError(f"n_newton={n_newton!r}; allowed: integer in [1, 10]")
    if eha.implicit:
        raise ValueError(
            f"fixed-step export needs an explicit valve law; {eha.name} (incompressible) "
            "is a DAE; use linear, A, C1, C2, C3 or C5"
        )
    m = eha.dae(loop)
    x, u = m.x, m.u
    p = m.p if m.p is not None else ca.SX(0, 1)
    h = ca.SX.sym("h")
    ode = ca.Function("rhs", [x, u, p], [m.ode])
    jac = ca.Function("jac_x", [x, u, p], [ca.jacobian(m.ode, x)])

    def f(y):
        return ode(y, u, p)

    def J(y):
        return jac(y, u, p)

    zero = ca.SX.zeros(x.numel())
    if method == "euler":
        y, r = _newton(f, J, x, x, zero, h, 1.0, n_newton)
    else:
        y1, r1 = _newton(f, J, x, x, zero, h, _GAMMA, n_newton)
        c2 = (1.0 - _GAMMA) * h * f(y1)
        y, r = _newton(f, J, x, y1, c2, h, _GAMMA, n_newton)
        r = ca.fmax(ca.norm_inf(r1), ca.norm_inf(r))
    resid = ca.norm_inf(r)
    return ca.Function(name, [x, u, p, h], [y, resid], ["x", "u", "p", "h"], ["x_next", "resid"])


def run_fixed(eha, x0, U, h: float, loop: str = "closed", method="sdirk2", n_newton=2):
    """Integrate from scaled state ``x0`` with inputs ``U`` (3 x n, column k held
    over step k); returns (states 6.. x n+1, outputs dict, residuals n).

    The steps are CasADi's ``mapaccum`` of :func:`step_function` (cached per
    model, loop, method, n and h).
    """
    U = np.asarray(U, dtype=float)
    n = U.shape[1]
    key = ("fixed", eha.cache_key, loop, method, n_newton, n)
    hit = ig.cached(key)
    if hit is None:
        S = step_function(eha, method, n_newton, loop=loop)
        m = eha.dae(loop)
        out = m.output_function(with_p=True).map(n + 1)
        hit = ig.remember(key, (S.mapaccum("run", n, [0], [0]), out, m.output_names))
    run, out, names = hit
    p = p_values(eha)
    X, R = run(x0, U, p, h)
    X = np.hstack([np.asarray(x0, dtype=float).reshape(-1, 1), np.asarray(X)])
    Uo = np.hstack([U, U[:, -1:]])
    Y = np.asarray(out(X, np.zeros((0, n + 1)), Uo, np.tile(p[:, None], (1, n + 1))))
    return X, {k: Y[i] for i, k in enumerate(names)}, np.asarray(R, dtype=float).ravel()


def input_samples(scenario, times) -> np.ndarray:
    """Inputs (3 x n: com, load, psr) held from each time of ``times``."""
    ins = scenario.inputs_at(np.asarray(times, dtype=float))
    return np.vstack([np.asarray(ins[k], dtype=float) for k in ("com", "load", "psr")])


@dataclass
class FixedStepResult:
    """Trajectory of a fixed-step run: ``t``, physical outputs by name and the
    final stage residual of each step (``resid[k]``: step from ``t[k]``)."""

    t: np.ndarray
    signals: dict
    h: float
    method: str
    resid: np.ndarray

    @property
    def max_resid(self) -> float:
        return float(np.max(self.resid))

    def __getitem__(self, name):
        return self.t if name == "t" else self.signals[name]


def simulate_fixed(eha, scenario, h: float, method: str = "sdirk2", n_newton: int = 2):
    """Run the fixed-step method over ``scenario`` in CasADi (no compiler needed).

    The same Function the C export generates, evaluated by CasADi's virtual
    machine with ``mapaccum``: the reference for the compiled harness and the
    tool to choose a step size.

    Returns
    -------
    FixedStepResult
        Outputs ``x, v, xs, p12, q, i`` (SI) at t = k h, k = 0..N.
    """
    if not (np.isfinite(h) and 0.0 < h <= scenario.t_end):
        raise ValueError(f"step h={h!r} s; allowed range (0, t_end={scenario.t_end:g}] s")
    n = int(round(scenario.t_end / h))
    if n > 2_000_000:
        raise ValueError(f"t_end / h = {n} steps; allowed <= 2e6")
    t = np.arange(n + 1) * h
    U = input_samples(scenario, t)
    x0, _ = eha.initial_state(scenario.x0, float(U[1, 0]), float(U[2, 0]))
    _, signals, resid = run_fixed(eha, x0, U[:, :-1], h, "closed", method, n_newton)
    return FixedStepResult(t, signals, float(h), method, resid)
