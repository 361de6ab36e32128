"""Planner-step benchmarks: the SCD-SAPF step, SA vs ``scipy.optimize.dual_annealing`` on the
same Eq. 20 cost at the same evaluation budget, a whole episode, and how the step scales with
the number of obstacles M and the horizon N.

Each situation is synthetic but realistic: the AUV cruises north at 1 m/s and M obstacles
(safety radius 1 m) converge on a point 3 m ahead of it from 3.5-6.5 m away, tracked by the
default I-Gauss tracker for six steps, so that SCD flags a risk and the solver runs.

The scaling benchmark times **fresh** situations: every repetition is a new observation (new
obstacle distances, bearings and speeds) planned by a planner reset just before it, so no
solver starts from the optimum of the repetition before (a warm-started local solver would
otherwise do no work); the solver's iterations and evaluations are reported beside the times.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np

from studies.bench._timing import median_ms

SA_BUDGET = 1760
REQ_QP_M50_N20_MS = 20.0
SCALING_M = (1, 2, 5, 10, 20, 50)
SCALING_N = (5, 10, 20)


def observation(m: int, n: int, seed: int | None = None) -> Any:
    """The observation of a risky planner step with ``m`` obstacles (horizon ``n`` only seeds it).

    ``seed`` draws the obstacles' distances (3.5-6.5 m) and, when given, jitters their bearings
    (+-10 deg) and speeds (0.45-0.75 m/s): each seed is a new situation of the same structure.
    ``None`` is the benchmark's reference situation (seed ``1000 m + n``, no jitter).
    """
    from toolkit.planners.base import Observation
    from toolkit.tracking import TrackerConfig, make_tracker
    from toolkit.vehicle import VehicleParams, VehicleState

    rng = np.random.default_rng(1000 * m + n if seed is None else [m, n, seed])
    dt = 0.5
    params = VehicleParams(cruise_speed=1.0, max_speed=2.0, max_yaw_rate=math.radians(120))
    auv = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0)
    ang = np.radians(np.linspace(30, 150, m) if m > 1 else np.array([60.0]))
    dist = 3.5 + 3.0 * rng.random(m)
    speed = np.full(m, 0.6)
    if seed is not None:
        ang = ang + np.radians(rng.uniform(-10.0, 10.0, m))
        speed = rng.uniform(0.45, 0.75, m)
    p = np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=1)
    aim = np.array([0.0, 3.0]) - p
    v = speed[:, None] * aim / np.linalg.norm(aim, axis=1, keepdims=True)
    tracker = TrackerConfig()
    obs_bank = make_tracker(tracker, n_objects=m, dt=dt, noise_std=0.0)
    tgt_bank = make_tracker(tracker, n_objects=1, dt=dt, noise_std=0.0)
    for k in range(6):
        back = (5 - k) * dt
        obs_bank.step(p - v * back)
        tgt_bank.step(np.array([[0.0, 30.0 - 0.5 * back]]))
    return Observation(
        t=3.0, dt=dt, auv=auv, vehicle=params, target=tgt_bank, obstacles=obs_bank,
        obstacle_radii=np.ones(m),
    )  # fmt: skip


def planner_for(n: int, solver: str = "sa", solver_options: dict | None = None) -> Any:
    """An SCD-SAPF planner with horizon ``n`` over ``solver``, reset with seed 0."""
    import solvers
    from toolkit.planners.scd_sapf import ScdSapfConfig, ScdSapfPlanner

    planner = ScdSapfPlanner(
        ScdSapfConfig(n_steps=n, max_evals=SA_BUDGET),
        solvers.get_minimizer(solver, solver_options or {}),
    )
    planner.reset(rng=np.random.default_rng(0))
    return planner


def situation(m: int, n: int, *, solver: str = "sa", solver_options: dict | None = None) -> tuple:
    """A planner (already stepped once) and the observation of a risky planner step."""
    obs = observation(m, n)
    planner = planner_for(n, solver, solver_options)
    planner.plan(obs)
    return planner, obs


def bench_planner_step(quick: bool) -> dict[str, Any]:
    """SCD-SAPF planner step (M = 3, N = 5, SA ~1,760 evaluations) vs dual annealing on the same
    problem at the same evaluation budget; also the mean J each reaches over seeds."""
    import solvers
    from toolkit.optim import Budget

    planner, obs = situation(3, 5)
    if planner.last_problem is None:
        raise RuntimeError("bench: the benchmark situation flagged no risk")

    def fresh(planner: Any, obs: Any) -> Callable[[], None]:
        def step() -> None:
            # In an episode the trackers take a new measurement before every step, so their
            # cached estimate/prediction is never reused; forget it to time that real path.
            for bank in (obs.target, obs.obstacles):
                bank._cache_key = ()
            planner.plan(obs)

        return step

    step_ms = median_ms(fresh(planner, obs), repeats=30 if quick else 200, warmup=5)
    # The same step in this process's CPU time: the work, without the time the scheduler gave
    # other processes on this shared machine (their cache and memory traffic still count).
    step_cpu_ms = median_ms(
        fresh(planner, obs), repeats=30 if quick else 200, warmup=5, clock=time.process_time
    )
    cached_ms = median_ms(lambda: planner.plan(obs), repeats=30 if quick else 200, warmup=5)
    problem = planner.last_problem
    x0 = problem.start()
    budget = Budget(max_evals=SA_BUDGET)
    sa_ms = median_ms(
        lambda: solvers.minimize(problem, x0, method="sa", budget=budget, rng=1),
        repeats=30 if quick else 200,
        warmup=5,
    )
    da_ms = median_ms(
        lambda: solvers.minimize(problem, x0, method="dual-annealing", budget=budget, rng=1),
        repeats=3 if quick else 15,
        warmup=1,
    )
    seeds = range(5 if quick else 20)
    sa_f = [solvers.minimize(problem, x0, method="sa", budget=budget, rng=s).fun for s in seeds]
    da_f = [
        solvers.minimize(problem, x0, method="dual-annealing", budget=budget, rng=s).fun
        for s in seeds
    ]
    sa_res = solvers.minimize(problem, x0, method="sa", budget=budget, rng=0)
    sa_n = sa_res.nfev
    numpy_opts = {"evaluator": "numpy"}
    sa_numpy_ms = median_ms(
        lambda: solvers.minimize(
            problem, x0, method="sa", budget=budget, rng=1, options=numpy_opts
        ),
        repeats=30 if quick else 200,
        warmup=5,
    )
    ev = _evaluate_us(problem, quick)
    # The same step with the SA confirming its value by one more numpy row (confirm=True,
    # bitwise problem.evaluate; the default reports the kernel's value).
    planner_c, obs_c = situation(3, 5, solver_options={"confirm": True})
    step_c_ms = median_ms(fresh(planner_c, obs_c), repeats=30 if quick else 200, warmup=5)
    return {
        "ours_ms": sa_ms,
        "peer": "scipy.optimize.dual_annealing (same cost, same max_evals)",
        "peer_ms": da_ms,
        "speedup": da_ms / sa_ms,
        "target": 50.0,
        "planner_step_ms": step_ms,
        "planner_step_cached_tracks_ms": cached_ms,
        "planner_step_requirement_ms": 1.0,
        "planner_step_meets_requirement": bool(step_ms <= 1.0),
        "planner_step_cpu_ms": step_cpu_ms,
        "sa_nfev": int(sa_n),
        "ours_fun_mean": float(np.mean(sa_f)),
        "peer_fun_mean": float(np.mean(da_f)),
        "M": 3,
        "N": 5,
        "sa_evaluator": sa_res.extra.get("evaluator"),
        "sa_evaluator_fallback": sa_res.extra.get("evaluator_fallback"),
        "sa_simd_width": sa_res.extra.get("simd_width"),
        "sa_numpy_evaluator_ms": sa_numpy_ms,
        "speedup_numpy_evaluator": da_ms / sa_numpy_ms,
        "planner_step_confirm_true_ms": step_c_ms,
        **ev,
    }


def _evaluate_us(problem: Any, quick: bool) -> dict[str, Any]:
    """One SA level, ``evaluate`` of (135, d) in the SA's layout: numpy and compiled, in us."""
    from solvers.kernels import CompileUnavailable, compiled_problem

    lo, hi = problem.bounds
    P = lo[:, None] + (hi - lo)[:, None] * np.random.default_rng(0).random((problem.dim, 135))
    reps = 30 if quick else 200
    out: dict[str, Any] = {
        "evaluate_numpy_us": 1e3 * median_ms(lambda: problem.evaluate(P.T), repeats=reps,
                                             warmup=5, number=10),
        "evaluate_compiled_us": None,
    }  # fmt: skip
    try:
        cp = compiled_problem(problem)
    except CompileUnavailable:
        return out
    out["evaluate_compiled_us"] = 1e3 * median_ms(
        lambda: cp.evaluate(P.T), repeats=reps, warmup=5, number=10
    )
    out["kernel_compile_s"] = cp.kernel.compile_s
    out["kernel_build_s"] = cp.kernel.build_s
    return out


def bench_episode(quick: bool) -> dict[str, Any]:
    """One whole paper-s4 episode with SCD-SAPF + SA (ours) and with TAPF (reference)."""
    from studies.episodes import simulate

    ours = median_ms(
        lambda: simulate("paper-s4", planner="scd-sapf", solver="sa", seed=0),
        repeats=2 if quick else 5,
        warmup=1,
    )
    ref = median_ms(lambda: simulate("paper-s4", planner="tapf", seed=0), repeats=3, warmup=1)
    return {
        "ours_ms": ours,
        "peer": None,
        "peer_ms": None,
        "speedup": None,
        "target": None,
        "tapf_episode_ms": ref,
    }


@cache
def _scaling_solvers() -> tuple[str, ...]:
    import solvers

    # Population methods at full budget; dual annealing evaluates one point at a time and
    # would dominate the run, so it is only measured at M = 3 (bench_planner_step).
    return tuple(s for s in solvers.available() if s != "dual-annealing")


def _fresh_steps(
    m: int, n: int, solver: str, reps: int, solver_options: dict | None = None
) -> tuple[list[float], list[int], list[int]]:
    """Time ``reps`` planner steps on fresh risky situations of one structure.

    Each repetition is a new observation (:func:`observation` with its own seed) planned by a
    planner reset just before (no warm start: the solver starts from the problem's own start
    and does the work of a first encounter). One untimed step on another situation first
    builds the structure's caches (graphs, the SA's kernel). Returns the step times (ms), the
    solver iterations and the evaluations of each repetition.
    """
    import time

    planner = planner_for(n, solver, solver_options)
    planner.plan(observation(m, n, seed=10_000))  # builds the structure's caches, untimed
    times: list[float] = []
    nits: list[int] = []
    nfevs: list[int] = []
    seed = 0
    while len(times) < reps:
        if seed > 10 * reps:
            raise RuntimeError(f"bench: too few risky situations for M={m}, N={n}")
        obs = observation(m, n, seed=seed)
        seed += 1
        planner.reset(rng=np.random.default_rng(seed))
        t0 = time.perf_counter()
        cmd = planner.plan(obs)
        dt = time.perf_counter() - t0
        if planner.last_problem is None:  # no risk flagged: not a situation that solves
            continue
        times.append(1e3 * dt)
        nits.append(int(cmd.info["nit"]))
        nfevs.append(int(cmd.info["nfev"]))
    return times, nits, nfevs


def scaling(quick: bool) -> dict[str, Any]:
    """Planner step time over M x N for each solver on fresh risky situations, with the
    solver's iterations and evaluations, and log-log slopes of the time."""
    ms_grid = SCALING_M if not quick else (1, 5, 20, 50)
    ns_grid = SCALING_N if not quick else (5, 20)
    reps = 3 if quick else 5
    table: dict[str, dict[str, float]] = {}
    table_p95: dict[str, dict[str, float]] = {}
    table_nit: dict[str, dict[str, float]] = {}
    table_nfev: dict[str, dict[str, float]] = {}
    errors: dict[str, str] = {}
    builds: dict[str, dict[str, Any]] = {}
    for solver in _scaling_solvers():
        row: dict[str, float] = {}
        row95: dict[str, float] = {}
        nit_row: dict[str, float] = {}
        nfev_row: dict[str, float] = {}
        for m in ms_grid:
            for n in ns_grid:
                key = f"M{m}-N{n}"
                try:
                    times, nits, nfevs = _fresh_steps(m, n, solver, reps)
                except Exception as exc:  # a solver that cannot handle a size is reported
                    row[key] = row95[key] = nit_row[key] = nfev_row[key] = math.nan
                    errors[f"{solver} {key}"] = str(exc)[:80]
                    continue
                row[key] = float(np.median(times))
                row95[key] = float(np.percentile(times, 95))
                nit_row[key] = float(np.median(nits))
                nfev_row[key] = float(np.median(nfevs))
                if solver == "sa":
                    builds[key] = _kernel_build(_risky(m, n))
        table[solver] = row
        table_p95[solver] = row95
        table_nit[solver] = nit_row
        table_nfev[solver] = nfev_row
    slopes = {}
    for solver, row in table.items():
        n0 = ns_grid[0]
        xm = [m for m in ms_grid if math.isfinite(row.get(f"M{m}-N{n0}", math.nan))]
        ym = [row[f"M{m}-N{n0}"] for m in xm]
        m0 = 5 if 5 in ms_grid else ms_grid[0]
        xn = [n for n in ns_grid if math.isfinite(row.get(f"M{m0}-N{n}", math.nan))]
        yn = [row[f"M{m0}-N{n}"] for n in xn]
        slopes[solver] = {
            "slope_M": float(np.polyfit(np.log(xm), np.log(ym), 1)[0]) if len(xm) > 1 else None,
            "slope_N": float(np.polyfit(np.log(xn), np.log(yn), 1)[0]) if len(xn) > 1 else None,
        }
    sa50 = table.get("sa", {}).get(f"M50-N{ns_grid[0]}")
    qp50 = table.get("qp", {}).get(f"M50-N{ns_grid[-1]}")
    # The qp solver's previous default (OSQP on the unlifted QP, capped at 4000 ADMM
    # iterations per QP) on the same situations, in this run: the ratio carries over.
    qp50_osqp = qp50_whole = qp50_again = None
    if qp50 is not None:
        old, _, _ = _fresh_steps(50, ns_grid[-1], "qp", 1 if quick else 2, {"backend": "osqp"})
        qp50_osqp = float(np.median(old))
        # Clarabel given every slack (no working set, solvers._pwl_qp) on the same situations,
        # timed next to the default again: the load of this shared machine changes between
        # the grid's cell and here, so the ratio uses the adjacent pair.
        again, _, _ = _fresh_steps(50, ns_grid[-1], "qp", reps)
        whole, _, _ = _fresh_steps(50, ns_grid[-1], "qp", reps, {"working_set": False})
        qp50_again, qp50_whole = float(np.median(again)), float(np.median(whole))
    return {
        "ours_ms": sa50,
        "peer": None,
        "peer_ms": None,
        "speedup": None,
        "target": None,
        "requirement": f"sa: M = 50, N = 5 under 10 ms; qp: M = 50, N = 20 under "
        f"{REQ_QP_M50_N20_MS:g} ms; "
        "slopes in M and N <= 1",
        "situations": f"{reps} fresh risky situations per cell (new observations, planner "
        "reset: no warm start); median step time",
        "qp_M50_N20_ms": qp50,
        "qp_M50_N20_osqp_ms": qp50_osqp,
        "qp_M50_N20_speedup_vs_osqp": None if qp50_osqp is None else qp50_osqp / qp50,
        "qp_M50_N20_again_ms": qp50_again,
        "qp_M50_N20_whole_qp_ms": qp50_whole,
        "qp_M50_N20_speedup_vs_whole_qp": None
        if qp50_whole is None or qp50_again is None
        else qp50_whole / qp50_again,
        "meets_qp_M50_N20": None if qp50 is None else qp50 < REQ_QP_M50_N20_MS,
        "M": list(ms_grid),
        "N": list(ns_grid),
        "table_ms": table,
        "table_p95_ms": table_p95,
        "table_nit": table_nit,
        "table_nfev": table_nfev,
        "errors": errors,
        "slopes": slopes,
        "sa_kernels": builds,
    }


def _risky(m: int, n: int) -> Any:
    """The avoidance problem of the reference situation of ``(m, n)``."""
    planner, _ = situation(m, n)
    return planner.last_problem


def _kernel_build(problem: Any) -> dict[str, Any]:
    """The SA's compiled kernel of this structure: width, seconds in the compiler in this run
    (0.0 when it came from the disk cache) and from problem to loaded kernel."""
    from solvers.kernels import CompileUnavailable, kernel_for

    if problem is None:
        return {"compiled": False, "why": "no risk flagged"}
    try:
        k = kernel_for(problem)
    except CompileUnavailable as exc:
        return {"compiled": False, "why": str(exc)}
    return {
        "compiled": True, "simd_width": k.width, "compile_s": k.compile_s, "build_s": k.build_s,
        "statements_per_row": k.n_row, "segments": k.n_segments,
    }  # fmt: skip


BENCHMARKS = {
    "planner_step": bench_planner_step,
    "episode": bench_episode,
    "scaling": scaling,
}
