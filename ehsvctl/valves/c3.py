"""Model C3 (Alimhillaj and Dalla Vedova 2018; seed section 4.4)."""

from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw


class ModelC3(ValveLaw[SemiEmpiricalParams]):
    """P12 = sat(G_P x_S - Q_J G_PQ, P_SR) / (1 + G_PQ C_Lk k).

    k = x_SS / |x_S| where |x_S| > x_SS, else 1, i.e. k = x_SS / max(|x_S|, x_SS):
    the leakage term fades as the spool opens past saturation.
    """

    name = "C3"

    def law(self, xs, q, psr):
        p = self.params
        k = p.xss / op.fmax(op.fabs(xs), p.xss)
        return op.sat(psr / p.xss * xs - q * p.gpq, psr) / (1 + p.gpq * p.clk * k)
