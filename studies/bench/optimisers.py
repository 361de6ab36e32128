"""Micro-benchmarks of the CasADi/OSQP optimisers (``docs/optimisers.md``).

* ``mpc-fast-vs-opti``: the ``mpc`` solver's fast option (own SQP, ``method="sqp"``) against
  plain ``casadi.Opti`` + IPOPT on the same problems: ``N = 20`` commanded (heading, speed)
  pairs, ``M = 3`` obstacles (``family:multi/seed=0/index=0``), a closed-loop sequence of
  planner steps each warm-started from the shifted previous plan
  (:func:`solvers.testing.receding_horizon`). The Opti problem is built once with parameters
  from the same term code on MX symbols, IPOPT with the options ``mpc`` uses (``tol = 1e-8``,
  ``bound_relax_factor = 0``, 50 iterations). Target speedup 5; requirements: the true cost
  ours reaches at most 1e-3 (relative) above the peer's (one-sided: a peer stopped by its
  50-iteration cap can end above ours, counted in ``peer_iteration_cap_hits``; the two-sided
  ``rel_cost_diff_*`` are reported beside it), median <= 2 ms, p95 <= 3x the median. The
  first step is cold (``problem.start()``, no previous plan): it dominates the p95; the
  others are warm-started from the shifted previous plan.
* ``qp-osqp-vs-cvxpy``: one QP of the ``qp`` solver (the convex model at the warm start of
  the same problems) through OSQP directly (:func:`solvers.qp.osqp_step`: the reduced QP
  built, set up and solved) against the same QP stated in cvxpy (parameters assigned, DPP,
  solved with OSQP with the same settings: tolerance, iteration cap, polishing, adaptive rho).
  Both set each QP up afresh, as the solver does (each of its QPs is a new linearisation).
  Target speedup 1 (the direct path must not lose to the modelling layer over the same
  solver); requirement: OSQP median <= 0.3 ms. Beside it, ``peer_resolve_ms``: cvxpy's
  default ``warm_start=True`` solving the *same* QP again, which keeps OSQP's factorisation
  and starts it from its own previous solution (a handful of iterations): that is what the
  peer used to be timed with, and what made the direct path look 2x slower; it measures no QP
  the solver meets. Also reported at the planner's ``N = 5``, and the
  default back end (Clarabel on the structured QP) on the same QPs and on one crowded QP (the
  scaling benchmark's M = 50, N = 20 reference situation from its start point, cold) beside
  OSQP at its default 4000-iteration cap and Clarabel given every slack (no working set).
* ``gradient-step``: one ``gradient`` solve per planner step on the problems an SA episode of
  paper scenario 1 meets (potential-field gains, ``N = 5``), against SciPy's L-BFGS-B with
  2-point finite differences of ``evaluate`` (the usual way without exact derivatives).
  Requirement: median <= 2 ms.

BLAS runs on one thread (``solvers.parts.blas_threads``). The machine is shared: compare ratios.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np

from ._timing import median_ms

MPC_CASE = "family:multi/seed=0/index=0"
MPC_T0 = 2.0
N_MPC = 20
TARGET_SPEEDUP = 5.0
REQ_REL_COST = 1e-3
REQ_MPC_MS = 2.0
REQ_P95_RATIO = 3.0
REQ_OSQP_MS = 0.3
#: Our OSQP path over cvxpy + OSQP on the same QP (issue 28): the direct path must not lose.
TARGET_QP_SPEEDUP = 1.0
REQ_GRADIENT_MS = 2.0


@cache
def _mpc_problems(count: int) -> tuple[tuple[Any, np.ndarray], ...]:
    """``count`` consecutive warm-started N=20, M=3 steps (driven by the mpc IPOPT solution)."""
    import solvers
    from solvers.testing import receding_horizon

    ip = solvers.get_minimizer("mpc", {"method": "ipopt"})
    seq = receding_horizon(
        MPC_CASE, lambda pr, x0: ip(pr, x0).x, t0=MPC_T0, count=count, n_steps=N_MPC
    )
    return tuple((p, x0) for p, x0, _ in seq)


class OptiPeer:
    """Plain ``casadi.Opti`` + IPOPT on the same cost (MX symbols, parameters), built once."""

    def __init__(self, problem: Any) -> None:
        import casadi as ca

        from toolkit.cost import (
            PARAMETERISATIONS,
            CasadiSingle,
            Settings,
            resolve_terms,
            total_cost,
        )

        layout = problem.compile().layout
        opti = ca.Opti()
        d = problem.dim
        self.X = opti.variable(d)
        self.P = opti.parameter(layout.n_p)
        self.LO = opti.parameter(d)
        self.HI = opti.parameter(d)
        # The same parameter vector as the compiled cost, here as MX slices.
        ctx0 = problem.context
        ctx, weights, eps, beta = layout.context(ctx0, self.P)
        bk = CasadiSingle()
        settings = Settings.of(problem.cost.smoothed(True), eps=eps, beta=beta)
        traj = PARAMETERISATIONS[problem.decision.kind].predict(bk, self.X.T, ctx)
        terms = resolve_terms(problem.cost, ctx0)
        self.J = total_cost(bk, traj, ctx, settings, terms, weights)
        opti.minimize(self.J)
        opti.subject_to(opti.bounded(self.LO, self.X, self.HI))
        opti.solver(
            "ipopt",
            {"print_time": False},
            {"print_level": 0, "sb": "yes", "tol": 1e-8, "bound_relax_factor": 0.0, "max_iter": 50},
        )
        self.opti = opti

    def solve(self, problem: Any, x0: np.ndarray) -> np.ndarray:
        lo, hi = problem.bounds
        self.opti.set_value(self.P, problem.parameters())
        self.opti.set_value(self.LO, lo)
        self.opti.set_value(self.HI, hi)
        self.opti.set_initial(self.X, x0)
        sol = self.opti.solve_limited()
        return np.clip(np.asarray(sol.value(self.X), dtype=float).reshape(-1), lo, hi)


def bench_mpc_fast_vs_opti(quick: bool) -> dict[str, Any]:
    """``mpc`` (own SQP) vs ``casadi.Opti`` + IPOPT on warm-started N=20, M=3 steps."""
    import solvers
    from solvers.parts import blas_threads, local_start

    count, reps = (4, 5) if quick else (10, 15)
    probs = _mpc_problems(count)
    fast = solvers.get_minimizer("mpc", {"method": "sqp"})
    ipopt = solvers.get_minimizer("mpc", {"method": "ipopt"})
    peer = OptiPeer(probs[0][0])
    ours_t, peer_t, ipopt_t, rel, excess, nits, capped = [], [], [], [], [], [], 0
    with blas_threads(1):
        for p, x0 in probs:
            # The peer descends from the point our start rule picks (solvers._start), so both
            # solve from the same start: a cost difference is then the solver's, not the
            # start's (ours pays for choosing it inside its time).
            xs = local_start(p, x0).x
            ours_t.append(median_ms(lambda p=p, x0=x0: fast(p, x0), repeats=reps, warmup=2))
            peer_t.append(
                median_ms(lambda p=p, xs=xs: peer.solve(p, xs), repeats=max(3, reps // 3), warmup=1)
            )
            ipopt_t.append(
                median_ms(lambda p=p, x0=x0: ipopt(p, x0), repeats=max(3, reps // 3), warmup=1)
            )
            r = fast(p, x0)
            nits.append(r.nit)
            f_ours = r.fun
            f_peer = float(p.evaluate(peer.solve(p, xs)[None])[0])
            capped += peer.opti.stats().get("return_status") == "Maximum_Iterations_Exceeded"
            rel.append(abs(f_ours - f_peer) / max(1.0, abs(f_peer)))
            # Signed: positive where ours ends above the peer. A peer stopped by its iteration
            # cap can end above ours; that difference is the peer's, not a defect of ours.
            excess.append((f_ours - f_peer) / max(1.0, abs(f_peer)))
    ours_ms, peer_ms = statistics.median(ours_t), statistics.median(peer_t)
    return {
        "ours_ms": ours_ms,
        "peer": "casadi.Opti + IPOPT (same cost, MX, parameters, from the same start)",
        "peer_ms": peer_ms,
        "speedup": peer_ms / ours_ms,
        "target": TARGET_SPEEDUP,
        "requirement": f"speedup >= {TARGET_SPEEDUP}; ours at most {REQ_REL_COST} (relative) "
        "above the peer's true cost; "
        f"median <= {REQ_MPC_MS} ms; p95 <= {REQ_P95_RATIO:g} x median",
        "target_speedup": TARGET_SPEEDUP,
        "meets_target": peer_ms / ours_ms >= TARGET_SPEEDUP,
        "rel_cost_diff_median": statistics.median(rel),
        "rel_cost_diff_max": max(rel),
        "ours_excess_max": max(excess),
        "peer_iteration_cap_hits": int(capped),
        "meets_rel_cost": max(excess) <= REQ_REL_COST,
        "meets_abs_ms": ours_ms <= REQ_MPC_MS,
        "ours_p95_ms": float(np.percentile(ours_t, 95)),
        "ours_p95_over_median": float(np.percentile(ours_t, 95)) / ours_ms,
        "meets_p95": float(np.percentile(ours_t, 95)) <= REQ_P95_RATIO * ours_ms,
        "ours_ipopt_ms": statistics.median(ipopt_t),
        "ours_sqp_iterations": nits,
        "problems": len(probs),
        "problem": f"{MPC_CASE}, N={N_MPC} sequence, M=3, {len(probs)} warm-started steps "
        f"from t={MPC_T0} s",
        "quick": quick,
    }


def _qp_data(problem: Any, x0: np.ndarray) -> tuple[Any, Any, Any]:
    from solvers import qp

    o = qp.QPOptions()
    graph, p = problem.compile(), problem.parameters()
    lay = qp._layout(graph, o.changes)
    lo, hi = problem.bounds
    width = np.where(hi > lo, hi - lo, 1.0)
    dl = np.maximum(lo - x0, -o.trust * width)
    du = np.minimum(hi - x0, o.trust * width)
    return lay, qp.linearise(lay, x0, p, dl, du, o.prox / width**2), o


def _cvxpy_osqp_options(o: Any) -> dict[str, Any]:
    """The OSQP settings of :func:`solvers.qp.osqp_step` as cvxpy ``solver_opts``."""
    from solvers.qp import OSQP_ADAPTIVE_RHO_INTERVAL

    return {
        "eps_abs": o.eps, "eps_rel": o.eps, "polishing": o.polish, "max_iter": o.max_qp_iter,
        "adaptive_rho_interval": OSQP_ADAPTIVE_RHO_INTERVAL,
    }  # fmt: skip


def _qp_case(lay: Any, data: Any, o: Any, reps: int, out: dict[str, list[float]]) -> None:
    """Time one QP: ours, the cold peer, cvxpy's warm re-solve; append to ``out``."""
    from solvers import qp

    opts = _cvxpy_osqp_options(o)
    # Alternated, repeat by repeat: the machine's load falls on both alike.
    ours, peer = [], []
    for _ in range(3):
        qp.osqp_step(lay, data, o)
        qp.cvxpy_step(lay, data, "OSQP", **opts)
    for _ in range(max(3, reps // 3)):
        ours.append(median_ms(lambda: qp.osqp_step(lay, data, o), repeats=3, warmup=0))
        peer.append(
            median_ms(lambda: qp.cvxpy_step(lay, data, "OSQP", **opts), repeats=1, warmup=0)
        )
    out["ours"].append(statistics.median(ours))
    out["peer"].append(statistics.median(peer))
    d1, _, _, it = qp.osqp_step(lay, data, o)
    _, _, _, it_peer = qp.cvxpy_step(lay, data, "OSQP", **opts)
    out["iters"].append(it)
    out["peer_iters"].append(it_peer)
    # cvxpy's default: the same QP again, OSQP kept and warm-started at its own solution.
    prob, _, _ = qp.cvxpy_problem(lay)
    with lay.lock:
        prob.solve(solver="OSQP", **opts)
        out["resolve"].append(
            median_ms(lambda: prob.solve(solver="OSQP", **opts), repeats=5, warmup=1)
        )
        out["resolve_iters"].append(int(prob.solver_stats.num_iters or 0))
    d2, _, _, _ = qp.cvxpy_step(lay, data, "CLARABEL")
    m1, m2 = qp.model_value(lay, data, d1), qp.model_value(lay, data, d2)
    out["diff"].append(abs(m1 - m2) / max(1.0, abs(m2)))


def _qp_times(probs: Any, reps: int) -> dict[str, list[float]]:
    import warnings

    out: dict[str, list[float]] = {
        k: [] for k in ("ours", "peer", "resolve", "diff", "iters", "peer_iters", "resolve_iters")
    }
    with warnings.catch_warnings():  # cvxpy's "may be inaccurate" at OSQP's iteration cap
        warnings.simplefilter("ignore", UserWarning)
        for p, x0 in probs:
            _qp_case(*_qp_data(p, x0), reps, out)
    return out


def _clarabel_times(probs: Any, reps: int) -> list[float]:
    from solvers import qp

    out = []
    for p, x0 in probs:
        lay, data, o = _qp_data(p, x0)
        out.append(
            median_ms(
                lambda lay=lay, data=data, o=o: qp.clarabel_step(lay, data, o),
                repeats=reps,
                warmup=3,
            )
        )
    return out


def _crowded_qp(quick: bool) -> dict[str, Any]:
    """One QP of the scaling benchmark's M = 50, N = 20 situation: Clarabel vs OSQP, cold."""
    from solvers import qp
    from studies.bench.planner import situation

    planner, _ = situation(50, 20, solver="qp")
    prob = planner.last_problem
    lay, data, o = _qp_data(prob, prob.start())
    cl = median_ms(lambda: qp.clarabel_step(lay, data, o), repeats=3 if quick else 10, warmup=1)
    whole = dataclasses.replace(o, working_set=False)
    cl_whole = median_ms(
        lambda: qp.clarabel_step(lay, data, whole), repeats=3 if quick else 10, warmup=1
    )
    os_ = median_ms(lambda: qp.osqp_step(lay, data, o), repeats=1, warmup=0)
    d1, st1, _, it1 = qp.clarabel_step(lay, data, o)
    d2, st2, _, it2 = qp.osqp_step(lay, data, o)
    d3, _, _, _ = qp.cvxpy_step(lay, data, "CLARABEL")
    # The solver clips each step into the trust box (an OSQP iterate at its cap may lie outside).
    m1, m2, m3 = (qp.model_value(lay, data, np.clip(d, data.dl, data.du)) for d in (d1, d2, d3))
    return {
        "crowded_clarabel_ms": cl,
        "crowded_clarabel_whole_qp_ms": cl_whole,
        "crowded_clarabel_status": st1,
        "crowded_osqp_ms": os_,
        "crowded_speedup": os_ / cl,
        "crowded_clarabel_iterations": it1,
        "crowded_osqp_iterations": it2,
        "crowded_osqp_status": st2,
        "crowded_slacks": int(qp.structured_model(lay, data)[0].k),
        "crowded_clarabel_model_rel_diff_vs_cvxpy": (m1 - m3) / max(1.0, abs(m3)),
        "crowded_osqp_model_rel_diff_vs_cvxpy": (m2 - m3) / max(1.0, abs(m3)),
    }


def bench_qp_osqp_vs_cvxpy(quick: bool) -> dict[str, Any]:
    """One QP of the ``qp`` solver: OSQP directly vs the same QP through cvxpy."""
    import solvers
    from solvers.parts import blas_threads
    from solvers.testing import receding_horizon

    count, reps = (4, 20) if quick else (10, 60)
    probs = _mpc_problems(count)
    ip = solvers.get_minimizer("mpc", {"method": "ipopt"})
    small = tuple(
        (p, x0)
        for p, x0, _ in receding_horizon(
            "paper-s1", lambda pr, x0: ip(pr, x0).x, t0=9.0, count=count, n_steps=5
        )
    )
    with blas_threads(1):
        t20 = _qp_times(probs, reps)
        t5 = _qp_times(small, reps)
        clarabel = _clarabel_times(probs, reps)
        clarabel5 = _clarabel_times(small, reps)
        crowded = _crowded_qp(quick)
    ours_ms, peer_ms = statistics.median(t20["ours"]), statistics.median(t20["peer"])
    n5_ours, n5_peer = statistics.median(t5["ours"]), statistics.median(t5["peer"])
    return {
        "ours_ms": ours_ms,
        "peer": "cvxpy (DPP parameters) + OSQP, same QP and OSQP settings, each QP set up "
        "afresh (warm_start=False) as the solver does",
        "peer_ms": peer_ms,
        "speedup": peer_ms / ours_ms,
        "target": TARGET_QP_SPEEDUP,
        "meets_target": peer_ms / ours_ms >= TARGET_QP_SPEEDUP,
        "requirement": f"speedup >= {TARGET_QP_SPEEDUP:g}; OSQP median <= {REQ_OSQP_MS} ms",
        "meets_abs_ms": ours_ms <= REQ_OSQP_MS,
        "osqp_iterations_median": float(np.median(t20["iters"])),
        "peer_osqp_iterations_median": float(np.median(t20["peer_iters"])),
        "peer_resolve_ms": statistics.median(t20["resolve"]),
        "peer_resolve_iterations_median": float(np.median(t20["resolve_iters"])),
        "model_value_rel_diff_vs_clarabel_max": max(t20["diff"]),
        "n5_ours_ms": n5_ours,
        "n5_peer_ms": n5_peer,
        "n5_speedup": n5_peer / n5_ours,
        "n5_osqp_iterations_median": float(np.median(t5["iters"])),
        "n5_peer_resolve_ms": statistics.median(t5["resolve"]),
        "n5_meets_abs_ms": n5_ours <= REQ_OSQP_MS,
        "n5_model_value_rel_diff_max": max(t5["diff"]),
        "clarabel_ms": statistics.median(clarabel),
        "n5_clarabel_ms": statistics.median(clarabel5),
        **crowded,
        "problems": len(probs),
        "problem": f"{MPC_CASE} N={N_MPC} M=3 ({len(probs)} steps); paper-s1 N=5 M=2",
        "quick": quick,
    }


def bench_gradient_step(quick: bool) -> dict[str, Any]:
    """``gradient`` per planner step vs L-BFGS-B with finite differences (paper-s1 steps)."""
    from scipy.optimize import Bounds, minimize

    import solvers
    from solvers.parts import blas_threads
    from studies.optimisers import record_problems
    from toolkit.optim import Budget

    probs = record_problems("paper-s1", "sa", "potential-field", 0)
    probs = probs[:: 3 if quick else 1]
    reps = 5 if quick else 15
    m = solvers.get_minimizer("gradient")
    budget = Budget(max_evals=1760)

    def fd(p: Any, x0: np.ndarray) -> Any:
        lo, hi = p.bounds
        return minimize(
            lambda x: float(p.evaluate(x[None])[0]),
            x0,
            method="L-BFGS-B",
            bounds=Bounds(lo, hi),
            options={"maxfun": 1760},
        )

    ours_t, peer_t, f_ours, f_peer = [], [], [], []
    with blas_threads(1):
        for p, x0 in probs:
            ours_t.append(
                median_ms(lambda p=p, x0=x0: m(p, x0, budget=budget), repeats=reps, warmup=1)
            )
            peer_t.append(
                median_ms(lambda p=p, x0=x0: fd(p, x0), repeats=max(3, reps // 3), warmup=1)
            )
            f_ours.append(m(p, x0, budget=budget).fun)
            f_peer.append(float(fd(p, x0).fun))
    ours_ms, peer_ms = statistics.median(ours_t), statistics.median(peer_t)
    return {
        "ours_ms": ours_ms,
        "peer": "scipy L-BFGS-B with 2-point finite differences of evaluate",
        "peer_ms": peer_ms,
        "speedup": peer_ms / ours_ms,
        "target": None,
        "requirement": f"median <= {REQ_GRADIENT_MS} ms per step",
        "meets_abs_ms": ours_ms <= REQ_GRADIENT_MS,
        "ours_p95_ms": float(np.percentile(ours_t, 95)),
        "ours_fun_mean": float(np.mean(f_ours)),
        "peer_fun_mean": float(np.mean(f_peer)),
        "problems": len(probs),
        "problem": "paper-s1 planner steps met by SA (potential-field gains, N=5)",
        "quick": quick,
    }


BENCHMARKS: dict[str, Callable[[bool], dict[str, Any]]] = {
    "mpc-fast-vs-opti": bench_mpc_fast_vs_opti,
    "qp-osqp-vs-cvxpy": bench_qp_osqp_vs_cvxpy,
    "gradient-step": bench_gradient_step,
}


def main() -> None:
    import json
    import sys

    quick = "--quick" in sys.argv
    for key, fn in BENCHMARKS.items():
        print(key, json.dumps(fn(quick), indent=1, default=str))


if __name__ == "__main__":
    main()
