"""Model C2 (Alimhillaj et al. 2013; seed section 4.3)."""

from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw


class ModelC2(ValveLaw[SemiEmpiricalParams]):
    """P12 = sat((G_P x_S - Q_J G_PQ) / (1 + G_PQ C_Lk), P_SR).

    Leakage loop upstream of the saturation, so P12 reaches +-P_SR.
    """

    name = "C2"

    def law(self, xs, q, psr):
        p = self.params
        return op.sat((psr / p.xss * xs - q * p.gpq) / (1 + p.gpq * p.clk), psr)
