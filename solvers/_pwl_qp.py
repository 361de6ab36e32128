"""The ``qp`` solver's convex model as a QP with slacks, solved by Clarabel over a working set.

The model (:mod:`solvers.qp`) is

.. math::

    \\min_{d_l \\le x \\le d_u} \\tfrac12 x^T Q x + c^T x
        + \\sum_{e \\in S} w_e \\, t_e(x), \\qquad
    t_e(x) = \\max_{j \\in C_e} a_{ej}(x)

over the entries ``S`` whose outer function has a kink inside the box (every other entry is
already folded into ``c``), each ``t_e`` the largest of its *channels*: ``a_1 = l_e + b1_e``
(every entry), ``a_2 = b2_e - l_e`` (``|.|`` and hinge-abs), ``a_3 = 0`` (hinge and
hinge-abs), with ``l = L x`` the linearised inner maps.

**Lifted rows.** For the held parameterisations (potential-field, direct) every inner map
depends on the decision only through the commands, so ``L = G B`` with ``B`` the ``r x d``
Jacobian of the commands (``r = 2``). Clarabel then gets the commands ``u = B x`` as
variables of their own: each slack row has ``r + 1`` nonzeros instead of ``d + 1`` (M + 2 for
potential-field gains).

**Working set (exact).** Clarabel's cost grows with the slacks (M = 50 obstacles, N = 20 steps:
~1000 entries, all with a kink in the trust box). For any choice of one channel ``j_e`` per
entry, ``w_e a_{e j_e}(x) <= w_e t_e(x)``, so replacing the entries outside a working set
``W`` by their chosen channel gives a QP whose objective is a *minorant* of the model's,
equal to it where each folded entry's chosen channel is its largest. Hence: solve the QP of
``W`` (slacks for ``W`` only) for ``x_W``; its minimum is a lower bound of the model's and the
model at ``x_W`` an upper bound, and their difference is ``sum_{e not in W} w_e (t_e(x_W) -
a_{e j_e}(x_W))``. When that is at most ``tol`` (relative), ``x_W`` is the model's minimiser
(to ``tol`` and Clarabel's own tolerance); otherwise the entries that contribute join ``W``,
the others take their largest channel at ``x_W``, and the QP is solved again (``W`` only
grows, so this ends, at worst with ``W = S``). The first ``W`` is the entries whose kink is
near the reference point (:func:`near_kinks`), or a set carried over from the previous QP of
the same solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.optim import FloatArray

#: Rounds of the working-set loop after which the remaining entries all join at once.
MAX_ROUNDS = 6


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


def near_kinks(model: Model, x: FloatArray, radius: float) -> np.ndarray:
    """Entries with a kink within ``radius`` of ``x`` in the command space: ``(t_e - second
    largest channel) / (2 |g_e|) <= radius``, ``g_e`` the entry's row of ``G`` (lifted: per
    command, rad and m/s) or of ``L`` (a sequence decision is its commands). Boolean mask,
    shape ``(k,)``."""
    a = np.sort(model.channels(x), axis=1)
    sep = a[:, 2] - a[:, 1]
    rows = model.L if model.L is not None else model.G
    assert rows is not None
    norm = np.linalg.norm(rows, axis=1)
    return sep <= 2.0 * radius * norm


@dataclass(frozen=True)
class Result:
    x: FloatArray
    ok: bool
    iterations: int  # Clarabel iterations, all rounds
    rounds: int
    working: np.ndarray  # final working set (bool mask over the k entries)
    status: str
    gap: float  # model at x minus the last minorant's minimum, relative (upper bound)


def solve(
    model: Model,
    working: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 100,
) -> Result:
    """Minimise the model by the working-set loop (module docstring), from ``working``
    (bool mask, shape ``(k,)``); the folded entries start on their largest channel at the
    box's centre point nearest 0 (the reference plan)."""
    k = model.k
    W = np.asarray(working, dtype=bool).copy()
    x_ref = np.clip(0.0, model.dl, model.du)
    choice = np.argmax(model.channels(x_ref), axis=1)
    iters = 0
    status = ""
    for rnd in range(1, MAX_ROUNDS + 2):
        if rnd > MAX_ROUNDS:
            W[:] = True
        x, ok, it, status, lower = _solve_subset(model, W, choice, tol, max_iter)
        iters += it
        if not ok:
            return Result(x, False, iters, rnd, W, status, np.inf)
        a = model.channels(x)
        best = a.max(axis=1)
        contrib = np.where(W, 0.0, model.w * (best - a[np.arange(k), choice]))
        upper = model.value(x)
        gap = max(upper - lower, 0.0) / (1.0 + abs(upper))
        if float(contrib.sum()) <= tol * (1.0 + abs(upper)) or W.all():
            return Result(x, True, iters, rnd, W, status, gap)
        W |= contrib > 0.0
        choice = np.argmax(a, axis=1)
    raise AssertionError("unreachable: the last round has every entry in the working set")


def _solve_subset(
    model: Model, W: np.ndarray, choice: np.ndarray, tol: float, max_iter: int
) -> tuple[FloatArray, bool, int, str, float]:
    """The minorant QP of working set ``W`` (the others on channel ``choice``) by Clarabel:
    ``(x, ok, iterations, status, minimum)``."""
    import clarabel
    import scipy.sparse as sp

    d = model.c.size
    fold = ~W
    # Folded entries: w (l + b1) on channel 1, w (b2 - l) on channel 2, 0 on channel 3.
    s1 = fold & (choice == 0)
    s2 = fold & (choice == 1)
    coef = model.w * (s1.astype(float) - s2.astype(float))
    const = float(model.w[s1] @ model.b1[s1] + model.w[s2] @ model.b2[s2])
    lifted = model.L is None
    if lifted:
        assert model.G is not None and model.B is not None
        c = model.c + model.B.T @ (model.G.T @ coef)
        r = model.B.shape[0]
        Lrows = model.G[W]
        lcols = d + np.arange(r)
    else:
        assert model.L is not None
        c = model.c + model.L.T @ coef
        r = 0
        Lrows = model.L[W]
        lcols = np.arange(d)
    ent = np.flatnonzero(W)
    kw = ent.size
    n = d + r + kw
    ot = d + r
    nl = lcols.size
    ri: list[np.ndarray] = []
    ci: list[np.ndarray] = []
    vi: list[np.ndarray] = []
    bs: list[FloatArray] = []
    nr = 0
    if lifted:  # B x - u = 0
        assert model.B is not None
        rr, cc = np.nonzero(model.B)
        ri += [rr, np.arange(r)]
        ci += [cc, d + np.arange(r)]
        vi += [model.B[rr, cc], -np.ones(r)]
        bs.append(np.zeros(r))
        nr = r

    def rows(pos: np.ndarray, sign: float, rhs: FloatArray) -> None:
        # Clarabel's A z + s = b, s >= 0, for t_e >= sign * l_e + rhs_e.
        nonlocal nr
        m = pos.size
        rr = nr + np.arange(m)
        ri.extend([np.repeat(rr, nl), rr])
        ci.extend([np.tile(lcols, m), ot + pos])
        vi.extend([sign * Lrows[pos].reshape(-1), -np.ones(m)])
        bs.append(-rhs)
        nr += m

    pos = np.arange(kw)
    rows(pos, 1.0, model.b1[ent])
    p2 = pos[model.has2[ent]]
    rows(p2, -1.0, model.b2[ent][p2])
    p3 = pos[model.has3[ent]]
    ri.append(nr + np.arange(p3.size))
    ci.append(ot + p3)
    vi.append(-np.ones(p3.size))
    bs.append(np.zeros(p3.size))
    nr += p3.size
    for sign, bound in ((1.0, model.du), (-1.0, -model.dl)):
        ri.append(nr + np.arange(d))
        ci.append(np.arange(d))
        vi.append(np.full(d, sign))
        bs.append(bound)
        nr += d
    A = sp.csc_matrix((np.concatenate(vi), (np.concatenate(ri), np.concatenate(ci))), shape=(nr, n))
    Qu = sp.coo_matrix(np.triu(model.Q))
    P = sp.csc_matrix((Qu.data, (Qu.row, Qu.col)), shape=(n, n))
    q = np.concatenate([c, np.zeros(r), model.w[ent]])
    cones = [clarabel.NonnegativeConeT(nr - r)]
    if lifted:
        cones.insert(0, clarabel.ZeroConeT(r))
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.max_iter = max_iter
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    sol = clarabel.DefaultSolver(P, q, A, np.concatenate(bs), cones, st).solve()
    x = np.clip(np.asarray(sol.x[:d], dtype=float), model.dl, model.du)
    status = str(sol.status)
    ok = status in ("Solved", "AlmostSolved") and bool(np.isfinite(x).all())
    return x, ok, int(sol.iterations), status, float(sol.obj_val) + const
