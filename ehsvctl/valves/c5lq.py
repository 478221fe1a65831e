"""Model C5LQ: C5 with a lapped, linear-quadratic metering (docs/valves.md).

The seed concludes (section 7) that C5's remaining errors come from its linear
relation between flow and pressure loss, where HF is linear-quadratic.  C5LQ
keeps C5's zero-flow pressure (eq 4 at Q_J = 0: saturation and leakage) and
replaces its flow counter-reaction by the two parallel paths of a four-way
valve: the port-to-port leakage C_Lk (laminar) and the metering orifices,
turbulent with a small laminar part, whose opening starts at a lap with a
rounded edge.  The flow split is a quadratic, pre-solved in closed form, so
the law has no algebraic loop and a closed-form flow form.

    k = G_PQ C_Lk,  x_e = max(|x_S|, x_SS)
    P_P = P_SR x_S / (x_e + k x_SS)                        zero-flow pressure (C5)
    o   = c_n sp(|x_S| - lambda x_SS, epsilon x_SS)        metering opening
    sp(u, e) = (u + sqrt(u^2 + e^2)) / 2
    R_1 = (1 - theta) G_PQ x_SS o_r / o,  R_2 = theta (G_PQ x_SS)^2 / P_n
    Q_J = C_Lk D + o y,   D = R_1 y + R_2 y |y|            leakage + metering
    y   = 2 Q_J / (A + sqrt(A^2 + 4 C_Lk R_2 |Q_J|)),      A = o + C_Lk R_1
    P12 = P_P - R_1 y - R_2 y |y|

y is the metering flow per unit opening, D the pressure drop the flow costs
(the seed's flow counter-reaction), o_r the opening at the rated point.  The
laminar part of a sharp-edged orifice conducts as o^2 (Re ~ Q / o, area ~ o),
hence R_1 per unit opening grows as o_r / o: a closed metering passes only the
leakage, and C5LQ's null pressure-flow coefficient is 1 / C_Lk, as HF's is.

G_PQ keeps the seed's meaning, the rated pressure-to-flow ratio: c_n makes the
no-load flow at the rated supply P_n = 20 MPa (seed section 6) and the rated
opening r x_SS = x_SM (r = 5, x_SM = 5 x_SS, seed) G_Q x_SM with
G_Q = P_n / (G_PQ x_SS), whatever the lap and edge.
theta = 0.99 is the metering's turbulent share at rated flow (a sharp-edged
orifice is turbulent at working flows; the 1 % laminar part keeps dQ/dP finite
at zero pressure drop, as HF's low-Reynolds term does).  Nothing divides by
P_SR, so the law is finite down to P_SR -> 0 without C5's vapour floor (P_vap
has no effect here).
"""

from __future__ import annotations

from dataclasses import dataclass

from .._params import param
from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw

__all__ = ["ModelC5LQ", "C5LQParams", "RATED_SUPPLY", "RATED_OPENING", "TURBULENT_SHARE"]
__all__ += ["rated_metering", "per_opening"]

#: Supply pressure at which the seed gives G_PQ (section 6) [Pa].
RATED_SUPPLY = 20_000_000
#: Rated opening over x_SS: x_SM = 5 x_SS (seed; EHAParams.x_sm, valves.X_SM).
RATED_OPENING = 5
#: Turbulent share theta of the metering loss at rated flow (fixed, see above).
TURBULENT_SHARE = 0.99
# the share as integers, so the law also runs in exact rational arithmetic
# (ehsvctl.valves._extreme): r1 = G_PQ x_SS / 100, r2 = 99 (G_PQ x_SS)^2 / (100 P_n)
_SHARE_NUM, _SHARE_DEN = 99, 100


def rated_metering(gpq, xss, clk):
    """(R_1 o_r, R_2, o_r): the metering's laminar coefficient times the rated
    opening [Pa s/m], its turbulent coefficient [Pa s^2/m^4] and the rated
    opening o_r [m] at which the no-load flow is G_Q x_SM (P_n, x_SM = r x_SS)."""
    r1 = (_SHARE_DEN - _SHARE_NUM) * gpq * xss / _SHARE_DEN
    r2 = _SHARE_NUM * (gpq * xss) ** 2 / (_SHARE_DEN * RATED_SUPPLY)
    r = RATED_OPENING
    d_r = RATED_SUPPLY * r * xss / (r * xss + gpq * clk * xss)  # metering drop there (P_P)
    q_r = RATED_SUPPLY * r / gpq - clk * d_r  # rated flow minus the leakage
    o_r = q_r / per_opening(d_r, r1, r2)
    return r1 * o_r, r2, o_r


def per_opening(d, r1, r2):
    """Metering flow per unit opening y [m^2/s] at metering drop ``d`` [Pa]:
    the root of R_1 y + R_2 y |y| = d, written without cancellation."""
    return 2 * d / (r1 + op.sqrt(r1 * r1 + (4 * r2) * op.fabs(d)))


@dataclass(frozen=True)
class C5LQParams(SemiEmpiricalParams):
    """The seed's compact parameters plus the metering's lap and edge width."""

    # Both fitted once to HF's flow form over the envelope, then frozen
    # (docs/valves.md, studies/c5lq_fit.py); characterise() measures them.
    # fmt: off
    lap: float = param(1.033, "1", "metering overlap (flow dead band) / x_SS",
                       lo=0.0, hi=2.0, source="fitted")
    edge: float = param(0.258, "1", "rounding width of the metering edge / x_SS",
                        lo=0.01, hi=2.0, source="fitted")
    # fmt: on


class ModelC5LQ(ValveLaw[C5LQParams]):
    """C5's zero-flow pressure with a lapped, linear-quadratic metering.

    See the module docstring for the equations.
    """

    name = "C5LQ"
    Params = C5LQParams
    has_flow_form = True

    def _consts(self):
        """Scalars of the law: k x_SS, R_1 o_r, R_2, lap and edge [m], c_n, C_Lk.

        Plain floats for a numeric law, CasADi expressions for a parametric one.
        """
        p = self.params
        kx = p.gpq * p.clk * p.xss
        lap, e = p.lap * p.xss, p.edge * p.xss
        r1o, r2, o_r = rated_metering(p.gpq, p.xss, p.clk)
        c_n = o_r / op.smooth_ramp(RATED_OPENING * p.xss - lap, e)
        # the laminar coefficient is R_1 at the rated opening; per unit opening
        # it grows as o_r / o (a laminar orifice's conductance goes as o^2)
        return kx, r1o, r2, lap, e, c_n, p.clk

    def opening(self, xs):
        """Metering opening o(x_S) [m]: the lap's dead band with a rounded edge."""
        _, _, _, lap, e, c_n, _ = self._consts()
        return c_n * op.smooth_ramp(op.fabs(xs) - lap, e)

    def _common(self, xs, psr):
        """(P_P, o): zero-flow pressure and metering opening, |x_S| taken once."""
        kx, _, _, lap, e, c_n, _ = self._consts()
        xa = op.fabs(xs)
        pp = psr * xs / (op.fmax(xa, self.params.xss) + kx)
        u = xa - lap
        return pp, c_n * (u + op.sqrt(u * u + e * e)) / 2  # c_n sp(u, e)

    def law(self, xs, q, psr):
        _, r1o, r2, _, _, _, c = self._consts()
        pp, o = self._common(xs, psr)
        r1 = r1o / o
        a = o + c * r1
        y = q / (a + op.sqrt(a * a + (4 * c * r2) * op.fabs(q)))  # half the root
        return pp - (2 * r1 + (4 * r2) * op.fabs(y)) * y

    def flow(self, xs, p12, psr):
        _, r1o, r2, _, _, _, c = self._consts()
        pp, o = self._common(xs, psr)
        d = pp - p12
        return o * per_opening(d, r1o / o, r2) + c * d
