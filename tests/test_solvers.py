"""Solver choice: CasADi's Rosenbrock integrator against CVODES/IDAS.

The reference is CVODES/IDAS at rtol 1e-10; "at least as accurate" compares
errors against it at the same (default) tolerances.
"""

import itertools
import shutil

import casadi as ca
import numpy as np
import pytest

from ehsvctl import EHA, VALVE_MODELS, EHAParams, SimulationError, seed_scenario
from ehsvctl.eha import integrators as ig

SC = seed_scenario()
SMOOTH_ENOUGH = ["linear", "A", "C5", "HF"]  # C1-C3: exact kinks, errors ~1 um


@pytest.fixture(scope="module")
def refs():
    return {}


def _ref(refs, valve):
    if valve not in refs:
        refs[valve] = EHA(valve).simulate(SC, rtol=1e-10, atol=1e-12)
    return refs[valve]


@pytest.mark.parametrize("valve", SMOOTH_ENOUGH)
def test_rosenbrock_is_at_least_as_accurate_as_the_default(refs, valve):
    ref = _ref(refs, valve)
    ros = EHA(valve).simulate(SC, solver="rosenbrock")
    auto = EHA(valve).simulate(SC)
    err_ros = np.max(np.abs(ros["x"] - ref["x"]))
    err_auto = np.max(np.abs(auto["x"] - ref["x"]))
    assert err_ros <= err_auto
    assert err_ros < 2e-7  # m, over a 30 mm command
    assert ros.stats["solver"] == "rosenbrock"
    assert auto.stats["solver"] == ("idas" if valve == "HF" else "cvodes")
    # fewer steps than the BDF solvers: one-step restarts at the switch times are cheap
    assert 0 < ros.stats["nsteps"] < auto.stats["nsteps"]
    assert ros.stats["nniters"] == 0  # linearly implicit: no Newton iterations


def test_rosenbrock_on_c1_is_as_accurate_as_the_default_to_a_micron(refs):
    """C1's P12 saturation is an exact kink the spool crosses after each step: there
    both methods err by ~1 um, and which one errs less depends on the valve's speed
    (0.13 vs 1.1 um with a 120 Hz spool stage, 1.2 vs 0.9 um with the 200 Hz default),
    so only the common bound is a property of the solvers."""
    ref = _ref(refs, "C1")
    ros = EHA("C1").simulate(SC, solver="rosenbrock")
    auto = EHA("C1").simulate(SC)
    err_ros = np.max(np.abs(ros["x"] - ref["x"]))
    err_auto = np.max(np.abs(auto["x"] - ref["x"]))
    assert err_ros < 2e-6 and err_auto < 2e-6  # m, over a 30 mm command
    assert 0 < ros.stats["nsteps"] < auto.stats["nsteps"]


def test_rosenbrock_hf_samples_at_switch_times_are_right_limits(refs):
    """At 0.35 s P_SR halves: the sample must be consistent with the new supply,
    as IDAS's is (IDAS outputs each segment's start after calc_ic)."""
    ref = _ref(refs, "HF")
    ros = EHA("HF").simulate(SC, solver="rosenbrock")
    for t in (0.2, 0.3, 0.35, 0.45, 0.75):
        k = int(np.argmin(np.abs(ros.t - t)))
        assert ros["psr"][k] == ref["psr"][k]
        assert ros["p12"][k] == pytest.approx(ref["p12"][k], rel=1e-5, abs=1e3)
    assert np.max(np.abs(ros["p12"] - ref["p12"])) < 5e3  # Pa, water hammer included


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_rosenbrock_failure_names_model_and_time_window(valve):
    with pytest.raises(SimulationError) as info:
        EHA(valve).simulate(SC, solver="rosenbrock", max_num_steps=1)
    text = str(info.value)
    assert f"model {valve}: Rosenbrock failed between t = 0 and 0.001 s" in text
    assert "max_num_steps=1" in text and "solver='auto'" in text


def test_casadi_qr_gives_nan_for_a_subnormal_column_norm():
    """The cause of the Rosenbrock failures on the compact laws: CasADi's sparse QR
    (Rosenbrock's linear solver) returns NaN when an entry below the diagonal has
    a subnormal square; the regularised kinks' exp tails put such entries in J.
    If a CasADi release fixes this, integrators.cut_exp_tails can go."""
    for e, broken in ((1e-150, False), (1e-158, True), (1e-170, False)):
        m = ca.DM([[1.0, 0.0], [e, 1.0]])
        x = np.array(ca.Linsol("q", "qr", m.sparsity()).solve(m, ca.DM([1.0, 1.0])))
        assert np.isnan(x).any() == broken, e
        assert np.allclose(np.linalg.solve(np.array(m), [1.0, 1.0]), 1.0)


def test_cut_exp_tails_changes_only_the_tails():
    """Rosenbrock's graph equals the exact one bit for bit where no exp argument is
    below -EXP_FLOOR; at a saturated current the Jacobian's tail entry is 0, not
    the ~1e-158 that makes the QR return NaN."""
    e = EHA("C5", kp=2.7)
    d = e.dae("closed").dae_dict()
    cut = ig.cut_exp_tails(d, ig.EXP_FLOOR)
    f0, f1 = (ca.Function("f", [d["x"], d["u"]], [g["ode"], ca.jacobian(g["ode"], d["x"])])
              for g in (d, cut))  # fmt: skip
    rng = np.random.default_rng(1)
    for _ in range(50):  # the valve near null: every corner term within its floor
        x, u = 0.01 * rng.normal(size=d["x"].shape), [0.001 * rng.normal(), 0.0, 20e6]
        for a, b in zip(f0(x, u), f1(x, u), strict=True):
            np.testing.assert_array_equal(np.array(a), np.array(b))
    # 47 mm into a 20 mm command at kp 2.7: the current 1.8 i_rated, 366 widths past it
    x = np.array([1.0, 0.997, 0.0, 0.0472, 1.8, 0.0459])
    u = [0.02, 0.0, 20e6]
    i_f, x_j = e.state_names().index("i_f"), e.state_names().index("x")
    j0, j1 = (np.array(f(x, u)[1]) for f in (f0, f1))
    assert 1e-170 < abs(j0[i_f, x_j]) < 1e-150 and j1[i_f, x_j] == 0.0
    np.testing.assert_allclose(np.array(f1(x, u)[0]), np.array(f0(x, u)[0]), rtol=0, atol=1e-30)


@pytest.mark.parametrize("valve", ["linear", "A", "C1", "C2", "C3", "C5"])
def test_rosenbrock_completes_where_the_exp_tails_broke_it(valve, monkeypatch):
    """Cases of the robustness grid (mass x100, no friction, gain x2, P_SR x1.5;
    C1-C3 at low mass) and C2 at the seed bench: Rosenbrock failed on each with the
    exact graph; with the cut one it completes and follows a tight CVODES
    reference at least as well as CVODES does (errors measured: Rosenbrock 5e-9 to
    2.9e-6 m, CVODES 1.3e-7 to 3.2e-6 m)."""
    p = EHAParams()
    if valve == "C2":
        case, sc = {}, SC
    elif valve in ("C1", "C3"):
        case, sc = dict(mass=0.1 * p.mass, kp=2 * p.kp), SC.scaled(psr=0.5)
    else:
        case = dict(mass=100 * p.mass, f_static=0.0, f_dynamic=0.0, kp=2 * p.kp)
        sc = SC.scaled(psr=1.5)
    e = EHA(valve, **case)
    ref = e.simulate(sc, rtol=1e-10, atol=1e-12)
    ros = e.simulate(sc, solver="rosenbrock")
    err_ros = np.max(np.abs(ros["x"] - ref["x"]))
    assert err_ros <= np.max(np.abs(e.simulate(sc)["x"] - ref["x"]))
    assert err_ros < 5e-6 and ros.stats["solver"] == "rosenbrock"
    monkeypatch.setattr(ig, "EXP_FLOOR", None)  # the exact graph: the old failure
    with pytest.raises(SimulationError, match=f"model {valve}: Rosenbrock failed between"):
        e.simulate(sc, solver="rosenbrock")


@pytest.mark.parametrize(
    "valve, solver, words",
    [
        ("C5", "rk4", "allowed: 'auto', 'cvodes', 'idas', 'rosenbrock'"),
        ("HF", "cvodes", "HF .*a DAE"),
        ("C5", "idas", "C5 here is an ODE"),
        ("C5", 3, "solver=3"),
    ],
)
def test_bad_solver_raises_valueerror(valve, solver, words):
    with pytest.raises(ValueError, match=words):
        EHA(valve).simulate(SC, solver=solver)


def test_rosenbrock_compressible_hf_runs_and_agrees():
    e = EHA("HF", compressible=True)
    ros = e.simulate(SC, t_end=0.4, solver="rosenbrock")
    auto = e.simulate(SC, t_end=0.4)
    assert np.max(np.abs(ros["x"] - auto["x"])) < 1e-6


#: the robustness grid's factors (tests/test_robustness.py): mass, dry friction,
#: loop gain, P_SR, as multiples of the defaults; its corners are the extremes
GRID = ((0.1, 1, 100), (0, 1, 2), (0.5, 1, 2), (0.5, 1, 1.5))
CORNERS = list(itertools.product(*((lv[0], lv[-1]) for lv in GRID)))


def _grid_run(valve, mass, fric, gain, psr, **opts):
    p = EHAParams()
    res = EHA(
        valve,
        mass=p.mass * mass,
        f_static=p.f_static * fric,
        f_dynamic=p.f_dynamic * fric,
        kp=p.kp * gain,
    ).simulate(SC.scaled(psr=psr), **opts)
    case = (valve, mass, fric, gain, psr, opts)
    assert np.all(np.isfinite(res["x"])) and res.t[-1] == pytest.approx(1.2), case
    assert np.max(np.abs(res["xs"])) <= 1.01 * p.x_sm, case
    return res


def test_rosenbrock_completes_the_corners_of_the_hf_robustness_grid():
    """HF with Rosenbrock at the 16 extreme corners of the 3^4 grid (mass x0.1 and
    x100, no or double friction, half or double gain, P_SR x0.5 and x1.5), where
    the failures of the exact graph were; the whole grid is the slow pass."""
    for case in CORNERS:
        _grid_run("HF", *case, solver="rosenbrock")


@pytest.mark.slow
def test_rosenbrock_completes_the_hf_robustness_grid():
    """HF (smooth orifices) passes the issue's full 3^4 grid with Rosenbrock too
    (the 65 points that are not corners; those run in the default suite)."""
    rest = [c for c in itertools.product(*GRID) if c not in CORNERS]
    assert len(rest) == 81 - 16
    for case in rest:
        _grid_run("HF", *case, solver="rosenbrock")


@pytest.mark.parametrize("valve", VALVE_MODELS)
def test_default_solvers_complete_the_corners_of_the_robustness_grid(valve):
    """CVODES / IDAS at the grid's 16 corners, every law, in the default suite (the
    whole 3^4 grid per law is tests/test_robustness.py, marked slow): the run
    completes, stays physical (current within i_rated, the stroke within a few mm
    of its stops) and is not flagged invalid."""
    p = EHAParams()
    for case in CORNERS:
        res = _grid_run(valve, *case)
        assert np.max(np.abs(res["i"])) <= p.i_rated * (1 + 1e-9), case
        assert p.x_min - 5e-3 < np.min(res["x"]) and np.max(res["x"]) < p.x_max + 5e-3, case
        assert res.valid, (case, res.invalid)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_rosenbrock_jit_same_trajectory_and_no_counters():
    e = EHA("C5", mass=302.0)
    vm = e.simulate(SC, t_end=0.25, solver="rosenbrock")
    jit = e.simulate(SC, t_end=0.25, solver="rosenbrock", jit=True)
    assert jit.stats["jit"] and not vm.stats["jit"]
    np.testing.assert_allclose(jit["x"], vm["x"], rtol=0, atol=1e-12)
    assert vm.stats["nsteps"] > 0 and jit.stats["nsteps"] is None


@pytest.mark.parametrize("valve", ["linear", "A", "C5", "HF"])
def test_rosenbrock_completes_the_compressible_one_factor_grid(valve):
    p = EHAParams()
    levels = dict(mass=(0.1, 100), fric=(0, 2), kp=(0.5, 2), psr=(0.5, 1.5))
    cases = [{}] + [{k: v} for k, vs in levels.items() for v in vs]
    for case in cases:
        f = case.get("fric", 1)
        res = EHA(
            valve,
            compressible=True,
            mass=p.mass * case.get("mass", 1),
            f_static=p.f_static * f,
            f_dynamic=p.f_dynamic * f,
            kp=p.kp * case.get("kp", 1),
        ).simulate(SC.scaled(psr=case.get("psr", 1)), solver="rosenbrock")
        assert np.all(np.isfinite(res["p12"])) and res.t[-1] == pytest.approx(1.2), case


@pytest.mark.parametrize("solver", ["auto", "fast"])
def test_a_non_finite_trajectory_is_an_error_not_a_result(solver, monkeypatch):
    """The simulator checks the integrated outputs once (the result's
    validity check then skips that pass): a NaN in any output sample raises,
    whichever solver ran, after the fast path's CVODES retry too."""
    from ehsvctl.eha import runner

    run = runner._Runner.run

    def poisoned(self, *a, **k):
        y, counters, wall = run(self, *a, **k)
        y = np.array(y)
        y[3, 500] = np.nan
        return y, counters, wall

    monkeypatch.setattr(runner._Runner, "run", poisoned)
    with pytest.raises(SimulationError, match="non-finite trajectory"):
        EHA("C5").simulate(seed_scenario(), solver=solver, jit=False)
