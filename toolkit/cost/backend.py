"""Array layouts that let one cost formula build a numpy batch or a CasADi expression.

The terms of :mod:`toolkit.cost.terms` are written once against a backend ``bk`` that carries
the elementwise ops (``bk.xp``, :mod:`toolkit.ops`) and a few layout operations. The layouts:

========================  ===========================  ====================================
quantity                  :class:`NumpyBatch`          :class:`CasadiSingle`
========================  ===========================  ====================================
decision                  ``X`` (B, d)                 ``x`` SX row (1, d)
per candidate             (B,)                         SX (1, 1)
per step                  (N, B)                       SX row (1, N)
per obstacle and step     (M, N, B)                    SX (M, N)
changes of K commands     (K, B) (K > 1) or (B,)       SX column (K, 1)
constants per (i, j)      ``obstacle_const``: (M,N,1)  ndarray (M, N) (CasADi takes it)
========================  ===========================  ====================================

A decision is indexed ``X[:, i]`` / ``X[:, a:b]`` in both; per-step arrays only through the
backend (``first``, ``last``, ``per_obstacle_step``).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from toolkit.ops import NUMPY, casadi_ops
from toolkit.vehicle import VehicleParams, rollout, rollout_sequence_numpy

__all__ = ["CasadiSingle", "NumpyBatch"]


@cache
def _ones(k: int) -> np.ndarray:
    out = np.ones(k)
    out.setflags(write=False)
    return out


class NumpyBatch:
    """Numpy backend: ``B`` candidates on the *last* axis of every per-step array.

    Per-step arrays are ``(N, B)`` and per-obstacle-step arrays ``(M, N, B)`` so that every
    elementwise pass runs over contiguous rows of length ``B`` (several times faster than
    broadcasting ``(B, 1, N)`` against ``(M, N)``); per-candidate arrays are ``(B,)``.
    """

    name = "numpy"
    xp: Any = NUMPY

    @staticmethod
    def matmul(a: Any, b: np.ndarray) -> Any:
        """(B, k) @ (k, q) -> (B, q)."""
        return a @ b

    @staticmethod
    def rollout(
        x: Any, y: Any, psi: Any, v: Any, psi_c: Any, v_c: Any, *,
        dt: float, n_steps: int, params: VehicleParams, substeps: int,
    ) -> tuple[Any, Any, Any, Any]:  # fmt: skip
        """Eq. (1) rollout; per-candidate inputs (B,) (or scalars), outputs per step (n, B)."""
        out = rollout(
            NUMPY, x, y, psi, v, psi_c, v_c,
            dt=dt, n_steps=n_steps, params=params, substeps=substeps,
        )  # fmt: skip
        return tuple(np.asarray(o).T for o in out)  # type: ignore[return-value]

    @staticmethod
    def rollout_sequence(
        x: Any, y: Any, psi: Any, v: Any, psi_c: Any, v_c: Any, *,
        dt: float, params: VehicleParams, substeps: int,
    ) -> tuple[Any, Any, Any, Any]:  # fmt: skip
        """Eq. (1) under one command per step: commands (N, B), outputs per step (N, B)."""
        return rollout_sequence_numpy(
            x, y, psi, v, psi_c, v_c, dt=dt, params=params, substeps=substeps
        )

    @staticmethod
    def first(a: Any) -> Any:
        """Per step (n, B) -> per candidate (B,) at the first step."""
        return a[0]

    @staticmethod
    def last(a: Any) -> Any:
        """Per step (n, B) -> per candidate (B,) at the last step."""
        return a[-1]

    @staticmethod
    def hstack(parts: list[Any]) -> Any:
        """Per-candidate arrays (B,) -> per step (n, B)."""
        return np.stack(parts, axis=0)

    @staticmethod
    def changes(cmds: list[Any], first: Any) -> Any:
        """``c_k - c_{k-1}`` of per-candidate commands (B,) from ``first``: (B,) for one
        command, per step (K, B) for K > 1 (all at once)."""
        if len(cmds) == 1:
            return cmds[0] - first
        c = np.stack(cmds)
        prev = np.empty_like(c)
        prev[0] = first
        prev[1:] = c[:-1]
        return c - prev

    @staticmethod
    def per_obstacle_step(a: Any, m: int) -> Any:
        """Per step (N, B) -> broadcastable per obstacle and step (1, N, B)."""
        del m
        return a[None]

    @staticmethod
    def per_obstacle_candidate(a: Any) -> Any:
        """Per candidate (B,) -> broadcastable per obstacle and step (B,) (trailing axis)."""
        return a

    @staticmethod
    def obstacle_const(c: np.ndarray) -> Any:
        """Constant per obstacle and step (M, N) -> (M, N, 1)."""
        return c[:, :, None]

    @staticmethod
    def total(a: Any) -> Any:
        """Sum over everything but the candidate (last) axis -> (B,)."""
        if a.ndim == 1:
            return a
        flat = a.reshape(-1, a.shape[-1])
        # A vector-matrix product is ~3x faster than .sum(axis=0) for these small blocks.
        return _ones(flat.shape[0]) @ flat


class CasadiSingle:
    """CasADi backend: one symbolic candidate (SX), laid out as rows."""

    name = "casadi"

    def __init__(self) -> None:
        self.xp = casadi_ops()

    @staticmethod
    def matmul(a: Any, b: Any) -> Any:
        """``a @ b``; ``b`` a numpy array or a CasADi matrix (a parameter of the compiled cost)."""
        import casadi as ca

        if isinstance(b, ca.SX | ca.MX | ca.DM):
            return ca.mtimes(a, b)
        return ca.mtimes(a, ca.DM(np.asarray(b, dtype=float)))

    @staticmethod
    def changes(cmds: list[Any], first: Any) -> Any:
        """``c_k - c_{k-1}`` from ``first``: SX (1, 1) for one command, column (K, 1) for K."""
        import casadi as ca

        if len(cmds) == 1:
            return cmds[0] - first
        out = []
        prev = first
        for c in cmds:
            out.append(c - prev)
            prev = c
        return ca.vertcat(*out)

    @staticmethod
    def rollout(
        x: Any, y: Any, psi: Any, v: Any, psi_c: Any, v_c: Any, *,
        dt: float, n_steps: int, params: VehicleParams, substeps: int,
    ) -> tuple[Any, Any, Any, Any]:  # fmt: skip
        """Eq. (1) rollout on scalar symbols; outputs are rows (1, n)."""
        out = rollout(
            casadi_ops(), x, y, psi, v, psi_c, v_c,
            dt=dt, n_steps=n_steps, params=params, substeps=substeps,
        )  # fmt: skip
        return tuple(o.T for o in out)

    @staticmethod
    def first(a: Any) -> Any:
        return a[0, 0]

    @staticmethod
    def last(a: Any) -> Any:
        return a[0, a.shape[1] - 1]

    @staticmethod
    def hstack(parts: list[Any]) -> Any:
        import casadi as ca

        return ca.horzcat(*parts)

    @staticmethod
    def per_obstacle_step(a: Any, m: int) -> Any:
        import casadi as ca

        return ca.repmat(a, m, 1)

    @staticmethod
    def per_obstacle_candidate(a: Any) -> Any:
        return a

    @staticmethod
    def obstacle_const(c: np.ndarray) -> Any:
        return c

    @staticmethod
    def total(a: Any) -> Any:
        import casadi as ca

        return ca.sum1(ca.sum2(a))
