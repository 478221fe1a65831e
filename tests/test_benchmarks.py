"""The speed benchmark's fairness claims, checked (its timings never are).

The baseline must be the same equations as ehsvctl's graph, and the
equal-accuracy method must recover a known work-precision line.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import ehsvctl

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _baseline
import _work_precision


@pytest.fixture(scope="module")
def c5():
    return ehsvctl.EHA("C5")


@pytest.fixture(scope="module")
def x_tight(c5):
    """Seed scenario, its 1 ms grid and a tight CVODES x_J on it."""
    sc = ehsvctl.seed_scenario()
    grid = np.round(np.arange(0.0, sc.t_end + 0.5e-3, 1e-3), 12)
    return sc, grid, np.asarray(c5.simulate(sc, rtol=1e-9, atol=1e-11)["x"])


@pytest.mark.parametrize("kind", ["numpy", "math"])
def test_baseline_rhs_is_the_casadi_rhs(c5, kind):
    rhs = _baseline.make_numpy_rhs(c5, kind)
    assert _baseline.check_same_equations(c5, rhs, n=100) < 1e-9


def test_baseline_rhs_differs_when_a_parameter_does(c5):
    # the equality check above can fail: a different mass is caught
    other = _baseline.make_numpy_rhs(ehsvctl.EHA("C5", mass=310.0))
    assert _baseline.check_same_equations(c5, other, n=50) > 1e-3


def test_lsoda_baseline_tracks_cvodes(c5, x_tight):
    sc, grid, x_ref = x_tight
    x_lsoda = _baseline.scipy_run(c5, sc, grid, 1e-7, 1e-9)
    assert x_lsoda.shape == x_ref.shape
    assert np.max(np.abs(x_lsoda - x_ref)) < 1e-8  # m, over a 30 mm stroke


def test_loglog_fit_recovers_a_power_law():
    err = np.geomspace(1e-9, 1e-7, 9)
    t = 10.0 ** (-3.0 - 0.15 * np.log10(err))
    a, b = _work_precision.fit_loglog(err, t)
    assert a == pytest.approx(-3.0, abs=1e-9)
    assert b == pytest.approx(-0.15, abs=1e-9)


def test_baseline_jacobian_is_casadis_ad(c5):
    jac = _baseline.make_math_jacobian(c5)
    assert _baseline.check_same_jacobian(c5, jac, n=100) < 1e-9
    # and the check can fail: the Jacobian of another plant differs
    other = _baseline.make_math_jacobian(ehsvctl.EHA("C5", c_visc=2500.0))
    assert _baseline.check_same_jacobian(c5, other, n=20) > 1e-4


@pytest.mark.parametrize(
    "run, kw",
    [
        (_baseline.scipy_run, dict(kind="math", method="odeint", jac=True)),
        (_baseline.scipy_run, dict(kind="math", method="LSODA", jac=True)),
        (_baseline.control_run, dict(method="LSODA", jac=True)),
    ],
    ids=["odeint+jac", "solve_ivp+jac", "python-control+jac"],
)
def test_strong_baselines_track_the_reference(c5, x_tight, run, kw):
    """The headline competitors solve the same problem: at the benchmark's rtol 1e-5
    / atol 1e-7 they agree with a tight CVODES run to 1e-7 m over the 30 mm stroke
    of the seed scenario (measured 0.8-4e-8 m)."""
    sc, grid, x_ref = x_tight
    x = run(c5, sc, grid, 1e-5, 1e-7, **kw)
    assert x.shape == x_ref.shape
    assert np.max(np.abs(x - x_ref)) < 1e-7
