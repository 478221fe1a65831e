"""Params.replace checks only what changed: it must agree with building the set whole."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehsvctl import EHAParams
from ehsvctl._params import _fields_of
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
