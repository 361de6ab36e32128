"""Model-predictive control over the SAPF cost with CasADi, registered as ``"mpc"``.

The decision is the problem's own vector; with the ``"sequence"`` parameterisation
(``DecisionConfig(kind="sequence")``) it is ``N`` commanded (heading, speed) pairs, one per
prediction step, rolled through the Eq. (1) vehicle (:func:`toolkit.vehicle.rollout`, CasADi
backend): a single-shooting MPC. Other parameterisations (potential-field gains, a held
command) are solved the same way, as a small NLP.

**Same cost, built once.** The objective is the problem's compiled cost
(:meth:`toolkit.cost.AvoidanceProblem.compile`, capability ``"compiled"``): the cost's own
terms on a context whose per-step numbers (AUV state, predicted zone centres and radii, masks,
target, field of view, potential-field vectors) and weights are CasADi *parameters*. The NLP
and its derivative functions are built once per problem structure (parameterisation, ``M``,
``N``, term choices, options) and cached on the compiled cost; each planner step only passes new parameter
values and bounds. The planner supplies the warm start: for a sequence it is the previous
solution shifted by one command (``ScdSapfConfig.warm_start``).

**Risk zones** (``risk``): ``"penalty"`` keeps the cost's risk term (the exact Eq. 20 cost);
``"constraint"`` removes it from the objective and imposes ``R_ij - l_ij <= 0`` on every
(masked) obstacle-step instead, which can be infeasible (then reported as a failure).

**Methods** (``method``):

``"sqp"`` (default, the fast option)
    A box-constrained trust-region SQP in this module: exact Hessian of the smooth cost
    (through the rollout's stages for a sequence, through the two held commands for the
    potential-field gains: :class:`_LiftedHessian`, O(M N) instead of O(M^2 N) at M
    obstacles; else ``casadi.hessian`` of the cost), eigenvalue-reflected to be positive
    definite, the QP over the bounds and a scaled trust-region box solved by a dense primal
    active-set method (:mod:`solvers._boxqp`). Penalty mode only.
``"rti"``
    One iteration of ``"sqp"`` per call: the real-time iteration scheme (one Newton-type step
    per sampling time from the shifted previous solution).
``"ipopt"``
    IPOPT (interior point, exact Hessian; ``bound_relax_factor = 0`` because the vehicle
    clips the commanded speed exactly at the speed bound, where a relaxed bound would sit on a
    zero gradient). Both risk modes.
``"sqpmethod"``
    CasADi's ``sqpmethod`` with the ``qrqp`` QP solver (``convexify_strategy="regularize"``;
    the eigenvalue strategies stop without a status in CasADi 3.8.2 on these problems, which
    is reported as a failure). Both risk modes.

The methods descend the cost's smooth variant when ``smooth`` (default; the non-smooth
``|.|`` and hinge have no Hessian); the result reports the **true** cost: ``x0`` and the
solution are evaluated in one ``problem.evaluate`` call and the better one is returned
(penalty mode; in constraint mode the constrained solution is returned).

Budget semantics: ``max_iters`` caps the NLP iterations; ``max_evals`` counts the rows of
``problem.evaluate`` (one or two per solve; the NLP's own graph evaluations are reported in
``extra["nlp_evals"]``, not in ``nfev``, because they are not ``evaluate`` calls: the MPC has
no evaluation budget in the SA's sense); ``max_time_s`` is checked between iterations
(``"sqp"``), passed as IPOPT's ``max_wall_time``, and not enforceable inside ``sqpmethod``.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.linalg import lapack

from toolkit.cost import CompiledCost
from toolkit.ops import all_true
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
from ._boxqp import solve_box_qp, solve_box_qp_pdas
from ._interior import interior_bounds
from ._objective import ObjectiveError, as_plus_inf, evaluate_rows, failed_result
from ._options import MAX_ITERATIONS, MAX_THREADS, check_bool, check_choice, check_int, check_real
from ._sequence_hessian import sequence_hessian
from ._start import local_start
from ._threads import blas_threads
from .registry import register

_METHODS = ("sqp", "rti", "ipopt", "sqpmethod")
#: Trust region of the own SQP: acceptance ratio, initial / largest / smallest radius (as a
#: fraction of each bound's width).
_ETA = 1e-4
_TR_INIT = 0.1
_TR_MAX = 1.0
_TR_MIN = 1e-9
#: Growth of the radius after a boundary step whose decrease the model predicted to within
#: 10 % (2x for agreement between 75 and 90 %).
_TR_GROW_GOOD = 4.0
#: Step halvings tried by one real-time iteration.
_RTI_BACKTRACKS = 20
#: Step halvings (values only) tried after a rejected SQP step, before a new QP.
_SQP_BACKTRACKS = 3
#: ``ndarray.max`` likewise.
_max = np.maximum.reduce
#: Eigenvalue floor of the convexified Hessian, relative to its largest |eigenvalue|.
_EIG_FLOOR = 1e-8


@dataclass(frozen=True, kw_only=True)
class MPCOptions:
    """Options of the ``"mpc"`` solver.

    Attributes
    ----------
    method : {"sqp", "rti", "ipopt", "sqpmethod"}
        NLP method (module docstring). Default ``"sqp"``.
    risk : {"penalty", "constraint"}
        Risk zones in the objective (the cost's risk term) or as hard constraints.
        ``"constraint"`` needs ``"ipopt"`` or ``"sqpmethod"``. Default ``"penalty"``.
    smooth : bool
        Optimise the cost's smooth variant (``CostConfig.smooth``). Default True.
    max_iter : int
        NLP iterations when the budget sets no ``max_iters`` (>= 1). Default 100.
    tol : float
        Convergence tolerance: projected-gradient infinity norm (``"sqp"``), IPOPT ``tol``,
        ``sqpmethod`` ``tol_du``/``tol_pr``. Default 1e-6 (the benchmark asks for the cost to 1e-3).
    blas_threads : int
        BLAS threads during the solve (``solvers._threads``; 0: leave alone). Default 1.
    hessian : {"exact", "bfgs"}
        Model Hessian of the own SQP (``"sqp"``) after the first iteration: the exact
        Hessian at every accepted point (default), or damped BFGS updates of the exact
        Hessian of the warm start (:func:`_sqp`; cheaper iterations, ~2-3x more of them).
        Ignored by the other methods.
    ftol : float
        Relative-decrease stop of the own SQP (>= 0; 0 disables it): a full step that lowers
        the cost by at most ``ftol * max(|f|, 1)`` ends the solve (:func:`_sqp`). Default 1e-6,
        SciPy SLSQP's default ``ftol``.
    """

    method: Literal["sqp", "rti", "ipopt", "sqpmethod"] = "sqp"
    risk: Literal["penalty", "constraint"] = "penalty"
    smooth: bool = True
    max_iter: int = 100
    tol: float = 1e-6
    blas_threads: int = 1
    hessian: Literal["exact", "bfgs"] = "exact"
    ftol: float = 1e-6

    def __post_init__(self) -> None:
        check_choice(self, "method", _METHODS)
        check_choice(self, "risk", ("penalty", "constraint"))
        check_bool(self, "smooth")
        check_int(self, "max_iter", low=1, high=MAX_ITERATIONS)
        check_real(self, "tol", low=0.0, low_open=True)
        check_int(self, "blas_threads", low=0, high=MAX_THREADS)
        check_choice(self, "hessian", ("exact", "bfgs"))
        check_real(self, "ftol", low=0.0)
        if self.risk == "constraint" and self.method in ("sqp", "rti"):
            raise ValueError(
                f"MPCOptions.risk: 'constraint' needs method 'ipopt' or 'sqpmethod', "
                f"got method={self.method!r}"
            )


@register(
    "mpc",
    options=MPCOptions,
    stochastic=False,
    requires=("compiled",),
    summary="CasADi MPC over the same cost: own SQP / real-time iteration, IPOPT, sqpmethod",
)
def solve_mpc(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    options: MPCOptions,
) -> OptimizeResult:
    """Solve the avoidance problem as an NLP with CasADi (module docstring).

    Parameters
    ----------
    problem : toolkit.cost.AvoidanceProblem
        The problem of one planner step (``context``/``cost``/``decision`` are read).
    x0 : ndarray, shape (d,)
        Warm start (clipped into the bounds).
    lower, upper : ndarray, shape (d,)
        Validated bounds.
    budget : Budget
        ``max_iters`` (NLP iterations), ``max_evals`` (rows of ``evaluate``), ``max_time_s``.
    rng : numpy.random.Generator
        Unused (deterministic).
    options : MPCOptions

    Returns
    -------
    OptimizeResult
        ``nit`` = NLP iterations. ``extra``: ``nlp_status``, ``nlp_evals``, ``fun_smooth``,
        ``method``, ``risk``, ``build_s`` (time spent building on a cache miss) and, in
        constraint mode, ``max_violation`` (m).
    """
    del rng
    t_start = time.perf_counter()
    try:
        graph, p = cc.compiled_of(problem)
    except cc.NotCompiled as exc:
        return failed_result(x0, math.inf, f"mpc: {exc}", nit=0, nfev=0)
    except Exception as exc:  # a cost the graph cannot be built for is a failure, not a crash
        msg = f"mpc: building the compiled cost failed: {type(exc).__name__}: {exc}"
        return failed_result(x0, math.inf, msg, nit=0, nfev=0)
    smooth = options.smooth and not graph.smooth
    cap = budget.max_evals
    # The start: x0 or its Eq. (19) escape (solvers._start), if two final rows still fit.
    chosen = local_start(problem, x0, max_rows=None if cap is None else cap - 2)
    x0, n0 = chosen.x, chosen.rows
    # Iterates stay a hair inside the bounds (solvers._interior: the speed clip's kink); x0
    # itself is still evaluated as given, so the result is never worse than the warm start.
    lo_in, hi_in = interior_bounds(lower, upper)
    x_start = np.minimum(np.maximum(x0, lo_in), hi_in)
    max_iter = options.max_iter if budget.max_iters is None else budget.max_iters
    t_end = None if budget.max_time_s is None else t_start + budget.max_time_s
    extra: dict[str, Any] = {"method": options.method, "risk": options.risk, "start": chosen.name}
    t_build = time.perf_counter()
    with blas_threads(options.blas_threads):
        if options.method in ("sqp", "rti"):
            fns = _sqp_functions(graph, smooth)
            extra["build_s"] = time.perf_counter() - t_build
            if options.method == "rti":
                x, fs, nit, status, msg, n_evals = _rti(fns, p, x_start, lo_in, hi_in)
            else:
                x, fs, nit, status, msg, n_evals = _sqp(
                    fns,
                    p,
                    x_start,
                    lo_in,
                    hi_in,
                    max_iter,
                    options.tol,
                    t_end,
                    options.hessian,
                    options.ftol,
                )
            max_viol = None
        else:
            solver, n_g, lock = _nlp_solver(graph, smooth, options, max_iter, budget.max_time_s)
            extra["build_s"] = time.perf_counter() - t_build
            with lock:  # one solve at a time per nlpsol instance (_nlp_solver)
                x, fs, nit, status, msg, n_evals = _run_nlp(solver, n_g, p, x_start, lo_in, hi_in)
            max_viol = None
            if options.risk == "constraint" and x is not None:
                viol = _violation(graph, x, p)
                max_viol = viol
                extra["max_violation"] = viol
    extra.update(nlp_status=msg, nlp_evals=n_evals, fun_smooth=fs)
    if x is None:  # NaN or a solver error: nothing usable
        return failed_result(x0, math.inf, f"mpc ({options.method}): {msg}", nit=nit, nfev=n0,
                             extra=extra)  # fmt: skip
    x = np.minimum(np.maximum(x, lower), upper)
    # The true (non-smooth) cost, at x0 too in penalty mode: return the better point.
    rows = (
        np.vstack([x, x0])
        if options.risk == "penalty" and (cap is None or cap - n0 >= 2)
        else x[None]
    )
    try:
        f = as_plus_inf(evaluate_rows(problem.evaluate, rows, rows.shape[0]))
    except ObjectiveError as exc:
        return failed_result(x, math.inf, str(exc), nit=nit, nfev=n0 + rows.shape[0], extra=extra)
    k = int(np.argmin(f))
    extra["x0_better"] = k == 1
    x_best, f_best = rows[k].copy(), float(f[k])
    if not math.isfinite(f_best):
        return failed_result(
            x0, math.inf, f"mpc ({options.method}): the true cost is not finite ({msg})",
            nit=nit, nfev=n0 + rows.shape[0], extra=extra,
        )  # fmt: skip
    if status == STATUS_FAILED:
        return failed_result(
            x_best, f_best, f"mpc ({options.method}): {msg}", nit=nit, nfev=n0 + rows.shape[0],
            extra=extra,
        )  # fmt: skip
    if max_viol is not None and max_viol > 1e-6:
        return failed_result(
            x_best, f_best,
            f"mpc ({options.method}): risk constraints violated by {max_viol:.3g} m ({msg})",
            nit=nit, nfev=n0 + rows.shape[0], extra=extra,
        )  # fmt: skip
    return OptimizeResult(
        x=x_best,
        fun=f_best,
        success=True,
        status=status,
        message=f"mpc ({options.method}): {msg}",
        nit=nit,
        nfev=n0 + rows.shape[0],
        extra=extra,
    )


# --- own SQP (box constraints) -----------------------------------------------------------------


@dataclass(frozen=True)
class _SqpFunctions:
    hess: Any  # (x, p) -> (J, grad (d,), H (d, d) symmetric): exact Hessian
    fg: cc.FastFunction  # (x, p) -> [J, grad (d,)]
    f: cc.FastFunction  # (x, p) -> [J]
    dim: int
    #: "direct" (casadi.hessian of J), "sequence" (solvers._sequence_hessian) or "lifted"
    #: (through the held commands, _LiftedHessian)
    hessian_form: str


class _DirectHessian:
    """``casadi.hessian`` of the whole cost, called like
    :class:`solvers._sequence_hessian.SequenceHessian`: ``(x, p) -> (J, grad, H (d, d))``."""

    def __init__(self, fn: cc.FastFunction, dim: int) -> None:
        self.fn = fn
        self.dim = dim
        self.n_instructions = int(fn.function.n_instructions())

    def __call__(self, x: FloatArray, p: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        fv, g, hv = self.fn(x, p)
        h = hv.reshape(self.dim, self.dim, order="F")
        return float(fv[0]), g, 0.5 * (h + h.T)


class _LiftedHessian:
    """The exact Hessian of a cost of *held commands*, through the commands.

    For the potential-field decision ``x = (k_1..k_M, V_c)`` every term reads ``x`` only
    through the two held commands ``c(x) = (psi_c, V_c)`` (the trajectory is their rollout,
    :mod:`toolkit.cost.parameterisation`), so ``J(x) = Phi(c(x))`` with ``Phi`` the same cost
    over the commands, and (chain rule)::

        grad J = B^T grad Phi,    H = B^T (hess Phi) B + sum_i (dPhi/dc_i) hess c_i,

    ``B = dc/dx`` (2 x d). ``casadi.hessian`` of the whole ``J`` differentiates the rollout and
    every obstacle-step term once per decision variable, O(M^2 N) work at M obstacles; here
    CasADi evaluates ``Phi`` with its 2 x 2 Hessian (O(M N)) and the command map's own
    curvature (O(M^2) with no factor N), and numpy forms ``H``. The same matrix to rounding
    (``tests/solvers/test_mpc_internals.py``). The lifting the ``qp`` solver uses for its
    Jacobian (:func:`solvers.qp.linearise`).
    """

    def __init__(self, cmd: cc.FastFunction, phi: cc.FastFunction, curv: cc.FastFunction,
                 dim: int, r: int) -> None:  # fmt: skip
        self.cmd, self.phi, self.curv = cmd, phi, curv
        self.dim, self.r = dim, r
        self.n_instructions = sum(int(f.function.n_instructions()) for f in (cmd, phi, curv))

    def __call__(self, x: FloatArray, p: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        d, r = self.dim, self.r
        c, b_nz = self.cmd(x, p)
        B = b_nz.reshape(d, r).T  # CasADi's column-major nonzeros of the (r, d) matrix
        fv, gu, hu = self.phi(c, p)
        (hc,) = self.curv(x, p, gu)
        h = B.T @ (hu.reshape(r, r, order="F") @ B) + hc.reshape(d, d, order="F")
        return float(fv[0]), B.T @ gu, 0.5 * (h + h.T)


def _lifted_hessian(graph: CompiledCost, smooth: bool) -> _LiftedHessian | None:
    """:class:`_LiftedHessian` of ``graph`` when its decision holds two commands and has more
    variables than that (the potential-field gains), else ``None``."""
    import casadi as ca

    from toolkit.cost.parameterisation import PARAMETERISATIONS

    traj = graph.traj
    if len(traj.psi_c) != 1 or len(traj.v_c) != 1 or graph.dim <= 2:
        return None
    cmds = ca.vertcat(traj.psi_c[0], traj.v_c[0])
    u = ca.SX.sym("u", 2)
    # The same cost over free held commands: the "direct" decision's trajectory of u.
    phi = graph.expr(
        smooth=smooth, traj=PARAMETERISATIONS["direct"].predict(graph.bk, u.T, graph.ctx)
    )
    g = ca.SX.sym("g", 2)
    cmd = ca.Function("mpc_cmd", [graph.x, graph.p], [cmds, ca.densify(ca.jacobian(cmds, graph.x))])
    phi_fn = ca.Function(
        "mpc_phi", [u, graph.p],
        [phi, ca.densify(ca.gradient(phi, u)), ca.densify(ca.hessian(phi, u)[0])],
    )  # fmt: skip
    curv = ca.Function(
        "mpc_cmd_curv", [graph.x, graph.p, g], [ca.densify(ca.hessian(ca.dot(g, cmds), graph.x)[0])]
    )
    return _LiftedHessian(
        cc.FastFunction(cmd), cc.FastFunction(phi_fn), cc.FastFunction(curv), graph.dim, 2
    )


def _sqp_functions(graph: CompiledCost, smooth: bool) -> _SqpFunctions:
    """Value, value-gradient and exact-Hessian functions of the (smooth) cost, built once.

    The Hessian of a sequence decision is assembled from the rollout's stage structure
    (:mod:`solvers._sequence_hessian`, ~7x fewer SX instructions at N = 20); for the other
    parameterisations (a handful of variables) it is ``casadi.hessian`` of ``J``.
    """
    import casadi as ca

    def build() -> _SqpFunctions:
        J = graph.expr(smooth=smooth)
        grad = ca.densify(ca.gradient(J, graph.x))
        fg = ca.Function("mpc_fg", [graph.x, graph.p], [J, grad])
        f = ca.Function("mpc_f", [graph.x, graph.p], [J])
        hess: Any
        lifted = None if graph.kind == "sequence" else _lifted_hessian(graph, smooth)
        if graph.kind == "sequence":
            hess, form = sequence_hessian(graph, smooth), "sequence"
        elif lifted is not None:
            hess, form = lifted, "lifted"
        else:
            H = ca.densify(ca.hessian(J, graph.x)[0])
            fgh = ca.Function("mpc_fgh", [graph.x, graph.p], [J, grad, H])
            hess, form = _DirectHessian(cc.FastFunction(fgh), graph.dim), "direct"
        return _SqpFunctions(hess, cc.FastFunction(fg), cc.FastFunction(f), graph.dim, form)

    fns: _SqpFunctions = graph.function(("mpc-sqp", smooth), build)
    return fns


def _convexify(H: FloatArray) -> FloatArray:
    """A positive definite model Hessian from the exact one (symmetric ``(d, d)``).

    ``V max(|Lambda|, floor) V^T``: negative eigenvalues reflected, tiny ones raised to
    ``_EIG_FLOOR`` of the largest magnitude (a Newton step that still descends along negative
    curvature). Done cheaply: ``H`` itself when its Cholesky factorisation succeeds with every
    pivot above the floor (then no eigenvalue needs changing); otherwise only the eigenpairs
    below the floor are computed (LAPACK ``dsyevr`` over a value range, ~3x faster than a full
    eigendecomposition here) and ``H + sum_i (max(|l_i|, floor) - l_i) v_i v_i^T`` is formed.
    """
    scale = max(1.0, float(np.abs(H).max(initial=0.0)))
    floor = _EIG_FLOOR * scale
    c, info = lapack.dpotrf(H, lower=0, clean=0)
    if info == 0 and float(np.min(np.diag(c))) ** 2 > floor:
        return H
    w, V, m, _, info = lapack.dsyevr(H, compute_v=1, range="V", vl=-np.inf, vu=floor)
    if info != 0:  # LAPACK did not converge: the full decomposition
        w_all, V_all = np.linalg.eigh(H)
        w_all = np.maximum(np.abs(w_all), _EIG_FLOOR * max(1.0, float(np.abs(w_all).max())))
        return (V_all * w_all) @ V_all.T
    w, V = w[:m], V[:, :m]
    lift = np.maximum(np.abs(w), floor) - w
    return H + (V * lift) @ V.T if m else H


def _bfgs_update(B: FloatArray, s: FloatArray, y: FloatArray) -> FloatArray:
    """Damped BFGS update of ``B`` (Powell; Nocedal & Wright, Procedure 18.2): stays PD."""
    bs = B @ s
    sbs = float(s @ bs)
    if not sbs > 0.0:
        return B
    sy = float(s @ y)
    if sy < 0.2 * sbs:
        theta = 0.8 * sbs / (sbs - sy)
        y = theta * y + (1.0 - theta) * bs
        sy = float(s @ y)
    if not sy > 0.0:
        return B
    return B - np.outer(bs, bs) / sbs + np.outer(y, y) / sy


def _predicted(g: FloatArray, B: FloatArray, step: FloatArray) -> float:
    """The QP model's decrease ``-(g.step + step.B.step / 2)`` (Python floats: no numpy
    scalar arithmetic; the same IEEE operations in the same order)."""
    return -(float(g @ step) + 0.5 * float(step @ (B @ step)))


def _sqp(
    fns: _SqpFunctions,
    p: FloatArray,
    x0: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    max_iter: int,
    tol: float,
    t_end: float | None,
    hessian: str = "exact",
    ftol: float = 0.0,
) -> tuple[FloatArray | None, float, int, int, str, int]:
    """Box-constrained trust-region SQP; returns ``(x, f, nit, status, message, evals)``.

    Values and gradients come from one CasADi call (``fg``) at every trial point. The model
    Hessian at the warm start is the exact Hessian, convexified (:func:`_convexify`); after an
    accepted step it is the exact Hessian at the new point (``hessian="exact"``, evaluated
    only once the point is known not to be converged) or the damped BFGS update of the
    current model (``"bfgs"``). Each iteration solves the QP over the bounds intersected with
    a scaled trust-region box ``|d_i| <= delta * width_i`` (:func:`solvers._boxqp.solve_box_qp`,
    warm-started from the last rejected step). A step is accepted when the actual decrease is
    at least ``_ETA`` of the predicted one; a rejected step is first halved up to
    ``_SQP_BACKTRACKS`` times along its direction (values only, each against the model's
    decrease at that length), the first acceptable fraction taken and the radius set to its
    length (as after a line search: Nocedal & Yuan's combination of the two). Otherwise the
    radius shrinks on poor agreement and grows at the boundary on good agreement, 2x, or
    ``_TR_GROW_GOOD`` when the model predicted the decrease to within 10 % (Nocedal & Wright,
    Algorithm 4.1, with the infinity norm so that the subproblem stays a box QP). Converged
    when the projected gradient's infinity norm is at most ``tol``, or when a full (not
    trust-region-cut) QP step decreased the cost by at most ``ftol * max(|f_k|, |f_k+1|, 1)``
    (SciPy's ``ftol`` test; with the exact Hessian's fast local convergence the remaining gap
    is then far below ``ftol``).
    ``evals`` counts CasADi evaluations (``fg`` and Hessian calls).
    """
    width = np.where(hi > lo, hi - lo, 1.0)
    neg_width = -width  # (-w) * delta == -(delta * w) exactly: the box's lower side
    delta = _TR_INIT
    x = x0.copy()
    lo_x, hi_x = lo - x, hi - x  # the bounds of a step from x (x changes only on acceptance)
    fv, g = fns.fg(x, p)
    f = float(fv[0])
    n_evals = 1
    it = 0
    B: FloatArray | None = None
    convex = True  # B known positive definite
    fresh = True  # f, g belong to x and are not yet checked
    step: FloatArray | None = None
    while True:
        if fresh:
            if not (math.isfinite(f) and all_true(np.isfinite(g))):
                return (None, f, it, STATUS_FAILED,
                        f"non-finite cost or derivative at iteration {it}", n_evals)  # fmt: skip
            pg = np.minimum(np.maximum(x - g, lo), hi) - x
            if float(_max(np.abs(pg), initial=0.0)) <= tol:
                return x, f, it, STATUS_OK, f"converged in {it} iterations", n_evals
            if B is None:
                B = fns.hess(x, p)[2]
                n_evals += 1
                if not all_true(np.isfinite(B).ravel()):
                    return (None, f, it, STATUS_FAILED,
                            f"non-finite Hessian at iteration {it}", n_evals)  # fmt: skip
                convex = False  # convexified on demand (below); BFGS starts from it
                if hessian == "bfgs":
                    B, convex = _convexify(B), True
            fresh = False
        if it >= max_iter:
            break
        assert B is not None  # set on the first pass, and after every reset
        dl = np.maximum(lo_x, neg_width * delta)
        du = np.minimum(hi_x, width * delta)
        if not convex:
            # The exact Hessian as it is, if the QP's free block is positive definite at the
            # active set the primal-dual method settles on (then the step is a local QP
            # minimiser that descends): negative curvature among the variables held at their
            # bounds needs no convexification. Otherwise convexify (_convexify) and re-solve.
            trial, ok, _ = solve_box_qp_pdas(g, B, dl, du, start=step)
            pred = _predicted(g, B, trial) if ok else 0.0
            if pred > 0.0:
                step = trial
            else:
                B, convex = _convexify(B), True
                step, _, _ = solve_box_qp(g, B, dl, du, start=step)
                pred = _predicted(g, B, step)
        else:
            step, _, _ = solve_box_qp(g, B, dl, du, start=step)
            pred = _predicted(g, B, step)
        if not pred > 0.0:
            return x, f, it, STATUS_OK, f"no predicted decrease at iteration {it}", n_evals
        xn = np.minimum(np.maximum(x + step, lo), hi)
        it += 1
        # The value first (a value-only call is ~50x cheaper than value and gradient at
        # N = 20); the gradient only at an accepted point.
        fn = float(fns.f(xn, p)[0][0])
        n_evals += 1
        rho = (f - fn) / pred if math.isfinite(fn) else -math.inf
        backtracked = False
        s_norm = float(_max(np.abs(step) / width))
        inside = s_norm < 0.99 * delta  # the QP step was not cut by the trust region
        if not rho > _ETA:
            # Rejected: halve the step along the same QP direction, on values only, before
            # paying for another Hessian and QP (cold starts: 37 -> 21 iterations).
            gs, sbs = float(g @ step), float(step @ (B @ step))
            a = 1.0
            for _ in range(_SQP_BACKTRACKS):
                a *= 0.5
                xa = np.minimum(np.maximum(x + a * step, lo), hi)
                fa = float(fns.f(xa, p)[0][0])
                n_evals += 1
                pa = -(a * gs + 0.5 * a * a * sbs)
                if pa > 0.0 and math.isfinite(fa) and (f - fa) / pa > _ETA:
                    xn, fn, step = xa, fa, a * step
                    rho, s_norm, inside = (f - fa) / pa, a * s_norm, False
                    backtracked = True
                    break
        if rho > _ETA:
            gn = fns.fg(xn, p)[1]
            n_evals += 1
        if backtracked:
            # The radius is the accepted step's length, as after a line search (Nocedal &
            # Yuan 1998): the model held that far. A quarter of it (the rule for a poor
            # full step) shrank the radius 8-16x per backtrack, and regrowing it at 2x per
            # iteration was most of a cold solve. With the 4x growth: the benchmark's cold
            # step 36 -> 20 iterations, 105 sequence problems 1070 -> 960, no cost higher.
            delta = s_norm
        elif rho < 0.25:
            delta = 0.25 * s_norm
        elif rho > 0.75 and not inside:
            delta = min((_TR_GROW_GOOD if rho > 0.9 else 2.0) * delta, _TR_MAX)
        if rho > _ETA:
            small = inside and f - fn <= ftol * max(abs(f), abs(fn), 1.0)
            if hessian == "exact":
                B = None
            elif all_true(np.isfinite(gn)):
                B = _bfgs_update(B, xn - x, gn - g)
            x, f, g = xn, fn, gn
            lo_x, hi_x = lo - x, hi - x
            fresh = True
            step = None
            if small and all_true(np.isfinite(g)):
                return x, f, it, STATUS_OK, (
                    f"converged in {it} iterations (full step decreased the cost by <= ftol)"
                ), n_evals  # fmt: skip
        elif delta < _TR_MIN:
            return x, f, it, STATUS_OK, (
                f"trust region collapsed at iteration {it} (kink or tolerance too tight)"
            ), n_evals  # fmt: skip
        if t_end is not None and time.perf_counter() > t_end:
            return x, f, it, STATUS_BUDGET, f"max_time_s reached after {it} iterations", n_evals
    return x, f, it, STATUS_BUDGET, f"iteration limit ({max_iter}) reached", n_evals


def _rti(
    fns: _SqpFunctions, p: FloatArray, x0: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray | None, float, int, int, str, int]:
    """One real-time iteration: one Hessian, one QP over the bounds, Armijo backtracking."""
    fv, g = fns.fg(x0, p)
    f = float(fv[0])
    if not (math.isfinite(f) and np.isfinite(g).all()):
        return None, f, 1, STATUS_FAILED, "non-finite cost or derivative at the warm start", 1
    H = fns.hess(x0, p)[2]
    if not np.isfinite(H).all():
        return None, f, 1, STATUS_FAILED, "non-finite Hessian at the warm start", 2
    B = _convexify(H)
    step, _, _ = solve_box_qp(g, B, lo - x0, hi - x0)
    slope = float(g @ step)
    n_evals = 2
    a = 1.0
    for _ in range(_RTI_BACKTRACKS):
        if not slope < 0.0:
            break
        xn = np.minimum(np.maximum(x0 + a * step, lo), hi)
        fn = float(fns.f(xn, p)[0][0])
        n_evals += 1
        if fn <= f + 1e-4 * a * slope:
            return xn, fn, 1, STATUS_OK, f"real-time iteration: one SQP step (a={a:g})", n_evals
        a *= 0.5
    return x0.copy(), f, 1, STATUS_OK, "real-time iteration: no decrease along the step", n_evals


# --- CasADi nlpsol (IPOPT, sqpmethod) ----------------------------------------------------------


def _nlp_solver(
    graph: CompiledCost,
    smooth: bool,
    o: MPCOptions,
    max_iter: int,
    max_time_s: float | None,
) -> tuple[Any, int, threading.Lock]:
    """The cached ``nlpsol`` of these options, its constraint count and its lock.

    A CasADi ``nlpsol`` keeps the statistics of its last call on the instance (read by
    :func:`_run_nlp` after the call), and IPOPT's linear solver (MUMPS) is not re-entrant, so
    solves of one instance from several threads take its lock, one after the other.
    """
    import casadi as ca

    key = ("mpc-nlp", o.method, o.risk, smooth, max_iter, o.tol, max_time_s)

    def build() -> tuple[Any, int, threading.Lock]:
        drop = ("risk",) if o.risk == "constraint" else ()
        J = graph.expr(smooth=smooth, drop=drop)
        nlp: dict[str, Any] = {"x": graph.x, "p": graph.p, "f": J}
        n_g = 0
        if o.risk == "constraint" and graph.ctx.m > 0:
            margin = graph.margin(smooth=smooth)
            if graph.ctx.mask is not None:
                margin = margin * graph.ctx.mask
            nlp["g"] = ca.vec(margin)
            n_g = int(nlp["g"].shape[0])
        base: dict[str, Any] = {"print_time": False, "error_on_fail": False}
        if o.method == "ipopt":
            opts = {
                **base,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": o.tol,
                "ipopt.max_iter": max_iter,
                "ipopt.bound_relax_factor": 0.0,
            }
            if max_time_s is not None:
                opts["ipopt.max_wall_time"] = float(max_time_s)
            return ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts), n_g, threading.Lock()
        opts = {
            **base,
            "qpsol": "qrqp",
            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "hessian_approximation": "exact",
            "convexify_strategy": "regularize",
            "max_iter": max_iter,
            "tol_du": o.tol,
            "tol_pr": o.tol,
        }
        return ca.nlpsol("mpc_sqpmethod", "sqpmethod", nlp, opts), n_g, threading.Lock()

    solver: tuple[Any, int, threading.Lock] = graph.function(key, build)
    return solver


#: IPOPT / sqpmethod return statuses that mean "stopped by a limit" rather than "failed".
_LIMIT_STATUSES = {"Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded",
                   "Maximum_CpuTime_Exceeded"}  # fmt: skip
_OK_STATUSES = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


def _run_nlp(
    solver: Any, n_g: int, p: FloatArray, x0: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray | None, float, int, int, str, int]:
    args: dict[str, Any] = {"x0": x0, "p": p, "lbx": lo, "ubx": hi}
    if n_g:
        args["lbg"] = -np.inf
        args["ubg"] = 0.0
    try:
        r = solver(**args)
    except Exception as exc:  # CasADi raises RuntimeError on evaluation errors
        return None, math.nan, 0, STATUS_FAILED, f"{type(exc).__name__}: {exc}", 0
    try:
        st = solver.stats()
        rs = str(st.get("return_status", "unknown"))
        nit = int(st.get("iter_count", 0))
        n_evals = int(st.get("n_call_nlp_f", 0)) + int(st.get("n_call_nlp_grad_f", 0))
    except Exception:  # CasADi 3.8.2 sqpmethod can stop without a status (module docstring)
        rs, nit, n_evals = "stopped without a return status", 0, 0
    x = np.asarray(r["x"], dtype=float).reshape(-1)
    f = float(r["f"])
    if not (np.isfinite(x).all() and math.isfinite(f)):
        return None, f, nit, STATUS_FAILED, f"{rs}: non-finite solution", n_evals
    if rs in _OK_STATUSES:
        status = STATUS_OK
    elif rs in _LIMIT_STATUSES:
        status = STATUS_BUDGET
    else:
        status = STATUS_FAILED
    return x, f, nit, status, rs, n_evals


def _violation(graph: CompiledCost, x: FloatArray, p: FloatArray) -> float:
    """Largest ``mask * (R_ij - l_ij)`` at ``x`` (m; <= 0 when every constraint holds)."""
    import casadi as ca

    def build() -> cc.FastFunction:
        margin = graph.margin()
        if graph.ctx.mask is not None:
            margin = margin * graph.ctx.mask
        return cc.FastFunction(ca.Function("mpc_margin", [graph.x, graph.p], [ca.vec(margin)]))

    if graph.ctx.m == 0:
        return 0.0
    fn = graph.function("mpc-margin", build)
    return float(np.max(fn(x, p)[0], initial=-math.inf))
