"""Every channel of the linearisation against the nonlinear model.

A, B, C and D (all states, inputs and outputs) are checked against central
finite differences of the nonlinear right-hand side and outputs, for C5 and HF,
rigid and compressible.  For HF with rigid chambers the port pressures are
algebraic: the finite differences re-solve them with the valve's numpy closed
form (an implementation independent of the CasADi Newton and of the implicit-
function theorem the linearisation uses).  Two sine dwells then drive channels
that cross those algebraic states in the nonlinear DAE: P_SR -> x_J and
Com -> P12.
"""

import warnings

import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import LinearizationWarning, estimate_frequency_response, linearize, trim
from ehsvctl.linear._model import compiled

P = ehsvctl.EHAParams()
NOFRIC = dict(f_static=0.0, f_dynamic=0.0)
#: typical size of each input (com [m], load [N], psr [Pa]) for steps and scaling
U_SCALE = np.array([0.05, 1e4, 2e7])


def _nonlinear(eha, cm):
    """(f, y): physical state rates and outputs of the nonlinear model at physical
    (x, u); HF's algebraic port pressures from the numpy closed form."""
    S = cm.x_scale
    names = cm.state_names

    def z_of(x, u):
        if not cm.nz:
            return np.zeros(0)
        xs, v = x[names.index("xs")], x[names.index("v")]
        z = np.asarray(eha.valve.alg_guess(xs, P.area * v, u[2]), float).ravel()
        res = np.asarray(cm.g(x / S, z, u, eha.p_values)).ravel()
        assert np.max(np.abs(res)) < 1e-9  # the closed form solves the DAE's continuity
        return z

    def f(x, u):
        return S * np.asarray(cm.f(x / S, z_of(x, u), u, eha.p_values)).ravel()

    def y(x, u):
        return np.asarray(cm.y(x / S, z_of(x, u), u, eha.p_values)).ravel()

    return f, y


def _central(fun, x, u, wrt, scale, rel=1e-6):
    """Central-difference Jacobian of fun(x, u) w.r.t. x or u, step rel * scale."""
    base = x if wrt == "x" else u
    cols = []
    for j in range(base.size):
        h = rel * scale[j]
        e = np.zeros(base.size)
        e[j] = h
        if wrt == "x":
            cols.append((fun(x + e, u) - fun(x - e, u)) / (2 * h))
        else:
            cols.append((fun(x, u + e) - fun(x, u - e)) / (2 * h))
    return np.column_stack(cols)


def _rel_err(fd, ad, row_scale_from):
    """Max entry error relative to each row's largest entry (rows of [A B] or [C D]),
    all columns in units of their typical size."""
    big = np.abs(row_scale_from).max(axis=1, keepdims=True) + 1e-300
    return float(np.max(np.abs(fd - ad) / big))


CASES = [
    ("C5", False, "closed"),
    ("C5", True, "closed"),
    ("HF", False, "closed"),
    ("HF", True, "closed"),
    ("HF", False, "open"),
]


@pytest.mark.parametrize("law, compressible, loop", CASES)
def test_all_channels_match_central_differences(law, compressible, loop):
    """A, B, C, D of ``linearize`` = central differences of the nonlinear model at a
    smooth moving point (30 mm/s against 2 kN: no stick, spool off every kink)."""
    eha = ehsvctl.EHA(law, compressible=compressible)
    op = trim(eha, load=2000.0, v=0.03)
    assert op.flags == ()
    sys = linearize(eha, op, loop=loop, units="physical")
    cm = compiled(eha, loop)
    f, y = _nonlinear(eha, cm)
    x0 = op.x_scaled * cm.x_scale
    u0 = np.array(op.u, float)
    if loop == "open":
        u0[0] = op.com - op.outputs["x"]
    # the operating point is an equilibrium of the moving jack (only x advances)
    rates = f(x0, u0)
    ix = cm.state_names.index("x")
    assert rates[ix] == pytest.approx(0.03, rel=1e-9)
    assert np.max(np.abs(np.delete(rates, [ix, cm.state_names.index("x_load")]))) < 1e-6

    S = cm.x_scale
    A = _central(f, x0, u0, "x", S) * S[None, :]
    B = _central(f, x0, u0, "u", U_SCALE) * U_SCALE[None, :]
    C = _central(y, x0, u0, "x", S) * S[None, :]
    D = _central(y, x0, u0, "u", U_SCALE) * U_SCALE[None, :]
    AB = np.hstack([sys.A * S[None, :], sys.B * U_SCALE[None, :]])
    CD = np.hstack([sys.C * S[None, :], sys.D * U_SCALE[None, :]])
    assert _rel_err(np.hstack([A, B]), AB, AB) < 1e-6
    assert _rel_err(np.hstack([C, D]), CD, CD) < 1e-6

    # the channels the audit found unchecked are really there (not trivially zero)
    s = {n: k for k, n in enumerate(sys.state_labels)}
    o = {n: k for k, n in enumerate(sys.output_labels)}
    i = {n: k for k, n in enumerate(sys.input_labels)}
    assert abs(B[s["v"], i["psr"]]) > 1e-3 * np.abs(B[s["v"]]).max() or compressible
    assert np.abs(C[o["p12"]]).max() > 0.0
    if not compressible:
        # P12 reacts to the supply at once (algebraic), so D[p12, psr] != 0
        assert abs(D[o["p12"], i["psr"]]) > 1e-3 * abs(op["p12"])
    else:
        assert D[o["p12"], i["psr"]] == 0.0 and abs(B[s[sys.state_labels[-1]], i["psr"]]) > 0


def _dwell_vs_linear(eha, op, w, amp, inp, out):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        G = linearize(eha, op)[out, inp](1j * w)
    frd = estimate_frequency_response(eha, op, w, amp, input=inp, output=out)
    assert frd.input_labels == [inp] and frd.output_labels == [out]
    ratio = frd.complex.ravel() / G
    return 20 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio)), G


@pytest.mark.parametrize(
    "inp, out, amp",
    [("psr", "x", 2e5), ("com", "p12", 1e-5)],
)
def test_hf_sine_dwell_through_the_algebraic_port_pressures(inp, out, amp):
    """Nonlinear HF DAE (IDAS, port pressures algebraic) driven on P_SR or Com:
    the measured response equals the linearised one within 0.05 dB and 0.5 deg.

    P_SR -> x_J: against 3 kN the supply sets the force balance, so a supply
    ripple moves the jack; the path runs through dz/dP_SR (the implicit-function
    term for the inputs).  Com -> P12: the output itself is a function of the
    algebraic states (the output row through dz/dx)."""
    eha = ehsvctl.EHA("HF", **NOFRIC)
    op = trim(eha, load=3000.0, psr=20e6)
    w = np.array([20.0, 150.0])
    db, deg, G = _dwell_vs_linear(eha, op, w, amp, inp, out)
    assert np.all(np.abs(G) > 0)
    # measured: ~1e-4 dB and ~1e-2 deg at these amplitudes
    assert np.max(np.abs(db)) < 0.05
    assert np.max(np.abs(deg)) < 0.5


def test_sine_dwell_rejects_unknown_channels():
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha)
    with pytest.raises(ValueError, match="unknown input signal 'flow'"):
        estimate_frequency_response(eha, op, [10.0], 1e-5, input="flow")
    with pytest.raises(ValueError, match="unknown output signal 'p1'"):
        estimate_frequency_response(eha, op, [10.0], 1e-5, output="p1")


def test_loop_transfer_record_and_options():
    """L(s) is the SISO err -> x system named after the law; friction options reach
    the linearisation (at a stick point the regularised and viscous loops differ)."""
    eha = ehsvctl.EHA("C5")
    op = trim(eha, load=1000.0)  # a hold point: dry-friction stick
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        L = ehsvctl.loop_transfer(eha, op)
        Lr = ehsvctl.loop_transfer(eha, op, friction="regularised")
        ref = linearize(eha, op, loop="open", friction="regularised")
    assert L.name == "L_C5" and L.input_labels == ["err"] and L.output_labels == ["x"]
    w = 1j * np.array([5.0, 50.0])
    assert np.allclose(Lr(w), ref["x", "err"](w), rtol=1e-9)
    assert np.all(np.abs(Lr(w) / L(w) - 1) > 0.5)


@pytest.mark.parametrize("law", ["C5", "HF"])
def test_open_loop_closes_to_the_closed_loop_off_centre(law):
    """feedback(L, 1) = closed-loop com -> x also away from mid-stroke (com = 20 mm),
    where the open loop must be taken at the error com - x_J, not at com (kp com
    would saturate the current)."""
    import control as ct

    eha = ehsvctl.EHA(law, **NOFRIC)
    op = trim(eha, com=0.02, load=1000.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearizationWarning)
        L = ehsvctl.loop_transfer(eha, op)
        T = linearize(eha, op)["x", "com"]
    w = 1j * np.logspace(0.5, 3, 12)
    assert np.allclose(ct.feedback(L, 1)(w), T(w), rtol=1e-8)
    # and both are the servo, not a saturated amplifier: it tracks slow commands
    assert abs(T(1j * 0.1)) == pytest.approx(1.0, abs=0.05)


def test_linear_model_record_and_warning_text():
    """The StateSpace carries its name, operating point and flags; the warning is
    one line naming the non-smooth point (and, at a stick, the friction treatment)."""
    P_ = ehsvctl.EHAParams()
    vp = ehsvctl.valve("C5").params
    eha = ehsvctl.EHA("C5", **NOFRIC)
    op = trim(eha, load=P_.area * 20e6 / (1 + vp.gpq * vp.clk))  # on C5's x_SS corner
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        sys = linearize(eha, op)
    texts = [str(r.message) for r in rec if issubclass(r.category, LinearizationWarning)]
    assert texts == [f"linearising at a non-smooth point: {'; '.join(op.flags)}"]
    assert sys.name == "eha_C5_closed" and sys.op is op and sys.flags == op.flags
    assert linearize(eha, trim(eha), loop="open").name == "eha_C5_open"
    stick = ehsvctl.EHA("C5")
    op_s = trim(stick, load=1000.0)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        linearize(stick, op_s)
    texts = [str(r.message) for r in rec if issubclass(r.category, LinearizationWarning)]
    assert texts == [
        f"linearising at a non-smooth point: {'; '.join(op_s.flags)} "
        "(dry friction linearised as viscous only)"
    ]
