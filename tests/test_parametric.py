"""The parametric EHA (one graph, parameters as symbols) against plain per-point EHAs."""

import casadi as ca
import numpy as np
import pytest

import ehsvctl
from ehsvctl import EHA, seed_scenario
from ehsvctl.eha import integrators as ig
from ehsvctl.eha.parametric import EHAPoint, ParametricEHA
from ehsvctl.linear import linearize, trim

#: free parameters exercised on every law: loop, EHSV, jack, stroke (state
#: scales), play, chambers; plus the law's own
EHA_FREE = ["kp", "i_rated", "wn_sv", "x_sm", "mass", "area", "c_visc", "x_max", "beta"]
VALVE_FREE = {"HF": ["c", "lap_s", "pr", "mu", "w"], "C5": ["clk", "xss", "gpq"]}
CASES = [("C5", False), ("HF", False), ("C5", True), ("HF", True), ("C1", False), ("A", True)]


def _points(valve, n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        vals = dict(
            kp=rng.uniform(1.0, 3.0),
            i_rated=rng.uniform(0.008, 0.012),
            wn_sv=rng.uniform(600.0, 900.0),
            x_sm=rng.uniform(4e-4, 6e-4),
            mass=rng.uniform(150.0, 600.0),
            area=rng.uniform(6e-4, 8e-4),
            c_visc=rng.uniform(1e3, 4e3),
            x_max=rng.uniform(0.04, 0.06),
            beta=rng.uniform(0.8e9, 1.6e9),
        )
        if valve == "HF":
            vals.update(
                c=rng.uniform(5e-6, 7e-6),
                lap_s=rng.uniform(5e-5, 1.5e-4),
                pr=rng.uniform(0.2e6, 0.5e6),
                mu=rng.uniform(0.01, 0.015),
                w=rng.uniform(3e-3, 4e-3),
            )
        else:
            vals.update(
                clk=rng.uniform(2e-13, 2e-12),
                xss=rng.uniform(0.8e-4, 1.2e-4),
                gpq=rng.uniform(6e11, 9e11),
            )
        yield vals


def _model(valve, compressible):
    free = EHA_FREE + VALVE_FREE.get(valve, VALVE_FREE["C5"])
    return ParametricEHA(EHA(valve, compressible=compressible), free)


def _plain(valve, compressible, vals):
    fields = ehsvctl.EHAParams.__dataclass_fields__
    ev = {k: v for k, v in vals.items() if k in fields}
    vv = {k: v for k, v in vals.items() if k not in fields}
    return EHA(valve, compressible=compressible, valve_params=vv, **ev)


def _funcs(m):
    """rhs, algebraic residual, outputs and their Jacobians as one Function."""
    args = [m.x, m.z, m.u, m.p]
    outs = [m.ode, m.alg, ca.vertcat(*m.outputs.values())]
    outs += [ca.jacobian(e, v) for e in outs for v in (m.x, m.z, m.u)]
    return ca.Function("all", args, outs)


@pytest.mark.parametrize("valve, compressible", CASES)
def test_graph_equals_the_per_point_graph(valve, compressible):
    """rhs, residuals, outputs and their AD Jacobians at random states, inputs and
    parameter points equal the plain EHA's built at that point (rounding only)."""
    pm = _model(valve, compressible)
    F = _funcs(pm.dae())
    rng = np.random.default_rng(3)
    for vals in _points(valve, 3, 1):
        plain = _plain(valve, compressible, vals)
        G = _funcs(plain.dae())
        point = pm.at(vals)
        np.testing.assert_array_equal(point.x_scale(), plain.x_scale())
        scale_fn = ca.Function("s", [pm.dae().p], [pm.dae().x_scale_expr])
        np.testing.assert_allclose(
            np.asarray(scale_fn(point.p_values)).ravel(), plain.x_scale(), rtol=1e-15
        )
        x0, z0 = plain.initial_state(0.01, 2000.0, 18e6)
        px0, pz0 = point.initial_state(0.01, 2000.0, 18e6)
        np.testing.assert_allclose(px0, x0, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(pz0, z0, rtol=1e-12)
        for _ in range(20):
            x = x0 + 0.3 * rng.normal(size=x0.size)
            z = z0 * (1 + 0.05 * rng.normal(size=z0.size))
            u = [rng.uniform(-0.04, 0.04), rng.uniform(-1e4, 1e4), rng.uniform(5e6, 2.5e7)]
            a = [np.asarray(o) for o in G(x, z, u, [])]
            b = [np.asarray(o) for o in F(x, z, u, point.p_values)]
            for A, B in zip(a, b, strict=True):
                assert np.all(np.isfinite(B))
                if A.size:
                    tol = 1e-12 * max(np.abs(A).max(), 1.0)
                    np.testing.assert_allclose(B, A, rtol=1e-12, atol=tol)


@pytest.mark.parametrize("valve, compressible", CASES[:4])
def test_trajectories_equal_the_per_point_model(valve, compressible):
    """Seed bench at the same (tight) solver settings: <= 1e-9 of each signal's peak.

    At the default rtol = 1e-5 the two agree to the solver's own error instead
    (docs/study.md): a one-ulp difference in a Jacobian entry changes CVODES's
    step sequence."""
    pm = _model(valve, compressible)
    opts = dict(rtol=1e-12, atol=1e-14, max_num_steps=200000)
    for vals in _points(valve, 1, 7):
        a = _plain(valve, compressible, vals).simulate(seed_scenario(), **opts)
        b = pm.simulate(vals, seed_scenario(), **opts)
        for s in ("x", "v", "xs", "p12", "i"):
            err = np.max(np.abs(b[s] - a[s])) / np.max(np.abs(a[s]))
            assert err <= 1e-9, (s, err)


def test_one_build_serves_every_point():
    pm = ParametricEHA(EHA("C5"), ["mass", "kp", "clk"])
    first = pm.simulate(dict(mass=200.0), seed_scenario())
    n_cached = len(ig._CACHE)
    assert first.stats["build_time"] > 0
    runs = [pm.simulate(dict(mass=m, kp=k), seed_scenario()) for m, k in ((400, 1.5), (550, 2.5))]
    assert all(r.stats["build_time"] == 0 for r in runs)
    assert len(ig._CACHE) == n_cached
    # the parameters act: heavier and slower loop lags behind the command
    assert runs[0]["x"][100] != first["x"][100]
    assert isinstance(pm.at(mass=400.0), EHAPoint) and pm.at().params.mass == 300.0


@pytest.mark.parametrize("solver", ["auto", "fast"])
def test_a_result_keeps_its_values_after_the_next_run(solver):
    """The integrators and the output map run through persistent buffers: every
    signal of a result is its own memory, untouched by the next point's run."""
    pm = ParametricEHA(EHA("C5"), ["mass"])
    a = pm.simulate(dict(mass=200.0), seed_scenario(), solver=solver)
    kept = {n: np.array(v) for n, v in a.signals.items()}
    b = pm.simulate(dict(mass=550.0), seed_scenario(), solver=solver)
    assert not np.array_equal(a["x"], b["x"])
    for n, v in a.signals.items():
        np.testing.assert_array_equal(v, kept[n], err_msg=n)
        assert not np.shares_memory(v, b[n]), n
    t = np.array(b.t)
    a.t[:] = -1.0  # editing one result's times reaches no later result
    c = pm.simulate(dict(mass=300.0), seed_scenario(), solver=solver)
    np.testing.assert_array_equal(c.t, t)
    assert not np.shares_memory(c.t, b.t)


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_trim_and_linearize_at_points_equal_the_plain_ones(valve):
    pm = ParametricEHA(EHA(valve), ["mass", "kp", "f_static", "f_dynamic", "area"])
    for vals in (dict(mass=450.0, kp=3.0, area=6.5e-4), dict(f_static=300.0, f_dynamic=200.0)):
        point = pm.at(vals)
        plain = EHA(valve, **vals)
        for v in (0.0, 0.02):  # a stick point (viscous twin) and a moving one
            op_a = trim(plain, com=0.01, load=2000.0, v=v)
            op_b = trim(point, com=0.01, load=2000.0, v=v)
            np.testing.assert_allclose(op_b.x_scaled, op_a.x_scaled, rtol=1e-9, atol=1e-12)
            assert op_b.flags == op_a.flags
            with pytest.warns() if op_a.flags else _nowarn():
                sa = linearize(plain, op_a)
            with pytest.warns() if op_b.flags else _nowarn():
                sb = linearize(point, op_b)
            for M in ("A", "B", "C", "D"):
                Ma, Mb = getattr(sa, M), getattr(sb, M)
                np.testing.assert_allclose(Mb, Ma, rtol=1e-8, atol=1e-9 * np.abs(Ma).max())
    other = pm.at(mass=500.0)
    with pytest.raises(ValueError, match="other parameter values"):
        linearize(other, op_b)


class _nowarn:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.parametrize(
    "free, words",
    [
        (["masss"], "unknown parameter 'masss'"),
        (["compressible"], "structure"),
        (["mass", "mass"], "twice"),
        (["valve.mass"], "is a eha field"),
    ],
)
def test_bad_free_names(free, words):
    with pytest.raises(ValueError, match=words):
        ParametricEHA(EHA("C5"), free)


def test_bad_point_values_name_the_parameter():
    pm = ParametricEHA(EHA("HF"), ["mass", "lap_s", "f_dynamic"])
    with pytest.raises(ValueError, match="not free"):
        pm.at(kp=3.0)
    with pytest.raises(ValueError, match="mass"):
        pm.at(mass=-1.0)
    with pytest.raises(ValueError, match="f_dynamic"):
        pm.at(f_dynamic=1e4)  # above f_static
    with pytest.raises(ValueError, match="lap_s"):
        pm.at(lap_s=1e-3)  # beyond the spool travel
    assert pm.values(mass=200.0) == dict(mass=200.0, lap_s=1e-4, f_dynamic=300.0)


def test_parameters_can_switch_between_segments():
    """A value switching at a segment boundary (a fault onset) acts from there on:
    the trajectory equals the constant-value run before it and departs after."""
    pm = ParametricEHA(EHA("C5"), ["clk"])
    sc = seed_scenario()  # segments start at 0, 0.2, 0.3, 0.35, 0.45, 0.75 s
    n = len(sc.switch_times) + 1
    pt = pm.at()
    nominal = pt.simulate(sc)
    P = np.tile(pt.p_values, (n, 1))
    same = ehsvctl.eha.simulate(pt, sc, segment_params=P)
    np.testing.assert_array_equal(same["x"], nominal["x"])
    P[3:] = 2e-12  # ten-fold leakage from 0.35 s (the supply drop) on
    worn = ehsvctl.eha.simulate(pt, sc, segment_params=P)
    before = nominal.t < 0.35 - 1e-9
    np.testing.assert_array_equal(worn["x"][before], nominal["x"][before])
    after = nominal.t > 0.4
    assert np.max(np.abs(worn["x"][after] - nominal["x"][after])) > 1e-5
    # the leakier valve holds the opposing load with more droop during the drop
    drop = (nominal.t > 0.4) & (nominal.t < 0.45)
    assert np.mean(worn["x"][drop]) < np.mean(nominal["x"][drop])
    with pytest.raises(ValueError, match="segment_params"):
        ehsvctl.eha.simulate(pt, sc, segment_params=P[:2])


def test_stick_point_of_a_model_with_fixed_friction_uses_a_sibling_model():
    """Linearising a parametric point at a stick point takes the viscous twin: a
    point of one sibling model (friction fixed at 0), equal to the plain result."""
    pm = ParametricEHA(EHA("C5"), ["mass"])
    for mass in (200.0, 500.0):
        point, plain = pm.at(mass=mass), EHA("C5", mass=mass)
        with pytest.warns(ehsvctl.LinearizationWarning):
            sb = linearize(point, trim(point, com=0.01))
        with pytest.warns(ehsvctl.LinearizationWarning):
            sa = linearize(plain, trim(plain, com=0.01))
        np.testing.assert_allclose(sb.A, sa.A, rtol=1e-8, atol=1e-9 * np.abs(sa.A).max())
    assert len(pm._siblings) == 1
