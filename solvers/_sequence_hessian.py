"""The exact Hessian of a *sequence* decision's cost through the rollout's stage structure.

For ``DecisionConfig(kind="sequence")`` the decision is ``u = (u_0, ..., u_{N-1})``, one
command ``u_k = (psi_c, V_c)`` per step, and the trajectory is the chained one-step Eq. (1)
map ``s_{k+1} = F(s_k, u_k)`` with ``s = (x, y, psi, V)`` and ``s_0`` given. The cost's terms
read the trajectory and the commands: ``J(u) = Phi(s_1, ..., s_N, u)``. Its Hessian is
(second-order adjoint; e.g. Nocedal & Wright Sect. 18 on reduced Hessians, or the
"condensing" of multiple-shooting MPC)::

    H = A^T (hess Phi) A + sum_k Z_k^T G_k Z_k

* ``A = d(s_1..s_N, u)/du = [S; I]`` with the state sensitivities ``S_k = ds_k/du``
  (``S_{k+1} = A_k S_k + B_k E_k``, ``A_k, B_k`` the stage Jacobians, ``E_k`` picks ``u_k``);
* ``G_k = hess_{(s_k, u_k)} (lambda_{k+1} . F(s_k, u_k))``, a 6 x 6 stage block, with the
  adjoint ``lambda_N = dPhi/ds_N``, ``lambda_k = dPhi/ds_k + A_k^T lambda_{k+1}``;
* ``Z_k = [S_k; E_k]``.

This is the exact Hessian, the same matrix ``casadi.hessian(J, u)`` gives (to rounding;
pinned in ``tests/solvers/test_mpc.py``). The difference is cost: differentiating the dense
rollout twice through every term costs ~137k SX instructions at N = 20, M = 3; here CasADi
evaluates only the stage quantities and the sparse Hessian of ``Phi`` in its own variables
(~40k instructions), and numpy assembles ``H`` with two small matrix products.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from toolkit.optim import FloatArray

__all__ = ["SequenceHessian", "sequence_hessian"]

#: State size of the Eq. (1) vehicle (x, y, psi, V) and command size (psi_c, V_c).
NS, NU = 4, 2


class SequenceHessian:
    """``(x, p) -> (J, grad (d,), H (d, d))`` for a sequence decision (module docstring).

    Attributes
    ----------
    n_instructions : int
        SX instructions of the one CasADi call per evaluation.
    """

    def __init__(self, fn: Any, n: int, hy_rows: np.ndarray, hy_cols: np.ndarray) -> None:
        from ._casadi_cost import FastFunction

        self.fn = FastFunction(fn)
        self.n = n
        self.dim = d = NU * n
        self.n_instructions = int(fn.n_instructions())
        ns = NS * n
        # The nonzeros of hess Phi by block of y = (states, u); A = [S; I], so a state row of
        # A is a row of S and a command row is a unit vector.
        ss = (hy_rows < ns) & (hy_cols < ns)
        uu = (hy_rows >= ns) & (hy_cols >= ns)
        su = (hy_rows < ns) & (hy_cols >= ns)
        us = (hy_rows >= ns) & (hy_cols < ns)
        self._ss = np.flatnonzero(ss), hy_rows[ss], hy_cols[ss]
        self._uu = np.flatnonzero(uu), hy_rows[uu] - ns, hy_cols[uu] - ns
        # Mixed blocks: S^T (hess_su) as (S rows scaled) @ one-hot columns, and its mirror.
        self._su = np.flatnonzero(su), hy_rows[su], np.eye(d)[hy_cols[su] - ns]
        self._us = np.flatnonzero(us), hy_cols[us], np.eye(d)[hy_rows[us] - ns]
        # Templates of the per-thread scratch arrays (:meth:`_scratch`): E_k fixed, S_0 = 0.
        self._z0 = np.zeros((n, NS + NU, d))
        for k in range(n):
            self._z0[k, NS:, NU * k : NU * k + NU] = np.eye(NU)
        # Fast path, when hess Phi couples states only within a step (the risk and goal terms
        # read each step's position alone) and never states with commands: then
        # S^T (hess_ss) S = sum_j S_j^T H_j S_j, and H_j (j < N) is added to the state block of
        # stage j's G_j (whose Z_j = [S_j; E_j] holds the same S_j); H_N goes to an extra
        # stage N with Z_N = [S_N; 0]. One product over n + 1 stages then replaces the
        # gathers and the product over the nonzeros of hess_ss.
        step_r, step_c = hy_rows[ss] // NS, hy_cols[ss] // NS
        self._folded = bool(np.all(step_r == step_c)) and not su.any() and not us.any()
        if self._folded:
            m = NS + NU
            # Flat index into the (n + 1, 6, 6) stage blocks of each nonzero of hess_ss.
            self._fold_k = self._ss[0]
            self._fold_at = (step_r + 1) * m * m + (hy_rows[ss] % NS) * m + hy_cols[ss] % NS
            self._zf0 = np.zeros((n + 1, m, d))
            self._zf0[:n] = self._z0
        self._local = threading.local()

    def _scratch(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """This thread's ``(g, zf, z)`` work arrays (made from the templates on its first call):
        one instance is shared by every solve of the structure, in any thread."""
        try:
            return self._local.scratch
        except AttributeError:
            pass
        m = NS + NU
        if self._folded:
            got = (np.zeros((self.n + 1, m, m)), self._zf0.copy(), self._z0)
        else:
            got = (self._z0, self._z0, self._z0.copy())
        self._local.scratch = got
        return got

    def __call__(self, x: FloatArray, p: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        """Value, gradient and exact Hessian (symmetric) at ``x``."""
        # The CasADi call's own output buffers: every array built below is new.
        phi, gy, hy_nz, s_flat, g_flat = self.fn.views(x, p)
        n, d = self.n, self.dim
        s3 = s_flat.reshape(n, NS, d)  # S_1..S_N, each row-major (see sequence_hessian)
        s = s_flat.reshape(NS * n, d)
        g_stages = g_flat.reshape(n, NS + NU, NS + NU)
        h = (self._folded_part if self._folded else self._generic_part)(s3, s, hy_nz, g_stages)
        k, r, c = self._uu  # command rows of A are unit vectors: hess_uu enters as it is
        h[r, c] += hy_nz[k]
        h = 0.5 * (h + h.T)
        grad = s.T @ gy[: NS * n] + gy[NS * n :]
        return float(phi[0]), grad, h

    def _folded_part(
        self, s3: FloatArray, s: FloatArray, hy_nz: FloatArray, g_stages: FloatArray
    ) -> FloatArray:
        """``S^T hess_ss S + sum_k Z_k^T G_k Z_k`` with hess_ss folded into the stage blocks."""
        n, d = self.n, self.dim
        g, zf, _ = self._scratch()  # G_0..G_{N-1}, then the state block of step N
        g[:n] = g_stages
        g[n] = 0.0
        g.reshape(-1)[self._fold_at] += hy_nz[self._fold_k]
        # zf: Z_0..Z_{N-1}, then [S_N; 0]
        zf[1:, :NS] = s3
        t = g @ zf
        h: FloatArray = zf.reshape(-1, d).T @ t.reshape(-1, d)
        return h

    def _generic_part(
        self, s3: FloatArray, s: FloatArray, hy_nz: FloatArray, g_stages: FloatArray
    ) -> FloatArray:
        """The same sum for any sparsity of hess Phi: block by block over its nonzeros."""
        d = self.dim
        k, r, c = self._ss
        h: FloatArray = (s.take(r, 0).T * hy_nz[k]) @ s.take(c, 0)
        k, r, e = self._su
        if k.size:
            h += (s.take(r, 0).T * hy_nz[k]) @ e
        k, c, e = self._us
        if k.size:
            h += e.T @ (hy_nz[k][:, None] * s.take(c, 0))
        # Stage blocks: Z_k = [S_k; E_k] with S_0 = 0 (s_0 is given).
        z = self._scratch()[2]  # E_k fixed, S_0 = 0; rows of S_1..S_{N-1} refreshed
        z[1:, :NS] = s3[:-1]
        t = g_stages @ z
        h += z.reshape(-1, d).T @ t.reshape(-1, d)
        return h


def sequence_hessian(graph: Any, smooth: bool) -> SequenceHessian:
    """Build the stage-structured exact Hessian of the compiled cost ``graph``.

    Parameters
    ----------
    graph : toolkit.cost.CompiledCost
        The structure's compiled cost; its decision must be a ``"sequence"``.
    smooth : bool
        Of the cost's smooth variant.

    Raises
    ------
    ValueError
        The decision is not a sequence.
    """
    import casadi as ca

    from toolkit.cost.parameterisation import Trajectory

    if graph.kind != "sequence":
        raise ValueError(f"sequence_hessian: needs a 'sequence' decision, got {graph.kind!r}")
    ctx, bk = graph.ctx, graph.bk
    n = int(ctx.n)
    u = graph.x
    # One stage of the rollout as a function, the same call Sequence.predict chains.
    s_sym, u_sym, lam = ca.SX.sym("s", NS), ca.SX.sym("u", NU), ca.SX.sym("lam", NS)
    out = bk.rollout(
        s_sym[0], s_sym[1], s_sym[2], s_sym[3], u_sym[0], u_sym[1],
        dt=ctx.dt, n_steps=1, params=ctx.params, substeps=ctx.substeps,
    )  # fmt: skip
    f_expr = ca.vertcat(*[bk.first(o) for o in out])
    su = ca.vertcat(s_sym, u_sym)
    stage = ca.Function(
        "stage",
        [s_sym, u_sym, lam, graph.p],  # p: the vehicle's speed limit is a parameter
        [f_expr, ca.jacobian(f_expr, s_sym), ca.jacobian(f_expr, u_sym),
         ca.densify(ca.hessian(ca.dot(lam, f_expr), su)[0])],
    )  # fmt: skip
    # Forward pass: states, stage Jacobians, sensitivities S_k (4 x d, structurally lower
    # triangular: CasADi keeps the zeros out of the graph).
    s0 = ca.vertcat(ctx.x0, ctx.y0, ctx.psi0, ctx.v0)
    states, jac_s, jac_u = [], [], []
    s_k = s0
    lam0 = ca.SX.zeros(NS)
    for k in range(n):
        f_k, a_k, b_k, _ = stage(s_k, u[NU * k : NU * k + NU], lam0, graph.p)
        states.append(f_k)
        jac_s.append(a_k)
        jac_u.append(b_k)
        s_k = f_k
    sens = []
    s_mat = ca.SX(NS, NU * n)
    for k in range(n):
        e_k = ca.SX(NU, NU * n)
        e_k[:, NU * k : NU * k + NU] = ca.SX.eye(NU)
        s_mat = ca.mtimes(jac_s[k], s_mat) + ca.mtimes(jac_u[k], e_k)
        sens.append(s_mat)
    # Phi in its own variables y = (s_1..s_N, u), the trajectory as free symbols.
    ys = ca.SX.sym("ys", NS, n)
    traj = Trajectory(
        ys[0, :], ys[1, :], ys[2, :], ys[3, :],
        [u[NU * k] for k in range(n)], [u[NU * k + 1] for k in range(n)],
    )  # fmt: skip
    phi = graph.expr(smooth=smooth, traj=traj)
    y = ca.vertcat(ca.vec(ys), u)
    grad_y = ca.gradient(phi, y)
    hess_y = ca.hessian(phi, y)[0]
    # Adjoint of s_j, j = 1..N: lambda_N = dPhi/ds_N, lambda_j = dPhi/ds_j + A_j^T lambda_{j+1}
    # (A_j: the Jacobian of stage j, s_j -> s_{j+1}); stage k (s_k -> s_{k+1}) weighs its
    # curvature by lambda_{k+1}.
    lam_of: dict[int, Any] = {n: grad_y[NS * (n - 1) : NS * n]}
    for j in range(n - 1, 0, -1):
        lam_of[j] = grad_y[NS * (j - 1) : NS * j] + ca.mtimes(jac_s[j].T, lam_of[j + 1])
    blocks = []
    s_prev = s0
    for k in range(n):
        _, _, _, g_k = stage(s_prev, u[NU * k : NU * k + NU], lam_of[k + 1], graph.p)
        blocks.append(ca.vec(g_k.T))  # row-major 6 x 6
        s_prev = states[k]
    # Substitute the trajectory values into Phi's derivatives.
    traj_vals = ca.vec(ca.horzcat(*states))
    outs = ca.substitute([phi, grad_y, hess_y], [ca.vec(ys)], [traj_vals])
    outs += ca.substitute(
        [ca.vertcat(*[ca.vec(sk.T) for sk in sens]), ca.vertcat(*blocks)],
        [ca.vec(ys)],
        [traj_vals],
    )
    # One graph for all outputs, common subexpressions merged (the stage calls of the forward
    # pass and of the curvature blocks share their trigonometry): ~30k -> ~21k instructions.
    outs = ca.cse(outs)
    hy = outs[2]
    sp = hy.sparsity()
    rows = np.asarray(sp.row(), dtype=np.intp)
    cols = np.asarray(sp.get_col(), dtype=np.intp)
    fn = ca.Function(
        "J_stage_hessian",
        [graph.x, graph.p],
        [outs[0], ca.densify(outs[1]), hy, ca.densify(outs[3]), ca.densify(outs[4])],
    )  # fmt: skip
    return SequenceHessian(fn, n, rows, cols)
