"""Scenario timelines: the seed sequence, TOML round trip, bad input."""

import numpy as np
import pytest

import ehsvctl
from ehsvctl.eha import Scenario, seed_scenario


def test_seed_timeline_values_at_given_times():
    sc = seed_scenario()
    com = {0.0: 0.02, 0.299: 0.02, 0.3: 0.03, 0.7499: 0.03, 0.75: 0.02, 1.2: 0.02}
    load = {0.0: 0.0, 0.1999: 0.0, 0.2: 10400.0, 1.0: 10400.0}
    psr = {0.0: 20e6, 0.3499: 20e6, 0.35: 12e6, 0.4499: 12e6, 0.45: 20e6, 1.19: 20e6}
    for name, table in (("com", com), ("load", load), ("psr", psr)):
        for t, want in table.items():
            assert sc.value(name, t) == pytest.approx(want), (name, t)
    assert sc.switch_times == (0.2, 0.3, 0.35, 0.45, 0.75)
    assert sc.t_end == 1.2 and sc.x0 == 0.0
    both = sc.inputs_at(np.array([0.1, 0.4]))
    np.testing.assert_allclose(both["psr"], [20e6, 12e6])
    np.testing.assert_allclose(both["load"], [0.0, 10400.0])


def test_seed_stall_loads_match_the_jack_area():
    # seed section 7: stall 14.1 kN at 20 MPa and 8.5 kN at 12 MPa
    a = ehsvctl.EHAParams().area
    assert a * 20e6 == pytest.approx(14.1e3, rel=1e-3)
    assert a * 12e6 == pytest.approx(8.5e3, rel=0.01)


def test_toml_round_trip(tmp_path):
    sc = Scenario(
        com=[(0.0, 0.01), (0.05, -0.02)],
        load=[(0.0, 500.0)],
        psr=[(0.0, 21e6), (0.1, 3e6)],
        t_end=0.3,
        x0=0.005,
    )
    path = tmp_path / "sc.toml"
    sc.to_toml(path)
    back = Scenario.from_toml(path)
    assert back == sc
    assert "[scenario]" in path.read_text()
    assert Scenario.from_toml(_write(tmp_path, seed_scenario().to_toml())) == seed_scenario()


def _write(tmp_path, text, name="x.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, words",
    [
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.0, 0.0], [0.5, 0.01], [0.4, 0.0]]\n"
            "load = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n",
            "strictly increasing",
        ),
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.1, 0.0]]"
            "\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n",
            "t = 0",
        ),
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.0, 0.0]]"
            "\nload = [[0.0, 0.0]]\npsr = [[0.0, 0.0]]\n",
            "> 0 Pa",
        ),
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.0, nan]]"
            "\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n",
            "non-finite",
        ),
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.0, 0.0]]"
            "\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n"
            "speed = 3\n",
            "unknown scenario key",
        ),
        (
            "[scenario]\nt_end = -1.0\ncom = [[0.0, 0.0]]"
            "\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n",
            "t_end",
        ),
        (
            "[scenario]\nt_end = 1.0\ncom = [[0.0]]\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n",
            "pairs",
        ),
        ("[scenario]\nt_end = 1.0\ncom = []\nload = [[0.0, 0.0]]\npsr = [[0.0, 2e7]]\n", "empty"),
        ("[scenario\nt_end = 1.0\n", "malformed TOML"),
        ("[other]\nx = 1\n", "no [scenario] table"),
    ],
)
def test_malformed_scenario_raises_clear_valueerror(tmp_path, text, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[")):
        Scenario.from_toml(_write(tmp_path, text))


def test_missing_file_is_valueerror(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        Scenario.from_toml(tmp_path / "nope.toml")


def test_scaled_profile():
    sc = seed_scenario().scaled(psr=0.5, load=2.0)
    assert sc.value("psr", 0.4) == pytest.approx(6e6)
    assert sc.value("load", 0.5) == pytest.approx(20800.0)
    assert sc.value("com", 0.5) == pytest.approx(0.03)
    with pytest.raises(ValueError, match="psr"):
        seed_scenario().scaled(psr=0.0)


def test_simulated_inputs_follow_the_timelines():
    res = ehsvctl.EHA("C5").simulate(seed_scenario(), t_end=0.5)
    t = res.t
    assert res["psr"][np.searchsorted(t, 0.4)] == 12e6
    assert res["psr"][np.searchsorted(t, 0.46)] == 20e6
    assert res["load"][np.searchsorted(t, 0.19)] == 0.0
    assert res["load"][np.searchsorted(t, 0.25)] == 10400.0
    assert res["com"][np.searchsorted(t, 0.31)] == 0.03
    assert t[-1] == pytest.approx(0.5)


def test_command_outside_stroke_is_rejected():
    sc = Scenario(com=[(0.0, 0.2)], load=[(0.0, 0.0)], psr=[(0.0, 2e7)], t_end=0.1)
    with pytest.raises(ValueError, match="stroke"):
        ehsvctl.EHA("C5").simulate(sc)
