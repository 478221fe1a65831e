"""Model C1 (Alimhillaj et al. 2013; seed section 4.2)."""

from . import _ops as op
from .base import SemiEmpiricalParams, ValveLaw


class ModelC1(ValveLaw[SemiEmpiricalParams]):
    """P12 = sat(G_P x_S - Q_J G_PQ, P_SR) / (1 + G_PQ C_Lk).

    Saturation upstream of the leakage loop: |P12| <= P_SR / (1 + G_PQ C_Lk).
    """

    name = "C1"

    def law(self, xs, q, psr):
        p = self.params
        return op.sat(psr / p.xss * xs - q * p.gpq, psr) / (1 + p.gpq * p.clk)
