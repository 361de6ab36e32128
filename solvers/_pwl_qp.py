"""The ``qp`` solver's convex model as a QP with slacks, solved by Clarabel.

The model (:mod:`solvers.qp`) is

.. math::

    \\min_{d_l \\le x \\le d_u} \\tfrac12 x^T Q x + c^T x
        + \\sum_{e \\in S} w_e \\, t_e(x), \\qquad
    t_e(x) = \\max_{j \\in C_e} a_{ej}(x)

over the entries ``S`` whose outer function has a kink inside the box (every other entry is
already folded into ``c``), each ``t_e`` the largest of its *channels*: ``a_1 = l_e + b1_e``
(every entry), ``a_2 = b2_e - l_e`` (``|.|`` and hinge-abs), ``a_3 = 0`` (hinge and
hinge-abs), with ``l = L x`` the linearised inner maps.

**Lifted rows.** Every inner map depends on the decision only through the commands, so
``L = G B`` with ``B`` the ``r x d`` Jacobian of the commands; the potential-field decision
(M gains and a speed) has ``r = 2`` commands, and :func:`solvers.qp.linearise` factors it. Clarabel then gets the commands ``u = B x`` as
variables of their own: each slack row has ``r + 1`` nonzeros instead of ``d + 1`` (M + 2 for
potential-field gains).

The QP is stated for Clarabel (an interior-point method: 10-20 iterations whatever the
number of slacks, where OSQP's ADMM needs thousands on these LP-like QPs) with ``A``
assembled column by column in CSC order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.optim import FloatArray

#: Clarabel statuses whose iterate is used as the step.
_USABLE = ("Solved", "AlmostSolved", "MaxIterations", "MaxTime", "InsufficientProgress")


@dataclass(frozen=True)
class Model:
    """The model's QP: ``1/2 x'Qx + c'x + sum_e w_e max_j a_ej(x)`` over ``dl <= x <= du``.

    Attributes
    ----------
    Q : ndarray, shape (d, d)
        Symmetric positive definite (the proximal diagonal plus quadratic tracking rows).
    c : ndarray, shape (d,)
    L, G, B : ndarray or None
        The slack entries' Jacobian rows: ``L`` (k, d) dense, or ``G`` (k, r) and ``B`` (r, d)
        with ``L = G B``.
    w, b1, b2 : ndarray, shape (k,)
        Weights (> 0) and channel offsets (``b2`` unused where there is no channel 2).
    has2, has3 : ndarray of bool, shape (k,)
        Which entries have channels 2 and 3.
    dl, du : ndarray, shape (d,)
        The box, ``dl < du``.
    """

    Q: FloatArray
    c: FloatArray
    L: FloatArray | None
    G: FloatArray | None
    B: FloatArray | None
    w: FloatArray
    b1: FloatArray
    b2: FloatArray
    has2: np.ndarray
    has3: np.ndarray
    dl: FloatArray
    du: FloatArray

    @property
    def k(self) -> int:
        return int(self.w.size)

    def ell(self, x: FloatArray) -> FloatArray:
        """``L x``, shape ``(k,)``."""
        if self.L is not None:
            return self.L @ x
        assert self.G is not None and self.B is not None
        return self.G @ (self.B @ x)

    def channels(self, x: FloatArray) -> FloatArray:
        """The channel values ``a_ej(x)``, shape ``(k, 3)`` (``-inf`` where absent)."""
        ell = self.ell(x)
        a = np.full((self.k, 3), -np.inf)
        a[:, 0] = ell + self.b1
        a[self.has2, 1] = (self.b2 - ell)[self.has2]
        a[self.has3, 2] = 0.0
        return a

    def value(self, x: FloatArray) -> float:
        """The model at ``x`` (each slack at its least feasible value)."""
        t = self.channels(x).max(axis=1)
        return 0.5 * float(x @ self.Q @ x) + float(self.c @ x) + float(self.w @ t)


@dataclass(frozen=True)
class Result:
    x: FloatArray
    ok: bool
    iterations: int
    status: str


def solve(
    model: Model, *, tol: float = 1e-9, max_iter: int = 100, time_limit: float | None = None
) -> Result:
    """Minimise the model with Clarabel (gap and feasibility tolerances ``tol``, at most
    ``max_iter`` iterations and ``time_limit`` seconds)."""
    import clarabel
    import scipy.sparse as sp

    d = model.c.size
    kw = model.k
    h2, h3 = model.has2, model.has3
    k2, k3 = int(h2.sum()), int(h3.sum())
    lifted = model.L is None
    if lifted:
        assert model.G is not None and model.B is not None
        c = model.c
        r = model.B.shape[0]
        rows_l = model.G  # (kw, r): the rows of the commands' columns
    else:
        assert model.L is not None
        c = model.c
        r = 0
        rows_l = model.L  # (kw, d): the rows of x's columns
    # Clarabel: A z + s = b, s in [zero cone (r), nonnegative cone], z = (x, u, t). Rows:
    # [B x - u = 0 (r)] [t - l >= b1 (kw)] [t + l >= b2 (k2)] [t >= 0 (k3)] [x <= du] [-x <= -dl],
    # each as -(t -/+ l) + s = -rhs. A is assembled column by column, in CSC order.
    r1, r2, r3 = r, r + kw, r + kw + k2
    rb = r3 + k3
    nr = rb + 2 * d
    n = d + r + kw
    ch1 = r1 + np.arange(kw)
    ch2 = r2 + np.arange(k2)
    cols_l = np.vstack([rows_l, -rows_l[h2]]).T  # (columns, slack rows)
    rows_lc = np.concatenate([ch1, ch2])
    if lifted:
        assert model.B is not None
        # x_j: B[:, j] in the equality rows, then its two box rows.
        x_idx = np.hstack([np.tile(np.arange(r), (d, 1)), rb + np.arange(d)[:, None],
                           rb + d + np.arange(d)[:, None]])  # fmt: skip
        x_val = np.hstack([model.B.T, np.ones((d, 1)), -np.ones((d, 1))])
        # u_i: -1 in its equality row, then G's column in the slack rows.
        u_idx = np.hstack([np.arange(r)[:, None], np.tile(rows_lc, (r, 1))])
        u_val = np.hstack([-np.ones((r, 1)), cols_l])
        # Structural zeros left out (a speed change does not see the heading command).
        nx, nu = x_val != 0.0, u_val != 0.0
        nx[:, -2:] = True
        nu[:, 0] = True
        head_idx = [x_idx[nx], u_idx[nu]]
        head_val = [x_val[nx], u_val[nu]]
        head_cnt = [nx.sum(axis=1), nu.sum(axis=1)]
    else:
        # x_j: L's column in the slack rows (its structural zeros left out: a heading change
        # sees two commands, a risk entry the commands up to its step; explicit zeros would
        # be fill in Clarabel's factorisation), then its two box rows.
        x_idx = np.hstack([np.tile(rows_lc, (d, 1)), rb + np.arange(d)[:, None],
                           rb + d + np.arange(d)[:, None]])  # fmt: skip
        x_val = np.hstack([cols_l, np.ones((d, 1)), -np.ones((d, 1))])
        nz = x_val != 0.0
        nz[:, -2:] = True
        head_idx, head_val = [x_idx[nz]], [x_val[nz]]
        head_cnt = [nz.sum(axis=1)]
    # t_e: -1 in each of its channel rows (ascending: channel 1, 2, 3 blocks).
    t_rows = np.full((kw, 3), -1, dtype=np.int64)
    t_rows[:, 0] = ch1
    t_rows[h2, 1] = ch2
    t_rows[h3, 2] = r3 + np.arange(k3)
    keep = t_rows >= 0
    t_idx = t_rows[keep]
    counts = np.concatenate([*head_cnt, keep.sum(axis=1)])
    indptr = np.concatenate([[0], np.cumsum(counts)])
    indices = np.concatenate([*head_idx, t_idx])
    data = np.concatenate([*head_val, -np.ones(t_idx.size)])
    A = sp.csc_matrix((data, indices, indptr), shape=(nr, n))
    bvec = np.concatenate([np.zeros(r), -model.b1, -model.b2[h2], np.zeros(k3),
                           model.du, -model.dl])  # fmt: skip
    Qd = np.diag(model.Q)
    if np.count_nonzero(model.Q - np.diag(Qd)) == 0:  # the proximal diagonal alone
        ptr = np.concatenate([np.arange(d + 1), np.full(n - d, d)])
        P = sp.csc_matrix((Qd, np.arange(d), ptr), shape=(n, n))
    else:  # upper triangle, column by column
        iu = np.triu_indices(d)
        order = np.lexsort((iu[0], iu[1]))
        ptr = np.concatenate(
            [[0], np.cumsum(np.arange(1, d + 1)), np.full(n - d, d * (d + 1) // 2)]
        )
        P = sp.csc_matrix((model.Q[iu][order], iu[0][order], ptr), shape=(n, n))
    q = np.concatenate([c, np.zeros(r), model.w])
    cones = [clarabel.NonnegativeConeT(nr - r)]
    if lifted:
        cones.insert(0, clarabel.ZeroConeT(r))
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.max_iter = max_iter
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    if time_limit is not None:
        st.time_limit = float(time_limit)
    sol = clarabel.DefaultSolver(P, q, A, bvec, cones, st).solve()
    x = np.clip(np.asarray(sol.x[:d], dtype=float), model.dl, model.du)
    status = str(sol.status)
    # The QP is always feasible (the slacks): an iterate stopped by a limit or by slow
    # progress is still a step of the box, and the solver's line search on the true cost
    # decides whether it helps.
    ok = status in _USABLE and bool(np.isfinite(x).all())
    return Result(x, ok, int(sol.iterations), status)
