"""The residual health monitor: calibration, the issue's detection case, no false alarm."""

import json

import numpy as np
import pytest

import ehsvctl
from ehsvctl.twin.monitor import MonitorSettings, calibrate, monitor
from ehsvctl.twin.scenarios import calibration_scenarios, validation_scenarios


@pytest.fixture(scope="module")
def cal():
    """HF plant, C5 twin, calibrated on the calibration family (built once)."""
    return calibrate("HF", "C5")


def test_calibration_thresholds_come_from_leave_one_out(cal):
    assert cal.n_runs_ == len(calibration_scenarios()) == 48
    for ch, worst in cal.loo_.items():
        assert cal.theta_[ch] == pytest.approx(max(0.1, 1.5 * worst))
    assert cal.loo_["flow"] > 0.0  # a left-out scenario does leave the others' flow band
    lo, hi = cal.bands_["flow"]
    watched = np.isfinite(lo)
    assert watched.sum() >= 5 and np.all(lo[watched] <= hi[watched])
    # HF runs about 1/sqrt(1 - lambda) x C5's speed at full opening (orifice against
    # linear pressure drop): ~1 unloaded, ~2.2 at 75 % of the stall load
    centre = 0.5 * (cal.settings.edges[1:] + cal.settings.edges[:-1])
    k0 = int(np.argmin(np.abs(centre - 0.0)))
    k75 = int(np.argmin(np.abs(centre - 0.75)))
    assert lo[k0] <= 1.05 and hi[k0] >= 0.95
    assert lo[k75] <= 2.2 <= hi[k75]


def test_torque_motor_gain_loss_on_the_seed_alarms_within_150_ms(cal):
    res = monitor("HF", "C5", ehsvctl.seed_scenario(), ["tm_gain:0.5@0.3"], calibration=cal)
    assert res.alarm and 0.3 <= res.t_alarm <= 0.45
    assert res.delay == pytest.approx(res.t_alarm - 0.3)
    assert res.channel == "flow" and "tm_gain" in res.candidates
    # the plant at half gain runs slower than any healthy HF at full opening
    r, b = res.residuals["flow"]
    k = int(round(res.t_alarm / 1e-3))
    assert r[k] < cal.bands_["flow"][0][b[k]]


def test_nominal_runs_of_scenarios_not_used_for_calibration_raise_no_alarm(cal):
    for sc in [ehsvctl.seed_scenario(), *validation_scenarios()]:
        res = monitor("HF", "C5", sc, calibration=cal)
        assert not res.alarm, (sc, res.channel, res.t_alarm)
        assert res.isolated is None and res.t_alarm is None


def test_sensor_bias_is_isolated_by_its_impossible_jump(cal):
    res = monitor("HF", "C5", faults=["sensor_bias:0.001@0.5"], calibration=cal)
    assert res.alarm and res.t_alarm == pytest.approx(0.5, abs=1.5e-3)
    assert res.isolated == "sensor_bias" and res.channel == "sensor"


def test_a_supply_loss_against_the_load_is_detected(cal):
    res = monitor("HF", "C5", faults=["supply_loss:0.3@0.3"], calibration=cal)
    assert res.alarm and res.delay < 0.15 and "supply_loss" in res.candidates


def test_result_records_and_settings_checks(cal, tmp_path):
    res = monitor("HF", "C5", faults=["tm_gain:0.5@0.3"], calibration=cal)
    d = json.loads(json.dumps(res.to_dict()))
    assert {"alarm", "t_alarm", "isolated"} <= set(d) and d["faults"] == ["tm_gain:0.5@0.3"]
    df = res.to_pandas()
    assert {"t", "x_meas", "twin_x", "flow_residual", "flow_score"} <= set(df.columns)
    with pytest.raises(ValueError, match="persistence"):
        MonitorSettings(persistence=0.0)
    with pytest.raises(ValueError, match="outside the scenario"):
        monitor("HF", "C5", faults=["tm_gain:0.5@2.0"], calibration=cal)


def test_cli_monitor_json_out_and_bad_input(cal, tmp_path, capsys):
    from ehsvctl.cli import main

    def run(args):
        with pytest.raises(SystemExit) as exc:
            main(args)
        return exc.value.code, *capsys.readouterr()

    code, out, _ = run(["monitor", "--fault", "tm_gain:0.5@0.3", "--json", "--out", str(tmp_path)])
    assert code == 0
    d = json.loads(out)
    assert d["alarm"] is True and 0.3 <= d["t_alarm"] <= 0.45 and d["isolated"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "monitor.json",
        "report.md",
        "residuals.csv",
        "residuals.csv-metadata.json",
        "residuals.png",
    ]
    units = ehsvctl.io.read_csv(tmp_path / "residuals.csv").attrs["units"]
    assert (units["t"], units["x_meas"], units["sensor_residual"]) == ("s", "m", "m/s")
    for args, msg in (
        (["monitor", "--fault", "seized:1@0.3"], "unknown fault 'seized'"),
        (["monitor", "--fault", "friction:100@0.3"], "allowed range [1, 50]"),
        (["monitor", "--fault", "friction:2@5"], "outside the scenario"),
    ):
        code, _, err = run(args)
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1


def test_quiet_where_the_supply_leaves_the_calibrated_range(cal):
    """The held-out long over-stall supply ramp (down to 6 MPa, under a load beyond
    stall): its over-stall bin was calibrated only at 12 MPa, where HF recedes at
    another speed ratio; it raised a false alarm at 0.71 s.  Outside the calibrated
    supply range the flow and hold channels are not judged."""
    from ehsvctl.twin.heldout import heldout_family

    assert cal.psr_range_ == pytest.approx((12e6, 20e6))
    case = next(c for c in heldout_family([300.0]) if c.name.startswith("overstall_ramp"))
    assert min(v for _, v in case.scenario.psr) < 0.95 * 12e6
    res = monitor("HF", "C5", case.scenario, calibration=cal)
    assert not res.alarm, res.to_dict()
    r, b = res.residuals["flow"]
    low = res.plant_run["psr_meas"] < 0.95 * 12e6
    assert low.any() and np.all(b[low] == -1)  # not judged there
    assert cal.to_dict()["psr_range"] == list(cal.psr_range_)
