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

**Working set.** In a crowded step nearly every entry has a kink somewhere in the box (972
of 1004 in the scaling benchmark's M = 50, N = 20 situations), but at the minimiser only a
few entries sit at one (one to a few dozen): the rest are on a single channel nearby. Replacing
``t_e`` by one of its channels gives a *minorant* of the model (``max_j a_ej >= a_ej``), equal
to it wherever that channel is the largest. So :func:`solve` hands Clarabel the minorant
that keeps slacks for a set ``W`` and fixes every other entry on its channel (linear, folded
into ``c``; :meth:`Model.restricted`): if at the minorant's minimiser ``x_W`` every fixed
channel is still the largest, the minorant equals the model at ``x_W`` and is below it
everywhere, so ``x_W`` minimises the model (uniquely: ``Q`` is positive definite); otherwise
the entries that broke it join ``W`` and the smaller QP is solved again. ``W`` is seeded at an
approximate minimiser, projected Newton on the log-sum-exp smoothing of the model
(:func:`smoothed_minimiser`): the entries whose two largest channels are within a few
smoothing widths there. At M = 50, N = 20 the seed costs ~2 ms, the certified QP has 1-40
slacks and is solved in one round; the whole QP goes to Clarabel when the set grows past
half the entries or a round is not solved, and below :data:`WS_MIN_SLACKS` slacks.
"""

from __future__ import annotations

import time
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

    def ell_t(self, y: FloatArray) -> FloatArray:
        """``L^T y``, shape ``(d,)``, for ``y`` of shape ``(k,)``."""
        if self.L is not None:
            return self.L.T @ y
        assert self.G is not None and self.B is not None
        return self.B.T @ (self.G.T @ y)

    def restricted(self, keep: np.ndarray, channel: np.ndarray) -> Model:
        """The model with slacks only for the entries ``keep`` (bool, ``(k,)``); every other
        entry ``e`` is replaced by its single channel ``channel[e]`` (0, 1 or 2), a linear
        function folded into ``c``. Since ``max_j a_ej >= a_e,channel[e]``, the result is a
        minorant of the model, equal to it wherever those channels are the largest."""
        sign = np.where(channel == 0, 1.0, np.where(channel == 1, -1.0, 0.0))
        c = self.c + self.ell_t(np.where(keep, 0.0, self.w * sign))
        return Model(
            Q=self.Q, c=c, L=None if self.L is None else self.L[keep],
            G=None if self.G is None else self.G[keep], B=self.B, w=self.w[keep],
            b1=self.b1[keep], b2=self.b2[keep], has2=self.has2[keep], has3=self.has3[keep],
            dl=self.dl, du=self.du,
        )  # fmt: skip


@dataclass(frozen=True)
class Result:
    """A solve: the step ``x``, whether it is usable, Clarabel's iterations (summed over the
    working-set rounds), its last status, the slacks of the last QP it was given and the
    number of QPs (rounds)."""

    x: FloatArray
    ok: bool
    iterations: int
    status: str
    slacks: int = 0
    rounds: int = 1


def _clarabel(model: Model, tol: float, max_iter: int, time_limit: float | None) -> Result:
    """Minimise the model with Clarabel (gap and feasibility tolerances ``tol``, at most
    ``max_iter`` iterations and ``time_limit`` seconds), every entry with its slack."""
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
    return Result(x, ok, int(sol.iterations), status, kw)


# --- exact working set, seeded by a smoothed minimiser ------------------------------------------


def solve(
    model: Model,
    *,
    tol: float = 1e-9,
    max_iter: int = 100,
    time_limit: float | None = None,
    working_set: bool = True,
) -> Result:
    """Minimise the model (Clarabel, gap and feasibility tolerances ``tol``, at most
    ``max_iter`` iterations per QP and ``time_limit`` seconds in all).

    With ``working_set`` and more than :data:`WS_MIN_SLACKS` slacks, Clarabel is given only
    the entries whose kink lies near the minimiser (module docstring, **Working set**): the
    minorant :meth:`Model.restricted` of a set ``W`` seeded at :func:`smoothed_minimiser`'s
    point, grown by every entry whose fixed channel is not the largest at the minorant's
    minimiser until there is none; that minimiser is then the model's own (the minorant
    equals the model there and is below it everywhere; ``Q`` positive definite makes it
    unique). When the set grows past half the entries, a round is not solved, or the seed
    fails, the whole QP goes to Clarabel.
    """
    if not working_set or model.k <= WS_MIN_SLACKS:
        return _clarabel(model, tol, max_iter, time_limit)
    t_end = None if time_limit is None else time.perf_counter() + time_limit
    iters = done = 0
    try:
        xs = smoothed_minimiser(model)
    except np.linalg.LinAlgError:
        xs = None
    if xs is not None and bool(np.isfinite(xs).all()):
        a = model.channels(xs)
        # The middle of three channels is the runner-up (every entry has at least two).
        runner_up = np.partition(a, 1, axis=1)[:, 1]
        channel = a.argmax(axis=1)
        keep = a.max(axis=1) - runner_up < WS_BAND * _smoothing(model)[-1]
        rows = np.arange(model.k)
        for rounds in range(1, WS_MAX_ROUNDS + 1):
            if 2 * int(keep.sum()) > model.k:
                break
            left = None if t_end is None else max(t_end - time.perf_counter(), 1e-6)
            res = _clarabel(model.restricted(keep, channel), tol, max_iter, left)
            iters, done = iters + res.iterations, rounds
            if res.status not in ("Solved", "AlmostSolved"):
                break
            a = model.channels(res.x)
            grow = ~keep & (a.max(axis=1) > a[rows, channel])
            if not grow.any():  # certified: the model's own minimiser
                return Result(res.x, res.ok, iters, res.status, res.slacks, rounds)
            keep |= grow
            if t_end is not None and time.perf_counter() > t_end:
                # Out of time: a step of the box all the same (the line search decides).
                return Result(res.x, res.ok, iters, "MaxTime", res.slacks, rounds)
    left = None if t_end is None else max(t_end - time.perf_counter(), 1e-6)
    res = _clarabel(model, tol, max_iter, left)
    return Result(res.x, res.ok, iters + res.iterations, res.status, res.slacks, done + 1)


#: Below this many slacks the whole QP goes to Clarabel (the working set would not pay).
WS_MIN_SLACKS = 64
#: Working-set rounds before the whole QP goes to Clarabel.
WS_MAX_ROUNDS = 6
#: An entry joins the seed set when its two largest channels at the smoothed minimiser are
#: within ``WS_BAND`` smoothing widths (its log-sum-exp weights there not yet saturated:
#: the runner-up's weight is above ``exp(-WS_BAND)``).
WS_BAND = 20.0
#: Smoothing widths of the continuation, relative to the largest channel offset; the
#: projected Newton iterations per width, at most; and the Newton decrement (in smoothing
#: widths) below which a width is done. Chosen on 96 QPs of fresh scaling situations (M = 5
#: to 50): every one certified in one round.
_TAUS = (1e-1, 1e-2, 1e-3)
_NEWTON = 4
_DECREMENT = 1.0


def _smoothing(model: Model) -> tuple[float, ...]:
    scale = max(1.0, float(np.abs(model.b1).max(initial=0.0)))
    return tuple(t * scale for t in _TAUS)


def smoothed_minimiser(model: Model) -> FloatArray:
    """An approximate minimiser of the model: projected Newton on its log-sum-exp smoothing.

    Each ``max_j a_ej`` is replaced by ``tau log sum_j exp(a_ej / tau)`` (within
    ``tau log 3`` of it, smooth and convex), for ``tau`` decreasing along :data:`_TAUS`
    (continuation from ``x = 0``, at most :data:`_NEWTON` iterations each, until the Newton
    decrement ``-g . step`` is below :data:`_DECREMENT` ``tau``); each iteration is a Newton
    step on the variables not held at a bound (Bertsekas' projected Newton, with an Armijo
    backtrack along the projection arc). The Hessian is ``Q + L^T diag(w v / tau) L`` with
    ``v`` the variance of the channels' slopes (1, -1, 0) under the softmax weights, formed
    as ``B^T (G^T diag G) B`` when the rows are lifted. Only a seed for :func:`solve`'s
    working set, never returned as a step.
    """
    lifted = model.L is None
    rows = model.G if lifted else model.L
    assert rows is not None
    B = model.B
    Q, c, w, lo, hi = model.Q, model.c, model.w, model.dl, model.du
    b1 = model.b1
    b2 = np.where(model.has2, model.b2, -np.inf)
    a3 = np.where(model.has3, 0.0, -np.inf)
    qd = np.diag(Q).copy()
    # None with quadratic tracking rows in Q: then the dense Newton system.
    q_diag = None if np.count_nonzero(Q - np.diag(qd)) else qd

    def parts(x: FloatArray, tau: float) -> tuple[float, FloatArray, FloatArray]:
        ell = rows @ (B @ x) if lifted else rows @ x  # type: ignore[operator]
        a1, a2 = ell + b1, b2 - ell
        top = np.maximum(np.maximum(a1, a2), a3)
        inv = 1.0 / tau
        e1, e2 = np.exp((a1 - top) * inv), np.exp((a2 - top) * inv)
        tot = e1 + e2 + np.exp((a3 - top) * inv)
        quad = float(x @ (q_diag * x)) if q_diag is not None else float(x @ (Q @ x))
        val = 0.5 * quad + float(c @ x) + float(w @ (top + tau * np.log(tot)))
        inv_tot = 1.0 / tot
        return val, e1 * inv_tot, e2 * inv_tot

    x = np.clip(np.zeros_like(c), lo, hi)
    width = float(np.max(hi - lo, initial=1.0))
    for tau in _smoothing(model):
        f, p1, p2 = parts(x, tau)
        for _ in range(_NEWTON):
            slope = p1 - p2  # the smoothed max's derivative in ell
            g = (q_diag * x if q_diag is not None else Q @ x) + c + model.ell_t(w * slope)
            curv = w * (p1 + p2 - slope * slope) / tau
            free = ~(((x <= lo) & (g > 0.0)) | ((x >= hi) & (g < 0.0)))
            step = np.zeros_like(x)
            if lifted and q_diag is not None:
                # H = D + B^T C B with C = G^T diag(curv) G (r x r): Woodbury on the free block,
                # (I + C M) y = C B D^-1 g with M = B D^-1 B^T (I + C M has eigenvalues >= 1).
                assert B is not None
                C = (rows.T * curv) @ rows
                Bf, df = B[:, free], q_diag[free]
                dinv_g = g[free] / df
                K = np.eye(C.shape[0]) + C @ ((Bf / df) @ Bf.T)
                y = _solve_small(K, C @ (Bf @ dinv_g))
                step[free] = (Bf.T @ y) / df - dinv_g
            elif free.any():
                if lifted:
                    assert B is not None
                    H = Q + B.T @ ((rows.T * curv) @ rows) @ B
                else:
                    H = Q + (rows.T * curv) @ rows
                step[free] = -np.linalg.solve(H[np.ix_(free, free)], g[free])
            slope_g = float(g @ step)
            if -slope_g <= _DECREMENT * tau:  # near this width's minimiser
                break
            t = 1.0
            for _ in range(30):
                xn = np.minimum(np.maximum(x + t * step, lo), hi)
                fn, q1, q2 = parts(xn, tau)
                if fn <= f + 1e-4 * float(g @ (xn - x)):
                    break
                t *= 0.5
            moved = float(np.max(np.abs(xn - x), initial=0.0))
            x, f, p1, p2 = xn, fn, q1, q2
            if moved <= 1e-12 * width:
                break
    return x


def _solve_small(K: FloatArray, b: FloatArray) -> FloatArray:
    """``K^-1 b`` for a small ``K``: Cramer's rule at 2 x 2 (``numpy.linalg.solve`` costs
    ~30 us of overhead there, called once per Newton iteration), LAPACK otherwise."""
    if K.shape == (2, 2):
        det = K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]
        y = np.array([K[1, 1] * b[0] - K[0, 1] * b[1], K[0, 0] * b[1] - K[1, 0] * b[0]])
        return np.asarray(y / det, dtype=np.float64)
    return np.asarray(np.linalg.solve(K, b), dtype=np.float64)
