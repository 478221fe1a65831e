"""EHA parameter set: one frozen, validated dataclass with provenance.

Numbers the seed gives (jack area from its stall loads, x_SM as 5 x_SS) are
marked ``source="seed"``; the others are representative of an aerospace
flight-control EHA (``"textbook"``) or chosen for the numerics (``"chosen"``),
with the reason in ``docs/eha.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .._params import Params, param, read_table, write_table
from .._typing import Expr
from ..valves.base import P_VAP, X_SM

__all__ = ["EHAParams"]

_HEADER = """EHA parameters, SI units. Comments: [unit] meaning; allowed range; provenance
(seed, textbook, or chosen; reasons in docs/eha.md). Keys left out take their defaults."""


@dataclass(frozen=True)
class EHAParams(Params):
    """Parameters of the position-controlled EHA (SI units).

    ``compressible`` switches on the chamber-pressure states (off in the
    seed bench, whose laws are incompressible by construction).
    """

    # parameter tables stay compact records (value, unit, doc, range, source)
    # fmt: off
    # -- control unit (servo-amplifier) -----------------------------------
    kp: float = param(2.0, "A/m", "position-loop gain, i = kp (Com - x_J)",
                      lo=0.0, lo_open=True, hi=1e3)
    i_rated: float = param(0.01, "A", "rated (saturation) current of the EHSV",
                           lo=0.0, lo_open=True, hi=1.0, source="textbook")
    k_pf: float = param(0.0, "A/Pa", "dynamic pressure-feedback gain: i = kp err - k_pf "
                        "HP(s) P12 (0: off, the filter state is not built)", lo=0.0, hi=1e-6)
    w_pf: float = param(50.0, "rad/s", "corner of the pressure-feedback high-pass "
                        "HP(s) = s / (s + w_pf)", lo=0.1, hi=1e5)
    # -- third-order EHSV --------------------------------------------------
    tau_tm: float = param(5e-4, "s", "torque-motor / flapper-nozzle first-stage time constant",
                          lo=1e-5, hi=0.1, source="textbook")
    wn_sv: float = param(1256.6, "rad/s", "spool-stage natural frequency (2 pi 200 Hz)",
                         lo=10.0, hi=1e5, source="textbook")
    zeta_sv: float = param(0.7, "1", "spool-stage damping ratio",
                           lo=0.05, hi=5.0, source="textbook")
    x_sm: float = param(X_SM, "m", "spool end of travel x_SM (k_sv = x_SM / i_rated)",
                        lo=0.0, lo_open=True, hi=0.01, source="seed")
    # -- hydraulic jack ----------------------------------------------------
    area: float = param(7.05e-4, "m^2", "jack active area A (seed stall 14.1 kN at 20 MPa)",
                        lo=0.0, lo_open=True, hi=1.0, source="seed")
    mass: float = param(300.0, "kg", "moving mass: piston, rod and reflected surface inertia",
                        lo=0.0, lo_open=True, hi=1e6)
    c_visc: float = param(2000.0, "N s/m", "viscous friction coefficient of the jack",
                          lo=0.0, hi=1e8, source="textbook")
    f_static: float = param(400.0, "N", "static (breakaway) dry friction",
                            lo=0.0, hi=1e6, source="textbook")
    f_dynamic: float = param(300.0, "N", "dynamic (Coulomb) dry friction, <= static",
                             lo=0.0, hi=1e6, source="textbook")
    v_stribeck: float = param(5e-3, "m/s", "Stribeck velocity (static -> dynamic level)",
                              lo=0.0, lo_open=True, hi=10.0, source="textbook")
    v_eps: float = param(1e-4, "m/s", "dry-friction regularisation velocity, tanh(v/v_eps)",
                         lo=0.0, lo_open=True, hi=0.1)
    x_min: float = param(-0.05, "m", "retracted end-stop position", lo=-10.0, hi=10.0)
    x_max: float = param(0.05, "m", "extended end-stop position", lo=-10.0, hi=10.0)
    k_stop: float = param(1e8, "N/m", "end-stop contact stiffness (>= 1e6: softer than any "
                          "actuator end cushion)", lo=1e6, hi=1e12)
    c_stop: float = param(2e5, "N s/m", "end-stop contact damping", lo=0.0, hi=1e10)
    stop_width: float = param(1e-5, "m", "end-stop contact regularisation length",
                              lo=0.0, lo_open=True, hi=1e-2)
    backlash: float = param(5e-5, "m", "half play between rod and load linkage",
                            lo=0.0, hi=1e-2)
    tau_backlash: float = param(1e-4, "s", "load-linkage take-up time constant",
                                lo=1e-7, hi=1.0)
    # -- smoothing of the saturations --------------------------------------
    sat_width: float = param(0.01, "1", "current-saturation corner width / i_rated",
                             lo=1e-6, hi=0.2)
    spool_stop_gain: float = param(100.0, "1", "spool end-stop stiffness / spool stiffness",
                                   lo=1.0, hi=1e6)
    spool_stop_width: float = param(0.001, "1", "spool end-stop regularisation / x_SM",
                                    lo=1e-6, hi=0.2)
    # -- optional chamber compressibility ----------------------------------
    beta: float = param(1.2e9, "Pa", "bulk modulus of the air-free liquid with hose and wall "
                        "compliance (air: air_fraction)", lo=1e6, hi=1e11, source="textbook")
    v_dead: float = param(2e-5, "m^3", "dead plus line volume of each chamber",
                          lo=1e-9, hi=1.0)
    air_fraction: float = param(0.005, "1", "entrained (undissolved) air volume fraction of "
                                "the mixture at atmospheric pressure", lo=1e-6, hi=0.2,
                                source="textbook")
    polytropic: float = param(1.0, "1", "polytropic index of the entrained air (1 isothermal, "
                              "1.4 adiabatic)", lo=1.0, hi=1.4, source="chosen")
    p_vap: float = param(P_VAP, "Pa", "vapour pressure of the fluid: absolute floor of the "
                         "chamber pressures", lo=0.0, hi=5e4, source="textbook")
    p_return: float = param(0.3e6, "Pa", "absolute return pressure P_R of the explicit laws' "
                            "chambers (P_S = P_R + P_SR; HF uses its own pr)", lo=0.0,
                            lo_open=True, hi=5e6, source="textbook")
    # -- health terms (fault injection, ehsvctl.twin.faults); healthy defaults ----
    tm_gain: float = param(1.0, "1", "torque-motor gain factor: first stage driven by "
                           "tm_gain i + i_null (healthy 1)", lo=0.0, lo_open=True, hi=2.0)
    i_null: float = param(0.0, "A", "first-stage null bias as an equivalent current "
                          "(healthy 0)", lo=-1.0, hi=1.0)
    x_bias: float = param(0.0, "m", "position-sensor bias seen by the controller, "
                          "err = Com - (x_J + x_bias) (healthy 0)", lo=-1.0, hi=1.0)
    # fmt: on
    compressible: bool = False

    def _check(self):
        if not isinstance(self.compressible, bool):
            raise ValueError(
                f"parameter compressible={self.compressible!r} is not a "
                "boolean; allowed: true or false"
            )
        if self.f_dynamic > self.f_static:
            raise ValueError(
                f"parameter f_dynamic={self.f_dynamic:g} N exceeds "
                f"f_static={self.f_static:g} N; allowed: f_dynamic <= f_static"
            )
        if self.p_return <= self.p_vap:
            raise ValueError(
                f"parameter p_return={self.p_return:g} Pa must exceed the vapour pressure "
                f"p_vap={self.p_vap:g} Pa; allowed range ({self.p_vap:g}, 5e6] Pa"
            )
        if not self.x_min < 0.0 < self.x_max:
            raise ValueError(
                f"stroke [x_min, x_max] = [{self.x_min:g}, {self.x_max:g}] m "
                "must contain 0 (the null position) with x_min < 0 < x_max"
            )

    # -- derived quantities --------------------------------------------------
    @property
    def k_sv(self) -> float:
        """Spool gain x_S / i in steady state [m/A]."""
        return self.x_sm / self.i_rated

    @property
    def x_mid(self) -> float:
        """Mid-stroke position [m]."""
        return 0.5 * (self.x_min + self.x_max)

    def chamber_volumes(self, x: Expr) -> tuple[Expr, Expr]:
        """(V1, V2) [m^3] at jack position x: dead volume plus swept volume."""
        return (
            self.v_dead + self.area * (x - self.x_min),
            self.v_dead + self.area * (self.x_max - x),
        )

    # -- TOML -------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> EHAParams:
        """Load from a TOML file with an ``[eha]`` table (unknown keys rejected)."""
        return cls.from_dict(read_table(path, "eha", bare_ok=True), where=f" in {path}")

    def to_toml(self, path: str | Path | None = None, force: bool = False) -> str:
        """TOML text with an ``[eha]`` table; written atomically to ``path`` if
        given (an existing file is kept unless ``force``)."""
        return write_table(
            "eha", self.to_dict(), path, force, comments=self.toml_comments(), header=_HEADER
        )

    @classmethod
    def table(cls) -> list[dict[str, Any]]:
        """Rows for ``ehsvctl params --show`` and the docs table."""
        rows = cls.describe()
        flags = [f for f in fields(cls) if f.name == "compressible"]
        rows.append(
            dict(
                name="compressible",
                default=flags[0].default,
                unit="",
                range="true | false",
                source="chosen",
                doc="chamber-pressure states (off in the seed bench)",
            )
        )
        return rows
