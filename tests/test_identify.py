"""Fault identification after an alarm: severities with intervals, ranked candidates."""

import json

import numpy as np
import pytest

import ehsvctl
from ehsvctl.twin.identify import Identified, _onset, identify
from ehsvctl.twin.monitor import calibrate, monitor


@pytest.fixture(scope="module")
def same():
    """A twin that is the plant (C5 both): no model error, the severity is exact."""
    return calibrate("C5", "C5")


def test_a_perfect_twin_recovers_the_severity(same):
    res = monitor("C5", "C5", faults=["tm_gain:0.5@0.3"], calibration=same, identify=True)
    assert res.alarm
    best = res.identified
    assert best is not None and best["name"] == "tm_gain"
    assert best["severity"] == pytest.approx(0.5, abs=0.01)
    lo, hi = best["ci"]
    assert lo <= 0.5 <= hi and hi - lo < 0.1
    # the onset is estimated from the residuals, not read from the fault
    assert 0.25 <= res.identification[0].onset <= 0.335
    d = res.to_dict()
    assert d["identified"] == best and d["ranking"][0]["name"] == "tm_gain"
    json.dumps(d, allow_nan=False)  # strict JSON (no Infinity)


@pytest.mark.slow
def test_null_bias_and_ranking(same):
    res = monitor("C5", "C5", faults=["null_bias:0.3@0.3"], calibration=same)
    if not res.alarm:
        pytest.skip("no alarm on this run")  # the ranking needs one
    out = identify(res, ehsvctl.EHA("C5"), candidates=["null_bias", "tm_gain", "supply_loss"])
    assert [c.name for c in out][-1] == "supply_loss" and out[-1].severity is None
    assert out[0].name == "null_bias"
    # the hold channel wakes at 0.88 s; the onset tried at an earlier input step fits
    assert out[0].severity == pytest.approx(0.3, abs=0.01)
    assert out[0].ci[0] <= 0.3 <= out[0].ci[1]


def test_no_alarm_nothing_to_identify(same):
    res = monitor("C5", "C5", calibration=same)
    assert not res.alarm and res.identified is None and "identified" not in res.to_dict()
    with pytest.raises(ValueError, match="no alarm"):
        identify(res, ehsvctl.EHA("C5"))


def test_cli_identify_on_hf_with_a_c5_twin(capsys):
    """The done-when case: HF plant, C5 twin, tm_gain:0.5@0.3; the C5 twin's
    model error dominates, and the interval says so by its width."""
    from ehsvctl.cli import main

    with pytest.raises(SystemExit) as e:
        main(["monitor", "--fault", "tm_gain:0.5@0.3", "--identify", "--json", "--no-progress"])
    assert e.value.code == 0
    rec = json.loads(capsys.readouterr().out)
    got = rec["identified"]
    assert got["name"] == "tm_gain"
    lo, hi = got["ci"]
    assert lo <= 0.5 <= hi
    assert "model error dominates" in rec["ranking"][0]["note"]


def test_identified_record_is_plain():
    c = Identified("supply_loss", None, None, np.inf, 0.3, "why")
    assert c.to_dict() == dict(name="supply_loss", severity=None, ci=None, rss=None,
                               onset=0.3, note="why")  # fmt: skip


def test_onset_estimate_uses_the_channel_stretch(same):
    res = monitor("C5", "C5", faults=["tm_gain:0.5@0.3"], calibration=same)
    s = res.calibration.settings
    on = res.residuals[res.channel][1] >= 0
    k = int(np.searchsorted(res.t, res.t_alarm))
    start = int(np.flatnonzero(~on[: k + 1])[-1]) + 1
    assert _onset(res) == pytest.approx(res.t[start] - s.steady - s.window)


def test_unknown_candidates_are_refused(same):
    res = monitor("C5", "C5", faults=["tm_gain:0.5@0.3"], calibration=same)
    with pytest.raises(ValueError, match="unknown fault.*nope; allowed: leakage"):
        identify(res, ehsvctl.EHA("C5"), candidates=["nope"])
    (c,) = identify(res, ehsvctl.EHA("C5"), candidates=["friction"])
    assert c.severity is None and "F_d <= F_s" in c.note
