"""Valve-law base classes: one law, numpy and CasADi from the same lines."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, Generic, TypeVar, cast

import casadi as ca
import numpy as np

from .._args import array
from .._params import Params, param
from .._typing import ArrayLike, Expr, FloatArray
from . import _extreme

P = TypeVar("P", bound=Params)

__all__ = ["P_VAP", "X_SM", "SemiEmpiricalParams", "ValveLaw", "check_operating_inputs"]

# Vapour pressure of a mineral/PAO aircraft hydraulic fluid (MIL-PRF-5606 /
# -87257) at working temperature is well below 1 kPa; gas release starts
# higher.  2 kPa is a conservative cavitation floor (textbook order of
# magnitude, e.g. Merritt, Hydraulic Control Systems; chosen value).
P_VAP = 2.0e3

# Default spool end of travel x_SM (5 x_SS, chosen: rated opening of a
# flight-control EHSV a few times the pressure-saturation opening).  The EHA
# owns its own x_SM parameter; this is the valve envelope used by tests/maps.
X_SM = 5.0e-4

#: Points per block of the numpy path (:meth:`ValveLaw.p12`): the handful of
#: temporaries a law makes stay in cache (32768 doubles = 256 kB each).
BLOCK = 32768


@dataclass(frozen=True)
class SemiEmpiricalParams(Params):
    """Parameters of the compact laws (seed section 6 defaults)."""

    # parameter tables stay compact records (value, unit, doc, range, source)
    # fmt: off
    xss: float = param(1e-4, "m", "spool displacement saturating P12 at zero flow, x_SS",
                       lo=0.0, lo_open=True, hi=0.01, source="seed")
    gpq: float = param(7.4e11, "Pa s/m^3", "pressure-to-flow gain ratio G_PQ = G_P/G_Q",
                       lo=0.0, lo_open=True, hi=1e16, source="seed")
    clk: float = param(2e-13, "m^3/s/Pa", "leakage coefficient C_Lk (Q_Lk = C_Lk P12)",
                       lo=0.0, hi=1e-6, source="seed")
    pvap: float = param(P_VAP, "Pa", "fluid vapour pressure P_vap (floor of P_SR in C5)",
                        lo=0.0, lo_open=True, hi=1e5, source="textbook")
    # fmt: on


def check_operating_inputs(
    xs: ArrayLike, q: ArrayLike, psr: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validate numpy inputs of ``p12``: finite, P_SR > 0."""
    xs, q, psr = (array(n, a) for n, a in (("x_S", xs), ("Q_J", q), ("P_SR", psr)))
    for name, a in (("x_S", xs), ("Q_J", q), ("P_SR", psr)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf; allowed: finite values in SI units")
    if np.any(psr <= 0):
        raise ValueError(
            f"P_SR={float(np.min(psr)):g} Pa is not positive; allowed range (0, inf) Pa"
        )
    return xs, q, psr


#: names of the laws with a flow form, in the registry's order: the registry
#: (:mod:`.registry`, which imports every law) fills it, as this module cannot
#: import it
FLOW_FORMS: list[str] = []


class ValveLaw(Generic[P]):
    """A servovalve second-stage law P12 = f(x_S, Q_J, P_SR).

    Subclasses set ``name``, ``Params`` and implement :meth:`law` with
    :mod:`ehsvctl.valves._ops` so it serves numpy and CasADi alike.  The type
    argument is the parameter class (``ValveLaw[SemiEmpiricalParams]``), so
    ``self.params`` is typed per law.

    Parameters
    ----------
    params : Params, optional
        A parameter instance; default is ``Params()``.
    **overrides
        Field values replacing the defaults (validated).
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type[Params]] = SemiEmpiricalParams
    #: True where the law has P12 explicit in the inputs (all but HF).
    explicit: ClassVar[bool] = True
    #: True where the law can be inverted for Q_J given P12 (compressible mode).
    has_flow_form: ClassVar[bool] = False

    def __init__(self, params: P | None = None, **overrides: Any) -> None:
        if params is None:
            new = self.Params.from_dict(overrides, where=f" for valve {self.name}")
        elif overrides:
            new = params.replace(**overrides)
        else:
            new = params
        if not isinstance(new, self.Params):
            raise ValueError(
                f"valve {self.name} takes {self.Params.__name__}, got {type(new).__name__}"
            )
        # ``Params`` is P at run time (a ClassVar cannot name a type variable)
        self.params: P = cast(P, new)

    def __repr__(self):
        return f"{type(self).__name__}({self.params!r})"

    # -- the law ---------------------------------------------------------
    def law(self, xs: Expr, q: Expr, psr: Expr) -> Expr:
        """P12 [Pa] from x_S [m], Q_J [m^3/s], P_SR [Pa] (numpy or CasADi)."""
        raise NotImplementedError

    def flow(self, xs: Expr, p12: Expr, psr: Expr) -> Expr:
        """Inverse law Q_J = g(x_S, P12, P_SR) for the compressible jack."""
        raise ValueError(
            f"valve law {self.name} has no flow form (its P12 saturates "
            f"independently of flow); use {', '.join(FLOW_FORMS)} with "
            "compressible chambers"
        )

    # -- implicit laws (HF) override these: the EHA's DAE interface -------
    #: number of algebraic unknowns z (0 for explicit laws)
    n_alg: ClassVar[int] = 0

    def _explicit_only(self, member: str) -> ValueError:
        return ValueError(
            f"valve law {self.name} is explicit; {member} exists only for implicit laws (HF)"
        )

    def alg_residual(self, z: Expr, xs: Expr, q: Expr, psr: Expr) -> Expr:
        """Scaled algebraic residuals of the DAE (implicit laws)."""
        raise self._explicit_only("alg_residual")

    def p12_from_alg(self, z: Expr, psr: Expr) -> Expr:
        """P12 [Pa] from the algebraic unknowns z (implicit laws)."""
        raise self._explicit_only("p12_from_alg")

    def alg_guess(self, xs: float, q: float, psr: float) -> Any:
        """Numeric initial guess of z (implicit laws)."""
        raise self._explicit_only("alg_guess")

    def chamber_flows(self, p1: Expr, p2: Expr, xs: Expr, psr: Expr) -> tuple[Expr, Expr]:
        """(q1, q2) [m^3/s] at absolute port pressures (implicit laws)."""
        raise self._explicit_only("chamber_flows")

    # -- evaluation -----------------------------------------------------
    def p12(self, xs: ArrayLike, q: ArrayLike, psr: ArrayLike) -> FloatArray:
        """Vectorised P12 [Pa]; inputs broadcast together.  Finite, with the law's
        sign, for any finite input (:mod:`ehsvctl.valves._extreme`).

        Large inputs go through :meth:`law` in blocks of :data:`BLOCK` points,
        so its temporaries stay in cache (twice as fast on 200,000 points).
        """
        xs, q, psr = np.broadcast_arrays(*check_operating_inputs(xs, q, psr))
        return _extreme.finite(
            self._in_blocks, lambda *a: _extreme.exact_rational(self, *a), xs, q, psr
        )

    def _in_blocks(self, xs, q, psr):
        if xs.size <= BLOCK:
            return self.law(xs, q, psr)
        out = np.empty(xs.shape)
        flat = out.reshape(-1)
        fx, fq, fp = (np.ravel(a) for a in (xs, q, psr))
        for i in range(0, flat.size, BLOCK):
            sl = slice(i, i + BLOCK)
            flat[sl] = self.law(fx[sl], fq[sl], fp[sl])
        return out

    def expr(self, xs: Expr, q: Expr, psr: Expr) -> Expr:
        """The CasADi expression of the law for symbolic inputs."""
        return self.law(xs, q, psr)

    @cached_property
    def function(self) -> ca.Function:
        """``casadi.Function`` p12(xs, q, psr) -> p12 (SX graph)."""
        xs, q, psr = (ca.SX.sym(n) for n in ("xs", "q", "psr"))
        return ca.Function(
            f"p12_{self.name}", [xs, q, psr], [self.expr(xs, q, psr)], ["xs", "q", "psr"], ["p12"]
        )

    @cached_property
    def jacobian_function(self) -> ca.Function:
        """``casadi.Function`` returning d P12 / d(xs, q, psr) by AD."""
        xs, q, psr = (ca.SX.sym(n) for n in ("xs", "q", "psr"))
        e = self.expr(xs, q, psr)
        return ca.Function(
            f"dp12_{self.name}",
            [xs, q, psr],
            [ca.jacobian(e, ca.vertcat(xs, q, psr))],
            ["xs", "q", "psr"],
            ["jac"],
        )
