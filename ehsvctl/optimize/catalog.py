"""Which metrics an optimisation can use, and how each enters the NLP.

Every name is a study metric (:mod:`ehsvctl.study.metrics`, same definition
and unit) or a design quantity:

* **trajectory** (``track_nrmse``, ``x_max``, ``x_min``, ``v_max``, ``p12_max``,
  ``overshoot``, ``settling_time``): of the nonlinear run of the scenario,
  differentiated through the integrator (:mod:`.simgraph`);
* **envelope** (``gm_db``, ``pm_deg``, ``disk_margin``, ``bandwidth``): worst
  over the envelope's operating points, each as a smooth condition on the
  loop's frequency response (:mod:`.margins`);
* **design**: any free or fixed EHA / valve-law field by its name (``area``,
  ``x_sm``, ``gpq``...), and ``stall_force`` (A P12 at full spool travel, no
  flow) and ``no_load_speed`` (Q_J(x_SM, P12 = 0) / A), both at
  ``[optimize] psr``, as closed-form expressions of the parameters.

Study metrics without a smooth formulation (``back_travel``, ``wh``, the
monitor metrics) are refused by name.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = [
    "CONTROLLER",
    "TRAJECTORY",
    "ENVELOPE",
    "DESIGN",
    "kind_of",
    "check_metric",
    "design_fields",
    "unit",
]

#: the controller's fields: free without rebuilding a plant
CONTROLLER = ("kp", "k_pf", "w_pf")

TRAJECTORY = ("track_nrmse", "x_max", "x_min", "v_max", "p12_max", "overshoot", "settling_time")
ENVELOPE = ("gm_db", "pm_deg", "disk_margin", "bandwidth")
#: constraint-only metrics (their smooth forms are conditions, not values)
NOT_OBJECTIVES = (*ENVELOPE, "settling_time")
#: derived design quantities (closed form in the parameters)
DESIGN = {
    "stall_force": ("N", "A P12(x_SM, Q_J = 0, psr): the largest load held at rest"),
    "no_load_speed": ("m/s", "Q_J(x_SM, P12 = 0, psr) / A: the jack's rate at no load"),
}
_UNITS = {"disk_margin": "1"}


def _field_meta():
    from ..eha import EHAParams

    return {f.name: f.metadata for f in dataclasses.fields(EHAParams) if "unit" in f.metadata}


def kind_of(name: str) -> str:
    """``"trajectory"``, ``"envelope"`` or ``"design"``."""
    if name in TRAJECTORY:
        return "trajectory"
    if name in ENVELOPE:
        return "envelope"
    return "design"


def unit(name: str, valve_params: Any = None) -> str:
    from ..study.metrics import METRICS

    if name in _UNITS:
        return _UNITS[name]
    if name in METRICS:
        return METRICS[name].unit
    if name in DESIGN:
        return DESIGN[name][0]
    meta = _field_meta().get(name)
    if meta is None and valve_params is not None:
        for f in dataclasses.fields(valve_params):
            if f.name == name:
                meta = f.metadata
    return meta["unit"] if meta else ""


def check_metric(name: str, where: str, role: str = "objective") -> None:
    """ValueError naming ``where`` unless ``name`` can be used (as ``role``)."""
    from ..study.metrics import METRICS
    from ..valves import VALVE_MODELS, law_class

    if not isinstance(name, str):
        raise TypeError(f"{where}: metric {name!r} must be a name")
    if name in TRAJECTORY or name in ENVELOPE or name in DESIGN:
        if role == "objective" and name in NOT_OBJECTIVES:
            raise ValueError(
                f"{where}: {name} is a constraint only (a bound that holds or not, with no "
                "smooth value); objectives: "
                + ", ".join((*TRAJECTORY[:-1], *DESIGN, "<parameter name>"))
            )
        return
    if name in METRICS:
        raise ValueError(
            f"{where}: study metric {name!r} has no smooth formulation for the optimiser; "
            f"allowed: {', '.join((*TRAJECTORY, *ENVELOPE, *DESIGN))} or a parameter name"
        )
    fields = set(_field_meta())
    for law in VALVE_MODELS:
        fields |= {f.name for f in dataclasses.fields(law_class(law)().params)}
    if name not in fields:
        raise ValueError(
            f"{where}: unknown metric {name!r}; allowed: "
            f"{', '.join((*TRAJECTORY, *ENVELOPE, *DESIGN))} or a parameter name (e.g. area)"
        )


def design_fields(params, valve: str, overrides=None) -> dict[str, tuple[str, Any]]:
    """Free-able parameters of ``valve``'s EHA: name -> (side, field metadata)."""
    from ..valves import law_class

    law = law_class(valve)(None, **(overrides or {}))
    out: dict[str, tuple[str, Any]] = {}
    for n, meta in _field_meta().items():
        out[n] = ("eha", meta)
    for f in dataclasses.fields(law.params):
        if "unit" in f.metadata and f.name not in out:
            out[f.name] = ("valve", f.metadata)
    return out
