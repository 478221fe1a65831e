"""Type aliases used in the public signatures."""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArrayLike", "Expr", "FloatArray"]

#: A float, numpy array or CasADi SX/MX expression: the laws and components are written
#: once for numpy and CasADi, so their arguments and results may be any of these.
Expr: TypeAlias = Any
#: A numpy array of floats (SI values).
FloatArray: TypeAlias = NDArray[np.float64]
