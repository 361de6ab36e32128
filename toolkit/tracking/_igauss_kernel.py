"""The "imm-igauss" bank's adaptation step in C: fuzzy lambda (Table 2) and Eq. (15).

After each update the bank normalises its inputs (:func:`toolkit.tracking.fuzzy.normalise_inputs`),
runs the fuzzy engine (:class:`~toolkit.tracking.fuzzy.FuzzyLambda`) and the I-Gauss variance
(:func:`~toolkit.tracking.adaptive.igauss_unchecked`): ~120 us a step in ~35 numpy calls on
``(M, 3, 2)`` arrays. ``_igauss_kernel.c`` does the same in one call, built once per machine
through the toolkit's private, signed kernel cache. The weighted-average defuzzification only
(the paper's); a bank configured for the centroid keeps the numpy path. The result equals
numpy's to rounding (the weighted average's two sums may be ordered otherwise by numpy's
matmul): ``tests/tracking/test_igauss_kernel.py``.
"""

from __future__ import annotations

import ctypes
import functools
from importlib import resources
from typing import Any

import numpy as np

from toolkit.native._build import functions, pointer
from toolkit.native._toolchain import CompileUnavailable
from toolkit.tracking.fuzzy import TERMS, FuzzyConfig, _edge_coefficients

__all__ = ["IGaussKernel", "igauss_kernel"]

_I, _P = ctypes.c_long, ctypes.c_void_p
_SIGNATURES = (("auvoa_igauss_step", (_I, _I, ctypes.c_int, _P, _P, _P, _P, _P, _P, _P, _P)),)


@functools.cache
def _text() -> str:
    return resources.files("toolkit.tracking").joinpath("_igauss_kernel.c").read_text()


class IGaussKernel:
    """Fuzzy lambda and Eq. (15) for a bank whose state is ``n``-vectors with velocity and
    acceleration entries ``vel`` and ``acc`` (x then y).

    Parameters
    ----------
    fuzzy : FuzzyConfig
        With ``defuzzification="weighted-average"``.
    dt, floor : float
        The bank's step and ``sigma2_floor``.
    """

    def __init__(
        self,
        fuzzy: FuzzyConfig,
        *,
        dt: float,
        floor: float,
        n: int,
        vel: tuple[int, int],
        acc: tuple[int, int],
        compiled: Any,
    ) -> None:
        if fuzzy.defuzzification != "weighted-average":
            raise ValueError("IGaussKernel: the weighted-average defuzzification only")
        sa, ta = _edge_coefficients(fuzzy.acceleration_terms)
        sr, tr = _edge_coefficients(fuzzy.innovation_terms)
        index = {name: i for i, name in enumerate(TERMS)}
        consequent = [index[c] for row in fuzzy.rules for c in row]
        tail = [
            fuzzy.fallback, 1.0 / fuzzy.acceleration_scale, fuzzy.innovation_scale,
            dt**2, dt, floor, *vel, *acc,
        ]  # fmt: skip
        self._cst = np.concatenate([
            np.stack([sa, sr]).ravel(), np.stack([ta, tr]).ravel(),
            np.asarray(consequent, dtype=float), np.asarray(fuzzy.output_levels, dtype=float),
            np.asarray(tail, dtype=float),
        ])  # fmt: skip
        self._cst_p = pointer(self._cst)
        self._n = n
        self._fn = compiled

    def step(
        self,
        prior_mean: np.ndarray,
        innovation: np.ndarray,
        innovation_cov: np.ndarray,
        history: list[np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """``(lambda, sigma2)`` of shape ``(M, r, 2)``; ``sigma2`` None without ``history``
        (the posterior means at ``k``, ``k-1``, ``k-2``, each ``(M, r, n)``).

        ``prior_mean`` ``(M, r, n)``, ``innovation`` ``(M, r, 2)``, ``innovation_cov``
        ``(M, r, 2, 2)``, all C-contiguous (the compiled IMM's outputs are).
        """
        mr = prior_mean.shape[0] * prior_mean.shape[1]
        arrays = [
            np.ascontiguousarray(a, dtype=float) for a in (prior_mean, innovation, innovation_cov)
        ]
        if history is not None:
            hist = [np.ascontiguousarray(a, dtype=float) for a in history]
            hp = [pointer(a) for a in hist]
        else:
            hp = [0, 0, 0]
        out = np.empty(4 * mr)
        rc = self._fn(
            mr, self._n, int(history is not None), self._cst_p,
            *(pointer(a) for a in arrays), *hp, pointer(out),
        )  # fmt: skip
        if rc:
            raise ValueError(f"IGaussKernel.step: the kernel refused the sizes (code {rc})")
        shape = (*prior_mean.shape[:2], 2)
        lam = out[: 2 * mr].reshape(shape)
        return lam, (out[2 * mr :].reshape(shape) if history is not None else None)


def igauss_kernel(
    fuzzy: FuzzyConfig,
    *,
    dt: float,
    floor: float,
    n: int,
    vel: tuple[int, int],
    acc: tuple[int, int],
) -> IGaussKernel | None:
    """The compiled adaptation step, or None (centroid defuzzification, or no compiler)."""
    if fuzzy.defuzzification != "weighted-average":
        return None
    try:
        fn = functions("I-Gauss", _text(), _SIGNATURES)[0]
    except CompileUnavailable:
        return None
    return IGaussKernel(fuzzy, dt=dt, floor=floor, n=n, vel=vel, acc=acc, compiled=fn)
