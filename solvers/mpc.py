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
    A box-constrained trust-region SQP (:mod:`solvers._trust_sqp`): exact Hessian of the smooth cost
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
from ._options import MAX_ITERATIONS, MAX_THREADS, check_bool, check_choice, check_int, check_real
from ._sequence_hessian import sequence_hessian
from ._start import local_start
from ._threads import blas_threads
from ._trust_sqp import _EIG_FLOOR, _convexify, _rti, _sqp  # noqa: F401  (tests reach them here)
from .registry import register

_METHODS = ("sqp", "rti", "ipopt", "sqpmethod")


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


#: ``auvoa tune``'s space for MPC: the SQP's iteration cap and tolerance.
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "solver.max_iter", "type": "int", "low": 10, "high": 200, "log": True},
    {"name": "solver.tol", "low": 1e-8, "high": 1e-4, "log": True},
)
#: How pages and figures show the solver.
DISPLAY: dict[str, str] = {"label": "MPC", "color": "C3"}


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


def _lifted_hessian(graph: CompiledForm, smooth: bool) -> _LiftedHessian | None:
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


def _sqp_functions(graph: CompiledForm, smooth: bool) -> _SqpFunctions:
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


# --- CasADi nlpsol (IPOPT, sqpmethod) ----------------------------------------------------------


def _nlp_solver(
    graph: CompiledForm,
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


def _violation(graph: CompiledForm, x: FloatArray, p: FloatArray) -> float:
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
