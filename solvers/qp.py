"""Sequential convex QP over the SAPF cost, registered as ``"qp"`` (Clarabel; OSQP or cvxpy).

Each cost term of Eq. (20) is a convex outer function of a smooth inner map, as the cost
itself defines it (:meth:`toolkit.cost.CompiledCost.pieces`, from the same
:class:`toolkit.cost.Term` definitions as every other backend, so the model cannot drift):
``|R_ij - l_ij|`` or ``max(0, R_ij - l_ij)`` for the risk, ``|wrap(psi_j - psi_{j-1})|`` and
``|V_j - V_{j-1}|`` for the changes, the goal distance, and
``max(0, |wrap(psi_j - beta)| - alpha/2)`` for the field of view. Around a reference plan
``x_r`` (the warm start: the previous plan, shifted) every inner map is linearised, which
gives the *prox-linear* convex model of the cost:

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

**Lifted linearisation.** Every inner map sees the decision only through the trajectory,
and the trajectory is a rollout of the commands (:mod:`toolkit.cost.parameterisation`), so
``J = G B`` with ``B = d(commands)/dx`` (chain rule). For the potential-field decision
(``x = (k_1..k_M, V_c)``, two commands) :func:`linearise` evaluates ``B`` and ``G = J B^+``
(CasADi forward mode with the two columns of ``B^+``; ``(J B^+) B = J`` because ``J``'s rows lie
in ``B``'s row space) instead of the ``n_e x (M + 1)`` Jacobian, and the QP keeps the rows
factored.

**The QP.** Only the entries whose outer function can change branch inside the trust/bound
box get a slack (:func:`structured_model`, :func:`reduce_qp`: the others are linear there, so
this is the same QP). The default back end, ``"clarabel"``, hands that QP to Clarabel (an
interior-point method; :mod:`solvers._pwl_qp`) with the commands ``u = B dx`` as variables of
their own when lifted, so every slack row has 3 nonzeros instead of M + 2; it solves the QP
to ``qp_tol`` (1e-9) in 10-20 iterations whatever the number of slacks. In a crowded step
(hundreds of slacks) Clarabel is given only a certified *working set* (``working_set``,
:func:`solvers._pwl_qp.solve`): the entries whose kink lies near the minimiser, seeded at the
minimiser of a smoothed model, every other entry on the channel it takes there; the step is
the whole QP's minimiser, certified (it is re-solved with more entries until every fixed
channel is the largest at the step), with 1-40 slacks instead of ~1000 at M = 50, N = 20.
OSQP (ADMM, the previous default, ``backend="osqp"``) needs thousands of iterations on these LP-like QPs
once hundreds of entries have a kink in the box (every obstacle-step of a crowded step: it
then stops at ``max_qp_iter``). ``backend="cvxpy"`` states the same QP with cvxpy
parameters (DPP) and solves it with Clarabel: a readable check, tested to give the same
step. Each QP is set up afresh, so a solve does not depend on earlier calls.

After each QP the **true** (nonlinear) cost is evaluated at ``x_r + a dx`` for
``a in (1, 1/2, 1/4)`` in one ``evaluate`` call; the best point is accepted if it lowers the
cost (then the cost is re-linearised there, up to ``iterations`` QPs: SQP-style), else the
trust region shrinks. ``fun`` is always the true cost of the returned point, never above the
warm start's.

Budget semantics: ``max_evals`` counts ``evaluate`` rows (1 for the warm start, then 3 per QP
with the line search, 1 without); ``max_iters`` caps the QPs (``nit``); ``max_time_s`` is
passed to Clarabel (or OSQP) and checked between QPs.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from toolkit.cost import outer_value
from toolkit.optim import (
    STATUS_BUDGET,
    STATUS_FAILED,
    STATUS_OK,
    Budget,
    CompiledForm,
    FloatArray,
    OptimizeResult,
    Problem,
)

from . import _casadi_cost as cc
from ._interior import interior_bounds
from ._objective import ObjectiveError, as_plus_inf, evaluate_rows, failed_result
from ._options import MAX_ITERATIONS, check_bool, check_choice, check_int, check_real
from ._start import local_start
from .registry import register

#: Step fractions tried on the true cost after each QP (with ``line_search``).
ALPHAS = (1.0, 0.5, 0.25)
#: OSQP's "no time limit" (it requires a positive value), s.
_NO_TIME_LIMIT = 1e10
#: OSQP's ``adaptive_rho_interval`` (iterations between step-size updates).
OSQP_ADAPTIVE_RHO_INTERVAL = 25
#: A QP step this small (fraction of the bound widths) counts as convergence.
_STEP_TOL = 1e-9


@dataclass(frozen=True, kw_only=True)
class QPOptions:
    """Options of the ``"qp"`` solver.

    Attributes
    ----------
    backend : {"clarabel", "osqp", "cvxpy"}
        Clarabel on the structured QP (:func:`structured_model`, :mod:`solvers._pwl_qp`;
        default), OSQP on the QP of :func:`reduce_qp`, or the same QP through cvxpy +
        Clarabel (slow; the readable check).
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
        Start OSQP from the zero step with its slacks at their values (a feasible point)
        instead of from zero. Default True.
    max_qp_iter : int
        OSQP iteration limit per QP. Default 4000.
    qp_tol : float
        ``"clarabel"``: Clarabel's gap and feasibility tolerances (> 0). Default 1e-9.
    qp_max_iter : int
        ``"clarabel"``: Clarabel's iteration limit per QP (> 0). Default 100.
    working_set : bool
        ``"clarabel"``: give Clarabel only the entries whose kink lies near the QP's
        minimiser, grown until the minimiser is certified to be the whole QP's
        (:func:`solvers._pwl_qp.solve`; the same step to Clarabel's tolerance). Default True.
    """

    backend: Literal["clarabel", "osqp", "cvxpy"] = "clarabel"
    iterations: int = 3
    changes: Literal["l1", "quadratic"] = "l1"
    prox: float = 10.0
    trust: float = 0.25
    line_search: bool = True
    eps: float = 1e-5
    polish: bool = False
    warm_start: bool = True
    max_qp_iter: int = 4000
    qp_tol: float = 1e-9
    qp_max_iter: int = 100
    working_set: bool = True

    def __post_init__(self) -> None:
        check_choice(self, "backend", ("clarabel", "osqp", "cvxpy"))
        check_int(self, "iterations", low=1, high=MAX_ITERATIONS)
        check_choice(self, "changes", ("l1", "quadratic"))
        check_real(self, "prox", low=0.0, low_open=True)
        check_real(self, "trust", low=0.0, high=1.0, low_open=True)
        check_bool(self, "line_search")
        check_real(self, "eps", low=0.0, low_open=True)
        check_bool(self, "polish")
        check_bool(self, "warm_start")
        check_int(self, "max_qp_iter", low=1, high=MAX_ITERATIONS)
        check_real(self, "qp_tol", low=0.0, low_open=True)
        check_int(self, "qp_max_iter", low=1, high=MAX_ITERATIONS)
        check_bool(self, "working_set")


# --- the convex model: layout built once per structure ------------------------------------------


@dataclass
class QPLayout:
    """Index bookkeeping of the convex model of one structure (see the module docstring).

    The inner maps of every piece are stacked into one vector ``E`` (``n_e`` entries) with
    Jacobian ``J`` (``n_e x d``); each entry has the outer kind of its piece.
    """

    d: int
    n_e: int
    lin: Any  # cc.FastFunction (x, p) -> [E, Jnz, W, O]
    jac_rows: np.ndarray  # (nnz,) row in E of each Jacobian nonzero
    jac_cols: np.ndarray  # (nnz,) column (dx index)
    linear_rows: np.ndarray  # inner entries entering linearly (goal)
    square_rows: np.ndarray  # inner entries entering quadratically
    code: np.ndarray  # (n_e,) outer kind per entry: _LINEAR, _SQUARE, _HINGE, _ABS, _HINGE_ABS
    kinds: list[tuple[str, str, int, int]]  # (name, outer, start, stop) of each piece in E
    solvers: dict[str, Any]
    #: The factored linearisation ``J = G B`` when the commands are fewer than the decision
    #: variables (potential-field: 2 commands, M + 1 gains and speed), else None:
    #: ``(x, p, V) -> [E, J V, W, O]`` and ``(x, p) -> B`` (module docstring).
    lift: Any = None
    cmd_jac: Any = None
    r: int = 0
    #: Taken around a solve of the cached cvxpy problem (its parameters and solution are the
    #: problem object's: one solve at a time); the other back ends share nothing mutable.
    lock: Any = field(default_factory=threading.Lock)


_LINEAR, _SQUARE, _HINGE, _ABS, _HINGE_ABS = range(5)
_CODE = {"linear": _LINEAR, "square": _SQUARE, "hinge": _HINGE, "abs": _ABS,
         "hinge-abs": _HINGE_ABS}  # fmt: skip


def _layout(graph: CompiledForm, changes: str) -> QPLayout:
    import casadi as ca

    def build() -> QPLayout:
        pieces = graph.pieces()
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
        code = np.empty(n_e, dtype=np.int64)
        for _, outer, a, b in kinds:
            code[a:b] = _CODE[outer]
        # Every inner map sees the decision only through the trajectory, a rollout of the
        # commands (toolkit.cost.parameterisation): J = dE/dcmd * B, B = dcmd/dx (chain rule).
        cmds = ca.vertcat(*graph.traj.psi_c, *graph.traj.v_c)
        r = int(cmds.shape[0])
        lift = cmd_jac = None
        if r < graph.dim:
            V = ca.SX.sym("V", graph.dim, r)
            JV = ca.densify(ca.jtimes(E, graph.x, V))
            lift = cc.FastFunction(
                ca.Function("qp_lift", [graph.x, graph.p, V],
                            [E, JV, ca.densify(W), ca.densify(Off)])
            )  # fmt: skip
            cmd_jac = cc.FastFunction(
                ca.Function(
                    "qp_cmd_jac", [graph.x, graph.p], [ca.densify(ca.jacobian(cmds, graph.x))]
                )
            )
        return QPLayout(
            d=graph.dim, n_e=n_e, lin=lin, jac_rows=jr, jac_cols=jc,
            linear_rows=np.flatnonzero(code == _LINEAR),
            square_rows=np.flatnonzero(code == _SQUARE), code=code, kinds=kinds, solvers={},
            lift=lift, cmd_jac=cmd_jac, r=r,
        )  # fmt: skip

    layout: QPLayout = graph.function(("qp-layout", changes), build)
    return layout


@dataclass(frozen=True)
class QPData:
    """The convex model of one linearisation: ``z = E + J dx`` per entry, its weights and
    offsets, the trust/bound box of ``dx`` and the proximal weights."""

    E: FloatArray  # inner maps at the reference, (n_e,)
    J: FloatArray  # their Jacobian, (n_e, d)
    W: FloatArray
    off: FloatArray
    dl: FloatArray  # trust/bound box of dx
    du: FloatArray
    prox_diag: FloatArray
    G: FloatArray | None = None  # J = G B when the layout is lifted: (n_e, r)
    B: FloatArray | None = None  # (r, d)


def linearise(
    lay: QPLayout,
    x: FloatArray,
    p: FloatArray,
    dl: FloatArray,
    du: FloatArray,
    prox_diag: FloatArray,
    *,
    lifted: bool = True,
) -> QPData:
    """The convex model around ``x`` (module docstring); ``J = G B`` from the commands'
    Jacobian ``B`` when the layout is lifted (and ``lifted``), else ``J`` directly."""
    if lifted and lay.lift is not None:
        r, d = lay.r, lay.d
        (Bv,) = lay.cmd_jac(x, p)
        B = Bv.reshape(d, r).T  # CasADi's column-major nonzeros of the (r, d) matrix
        V = np.linalg.pinv(B)  # (d, r); J V = G B B^+ = G on B's row space, so (J V) B = J
        E, JV, W, off = lay.lift(x, p, V.T.reshape(-1))
        G = JV.reshape(r, lay.n_e).T
        return QPData(E, G @ B, W, off, dl, du, prox_diag, G, B)
    E, Jnz, W, off = lay.lin(x, p)
    J = np.zeros((lay.n_e, lay.d))
    J[lay.jac_rows, lay.jac_cols] = Jnz
    return QPData(E, J, W, off, dl, du, prox_diag)


@dataclass(frozen=True)
class ReducedQP:
    """``min 1/2 z'Pz + q'z  s.t.  l <= Az <= u`` over ``z = (dx, t)``, the model's QP with a
    slack ``t`` only for the entries whose outer function can change branch in the box.

    An entry ``z_e = E_e + J_e dx`` whose range over the trust/bound box lies on one side of
    its kink is linear there: a hinge below zero drops out, a hinge above zero or an abs of
    fixed sign enters ``q`` directly. This is the same QP as the full model (same minimiser),
    with ``k`` slacks instead of ``n_e`` (hardly fewer in a crowded step: in the scaling
    benchmark's M = 50, N = 20 situations 1003 of the 1004 entries can cross their kink).
    This is OSQP's form; Clarabel's is :func:`structured_model`.
    """

    P: Any  # scipy.sparse CSC, upper triangle
    q: FloatArray
    A: Any  # scipy.sparse CSC
    lo: FloatArray
    hi: FloatArray
    slack: np.ndarray  # (k,) indices of the entries with a slack
    t0: FloatArray  # (k,) the slacks' values at dx = 0 (a feasible start)


def reduce_qp(lay: QPLayout, data: QPData) -> ReducedQP:
    """The QP of ``data`` with slacks only where a kink lies in the box (:class:`ReducedQP`)."""
    import scipy.sparse as sp

    d = lay.d
    E, J, W, off, code = data.E, data.J, data.W, data.off, lay.code
    # Range of the linear part J_e dx over the box dl <= dx <= du.
    Jdl, Jdu = J * data.dl, J * data.du
    z_hi = E + np.maximum(Jdl, Jdu).sum(axis=1)
    z_lo = E + np.minimum(Jdl, Jdu).sum(axis=1)
    hinge, ab = code == _HINGE, code == _ABS
    up = (hinge & (z_lo >= 0.0)) | (ab & (z_lo >= 0.0))  # z itself
    down = ab & (z_hi <= 0.0)  # -z
    kink = (hinge & (z_lo < 0.0) & (z_hi > 0.0)) | (ab & ~up & ~down) | (code == _HINGE_ABS)
    g = np.zeros(d)
    sign = np.where(up, 1.0, 0.0) - np.where(down, 1.0, 0.0)
    lin = code == _LINEAR
    sign[lin] = 1.0
    g += (W * sign) @ J
    Pd = np.diag(data.prox_diag)
    if lay.square_rows.size:
        Js = J[lay.square_rows]
        ws = W[lay.square_rows]
        Pd = Pd + 2.0 * (Js.T * ws) @ Js
        g += 2.0 * (ws * E[lay.square_rows]) @ Js
    sl = np.flatnonzero(kink)
    k = sl.size
    ks = code[sl]
    Js = J[sl]
    rows_b = (ks == _ABS) | (ks == _HINGE_ABS)  # t + J dx >= -E - off
    rows_c = (ks == _HINGE) | (ks == _HINGE_ABS)  # t >= 0
    A = _constraint_matrix(d, Js, rows_b, rows_c)
    lo_all = np.concatenate(
        [data.dl, E[sl] - off[sl], (-E[sl] - off[sl])[rows_b], np.zeros(int(rows_c.sum()))]
    )
    hi_all = np.full(lo_all.size, np.inf)
    hi_all[:d] = data.du
    n = d + k
    P = sp.csc_matrix(np.triu(Pd))
    P.resize((n, n))
    q = np.concatenate([g, W[sl]])
    e0, o0 = E[sl], off[sl]
    t0 = np.where(ks == _HINGE, np.maximum(e0, 0.0), np.abs(e0))
    t0 = np.where(ks == _HINGE_ABS, np.maximum(np.abs(e0) - o0, 0.0), t0)
    return ReducedQP(P, q, A, lo_all, hi_all, sl, t0)


def _constraint_matrix(d: int, Js: FloatArray, rows_b: np.ndarray, rows_c: np.ndarray) -> Any:
    """``A`` of :func:`reduce_qp` over ``z = (dx, t)`` (CSC), built from its nonzeros.

    Rows: ``dx`` itself (the box), ``t - J dx`` (every slack), ``t + J dx`` (the slacks of
    ``|.|`` and hinge-abs entries), ``t`` (hinges and hinge-abs). The matrix is the one
    ``scipy.sparse.csc_matrix`` makes of the dense blocks (the same pattern: the nonzeros of
    ``J``, and the same values), without forming them.
    """
    import scipy.sparse as sp

    k = Js.shape[0]
    i_j, j_j = np.nonzero(Js)
    v_j = Js[i_j, j_j]
    ib = np.flatnonzero(rows_b)
    ic = np.flatnonzero(rows_c)
    pos_b = np.cumsum(rows_b) - 1  # row of entry i in the t + J dx block
    in_b = rows_b[i_j]
    a0, b0 = d, d + k
    c0 = b0 + ib.size
    ar_d, ar_k = np.arange(d), np.arange(k)
    rows = np.concatenate(
        [
            ar_d,
            a0 + i_j,
            b0 + pos_b[i_j[in_b]],
            a0 + ar_k,
            b0 + np.arange(ib.size),
            c0 + np.arange(ic.size),
        ]
    )
    cols = np.concatenate([ar_d, j_j, j_j[in_b], d + ar_k, d + ib, d + ic])
    vals = np.concatenate([np.ones(d), -v_j, v_j[in_b], np.ones(k + ib.size + ic.size)])
    A = sp.csc_matrix((vals, (rows, cols)), shape=(c0 + ic.size, d + k))
    A.sort_indices()
    return A


def model_value(lay: QPLayout, data: QPData, dx: FloatArray) -> float:
    """Value of the convex model at ``dx`` (slacks at their optimum), without constants."""
    z = data.E + data.J @ dx
    v = 0.5 * float(dx @ (data.prox_diag * dx))
    for _, outer, a, b in lay.kinds:
        w, zz, oo = data.W[a:b], z[a:b], data.off[a:b]
        if outer == "square":
            v += float(w @ (zz * zz))
        else:
            v += outer_value(outer, zz, w, oo)
    return v


def exact_model_value(lay: QPLayout, x: FloatArray, p: FloatArray) -> float:
    """The pieces at ``x`` with their own outer functions (``|.|`` for the changes even with
    ``changes="quadratic"``): equals the true (non-smooth) cost at ``x``."""
    E, _, W, off = lay.lin(x, p)
    v = 0.0
    for _, outer, a, b in lay.kinds:
        kind = "abs" if outer == "square" else outer
        v += outer_value(kind, E[a:b], W[a:b], off[a:b])
    return v


# --- the interior-point, OSQP and cvxpy back ends ----------------------------------------------


def structured_model(lay: QPLayout, data: QPData) -> tuple[Any, np.ndarray, FloatArray, np.ndarray]:
    """The model's QP in the form of :class:`solvers._pwl_qp.Model`.

    As in :func:`reduce_qp`, only the entries whose outer function can change branch inside
    the box keep a slack (the others are linear there and fold into ``c``); entries of zero
    weight drop out; coordinates whose box is a point are fixed there; the slack rows stay
    factored (``G B``) when the linearisation is lifted.

    Returns
    -------
    (model, free, dx, entries)
        ``free`` (d,) the coordinates the model is over, ``dx`` (d,) the fixed ones' values (0
        elsewhere), ``entries`` (k,) the index in ``E`` of each slack entry.
    """
    from ._pwl_qp import Model

    E, J, W, off, code = data.E, data.J, data.W, data.off, lay.code
    free = data.du > data.dl
    dl, du = data.dl[free], data.du[free]
    dx = np.where(free, 0.0, data.dl)
    if not free.all():
        E = E + J[:, ~free] @ data.dl[~free]
    Jf = J if free.all() else J[:, free]
    # Range of z over the box: its value at the centre +- |J| times the half-widths.
    z_mid = E + Jf @ (0.5 * (dl + du))
    z_rad = np.abs(Jf) @ (0.5 * (du - dl))
    z_hi, z_lo = z_mid + z_rad, z_mid - z_rad
    hinge, ab, ha = code == _HINGE, code == _ABS, code == _HINGE_ABS
    up = (hinge | ab) & (z_lo >= 0.0)  # z itself over the whole box
    down = ab & (z_hi <= 0.0)  # -z
    kink = ((hinge & (z_lo < 0.0) & (z_hi > 0.0)) | (ab & ~up & ~down) | ha) & (W > 0.0)
    sign = np.where(up, 1.0, 0.0) - np.where(down, 1.0, 0.0)
    sign[code == _LINEAR] = 1.0
    c = (W * sign) @ Jf
    Q = np.diag(data.prox_diag[free])
    if lay.square_rows.size:
        Js, ws = Jf[lay.square_rows], W[lay.square_rows]
        Q = Q + 2.0 * (Js.T * ws) @ Js
        c = c + 2.0 * (ws * E[lay.square_rows]) @ Js
    sl = np.flatnonzero(kink)
    ks = code[sl]
    o_ha = np.where(ks == _HINGE_ABS, off[sl], 0.0)
    lifted = data.G is not None and data.B is not None
    model = Model(
        Q=Q, c=c, L=None if lifted else Jf[sl],
        G=data.G[sl] if lifted else None,  # type: ignore[index]
        B=data.B[:, free] if lifted else None,  # type: ignore[index]
        w=W[sl], b1=E[sl] - o_ha, b2=-E[sl] - o_ha,
        has2=(ks == _ABS) | (ks == _HINGE_ABS), has3=(ks == _HINGE) | (ks == _HINGE_ABS),
        dl=dl, du=du,
    )  # fmt: skip
    return model, free, dx, sl


def clarabel_step(
    lay: QPLayout, data: QPData, o: QPOptions, time_limit: float | None = None
) -> tuple[FloatArray, str, bool, int]:
    """Solve the model's QP (:func:`structured_model`) with Clarabel (:mod:`solvers._pwl_qp`):
    ``(dx, status, ok, iterations)``."""
    from . import _pwl_qp

    model, free, dx, _ = structured_model(lay, data)
    try:
        res = _pwl_qp.solve(
            model, tol=o.qp_tol, max_iter=o.qp_max_iter, time_limit=time_limit,
            working_set=o.working_set,
        )  # fmt: skip
    except (ValueError, FloatingPointError) as exc:  # bad data: a failed step
        return np.full(lay.d, np.nan), f"Clarabel error: {exc}", False, 0
    dx[free] = res.x
    ok = res.ok and bool(np.isfinite(dx).all())
    how = f"{model.k} slacks"
    if res.rounds > 1 or res.slacks < model.k:
        how += f", working set {res.slacks} in {res.rounds} QPs"
    return dx, f"{res.status} ({how})", ok, res.iterations


# --- OSQP and cvxpy back ends ------------------------------------------------------------------


def _osqp_solve(qp_: ReducedQP, d: int, o: QPOptions, time_limit: float | None) -> Any:
    import osqp

    s = osqp.OSQP()
    tl = _NO_TIME_LIMIT if time_limit is None else float(time_limit)
    s.setup(
        P=qp_.P, q=qp_.q, A=qp_.A, l=qp_.lo, u=qp_.hi, verbose=False, eps_abs=o.eps,
        eps_rel=o.eps, polishing=o.polish, max_iter=o.max_qp_iter,
        adaptive_rho_interval=OSQP_ADAPTIVE_RHO_INTERVAL,
        warm_starting=o.warm_start, time_limit=tl,
    )  # fmt: skip
    if o.warm_start:  # from the zero step with its slacks: a feasible primal point
        s.warm_start(x=np.concatenate([np.zeros(d), qp_.t0]))
    return s.solve(raise_error=False)


def osqp_step(
    lay: QPLayout, data: QPData, o: QPOptions, time_limit: float | None = None
) -> tuple[FloatArray, str, bool, int]:
    """Solve the model's QP (:func:`reduce_qp`) with OSQP: ``(dx, status, ok, iterations)``."""
    import osqp

    try:
        r = _osqp_solve(reduce_qp(lay, data), lay.d, o, time_limit)
    except Exception as exc:  # osqp.OSQPException, ValueError on bad data: a failed step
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
    lay: QPLayout, data: QPData, solver: str = "CLARABEL", **solver_opts: Any
) -> tuple[FloatArray, str, bool, int]:
    """Solve the same QP with cvxpy (default Clarabel): ``(dx, status, ok, iterations)``.

    ``solver_opts`` go to the solver through ``Problem.solve`` (e.g. OSQP's ``eps_abs``).
    """
    with lay.lock:  # the cached problem's parameters and solution: one solve at a time
        return _cvxpy_step(lay, data, solver, solver_opts)


def _cvxpy_step(
    lay: QPLayout, data: QPData, solver: str, solver_opts: dict[str, Any]
) -> tuple[FloatArray, str, bool, int]:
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
        # warm_start=False: cvxpy would otherwise keep the last call's solver object and update
        # it (Clarabel) or start from the last solution (OSQP): a step would then depend on the
        # calls before it (Clarabel's differs from a fresh solve's in the last bits).
        prob.solve(solver=solver, warm_start=False, **solver_opts)
    except Exception as exc:  # cvxpy.SolverError and friends: a failed step, not a crash
        return np.full(lay.d, np.nan), f"{type(exc).__name__}: {exc}", False, 0
    ok = prob.status in ("optimal", "optimal_inaccurate") and dx.value is not None
    val = np.asarray(dx.value, dtype=float) if dx.value is not None else np.full(lay.d, np.nan)
    iters = int(getattr(prob.solver_stats, "num_iters", 0) or 0)
    return val, str(prob.status), bool(ok and np.isfinite(val).all()), iters


# --- the solver ---------------------------------------------------------------------------------


#: ``auvoa tune``'s space for the sequential QP: outer iterations, proximal weight, trust radius.
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "solver.iterations", "type": "int", "low": 1, "high": 8},
    {"name": "solver.prox", "low": 0.1, "high": 100.0, "log": True},
    {"name": "solver.trust", "low": 0.05, "high": 1.0, "log": True},
)
#: How pages and figures show the solver.
DISPLAY: dict[str, str] = {"label": "QP", "color": "C4"}


@register(
    "qp",
    options=QPOptions,
    stochastic=False,
    requires=("compiled", "composite"),
    summary="sequential convex QP (prox-linear model: half-planes, slacks) with Clarabel",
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
        Unused (the solver is deterministic).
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
        graph, p = cc.compiled_of(problem)
        lay = _layout(graph, options.changes)
    except cc.NotCompiled as exc:
        return failed_result(x0, math.inf, f"qp: {exc}", nit=0, nfev=0)
    except ValueError as exc:  # a term whose outer function has no convex base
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
        left = None if t_end is None else max(t_end - time.perf_counter(), 1e-6)
        if options.backend == "clarabel":
            dx, qp_status, ok, qit = clarabel_step(lay, data, options, left)
        elif options.backend == "osqp":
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
