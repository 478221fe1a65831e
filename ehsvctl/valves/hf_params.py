"""Geometry and fluid of the HF four-way spool valve (defaults and provenance).

The defaults make HF consistent with the seed's compact-law valve (section 6:
x_SS = 0.1 mm, G_PQ = 7.4e11 Pa s/m^3, C_Lk = 2e-13 m^3/s/Pa at P_SR = 20 MPa);
``docs/hf.md`` derives each chosen number and quotes the measured result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._params import Params, param
from .base import P_VAP, X_SM

__all__ = ["HFParams", "PRESETS"]

#: Named alternative HF geometries (field overrides, SI), see ``docs/hf.md``.
#: ``near-zero-lap``: a flight-control valve lapped to a 2 um underlap (one radial
#: clearance, c = 2 um) on slotted ports: the clearance gap at each metering edge
#: spans the port width (w_edge = w), the port width keeps the rated no-load flow
#: G_Q x_SM; measured null flow gain 1.37 G_Q, null leakage 0.083 L/min at 20 MPa.
PRESETS: dict[str, dict[str, float]] = {
    "near-zero-lap": {"lap_s": -2e-6, "lap_r": -2e-6, "c": 2e-6, "w": 2.89e-3, "w_edge": 2.89e-3},
}


@dataclass(frozen=True)
class HFParams(Params):
    """Parameters of :class:`ehsvctl.valves.hf.HF` (SI units, absolute pressures)."""

    # parameter tables stay compact records (value, unit, doc, range, source)
    # fmt: off
    pr: float = param(0.3e6, "Pa", "return pressure P_R (absolute); supply P_S = P_R + P_SR",
                      lo=0.0, lo_open=True, hi=5e6, source="textbook")
    lap_s: float = param(1e-4, "m", "supply-side lap (+ overlap, - underlap); "
                         "= x_SS of the seed (blocked-port saturation opening)",
                         lo=-1e-3, hi=1e-3, source="seed")
    lap_r: float = param(1e-4, "m", "return-side lap (+ overlap, - underlap); = x_SS",
                         lo=-1e-3, hi=1e-3, source="seed")
    c: float = param(6e-6, "m", "spool-sleeve radial clearance; chosen so the null "
                     "leakage is ~C_Lk P_SR", lo=0.0, lo_open=True, hi=5e-5, source="chosen")
    w: float = param(3.62e-3, "m", "port (circumferential) width = area gradient; chosen so "
                     "the no-load flow at x_SM is G_Q x_SM", lo=0.0, lo_open=True, hi=0.05,
                     source="chosen")
    w_leak: float = param(math.pi * 5e-3, "m", "width of the laminar leakage path across an "
                          "overlapped land: circumference of a 5 mm land",
                          lo=0.0, lo_open=True, hi=0.2, source="chosen")
    w_edge: float = param(math.pi * 5e-3, "m", "width of the clearance annulus in quadrature "
                          "with a metering edge's opening (w sqrt(x^2 + c^2) for slotted "
                          "ports: w_edge = w); default the land circumference, as w_leak",
                          lo=0.0, lo_open=True, hi=0.2, source="chosen")
    cd: float = param(0.61, "-", "turbulent discharge coefficient of a sharp-edged orifice",
                      lo=0.0, lo_open=True, hi=1.0, source="textbook")
    delta: float = param(0.2, "-", "laminar flow coefficient (Cd = delta sqrt(Re) at low Re)",
                         lo=0.0, lo_open=True, hi=1.0, source="textbook")
    rho: float = param(850.0, "kg/m^3", "fluid density (MIL-PRF-5606/83282 near 40 degC)",
                       lo=500.0, hi=2000.0, source="textbook")
    mu: float = param(0.0125, "Pa s", "fluid dynamic viscosity (~14.7 cSt at 850 kg/m^3)",
                      lo=1e-4, hi=1.0, source="textbook")
    pvap: float = param(P_VAP, "Pa", "vapour pressure: floor of the port pressures",
                        lo=0.0, lo_open=True, hi=1e5, source="textbook")
    xsm: float = param(X_SM, "m", "spool end of travel x_SM (valve envelope, rated opening)",
                       lo=0.0, lo_open=True, hi=0.01, source="chosen")
    eps_c: float = param(0.5, "-", "opening regularisation scale / c (softplus of the "
                         "signed opening)", lo=0.0, lo_open=True, hi=10.0, source="chosen")
    p_eps: float = param(1e3, "Pa", "smoothing scale of the cavitation floor",
                         lo=0.0, lo_open=True, hi=1e5, source="chosen")
    # fmt: on

    @classmethod
    def preset(cls, name: str) -> dict[str, float]:
        """Field overrides of the named geometry in :data:`PRESETS` (a copy).

        ``ehsvctl.valve("HF", **HFParams.preset("near-zero-lap"))``; unknown
        names raise ValueError listing the presets.
        """
        if name not in PRESETS:
            raise ValueError(f"unknown HF preset {name!r}; allowed: {', '.join(PRESETS)}")
        return dict(PRESETS[name])

    def _check(self):
        for name in ("lap_s", "lap_r"):
            lap = getattr(self, name)
            if lap >= self.xsm:
                raise ValueError(
                    f"parameter {name}={lap:g} m must be below the end of "
                    f"travel xsm={self.xsm:g} m (the passage would never open); "
                    f"allowed range [-1e-3, {self.xsm:g}) m"
                )
        if self.pr <= self.pvap:
            raise ValueError(
                f"parameter pr={self.pr:g} Pa must exceed the vapour pressure "
                f"pvap={self.pvap:g} Pa; allowed range ({self.pvap:g}, 5e6] Pa"
            )
