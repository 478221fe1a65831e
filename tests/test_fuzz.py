"""The fuzzed envelope in CI: 200 random cases (benchmarks/_fuzz.py), every law.

Each case ends within its budget as a valid result, a flagged result, a
SimulationError naming the model and the time, or a ValueError naming the
input; never a hang, a silent invalid result or an error naming nothing.
``benchmarks/fuzz_envelope.py`` runs the same harness over 10,000 cases.
"""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _fuzz

from ehsvctl import VALVE_MODELS

CASES = 200
BUDGET = 3.0  # s per case (the benchmark uses 5 s)


@pytest.fixture(scope="module")
def records():
    return [_fuzz.run_case(_fuzz.sample_case(seed), BUDGET) for seed in range(CASES)]


def test_no_hang_no_silent_invalid_no_nameless_error(records):
    summary = _fuzz.summarise(records)
    failing = [r for r in records if r["outcome"] in _fuzz.FAILURES]
    print(json.dumps(summary["counts"]))
    assert not failing, json.dumps(failing[:5], indent=1)
    assert summary["failures"] == 0


def test_the_cases_cover_every_law_and_outcome(records):
    summary = _fuzz.summarise(records)
    assert all(sum(summary["per_law"][m].values()) >= 10 for m in VALVE_MODELS)
    c = summary["counts"]
    assert c["valid"] >= CASES // 2  # most cases run to a physical result
    assert c["value_error"] >= 5  # parameters or inputs refused, by name
    abused = [r for r in records if r["abuse"]]
    assert abused and all(r["outcome"] == "value_error" for r in abused)


def test_cases_are_reproducible_and_inside_the_documented_ranges():
    from dataclasses import fields

    from ehsvctl import EHAParams
    from ehsvctl.valves import law_class

    a, b = _fuzz.sample_case(7), _fuzz.sample_case(7)
    assert a == b
    for seed in range(300):
        c = _fuzz.sample_case(seed)
        for cls, drawn in ((EHAParams, c.eha), (law_class(c.law).Params, c.valve)):
            meta = {f.name: f.metadata for f in fields(cls) if "unit" in f.metadata}
            for name, v in drawn.items():
                m = meta[name]
                assert m["lo"] <= v <= m["hi"], (seed, name, v)


@pytest.mark.parametrize("law", ["HF", "C5"])
def test_the_independent_check_can_fail(law):
    """The oracle catches a wrong P12: one sample moved 5 % of P_SR off the closed
    form and off its neighbours' values fails the check, for the DAE (HF,
    neighbour-bracketed at 2 % P_SR) and an explicit law (1e-6 P_SR)."""
    import numpy as np

    from ehsvctl import EHA
    from ehsvctl.eha.scenario import seed_scenario

    eha = EHA(law)
    res = eha.simulate(seed_scenario())
    assert _fuzz.independent_check(eha, res) == []
    p12 = np.array(res.signals["p12"], float)
    k = len(p12) // 2
    p12[k] = max(p12[k - 1 : k + 2]) + 0.05 * 20e6
    res.signals["p12"] = p12
    assert _fuzz.independent_check(eha, res) == ["P12 differs from the valve law at the output"]
