"""The IMM of Section 3.2.1 in C: the Eq. (16) horizon and the measurement update.

:func:`toolkit.tracking.imm.imm_horizon` and :func:`~toolkit.tracking.imm.imm_update` cost the
"imm-igauss" bank ~150 and ~120 us a planner step in ~60 small numpy calls on arrays of
``(M, 3, 6, 6)``: a third of an SCD-SAPF episode. ``_imm_kernel.c`` computes the same
formulation (the module docstring of :mod:`toolkit.tracking.imm`) object by object in C, built
once per machine through the toolkit's private, signed kernel cache
(:mod:`toolkit.native._kernel_cache`) and loaded through ``ctypes``.

The numbers equal the numpy path's to rounding, not bit for bit: numpy's batched ``matmul``
sums in BLAS's order (and may contract into FMA), the C code sums in index order without FMA
(``-ffp-contract=off``). ``tests/tracking/test_imm_kernel.py`` holds them to ``rtol=1e-12``
on random states and a bank's whole episode. Where no compiler works (or ``AUVOA_COMPILE=0``)
the bank uses the numpy path; :func:`unavailable` says why. Within one process the bank uses
one path for every step, so its results never depend on which estimates a planner read.
"""

from __future__ import annotations

import ctypes
import functools
import math
from importlib import resources
from typing import Any

import numpy as np

from toolkit.native._build import functions, pointer
from toolkit.native._toolchain import CompileUnavailable
from toolkit.tracking.imm import IMMHorizon, IMMState, IMMUpdate
from toolkit.tracking.kalman import GaussianState

__all__ = ["IMMKernel", "imm_kernel", "unavailable"]

_NMAX, _RMAX = 8, 8
_I, _P = ctypes.c_long, ctypes.c_void_p
_SIGNATURES = (
    ("auvoa_imm_horizon", (_I, _I, _I, _P, ctypes.c_int, _P, _P, _P, _P, _P)),
    ("auvoa_imm_update", (_I, _I, _P, _P, _P, _P, _P, _P, _P)),
)


@functools.cache
def _source(n: int, r: int, m: int) -> str:
    """The kernel's C text for state size ``n``, ``r`` modes, measurement size ``m``."""
    text = resources.files("toolkit.tracking").joinpath("_imm_kernel.c").read_text()
    return f"#define N {n}\n#define R {r}\n#define MM {m}\n" + text


def _functions(n: int = 6, r: int = 3, m: int = 2) -> tuple[Any, ...]:
    """The compiled ``(horizon, update)`` for these sizes (default: the "imm-igauss" bank's);
    raises CompileUnavailable with the reason."""
    if not (1 <= n <= _NMAX and 1 <= r <= _RMAX and m in (1, 2)):
        raise CompileUnavailable(f"the IMM kernel has no build for n={n}, r={r}, m={m}")
    return functions("IMM", _source(n, r, m), _SIGNATURES)


def unavailable() -> str | None:
    """``None`` when the compiled IMM can be used in this process, else the reason."""
    try:
        _functions()
    except CompileUnavailable as exc:
        return str(exc)
    return None


_ptr = pointer


def _views(out: np.ndarray, shapes: tuple[tuple[int, ...], ...]) -> list[np.ndarray]:
    """Consecutive C-order views of ``out`` with these shapes."""
    views, at = [], 0
    for shape in shapes:
        size = math.prod(shape)
        views.append(out[at : at + size].reshape(shape))
        at += size
    return views


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


class IMMKernel:
    """The compiled IMM of one bank: its transition matrix, models and measurement matrix.

    Parameters
    ----------
    transition : numpy.ndarray, shape ``(r, r)``
    phi : numpy.ndarray, shape ``(r, n, n)``
        Per-mode transition matrices, shared by all objects.
    u : numpy.ndarray, shape ``(r, n)``, optional
        The known-input term ``drift(x0) = u * x0[..., acc_of]`` of the current-statistical
        model (the mixed mean acceleration times its input column); None: no drift.
    acc_of : sequence of int, shape ``(n,)``
        For each state entry, the entry of ``x0`` its drift multiplies.
    h : numpy.ndarray, shape ``(m, n)``, ``m`` 1 or 2
        Measurement matrix.
    """

    def __init__(
        self,
        transition: np.ndarray,
        phi: np.ndarray,
        u: np.ndarray | None,
        acc_of: Any,
        h: np.ndarray,
        compiled: tuple[Any, ...] | None = None,
    ) -> None:
        r, n = phi.shape[0], phi.shape[-1]
        if phi.shape != (r, n, n) or transition.shape != (r, r) or not (1 <= r <= _RMAX):
            raise ValueError(f"IMMKernel: phi (r, n, n) and transition (r, r), got {phi.shape}")
        if not (1 <= n <= _NMAX) or h.ndim != 2 or h.shape[-1] != n or h.shape[0] not in (1, 2):
            raise ValueError(f"IMMKernel: n <= {_NMAX} and h (1 or 2, {n}), got {h.shape}")
        acc = np.asarray(acc_of if u is not None else [-1] * n, dtype=float)
        uu = np.zeros((r, n)) if u is None else np.asarray(u, dtype=float)
        if uu.shape != (r, n) or acc.shape != (n,) or np.any(acc >= n):
            raise ValueError(f"IMMKernel: u must be ({r}, {n}) and acc_of ({n},) entries < {n}")
        self.r, self.n, self.m = r, n, h.shape[0]
        self._drift = int(u is not None)
        self._cst = np.concatenate([_c(transition).ravel(), _c(phi).ravel(), uu.ravel(), acc])
        self._h = _c(h)
        self._cst_p, self._h_p = _ptr(self._cst), _ptr(self._h)
        self._horizon_fn, self._update_fn = compiled or _functions(n, r, self.m)

    def horizon(self, state: IMMState, q: np.ndarray, n_steps: int) -> IMMHorizon:
        """:func:`toolkit.tracking.imm.imm_horizon` for this bank (covariances included).

        ``state`` has mean ``(M, r, n)``; ``q`` is ``(M, r, n, n)`` or ``(r, n, n)``.
        """
        x, p, mu = _c(state.modes.mean), _c(state.modes.cov), _c(state.probabilities)
        r, n = self.r, self.n
        if x.ndim != 3 or x.shape[1:] != (r, n):
            raise ValueError(f"IMMKernel.horizon: mean must be (M, {r}, {n}), got {x.shape}")
        big_m, k = x.shape[0], int(n_steps) + 1
        qq = _c(q)
        if qq.shape == (big_m, r, n, n):
            q_stride = r * n * n
        elif qq.shape == (r, n, n):
            q_stride = 0
        else:
            raise ValueError(f"IMMKernel.horizon: q must be (M, {r}, {n}, {n}), got {qq.shape}")
        shapes = (
            (big_m, k, r, n), (big_m, k, r), (big_m, k, r, n, n), (big_m, k, n), (big_m, k, n, n),
        )  # fmt: skip
        out = np.empty(big_m * k * (r * n + r + r * n * n + n + n * n))
        rc = self._horizon_fn(
            big_m, k, q_stride, self._cst_p, self._drift,
            _ptr(x), _ptr(p), _ptr(mu), _ptr(qq), _ptr(out),
        )  # fmt: skip
        if rc:
            raise ValueError(f"IMMKernel.horizon: the kernel refused the sizes (code {rc})")
        xs, mus, covs, mean, cov = _views(out, shapes)
        return IMMHorizon.computed(xs, mus, covs, mean, cov)

    def update(self, prior: IMMState, z: np.ndarray, rr: np.ndarray) -> IMMUpdate:
        """:func:`toolkit.tracking.imm.imm_update` for this bank, without validation.

        ``z`` is ``(M, m)``; ``rr`` is ``(m, m)`` shared or ``(M, 1, m, m)`` per object.
        """
        x, p, c = _c(prior.modes.mean), _c(prior.modes.cov), _c(prior.probabilities)
        r, n, m = self.r, self.n, self.m
        big_m = x.shape[0]
        zz, rc_ = _c(z), _c(rr)
        if x.shape != (big_m, r, n) or zz.shape != (big_m, m):
            raise ValueError(f"IMMKernel.update: z must be ({big_m}, {m}), got {zz.shape}")
        if rc_.shape == (m, m):
            r_stride = 0
        elif rc_.shape == (big_m, 1, m, m):
            r_stride = m * m
        else:
            raise ValueError(f"IMMKernel.update: R must be ({m}, {m}) or ({big_m}, 1, {m}, {m})")
        shapes = (
            (big_m, r, n), (big_m, r, n, n), (big_m, r), (big_m, r, m), (big_m, r, m, m),
            (big_m, r),
        )  # fmt: skip
        out = np.empty(big_m * r * (n + n * n + 1 + m + m * m + 1))
        code = self._update_fn(
            big_m, r_stride, self._h_p, _ptr(rc_),
            _ptr(x), _ptr(p), _ptr(c), _ptr(zz), _ptr(out),
        )  # fmt: skip
        if code:
            raise ValueError(f"IMMKernel.update: the kernel refused the sizes (code {code})")
        xn, pn, post, innov, s, ll = _views(out, shapes)
        state = IMMState.trusted(GaussianState.trusted(xn, pn), post)
        return IMMUpdate(state, innov, s, ll)


def imm_kernel(
    transition: np.ndarray, phi: np.ndarray, u: np.ndarray | None, acc_of: Any, h: np.ndarray
) -> IMMKernel | None:
    """The compiled IMM for these models, or None when it cannot be built (:func:`unavailable`)."""
    try:
        fns = _functions(phi.shape[-1], phi.shape[0], h.shape[0])
    except CompileUnavailable:
        return None
    return IMMKernel(transition, phi, u, acc_of, h, fns)
