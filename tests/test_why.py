"""Issue 9's "Why" list as a regression table: every case now ends in a clear error,
a flagged result or a bounded failure (docs/robustness.md maps each row).

Rows needing real signals, two processes or kills live with their machinery
(tests/test_cli_errors.py, tests/test_outputs.py, tests/test_guard.py); the
rest run here, in-process, each bounded by its own budget or check.
"""

import math

import numpy as np
import pytest

import ehsvctl
from ehsvctl import EHA, Scenario

SEED_T = 1.2


def _load_step(value):
    return Scenario(com=[(0, 0.02)], load=[(0, 0.0), (0.2, value)], psr=[(0, 20e6)], t_end=SEED_T)


def _psr(value):
    return Scenario(com=[(0, 0.02)], load=[(0, 0.0)], psr=[(0, value)], t_end=SEED_T)


# (issue's words, call, expected exception or None, message regex / check)
ROWS = [
    ("Hang: HF, load step to 1e300 N (IDAS > 585 s)",
     lambda: EHA("HF").simulate(_load_step(1e300)), ValueError, r"exceeds 2.5 x the stall"),
    ("Hang: 1e200 N (> 30 s)",
     lambda: EHA("HF").simulate(_load_step(1e200)), ValueError, r"exceeds 2.5 x the stall"),
    ("c_visc = 1e8 (CLI > 300 s): completes, valid",
     lambda: EHA("HF", c_visc=1e8).simulate(), None, lambda r: r.valid),
    ("1e12 N succeeded, x_J -10 km (C5)",
     lambda: EHA("C5").simulate(_load_step(1e12)), ValueError, r"load = 1e\+12 N exceeds"),
    ("1e12 N succeeded, x_J -471 m (HF)",
     lambda: EHA("HF").simulate(_load_step(1e12)), ValueError, r"load = 1e\+12 N exceeds"),
    ("psr = 1e12 Pa on HF gave v = -34 m/s",
     lambda: EHA("HF").simulate(_psr(1e12)), ValueError, r"above 51.75 MPa"),
    ("supply below the vapour pressure accepted",
     lambda: EHA("C5").simulate(_psr(1e3)), ValueError, r"vapour pressure"),
    ("scenario in MPa by mistake: psr = [[0, 15]]",
     lambda: EHA("C5").simulate(_psr(15.0)), ValueError, r"15 Pa .*a value in MPa\?"),
    ("tune envelope psr = [1e3] returned the 1000 A/m cap",
     lambda: ehsvctl.tune_gain(envelope=ehsvctl.Envelope(psr=(1e3,)), verify=False),
     ValueError, r"envelope psr = 1000 Pa"),
    ("valve('C5').p12(5e-5, 1e300, 20e6) gave -inf",
     lambda: float(ehsvctl.valve("C5").p12(5e-5, 1e300, 20e6)), None,
     lambda v: math.isfinite(v) and v < 0),
    ("valve('HF').p12(5e-5, 0, 1e300) gave 0.0",
     lambda: float(ehsvctl.valve("HF").p12(5e-5, 0.0, 1e300)), None,
     lambda v: math.isfinite(v) and v > 0),
    ("t_end = 1e9: a 7 TiB allocation",
     lambda: EHA("C5").simulate(t_end=1e9), ValueError, r"t_end/dt = 1e\+12 output samples"),
    ("t_end = 2e5: 3.2 GB before the size check (bench)",
     lambda: ehsvctl.run_bench(models=["C5"], progress=False, scenario=Scenario(
         com=[(0, 0.0)], load=[(0, 0.0)], psr=[(0, 20e6)], t_end=2e5)),
     ValueError, r"t_end/dt = 2e\+08"),
    ("trim('C5'): TypeError/AttributeError",
     lambda: ehsvctl.trim("C5"), TypeError, r"eha='C5' must be an ehsvctl.EHA"),
    ("simulate('seed')",
     lambda: ehsvctl.eha.simulate(EHA("C5"), "seed"), TypeError, r"scenario='seed' must be"),
    ("linearize(eha, None)",
     lambda: ehsvctl.linearize(EHA("C5"), None), TypeError, r"op=None must be an"),
    ("EHA(valve_params='xss=1')",
     lambda: EHA("C5", valve_params="xss=1"), TypeError, r"valve_params='xss=1' must be"),
    ("tune_gain(kp_range=(5, 1)) returned 1.0",
     lambda: ehsvctl.tune_gain(kp_range=(5, 1), verify=False), ValueError, r"kp_range"),
    ("characterise(n=10**7) ran 313 s",
     lambda: ehsvctl.characterise("C5", n=10**7), ValueError, r"n=10000000 is out of range"),
    ("map --models C5,C5 wrote every row twice",
     lambda: ehsvctl.pressure_flow_map(["C5", "C5"]), ValueError, r"C5 more than once"),
    ("bench --models , ran HF alone",
     lambda: ehsvctl.run_bench(models=[], progress=False), ValueError, r"models is empty"),
]  # fmt: skip


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_why_case(row):
    _, call, err, check = row
    if err is None:
        assert check(call())
    else:
        with pytest.raises(err, match=check):
            call()


def test_linearize_refuses_another_models_operating_point():
    """The issue's case: an operating point of another parameter set (steady-state
    residual 475 on this model) is refused, naming the residual."""
    op = ehsvctl.trim(EHA("C5", kp=2.0), com=0.01, load=5000.0)
    other = EHA("C5", area=2 * ehsvctl.EHAParams().area)
    with pytest.raises(ValueError, match=r"does not belong to this EHA.*residual"):
        ehsvctl.linearize(other, op)
    with pytest.raises(ValueError, match=r"does not belong to this EHA"):
        ehsvctl.estimate_frequency_response(other, op, [10.0], 1e-4)
    same = EHA("C5", kp=2.0)  # an equal model is fine
    assert np.all(np.isfinite(ehsvctl.linearize(same, op, warn=False).A))
