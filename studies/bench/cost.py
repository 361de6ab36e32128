"""Micro-benchmark: the SCD-SAPF cost (``toolkit.cost``) and its per-step build.

* ``cost.evaluate``: one ``AvoidanceProblem.evaluate`` call on ``X`` of shape ``(110, 4)``
  (one SA level of the default schedule; potential-field decision, M = 3 obstacles, N = 5),
  default cost preset. Target 0.060 ms (16 calls inside a 1 ms planner step).
* ``cost.evaluate.paper``: the same with the literal Eq. (20) preset.
* ``cost.build``: SCD (:func:`toolkit.collision.detect`) plus ``build_problem`` for the same
  step. Target 0.150 ms.

* ``cost.kernel-vs-casadi-codegen``: one SA level, ``evaluate`` of ``(135, 4)`` for the same
  step (default cost), by the hand-written SIMD C kernel of ``solvers._compiled`` against
  CasADi's **own** C code generation of the very same function ``J(x, q)``
  (``solvers._compiled.cost_function``): ``Function.map(135)`` generated with
  ``CodeGenerator``, compiled by the same compiler with the same flags, loaded with
  ``casadi.external`` and called through CasADi's buffer interface (no ``DM`` conversion).
  Also reported: the same mapped function in CasADi's SX virtual machine, and numpy. The
  values agree to rounding (``max_rel_diff``). Skipped (``None``) without a C compiler.

Each reports the median (``ours_ms``) and the fastest sample (``ours_best_ms``): the machine is
shared and noisy, and the fastest sample is the least-disturbed estimate of the code's cost.

The vehicle has the paper scenarios' parameters (120 deg/s yaw-rate limit, 1 s lags); with the
``VehicleParams()`` default of 30 deg/s most candidates saturate the yaw rate, which takes the
slower branch of the heading lag (reported as ``evaluate_saturated_ms``). There is no peer
library for this cost. Run alone with ``python -m studies.bench.cost``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from toolkit.collision import ScdConfig, detect
from toolkit.cost import DecisionConfig, build_problem, cost_preset
from toolkit.vehicle import VehicleParams, VehicleState

from ._timing import median_ms

EVAL_TARGET_MS = 0.060
BUILD_TARGET_MS = 0.150
N_STEPS, DT, BATCH = 5, 0.5, 110
SCENARIO_PARAMS = VehicleParams(
    cruise_speed=1.0, max_speed=2.0, tau_v=1.0, tau_psi=1.0, max_yaw_rate=math.radians(120.0)
)


def _step(params: VehicleParams) -> dict[str, Any]:
    """One planner step with three obstacles closing in ahead of the AUV (all flagged)."""
    auv = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0)
    t = np.arange(N_STEPS + 1) * DT
    p0 = np.array([[0.5, 3.0], [-1.0, 4.0], [2.0, 2.0]])
    vel = np.array([[-0.2, -0.3], [0.3, -0.2], [-0.4, 0.1]])
    pos = p0[:, None, :] + vel[:, None, :] * t[None, :, None]
    cov = (0.01 + 0.01 * t)[None, :, None, None] * np.eye(2) * np.ones((3, 1, 1, 1))
    target = np.array([0.0, 20.0]) + np.array([0.5, 0.5]) * t[:, None]
    return dict(
        auv=auv, params=params, pos=pos, cov=cov, radii=np.ones(3), target=target, scd=ScdConfig()
    )


def _build(s: dict[str, Any], preset: str) -> Any:
    scd = detect(s["auv"], s["params"], DT, s["pos"], s["cov"], s["radii"], s["scd"])
    return build_problem(
        scd, s["auv"], s["params"], DT, s["target"][0], s["target"], cost_preset(preset),
        DecisionConfig(),
    )  # fmt: skip


def _best_ms(fn: Callable[[], Any], *, repeats: int, number: int) -> float:
    """Fastest of ``repeats`` samples of ``number`` calls, ms per call (the least-disturbed run)."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return 1e3 * best


def _times(fn: Callable[[], Any], quick: bool) -> tuple[float, float]:
    reps = 20 if quick else 200
    return (
        median_ms(fn, repeats=reps, warmup=50, number=20),
        _best_ms(fn, repeats=reps, number=20),
    )


def _eval_ms(params: VehicleParams, preset: str, quick: bool) -> tuple[float, float]:
    prob = _build(_step(params), preset)
    lo, hi = prob.bounds
    X = lo + (hi - lo) * np.random.default_rng(0).random((BATCH, prob.dim))
    return _times(lambda: prob.evaluate(X), quick)


def _result(median: float, best: float, target: float, **extra: Any) -> dict[str, Any]:
    return {
        "ours_ms": median,
        "ours_best_ms": best,
        "peer": None,
        "peer_ms": None,
        "speedup": None,
        "target": None,  # no peer: the requirement is an absolute time
        "requirement_ms": target,
        "meets_requirement": median <= target,
        **extra,
    }


def bench_evaluate(quick: bool) -> dict[str, Any]:
    med, best = _eval_ms(SCENARIO_PARAMS, "default", quick)
    sat_med, sat_best = _eval_ms(VehicleParams(), "default", quick)
    return _result(
        med, best, EVAL_TARGET_MS, evaluate_saturated_ms=sat_med,
        evaluate_saturated_best_ms=sat_best, batch=[BATCH, 4],
    )  # fmt: skip


def bench_evaluate_paper(quick: bool) -> dict[str, Any]:
    return _result(*_eval_ms(SCENARIO_PARAMS, "paper", quick), EVAL_TARGET_MS)


def bench_build(quick: bool) -> dict[str, Any]:
    s = _step(SCENARIO_PARAMS)
    return _result(*_times(lambda: _build(s, "default"), quick), BUILD_TARGET_MS)


SA_LEVEL = 135


def bench_kernel_vs_codegen(quick: bool) -> dict[str, Any]:
    """The SIMD C kernel against CasADi's generated C of the same ``J(x, q)``, one SA level."""
    import subprocess
    import tempfile
    from pathlib import Path

    import casadi as ca

    from solvers import parts as cc
    from solvers.kernels import CompileUnavailable, compiled_problem, cost_function, toolchain

    prob = _build(_step(SCENARIO_PARAMS), "default")
    lo, hi = prob.bounds
    X = lo + (hi - lo) * np.random.default_rng(0).random((SA_LEVEL, prob.dim))
    numpy_ms = median_ms(lambda: prob.evaluate(X), repeats=20 if quick else 200, warmup=20)
    try:
        tc = toolchain()
        cp = compiled_problem(prob)
    except CompileUnavailable as exc:
        return {"ours_ms": None, "peer": None, "peer_ms": None, "speedup": None,
                "target": None, "numpy_ms": numpy_ms, "skipped": str(exc)}  # fmt: skip
    fn, _ = cost_function(prob)
    fmap = fn.map(SA_LEVEL, "serial")  # x (d, B) column per row; q repeated per column
    q = np.ascontiguousarray(np.tile(cp.parameters[:, None], (1, SA_LEVEL)).ravel(order="F"))
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-cg-") as tmp:
        cg = ca.CodeGenerator("casadi_cost.c", {"with_header": False})
        cg.add(fmap)
        cg.generate(tmp + "/")
        so = Path(tmp) / "casadi_cost.so"
        cmd = [tc.cc, *tc.flags(), "-o", str(so), str(Path(tmp) / "casadi_cost.c"), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, timeout=600)
        ext = cc.FastFunction(ca.external(fmap.name(), str(so)))
        xs = np.ascontiguousarray(X).ravel()  # (B, d) C order = (d, B) column-major
        peer_ms = median_ms(lambda: ext(xs, q), repeats=20 if quick else 200, warmup=20)
        theirs = np.asarray(ext(xs, q)[0]).ravel()
    vm = cc.FastFunction(fmap)
    vm_ms = median_ms(lambda: vm(xs, q), repeats=10 if quick else 50, warmup=5)
    ours_ms = median_ms(lambda: cp.evaluate(X), repeats=20 if quick else 200, warmup=20)
    ours = cp.evaluate(X)
    ref = prob.evaluate(X)
    return {
        "ours_ms": ours_ms,
        "peer": "CasADi CodeGenerator C of Function.map(135), same compiler and flags",
        "peer_ms": peer_ms,
        "speedup": peer_ms / ours_ms,
        "target": None,
        "casadi_vm_ms": vm_ms,
        "numpy_ms": numpy_ms,
        "simd_width": cp.kernel.width,
        "flags": " ".join(tc.flags()),
        "max_rel_diff_kernel": float(np.max(np.abs(ours - ref) / np.maximum(np.abs(ref), 1.0))),
        "max_rel_diff_codegen": float(np.max(np.abs(theirs - ref) / np.maximum(np.abs(ref), 1.0))),
        "batch": [SA_LEVEL, prob.dim],
    }


BENCHMARKS = {
    "cost.kernel-vs-casadi-codegen": bench_kernel_vs_codegen,
    "cost.evaluate": bench_evaluate,
    "cost.evaluate.paper": bench_evaluate_paper,
    "cost.build": bench_build,
}


if __name__ == "__main__":
    for name, fn in BENCHMARKS.items():
        out = fn(False)
        shown = {
            (k[:-3] + "_us" if k.endswith("_ms") else k): (
                round(1e3 * v, 1) if k.endswith("_ms") else v
            )
            for k, v in out.items()
            if k not in ("peer", "peer_ms", "speedup", "target")
        }
        print(f"{name:20s} target {1e3 * out['target']:.0f} us", shown)
