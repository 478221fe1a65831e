"""A held-out family of bench scenarios, beyond the seed's, at three masses.

The seed scores its compact laws on one input sequence.  A digital twin must
hold elsewhere too, so this family exercises the four regimes where the
laws' flow/pressure-loss relation matters, each at 150, 300 and 600 kg:

* **big steps with aiding load**: the load pulls the jack the way it moves,
  the valve runs wide open with a pressure drop above P_SR;
* **long over-stall supply drops**: P_SR falls below the load's stall
  pressure for long enough that the jack recedes at its steady speed (a step
  drop, and a measured-like ramp down and back);
* **fine small steps**: sub-millimetre commands, the spool inside a few x_SS
  (unloaded, and holding a load);
* **reversals under load**: the command reverses while a constant load
  opposes one direction and aids the other (a square wave, and a sampled
  sine with supply ripple).

The family was fixed before the law it is used to judge was designed, and is
not tuned to it: each case is reported.  Every case stays inside the stroke.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..eha import Scenario

if TYPE_CHECKING:
    import pandas as pd

    from ..eha import EHAParams
    from ..valves import ValveLaw

__all__ = ["Case", "heldout_family", "FAMILY_MASSES", "run_family"]

#: Moving masses of the family [kg] (the EHA default is 300 kg).
FAMILY_MASSES = (150.0, 300.0, 600.0)


@dataclass(frozen=True)
class Case:
    """One held-out case: a scenario, the regime it exercises and a mass [kg]."""

    name: str
    kind: str
    scenario: Scenario
    mass: float


def _scenarios() -> list[tuple[str, str, Scenario]]:
    out = [
        (
            "aiding_big_steps",
            "big steps, aiding load",
            Scenario(
                com=[(0.0, 0.03), (0.05, -0.03), (0.6, 0.02)],
                load=[(0.0, 9000.0), (0.55, -9000.0)],  # aids both runs
                psr=[(0.0, 20e6)],
                t_end=1.1,
                x0=0.03,
            ),
        ),
        (
            "aiding_near_stall",
            "big steps, aiding load",
            Scenario(
                com=[(0.0, -0.035), (0.02, 0.035), (0.6, 0.0)],
                load=[(0.0, -13000.0), (0.55, 13000.0)],  # 92 % of stall, aiding
                psr=[(0.0, 20e6)],
                t_end=1.0,
                x0=-0.035,
            ),
        ),
        (
            "overstall_step_drop",
            "long over-stall supply drop",
            Scenario(
                com=[(0.0, 0.02), (0.05, 0.03)],
                load=[(0.0, 8000.0)],
                psr=[(0.0, 20e6), (0.3, 10e6), (0.7, 20e6)],  # stall 7.05 kN < 8 kN
                t_end=1.1,
                x0=0.02,
            ),
        ),
        (
            "overstall_ramp",
            "long over-stall supply drop",
            Scenario(
                com=[(0.0, 0.02)],
                load=[(0.0, 0.0), (0.1, 0.0), (0.2, 6500.0), (1.2, 6500.0)],
                psr=[(0.0, 20e6), (0.2, 20e6), (0.4, 6e6), (0.8, 6e6), (0.9, 20e6)],
                t_end=1.2,
                x0=0.02,
                interp=("step", "linear", "linear"),
            ),
        ),
        (
            "fine_steps",
            "fine small steps",
            Scenario(
                com=[
                    (0.0, 0.0),
                    (0.05, 5e-4),
                    (0.2, 1e-3),
                    (0.35, 8e-4),
                    (0.5, 3e-4),
                    (0.65, -2e-4),
                    (0.8, 0.0),
                ],
                load=[(0.0, 1000.0)],
                psr=[(0.0, 20e6)],
                t_end=1.0,
            ),
        ),
        (
            "fine_steps_loaded",
            "fine small steps",
            Scenario(
                com=[
                    (0.0, 0.0),
                    (0.05, 3e-4),
                    (0.2, 6e-4),
                    (0.35, 9e-4),
                    (0.5, 6e-4),
                    (0.65, 3e-4),
                ],
                load=[(0.0, 7000.0)],
                psr=[(0.0, 20e6)],
                t_end=0.8,
            ),
        ),
        (
            "reversals_square",
            "reversals under load",
            Scenario(
                com=[
                    (0.0, 0.0),
                    (0.02, 0.008),
                    (0.17, -0.008),
                    (0.32, 0.008),
                    (0.47, -0.008),
                    (0.62, 0.008),
                    (0.77, 0.0),
                ],
                load=[(0.0, 8000.0)],  # opposes +x, aids -x
                psr=[(0.0, 20e6)],
                t_end=0.95,
            ),
        ),
    ]
    t = np.round(np.arange(0.0, 1.0 + 1e-9, 2e-3), 6)  # a 500 Hz log
    com = 0.01 * np.sin(2 * np.pi * 2.5 * t)
    psr = 18e6 + 1e6 * np.sin(2 * np.pi * 15.0 * t)
    out.append(
        (
            "reversals_sine",
            "reversals under load",
            Scenario.from_series(t, com, np.full_like(t, 7000.0), psr, x0=0.0),
        )
    )
    return out


def heldout_family(masses: Sequence[float] = FAMILY_MASSES) -> list[Case]:
    """The 8 scenarios x ``masses`` cases (names ``<scenario>@<mass>kg``)."""
    return [
        Case(f"{name}@{m:g}kg", kind, sc, float(m))
        for m in masses
        for name, kind, sc in _scenarios()
    ]


def run_family(
    models: Sequence[str | ValveLaw],
    cases: list[Case] | None = None,
    params: EHAParams | None = None,
    valve_params: dict | None = None,
    reference: str = "HF",
) -> pd.DataFrame:
    """NRMSE% of x_J (and v, x_S, P12) against ``reference`` for every case.

    Parameters
    ----------
    models : sequence of str or ValveLaw
        Models to score (registry names or law instances).
    cases : list of Case, optional
        Default :func:`heldout_family`.
    params : EHAParams, optional
        Base EHA parameters; each case sets its mass.
    valve_params : dict, optional
        Overrides for the compact laws (not for the reference).

    Returns
    -------
    pandas.DataFrame
        Columns ``case, kind, mass, model, signal, nrmse_pct``.
    """
    import pandas as pd

    from ..eha import EHA
    from ..eha import EHAParams as _EHAParams
    from ..metrics import NRMSE_SIGNALS, nrmse

    cases = heldout_family() if cases is None else cases
    base = params or _EHAParams()
    rows = []
    for c in cases:
        p = base.replace(mass=c.mass)
        ref = EHA(reference, params=p).simulate(c.scenario)
        for m in models:
            law = EHA(m, params=p, valve_params=valve_params)
            res = law.simulate(c.scenario)
            for s in NRMSE_SIGNALS:
                rows.append(
                    dict(
                        case=c.name,
                        kind=c.kind,
                        mass=c.mass,
                        model=law.name,
                        signal=s,
                        nrmse_pct=nrmse(res[s], ref[s]),
                    )
                )
    return pd.DataFrame(rows)
