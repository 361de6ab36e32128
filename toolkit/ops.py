"""Elementwise math backends, so that one formula serves numpy batches and CasADi graphs.

Formulas that must be evaluated both numerically (over a batch of candidates, for simulated
annealing) and symbolically (for CasADi MPC and exact derivatives) are written once against
this small namespace: ``sin, cos, exp, log, log1p, sqrt, fabs, fmin, fmax, sign, atan2, where``.

``NUMPY`` broadcasts numpy arrays. ``casadi_ops()`` returns the CasADi equivalents; it imports
CasADi lazily so that importing ``toolkit`` stays fast.
"""

from __future__ import annotations

from functools import cache
from types import SimpleNamespace
from typing import Any

import numpy as np

NUMPY = SimpleNamespace(
    name="numpy",
    sin=np.sin,
    cos=np.cos,
    exp=np.exp,
    log=np.log,
    log1p=np.log1p,
    sqrt=np.sqrt,
    fabs=np.abs,
    fmin=np.minimum,
    fmax=np.maximum,
    sign=np.sign,
    atan2=np.arctan2,
    where=np.where,
    square=np.square,
)


@cache
def casadi_ops() -> Any:
    """CasADi's elementwise functions under the same names as :data:`NUMPY`."""
    import casadi as ca

    return SimpleNamespace(
        name="casadi",
        sin=ca.sin,
        cos=ca.cos,
        exp=ca.exp,
        log=ca.log,
        log1p=ca.log1p,
        sqrt=ca.sqrt,
        fabs=ca.fabs,
        fmin=ca.fmin,
        fmax=ca.fmax,
        sign=ca.sign,
        atan2=ca.atan2,
        where=ca.if_else,
        square=lambda x: x * x,
    )


#: ``ndarray.all`` without its Python-level wrapper (~2 us a call): for hot loops on small
#: arrays (``all_true(mask)``, ``all_true(mask2d, axis=None)``).
all_true = np.logical_and.reduce


def wrap_angle(xp: Any, a: Any) -> Any:
    """Wrap an angle (rad) to (-pi, pi] using ``atan2(sin a, cos a)``; works for any backend."""
    return xp.atan2(xp.sin(a), xp.cos(a))
