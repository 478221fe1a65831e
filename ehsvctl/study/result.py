"""A finished study: the case table, its sensitivity, Pareto front and files."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

# the front lives in .pareto (the figures read it too); re-exported
from .pareto import pareto_mask

if TYPE_CHECKING:
    from collections.abc import Sequence

    import pandas as pd
    from matplotlib.figure import Figure


__all__ = ["StudyResult", "pareto_mask"]


@dataclass
class StudyResult:
    """Table (one row per run), spec and run record (``study.json``).

    Attributes
    ----------
    table : pandas.DataFrame
        ``run, valve, <factors SI>, <metrics SI>, status, message, solver``.
    spec : StudySpec
    info : dict
        Spec, versions, engine, timings, failures (``study.json``).
    """

    table: Any
    spec: Any
    info: dict = field(default_factory=dict)
    _sens: Any = field(default=None, repr=False)

    def __repr__(self):
        n = len(self.table)
        bad = int((self.table["status"] != "ok").sum())
        return f"StudyResult({n} runs, {bad} failed, metrics {', '.join(self.spec.metrics)})"

    def to_pandas(self) -> pd.DataFrame:
        """The case table (a copy)."""
        return self.table.copy()

    def units(self) -> dict[str, str]:
        """SI unit of every table column (``-`` for labels, ``1`` for counts)."""
        from .figures import factor_unit
        from .metrics import METRICS

        u = {"run": "1", "valve": "-", "status": "-", "message": "-", "solver": "-"}
        s = self.spec
        u.update({f: factor_unit(f, s.valves, s) or "-" for f in s.factor_names})
        u.update({m: METRICS[m].unit or "-" for m in self.spec.metrics})
        return u

    def sensitivity(self) -> pd.DataFrame:
        """Sensitivity indices: ``metric, factor, index, value, conf, valve`` (see
        :mod:`ehsvctl.study.sensitivity`)."""
        if self._sens is None:
            from .sensitivity import sensitivity

            self._sens, skipped = sensitivity(self.table, self.spec)
            self.info["sensitivity_skipped"] = [list(s) for s in skipped]
        return self._sens

    def pareto(self, metrics: Sequence[str] | None = None) -> pd.DataFrame:
        """Rows on the Pareto front of two metrics (default: the spec's ``pareto``)."""
        from .metrics import METRICS

        m = tuple(metrics or self.spec.pareto or self.spec.metrics[:2])
        if len(m) != 2:
            raise ValueError(f"pareto needs two metrics, got {list(m)}")
        t = self.table[self.table["status"] == "ok"]
        mask = pareto_mask(t[m[0]], t[m[1]], tuple(METRICS[k].sense for k in m))
        return t[mask].sort_values(m[0])

    def plot(self, kind: str = "scatter", **kwargs: Any) -> Figure:
        """``"scatter"`` (factors against metrics), ``"indices"`` (sensitivity
        bars), ``"pareto"`` or a plug-in's (``"roc"``: a monitor study,
        :mod:`ehsvctl.twin.detection`); returns the figure."""
        from .figures import plot_kinds

        kinds = plot_kinds()
        fn: Any = kinds.get(kind)
        if fn is None:
            raise ValueError(f"kind={kind!r}; allowed: {', '.join(map(repr, kinds))}")
        return fn(self, **kwargs)

    def save(
        self,
        out: str | Path,
        force: bool = False,
        names: Sequence[str] | None = None,
        parallel: bool = False,
    ) -> Path:
        """Write the whole output set to ``out`` at once (all files or none);
        ``parallel``: a forked helper draws every other figure meanwhile."""
        from .._version import __version__
        from ..io import jsonable, output_dir, write_csv, write_parquet
        from .figures import figure_names, write_figures

        names = tuple(names) if names else (
            "results.parquet", "results.csv", "study.json", "sensitivity.csv",
            "results.csv-metadata.json", "sensitivity.csv-metadata.json",
            *figure_names(self.spec),
        )  # fmt: skip
        sens = self.sensitivity()
        with output_dir(out, names, force=force) as tmp:

            def tables():
                units = self.units()
                meta = dict(spec_digest=self.spec.digest(), version=__version__)
                write_parquet(self.table, tmp / "results.parquet", units, meta)
                write_csv(self.table, tmp / "results.csv", units)
                # value: 1 for Sobol' indices and Spearman, the metric's unit for Morris
                write_csv(sens, tmp / "sensitivity.csv", dict.fromkeys(sens.columns, "-"))

            write_figures(self, tmp, parallel, meanwhile=tables)  # tables while a helper draws
            (tmp / "study.json").write_text(json.dumps(jsonable(self.info), indent=2))
        return Path(out)

    @classmethod
    def load(cls, out: str | Path) -> StudyResult:
        """Read a finished study's folder back (table, spec, record)."""
        import pandas as pd

        from .spec import StudySpec

        out = Path(out)
        try:
            info = json.loads((out / "study.json").read_text())
            table = pd.read_parquet(out / "results.parquet")
        except (OSError, ValueError) as exc:
            raise ValueError(f"{out} is not a finished study folder: {exc}") from None
        return cls(table, StudySpec.from_dict(info["spec"], source=info.get("source", "")), info)
