"""Linear two-gain law (seed eq 1)."""

from .base import SemiEmpiricalParams, ValveLaw


class Linear(ValveLaw[SemiEmpiricalParams]):
    """P12 = G_P (x_S - Q_J G_PQ / G_P), with G_P = P_SR / x_SS.

    Valid only near the origin of the map: no saturation, no leakage,
    no water hammer.
    """

    name = "linear"
    has_flow_form = True

    def law(self, xs, q, psr):
        p = self.params
        gp = psr / p.xss
        return gp * (xs - q * p.gpq / gp)

    def flow(self, xs, p12, psr):
        p = self.params
        return (psr / p.xss * xs - p12) / p.gpq
