"""Model C5, the seed's proposed law (eqs 3-4)."""

from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw


class ModelC5(ValveLaw[SemiEmpiricalParams]):
    """x_St = x_S - Q_J G_PQ x_SS / max(P_SR, P_vap)                  (3)

    P12 = x_St P_SR / (max(|x_S|, x_SS) + G_PQ C_Lk x_SS)              (4)

    Saturation, leakage, variable supply and water hammer in one law.
    """

    name = "C5"
    has_flow_form = True

    def law(self, xs, q, psr):
        p = self.params
        xst = xs - q * p.gpq * p.xss / op.fmax(psr, p.pvap)
        return xst * psr / self._den(xs)

    def _den(self, xs):
        p = self.params
        return op.fmax(op.fabs(xs), p.xss) + p.gpq * p.clk * p.xss

    def flow(self, xs, p12, psr):
        p = self.params
        xst = p12 * self._den(xs) / psr
        return (xs - xst) * op.fmax(psr, p.pvap) / (p.gpq * p.xss)
