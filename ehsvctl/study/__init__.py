"""Trade studies: a spec as data, samplers, metrics, a runner (local or Dask),
resumable chunked results, global sensitivity and figures.

Metrics, categorical factors and run stages come from the plug-in registry
:mod:`ehsvctl.plugins` (the twin's: :mod:`ehsvctl.twin.study`); this package
imports nothing of ``ehsvctl.twin``."""

from .metrics import METRICS, Metric, register_metric
from .result import StudyResult
from .runner import Study
from .sampling import design
from .spec import Factor, StudySpec

__all__ = [
    "Study",
    "StudySpec",
    "StudyResult",
    "Factor",
    "METRICS",
    "Metric",
    "register_metric",
    "design",
]
