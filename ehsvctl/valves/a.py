"""Model A (Borello and Villero 1991; seed eq 2)."""

from .base import SemiEmpiricalParams, ValveLaw


class ModelA(ValveLaw[SemiEmpiricalParams]):
    """P12 = (G_P x_S - Q_J G_PQ) / (1 + G_PQ C_Lk), G_P = P_SR / x_SS.

    Leakage loop pre-solved; linear, so no pressure saturation.
    """

    name = "A"
    has_flow_form = True

    def law(self, xs, q, psr):
        p = self.params
        return (psr / p.xss * xs - q * p.gpq) / (1 + p.gpq * p.clk)

    def flow(self, xs, p12, psr):
        p = self.params
        return (psr / p.xss * xs - p12 * (1 + p.gpq * p.clk)) / p.gpq
