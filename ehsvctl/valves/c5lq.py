"""Model C5LQ: C5 with a lapped, linear-quadratic metering loss (docs/valves.md).

The seed concludes (section 7) that C5's remaining errors come from its linear
relation between flow and pressure loss, where HF is linear-quadratic.  C5LQ
keeps C5's zero-flow pressure (eq 4 at Q_J = 0: saturation and leakage) and
replaces its flow counter-reaction by the two parallel paths of a four-way
valve: the port-to-port leakage C_Lk (laminar) and the metering orifices,
whose loss is linear-quadratic in the flow per unit opening and whose opening
starts at a lap.  The flow split is a quadratic, pre-solved in closed form, so
the law has no algebraic loop and a closed-form flow form.

    k = G_PQ C_Lk,  x_e = max(|x_S|, x_SS),  s = max(P_SR, P_vap) / P_SR
    P_P = P_SR x_S / (x_e + k x_SS)                       zero-flow pressure (C5)
    o   = (x_e - lambda x_SS) r / (r - lambda)            metering opening, r = 5
    R_1 = (1 - theta) G_PQ x_SS / s                       laminar part
    R_2 = theta (G_PQ x_SS)^2 / P_n                       turbulent part
    Q_J = s C_Lk D + o y,   D = R_1 y + R_2 y |y|         leakage + metering
    y   = 2 Q_J / (A + sqrt(A^2 + 4 s C_Lk R_2 |Q_J|)),   A = o + s C_Lk R_1
    P12 = P_P - R_1 y - R_2 y |y|

G_PQ keeps the seed's meaning, the rated pressure-to-flow ratio: at the rated
supply P_n = 20 MPa (seed section 6) and the rated opening r x_SS = x_SM
(x_SM = 5 x_SS, seed) the no-load metering flow is G_Q x_SM for any theta and
lambda.  theta = lambda = 0 is C5 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._params import param
from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw

__all__ = ["ModelC5LQ", "C5LQParams", "RATED_SUPPLY", "RATED_OPENING"]

#: Supply pressure at which the seed gives G_PQ (section 6) [Pa].
RATED_SUPPLY = 20e6
#: Rated opening over x_SS: x_SM = 5 x_SS (seed; EHAParams.x_sm, valves.X_SM).
RATED_OPENING = 5.0


@dataclass(frozen=True)
class C5LQParams(SemiEmpiricalParams):
    """The seed's compact parameters plus the metering's turbulent share and lap."""

    # fmt: off
    theta: float = param(0.95, "1", "turbulent share of the metering loss at rated flow",
                         lo=0.0, hi=0.99, source="chosen")
    lap: float = param(0.95, "1", "metering overlap (flow dead band) / x_SS",
                       lo=0.0, hi=0.99, source="chosen")
    # fmt: on


class ModelC5LQ(ValveLaw[C5LQParams]):
    """C5's zero-flow pressure with a lapped, linear-quadratic metering loss.

    See the module docstring for the equations; ``theta = lap = 0`` is C5.
    """

    name = "C5LQ"
    Params = C5LQParams
    has_flow_form = True

    def _parts(self, xs, psr):
        """(P_P, o, R_1, R_2, leakage conductance) at x_S and P_SR."""
        p = self.params
        xe = op.fmax(op.fabs(xs), p.xss)
        s = op.fmax(psr, p.pvap) / psr
        pp = psr * xs / (xe + p.gpq * p.clk * p.xss)
        o = (xe - p.lap * p.xss) * (RATED_OPENING / (RATED_OPENING - p.lap))
        r1 = (1.0 - p.theta) * p.gpq * p.xss / s
        r2 = p.theta * (p.gpq * p.xss) ** 2 / RATED_SUPPLY
        return pp, o, r1, r2, s * p.clk

    def law(self, xs, q, psr):
        pp, o, r1, r2, c = self._parts(xs, psr)
        a = o + c * r1
        y = 2.0 * q / (a + op.sqrt(a * a + 4.0 * c * r2 * op.fabs(q)))
        return pp - (r1 + r2 * op.fabs(y)) * y

    def flow(self, xs, p12, psr):
        pp, o, r1, r2, c = self._parts(xs, psr)
        d = pp - p12
        y = 2.0 * d / (r1 + op.sqrt(r1 * r1 + 4.0 * r2 * op.fabs(d)))
        return o * y + c * d
