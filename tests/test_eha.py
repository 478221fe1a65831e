"""EHA components, CasADi graph and simulator against hand calculations."""

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

import ehsvctl
from ehsvctl import EHA, EHAParams, Scenario, SimulationError, seed_scenario
from ehsvctl.eha import components as cp
from ehsvctl.eha.results import COLUMNS

P = EHAParams()
#: every law rigid, and compressible where it has a flow form to drive the chambers
LAW_MODES = [(v, False) for v in ehsvctl.VALVE_MODELS] + [
    (v, True) for v in ehsvctl.valves.FLOW_FORM_MODELS
]


# -- smooth primitives ------------------------------------------------------------
def test_smooth_primitives_exact_away_from_corners_and_finite_everywhere():
    u = np.array([-1.0, -0.05, 0.05, 1.0])  # |u| / w >= 50: rounding < w e^-50
    w = 1e-3
    np.testing.assert_allclose(cp.softplus(u, w), np.maximum(u, 0.0), atol=1e-12)
    np.testing.assert_allclose(cp.smooth_sat(u, 0.5, w), np.clip(u, -0.5, 0.5), atol=1e-12)
    np.testing.assert_allclose(cp.dead_zone(u, 0.5, w), u - np.clip(u, -0.5, 0.5), atol=1e-12)
    # the corner rounding is w ln 2 at the corner itself
    assert cp.softplus(0.0, w) == pytest.approx(w * np.log(2.0))
    x = ca.SX.sym("x")
    for expr in (cp.softplus(x, w), cp.smooth_sat(x, 0.5, w), cp.dead_zone(x, 0.5, w)):
        f = ca.Function("f", [x], [expr, ca.jacobian(expr, x)])
        for val in (-1e300, -0.5, 0.0, 0.5, 1e300):
            out = [float(o) for o in f(val)]
            assert all(np.isfinite(out)), (expr, val, out)
    # derivative of softplus at its corner is exactly 1/2 (not the 0.5 of a kink by luck)
    f = ca.Function("f", [x], [ca.jacobian(cp.softplus(x, w), x)])
    assert float(f(0.0)) == pytest.approx(0.5)
    assert float(f(1e-6)) == pytest.approx(1 / (1 + np.exp(-1e-3)), rel=1e-9)


# -- servo-amplifier ---------------------------------------------------------------
def test_control_current_linear_then_saturated_at_rated_current():
    err = np.array([-0.1, -1e-3, 0.0, 1e-3, 0.1])
    i = cp.control_current(err, P)
    np.testing.assert_allclose(i[1:4], P.kp * err[1:4], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(i[[0, 4]], [-P.i_rated, P.i_rated], rtol=1e-12)
    # saturation begins at kp * err = i_rated, i.e. 5 mm error
    assert P.i_rated / P.kp == pytest.approx(5e-3)


# -- EHSV ----------------------------------------------------------------------------
def test_open_loop_steady_spool_equals_k_sv_times_current():
    eha = EHA("C5")
    m = eha.dae(loop="open")
    assert m.input_names == ("err", "load", "psr")
    F = ca.integrator("F", "cvodes", m.dae_dict(), 0.0, np.array([0.2]), {})
    x0, _ = eha.initial_state()
    for err in (1e-3, -2e-3):
        xf = np.asarray(F(x0=x0, u=[err, 0.0, 20e6])["xf"]).ravel() * m.x_scale
        i = P.kp * err
        assert xf[m.state_names.index("i_f")] == pytest.approx(i, rel=1e-6)
        assert xf[m.state_names.index("xs")] == pytest.approx(P.k_sv * i, rel=1e-6)
    assert P.k_sv == pytest.approx(P.x_sm / P.i_rated)


def test_spool_stays_within_end_of_travel():
    res = EHA("C5").simulate(seed_scenario())
    assert np.max(np.abs(res["xs"])) <= P.x_sm * 1.001
    # ... and reaches it during the saturated runs (the rated opening is used)
    assert np.max(np.abs(res["xs"])) >= 0.99 * P.x_sm
    assert np.max(np.abs(res["i"])) <= P.i_rated * (1 + 1e-9)


def test_ehsv_third_order_step_response_matches_its_transfer_function():
    """Spool response to a small current step vs the analytic 3rd-order model."""
    import control

    eha = EHA("C5")
    m = eha.dae(loop="open")
    t = np.linspace(0, 0.02, 201)
    F = ca.integrator("F", "cvodes", m.dae_dict(), 0.0, t, {"reltol": 1e-9, "abstol": 1e-12})
    x0, _ = eha.initial_state()
    err = 1e-3
    xs = np.asarray(F(x0=x0, u=[err, 0.0, 20e6])["xf"])[m.state_names.index("xs")]
    xs = xs * m.x_scale[m.state_names.index("xs")]
    wn, z, tau = P.wn_sv, P.zeta_sv, P.tau_tm
    G = control.tf([P.k_sv * wn**2], np.polymul([tau, 1], [1, 2 * z * wn, wn**2]))
    _, ref = control.step_response(G * P.kp * err, t)
    np.testing.assert_allclose(xs, ref, atol=1e-4 * P.k_sv * P.kp * err)


# -- jack mechanics ------------------------------------------------------------------
def test_dry_friction_sticks_below_static_level_and_slips_above():
    f = lambda v: float(cp.friction_force(v, P))
    # steady sliding under 0.9 F_s: only the regularisation creep, a few v_eps
    v_stick = brentq(lambda v: f(v) - 0.9 * P.f_static, 0.0, 10 * P.v_eps)
    assert v_stick < 3 * P.v_eps
    # above F_s no steady velocity below the Stribeck velocity: it breaks away
    v = np.linspace(0.0, P.v_stribeck, 2001)
    assert np.all(cp.friction_force(v, P) < 1.1 * P.f_static)
    v_slip = brentq(lambda v: f(v) - 1.1 * P.f_static, P.v_stribeck, 10.0)
    assert v_slip == pytest.approx((1.1 * P.f_static - P.f_dynamic) / P.c_visc, rel=1e-3)
    # distinct static and dynamic levels, odd in v
    assert max(cp.friction_force(v, P)) == pytest.approx(P.f_static, rel=0.01)
    assert f(-0.05) == pytest.approx(-f(0.05))


def test_end_stops_zero_inside_stroke_stiff_outside():
    x = np.array([P.x_min + 1e-3, 0.0, P.x_max - 1e-3])
    np.testing.assert_allclose(cp.end_stop_force(x, 0.0 * x, P), 0.0, atol=1e-6)
    pen = 1e-3
    assert float(cp.end_stop_force(P.x_max + pen, 0.0, P)) == pytest.approx(
        P.k_stop * pen, rel=1e-3
    )
    assert float(cp.end_stop_force(P.x_min - pen, 0.0, P)) == pytest.approx(
        -P.k_stop * pen, rel=1e-3
    )
    # contact damping only in contact
    assert float(cp.end_stop_force(P.x_max + pen, 0.1, P)) == pytest.approx(
        P.k_stop * pen + P.c_stop * 0.1, rel=1e-3
    )


def test_backlash_load_side_lags_inside_the_play():
    # inside the play the load side does not move; outside it takes up at 1/tau
    assert abs(float(cp.backlash_rate(0.0, 0.0, P))) < 1e-3 * P.backlash / P.tau_backlash
    d = 2 * P.backlash
    assert float(cp.backlash_rate(d, 0.0, P)) == pytest.approx(
        (d - P.backlash) / P.tau_backlash, rel=1e-4
    )
    res = EHA("C5").simulate(seed_scenario(), t_end=0.3)
    gap = res["x"] - res["x_load"]
    assert np.max(np.abs(gap)) < P.backlash + 0.3 * P.tau_backlash + 2e-5
    assert np.max(np.abs(gap)) > 0.9 * P.backlash  # the play is taken up


# -- force balance, stall and no-load velocity -----------------------------------------
def _stall_run(valve, load):
    eha = EHA(valve, f_static=0.0, f_dynamic=0.0)
    sc = Scenario(
        com=[(0.0, 0.04)], load=[(0.0, 0.0), (0.05, load)], psr=[(0.0, 20e6)], t_end=0.2, x0=0.0
    )
    return eha.simulate(sc, dt=5e-4)


@pytest.mark.parametrize(
    "valve, stall",
    [
        ("C2", 7.05e-4 * 20e6),  # P12 saturates at P_SR
        ("C5", 7.05e-4 * 20e6 * 5e-4 / (5e-4 + 7.4e11 * 2e-13 * 1e-4)),  # eq (4), x_S = x_SM
    ],
)
def test_stall_force_balance_at_full_opening(valve, stall):
    """At x_S = x_SM and zero flow, A P12 equals the hand stall load; loads 3 %
    below/above it push the jack forward/backward (spool held at x_SM)."""
    v_law = ehsvctl.valve(valve)
    assert float(P.area * v_law.p12(P.x_sm, 0.0, 20e6)) == pytest.approx(stall, rel=1e-9)
    below, above = _stall_run(valve, 0.97 * stall), _stall_run(valve, 1.03 * stall)
    assert np.all(below["v"][below.t > 0.15] > 0)
    assert np.all(np.abs(above["xs"][above.t > 0.06]) > 0.99 * P.x_sm)
    if valve == "C5":
        # flow-dependent law: the jack settles to a slow backward velocity
        assert np.all(above["v"][above.t > 0.15] < 0)
        assert np.max(np.abs(above["v"][above.t > 0.15])) < 0.02
    else:
        # C2 saturates independently of flow: constant net force (A P_SR - F_R),
        # so m dv/dt = -0.03 stall - c v while P12 stays at P_SR
        k = np.searchsorted(above.t, [0.1, 0.11])
        acc = np.diff(above["v"][k])[0] / np.diff(above.t[k])[0]
        v_mid = above["v"][k].mean()
        assert above["p12"][k[0]] == pytest.approx(20e6, rel=1e-9)
        assert P.mass * acc == pytest.approx(-0.03 * stall - P.c_visc * v_mid, rel=0.02)


def test_no_load_velocity_from_the_c5_inverse_law():
    """Plateau velocity of the unloaded run = C5 flow at the simulated opening.

    A v = (x_S - P12 (|x_S| + G_PQ C_Lk x_SS) / P_SR) P_SR / (G_PQ x_SS), with
    P12 = (F_d + c v) / A at steady sliding: linear in v, solved by hand.
    """
    res = EHA("C5").simulate(seed_scenario(), t_end=0.2)
    k = np.searchsorted(res.t, 0.05)
    xs, v = res["xs"][k], res["v"][k]
    vp = ehsvctl.valve("C5").params
    den = abs(xs) + vp.gpq * vp.clk * vp.xss
    g = 20e6 / (vp.gpq * vp.xss)  # flow per equivalent opening
    # A v = g (xs - (Fd + c v) den / (A P_SR))
    a_coef = P.area + g * P.c_visc * den / (P.area * 20e6)
    v_hand = g * (xs - P.f_dynamic * den / (P.area * 20e6)) / a_coef
    assert v == pytest.approx(v_hand, rel=2e-3)
    assert 0.15 < v < 0.19  # ~ G_Q x_SM / A = 0.19 m/s


def test_unloaded_run_settles_before_the_load_arrives():
    res = EHA("C5").simulate(seed_scenario(), t_end=0.2)
    assert res["x"][-1] == pytest.approx(0.02, abs=2e-4)
    assert np.max(res["x"]) < 0.0205


# -- HF through IDAS ----------------------------------------------------------------------
def test_hf_dae_keeps_algebraic_ports_consistent():
    eha = EHA("HF")
    assert eha.implicit
    m = eha.dae()
    assert m.alg_names == ("z1", "z2") and m.z.numel() == 2
    res = eha.simulate(seed_scenario(), t_end=0.5)
    assert res.stats["solver"] == "idas"
    # P12 from IDAS equals the valve's closed form at the simulated (x_S, A v, P_SR)
    p12 = eha.valve.p12(res["xs"], P.area * res["v"], res["psr"])
    np.testing.assert_allclose(res["p12"], p12, atol=2e-3 * 20e6)


# -- model graph and result API -----------------------------------------------------------
def test_dae_names_scales_and_outputs():
    eha = EHA("C5")
    m = eha.dae()
    assert m.state_names == ("i_f", "xs", "vs", "x", "v", "x_load")
    assert m.input_names == ("com", "load", "psr")
    assert m.x.numel() == 6 and m.u.numel() == 3 and m.z.numel() == 0
    assert {"x", "v", "xs", "p12", "q", "i"} <= set(m.outputs)
    assert m.x_scale.shape == (6,)
    mc = EHA("C5", compressible=True).dae()
    assert mc.state_names[-2:] == ("p1", "p2") and tuple(mc.x_scale[-2:]) == (1e7, 1e7)
    mh = EHA("HF", compressible=True).dae()
    assert mh.state_names[-2:] == ("p1", "p2") and mh.z.numel() == 0


@pytest.mark.parametrize("valve, compressible", LAW_MODES)
def test_dae_has_one_algebraic_residual_per_algebraic_unknown(valve, compressible):
    """An index-1 DAE: alg has z's shape, empty where the law is explicit or the
    chambers are states (what ``EHADae.function`` returns beside the ode)."""
    m = EHA(valve, compressible=compressible).dae()
    assert m.alg.shape == m.z.shape
    assert isinstance(m.alg_names, tuple) and len(m.alg_names) == m.z.numel()
    f = m.function()
    assert f.size_out("alg") == f.size_in("z") == m.z.shape
    assert (m.z.numel() > 0) == (valve == "HF" and not compressible)


def test_a_valve_law_instance_with_valve_params_is_that_law_changed():
    """EHA(law, valve_params=...) keeps the law's class and its other parameters and
    equals the EHA built from the law's name with the same change."""
    law = ehsvctl.valve("C5", clk=4e-13)
    eha = EHA(law, valve_params={"xss": 1.2e-4})
    assert type(eha.valve) is type(law)
    assert eha.valve.params.xss == 1.2e-4 and eha.valve.params.clk == 4e-13
    assert law.params.xss != 1.2e-4  # the given law itself is untouched
    same = EHA("C5", valve_params={"xss": 1.2e-4, "clk": 4e-13})
    assert eha.valve.params == same.valve.params
    args = (2e-4, 0.02, 2e7)
    assert float(eha.valve.p12(*args)) == float(same.valve.p12(*args))


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_dae_in_mx_symbols_is_the_sx_graph(valve):
    """``dae(sym=ca.MX)`` builds the graph in MX (what an MX user embeds it in) and
    it is the SX graph: the same right-hand sides at a state, input and load."""
    eha = EHA(valve)
    sx, mx = eha.dae("closed", ca.SX), eha.dae("closed", ca.MX)
    assert isinstance(mx.x, ca.MX) and isinstance(mx.ode, ca.MX)
    assert isinstance(sx.x, ca.SX)
    x = eha.initial_state(0.01, 2e3, 20e6)[0] + 0.01
    z = np.zeros(sx.z.numel()) if sx.z.numel() == 0 else np.full(sx.z.numel(), 1e7)
    u = [0.012, 2e3, 20e6]
    vals = []
    for m in (sx, mx):
        f = ca.Function("f", [m.x, m.z, m.u], [m.ode, m.alg])
        vals.append([np.asarray(r) for r in f(x, z, u)])
    for a, b in zip(*vals, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)


def test_simulate_result_columns_stats_and_plot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    res = EHA("C5").simulate(seed_scenario(), t_end=0.4, dt=2e-3)
    df = res.to_pandas()
    assert (
        tuple(df.columns)
        == COLUMNS
        == ("t", "com", "x", "v", "xs", "p12", "q", "i", "psr", "load")
    )
    assert len(df) == 201 and np.all(np.isfinite(df.to_numpy()))
    assert "x_load" in res.to_pandas(extra=True).columns
    np.testing.assert_allclose(res["q"], P.area * res["v"], rtol=1e-12)
    assert res.x is res["x"]
    assert res.stats["solver"] == "cvodes" and res.stats["nsteps"] > 0
    assert res.stats["n_segments"] == 4 and res.stats["wall_time"] > 0
    fig = res.plot()
    fig.savefig(tmp_path / "r.png", dpi=50)
    assert (tmp_path / "r.png").stat().st_size > 0
    with pytest.raises(KeyError, match="available"):
        res["nope"]


def test_integrators_are_cached_between_runs():
    eha = EHA("C5", mass=321.0)
    first = eha.simulate(seed_scenario())
    again = eha.simulate(seed_scenario())
    assert first.stats["build_time"] > 0 and again.stats["build_time"] == 0
    np.testing.assert_array_equal(first["x"], again["x"])
    ehsvctl.eha.clear_cache()
    cold = EHA("C5", mass=321.0).simulate(seed_scenario())
    assert cold.stats["build_time"] > 0
    np.testing.assert_array_equal(first["x"], cold["x"])


def test_the_cache_tells_parameter_sets_apart():
    """Two actuators with the same law and scenario but another loop gain must not
    share a cached integrator: the stiffer loop (kp 4 vs 2 A/m) follows the command
    closer once the current leaves saturation, and its run equals a cold build of its
    own parameters."""
    sc = seed_scenario()
    ehsvctl.eha.clear_cache()  # from a known state (a process may have run this test)
    soft = EHA("C5", mass=321.0).simulate(sc, t_end=0.2)
    stiff = EHA("C5", mass=321.0, kp=4.0).simulate(sc, t_end=0.2)
    assert stiff.stats["build_time"] > 0  # its own integrator, not the soft one's
    lag = lambda r: np.mean(np.abs(r["com"] - r["x"]))
    assert lag(stiff) < lag(soft)
    assert np.max(np.abs(stiff["x"] - soft["x"])) > 1e-4  # 0.1 mm: not solver noise
    ehsvctl.eha.clear_cache()
    cold = EHA("C5", mass=321.0, kp=4.0).simulate(sc, t_end=0.2)
    np.testing.assert_array_equal(stiff["x"], cold["x"])


# -- bad input and failures ---------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(valve="C9"), "unknown valve model"),
        (dict(valve="C5", mass=-1.0), "mass"),
        # the whole message: the key, whose it is, and what is allowed
        (
            dict(valve="C5", masss=1.0),
            r"^unknown parameter\(s\) masss for EHA; allowed: air_fraction, area, ",
        ),
        (dict(valve="C5", f_static=100.0, f_dynamic=200.0), "f_dynamic"),
        (dict(valve="C5", x_min=0.01), "stroke"),
        (dict(valve="C1", compressible=True), "no flow form"),
        (dict(valve="C3", compressible=True), "no flow form"),
        (dict(valve="C5", compressible="yes"), "boolean"),
        (dict(valve="C5", params={"mass": 300.0}), r"^EHA params must be EHAParams, got dict$"),
    ],
)
def test_bad_parameters_raise_valueerror(kwargs, words):
    with pytest.raises(ValueError, match=words):
        EHA(**kwargs)


@pytest.mark.parametrize(
    "opts, words",
    [
        (dict(dt=0.0), "dt"),
        (dict(t_end=-1.0), "t_end"),
        (dict(rtoll=1e-3), "unknown simulate"),
        (dict(rtol=0.0), "rtol"),
        (dict(atol=float("nan")), "atol"),
        (dict(max_num_steps=0), "max_num_steps"),
        (dict(jit="yes"), "jit"),
    ],
)
def test_bad_simulate_arguments(opts, words):
    with pytest.raises(ValueError, match=words):
        EHA("C5").simulate(seed_scenario(), **opts)


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_solver_failure_names_model_time_and_message(valve):
    with pytest.raises(SimulationError) as info:
        EHA(valve).simulate(seed_scenario(), max_num_steps=5)
    text = str(info.value)
    assert f"model {valve}" in text
    assert "failed at t = " in text and "unknown" not in text.split("failed at t = ")[1][:8]
    assert ("CVODES" if valve == "C5" else "IDAS") in text
    assert "TOO_MUCH_WORK" in text
    assert isinstance(info.value, RuntimeError)


def test_params_toml_round_trip_and_errors(tmp_path):
    p = EHAParams(mass=123.0, compressible=True)
    path = tmp_path / "eha.toml"
    p.to_toml(path)
    assert EHAParams.from_toml(path) == p
    eha = EHA("C5", params=EHAParams.from_toml(path), kp=3.0)
    assert eha.params.mass == 123.0 and eha.params.kp == 3.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[eha]\nmass = 'heavy'\n")
    with pytest.raises(ValueError, match="mass"):
        EHAParams.from_toml(bad)
    bad.write_text("[eha\n")
    with pytest.raises(ValueError, match="malformed TOML"):
        EHAParams.from_toml(bad)


def test_cli_params_show_and_bad_file(tmp_path, capsys):
    from ehsvctl.cli import main

    with pytest.raises(SystemExit) as ex:
        main(["params", "--show"])
    assert ex.value.code == 0
    out = capsys.readouterr().out
    assert "kp" in out and "7.05e-04" not in out and "0.000705" in out and "seed" in out
    save = tmp_path / "p.toml"
    with pytest.raises(SystemExit) as ex:
        main(["params", "--save", str(save)])
    assert ex.value.code == 0 and EHAParams.from_toml(save) == EHAParams()
    with pytest.raises(SystemExit) as ex:
        main(["params", "--save", str(save)])
    assert ex.value.code == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[eha]\nkp = -2\n")
    capsys.readouterr()
    with pytest.raises(SystemExit) as ex:
        main(["params", "--file", str(bad)])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and len(err.strip().splitlines()) == 1 and "kp" in err


# -- compressible chambers: hydraulic resonance -----------------------------------------------
@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_compressible_mode_shows_the_hydraulic_resonance(valve):
    """Valve at null (tiny loop gain), jack at mid-stroke, load step: the jack
    rings at wn_h = sqrt(4 beta A^2 / (V m)), V = total chamber volume."""
    eha = EHA(valve, compressible=True, f_static=0.0, f_dynamic=0.0, c_visc=0.0, kp=1e-6)
    p = eha.params
    sc = Scenario(
        com=[(0.0, 0.0)], load=[(0.0, 0.0), (0.01, 2000.0)], psr=[(0.0, 20e6)], t_end=0.25
    )
    dt = 2e-5
    res = eha.simulate(sc, dt=dt)
    vol = 2 * p.v_dead + p.area * (p.x_max - p.x_min)
    f_h = np.sqrt(4 * p.beta * p.area**2 / (vol * p.mass)) / (2 * np.pi)
    sel = res.t > 0.012
    t, v = res.t[sel], res["v"][sel]
    v = v - np.polyval(np.polyfit(t, v, 3), t)
    n = len(v)
    spec = np.abs(np.fft.rfft(v * np.hanning(n), 32 * n))
    f = np.fft.rfftfreq(32 * n, dt)
    assert f[np.argmax(spec)] == pytest.approx(f_h, rel=0.03)
    # incompressible: no such ringing, the velocity settles monotonically to the drift
    inc = EHA(valve, f_static=0.0, f_dynamic=0.0, c_visc=0.0, kp=1e-6).simulate(sc, dt=dt)
    vi = inc["v"][inc.t > 0.02]
    assert np.ptp(vi) < 0.05 * np.ptp(res["v"][res.t > 0.02])


# -- JIT ----------------------------------------------------------------------------------------
def test_jit_gives_the_same_trajectory():
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    sc = seed_scenario()
    vm = EHA("C5", mass=301.0).simulate(sc, t_end=0.1)
    jit = EHA("C5", mass=301.0).simulate(sc, t_end=0.1, jit=True)
    assert jit.stats["jit"] and not vm.stats["jit"]
    np.testing.assert_allclose(jit["x"], vm["x"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("solver", ["auto", "rosenbrock"])
def test_jit_without_compiler_falls_back_with_one_warning(tmp_path, solver):
    import subprocess
    import sys

    code = (
        "import warnings, ehsvctl\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        f"    r = ehsvctl.EHA('C5').simulate(t_end=0.4, jit=True, solver={solver!r})\n"
        "msgs = [str(x.message) for x in w if 'JIT' in str(x.message)]\n"
        "print(len(msgs), r.stats['jit'], r.t[-1])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PATH": str(tmp_path), "HOME": str(tmp_path)},
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-3:] == ["1", "False", "0.4"]


@pytest.mark.parametrize("valve, compressible", LAW_MODES)
def test_rest_state_stays_at_rest(valve, compressible):
    """Command equal to the initial position, no load: the initial state is an
    exact equilibrium (valve at null, P12 = 0), so nothing moves."""
    sc = Scenario(com=[(0.0, 0.01)], load=[(0.0, 0.0)], psr=[(0.0, 20e6)], t_end=0.2, x0=0.01)
    res = EHA(valve, compressible=compressible).simulate(sc)
    assert np.max(np.abs(res["x"] - 0.01)) < 1e-12
    assert np.max(np.abs(res["v"])) < 1e-12 and np.max(np.abs(res["p12"])) < 1e-3


def test_compressible_initial_pressures_balance_the_initial_load():
    sc = Scenario(com=[(0.0, 0.0)], load=[(0.0, 3000.0)], psr=[(0.0, 20e6)], t_end=0.05)
    res = EHA("HF", compressible=True).simulate(sc)
    assert res["p12"][0] == pytest.approx(3000.0 / P.area, rel=1e-9)
    pr = ehsvctl.valve("HF").params.pr
    # symmetric valve at null: mean port pressure midway between supply and return
    assert 0.5 * (res["p1"][0] + res["p2"][0]) == pytest.approx(pr + 10e6, rel=1e-3)


def test_results_do_not_share_arrays_with_the_cache():
    eha = EHA("C5")
    first = eha.simulate(seed_scenario(), t_end=0.3)
    first["com"][:] = 99.0
    first["x"][:] = 99.0
    again = eha.simulate(seed_scenario(), t_end=0.3)
    assert again["com"][0] == 0.02 and abs(again["x"][-1] - 0.02) < 1e-3


# -- independent integration path: tests/test_oracles.py (scipy Radau on the documented
# equations, written there without the package's components or valve laws)
