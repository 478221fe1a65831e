"""Exact linearisation of the EHA into a ``control.StateSpace``.

The Jacobians are CasADi AD of the EHA graph at the operating point, in the
scaled states the model integrates; they are converted back to physical
units (x = S x_s, S = diag(x_scale)): A = S A_s S^-1, B = S B_s,
C = C_s S^-1.  For HF the algebraic port pressures z (g(x, z, u) = 0) are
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
]

FRICTION_MODES = ("viscous", "regularised")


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

    Returns
    -------
    control.StateSpace
        Named states (physical units), inputs and outputs, with extra
        attributes ``flags`` (tuple of str), ``op`` and ``friction``.
    """
    _check_args(eha, op)
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction={friction!r}; allowed: {', '.join(FRICTION_MODES)}")
    if loop not in ("closed", "open"):
        raise ValueError(f"loop={loop!r}; allowed: 'closed', 'open'")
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
    S = eha.x_scale()
    A = (S[:, None] * fx) / S[None, :]
    B = S[:, None] * fu
    C = yx / S[None, :]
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


def drop_unobservable(sys) -> ct.StateSpace:
    """Remove states that structurally feed neither other states nor outputs.

    Such a state (e.g. the load side of the play, driven by x_J but acting on
    nothing) is unobservable: dropping it leaves every transfer unchanged.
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
    return ct.ss(
        A[np.ix_(keep, keep)],
        B[keep],
        C[:, keep],
        D,
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=names,
        name=sys.name,
    )


def loop_transfer(eha: EHA, op: OperatingPoint, **kwargs: Any) -> ct.StateSpace:
    """L(s) = x_J / err: the position loop broken at the error (SISO).

    Structurally unobservable states are dropped (:func:`drop_unobservable`).
    """
    sys = linearize(eha, op, loop="open", outputs=["x"], **kwargs)
    L = drop_unobservable(
        ct.ss(
            sys.A,
            sys.B[:, :1],
            sys.C,
            sys.D[:, :1],
            inputs=["err"],
            outputs=["x"],
            states=sys.state_labels,
            name=f"L_{eha.valve.name}",
        )
    )
    L.flags, L.op, L.friction = sys.flags, sys.op, sys.friction
    return L
