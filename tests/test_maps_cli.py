"""Figure-6 maps: seed panel findings, tidy CSV, `ehsvctl map` CLI behaviour."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

import ehsvctl
from ehsvctl.cli import main
from ehsvctl.maps import SEED_Q_FAMILY_LPM, pressure_flow_map

PSR = 20e6
K = 7.4e11 * 2e-13  # G_PQ C_Lk of the seed's section 6 valve
LPM = 1 / 6e4
COMPACT = ("linear", "A", "C1", "C2", "C3", "C5")


@pytest.fixture(scope="module")
def seed_map():
    return pressure_flow_map(COMPACT, psr=PSR)


def _at(m, model, xs, q_lpm):
    i = int(np.argmin(np.abs(m.q - q_lpm * LPM)))
    j = int(np.argmin(np.abs(m.xs - xs)))
    assert m.q[i] == pytest.approx(q_lpm * LPM) and m.xs[j] == pytest.approx(xs, abs=1e-12)
    return m.p12[model][i, j]


def test_grid_and_family(seed_map):
    assert seed_map.xs[0] == pytest.approx(-3e-4) and seed_map.xs[-1] == pytest.approx(3e-4)
    assert 0.0 in seed_map.xs and 1e-4 in np.round(seed_map.xs, 12)
    assert np.allclose(seed_map.q * 6e4, SEED_Q_FAMILY_LPM)
    assert all(seed_map.p12[m].shape == (7, 241) for m in COMPACT)


def test_water_hammer_only_in_unsaturated_laws(seed_map):
    """Closed valve, forced 3 L/min: A and C5 exceed P_SR; C1, C2, C3 clip it."""
    wh = 3 * LPM * 7.4e11 / (1 + K)  # 32.2 MPa, hand value
    for m in ("A", "C5"):
        assert _at(seed_map, m, 0.0, -3) == pytest.approx(wh, rel=1e-12)
        assert _at(seed_map, m, 0.0, 3) == pytest.approx(-wh, rel=1e-12)
    assert _at(seed_map, "linear", 0.0, -3) == pytest.approx(3 * LPM * 7.4e11, rel=1e-12)
    assert _at(seed_map, "C1", 0.0, -3) == pytest.approx(PSR / (1 + K), rel=1e-12)
    assert _at(seed_map, "C2", 0.0, -3) == pytest.approx(PSR, rel=1e-12)
    assert _at(seed_map, "C3", 0.0, -3) == pytest.approx(PSR / (1 + K), rel=1e-12)
    for m in ("C1", "C2", "C3"):
        assert np.max(np.abs(seed_map.p12[m])) <= PSR * (1 + 1e-12)


def test_saturation_levels_match_seed_description(seed_map):
    """Q_J = 0 at x_S = 3 x_SS: A is unbounded, C1 underestimates, C2/C3/C5 reach ~P_SR."""
    assert _at(seed_map, "A", 3e-4, 0) == pytest.approx(3 * PSR / (1 + K), rel=1e-12)
    assert _at(seed_map, "C1", 3e-4, 0) == pytest.approx(PSR / (1 + K), rel=1e-12)  # 17.4 MPa
    assert _at(seed_map, "C2", 3e-4, 0) == pytest.approx(PSR, rel=1e-12)
    for m in ("C3", "C5"):  # leakage fades: P_SR/(1 + k/3)
        assert _at(seed_map, m, 3e-4, 0) == pytest.approx(PSR / (1 + K / 3), rel=1e-12)
    assert _at(seed_map, "C1", 3e-4, 0) < _at(seed_map, "C3", 3e-4, 0) < PSR


def test_psr_and_overrides():
    m = pressure_flow_map(["C1", "C5"], psr=12e6, clk=0.0, xs=[0.0, 2e-4], q=[0.0, -LPM])
    assert m.p12["C1"][0, 1] == pytest.approx(12e6)  # no leakage: full P_SR
    # C5 flow feedback grows as P_SR drops (eq 3): x_St = -Q G_PQ x_SS / P_SR.
    assert m.p12["C5"][1, 0] == pytest.approx(LPM * 7.4e11, rel=1e-12)
    with pytest.raises(ValueError, match="unknown parameter.*foo"):
        pressure_flow_map(["C5"], foo=1.0)


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(psr=0.0), "psr"),
        (dict(psr=-2e7), "psr"),
        (dict(psr=float("nan")), "psr"),
        (dict(psr=float("inf")), "psr"),
        (dict(xss=0.0), "xss"),
        (dict(xss=-1e-4), "xss"),
        (dict(gpq=-1.0), "gpq"),
        (dict(clk=-1e-13), "clk"),
        (dict(clk=float("nan")), "clk"),
        (dict(xs=[0.0, float("nan")]), "xs"),
        (dict(q=[float("inf")]), "q"),
    ],
)
def test_bad_input_api(kw, word):
    with pytest.raises(ValueError, match=word):
        pressure_flow_map(["C5"], **kw)


def test_unknown_model_api():
    with pytest.raises(ValueError, match="unknown valve model 'B'"):
        pressure_flow_map(["C5", "B"])


def test_tidy_frame(seed_map):
    df = seed_map.to_pandas()
    assert list(df.columns) == ["model", "xs", "q", "psr", "p12"]
    assert len(df) == 6 * 7 * 241
    assert set(df.model) == set(COMPACT)
    assert df["xs"].abs().max() == pytest.approx(3e-4)  # SI, not mm
    row = df[(df.model == "A") & (df["xs"] == 0.0) & np.isclose(df.q, -3 * LPM)]
    assert row.p12.iloc[0] == pytest.approx(3 * LPM * 7.4e11 / (1 + K))


def test_plot_common_scales_and_clip_note(seed_map):
    import matplotlib.pyplot as plt

    fig = seed_map.plot()
    axes = [a for a in fig.axes if a.lines]
    assert len(axes) == 6
    assert all(a.get_ylim() == axes[0].get_ylim() for a in axes)
    assert axes[0].get_ylim()[1] == pytest.approx(42.0)  # 1.05 * 40 MPa clip
    texts = " ".join(t.get_text() for a in fig.axes for t in a.texts)
    assert "clipped at +-40 MPa" in texts
    legend = [a.get_legend() for a in fig.axes if a.get_legend()][0]
    assert legend.get_title().get_text() == "Q_J [L/min]"
    assert [t.get_text() for t in legend.get_texts()] == ["-3", "-2", "-1", "0", "+1", "+2", "+3"]
    plt.close(fig)
    # A full grid (no spare panel) carries the note in the title; no clip, no note.
    fig = pressure_flow_map(["linear", "A", "C1", "C5"]).plot()
    assert "clipped at +-40 MPa" in fig._suptitle.get_text()
    plt.close(fig)
    fig = pressure_flow_map(["C1", "C2", "C3", "C5"], q=[0.0]).plot()
    assert "clipped" not in fig._suptitle.get_text()
    assert fig.axes[0].get_ylim()[1] == pytest.approx(1.05 * 20.0)  # data max = P_SR
    plt.close(fig)


# ---------------------------------------------------------------- CLI
def _run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    cap = capsys.readouterr()
    return exc.value.code, cap.out, cap.err


def test_cli_writes_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "maps"
    code, so, se = _run(["map", "--out", str(out), "--models", "A,C5", "--psr", "20e6"], capsys)
    assert code == 0, se
    df = pd.read_csv(out / "map.csv", comment="#")
    assert list(df.columns) == ["model", "xs", "q", "psr", "p12"]
    assert set(df.model) == {"A", "C5"} and (df.psr == 20e6).all()
    png = (out / "map.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    before = (out / "map.csv").read_bytes()
    code, so, se = _run(["map", "--out", str(out), "--models", "C1", "--psr", "1e7"], capsys)
    assert code == 2
    assert len(se.strip().splitlines()) == 1 and "--force" in se
    assert (out / "map.csv").read_bytes() == before and (out / "map.png").read_bytes() == png
    code, so, se = _run(
        ["map", "--out", str(out), "--models", "C1", "--psr", "1e7", "--force"], capsys
    )
    assert code == 0
    df = pd.read_csv(out / "map.csv", comment="#")
    assert set(df.model) == {"C1"} and (df.psr == 1e7).all()
    names = ["map.csv", "map.csv-metadata.json", "map.png"]
    assert sorted(p.name for p in out.iterdir()) == names  # no temp left


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--psr", "0"], "psr"),
        (["--psr", "-5e6"], "psr"),
        (["--psr", "nan"], "psr"),
        (["--psr", "inf"], "psr"),
        (["--xss", "0"], "xss"),
        (["--gpq", "-1"], "gpq"),
        (["--clk", "-2e-13"], "clk"),
        (["--models", "C5,Z"], "Z"),
        (["--psr", "abc"], "psr"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, extra, word):
    out = tmp_path / "o"
    code, so, se = _run(["map", "--out", str(out), "--models", "C5"] + extra, capsys)
    assert code == 2
    lines = se.strip().splitlines()
    assert len(lines) == 1 and word in lines[0]
    assert not out.exists()


def test_cli_help(capsys):
    code, so, se = _run(["map", "--help"], capsys)
    assert code == 0
    assert "--psr" in so and "--force" in so and "map.csv" in so


def test_hf_panel_and_default_models(tmp_path, capsys):
    m = pressure_flow_map(["HF"], psr=PSR)
    p = m.p12["HF"]
    assert np.all(np.isfinite(p))
    # HF blocked ports: tends to P_SR at 3 x_SS, water hammer beyond P_SR at null.
    assert 0.85 * PSR < _at(m, "HF", 3e-4, 0) <= PSR
    assert abs(_at(m, "HF", 0.0, -3)) > PSR
    code, so, se = _run(["map", "--out", str(tmp_path / "all")], capsys)
    assert code == 0, se
    df = pd.read_csv(tmp_path / "all" / "map.csv", comment="#")
    assert list(dict.fromkeys(df.model)) == list(ehsvctl.VALVE_MODELS)
