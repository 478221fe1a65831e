"""The operating envelope a loop design must hold its margins over.

Defaults and where they come from (``docs/linearisation.md``, section 5):

* ``psr`` 12 and 20 MPa: the supply levels of the seed scenario (seed section 7);
* ``load`` -0.5, 0, +0.5 of the static stall force A P12max at each P_SR
  (+ opposes +x): 6.9 kN at 20 MPa, beyond the +-5 kN of issue 8;
* ``velocity`` -50, 0, +50 mm/s (issue 8): holding, and moving both ways, so
  each load is met aiding and opposing the motion, where HF's open orifices
  damp least;
* ``position`` 0 and 0.9 of the half stroke (mid-stroke, and 5 mm from the
  extended stop): the chamber volumes, hence w_h, change along the stroke;
  the jack and the laws are symmetric, so with loads and velocities of both
  signs one end covers the other;
* ``beta`` 1 and 2/3 of the nominal bulk modulus (entrained air and hoses soften
  the oil; 2/3 is the usual allowance in flight-control actuator design);
  only the compressible plant has it;
* ``models`` C5 and HF: the seed's proposed law and its reference.

``x`` (absolute jack positions [m]; ``com``, the first version's key, is the
same) and ``speed`` (fractions of the no-load speed) are accepted in place of
``position`` and ``velocity``.

Positions are where the **jack** holds or passes (x_J), not commands: every
point is trimmed at the command that puts the jack there
(:func:`~ehsvctl.linear.trim.trim` with ``x=``), so its states (current, spool,
pressures, chamber volumes) do not depend on the controller's gains, and the
plant linearised there is the one any candidate controller meets at that
point.  The command holding it under a controller, com = x_J + u_0 / kp
(u_0 the steady servo command, set by the load and velocity), is a column of
every result row beside x_J.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Iterator

    from ..eha import EHA, EHAParams

__all__ = [
    "Envelope",
    "EnvelopePoint",
    "build_points",
    "DEFAULT_MODELS",
    "no_load_speed",
    "PLANTS",
]

DEFAULT_MODELS = ("C5", "HF")
#: the two plants a loop can be designed on
PLANTS = ("compressible", "rigid")
_KEYS = ("psr", "load", "velocity", "speed", "position", "x", "com", "beta", "models")
DEFAULT_VELOCITY = (-0.05, 0.0, 0.05)  # m/s
DEFAULT_POSITION = (0.0, 0.9)  # of the half stroke


def _fractions(name, vals, lo, hi, what):
    for v in vals:
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"envelope {name} {v!r}; allowed [{lo:g}, {hi:g}] {what}")


@dataclass(frozen=True)
class Envelope:
    """Operating points (see the module docstring for the defaults' provenance).

    ``psr`` [Pa]; ``load`` fractions of the static stall force at each P_SR, in
    (-1, 1); ``velocity`` [m/s] (and/or ``speed``, fractions of the no-load
    speed); ``position`` jack positions as fractions of the half stroke from
    mid-stroke, in [-0.98, 0.98] (and/or ``x``, or its old name ``com``: absolute
    jack positions [m]); ``beta`` fractions of the nominal bulk modulus, in
    [0.1, 2]; ``models`` valve laws.  Giving ``speed`` (``x``/``com``) without
    ``velocity`` (``position``) drops the latter's default.
    """

    psr: tuple = (12e6, 20e6)
    load: tuple = (-0.5, 0.0, 0.5)
    velocity: tuple | None = None  # default (-0.05, 0, 0.05), or () where speed is given
    speed: tuple = ()
    position: tuple | None = None  # default (0, 0.9), or () where x or com is given
    x: tuple = ()
    com: tuple = ()  # the first version's name of x
    beta: tuple = (1.0, 2.0 / 3.0)
    models: tuple = DEFAULT_MODELS

    def __post_init__(self):
        from ..plausibility import check_psr
        from ..valves import check_models

        if self.velocity is None:
            object.__setattr__(self, "velocity", () if self.speed else DEFAULT_VELOCITY)
        if self.position is None:
            object.__setattr__(self, "position", () if (self.com or self.x) else DEFAULT_POSITION)
        for name in _KEYS:
            val = getattr(self, name)
            val = (val,) if isinstance(val, (int, float, str)) else tuple(val)
            object.__setattr__(self, name, val)
        for name in ("psr", "load", "beta", "models"):
            if not getattr(self, name):
                raise ValueError(f"envelope {name} is empty; give at least one value")
        if not (self.velocity or self.speed):
            raise ValueError("envelope velocity and speed are both empty; give at least one")
        if not (self.position or self.com or self.x):
            raise ValueError("envelope position, x and com are all empty; give at least one")
        for v in self.psr:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"envelope psr={v!r}; allowed: pressures [Pa]")
            check_psr(v, what="envelope psr")  # vapour pressure < P_SR <= 51.7 MPa
        for name, ref in (("load", "stall force"), ("speed", "no-load speed")):
            for v in getattr(self, name):
                if not (isinstance(v, (int, float)) and -1.0 < v < 1.0):
                    raise ValueError(
                        f"envelope {name} fraction {v!r}; allowed (-1, 1) of the {ref}"
                    )
        _fractions("velocity", self.velocity, -10.0, 10.0, "m/s")
        _fractions("position", self.position, -0.98, 0.98, "of the half stroke")
        _fractions("com", self.com, -10.0, 10.0, "m")
        _fractions("x", self.x, -10.0, 10.0, "m")
        _fractions("beta", self.beta, 0.1, 2.0, "of the nominal bulk modulus")
        object.__setattr__(self, "models", check_models(self.models, "envelope models"))

    @classmethod
    def from_dict(cls, data: dict) -> Envelope:
        """From a TOML ``[envelope]`` table (giving ``speed`` or ``com`` alone
        replaces the default ``velocity`` or ``position``, as in the constructor)."""
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            allowed = ", ".join(sorted(_KEYS))
            raise ValueError(f"unknown envelope key(s) {', '.join(unknown)}; allowed: {allowed}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def to_dict(self) -> dict:
        return {k: list(getattr(self, k)) for k in _KEYS}

    def for_plant(self, plant: str) -> Envelope:
        """The envelope on ``plant``: the rigid plant has no bulk modulus (beta = 1 only)."""
        import dataclasses

        if plant not in PLANTS:
            raise ValueError(f"plant={plant!r}; allowed: {', '.join(PLANTS)}")
        return dataclasses.replace(self, beta=(1.0,)) if plant == "rigid" else self

    def positions(self, params: EHAParams) -> tuple:
        """Jack positions [m] for an EHA with ``params``: ``position``, ``x`` and ``com``."""
        assert self.position is not None  # resolved in __post_init__
        mid = params.x_mid
        pos = [
            mid + f * ((params.x_max if f >= 0 else mid) - (mid if f >= 0 else params.x_min))
            for f in self.position
        ]
        return tuple(dict.fromkeys([*pos, *self.x, *self.com]))

    def velocities(self, eha: EHA, psr: float) -> tuple:
        """Jack velocities [m/s] at ``psr``: ``velocity`` and ``speed`` x no-load speed."""
        assert self.velocity is not None  # resolved in __post_init__
        v = [*self.velocity, *(f * no_load_speed(eha, psr) for f in self.speed)]
        return tuple(dict.fromkeys(v))

    def __len__(self):
        n_pos = len(set(self.position or ())) + len(set(self.x)) + len(set(self.com))
        n_vel = len(set(self.velocity or ())) + len(set(self.speed))
        return len(self.models) * len(self.beta) * n_pos * len(self.psr) * len(self.load) * n_vel

    def grid(self) -> Iterator[tuple[str, float, float, float]]:
        """(model, beta fraction, psr, load fraction) tuples; positions and
        velocities depend on the EHA (:meth:`positions`, :meth:`velocities`)."""
        return itertools.product(self.models, self.beta, self.psr, self.load)


def no_load_speed(eha, psr: float) -> float:
    """Jack speed [m/s] at full spool opening, zero load: Q_J(x_SM, P12=0)/A."""
    p = eha.params
    if eha.valve.has_flow_form:
        return float(eha.valve.flow(p.x_sm, 0.0, psr)) / p.area
    # laws without a flow form: bisect A P12(x_SM, A v) - c v = 0 on v
    lo, hi = 0.0, 10.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f = p.area * float(eha.valve.p12(p.x_sm, p.area * mid, psr)) - p.c_visc * mid
        lo, hi = (mid, hi) if f > 0 else (lo, mid)
    return lo


def _label(w):
    beta = f" beta={w['beta_fraction']:.3g}" if w.get("beta_fraction", 1.0) != 1.0 else ""
    preset = f" ({w['preset']})" if w.get("preset") else ""
    return (
        f"{w['model']}{preset} P_SR={w['psr'] / 1e6:g} MPa load={w['load']:.0f} N "
        f"v={w['v']:.3g} m/s x_J={w['x']:g} m{beta}"
    )


@dataclass
class EnvelopePoint:
    """One trimmed, linearised envelope point: where (jack position ``x``), the
    operating point, the plant; ``u_servo`` the steady servo command [A] there
    (kp err, the same for every controller: com = x + u_servo / kp)."""

    where: dict
    op: Any
    G: Any
    wh: float
    zeta_h: float
    v_per_u: float
    u_servo: float = 0.0
    #: (x_min, x_max) [m]: a command outside it cannot be given (the row is flagged)
    stroke: tuple = (-math.inf, math.inf)

    def command(self, kp: float) -> float:
        """The position command [m] holding this point under proportional gain ``kp``."""
        return float(self.where["x"] + self.u_servo / kp)


def build_points(
    params,
    envelope,
    plant="compressible",
    friction="viscous",
    progress=None,
    valve_params=None,
    hf_presets=(),
):
    """Trim and linearise every envelope point on ``plant``; a list of :class:`EnvelopePoint`.

    Each point is trimmed where the jack holds (``trim(x=...)``; the module
    docstring), so the list serves every controller.  ``valve_params`` maps a
    law name to overrides of its parameters (e.g. ``{"HF": HFParams.preset("near-zero-lap")}``);
    ``hf_presets`` repeats every HF point per named HF geometry (``"seed"``: the
    default one), the row's ``preset`` naming it ("" for every other law).
    """
    from ..eha import EHA

    envelope = envelope.for_plant(plant)
    out = []
    for model, bf, psr, lf in envelope.grid():
        for preset, vp in _variants(model, valve_params, hf_presets):
            p = params.replace(
                compressible=plant == "compressible", beta=params.beta * bf, k_pf=0.0
            )
            eha = EHA(model, params=p, valve_params=vp)
            out += _points_of(
                eha, envelope, plant, friction, progress, (model, preset, bf, psr, lf)
            )
    return out


def _variants(model, valve_params, hf_presets):
    """(preset name, valve-law overrides) of the law: one, or one per HF preset."""
    from ..valves.hf_params import HFParams

    base = dict((valve_params or {}).get(model) or {})
    if model != "HF" or not hf_presets:
        return [("", base or None)]
    return [(n, dict(base, **({} if n == "seed" else HFParams.preset(n)))) for n in hf_presets]


def _points_of(eha, envelope, plant, friction, progress, key):
    """The envelope points of one actuator (law, preset, beta) at one P_SR and load."""
    from .plant import actuator_plant, hydraulic_mode, velocity_constant
    from .trim import stall_force, trim

    model, preset, bf, psr, lf = key
    p = eha.params
    out = []
    fmin, fmax = stall_force(eha, psr, 0.0)
    load = lf * (fmax if lf >= 0 else -fmin)
    for x in envelope.positions(p):
        for v in envelope.velocities(eha, psr):
            where = dict(
                model=model,
                preset=preset,
                x=x,
                psr=psr,
                load=load,
                v=v,
                load_fraction=lf,
                beta=p.beta,
                beta_fraction=bf,
            )
            try:
                op = trim(eha, x=x, load=load, psr=psr, v=v)
            except ValueError as exc:
                raise ValueError(
                    f"envelope point {_label(where)} has no operating point: {exc}"
                ) from None
            G = actuator_plant(eha, op, friction=friction)
            wh, zh = hydraulic_mode(G, eha)
            u0 = p.kp * (op.com - op.outputs["x"])  # the steady servo command kp err
            stroke = (p.x_min, p.x_max)
            out.append(EnvelopePoint(where, op, G, wh, zh, velocity_constant(G), u0, stroke))
            if progress is not None:
                progress.update(1)
    return out
