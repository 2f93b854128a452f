"""Tiny array-backend shim so each model is written once for numpy and CasADi.

A model function takes ``xp`` (``NUMPY``, ``MATH`` or ``CASADI``) and only calls the
operations below, so the same expression yields numbers for simulation and a
symbolic graph with exact derivatives for fitting.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

NUMPY = SimpleNamespace(
    name="numpy",
    exp=np.exp,
    expm1=np.expm1,
    log1p=np.log1p,
    tanh=np.tanh,
    sin=np.sin,
    cos=np.cos,
    sqrt=np.sqrt,
    fabs=np.abs,
    floor=np.floor,
    fmax=np.maximum,
    fmin=np.minimum,
    sign=np.sign,
    where=np.where,
)


def _scalar_sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


MATH = SimpleNamespace(
    name="math",
    exp=math.exp,
    expm1=math.expm1,
    log1p=math.log1p,
    tanh=math.tanh,
    sin=math.sin,
    cos=math.cos,
    sqrt=math.sqrt,
    fabs=abs,
    floor=math.floor,
    fmax=max,
    fmin=min,
    sign=_scalar_sign,
    where=lambda c, a, b: a if c else b,
)
"""Scalar backend for the fine-step simulation loops (python floats are ~10x faster than numpy scalars)."""


def _casadi_namespace() -> SimpleNamespace:
    import casadi as ca

    return SimpleNamespace(
        name="casadi",
        exp=ca.exp,
        expm1=ca.expm1,
        log1p=ca.log1p,
        tanh=ca.tanh,
        sin=ca.sin,
        cos=ca.cos,
        sqrt=ca.sqrt,
        fabs=ca.fabs,
        floor=ca.floor,
        fmax=ca.fmax,
        fmin=ca.fmin,
        sign=ca.sign,
        where=ca.if_else,
    )


class _LazyCasadi:
    """Imports CasADi only when a symbolic model is first built."""

    _ns: SimpleNamespace | None = None

    def __getattr__(self, item: str):
        if _LazyCasadi._ns is None:
            _LazyCasadi._ns = _casadi_namespace()
        return getattr(_LazyCasadi._ns, item)


CASADI = _LazyCasadi()
