"""The valve-law registry: adding a law is one file and one entry here."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .a import ModelA
from .base import FLOW_FORMS, ValveLaw
from .c1 import ModelC1
from .c2 import ModelC2
from .c3 import ModelC3
from .c5 import ModelC5
from .c5lq import ModelC5LQ
from .hf import HF
from .linear import Linear

if TYPE_CHECKING:
    from .._params import Params


_LAWS: dict[str, type[ValveLaw]] = {
    "linear": Linear,
    "A": ModelA,
    "C1": ModelC1,
    "C2": ModelC2,
    "C3": ModelC3,
    "C5": ModelC5,
    "C5LQ": ModelC5LQ,
    "HF": HF,
}

#: Names of the registered valve laws: the seed's, in its order, then ours.
VALVE_MODELS: tuple[str, ...] = tuple(_LAWS)
#: The seven laws the seed compares (its Figures 6-9).
SEED_MODELS: tuple[str, ...] = ("linear", "A", "C1", "C2", "C3", "C5", "HF")
#: The laws with a flow form Q_J(x_S, P12, P_SR): they can drive compressible chambers.
FLOW_FORM_MODELS: tuple[str, ...] = tuple(n for n, c in _LAWS.items() if c.has_flow_form)
FLOW_FORMS[:] = FLOW_FORM_MODELS  # the base class's messages name them


def check_models(models, what: str = "models") -> tuple[str, ...]:
    """A validated tuple of registry names: a non-empty sequence of known,
    distinct names (a single name is accepted); ValueError/TypeError naming ``what``."""
    if isinstance(models, str):
        models = (models,)
    try:
        names = tuple(models)
    except TypeError:
        raise TypeError(
            f"{what}={models!r} must be a sequence of valve-law names "
            f"(allowed: {', '.join(VALVE_MODELS)})"
        ) from None
    if not names:
        raise ValueError(f"{what} is empty; give at least one of {', '.join(VALVE_MODELS)}")
    bad = [n for n in names if not isinstance(n, str) or n not in VALVE_MODELS]
    if bad:
        raise ValueError(
            f"unknown valve model(s) {', '.join(map(str, bad))}; "
            f"allowed: {', '.join(VALVE_MODELS)} (in {what})"
        )
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{what} lists {', '.join(dup)} more than once; give each model once")
    return names


def law_class(name: str) -> type[ValveLaw]:
    """The class registered under ``name``; unknown names raise ValueError."""
    try:
        return _LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown valve model {name!r}; allowed: {', '.join(VALVE_MODELS)}"
        ) from None


def valve(name: str, params: Params | None = None, **overrides: Any) -> ValveLaw:
    """Create a valve law by name.

    Parameters
    ----------
    name : str
        One of :data:`VALVE_MODELS`.
    params : Params, optional
        A complete parameter instance of the law's ``Params`` class.
    **overrides
        Parameter values replacing the defaults, in SI units.

    Returns
    -------
    ValveLaw
        Object with ``.p12(xs, q, psr)``, ``.expr``, ``.function`` and
        ``.params``.

    Examples
    --------
    >>> import ehsvctl
    >>> v = ehsvctl.valve("C5", clk=0.0)
    >>> float(v.p12(2e-4, 0.0, 20e6)) / 1e6
    20.0
    """
    return law_class(name)(params, **overrides)
