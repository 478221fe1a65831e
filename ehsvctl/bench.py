"""The seed's EHA test bench (section 7): every valve model against HF.

:func:`run_bench` runs the same scenario (seed Figures 7-8 by default) with
every requested valve model and always with HF, the reference; it returns a
:class:`BenchResult` with the tidy trajectories on a common grid, the NRMSE
table of seed Figure 9, figures and the run record written to ``run.json``.
"""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import guard
from ._progress import bar as progress_bar
from .bench_figures import REFERENCE, plot_bench, plot_nrmse, plot_signals
from .io import file_record, jsonable, versions
from .metrics import NRMSE_SIGNALS, nrmse_table
from .valves import VALVE_MODELS, check_models

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from .eha import EHAParams, Scenario


__all__ = [
    "run_bench",
    "BenchResult",
    "plot_bench",
    "plot_signals",
    "plot_nrmse",
    "REFERENCE",
    "OUTPUT_NAMES",
    "SIGNALS",
    "DT_MAX",
]

#: Columns of ``trajectories.csv`` (after ``model``), SI units.
SIGNALS = ("t", "com", "x", "v", "xs", "p12", "q", "i", "psr", "load")
#: Largest output grid step [s] of the bench.
DT_MAX = 0.1
#: Files written by :meth:`BenchResult.save`.
OUTPUT_NAMES = (
    "trajectories.csv",
    "nrmse.csv",
    "trajectories.csv-metadata.json",  # the CSVs' units (W3C CSVW)
    "nrmse.csv-metadata.json",
    "bench.png",
    "signals.png",
    "nrmse.png",
    "run.json",
)


def _order(models: Iterable[str] | None) -> tuple[str, ...]:
    """Validated model names in registry order, HF always included."""
    if models is None:
        names = set(VALVE_MODELS)
    else:
        names = set(check_models(models, "models"))
    names.add(REFERENCE)
    # HF first: it is the reference, so fail fast if it cannot run.
    return (REFERENCE,) + tuple(m for m in VALVE_MODELS if m in names and m != REFERENCE)


def _load_params(params):
    from .eha import EHAParams

    if params is None or isinstance(params, EHAParams):
        return params
    if isinstance(params, (str, Path)):
        return EHAParams.from_toml(params)
    raise ValueError(
        f"params must be an EHAParams, a TOML path or None, got {type(params).__name__}"
    )


def _params_source(given, params) -> str:
    """How the run's EHA parameters were given (figure titles, run.json)."""
    from .eha import EHAParams

    if isinstance(given, (str, Path)):
        return str(given)
    return "built-in defaults" if params in (None, EHAParams()) else "EHAParams (custom)"


def _skipped(names, params) -> dict:
    """Laws that cannot run with ``params`` and why: on the compressible plant the
    chambers are driven by the valve's flow, so a law without a flow form (its P12
    saturates independently of flow: C1, C2, C3) has no compressible version."""
    from .valves import valve

    if params is None or not params.compressible:
        return {}
    return {
        n: "no flow form (its P12 saturates independently of flow), so it cannot drive "
        "compressible chambers; run it with compressible = false"
        for n in names
        if n != REFERENCE and not valve(n).has_flow_form
    }


def _load_scenario(scenario):
    from .eha import Scenario, seed_scenario

    if scenario is None:
        return seed_scenario()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return Scenario.from_toml(scenario)
    raise ValueError(
        f"scenario must be a Scenario, a TOML path or None, got {type(scenario).__name__}"
    )


def _on_grid(df, grid: np.ndarray):
    """The simulator's table sampled on ``grid`` (it normally is already)."""
    import pandas as pd

    t = df["t"].to_numpy()
    if len(t) == len(grid) and np.allclose(t, grid, rtol=0.0, atol=1e-9):
        out = df.copy()
        out["t"] = grid
        return out
    cols = {"t": grid}
    for c in SIGNALS[1:]:
        y = df[c].to_numpy()
        # inputs are piecewise constant: sample-and-hold; states: interpolate
        if c in ("com", "psr", "load"):
            idx = np.clip(np.searchsorted(t, grid + 1e-12, side="right") - 1, 0, len(t) - 1)
            cols[c] = y[idx]
        else:
            cols[c] = np.interp(grid, t, y)
    return pd.DataFrame(cols)


@dataclass
class BenchResult:
    """Outcome of :func:`run_bench`.

    Attributes
    ----------
    trajectories : pandas.DataFrame
        Tidy table ``model, t, com, x, v, xs, p12, q, i, psr, load`` (SI),
        every model on the same grid.
    nrmse : pandas.DataFrame
        ``model, signal, nrmse_pct`` against HF for x, v, xs, p12.
    run_info : dict
        Parameters, scenario, versions, solver statistics and wall times
        (the content of ``run.json``).
    results : dict
        The simulator's result object per model.
    """

    trajectories: Any
    nrmse: Any
    run_info: dict
    results: dict = field(default_factory=dict, repr=False)

    @property
    def models(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.trajectories["model"]))

    def model(self, name: str) -> pd.DataFrame:
        """Trajectory table of one model (SI columns)."""
        if name not in self.models:
            raise ValueError(
                f"model {name!r} not in this bench; present: {', '.join(self.models)}"
            )
        g = self.trajectories[self.trajectories["model"] == name]
        return g.drop(columns="model").reset_index(drop=True)

    @property
    def invalid(self) -> tuple[str, ...]:
        """``"model X: reason"`` for every result flagged by :mod:`ehsvctl.plausibility`."""
        return tuple(f"model {m}: {why}" for m, r in self.results.items() for why in r.invalid)

    def to_pandas(self) -> pd.DataFrame:
        """The tidy trajectory table (same as :attr:`trajectories`)."""
        return self.trajectories

    def nrmse_wide(self) -> pd.DataFrame:
        """NRMSE% as a model x signal table."""
        w = self.nrmse.pivot(index="model", columns="signal", values="nrmse_pct")
        order = [m for m in self.models if m in w.index]
        return w.loc[order, [s for s in NRMSE_SIGNALS if s in w.columns]]

    @property
    def title(self) -> str:
        """Figure title naming the scenario and the parameter source."""
        sc = self.run_info.get("scenario_name", "")
        par = self.run_info.get("params_source", "")
        plant = self.run_info.get("plant", "")
        parts = [
            f"{plant} plant" if plant else "",
            f"scenario: {sc}" if sc else "",
            f"parameters: {par}" if par else "",
        ]
        return "; ".join(["EHA test bench", *filter(None, parts)])

    def plot(
        self, models: Sequence[str] | None = None, ncols: int = 3, title: str | None = None
    ) -> Figure:
        """Seed Figures 7-8: Com, x_J and HF's x_J per model, F_R and P_SR
        (``title`` default: :attr:`title`)."""
        return plot_bench(self.trajectories, models, ncols, title or self.title)

    def plot_signals(self, models: Sequence[str] | None = None) -> Figure:
        """Every scored signal (x, v, xs, p12) of every model against HF."""
        return plot_signals(self.trajectories, self.nrmse, models=models, title=self.title)

    def plot_nrmse(self) -> Figure:
        """Seed Figure 9: grouped bars of NRMSE% per model and signal."""
        head = "Normalised RMS error against HF (cf. seed Figure 9)"
        return plot_nrmse(self.nrmse, title=self.title.replace("EHA test bench", head, 1))

    def __repr__(self) -> str:
        w = self.nrmse_wide() if len(self.nrmse) else None
        scores = ", ".join(f"{m} {w.loc[m, 'x']:.2f} %" for m in w.index) if w is not None else "-"
        info = self.run_info
        fails = info.get("failures") or {}
        failed = f"; failed: {', '.join(fails)}" if fails else ""
        return (
            f"<BenchResult {len(self.models)} models vs {REFERENCE}, "
            f"{info.get('scenario_name', 'scenario')}, t_end {info.get('t_end', '?')} s, "
            f"dt {info.get('dt', '?')} s; NRMSE x [%]: {scores}{failed}>"
        )

    def _repr_html_(self) -> str:
        import html

        cap = html.escape(f"{self.title}: NRMSE against {REFERENCE} [%]")
        table = self.nrmse_wide().to_html(float_format=lambda v: f"{v:.2f}")
        return f"<p><b>{cap}</b></p>{table}"

    def save(self, out: str | Path, force: bool = False, progress: bool | None = False) -> Path:
        """Write :data:`OUTPUT_NAMES` into ``out`` (temporary dir, then rename).

        Existing files are kept unless ``force``; a failure leaves none half-written.
        ``progress`` shows a bar on stderr while the figures are drawn (seconds).
        """
        from ._mpl import pyplot_for_files

        plt = pyplot_for_files()

        from .eha.results import UNITS
        from .io import NO_UNIT, output_dir, write_csv

        with output_dir(out, OUTPUT_NAMES, force=force) as tmp:
            units = {"model": NO_UNIT, **UNITS}
            write_csv(self.trajectories, tmp / "trajectories.csv", units, float_format="%.9g")
            units = dict(model=NO_UNIT, signal=NO_UNIT, nrmse_pct="%")
            write_csv(self.nrmse, tmp / "nrmse.csv", units, float_format="%.6g")
            figures = (
                ("bench.png", self.plot),
                ("signals.png", self.plot_signals),
                ("nrmse.png", self.plot_nrmse),
            )
            bar = progress_bar(figures, "ehsvctl bench: figures", "fig", progress)
            for name, plot in bar:
                bar.set_postfix_str(name)
                fig = plot()
                fig.savefig(tmp / name, dpi=100)
                plt.close(fig)
            (tmp / "run.json").write_text(json.dumps(jsonable(self.run_info), indent=2) + "\n")
        return Path(out)


def run_bench(
    models: Iterable[str] | None = None,
    params: EHAParams | str | Path | None = None,
    scenario: Scenario | str | Path | None = None,
    progress: bool | None = True,
    dt: float = 1e-3,
    keep_going: bool = False,
    valve_params: dict | None = None,
    jit: bool = False,
    solver: str = "auto",
    hf_params: dict | None = None,
    max_wall_time: float | None = None,
) -> BenchResult:
    """Run the EHA test bench with every model; HF is always run as the reference.

    Parameters
    ----------
    models : iterable of str, optional
        Valve models (default: all of :data:`ehsvctl.VALVE_MODELS`). HF is
        added if missing.
    params : EHAParams or path, optional
        EHA parameters (or a TOML file of them); default: the EHA defaults.
    scenario : Scenario or path, optional
        Input timelines; default :func:`ehsvctl.seed_scenario` (seed section 7).
    progress : bool or None
        Show a tqdm bar on stderr (None: only when stderr is a terminal).
    dt : float
        Output grid step [s] (default 1 ms, the seed's sampling).
    keep_going : bool
        If a compact model's simulation fails, record the failure in
        ``run_info["failures"]`` and go on without it (default: raise).  A
        failure of HF, the reference, always raises.
    valve_params : dict, optional
        Overrides of the compact laws' parameters (``xss``, ``gpq``, ``clk``,
        ``pvap``), applied to every model but HF, e.g. the values
        :func:`ehsvctl.characterise` identifies on the HF valve.
    jit : bool
        Compile each model with the C compiler (see :meth:`ehsvctl.EHA.simulate`);
        falls back with a warning where there is none.  Off by default: the
        compilation (~1 s per model) outweighs the gain on one scenario.
    solver : {"auto", "rosenbrock"}
        Integrator (see :meth:`ehsvctl.EHA.simulate`): CVODES/IDAS by default;
        ``"rosenbrock"`` fails on C2 at the seed bench (use ``keep_going``).
    hf_params : dict, optional
        Overrides of the reference HF valve's parameters, e.g.
        ``HFParams.preset("near-zero-lap")`` (``docs/hf.md``).
    max_wall_time : float, optional
        Wall-clock budget [s] of the whole bench; default: the enclosing one,
        else 900 s (:mod:`ehsvctl.guard`).  Past it: BudgetExceeded (never
        skipped by ``keep_going``).

    Returns
    -------
    BenchResult

    Raises
    ------
    ValueError
        Unknown model, bad ``dt``, malformed parameter or scenario TOML.
    ehsvctl.SimulationError
        An integrator failed (HF always; others unless ``keep_going``).

    Examples
    --------
    >>> import ehsvctl
    >>> b = ehsvctl.run_bench(models=["C5"], progress=False)
    >>> b.models
    ('C5', 'HF')
    >>> round(float(b.nrmse_wide().loc["C5", "x"]), 1)  # x_J NRMSE against HF [%]
    4.5
    """
    import pandas as pd

    from .eha import EHA, SimulationError
    from .errors import BudgetExceeded

    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= DT_MAX):
        raise ValueError(f"dt={dt!r} is out of range; allowed range (0, {DT_MAX:g}] s")
    names = _order(models)
    eha_params = _load_params(params)
    skipped = _skipped(names, eha_params)
    names = tuple(n for n in names if n not in skipped)
    sc = _load_scenario(scenario)
    t_end = float(sc.t_end)
    guard.check_count("t_end/dt", t_end / dt, guard.MAX_SAMPLES, "output samples")
    grid = np.round(np.arange(0.0, t_end + 0.5 * dt, dt), 12)

    tables, results, solver_stats, walls, valve_records, failures = [], {}, {}, {}, {}, {}
    eha_record = None
    t_all = time.perf_counter()
    bar = progress_bar(names, "ehsvctl bench", "model", progress)
    with guard.budget("bench", "bench", max_wall_time):
        for name in bar:
            bar.set_postfix_str(name)
            t0 = time.perf_counter()
            eha = EHA(
                valve=name,
                params=eha_params,
                valve_params=hf_params if name == REFERENCE else valve_params,
            )
            t1 = time.perf_counter()
            try:
                res = eha.simulate(sc, t_end=t_end, dt=dt, jit=bool(jit), solver=solver)
            except SimulationError as exc:
                exc.model = exc.model or name
                if name == REFERENCE or not keep_going or isinstance(exc, BudgetExceeded):
                    raise
                failures[name] = " ".join(exc.reason.split())  # the record, without advice
                continue
            t2 = time.perf_counter()
            df = _on_grid(res.to_pandas(), grid)
            df.insert(0, "model", name)
            tables.append(df)
            results[name] = res
            stats = dict(getattr(res, "stats", {}))
            # one build time: the EHA graph plus its integrators (0 when cached)
            build = (t1 - t0) + float(stats.pop("build_time", 0.0) or 0.0)
            for k in ("wall_time", "total_time"):
                stats.pop(k, None)
            solver_stats[name] = jsonable(stats)
            walls[name] = dict(build_s=build, simulate_s=(t2 - t0) - build)
            valve_records[name] = jsonable(eha.valve.params)
            if eha_record is None:
                eha_record = jsonable(eha.params)
    bar.close()
    traj = pd.concat(tables, ignore_index=True)
    order = [m for m in names if m != REFERENCE and m not in failures] + [REFERENCE]
    traj["model"] = pd.Categorical(traj["model"], categories=order, ordered=True)
    traj = traj.sort_values(["model", "t"], kind="stable").reset_index(drop=True)
    traj["model"] = traj["model"].astype(str)
    scores = nrmse_table(traj, reference=REFERENCE)

    run_info = dict(
        tool="ehsvctl bench",
        scenario_name=sc.label,
        params_source=_params_source(params, eha_params),
        created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        models=list(order),
        reference=REFERENCE,
        dt=dt,
        t_end=t_end,
        jit=bool(jit),
        parameters=dict(eha=eha_record, valves=valve_records),
        scenario=jsonable(sc),
        versions=versions("pandas"),
        machine=dict(
            platform=platform.platform(),
            processor=platform.processor(),
            python=sys.version.split()[0],
        ),
        solver_stats=solver_stats,
        wall_time_s=dict(per_model=walls, total=time.perf_counter() - t_all),
        nrmse_pct={f"{r.model}/{r.signal}": r.nrmse_pct for r in scores.itertuples()},
        failures=failures,
        plant="compressible" if eha_record and eha_record.get("compressible") else "rigid",
        # laws left out of a compressible bench, with the reason (no flow form)
        skipped=skipped,
        options=dict(keep_going=bool(keep_going), solver=solver, jit=bool(jit)),
        inputs={
            k: file_record(v)
            for k, v in dict(params=params, scenario=scenario).items()
            if isinstance(v, (str, Path))
        },
        # ehsvctl.plausibility's verdict per model (reasons empty: valid)
        validity={m: dict(valid=r.valid, reasons=list(r.invalid)) for m, r in results.items()},
    )
    return BenchResult(trajectories=traj, nrmse=scores, run_info=run_info, results=results)
