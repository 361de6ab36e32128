"""Sequential convex QP over the SAPF cost, registered as ``"qp"`` (OSQP, or cvxpy as a check).

Each cost term of Eq. (20) is a convex outer function of a smooth inner map
(:func:`solvers._casadi_cost.composite_pieces`): ``|R_ij - l_ij|`` or ``max(0, R_ij - l_ij)``
for the risk, ``|wrap(psi_j - psi_{j-1})|`` and ``|V_j - V_{j-1}|`` for the changes, the
goal distance, and ``max(0, |wrap(psi_j - beta)| - alpha/2)`` for the field of view. Around a
reference plan ``x_r`` (the warm start: the previous plan, shifted) every inner map is
linearised, which gives the *prox-linear* convex model of the cost:

* the predicted positions are linear in the command change (linearised Eq. 1 dynamics), so
  each linearised clearance ``l_ij`` is a half-plane: the tangent to the risk zone's circle
  through the point nearest to the reference trajectory; its violation ``R_ij - l_ij`` enters
  through a slack ``t >= R - l_lin, t >= 0`` weighted by the risk weight (hinge) or
  ``t >= |R - l_lin|`` (the paper's abs);
* heading and speed changes enter exactly through slacks ``t >= |e + J dx|`` (``changes="l1"``,
  the cost's own ``|.|``) or as a quadratic tracking term ``w (e + J dx)^2``
  (``changes="quadratic"``);
* the goal distance enters linearly, the field-of-view hinge through slacks;
* a proximal term ``prox/2 * sum_i (dx_i / width_i)^2`` (``width`` = bound widths) keeps the
  QP strictly convex (a unique step) and the step near the reference, and a trust-region box
  ``|dx_i| <= trust * width_i`` bounds it.

The QP is solved with OSQP directly: the sparse matrices are built once per problem structure
(the Jacobian's sparsity is structural) and each call only ``update``\\ s ``q``, ``l``, ``u`` and the
matrix values, warm-started from the previous solution. ``backend="cvxpy"`` states the same QP
with cvxpy parameters (DPP) and solves it with Clarabel: a readable check, tested to give the
same step.

After each QP the **true** (nonlinear) cost is evaluated at ``x_r + a dx`` for
``a in (1, 1/2, 1/4)`` in one ``evaluate`` call; the best point is accepted if it lowers the
cost (then the cost is re-linearised there, up to ``iterations`` QPs: SQP-style), else the
trust region shrinks. ``fun`` is always the true cost of the returned point, never above the
warm start's.

Budget semantics: ``max_evals`` counts ``evaluate`` rows (1 for the warm start, then 3 per QP
with the line search, 1 without); ``max_iters`` caps the QPs (``nit``); ``max_time_s`` is
passed to OSQP and checked between QPs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from toolkit.optim import (
    STATUS_BUDGET,
    STATUS_FAILED,
    STATUS_OK,
    Budget,
    FloatArray,
    OptimizeResult,
    Problem,
)

from . import _casadi_cost as cc
from ._interior import interior_bounds
from ._objective import ObjectiveError, as_plus_inf, evaluate_rows, failed_result
from ._options import check_bool, check_choice, check_int, check_real
from ._start import local_start
from .registry import register

#: Step fractions tried on the true cost after each QP (with ``line_search``).
ALPHAS = (1.0, 0.5, 0.25)
#: Relative tolerance of the model-versus-cost check at the warm start.
_MODEL_RTOL = 1e-9
#: OSQP's "no time limit" (it requires a positive value), s.
_NO_TIME_LIMIT = 1e10
#: A QP step this small (fraction of the bound widths) counts as convergence.
_STEP_TOL = 1e-9


@dataclass(frozen=True, kw_only=True)
class QPOptions:
    """Options of the ``"qp"`` solver.

    Attributes
    ----------
    backend : {"osqp", "cvxpy"}
        OSQP directly (default), or the same QP through cvxpy + Clarabel (slow; a check).
    iterations : int
        QPs (re-linearisations) when the budget sets no ``max_iters`` (>= 1). Default 3.
    changes : {"l1", "quadratic"}
        Heading/speed changes as the cost's exact ``|.|`` (slacks) or as quadratic tracking.
        Default ``"l1"``.
    prox : float
        Proximal weight (units of the cost) per squared bound width (> 0). Default 10: a
        weaker term leaves the QP close to an LP, which OSQP (ADMM) converges on slowly.
    trust : float
        Initial trust-region half-width as a fraction of each bound's width, in (0, 1].
        Default 0.25.
    line_search : bool
        Try ``a in (1, 1/2, 1/4)`` on the true cost after each QP (one call of 3 rows), else
        only the full step. Default True.
    eps : float
        OSQP absolute and relative tolerance (> 0). Default 1e-5.
    polish : bool
        OSQP solution polishing. Default False.
    warm_start : bool
        Warm-start OSQP from its previous solution of the same structure (faster; the result
        then depends on the call history within ``eps``). Default True.
    max_qp_iter : int
        OSQP iteration limit per QP. Default 4000.
    """

    backend: Literal["osqp", "cvxpy"] = "osqp"
    iterations: int = 3
    changes: Literal["l1", "quadratic"] = "l1"
    prox: float = 10.0
    trust: float = 0.25
    line_search: bool = True
    eps: float = 1e-5
    polish: bool = False
    warm_start: bool = True
    max_qp_iter: int = 4000

    def __post_init__(self) -> None:
        check_choice(self, "backend", ("osqp", "cvxpy"))
        check_int(self, "iterations", low=1)
        check_choice(self, "changes", ("l1", "quadratic"))
        check_real(self, "prox", low=0.0, low_open=True)
        check_real(self, "trust", low=0.0, high=1.0, low_open=True)
        check_bool(self, "line_search")
        check_real(self, "eps", low=0.0, low_open=True)
        check_bool(self, "polish")
        check_bool(self, "warm_start")
        check_int(self, "max_qp_iter", low=1)


# --- the convex model: layout built once per structure ------------------------------------------


@dataclass
class QPLayout:
    """Index bookkeeping of the QP of one structure (see the module docstring).

    Decision ``z = (dx (d), t (n_t))``; rows of ``A``: ``d`` trust/bound rows on ``dx``, then
    two rows per slack (``t - J dx >= e - h`` and, for abs-type pieces,
    ``t + J dx >= -e - h``; for hinge-type pieces ``t >= 0``) and a third ``t >= 0`` row per
    hinge-abs slack.
    """

    d: int
    n_e: int
    n_t: int
    lin: Any  # cc.FastFunction (x, p) -> [E, Jnz, W, O]
    jac_rows: np.ndarray  # (nnz,) row in E of each Jacobian nonzero
    jac_cols: np.ndarray  # (nnz,) column (dx index)
    slack_of: np.ndarray  # (n_e,) slack index of each inner entry, -1 if none
    linear_rows: np.ndarray  # inner entries entering linearly (goal)
    square_rows: np.ndarray  # inner entries entering quadratically
    kinds: list[tuple[str, str, int, int]]  # (name, outer, start, stop) of each piece in E
    # A in CSC, with the recipe of its values: value = coef * (Jnz[src] if src >= 0 else 1)
    A_shape: tuple[int, int]
    A_indices: np.ndarray
    A_indptr: np.ndarray
    A_src: np.ndarray
    A_coef: np.ndarray
    # l/u recipe per slack row: row index, inner entry, sign of e, uses the offset, is t >= 0
    row_e: np.ndarray  # (n_rows_t,) inner entry (or -1 for a t >= 0 row)
    row_sign: np.ndarray  # +1: l = e - h ; -1: l = -e - h
    # P (upper triangle, CSC) pattern: diagonal plus the pattern of J_sq^T J_sq
    P_rows: np.ndarray
    P_cols: np.ndarray
    P_indices: np.ndarray
    P_indptr: np.ndarray
    P_perm: np.ndarray  # CSC slot -> (P_rows, P_cols) entry
    solvers: dict[str, Any]


_SLACK_OUTER = {"abs": ("abs", 2), "hinge": ("hinge", 2), "hinge-abs": ("hinge-abs", 3)}


def _layout(graph: cc.ParametricGraph, changes: str) -> QPLayout:
    import casadi as ca
    import scipy.sparse as sp

    def build() -> QPLayout:
        pieces = cc.composite_pieces(graph)
        kinds: list[tuple[str, str, int, int]] = []
        start = 0
        for pc in pieces:
            outer = pc.outer
            if changes == "quadratic" and pc.name in ("heading", "speed"):
                outer = "square"
            k = int(pc.inner.shape[0])
            kinds.append((pc.name, outer, start, start + k))
            start += k
        n_e = start
        E = ca.vertcat(*[pc.inner for pc in pieces])
        W = ca.vertcat(*[pc.weight for pc in pieces])
        Off = ca.vertcat(*[pc.offset for pc in pieces])
        Jx = ca.jacobian(E, graph.x)
        jr, jc = (np.asarray(v, dtype=np.int64) for v in Jx.sparsity().get_triplet())
        lin = cc.FastFunction(
            ca.Function("qp_lin", [graph.x, graph.p], [E, Jx, ca.densify(W), ca.densify(Off)])
        )
        d = graph.dim
        slack_of = np.full(n_e, -1, dtype=np.int64)
        linear_rows: list[int] = []
        square_rows: list[int] = []
        n_t = 0
        # Row recipes: (inner entry or -1, sign of J in the row, sign of e in l)
        rec_e: list[int] = []
        rec_j: list[float] = []
        rec_slack: list[int] = []
        for _, outer, a, b in kinds:
            for e in range(a, b):
                if outer == "linear":
                    linear_rows.append(e)
                    continue
                if outer == "square":
                    square_rows.append(e)
                    continue
                s = n_t
                n_t += 1
                slack_of[e] = s
                rec_e.append(e)
                rec_j.append(-1.0)
                rec_slack.append(s)
                if outer in ("abs", "hinge-abs"):
                    rec_e.append(e)
                    rec_j.append(+1.0)
                    rec_slack.append(s)
                if outer in ("hinge", "hinge-abs"):
                    rec_e.append(-1)
                    rec_j.append(0.0)
                    rec_slack.append(s)
        n_rows = d + len(rec_e)
        # Triplets of A: identity on dx, then per slack row the J row (if any) and the slack.
        rows: list[np.ndarray] = [np.arange(d)]
        cols: list[np.ndarray] = [np.arange(d)]
        src: list[np.ndarray] = [np.full(d, -1)]
        coef: list[np.ndarray] = [np.ones(d)]
        by_row = [np.nonzero(jr == e)[0] for e in range(n_e)]
        for r, (e, sj, s) in enumerate(zip(rec_e, rec_j, rec_slack, strict=True)):
            row = d + r
            if e >= 0:
                nz = by_row[e]
                rows.append(np.full(nz.size, row))
                cols.append(jc[nz])
                src.append(nz)
                coef.append(np.full(nz.size, sj))
            rows.append(np.array([row]))
            cols.append(np.array([d + s]))
            src.append(np.array([-1]))
            coef.append(np.array([1.0]))
        R, C = np.concatenate(rows), np.concatenate(cols)
        S, K = np.concatenate(src), np.concatenate(coef)
        tag = sp.csc_matrix(
            (np.arange(1, R.size + 1, dtype=float), (R, C)), shape=(n_rows, d + n_t)
        )
        tag.sort_indices()
        perm = tag.data.astype(np.int64) - 1
        # P pattern: diagonal of z's dx block plus J_sq^T J_sq (upper triangle).
        pat = np.eye(d, dtype=bool)
        if square_rows:
            Jp = np.zeros((n_e, d), dtype=bool)
            Jp[jr, jc] = True
            Js = Jp[np.asarray(square_rows)].astype(float)
            pat |= (Js.T @ Js) > 0
        pr, pc_ = np.nonzero(np.triu(pat))
        ptag = sp.csc_matrix(
            (np.arange(1, pr.size + 1, dtype=float), (pr, pc_)), shape=(d + n_t, d + n_t)
        )
        ptag.sort_indices()
        return QPLayout(
            d=d, n_e=n_e, n_t=n_t, lin=lin, jac_rows=jr, jac_cols=jc, slack_of=slack_of,
            linear_rows=np.asarray(linear_rows, dtype=np.int64),
            square_rows=np.asarray(square_rows, dtype=np.int64), kinds=kinds,
            A_shape=(n_rows, d + n_t), A_indices=tag.indices.copy(), A_indptr=tag.indptr.copy(),
            A_src=S[perm], A_coef=K[perm],
            row_e=np.asarray(rec_e, dtype=np.int64), row_sign=np.asarray(rec_j),
            P_rows=pr, P_cols=pc_, P_indices=ptag.indices.copy(), P_indptr=ptag.indptr.copy(),
            P_perm=ptag.data.astype(np.int64) - 1, solvers={},
        )  # fmt: skip

    layout: QPLayout = graph.function(("qp-layout", changes), build)
    return layout


@dataclass(frozen=True)
class QPData:
    """The QP ``min 1/2 z'Pz + q'z  s.t.  l <= Az <= u`` of one linearisation (CSC values)."""

    P_data: FloatArray
    q: FloatArray
    A_data: FloatArray
    lo: FloatArray
    hi: FloatArray
    E: FloatArray  # inner values at the reference
    J: FloatArray  # dense Jacobian of the inner maps, (n_e, d)
    W: FloatArray
    off: FloatArray
    dl: FloatArray  # trust/bound box of dx
    du: FloatArray
    prox_diag: FloatArray


def linearise(
    lay: QPLayout,
    x: FloatArray,
    p: FloatArray,
    dl: FloatArray,
    du: FloatArray,
    prox_diag: FloatArray,
) -> QPData:
    """Fill the QP data of the model around ``x`` (module docstring)."""
    E, Jnz, W, off = lay.lin(x, p)
    J = np.zeros((lay.n_e, lay.d))
    J[lay.jac_rows, lay.jac_cols] = Jnz
    A_data = lay.A_coef * np.where(lay.A_src >= 0, Jnz[np.maximum(lay.A_src, 0)], 1.0)
    q = np.zeros(lay.d + lay.n_t)
    if lay.linear_rows.size:
        q[: lay.d] += W[lay.linear_rows] @ J[lay.linear_rows]
    Pfull = np.diag(prox_diag)
    if lay.square_rows.size:
        Js = J[lay.square_rows]
        ws = W[lay.square_rows]
        Pfull = Pfull + 2.0 * (Js.T * ws) @ Js
        q[: lay.d] += 2.0 * (ws * E[lay.square_rows]) @ Js
    sl = lay.slack_of >= 0
    q[lay.d + lay.slack_of[sl]] = W[sl]
    P_vals = Pfull[lay.P_rows, lay.P_cols]
    P_data = P_vals[lay.P_perm]
    e_idx = np.maximum(lay.row_e, 0)
    l_t = np.where(lay.row_e >= 0, -lay.row_sign * E[e_idx] - off[e_idx], 0.0)
    lo = np.concatenate([dl, l_t])
    hi = np.concatenate([du, np.full(l_t.size, np.inf)])
    return QPData(P_data, q, A_data, lo, hi, E, J, W, off, dl, du, prox_diag)


def model_value(lay: QPLayout, data: QPData, dx: FloatArray) -> float:
    """Value of the convex model at ``dx`` (slacks at their optimum), without constants."""
    z = data.E + data.J @ dx
    v = 0.5 * float(dx @ (data.prox_diag * dx))
    for _, outer, a, b in lay.kinds:
        w, zz, oo = data.W[a:b], z[a:b], data.off[a:b]
        if outer == "square":
            v += float(w @ (zz * zz))
        else:
            v += cc.recompose(outer, zz, w, oo)
    return v


def exact_model_value(lay: QPLayout, x: FloatArray, p: FloatArray) -> float:
    """The pieces at ``x`` with their own outer functions (``|.|`` for the changes even with
    ``changes="quadratic"``): equals the true (non-smooth) cost at ``x``."""
    E, _, W, off = lay.lin(x, p)
    v = 0.0
    for _, outer, a, b in lay.kinds:
        kind = "abs" if outer == "square" else outer
        v += cc.recompose(kind, E[a:b], W[a:b], off[a:b])
    return v


# --- OSQP and cvxpy back ends ------------------------------------------------------------------


def _osqp_solve(lay: QPLayout, data: QPData, o: QPOptions, time_limit: float | None) -> Any:
    import osqp
    import scipy.sparse as sp

    n = lay.d + lay.n_t
    key = (o.eps, o.polish, o.max_qp_iter)
    s = lay.solvers.get("osqp")
    if s is None or lay.solvers.get("osqp_settings") != key:
        # Built from the structural pattern: OSQP keeps explicit zeros, so a numerically zero
        # entry of this step stays in the pattern that later updates fill.
        P = sp.csc_matrix((data.P_data, lay.P_indices, lay.P_indptr), shape=(n, n))
        A = sp.csc_matrix((data.A_data, lay.A_indices, lay.A_indptr), shape=lay.A_shape)
        s = osqp.OSQP()
        s.setup(
            P=P, q=data.q, A=A, l=data.lo, u=data.hi, verbose=False, eps_abs=o.eps,
            eps_rel=o.eps, polishing=o.polish, max_iter=o.max_qp_iter, adaptive_rho_interval=25,
            warm_starting=True,
        )  # fmt: skip
        lay.solvers["osqp"] = s
        lay.solvers["osqp_settings"] = key
        lay.solvers.pop("osqp_time_limit", None)
    s.update(q=data.q, l=data.lo, u=data.hi, Px=data.P_data, Ax=data.A_data)
    tl = _NO_TIME_LIMIT if time_limit is None else float(time_limit)
    if lay.solvers.get("osqp_time_limit") != tl:
        s.update_settings(time_limit=tl)
        lay.solvers["osqp_time_limit"] = tl
    if not o.warm_start:
        s.warm_start(x=np.zeros(n), y=np.zeros(lay.A_shape[0]))
    return s.solve(raise_error=False)


def osqp_step(
    lay: QPLayout, data: QPData, o: QPOptions, time_limit: float | None = None
) -> tuple[FloatArray, str, bool, int]:
    """Solve the QP with OSQP: ``(dx, status string, ok, OSQP iterations)``."""
    import osqp

    try:
        r = _osqp_solve(lay, data, o, time_limit)
    except Exception as exc:  # osqp.OSQPException, ValueError on bad data: a failed step
        lay.solvers.pop("osqp", None)
        return np.full(lay.d, np.nan), f"OSQP error: {type(exc).__name__}: {exc}", False, 0
    # An OSQP iterate at its iteration or time limit is still a feasible step of the box (the
    # slacks make every QP feasible); the true-cost line search decides whether it helps.
    usable = (
        osqp.SolverStatus.OSQP_SOLVED,
        osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
        osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED,
    )
    ok = r.info.status_val in usable
    dx = np.asarray(r.x[: lay.d], dtype=float) if r.x is not None else np.full(lay.d, np.nan)
    return dx, str(r.info.status), bool(ok and np.isfinite(dx).all()), int(r.info.iter)


def cvxpy_problem(lay: QPLayout) -> Any:
    """The same QP stated with cvxpy parameters (DPP), built once per structure.

    Written from the model, not from OSQP's matrices: per piece, a slack vector ``t`` with
    ``t >= z`` (and ``t >= -z`` for abs, ``t >= 0`` for hinges; ``z`` the linearised inner map
    minus its offset), the linear goal term as ``g . dx``, the quadratic tracking as a sum of
    squares, the proximal term, and the trust/bound box.
    """
    import cvxpy as cp

    cached = lay.solvers.get("cvxpy")
    if cached is not None:
        return cached
    d, n_e = lay.d, lay.n_e
    n_sq = max(lay.square_rows.size, 1)
    dx = cp.Variable(d, name="dx")
    par = {
        "E": cp.Parameter(n_e, name="E"),
        "J": cp.Parameter((n_e, d), name="J"),
        "W": cp.Parameter(n_e, nonneg=True, name="W"),
        "off": cp.Parameter(n_e, name="off"),
        "g_lin": cp.Parameter(d, name="g_lin"),
        "sqrtWJ": cp.Parameter((n_sq, d), name="sqrtWJ"),
        "sqrtWE": cp.Parameter(n_sq, name="sqrtWE"),
        "dl": cp.Parameter(d, name="dl"),
        "du": cp.Parameter(d, name="du"),
        "sqrt_prox": cp.Parameter(d, nonneg=True, name="sqrt_prox"),
    }
    E, J, W, off = par["E"], par["J"], par["W"], par["off"]
    objective = 0.5 * cp.sum_squares(cp.multiply(par["sqrt_prox"], dx)) + par["g_lin"] @ dx
    cons = [dx >= par["dl"], dx <= par["du"]]
    for name, outer, a, b in lay.kinds:
        if outer in ("linear", "square"):
            continue
        t = cp.Variable(b - a, name=f"t_{name}")
        z = E[a:b] + J[a:b, :] @ dx
        objective = objective + W[a:b] @ t
        if outer == "hinge":
            cons += [t >= z, t >= 0]
        elif outer == "abs":
            cons += [t >= z, t >= -z]
        else:  # hinge-abs: t >= |z| - offset, t >= 0
            cons += [t >= z - off[a:b], t >= -z - off[a:b], t >= 0]
    if lay.square_rows.size:
        objective = objective + cp.sum_squares(par["sqrtWJ"] @ dx + par["sqrtWE"])
    prob = cp.Problem(cp.Minimize(objective), cons)
    lay.solvers["cvxpy"] = (prob, dx, par)
    return lay.solvers["cvxpy"]


def cvxpy_step(
    lay: QPLayout, data: QPData, solver: str = "CLARABEL"
) -> tuple[FloatArray, str, bool, int]:
    """Solve the same QP with cvxpy (default Clarabel): ``(dx, status, ok, iterations)``."""
    prob, dx, par = cvxpy_problem(lay)
    par["E"].value = data.E
    par["J"].value = data.J
    par["W"].value = np.maximum(data.W, 0.0)
    par["off"].value = data.off
    g = np.zeros(lay.d)
    if lay.linear_rows.size:
        g = data.W[lay.linear_rows] @ data.J[lay.linear_rows]
    par["g_lin"].value = g
    if lay.square_rows.size:
        sw = np.sqrt(np.maximum(data.W[lay.square_rows], 0.0))
        par["sqrtWJ"].value = sw[:, None] * data.J[lay.square_rows]
        par["sqrtWE"].value = sw * data.E[lay.square_rows]
    else:
        par["sqrtWJ"].value = np.zeros((1, lay.d))
        par["sqrtWE"].value = np.zeros(1)
    par["dl"].value = data.dl
    par["du"].value = data.du
    par["sqrt_prox"].value = np.sqrt(data.prox_diag)
    try:
        prob.solve(solver=solver)
    except Exception as exc:  # cvxpy.SolverError and friends: a failed step, not a crash
        return np.full(lay.d, np.nan), f"{type(exc).__name__}: {exc}", False, 0
    ok = prob.status in ("optimal", "optimal_inaccurate") and dx.value is not None
    val = np.asarray(dx.value, dtype=float) if dx.value is not None else np.full(lay.d, np.nan)
    iters = int(getattr(prob.solver_stats, "num_iters", 0) or 0)
    return val, str(prob.status), bool(ok and np.isfinite(val).all()), iters


# --- the solver ---------------------------------------------------------------------------------


@register(
    "qp",
    options=QPOptions,
    stochastic=False,
    requires=("avoidance",),
    summary="sequential convex QP (prox-linear model: half-planes, slacks) with OSQP or cvxpy",
)
def solve_qp(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    options: QPOptions,
) -> OptimizeResult:
    """Minimise the avoidance problem by sequential convex QPs (module docstring).

    Parameters
    ----------
    problem : toolkit.cost.AvoidanceProblem
        Problem of one planner step.
    x0 : ndarray, shape (d,)
        Reference plan (warm start), clipped into the bounds.
    lower, upper : ndarray, shape (d,)
        Validated bounds.
    budget : Budget
        ``max_evals`` (rows of ``evaluate``), ``max_iters`` (QPs), ``max_time_s``.
    rng : numpy.random.Generator
        Unused (deterministic up to OSQP's warm start).
    options : QPOptions

    Returns
    -------
    OptimizeResult
        ``nit`` = QPs solved; ``extra``: ``backend``, ``qp_status`` (last), ``qp_iters`` (per
        QP), ``model_decrease`` (last), ``trust`` (final radius fraction).
    """
    del rng
    t_end = None if budget.max_time_s is None else time.perf_counter() + budget.max_time_s
    try:
        graph, p = cc.graph_for(problem)
        lay = _layout(graph, options.changes)
    except cc.NotParametric as exc:
        return failed_result(x0, math.inf, f"qp: {exc}", nit=0, nfev=0)
    except ValueError as exc:  # a cost term without a convex model
        return failed_result(x0, math.inf, f"qp: {exc}", nit=0, nfev=0)
    n_alpha = len(ALPHAS) if options.line_search else 1
    cap = budget.max_evals
    extra: dict[str, Any] = {"backend": options.backend, "qp_iters": []}
    if cap is not None and cap < 1:
        return failed_result(x0, math.inf, "qp: max_evals < 1", nit=0, nfev=0, extra=extra)
    # The reference plan: x0 or its Eq. (19) escape (solvers._start), with its true cost.
    chosen = local_start(problem, x0, max_rows=None if cap is None else cap - 2)
    x0, nfev = chosen.x, chosen.rows
    extra["start"] = chosen.name
    if chosen.f is not None:
        f = chosen.f
    else:
        try:
            f = float(as_plus_inf(evaluate_rows(problem.evaluate, x0[None, :], 1))[0])
        except ObjectiveError as exc:
            return failed_result(x0, math.inf, str(exc), nit=0, nfev=nfev + 1, extra=extra)
        nfev += 1
    # Steps stay a hair inside the bounds (solvers._interior: the speed clip's kink); the
    # warm start is kept as given (it is the point to beat).
    x = x0.copy()
    width = np.where(upper > lower, upper - lower, 1.0)
    lower, upper = interior_bounds(lower, upper)
    prox_diag = options.prox / width**2
    trust = options.trust
    n_qp = options.iterations if budget.max_iters is None else budget.max_iters
    check_model = not bool(graph.cost_config.smooth) and math.isfinite(f)
    nit = 0
    status, why = STATUS_OK, "converged"
    qp_status = ""
    while nit < n_qp:
        if cap is not None and nfev + 1 > cap:
            status, why = STATUS_BUDGET, f"max_evals={cap} reached after {nit} QPs"
            break
        if t_end is not None and time.perf_counter() > t_end:
            status, why = STATUS_BUDGET, f"max_time_s reached after {nit} QPs"
            break
        dl = np.maximum(lower - x, -trust * width)
        du = np.minimum(upper - x, trust * width)
        data = linearise(lay, x, p, dl, du, prox_diag)
        if not (np.isfinite(data.E).all() and np.isfinite(data.J).all()):
            status, why = STATUS_FAILED, f"non-finite linearisation at QP {nit + 1}"
            break
        if nit == 0 and check_model:
            # The pieces re-state the cost's terms: at dx = 0 they must give the true cost.
            m0 = exact_model_value(lay, x, p)
            if abs(m0 - f) > _MODEL_RTOL * max(1.0, abs(f)):
                status = STATUS_FAILED
                why = (
                    f"the convex model ({m0!r}) does not reproduce the cost ({f!r}) at x0: "
                    "solvers._casadi_cost.composite_pieces is out of date with toolkit.cost"
                )
                break
        left = None if t_end is None else max(t_end - time.perf_counter(), 1e-6)
        if options.backend == "osqp":
            dx, qp_status, ok, qit = osqp_step(lay, data, options, left)
        else:
            dx, qp_status, ok, qit = cvxpy_step(lay, data)
        nit += 1
        extra["qp_iters"].append(qit)
        if not ok:
            if nit == 1:
                status, why = STATUS_FAILED, f"QP {nit} failed: {qp_status}"
            else:  # earlier QPs improved x: keep it, and say why the iterations stopped
                why = f"stopped after QP {nit} failed ({qp_status})"
                extra["qp_failed"] = True
            break
        dx = np.minimum(np.maximum(dx, dl), du)
        if float(np.max(np.abs(dx) / width)) <= _STEP_TOL:
            status, why = STATUS_OK, f"converged: QP step below {_STEP_TOL:g} of the bound widths"
            break
        k = n_alpha if cap is None else min(n_alpha, cap - nfev)
        cand = np.minimum(np.maximum(x + np.outer(ALPHAS[:k], dx), lower), upper)
        try:
            fc = as_plus_inf(evaluate_rows(problem.evaluate, cand, k))
        except ObjectiveError as exc:
            return failed_result(x, f, str(exc), nit=nit, nfev=nfev + k, extra=extra)
        nfev += k
        j = int(np.argmin(fc))
        m0 = model_value(lay, data, np.zeros(lay.d))
        extra["model_decrease"] = m0 - model_value(lay, data, dx)
        if fc[j] < f:
            x, f = cand[j], float(fc[j])
            if j == 0 and float(np.max(np.abs(dx) / width)) >= 0.99 * trust:
                trust = min(2.0 * trust, 1.0)
            elif j > 0:
                trust = max(ALPHAS[j] * trust, 1e-6)
        else:
            trust = max(0.25 * trust, 1e-6)
    extra.update(qp_status=qp_status, trust=trust)
    if not math.isfinite(f):
        return failed_result(
            x0, math.inf, f"qp: no finite cost ({why})", nit=nit, nfev=nfev, extra=extra
        )
    if status == STATUS_FAILED:
        return failed_result(x, f, f"qp: {why}", nit=nit, nfev=nfev, extra=extra)
    if status == STATUS_OK and nit >= n_qp:
        why = f"{nit} QP iterations done"
    return OptimizeResult(
        x=np.array(x, dtype=np.float64),
        fun=f,
        success=True,
        status=status,
        message=f"qp ({options.backend}): {why}",
        nit=nit,
        nfev=nfev,
        extra=extra,
    )
