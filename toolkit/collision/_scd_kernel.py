"""Algorithm 1's arithmetic after the AUV prediction in one C call (``_scd_kernel.c``).

:func:`toolkit.collision.scd.detect` spends ~150 us a planner step in ~40 numpy calls on
arrays of ``(M, N)``: the risk radii (Eq. 17), the risk test, the detection zones (Eq. 18),
the line geometry and the repulsion (Eq. 19). The C text does the same elementwise arithmetic
in numpy's order without FMA, so its outputs equal the numpy path's bit for bit
(``tests/collision/test_scd_kernel.py``); it is built once per machine through the toolkit's
private, signed kernel cache. Without a working compiler (or with ``AUVOA_COMPILE=0``)
:func:`kernel` is None and ``detect`` runs the numpy path.
"""

from __future__ import annotations

import ctypes
import functools
import math
from importlib import resources
from typing import Any, NamedTuple

import numpy as np

from toolkit.native._build import functions, pointer
from toolkit.native._toolchain import CompileUnavailable

__all__ = ["Arrays", "kernel", "run"]

_I, _P, _C = ctypes.c_long, ctypes.c_void_p, ctypes.c_int
_SIGNATURES = (
    ("auvoa_scd_detect", (_I, _I, _C, _C, _C, *([_P] * 16))),
)  # fmt: skip
VARIANT_CODES = {"trace": 0, "sqrt": 1}


class Arrays(NamedTuple):
    """The outputs of one call, in :class:`toolkit.collision.scd.ScdResult`'s names."""

    radii: np.ndarray
    risk: np.ndarray
    flagged: np.ndarray
    first_risk_step: np.ndarray
    zone_centres: np.ndarray
    zone_radii: np.ndarray
    zone_distance: np.ndarray
    zone_side: np.ndarray
    repulsion_unit: np.ndarray
    repulsion_magnitude: np.ndarray
    repulsion: np.ndarray


@functools.cache
def _text() -> str:
    return resources.files("toolkit.collision").joinpath("_scd_kernel.c").read_text()


def kernel() -> Any | None:
    """The compiled function, or None when it cannot be built in this process."""
    try:
        return functions("SCD", _text(), _SIGNATURES)[0]
    except CompileUnavailable:
        return None


def run(
    fn: Any,
    auv_pos: np.ndarray,
    pos: np.ndarray,
    cov: np.ndarray,
    r_safe: np.ndarray,
    radii: np.ndarray | None,
    *,
    variant: str,
    sqrt_scale: float,
    heading: float,
    origin: np.ndarray,
    tie: float,
    collinear_tol: float,
    d_min: float,
    zone_first: bool,
    repulsion_zone: bool,
) -> Arrays:
    """One call of the compiled ``fn`` (shapes already checked by ``detect``).

    ``radii`` (``(M, K)``) given: the ``"literal"`` variant's, computed by numpy; else the
    ``variant`` ("trace" or "sqrt") is computed here from ``r_safe`` and ``cov``.
    """
    m, k = pos.shape[:2]
    n = k - 1
    # Copies: the tracker's predictions are read-only, whose address costs ~4 us to read
    # against ~0.5 us for a writable array (toolkit.native._build.pointer); a copy is cheaper.
    pos = np.array(pos, dtype=float, order="C")
    cov = np.array(cov, dtype=float, order="C")
    auv_pos = np.ascontiguousarray(auv_pos, dtype=float)
    r_safe = np.ascontiguousarray(r_safe, dtype=float)
    # radii (M K) | zc (M n 2) | zr | dist | side (M n) | unit (M n 2) | mag (M n) | rep (M 2)
    sizes = (m * k, 2 * m * n, m * n, m * n, m * n, 2 * m * n, m * n, 2 * m)
    out = np.empty(sum(sizes))
    base = pointer(out)  # one address, the others by offset (each lookup costs ~1.6 us)
    views, addrs, at = [], [], 0
    for size in sizes:
        views.append(out[at : at + size])
        addrs.append(base + 8 * at)
        at += size
    rad, zc, zr, dist, side, unit, mag, rep = views
    if radii is not None:
        rad[:] = np.asarray(radii, dtype=float).reshape(-1)
        code = 2
    else:
        code = VARIANT_CODES[variant]
    at8 = -(-(m * n + m) // 8) * 8  # first's int64s at an aligned offset
    flags = np.empty(at8 + 8 * m, dtype=np.uint8)  # risk | flagged | (pad) | first (int64)
    fb = pointer(flags)
    hx, hy = math.cos(heading), math.sin(heading)
    flt = np.array([
        sqrt_scale, hx, hy, math.sin(heading), -math.cos(heading),
        float(origin[0]), float(origin[1]), collinear_tol, -collinear_tol, tie, d_min,
    ])  # fmt: skip
    rc = fn(
        m, k, code, int(zone_first), int(repulsion_zone), pointer(flt), pointer(auv_pos),
        pointer(pos), pointer(cov), pointer(r_safe), addrs[0], fb, fb + m * n, fb + at8,
        *addrs[1:],
    )  # fmt: skip
    if rc:
        raise ValueError(f"detect: the SCD kernel refused the sizes M={m}, K={k} (code {rc})")
    b = flags[: m * n + m].view(bool)
    first = flags[at8:].view(np.int64)
    return Arrays(
        rad.reshape(m, k), b[: m * n].reshape(m, n), b[m * n :], first,
        zc.reshape(m, n, 2), zr.reshape(m, n), dist.reshape(m, n), side.reshape(m, n),
        unit.reshape(m, n, 2), mag.reshape(m, n), rep.reshape(m, 2),
    )  # fmt: skip
