"""Exact linearisation of the EHA into a ``control.StateSpace``.

The Jacobians are CasADi AD of the EHA graph at the operating point, in the
scaled states the model integrates, x_s = x / S with S = diag(x_scale)
(currents by i_rated, the spool by x_SM, pressures by 1e7 Pa, ...).  By
default the realisation is returned in those states (``units="scaled"``):
inputs and outputs stay SI, only the state coordinates differ from physical
ones, by the similarity transform x = S x_s, so every transfer function is the
same.  In physical states the matrices span ~30 decades (cond(A) ~ 3e29 for
the compressible C5), and a polynomial conversion (``control.tf``, the
``"poly"`` margins of ``control.stability_margins``) through slycot's
``tb04ad`` then returns L = 0, while SciPy's ``ss2tf`` does not: results
would depend on an optional package.  ``units="physical"`` gives A = S A_s
S^-1, B = S B_s, C = C_s S^-1 for reading entries by hand.  The result's
``state_scale`` attribute is S (ones in physical units), so x = state_scale
* state either way.  For HF the algebraic port pressures z (g(x, z, u) = 0) are
eliminated by the implicit-function theorem, dz = -g_z^-1 (g_x dx + g_u du).

Dry friction at v = 0 is the "stick" point of ``tanh(v / v_eps)``: its exact
slope F_s / v_eps (4e6 N s/m by default) acts as a huge damper that freezes
the jack for signals smaller than v_eps.  That is an artefact of the
regularisation, not of the physics of a sliding actuator, so by default
(``friction="viscous"``) the Jacobian at a stick point is taken with dry
friction removed (viscous friction only), which is the small-signal model of
the actuator while it moves; ``friction="regularised"`` gives the exact
Jacobian of the regularised model.  Either way the result carries the flag
and a warning is issued.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np

from .._args import require
from .._warn import warn as _warn
from ._model import compiled
from .flags import STICK
from .trim import check_op

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ..eha import EHA
    from .trim import OperatingPoint


__all__ = [
    "linearize",
    "loop_transfer",
    "drop_unobservable",
    "LinearizationWarning",
    "FRICTION_MODES",
    "UNITS",
    "physical_units",
]

FRICTION_MODES = ("viscous", "regularised")
#: state coordinates of a linearisation (module docstring)
UNITS = ("scaled", "physical")


class LinearizationWarning(UserWarning):
    """The operating point sits on a non-smooth point of the model."""


def _viscous_twin(eha):
    """The same EHA with dry friction removed (cached on its compiled model; a
    parametric point with free friction stays a point of the same model)."""
    if eha.p_values.size:
        return eha.with_params(f_static=0.0, f_dynamic=0.0)
    cm = compiled(eha, "closed")
    if "viscous_twin" not in cm._sim:
        cm._sim["viscous_twin"] = eha.with_params(f_static=0.0, f_dynamic=0.0)
    return cm._sim["viscous_twin"]


def _check_args(eha, op) -> None:
    from ..eha import EHA
    from .trim import OperatingPoint

    require("eha", eha, EHA, "an ehsvctl.EHA")
    require("op", op, OperatingPoint, "an OperatingPoint from ehsvctl.trim")


def linearize(
    eha: EHA,
    op: OperatingPoint,
    loop: str = "closed",
    *,
    friction: str = "viscous",
    outputs: Sequence[str] | None = None,
    warn: bool = True,
    units: str = "scaled",
) -> ct.StateSpace:
    """Linear model of the EHA at an operating point.

    Parameters
    ----------
    eha : ehsvctl.EHA
        The actuator.
    op : OperatingPoint
        From :func:`ehsvctl.trim`.
    loop : {"closed", "open"}
        ``"closed"``: inputs (com, load, psr).  ``"open"``: inputs
        (err, load, psr), the loop broken at the position error, so
        ``sys["x", "err"]`` is the loop transfer L(s) margins are read from.
    friction : {"viscous", "regularised"}
        Treatment of dry friction at a stick point (see module docstring).
    outputs : sequence of str, optional
        Subset of the outputs x, v, xs, p12, i, q (default: all).
    warn : bool
        Issue :class:`LinearizationWarning` when ``op.flags`` is not empty
        (at the caller's line, once per operating point and message).
    units : {"scaled", "physical"}
        State coordinates: the model's scaled states x / x_scale (default,
        well conditioned) or physical units (see the module docstring).  The
        transfer functions are the same.

    Returns
    -------
    control.StateSpace
        Named states, SI inputs and outputs, with extra attributes ``flags``
        (tuple of str), ``op``, ``friction`` and ``state_scale`` (physical
        state = ``state_scale`` x state).
    """
    _check_args(eha, op)
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction={friction!r}; allowed: {', '.join(FRICTION_MODES)}")
    if loop not in ("closed", "open"):
        raise ValueError(f"loop={loop!r}; allowed: 'closed', 'open'")
    if units not in UNITS:
        raise ValueError(f"units={units!r}; allowed: {', '.join(map(repr, UNITS))}")
    flags = tuple(op.flags)
    source = eha
    if STICK in flags and friction == "viscous":
        source = _viscous_twin(eha)
    cm = compiled(source, loop)
    check_op(cm, eha, op)
    u = np.array(op.u, float)
    if loop == "open":
        u[0] = op.com - op.outputs["x"]
    J = [np.asarray(j) for j in cm.jac(op.x_scaled, op.z_scaled, u, source.p_values)]
    fx, fz, fu, gx, gz, gu, yx, yz, yu = J
    if cm.nz:
        # implicit-function theorem: dz = -gz^-1 (gx dx + gu du)
        try:
            Zx = -np.linalg.solve(gz, gx)
            Zu = -np.linalg.solve(gz, gu)
        except np.linalg.LinAlgError:
            raise ValueError(
                "the algebraic Jacobian dg/dz is singular at this operating "
                "point; the port pressures are not locally unique"
            ) from None
        fx, fu = fx + fz @ Zx, fu + fz @ Zu
        yx, yu = yx + yz @ Zx, yu + yz @ Zu
    S = np.asarray(eha.x_scale(), float)
    if units == "physical":
        A, B, C = (S[:, None] * fx) / S[None, :], S[:, None] * fu, yx / S[None, :]
        S = np.ones_like(S)
    else:
        A, B, C = fx, fu, yx
    D = yu
    names = list(cm.output_names)
    if outputs is not None:
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        idx = [cm.index(n, "output") for n in outputs]
        C, D, names = C[idx], D[idx], outputs
    for M in (A, B, C, D):
        if not np.all(np.isfinite(M)):
            raise ValueError(
                f"non-finite Jacobian at this operating point; flags: {', '.join(flags) or 'none'}"
            )
    sys = ct.ss(
        A,
        B,
        C,
        D,
        inputs=list(cm.input_names),
        outputs=names,
        states=list(cm.state_names),
        name=f"eha_{eha.valve.name}_{loop}",
    )
    sys.flags = flags
    sys.op = op
    sys.friction = friction
    sys.state_scale = S
    if flags and warn:
        how = (
            " (dry friction linearised as viscous only)"
            if STICK in flags and friction == "viscous"
            else ""
        )
        # at the user's line, once per operating point (loop_transfer calls linearize)
        _warn(
            f"linearising at a non-smooth point: {'; '.join(flags)}{how}",
            LinearizationWarning,
            once_for=op,
        )
    return sys


def physical_units(sys) -> ct.StateSpace:
    """The realisation of a linearisation in physical state units.

    x = S x_s: A = S A_s S^-1, B = S B_s, C = C_s S^-1 with S =
    ``sys.state_scale`` (a system without it is returned as it is).  For reading
    entries by hand: analysis on it is ill-conditioned (module docstring).
    """
    S = np.asarray(getattr(sys, "state_scale", np.ones(sys.nstates)), float)
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    out = ct.ss(
        (S[:, None] * A) / S[None, :],
        S[:, None] * B,
        C / S[None, :],
        D,
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=sys.state_labels,
        name=sys.name,
    )
    for k in ("flags", "op", "friction"):
        if hasattr(sys, k):
            setattr(out, k, getattr(sys, k))
    out.state_scale = np.ones_like(S)
    return out


def drop_unobservable(sys) -> ct.StateSpace:
    """Remove states that structurally feed neither other states nor outputs.

    Such a state (e.g. the load side of the play, driven by x_J but acting on
    nothing) is unobservable: dropping it leaves every transfer unchanged.
    The kept states' ``state_scale`` (if any) is carried over.
    """
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            others = [i for i in keep if i != j]
            if not np.any(C[:, j]) and not np.any(A[others, j]):
                keep.remove(j)
                changed = True
    names = [sys.state_labels[k] for k in keep]
    out = ct.ss(
        A[np.ix_(keep, keep)],
        B[keep],
        C[:, keep],
        D,
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=names,
        name=sys.name,
    )
    if hasattr(sys, "state_scale"):
        out.state_scale = np.asarray(sys.state_scale, float)[keep]
    return out


def loop_transfer(eha: EHA, op: OperatingPoint, **kwargs: Any) -> ct.StateSpace:
    """L(s) = x_J / err: the position loop broken at the error (SISO).

    Structurally unobservable states are dropped (:func:`drop_unobservable`).
    States are scaled as :func:`linearize`'s (``units`` keyword).
    """
    sys = linearize(eha, op, loop="open", outputs=["x"], **kwargs)
    L = ct.ss(
        sys.A,
        sys.B[:, :1],
        sys.C,
        sys.D[:, :1],
        inputs=["err"],
        outputs=["x"],
        states=sys.state_labels,
        name=f"L_{eha.valve.name}",
    )
    L.state_scale = sys.state_scale
    L = drop_unobservable(L)
    L.flags, L.op, L.friction = sys.flags, sys.op, sys.friction
    return L
