"""Design optimisation with exact sensitivities (``ehsvctl optimize``).

A problem is data (:mod:`.spec`); the NLP (:mod:`.problem`) is solved by
IPOPT with derivatives through the integrator and the linearisation
(:mod:`.simgraph`, :mod:`.margins`, :mod:`.plantgraph`), from several starts
(:mod:`.driver`); two objectives give a Pareto front (:mod:`.pareto`); the
optimum is re-checked apart (:mod:`.recheck`) and written as one output set
(:mod:`.output`).  See ``docs/optimize.md``.
"""

from .api import optimize
from .driver import OptimizeResult
from .spec import OptimizeSpec, load_spec, spec_from_dict

__all__ = ["optimize", "OptimizeResult", "OptimizeSpec", "load_spec", "spec_from_dict"]
