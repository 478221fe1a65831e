"""Compiled numeric view of an EHA DAE (``eha.dae(loop=...)``), cached per EHA.

One place turns the symbolic contract (``m.x`` scaled states, ``m.z``
algebraic unknowns, ``m.u`` inputs, ``m.ode``, ``m.alg``, ``m.outputs``,
``m.x_scale``) into CasADi Functions: right-hand sides, AD Jacobians and
outputs.  Building them costs milliseconds; evaluating them microseconds, so
trim/linearise reuse the cache.

Every Function takes the model parameters ``p`` as a fourth input (an empty
column for a plain EHA; a :class:`~ehsvctl.eha.parametric.EHAPoint` passes its
``p_values``), so one compiled model serves every design point of a
parametric EHA.  The state scales are the point's: use ``eha.x_scale()``
(``cm.x_scale`` is the one of the EHA the model was compiled from).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["CompiledDAE", "compiled", "OUTPUTS"]

#: outputs the linearisation exposes, in this order (when the model has them)
OUTPUTS = ("x", "v", "xs", "p12", "i", "q")

#: compiled models by (EHA class, law, valve params, EHA params, loop): equal
#: EHAs built again (as tuning does per call) reuse the Functions.  LRU-bounded.
_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 64


def _sym_like(e, n, name):
    return (ca.MX if isinstance(e, ca.MX) else ca.SX).sym(name, n)


class CompiledDAE:
    """Numeric Functions of one EHA DAE in scaled states."""

    def __init__(self, eha, loop: str):
        if loop not in ("closed", "open"):
            raise ValueError(f"loop={loop!r}; allowed: 'closed', 'open'")
        m = eha.dae(loop=loop)
        self.model = m
        self.loop = loop
        x, u = m.x, m.u
        z = m.z if (m.z is not None and m.z.numel() > 0) else _sym_like(x, 0, "z")
        p = m.p if m.p is not None else _sym_like(x, 0, "p")
        self.nx, self.nz, self.nu, self.np = x.numel(), z.numel(), u.numel(), p.numel()
        self.param_names = tuple(m.param_names)
        self.state_names = tuple(m.state_names)
        self.alg_names = tuple(getattr(m, "alg_names", ()) or ())
        self.input_names = tuple(m.input_names)
        self.output_names = tuple(n for n in OUTPUTS if n in m.outputs)
        self.x_scale = np.asarray(m.x_scale, dtype=float).ravel()
        if self.x_scale.size != self.nx:
            raise ValueError(f"EHA x_scale has {self.x_scale.size} entries for {self.nx} states")
        alg = m.alg if self.nz else type(x)(0, 1)
        y = ca.vertcat(*[m.outputs[n] for n in self.output_names])
        args = [x, z, u, p]
        self.f = ca.Function("f", args, [m.ode])
        self.g = ca.Function("g", args, [alg])
        self.y = ca.Function("y", args, [y])
        self.all_output_names = tuple(m.outputs)
        self.y_all = ca.Function("y_all", args, [ca.vertcat(*m.outputs.values())])
        jac = [ca.jacobian(e, v) for e in (m.ode, alg, y) for v in (x, z, u)]
        self.jac = ca.Function("dae_jac", args, jac)
        self.x_sym, self.z_sym, self.u_sym, self.p_sym = x, z, u, p
        self.ode, self.alg, self.yexpr = m.ode, alg, y
        # which scaled state is the jack position (for steady motion at v)
        dx = np.asarray(
            ca.Function("dydx", args, [ca.jacobian(m.outputs["x"], x)])(
                np.ones(self.nx), np.zeros(self.nz), np.ones(self.nu), eha.p_values
            )
        ).ravel()
        self.ix = int(np.argmax(np.abs(dx)))
        #: states that translate with the jack in steady motion (rod and load side)
        self.moving = tuple(
            sorted({self.ix} | {k for k, n in enumerate(self.state_names) if n in ("x", "x_load")})
        )
        #: per-model cache of derived integrators and helpers (trim, sine dwell, ...)
        self._sim: dict[Any, Any] = {}

    def index(self, name: str, kind: str = "input") -> int:
        names = {
            "input": self.input_names,
            "output": self.output_names,
            "state": self.state_names,
        }[kind]
        if name not in names:
            raise ValueError(f"unknown {kind} signal {name!r}; allowed: {', '.join(names)}")
        return names.index(name)

    def u_vector(self, **values) -> np.ndarray:
        u = np.zeros(self.nu)
        for k, v in values.items():
            u[self.index(k)] = float(v)
        return u


def compiled(eha, loop: str = "closed") -> CompiledDAE:
    """The cached :class:`CompiledDAE` of ``eha`` for ``loop`` (shared by every
    point of a parametric EHA)."""
    key = (type(eha).__qualname__, eha.cache_key, loop)
    cm = _CACHE.get(key)
    if cm is None:
        cm = CompiledDAE(eha, loop)
        _CACHE[key] = cm
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    return cm
