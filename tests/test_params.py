"""Params.replace checks only what changed: it must agree with building the set whole."""

from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ehsvctl
from ehsvctl import EHAParams
from ehsvctl._params import _fields_of, load_toml
from ehsvctl.valves.registry import VALVE_MODELS, law_class

CLASSES = [EHAParams, *(law_class(v).Params for v in VALVE_MODELS)]


def _value(m):
    """In range, at an edge, past an edge, non-finite, or not a number at all."""
    lo = m["lo"] if math.isfinite(m["lo"]) else -1e6
    hi = m["hi"] if math.isfinite(m["hi"]) else 1e6
    return st.one_of(
        st.floats(lo, hi, allow_nan=False),
        st.sampled_from([m["lo"], m["hi"], lo - 1.0, hi + 1.0, math.nan, math.inf, "x", None]),
    )


@st.composite
def changes(draw, cls):
    fields = _fields_of(cls)[0]
    picked = draw(
        st.lists(st.sampled_from(fields), min_size=1, max_size=4, unique_by=lambda f: f[0])
    )
    return {name: draw(_value(m)) for name, m in picked}


def _outcome(fn):
    try:
        p = fn()
    except ValueError as exc:
        return ("ValueError", str(exc))
    return ("ok", p.to_dict(), {k: type(v) for k, v in p.to_dict().items()})


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__qualname__)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_replace_equals_building_the_whole_set(cls, data):
    base = cls()
    ch = data.draw(changes(cls))
    fast = _outcome(lambda: base.replace(**ch))
    whole = _outcome(lambda: cls(**{**base.to_dict(), **ch}))
    assert fast == whole
    if fast[0] == "ok":
        p = base.replace(**ch)
        assert p == cls(**{**base.to_dict(), **ch})
        assert hash(p) == hash(cls(**{**base.to_dict(), **ch}))
        assert base == cls()  # the original is untouched


def test_replace_checks_the_cross_field_rules():
    p = EHAParams()
    with pytest.raises(ValueError, match="f_dynamic=.* exceeds"):
        p.replace(f_dynamic=p.f_static * 2)
    with pytest.raises(ValueError, match="must contain 0"):
        p.replace(x_min=0.01)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) nope"):
        p.replace(nope=1.0)


# -- issue 28: booleans, odd files, huge integers, long keys ----------------------------------


def _cli(argv, capsys):
    from ehsvctl.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err.strip()
    return exc.value.code, err


def test_a_boolean_is_never_a_number_in_the_api():
    for make, name in (
        (lambda: ehsvctl.EHA("C5", mass=True), "mass=True"),
        (lambda: EHAParams(kp=False), "kp=False"),
        (lambda: EHAParams().replace(area=True), "area=True"),
        (lambda: ehsvctl.EHA("C5", valve_params={"clk": True}), "clk=True"),
    ):
        with pytest.raises(ValueError, match=rf"parameter {name} is a boolean, not a number"):
            make()
    sc = dict(com=[[0.0, 0.02]], load=[[0.0, 0.0]], psr=[[0.0, 2e7]], t_end=1.0)
    for change, name in (
        (dict(t_end=True), "scenario t_end=True is a boolean"),
        (dict(x0=False), "scenario x0=False is a boolean"),
        (dict(com=[[False, True]]), r"scenario com=\[\[False, True\]\] holds a boolean"),
        (dict(load=[[0.0, 0.0], [0.5, True]]), "scenario load=.* holds a boolean"),
        (dict(psr=[[0.0, np.bool_(True)]]), "scenario psr=.* holds a boolean"),
    ):
        with pytest.raises(ValueError, match=name):
            ehsvctl.Scenario(**{**sc, **change})
    with pytest.raises(ValueError, match="dt=True is a boolean"):
        ehsvctl.EHA("C5").simulate(ehsvctl.seed_scenario(), dt=True)


def test_no_bools_helper_finds_nested_and_numpy_booleans():
    from ehsvctl._args import no_bools

    assert no_bools("a", [[0.0, 1], (2, 3.0)]) == [[0.0, 1], (2, 3.0)]
    assert no_bools("a", np.array([1.0, 2.0])) is not None
    for bad in (True, [1.0, [2.0, False]], np.array([True]), np.array([1, True], dtype=object)):
        with pytest.raises(ValueError, match="a=.* a boolean"):
            no_bools("a", bad)


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("[eha]\nmass = true\n", r"parameter mass=True is a boolean, not a number"),
        ("[valve]\nclk = false\n", r"parameter clk=False is a boolean"),
        ("[eha]\nmass = 1" + "0" * 400 + "\n", r"eha\.mass = an integer of 401 digits is beyond"),
        ("[eha]\nmass = 1" + "0" * 5000 + "\n", r"malformed TOML in .*4300"),
    ],
)
def test_params_file_values_that_are_not_numbers(tmp_path, capsys, text, pattern):
    f = tmp_path / "p.toml"
    f.write_text(text)
    code, err = _cli(["export", "--params", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and re.search(pattern, err), err
    assert not (tmp_path / "o").exists()


def test_scenario_file_booleans_and_unknown_faults(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[scenario]\nt_end = 1.0\ncom = [[false, true]]\n")
    code, err = _cli(["scenario", "--scenario", str(f)], capsys)
    assert code == 2 and "scenario com=[[False, True]] holds a boolean" in err
    f.write_text("[scenario]\nt_end = true\n")
    code, err = _cli(["scenario", "--scenario", str(f)], capsys)
    assert code == 2 and "scenario t_end=True is a boolean" in err
    f.write_text('[scenario]\nt_end = 0.5\n[[fault]]\nname = "bogus"\nseverity = 0.5\n')
    for argv in (["scenario"], ["export", "--out", str(tmp_path / "o")]):
        code, err = _cli([*argv, "--scenario", str(f)], capsys)
        assert code == 2 and err.splitlines()[-1].startswith(
            "ehsvctl: error: unknown fault 'bogus'"
        )
    assert not (tmp_path / "o").exists()
    # a known fault in a command that does not inject it: a note, not silence
    f.write_text('[scenario]\nt_end = 0.5\n[[fault]]\nname = "tm_gain"\nseverity = 0.5\n')
    code, err = _cli(["scenario", "--scenario", str(f)], capsys)
    assert code == 0 and "does not apply the [[fault]] tables" in err and "tm_gain:0.5@0" in err


def test_api_integers_beyond_float_range_name_the_key():
    for value in (10**400, 10**5000):
        with pytest.raises(ValueError, match="parameter mass=.* is beyond the float range"):
            ehsvctl.EHA("C5", mass=value)
    with pytest.raises(ValueError, match="scenario com holds a number beyond the float range"):
        ehsvctl.Scenario(com=[[0, 10**400]], load=[[0, 0]], psr=[[0, 2e7]], t_end=1.0)


def test_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    """No writer ever opens the FIFO: a blocking open() would hang this test."""
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"fifo\.toml is not a regular file \(a FIFO\)"):
        load_toml(fifo)
    code, err = _cli(["export", "--params", str(fifo), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "is not a regular file (a FIFO)" in err
    with pytest.raises(
        ValueError, match=r"/dev/null is not a regular file \(a character device\)"
    ):
        load_toml("/dev/null")
    with pytest.raises(ValueError, match="is a directory"):
        load_toml(tmp_path)


def test_a_utf8_bom_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf[eha]\nmass = 400.0\n")
    assert load_toml(f) == {"eha": {"mass": 400.0}}
    from ehsvctl.twin.export import load_params_file

    assert load_params_file(f)[0].mass == 400.0


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_saved_files_follow_the_umask(tmp_path, capsys, umask, mode):
    old = os.umask(umask)
    try:
        code, _ = _cli(["params", "--save", str(tmp_path / "p.toml")], capsys)
    finally:
        os.umask(old)
    assert code == 0 and (tmp_path / "p.toml").stat().st_mode & 0o777 == mode
    # replacing it with --force keeps the file's own mode
    os.chmod(tmp_path / "p.toml", 0o640)
    code, _ = _cli(["params", "--save", str(tmp_path / "p.toml"), "--force"], capsys)
    assert code == 0 and (tmp_path / "p.toml").stat().st_mode & 0o777 == 0o640


def test_a_one_megabyte_key_is_not_echoed_whole(tmp_path, capsys):
    from ehsvctl.cli._common import MAX_LINE, clip_line

    f = tmp_path / "k.toml"
    f.write_text("[eha]\n" + "k" * 2**20 + " = 1\n")
    code, err = _cli(["export", "--params", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert len(err) <= MAX_LINE + 40 and "unknown parameter(s) kkk" in err and "\u2026" in err
    with pytest.raises(ValueError) as exc:
        EHAParams.from_dict({"k" * 2**20: 1})
    assert len(str(exc.value)) < 2000 and "allowed: " in str(exc.value)
    assert clip_line("a  b\nc") == "a b c"
    long = clip_line("x" * 5000 + " allowed: a, b", limit=100)
    assert len(long) <= 100 and long.endswith("allowed: a, b")


def test_a_long_scenario_name_is_cut_in_titles():
    sc = ehsvctl.Scenario(
        com=[[0.0, 0.0]], load=[[0.0, 0.0]], psr=[[0.0, 2e7]], t_end=0.1, name="n" * 200_000
    )
    assert len(sc.label) == 120 and sc.label.endswith("\u2026") and len(sc.name) == 200_000
