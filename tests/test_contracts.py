"""Output contracts the mutation run found unchecked: whole error messages (the
one line the CLI prints), result records (to_dict, to_pandas, repr), the named
CasADi functions others call by name, the NRMSE table's order and grid check,
and the rest state of the compressible HF chambers."""

import json
import re

import casadi as ca
import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl.linear import trim
from ehsvctl.metrics import nrmse, nrmse_table
from ehsvctl.valves.hf_params import HFParams

P = ehsvctl.EHAParams()


def _raises(fn, message):
    """``fn()`` raises ValueError with exactly ``message``."""
    with pytest.raises(ValueError) as exc:
        fn()
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "y, ref, message",
    [
        ([1.0], [1.0, 2.0], "nrmse: shapes differ ((1,) vs reference (2,)); "
         "sample both on the same grid"),
        ([], [], "nrmse: no samples"),
        ([np.nan, 1.0], [0.0, 1.0], "nrmse: signals contain NaN or inf; allowed: finite values"),
        ([1.0, 2.0], [3.0, 3.0], "nrmse: the reference is constant (range 0), NRMSE undefined"),
    ],
)  # fmt: skip
def test_nrmse_messages(y, ref, message):
    _raises(lambda: nrmse(y, ref), message)


def _table(models, n=5, shift=None):
    rows = []
    for k, m in enumerate(models):
        t = np.arange(n) * 1e-3
        if shift and m in shift:
            t = t + shift[m]
        rows.append(pd.DataFrame(dict(model=m, t=t, x=np.arange(n) + 0.1 * k)))
    return pd.concat(rows, ignore_index=True)


def test_nrmse_table_keeps_the_models_order_and_skips_only_the_reference():
    """Reference first, then models out of alphabetical order: the table lists
    every other model in its order of appearance (docstring contract)."""
    tab = nrmse_table(_table(["HF", "linear", "C5", "A"]), signals=["x"])
    assert tab["model"].tolist() == ["linear", "C5", "A"]
    # constant offsets 0.1 k over a reference range of 4
    assert tab["nrmse_pct"].tolist() == pytest.approx([2.5, 5.0, 7.5], rel=1e-12)
    only_ref = nrmse_table(_table(["HF"]), signals=["x"])
    assert only_ref.empty and list(only_ref.columns) == ["model", "signal", "nrmse_pct"]


@pytest.mark.parametrize("dt, drift", [(1e-6, 0.0), (1e-8, 0.0), (0.0, 1e-6)])
def test_nrmse_table_rejects_a_shifted_grid(dt, drift):
    """Grids must agree to 1e-9 s absolute (no relative slack): 1 us or 10 ns off,
    or a clock 1 ppm fast (4 ns off at t = 4 ms, exact at t = 0), is another grid."""
    df = _table(["A", "HF"], shift={"A": dt})
    df.loc[df.model == "A", "t"] *= 1.0 + drift
    _raises(
        lambda: nrmse_table(df, signals=["x"]),
        "nrmse_table: model 'A' is not on the reference's time grid",
    )


def test_nrmse_table_messages():
    df = _table(["A", "C5"])
    _raises(
        lambda: nrmse_table(df, signals=["x"]),
        "nrmse_table: reference model 'HF' not in trajectories; present: A, C5",
    )
    _raises(
        lambda: nrmse_table(df, signals=["x", "v", "p12"]),
        "nrmse_table: trajectories lack column(s) v, p12",
    )


def test_valve_messages():
    _raises(
        lambda: ehsvctl.valve("C1").flow(1e-4, 1e6, 20e6),
        "valve law C1 has no flow form (its P12 saturates independently of flow); "
        "use linear, A, C5, C5LQ, HF with compressible chambers",
    )
    xs = ca.SX.sym("xs")
    _raises(
        lambda: ehsvctl.valve("HF").expr(xs, 0.0, 20e6),
        "HF.expr needs casadi.MX (or numeric) inputs: its P12 comes from a rootfinder; "
        "with SX use alg_residual/p12_from_alg (DAE) or chamber_flows (compressible chambers)",
    )


def test_eha_repr_and_model_function_names():
    assert repr(ehsvctl.EHA("C5")) == "EHA(valve='C5', incompressible)"
    assert repr(ehsvctl.EHA("HF", compressible=True)) == "EHA(valve='HF', compressible)"
    assert repr(ehsvctl.valve("C5")).startswith("ModelC5(SemiEmpiricalParams(xss=0.0001")
    m = ehsvctl.EHA("HF").dae()
    f = m.function()
    assert f.name() == "eha" and f.name_in() == ["x", "z", "u"]
    assert f.name_out() == ["ode", "alg"]
    g = m.output_function()
    assert g.name() == "eha_out" and g.name_in() == ["x", "z", "u"] and g.name_out() == ["y"]
    # and the named call gives the physics: at rest (valve at null) nothing moves
    x0, z0 = ehsvctl.EHA("HF").initial_state()
    z = ehsvctl.EHA("HF").alg_guess(x0, [0.0, 0.0, 20e6])
    out = f(x=x0, z=z, u=[0.0, 0.0, 20e6])
    assert np.max(np.abs(np.asarray(out["ode"]))) < 1e-9
    assert np.max(np.abs(np.asarray(out["alg"]))) < 1e-9


@pytest.mark.parametrize("laps", [None, (1.5e-4, 0.5e-4)], ids=["symmetric", "laps-differ"])
@pytest.mark.parametrize("load", [0.0, 3000.0, -8000.0])
def test_compressible_hf_rest_pressures_balance_the_port_flows(load, laps):
    """At the valve's null the rest chamber pressures carry the load (P1 - P2 = F/A)
    and draw no net flow: what leaks into port 1 leaves port 2 (q1 = q2).  With
    equal laps that is P1 + P2 = P_S + P_R by symmetry; with a supply lap larger
    than the return lap the mean port pressure sits below midway."""
    vp = None if laps is None else dict(lap_s=laps[0], lap_r=laps[1])
    eha = ehsvctl.EHA("HF", valve_params=vp, compressible=True)
    x0, _ = eha.initial_state(0.0, load, 20e6)
    k = eha.state_names().index("p1")
    p1, p2 = (x0[k : k + 2] * eha.x_scale()[k : k + 2]).tolist()
    assert p1 - p2 == pytest.approx(load / P.area, abs=1e-6)
    q1, q2 = eha.valve.chamber_flows(p1, p2, 0.0, 20e6)
    leak = float(eha.valve.supply_flow(0.0, 0.0, 20e6))  # internal leakage at null
    assert leak > 0 and abs(float(q1) - float(q2)) < 1e-9 * leak
    mid = eha.valve.params.pr + 10e6
    if laps is None:
        assert 0.5 * (p1 + p2) == pytest.approx(mid, rel=1e-9)
    else:
        assert 0.5 * (p1 + p2) < mid - 1e5


def test_operating_point_record():
    eha = ehsvctl.EHA("C5")
    op = trim(eha, com=0.01, load=1000.0, psr=18e6, v=0.02)
    d = op.to_dict()
    assert d == dict(
        valve="C5",
        com=0.01,
        load=1000.0,
        psr=18e6,
        v=0.02,
        err=op.com - op.outputs["x"],
        residual=op.residual,
        flags=list(op.flags),
        states=op.states,
        outputs=op.outputs,
    )
    assert d["outputs"]["v"] == pytest.approx(0.02, rel=1e-9) and d["residual"] < 1e-8
    s = op.to_pandas()
    assert s.name == "op_C5"
    assert (s["com"], s["load"], s["psr"]) == (0.01, 1000.0, 18e6)
    assert s["state.x_load"] == op.states["x_load"] and s["p12"] == op.outputs["p12"]
    assert len(s) == 3 + len(op.states) + len(op.outputs)
    names = ", ".join(sorted(set(op.outputs) | set(op.states)))
    with pytest.raises(KeyError) as exc:
        op["nope"]
    assert str(exc.value) == f"unknown signal 'nope'; allowed: {names}"
    assert re.search(r"\bi_f\b", names) and re.search(r"\bp12\b", names)


def test_nrmse_of_a_boolean_reference():
    """A 0/1 reference (e.g. a valve-open flag) is a number series: its range is 1."""
    assert nrmse([0.0, 0.5, 1.0], [False, False, True]) == pytest.approx(
        100 * (0.25 / 3) ** 0.5, rel=1e-12
    )


def test_versions_record_names_its_libraries():
    from ehsvctl.io import versions

    v = versions()
    assert set(v) == {"ehsvctl", "python", "numpy", "scipy", "casadi", "matplotlib"}
    assert v["ehsvctl"] == ehsvctl.__version__ and v["numpy"] == np.__version__


def test_versions_of_modules_not_imported_are_the_installed_ones():
    """A fresh process records SciPy's and matplotlib's versions from the
    installed metadata, without importing them, and they are the versions an
    import gives."""
    import subprocess
    import sys

    import matplotlib
    import scipy

    prog = (
        "import json, sys\n"
        "from ehsvctl.io import versions\n"
        "v = versions()\n"
        "assert 'scipy' not in sys.modules and 'matplotlib' not in sys.modules\n"
        "print(json.dumps(v))\n"
    )
    r = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    v = json.loads(r.stdout)
    assert v["scipy"] == scipy.__version__ and v["matplotlib"] == matplotlib.__version__


def test_nrmse_of_integer_samples_is_computed_in_floating_point():
    """Integer samples (e.g. encoder counts up to 2^32) are converted before the
    squares: in int64, (4e9)^2 would wrap around."""
    y, ref = [0, 4_000_000_000], [0, 1]
    assert nrmse(y, ref) == pytest.approx(100 * (4e9 - 1) / 2**0.5, rel=1e-12)
    assert nrmse(ref, y) == pytest.approx(100 * (4e9 - 1) / 2**0.5 / 4e9, rel=1e-12)


def _c5():
    return ehsvctl.EHA("C5")


MESSAGES = [
    # (call, whole message; "<num>" stands for a number)
    (
        lambda: trim(_c5(), psr=0.0),
        "psr = 0 Pa is not positive (a supply must exceed the vapour pressure 2000 Pa); "
        "allowed range (2000, 5.175e+07] Pa",
    ),
    (lambda: trim(_c5(), com="abc"), "com='abc' is not a number [m]"),
    (lambda: trim(_c5(), load=float("inf")), "load=inf must be finite [N]"),
    (
        lambda: trim(_c5(), com=0.06),
        "com=0.06 m is outside the stroke (-0.05, 0.05) m; no steady state off the end-stops",
    ),
    (
        lambda: trim(_c5(), load=2e5),
        "load F = 200000 N exceeds <word> A*P12max = <num> .. <num> N at P_SR = 20 MPa "
        "for valve law C5; no steady state",
    ),
    (
        lambda: ehsvctl.linearize(_c5(), trim(_c5()), friction="coulomb"),
        "friction='coulomb'; allowed: viscous, regularised",
    ),
    (
        lambda: ehsvctl.linearize(_c5(), trim(_c5()), loop="half"),
        "loop='half'; allowed: 'closed', 'open'",
    ),
    (
        lambda: ehsvctl.EHA("C5", params={"mass": 1.0}),
        "EHA params must be EHAParams, got dict",
    ),
    (
        lambda: ehsvctl.EHA("C2", compressible=True),
        "valve law C2 has no flow form (its P12 saturates independently of flow), so it "
        "cannot drive compressible chambers; use linear, A, C5, C5LQ, HF, or compressible=false",
    ),
    (
        lambda: ehsvctl.valve("C5").p12(np.nan, 0.0, 2e7),
        "x_S contains NaN or inf; allowed: finite values in SI units",
    ),
    (
        lambda: ehsvctl.valve("C5").p12(1e-4, 0.0, -1.0),
        "P_SR=-1 Pa is not positive; allowed range (0, inf) Pa",
    ),
    (
        lambda: type(ehsvctl.valve("C5"))(HFParams()),
        "valve C5 takes SemiEmpiricalParams, got HFParams",
    ),
    (
        lambda: ehsvctl.valve("C4"),
        "unknown valve model 'C4'; allowed: linear, A, C1, C2, C3, C5, C5LQ, HF",
    ),
    (
        lambda: HFParams.preset("wide"),
        "unknown HF preset 'wide'; allowed: <list>",
    ),
    (
        lambda: ehsvctl.valve("HF", lap_s=6e-4),
        "parameter lap_s=0.0006 m must be below the end of travel xsm=0.0005 m (the passage "
        "would never open); allowed range [-1e-3, 0.0005) m",
    ),
]


@pytest.mark.parametrize("call, message", MESSAGES)
def test_whole_error_messages(call, message):
    """Each bad value raises a ValueError whose whole text names it and its allowed
    range (the line the CLI prints), not just a key phrase."""
    with pytest.raises(ValueError) as exc:
        call()
    pattern = re.escape(message)
    pattern = pattern.replace("<num>", r"-?[0-9.e+-]+").replace("<word>", r"\w+")
    pattern = pattern.replace("<list>", r"[\w-]+(, [\w-]+)*")
    assert re.fullmatch(pattern, str(exc.value)), str(exc.value)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: ehsvctl.EHA(3), "valve=3 must be a valve-law name or a ValveLaw, not int"),
        (
            lambda: ehsvctl.EHA("C5", valve_params="xss=1"),
            "valve_params='xss=1' must be a dict of valve-law parameters, not str",
        ),
        (
            lambda: ehsvctl.linearize("C5", trim(_c5())),
            "eha='C5' must be an ehsvctl.EHA, not str",
        ),
        (
            lambda: ehsvctl.linearize(_c5(), "op"),
            "op='op' must be an OperatingPoint from ehsvctl.trim, not str",
        ),
    ],
)
def test_whole_type_error_messages(call, message):
    """A wrong type raises a TypeError whose whole text names the argument, what it
    must be and what it was (the CLI's one line)."""
    with pytest.raises(TypeError) as exc:
        call()
    assert str(exc.value) == message
