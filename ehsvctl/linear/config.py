"""TOML configuration of tuning and reports: ``[eha]``, ``[envelope]``, ``[tune]``.

Example::

    [eha]
    kp = 2.0                 # A/m, starting gain (any EHAParams field)

    [envelope]
    psr = [12e6, 20e6]       # Pa
    load = [-0.5, 0.0, 0.5]  # fraction of the stall force at each P_SR
    speed = [0.0, 0.25]      # fraction of the no-load speed
    com = [0.0]              # m
    models = ["C5", "HF"]

    [tune]
    gm = 6.0                 # dB
    pm = 45.0                # deg

Tables other commands read (``[scenario]``, ``[valve]``, ``[bench]``) are
ignored here; any other top-level key is an error.
"""

from __future__ import annotations

from pathlib import Path

from .._params import load_toml

__all__ = ["load_config"]

_OURS = ("eha", "envelope", "tune")
_OTHERS = ("scenario", "valve", "bench")


def load_config(path: str | Path | None):
    """``(EHAParams, Envelope or None, {"gm":..., "pm":...})`` from a TOML file."""
    from ..eha import EHAParams
    from .tune import Envelope

    if path is None:
        return EHAParams(), None, {}
    data = load_toml(path)
    tables = [k for k, v in data.items() if isinstance(v, dict)]
    if not tables:  # a flat file of EHA parameters
        return EHAParams.from_dict(data, where=f" in {path}"), None, {}
    unknown = sorted(set(data) - set(_OURS) - set(_OTHERS))
    if unknown:
        raise ValueError(
            f"unknown table(s)/key(s) {', '.join(unknown)} in {path}; "
            f"allowed: {', '.join(_OURS + _OTHERS)}"
        )
    params = EHAParams.from_dict(data.get("eha", {}), where=f" in {path} [eha]")
    env = data.get("envelope")
    try:
        envelope = Envelope.from_dict(env) if env is not None else None
    except TypeError as exc:
        raise ValueError(f"malformed [envelope] in {path}: {exc}") from None
    tune = dict(data.get("tune", {}))
    bad = sorted(set(tune) - {"gm", "pm"})
    if bad:
        raise ValueError(f"unknown [tune] key(s) {', '.join(bad)} in {path}; allowed: gm, pm")
    return params, envelope, tune
