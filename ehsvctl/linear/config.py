"""TOML configuration of tuning and reports: ``[eha]``, ``[envelope]``, ``[tune]``.

Example::

    [eha]
    kp = 2.0                 # A/m, starting gain (any EHAParams field)

    [envelope]
    psr = [12e6, 20e6]             # Pa
    load = [-0.5, 0.0, 0.5]        # fraction of the static stall force at each P_SR
    velocity = [-0.05, 0.0, 0.05]  # m/s (or speed = fractions of the no-load speed)
    position = [0.0, 0.9]          # fraction of the half stroke (or com = [m])
    beta = [1.0, 0.6667]           # fraction of the nominal bulk modulus
    models = ["C5", "HF"]

    [tune]
    gm = 6.0                 # dB
    pm = 45.0                # deg
    compressible = true      # false: design on the rigid-oil plant
    pressure_feedback = true # false: P only
    corner_range = [10.0, 300.0]   # rad/s, searched w_pf
    hf_presets = ["seed", "near-zero-lap"]  # HF geometries the envelope covers

    [valve.HF]               # valve-law parameter overrides (any law)
    lap_s = 1e-6

Tables other commands read (``[scenario]``, ``[bench]``) are ignored here;
any other top-level key is an error.
"""

from __future__ import annotations

from pathlib import Path

from .._params import load_toml

__all__ = ["load_config"]

_OURS = ("eha", "envelope", "tune")
_OTHERS = ("scenario", "valve", "bench")


#: [tune] keys and their types
TUNE_KEYS = {"gm": float, "pm": float, "compressible": bool, "pressure_feedback": bool,
             "corner_range": list, "hf_presets": list}  # fmt: skip


def load_config(path: str | Path | None):
    """``(EHAParams, Envelope or None, tune options, valve_params)`` from a TOML file.

    tune options: ``gm``, ``pm`` [dB, deg], ``compressible`` (false: the rigid
    plant; if absent, ``[eha] compressible`` where given, so a design saved by
    ``tune --save`` is reported on its plant), ``pressure_feedback`` (false: P
    only), ``corner_range`` [rad/s], ``hf_presets`` (HF geometries, see
    :func:`~ehsvctl.linear.tune.tune_gain`);
    valve_params: ``[valve.<law>]`` tables of valve-law parameter overrides.
    """
    from ..eha import EHAParams
    from .tune import Envelope

    if path is None:
        return EHAParams(), None, {}, {}
    data = load_toml(path)
    tables = [k for k, v in data.items() if isinstance(v, dict)]
    if not tables:  # a flat file of EHA parameters
        return EHAParams.from_dict(data, where=f" in {path}"), None, {}, {}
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
    bad = sorted(set(tune) - set(TUNE_KEYS))
    if bad:
        raise ValueError(
            f"unknown [tune] key(s) {', '.join(bad)} in {path}; allowed: {', '.join(TUNE_KEYS)}"
        )
    for k, v in tune.items():
        want = TUNE_KEYS[k]
        ok = (
            isinstance(v, bool)
            if want is bool
            else isinstance(v, want) and not isinstance(v, bool)
        )
        if want is float:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool)
        if k == "hf_presets" and ok:
            ok = all(isinstance(n, str) for n in v)
        if not ok or (k == "corner_range" and len(v) != 2):
            what = {"corner_range": "[lo, hi] in rad/s", "hf_presets": "a list of HF preset names"}
            raise ValueError(
                f"[tune] {k} = {v!r} in {path}; allowed: {what.get(k, want.__name__)}"
            )
    if "hf_presets" in tune:
        from .tune import _check_presets

        try:
            _check_presets(tune["hf_presets"], envelope or Envelope())
        except ValueError as exc:
            raise ValueError(f"[tune] {exc} (in {path})") from None
    # a saved design names its plant: [eha] compressible sets it unless [tune] does
    eha = data.get("eha", {})
    if "compressible" in eha and "compressible" not in tune:
        tune["compressible"] = bool(params.compressible)
    return params, envelope, tune, _valve_tables(data.get("valve", {}), path)


def _valve_tables(valve, path):
    from ..valves import VALVE_MODELS
    from ..valves import valve as make_valve

    out = {}
    for law, table in valve.items():
        if law not in VALVE_MODELS or not isinstance(table, dict):
            raise ValueError(
                f"[valve.{law}] in {path}: a table of parameters per valve law; allowed laws: "
                f"{', '.join(VALVE_MODELS)}"
            )
        make_valve(law, **table)  # validates every field (unknown names, ranges)
        out[law] = dict(table)
    return out
