"""Sine-dwell frequency response of the nonlinear EHA (default com -> x_J).

From a trimmed operating point the nonlinear DAE is driven with
``u_k = u_k0 + a sin(w t)`` on one input (``com`` by default; ``load`` or
``psr`` too) and integrated with CVODES (IDAS for HF) for a whole number of
periods; after the transient has settled, the first harmonic of the chosen
output (``x`` by default; any linearisation output, e.g. ``p12``) is fitted by
least squares on (sin, cos, 1, t) and divided by ``a``.

The sine enters the CasADi DAE exactly, not as a sampled input: time is
rescaled to the phase tau = w t, so dx/dtau = f(x, z, u(tau)) / w with
u(tau) = com0 + a sin(tau).  One integrator (with w, a and the inputs as
parameters) then serves every frequency and amplitude.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import casadi as ca
import control as ct
import numpy as np

from .. import guard
from .._params import finite_number
from ..errors import SimulationError
from ..plausibility import check_dwell
from ._model import compiled
from .trim import check_op

if TYPE_CHECKING:
    from .._typing import ArrayLike
    from ..eha import EHA
    from .trim import OperatingPoint


__all__ = ["estimate_frequency_response", "first_harmonic"]


def first_harmonic(t, y, omega):
    """Least-squares first harmonic of ``y(t)`` at ``omega`` [rad/s].

    Fits y = s sin(wt) + c cos(wt) + b0 + b1 (t - mean t) and returns the
    complex amplitude ``s + 1j c`` (so y = Im(X e^{jwt}) for X = s + jc, the
    phasor of a sine), and the relative residual RMS of the fit.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    tm = t - t.mean()
    M = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t), tm])
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    res = y - M @ coef
    amp = math.hypot(coef[0], coef[1])
    rel = float(np.sqrt(np.mean(res**2)) / amp) if amp > 0 else math.inf
    return complex(coef[0], coef[1]), rel


def _integrator(cm, samples: int, periods: int, opts_key, drive: int):
    key = ("sine", samples, periods, opts_key, drive)
    if key in cm._sim:
        return cm._sim[key]
    MXs = ca.MX.sym
    x, z = MXs("x", cm.nx), MXs("z", cm.nz)
    tau = MXs("tau")
    p = MXs("p", 2 + cm.nu + cm.np)  # amplitude, omega, trimmed inputs u0, model parameters
    amp, w, u0, pm = p[0], p[1], p[2 : 2 + cm.nu], p[2 + cm.nu :]
    sel = np.zeros(cm.nu)
    sel[drive] = 1.0
    u = u0 + amp * ca.sin(tau) * ca.DM(sel)
    dae = {"x": x, "p": p, "t": tau, "ode": cm.f(x, z, u, pm) / w}
    if cm.nz:
        dae["z"] = z
        dae["alg"] = cm.g(x, z, u, pm)
    grid = np.linspace(0.0, 2 * math.pi * periods, samples * periods + 1)
    reltol, abstol = opts_key
    # dense LU as in the simulator (sparse LU stalls Newton at saturation corners)
    opts = dict(reltol=reltol, abstol=abstol, max_num_steps=200000, linear_solver="lapacklu")
    F = ca.integrator("sine_dwell", "idas" if cm.nz else "cvodes", dae, 0.0, grid[1:], opts)
    cm._sim[key] = (F, grid)
    return cm._sim[key]


def _run(b, F, args, w):
    """One dwell integration under budget ``b``; a solver failure is a SimulationError."""
    try:
        return b.call(F, **args)
    except SimulationError:
        raise
    except RuntimeError as exc:
        raise SimulationError(
            f"model {b.model}: sine dwell at omega = {w:g} rad/s failed: "
            f"{str(exc).strip().splitlines()[-1]}"
        ) from None


def estimate_frequency_response(
    eha: EHA,
    op: OperatingPoint,
    omega: ArrayLike,
    amplitude: float,
    *,
    periods_fit: int = 3,
    settle: float | None = None,
    samples: int = 48,
    reltol: float = 1e-9,
    abstol: float = 1e-11,
    return_fit: bool = False,
    input: str = "com",
    output: str = "x",
    max_wall_time: float | None = None,
) -> ct.FrequencyResponseData | tuple[ct.FrequencyResponseData, np.ndarray]:
    """Frequency response of the nonlinear EHA by sine dwell (default com -> x_J).

    Parameters
    ----------
    eha : ehsvctl.EHA
        The actuator (any valve law).
    op : OperatingPoint
        Trimmed operating point (:func:`ehsvctl.trim`) around which to dwell.
    omega : array_like
        Frequencies [rad/s].
    amplitude : float
        Amplitude of the driven input in its SI unit (command [m], load [N],
        supply pressure [Pa]); small for a linear-like answer, larger to see
        how the nonlinear laws change the response with amplitude.
    periods_fit : int
        Number of whole periods used for the fit (after settling).
    settle : float, optional
        Settling time [s] before the fit window; default: 12 / (slowest
        decay rate of input -> output in the exact linearisation at ``op``), clipped
        to [0.05, 2] s, and never less than two periods.
    samples : int
        Samples per period.
    return_fit : bool
        Also return the per-frequency relative fit residual.
    input : {"com", "load", "psr"}
        The input driven by the sine.
    output : str
        The output fitted: one of the linearisation outputs (x, v, xs, p12, i, q).
    max_wall_time : float, optional
        Wall-clock budget [s] for all frequencies; default: the enclosing one,
        else 300 s (:mod:`ehsvctl.guard`).  Past it: BudgetExceeded.

    Returns
    -------
    control.FrequencyResponseData
        Complex response output/input at ``omega``, named by ``input`` and ``output``.
    """
    from .linearize import _check_args

    _check_args(eha, op)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if omega.ndim != 1 or omega.size == 0 or np.any(~np.isfinite(omega)) or np.any(omega <= 0):
        raise ValueError("omega must be positive finite frequencies [rad/s]")
    a = finite_number("amplitude", amplitude, "SI units of the input")
    if not (math.isfinite(a) and a > 0):
        raise ValueError(f"amplitude={amplitude!r} must be a positive input amplitude (SI)")
    if int(periods_fit) < 1 or int(samples) < 8:
        raise ValueError("periods_fit must be >= 1 and samples >= 8 per period")
    cm = compiled(eha, "closed")
    check_op(cm, eha, op)
    drive = cm.index(input)
    check_dwell(eha, op, input, a)  # the excursion stays in the physical envelope
    iy = cm.index(output, "output")
    if settle is None:
        from .linearize import drop_unobservable, linearize

        # the exact (regularised) Jacobian: from rest a dry-friction point starts stuck
        sysl = linearize(
            eha, op, loop="closed", outputs=[output], warn=False, friction="regularised"
        )
        # modes the input cannot reach the output through (the play's load side) do not matter
        B, D = sysl.B[:, drive : drive + 1], sysl.D[:, drive : drive + 1]
        G = drop_unobservable(ct.ss(sysl.A, B, sysl.C, D, states=sysl.state_labels))
        poles = G.poles() if G.nstates else np.array([-1.0])
        rates = -poles.real[poles.real < -1e-9]
        settle = 12.0 / rates.min() if rates.size else 0.3  # transient e^-12
        settle = float(np.clip(settle, 0.05, 2.0))
    x0 = np.asarray(op.x_scaled, float)
    z0 = np.asarray(op.z_scaled, float) if cm.nz else np.zeros(0)
    u0 = np.asarray(op.u, float)
    H = np.empty(omega.size, complex)
    fit = np.empty(omega.size)
    with guard.budget("sine dwell", eha.valve.name, max_wall_time) as b:
        for k, w in enumerate(omega):
            b.check()
            n_settle = max(2, math.ceil(settle * w / (2 * math.pi)))
            periods = n_settle + int(periods_fit)
            guard.check_count("sine-dwell samples (periods x samples)", periods * samples, 2e6)
            F, grid = _integrator(cm, int(samples), periods, (reltol, abstol), drive)
            p = np.concatenate([[a, w], u0, eha.p_values])
            args = dict(x0=x0, p=p)
            if cm.nz:
                args["z0"] = z0
            r = _run(b, F, args, w)
            X = np.asarray(r["xf"])
            Z = np.asarray(r["zf"]) if cm.nz else np.zeros((0, X.shape[1]))
            tau = grid[1:]
            U = u0[:, None] + np.outer(np.eye(cm.nu)[drive], a * np.sin(tau))
            Y = np.asarray(cm.y.map(X.shape[1])(X, Z, U, eha.p_values))
            keep = tau >= 2 * math.pi * n_settle - 1e-12
            t = tau[keep] / w
            X1, rel = first_harmonic(t, Y[iy, keep], w)
            H[k] = X1 / a
            fit[k] = rel
    frd = ct.FrequencyResponseData(
        H.reshape(1, 1, -1), omega, inputs=[input], outputs=[output], name="sine_dwell"
    )
    return (frd, fit) if return_fit else frd
