"""Exact linearisation: hand-derived entries, AD vs finite differences, flags,
and the validation of the linear model against the nonlinear simulation."""

import warnings

import casadi as ca
import control as ct
import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import (
    LinearizationWarning,
    estimate_frequency_response,
    first_harmonic,
    linearize,
    loop_transfer,
    trim,
)
from ehsvctl.linear._model import compiled
from ehsvctl.linear.figures import step_comparison

P = ehsvctl.EHAParams()
VP = ehsvctl.valve("C5").params
G = VP.gpq * VP.clk
NOFRIC = dict(f_static=0.0, f_dynamic=0.0)


def lin(eha, op, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        return linearize(eha, op, **kw)


def test_c5_entries_match_hand_derivation():
    """Eq 4 below x_SS: dP12/dx_S = P_SR/(x_SS(1+G)), dP12/dQ = -G_PQ/(1+G); jack
    row dv/dt = (A dP12 - dF_R - c dv)/m; physical units after unscaling."""
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha, load=3000.0, psr=20e6)
    sys = linearize(eha, op, units="physical")
    s = {n: k for k, n in enumerate(sys.state_labels)}
    A, B, C = sys.A, sys.B, sys.C
    kx = P.area * 20e6 / (VP.xss * (1 + G)) / P.mass
    kv = -(P.c_visc + P.area**2 * VP.gpq / (1 + G)) / P.mass
    assert A[s["v"], s["xs"]] == pytest.approx(kx, rel=1e-12)
    assert A[s["v"], s["v"]] == pytest.approx(kv, rel=1e-12)
    assert A[s["x"], s["v"]] == pytest.approx(1.0, rel=1e-12)
    assert A[s["i_f"], s["x"]] == pytest.approx(-P.kp / P.tau_tm, rel=1e-9)
    assert B[s["i_f"], 0] == pytest.approx(P.kp / P.tau_tm, rel=1e-9)
    assert B[s["v"], 1] == pytest.approx(-1 / P.mass, rel=1e-12)
    assert A[s["vs"], s["xs"]] == pytest.approx(-(P.wn_sv**2), rel=1e-9)
    y = {n: k for k, n in enumerate(sys.output_labels)}
    assert C[y["p12"], s["xs"]] == pytest.approx(20e6 / (VP.xss * (1 + G)), rel=1e-12)
    assert C[y["q"], s["v"]] == pytest.approx(P.area, rel=1e-12)
    assert sys.input_labels == ["com", "load", "psr"]
    assert sys.output_labels == ["x", "v", "xs", "p12", "i", "q"]
    assert sys.flags == ()


@pytest.mark.parametrize("law", ["C5", "C3", "HF"])
def test_ad_jacobian_matches_central_differences(law):
    """A = S (df/dx_s) S^-1 against central differences of the physical rhs at a
    smooth moving point (v = 30 mm/s: no stick, spool off every kink)."""
    eha = ehsvctl.EHA(law)
    op = trim(eha, load=2000.0, v=0.03)
    assert op.flags == ()
    sys = linearize(eha, op, units="physical")
    cm = compiled(eha, "closed")
    S = cm.x_scale

    def rhs(xphys):
        xs = xphys / S
        z = op.z_scaled
        if cm.nz:  # re-solve the algebraic port pressures
            gz = ca.Function("gz", [cm.z_sym], [cm.g(xs, cm.z_sym, op.u, op.p)])
            z = np.asarray(ca.rootfinder("rz", "newton", gz, {"abstol": 1e-14})(op.z_scaled))
        return S * np.asarray(cm.f(xs, z, op.u, op.p)).ravel()

    x0 = op.x_scaled * S
    J = np.zeros((cm.nx, cm.nx))
    for j in range(cm.nx):
        h = 1e-6 * S[j]
        e = np.zeros(cm.nx)
        e[j] = h
        J[:, j] = (rhs(x0 + e) - rhs(x0 - e)) / (2 * h)
    scale = np.abs(sys.A).max(axis=1, keepdims=True) + 1e-30
    assert np.max(np.abs(J - sys.A) / scale) < 1e-5


def test_open_loop_closes_to_the_closed_loop():
    """feedback(L, 1) from loop="open" equals com -> x of loop="closed"."""
    eha = ehsvctl.EHA("C5")
    op = trim(eha, load=1000.0, v=0.02)
    L = loop_transfer(eha, op)
    T = lin(eha, op, loop="closed")
    w = np.logspace(0, 3.5, 30)
    a = ct.feedback(L, 1)(1j * w)
    b = T[T.output_labels.index("x"), T.input_labels.index("com")](1j * w)
    assert np.max(np.abs(a - b) / np.abs(b)) < 1e-9
    assert "x_load" not in L.state_labels  # unobservable play state dropped


def test_loop_scales_linearly_with_the_servo_gain():
    """L(s; kp) = (kp/kp0) L0(s): the basis of the tuning."""
    op0 = trim(ehsvctl.EHA("C5"), load=2000.0, v=0.02)
    e3 = ehsvctl.EHA("C5", kp=3 * P.kp)
    op3 = trim(e3, load=2000.0, v=0.02)
    L0 = loop_transfer(ehsvctl.EHA("C5"), op0)
    L3 = loop_transfer(e3, op3)
    w = np.logspace(0, 3.5, 25)
    assert np.allclose(L3(1j * w), 3 * L0(1j * w), rtol=1e-8)


def test_stick_point_warns_and_friction_modes_differ():
    """At v = 0 the tanh friction slope F_s/v_eps is the 'stick' Jacobian."""
    eha = ehsvctl.EHA("C5")
    op = trim(eha, load=1000.0)
    with pytest.warns(LinearizationWarning, match="dry-friction stick"):
        visc = linearize(eha, op, units="physical")
    reg = lin(eha, op, friction="regularised", units="physical")
    k = visc.state_labels.index("v")
    kv = -(P.c_visc + P.area**2 * VP.gpq / (1 + G)) / P.mass
    assert visc.A[k, k] == pytest.approx(kv, rel=1e-12)
    assert reg.A[k, k] == pytest.approx(kv - P.f_static / P.v_eps / P.mass, rel=1e-9)
    assert "dry-friction stick" in visc.flags and visc.friction == "viscous"


def test_kink_point_warns():
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha, load=P.area * 20e6 / (1 + G))
    with pytest.warns(LinearizationWarning, match=r"C5 max\(\|x_S\|, x_SS\) corner"):
        sys = linearize(eha, op)
    assert sys.flags


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(loop="half"), "loop"),
        (dict(friction="coulomb"), "friction"),
        (dict(outputs=["x", "speed"]), "unknown output signal"),
    ],
)
def test_bad_arguments(kw, match):
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha)
    with pytest.raises(ValueError, match=match):
        linearize(eha, op, **kw)


def test_operating_point_of_another_model_is_rejected():
    op = trim(ehsvctl.EHA("C5"))
    hf = ehsvctl.EHA("HF")
    with pytest.raises(ValueError, match="does not belong to this EHA"):
        linearize(hf, op)
    with pytest.raises(ValueError, match="does not belong to this EHA"):
        estimate_frequency_response(ehsvctl.EHA("C5", compressible=True), op, [10.0], 1e-5)


def test_singular_algebraic_jacobian_is_refused_with_its_reason(monkeypatch):
    """HF's dg/dz is diagonal with strictly negative entries (each port's continuity
    falls with its own pressure), so no shipped law is singular there; a law that is
    (forced here: the solve fails) must not return a model but say why, in one line."""
    eha = ehsvctl.EHA("HF", **NOFRIC)
    op = trim(eha)
    sys = lin(eha, op)  # the real dg/dz is regular: a model comes out

    def singular(a, b):
        raise np.linalg.LinAlgError("Singular matrix")

    assert sys.nstates > 0
    monkeypatch.setattr(np.linalg, "solve", singular)
    with pytest.raises(ValueError) as exc:
        lin(eha, op)
    assert str(exc.value) == (
        "the algebraic Jacobian dg/dz is singular at this operating point; "
        "the port pressures are not locally unique"
    )


def test_first_harmonic_recovers_a_known_sine():
    t = np.linspace(0, 2, 2001)
    w = 2 * np.pi * 3
    y = 0.7 * np.sin(w * t + 0.4) + 0.1 + 0.02 * t
    X, rel = first_harmonic(t, y, w)
    assert abs(X) == pytest.approx(0.7, rel=1e-9)
    assert np.angle(X) == pytest.approx(0.4, abs=1e-9)
    assert rel < 1e-9


def test_sine_dwell_on_a_known_linear_system():
    """Estimator logic on the linear law with friction off at a null point: the
    sine-dwell FRD equals the AD Bode of the same model to solver accuracy."""
    eha = ehsvctl.EHA("linear", **NOFRIC)
    op = trim(eha)
    w = np.array([10.0, 100.0, 300.0])
    frd = estimate_frequency_response(eha, op, w, 1e-6)
    assert isinstance(frd, ct.FrequencyResponseData)
    assert frd.input_labels == ["com"] and frd.output_labels == ["x"]
    G = lin(eha, op)[0, 0]
    assert np.allclose(frd.complex.ravel(), G(1j * w), rtol=1e-5)


@pytest.mark.parametrize("law, load", [("C5", 3000.0), ("C5", -6000.0), ("HF", 3000.0)])
def test_validation_b_bode_matches_sine_dwell(law, load):
    """Issue 4 (3b): AD Bode vs nonlinear sine dwell at 6 frequencies across the band
    (5..400 rad/s; bandwidth ~50 rad/s, phase crossover ~300 rad/s), 10 um amplitude,
    within 1 dB and 5 deg.  Dry friction is off: at a hold point its tanh slope
    makes the response depend on amplitude (the stick), which is exactly what a
    linear model cannot represent; the loads put the spool off null."""
    eha = ehsvctl.EHA(law, **NOFRIC)
    op = trim(eha, load=load, psr=20e6)
    w = np.array([5.0, 20.0, 50.0, 100.0, 200.0, 400.0])
    frd = estimate_frequency_response(eha, op, w, 1e-5)
    G = lin(eha, op)[0, 0](1j * w)
    ratio = frd.complex.ravel() / G
    db = 20 * np.log10(np.abs(ratio))
    deg = np.degrees(np.angle(ratio))
    assert np.max(np.abs(db)) < 1.0
    assert np.max(np.abs(deg)) < 5.0


@pytest.mark.parametrize("law", ["C5", "HF"])
def test_validation_b_compressible_chambers(law):
    """Same check with chamber compressibility (P12 or P1, P2 as states): the oil
    spring adds the hydraulic resonance the loop's gain margin is read near."""
    eha = ehsvctl.EHA(law, compressible=True, **NOFRIC)
    op = trim(eha, load=3000.0)
    assert op["p12"] * P.area == pytest.approx(3000.0, rel=1e-9)
    w = np.array([5.0, 20.0, 50.0, 100.0, 200.0, 400.0])
    frd = estimate_frequency_response(eha, op, w, 1e-5)
    ratio = frd.complex.ravel() / lin(eha, op)[0, 0](1j * w)
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 5.0


def test_large_amplitude_shows_the_nonlinearity():
    """At 20 mm and 100 rad/s the jack is rate-limited: the linear response asks for
    |T| a w ~ 0.4 * 0.02 * 100 = 0.8 m/s, four times the no-load speed G_Q x_SM / A
    = 0.19 m/s, so the describing-function gain drops well below the small-signal
    one, which the estimator exists to show."""
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha)
    w = np.array([100.0])
    small = estimate_frequency_response(eha, op, w, 1e-5).complex.ravel()[0]
    large = estimate_frequency_response(eha, op, w, 2e-2).complex.ravel()[0]
    assert 20 * np.log10(abs(large) / abs(small)) < -1.0


@pytest.mark.parametrize("law", ["C5", "HF"])
def test_validation_a_small_step_matches_linear(law):
    """Issue 4 (3a): a 0.2 mm command step from rest (no load, friction off, which is
    an exact equilibrium) in the nonlinear simulation vs the linear step: max
    difference below 2 % of the step."""
    eha = ehsvctl.EHA(law, **NOFRIC)
    sys = lin(eha, trim(eha, com=0.0, load=0.0, psr=20e6))
    h = 2e-4
    t, yl, yn = step_comparison(eha, sys, h)
    assert np.max(np.abs(yl - yn)) < 0.02 * h
    assert yn[-1] > 0.4 * h  # it moved (HF's overlapped null makes it slow)


def test_validation_a_small_sine_in_time_domain():
    """Issue 4 (3a): the steady small-sine response of the nonlinear simulation is the
    linear one, sample by sample: |x_nl - Im(G a e^{jwt})| < 2 % of the amplitude."""
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha, load=3000.0)
    a, w = 1e-5, 80.0
    estimate_frequency_response(eha, op, [w], a)  # builds the cached integrator
    cm = compiled(eha, "closed")
    key = next(k for k in cm._sim if k[0] == "sine")
    F, grid = cm._sim[key]
    X = np.asarray(F(x0=op.x_scaled, p=np.concatenate([[a, w], op.u]))["xf"])
    x = X[cm.state_names.index("x")] * cm.x_scale[cm.state_names.index("x")]
    tau = grid[1:]
    Gjw = lin(eha, op)[0, 0](1j * w)
    xl = op["x"] + np.imag(Gjw * a * np.exp(1j * tau))
    last = tau > tau[-1] - 2 * np.pi * 2
    assert np.max(np.abs(x[last] - xl[last])) < 0.02 * a


def test_sine_dwell_with_dry_friction_moves_from_stick_to_sliding():
    """With dry friction at a hold point the nonlinear response depends on amplitude:
    a 1 um sine never leaves the tanh core (|v| << v_eps) and follows the exact
    'regularised' stick Jacobian; a 1 mm sine slides and follows the default
    viscous-only linearisation.  Both within 1 dB / 5 deg at 50 rad/s."""
    eha = ehsvctl.EHA("C5")
    op = trim(eha)
    w = np.array([50.0])
    stick = lin(eha, op, friction="regularised")[0, 0](1j * w)[0]
    slide = lin(eha, op, friction="viscous")[0, 0](1j * w)[0]
    assert 20 * np.log10(abs(slide / stick)) > 10.0  # the two models really differ
    for amp, ref in ((1e-6, stick), (1e-3, slide)):
        H = estimate_frequency_response(eha, op, w, amp).complex.ravel()[0]
        assert abs(20 * np.log10(abs(H / ref))) < 1.0
        assert abs(np.degrees(np.angle(H / ref))) < 5.0
