"""The compiled batch evaluation (``solvers._compiled``, ``solvers._codegen``) is the same cost.

* It equals ``AvoidanceProblem.evaluate`` to 1e-9 relative at random points of problems taken
  from SCD-SAPF episodes of every paper scenario, non-finite inputs included, for every SIMD
  width this machine can run.
* A row's value does not depend on the batch, the memory layout of ``X`` or the call; the
  segmented form of a long graph is bitwise the unsegmented one.
* The generated C implements CasADi's op semantics (checked against CasADi's own virtual
  machine on every translated op, NaN, infinities and signed zeros included).
* The SA with ``evaluator="compiled"`` keeps the result contract, is deterministic, reaches the
  same result as with numpy, and falls back to numpy with a reason when it cannot compile.
* The disk cache is shared safely by processes compiling at once.

Kernels are compiled once per run of this module into its own cache directory (each compile is
~0.2-0.5 s here, so nothing is marked slow).
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from problems import Himmelblau

import solvers
from solvers import _compiled
from solvers._codegen import UnsupportedOp, kernel_source
from solvers._compiled import (
    CompiledProblem,
    CompileUnavailable,
    compiled_evaluator,
    compiled_problem,
    kernel_for,
)
from toolkit.cost import AvoidanceProblem
from toolkit.native import _kernel_cache, _toolchain
from toolkit.optim import STATUS_FAILED, Budget

PAPER = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5")
RTOL = 1e-9
REPO = Path(__file__).resolve().parents[2]


def _close(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=0.0, equal_nan=True)


@pytest.fixture(scope="module", autouse=True)
def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Every kernel of this module is compiled once, into a directory of this module's own."""
    path = tmp_path_factory.mktemp("auvoa-compiled")
    old = os.environ.get("AUVOA_CACHE_DIR")
    os.environ["AUVOA_CACHE_DIR"] = str(path)
    _compiled.clear_cache()
    yield path
    if old is None:
        os.environ.pop("AUVOA_CACHE_DIR", None)
    else:
        os.environ["AUVOA_CACHE_DIR"] = old
    _compiled.clear_cache()


@pytest.fixture(scope="module")
def toolchain_or_skip() -> _compiled.Toolchain:
    try:
        return _compiled.toolchain()
    except CompileUnavailable as exc:
        pytest.skip(f"no compiled evaluation on this machine: {exc}")


class _Recorder:
    """A minimiser that keeps the problems the planner builds, solved by the numpy SA."""

    def __init__(self) -> None:
        self.problems: list[AvoidanceProblem] = []
        self._sa = solvers.get_minimizer("sa", {"evaluator": "numpy"})

    def __call__(self, problem: Any, x0: Any, *, budget: Any = None, rng: Any = None) -> Any:
        self.problems.append(problem)
        return self._sa(problem, x0, budget=budget, rng=rng)


@pytest.fixture(scope="module")
def paper_problems() -> dict[str, list[AvoidanceProblem]]:
    """Three avoidance problems (first, middle, last risky step) of each paper scenario."""
    from studies.factory import planner_entry, validate_planner_params
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    out = {}
    for name in PAPER:
        rec = _Recorder()
        planner = planner_entry("scd-sapf").build(validate_planner_params("scd-sapf", {}), rec)
        run_episode(make(name, {}), planner, seed=0)
        probs = rec.problems
        assert probs, f"{name}: the planner never flagged a risk"
        out[name] = [probs[0], probs[len(probs) // 2], probs[-1]]
    return out


def _points(problem: AvoidanceProblem, n: int, seed: int) -> np.ndarray:
    """``n`` random points: inside the bounds, and a fifth of them up to 20 % outside."""
    lo, hi = problem.bounds
    rng = np.random.default_rng(seed)
    X = lo + (hi - lo) * rng.random((n, problem.dim))
    k = n // 5
    X[:k] = lo + (hi - lo) * rng.uniform(-0.2, 1.2, (k, problem.dim))
    return X


# ------------------------------------------------------------------ the same cost


@pytest.mark.parametrize("scenario", PAPER)
def test_equals_numpy_at_random_points_of_every_paper_scenario(
    scenario: str, paper_problems: dict, toolchain_or_skip: Any
) -> None:
    for i, problem in enumerate(paper_problems[scenario]):
        cp = compiled_problem(problem)
        X = _points(problem, 150, seed=i)
        _close(cp.evaluate(X), problem.evaluate(X))


@pytest.mark.parametrize("width", [1, 2, 4, 8])
def test_every_simd_width_equals_numpy(
    width: int, paper_problems: dict, monkeypatch: pytest.MonkeyPatch, toolchain_or_skip: Any
) -> None:
    monkeypatch.setenv("AUVOA_COMPILE_WIDTH", str(width))
    _compiled.clear_cache()
    try:
        try:
            tc = _compiled.toolchain()
        except CompileUnavailable as exc:
            pytest.skip(str(exc))
        assert tc.width == width
        for problem in (paper_problems["paper-s4"][0], paper_problems["paper-s1"][-1]):
            cp = compiled_problem(problem)
            assert cp.kernel.width in (width, 1)  # 1 only if this machine has no libmvec
            X = _points(problem, 101, seed=width)  # odd: a partial lane group at the end
            _close(cp.evaluate(X), problem.evaluate(X))
    finally:
        monkeypatch.undo()
        _compiled.clear_cache()


def test_non_finite_inputs_give_what_numpy_gives(paper_problems: dict, toolchain_or_skip: Any):
    problem = paper_problems["paper-s4"][0]
    cp = compiled_problem(problem)
    X = np.tile(problem.start(), (8, 1))
    X[0, 0] = np.nan  # a gain: NaN heading
    X[1, -1] = np.nan  # the speed: fmax(NaN, 0) = 0 in the vehicle model, NaN speed change
    X[2, 0] = np.inf
    X[3, -1] = np.inf
    X[4, -1] = -np.inf
    X[5, :] = np.nan
    X[6, 0] = 1e308
    a = cp.evaluate(X)
    # Row by row: numpy's rollout picks its yaw-rate branch from the whole batch with
    # max(|e0|), which a NaN row turns off for every row (the compiled cost has no such branch).
    b = np.concatenate([problem.evaluate(X[i : i + 1]) for i in range(X.shape[0])])
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(np.isinf(a), np.isinf(b))
    assert np.isnan(a[[0, 1, 5]]).all() and np.isfinite(a[7])
    _close(a, b)


def test_a_row_does_not_depend_on_batch_layout_or_call(
    paper_problems: dict, toolchain_or_skip: Any
) -> None:
    problem = paper_problems["paper-s2"][1]
    cp = compiled_problem(problem)
    X = _points(problem, 37, seed=3)
    ref = cp.evaluate(X)
    variants = [
        np.asfortranarray(X),
        np.ascontiguousarray(X.T).T,  # what the SA passes: a transposed (d, B) block
        np.repeat(X, 2, axis=0)[::2],  # row stride of two rows
        X[::-1][::-1],
        np.ascontiguousarray(X[::-1])[::-1],  # negative row stride
        X.astype(np.float32).astype(np.float64),
    ]
    for V in variants[:-1]:
        assert cp.evaluate(V).tobytes() == ref.tobytes()
    single = np.concatenate([cp.evaluate(X[i : i + 1]) for i in range(X.shape[0])])
    assert single.tobytes() == ref.tobytes()
    assert cp.evaluate(X).tobytes() == ref.tobytes()
    assert cp.evaluate(X[:0]).shape == (0,)
    with pytest.raises(ValueError, match="X must have shape"):
        cp.evaluate(X[:, :-1])


def test_the_wrapper_is_a_problem_and_delegates(paper_problems: dict, toolchain_or_skip: Any):
    problem = paper_problems["paper-s3"][0]
    cp = compiled_problem(problem)
    assert isinstance(cp, CompiledProblem) and cp.bounds is problem.bounds
    assert cp.context is problem.context and cp.dim == problem.dim
    np.testing.assert_array_equal(cp.start(), problem.start())
    # The kernel reads the compiled cost's own parameter vector (weights included).
    assert cp.parameters is problem.parameters()
    assert cp.kernel.key == problem.structure_key


def test_segmented_kernel_is_bitwise_the_single_function(
    paper_problems: dict, toolchain_or_skip: Any
) -> None:
    import casadi as ca

    problem = paper_problems["paper-s1"][0]
    graph, p = problem.compile(), problem.parameters()
    fn = ca.Function("J", [graph.x, graph.p], [graph.expr()])
    tc = toolchain_or_skip
    X = _points(problem, 23, seed=5)
    outs = []
    for segment in (10**6, 37):
        src = kernel_source(fn, width=tc.width, segment=segment)
        path, _ = _compiled._compile(src.code, tc, tc.width)
        k = _compiled.Kernel(problem.structure_key, problem.dim, tc.width, path, 0.0, 0.0, 0, 0)
        outs.append(k(X, p))
        assert src.n_segments == (1 if segment > src.n_row else -(-src.n_row // 37))
    assert outs[0].tobytes() == outs[1].tobytes()
    _close(outs[0], problem.evaluate(X))


# ------------------------------------------------------------------ op semantics


def _op_zoo() -> list[Any]:
    import casadi as ca

    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    a, b, c = x[0], x[1], x[2]
    exprs = [
        a + b, a - p[0], a * b, a / b, -a, a * a, 2 * a, 1 / a, ca.sqrt(a), ca.fabs(a),
        ca.sign(a), ca.fmax(a, b), ca.fmin(a, b), ca.fmax(a, 0.5), ca.fmin(p[1], b),
        a < b, a <= b, a == b, a != b, ca.logic_not(a), ca.logic_and(a, b), ca.logic_or(a, b),
        ca.if_else(a, b, c), ca.if_else(a < b, ca.sin(a), ca.cos(b), False),
        ca.sin(a), ca.cos(a), ca.tan(a), ca.exp(a), ca.log(a), ca.log1p(a), ca.expm1(a),
        ca.atan(a), ca.asin(a), ca.acos(a), ca.sinh(a), ca.cosh(a), ca.tanh(a), ca.asinh(a),
        ca.acosh(a), ca.atanh(a), ca.erf(a), ca.atan2(a, b), a**b, a**3.0, ca.hypot(a, b),
        ca.floor(a), ca.ceil(a), ca.fmod(a, b), ca.copysign(a, b), p[0] * p[1] + ca.cos(p[0]),
        ca.sin(a) - 3 * ca.cos(a), ca.cos(a * b) / (2 + ca.sin(a * b)),  # paired as sincos
    ]  # fmt: skip
    return [ca.Function(f"f{i}", [x, p], [e]) for i, e in enumerate(exprs)]


def _zoo_points() -> tuple[np.ndarray, np.ndarray]:
    special = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 3.0, 1e-300, np.nan, np.inf, -np.inf, 700.0]
    rng = np.random.default_rng(1)
    vals = np.concatenate([special, rng.normal(0.0, 2.0, 40), rng.uniform(-1, 1, 20)])
    X = np.stack([rng.choice(vals, 200), rng.choice(vals, 200), rng.choice(vals, 200)], axis=1)
    return X, np.array([0.7, -1.3])


@pytest.mark.parametrize("width", [1, 2, 4, 8])
def test_every_translated_op_matches_casadis_virtual_machine(
    width: int, toolchain_or_skip: _compiled.Toolchain
) -> None:
    if width > toolchain_or_skip.width:
        pytest.skip(f"width {width} is not available here")
    from solvers._codegen import prelude_source

    funcs = _op_zoo()
    X, p = _zoo_points()
    # Every op is its own kernel; all of them share one translation unit (one compile).
    srcs = [kernel_source(f, width=width, name=f"k{i}") for i, f in enumerate(funcs)]
    code = prelude_source(width) + "\n".join(s.function for s in srcs)
    path, _ = _compiled._compile(code, toolchain_or_skip, width)
    out = np.empty(X.shape[0])
    for i, f in enumerate(funcs):
        k = _compiled.load_kernel(path, f"k{i}")
        k(X.ctypes.data, X.strides[0] // 8, X.strides[1] // 8, X.shape[0], p.ctypes.data,
          out.ctypes.data)  # fmt: skip
        want = np.asarray(f.map(X.shape[0])(X.T, np.tile(p[:, None], X.shape[0]))).ravel()
        with np.errstate(invalid="ignore"):
            ok = (out == want) | (np.isnan(out) & np.isnan(want))
            ok |= np.abs(out - want) <= 4e-15 * np.abs(want)  # libmvec: at most 4 ulp
        # Signed zeros too, where CasADi's result is exact.
        ok &= ~((out == 0) & (want == 0) & (np.signbit(out) != np.signbit(want)))
        assert ok.all(), (
            f"op {i} {f.sx_out(0)}: x={X[~ok][:3].tolist()} "
            f"compiled={out[~ok][:3]} casadi={want[~ok][:3]}"
        )


def test_an_untranslated_op_is_reported() -> None:
    import casadi as ca

    x = ca.SX.sym("x", 1)
    p = ca.SX.sym("p", 1)
    with pytest.raises(UnsupportedOp, match="ERFINV"):
        kernel_source(ca.Function("f", [x, p], [ca.erfinv(x)]), width=1)
    with pytest.raises(ValueError, match="width"):
        kernel_source(ca.Function("f", [x, p], [x]), width=3)


# ------------------------------------------------------------------ the SA option

BUDGET = Budget(max_evals=1760)


def _sa(problem: Any, evaluator: str, seed: int, **options: Any) -> Any:
    return solvers.minimize(
        problem, problem.start(), method="sa", budget=BUDGET, rng=seed,
        options={"evaluator": evaluator, **options},
    )  # fmt: skip


@pytest.mark.parametrize("scenario", PAPER)
def test_sa_keeps_the_contract_and_finds_what_numpy_finds(
    scenario: str, paper_problems: dict, toolchain_or_skip: Any
) -> None:
    for problem in paper_problems[scenario]:
        fast = _sa(problem, "compiled", 3)
        again = _sa(problem, "compiled", 3)
        confirmed = _sa(problem, "compiled", 3, confirm=True)
        ref = _sa(problem, "numpy", 3)
        assert fast.extra["evaluator"] == "compiled" and ref.extra["evaluator"] == "numpy"
        assert fast.success and fast.nfev == ref.nfev == 1755
        # Deterministic; the reported value is the kernel's, problem.evaluate's to rounding
        # (the result contract), and bitwise problem.evaluate's with confirm=True.
        assert fast.x.tobytes() == again.x.tobytes() and fast.fun == again.fun
        assert fast.fun == fast.extra["fun_compiled"]
        assert fast.fun == pytest.approx(float(problem.evaluate(fast.x[None, :])[0]), rel=RTOL)
        assert confirmed.x.tobytes() == fast.x.tobytes()
        assert confirmed.fun == float(problem.evaluate(fast.x[None, :])[0])
        assert confirmed.extra["fun_compiled"] == fast.fun
        # The same search: here rounding-level differences in J change no decision, so x is
        # bitwise numpy's and fun equal to its (batch) value to rounding. A decision could in
        # principle flip on a near-tie on another CPU, so the check is on what matters.
        lo, hi = problem.bounds
        np.testing.assert_allclose(fast.x, ref.x, rtol=0.0, atol=1e-6 * float(np.max(hi - lo)))
        assert fast.fun == pytest.approx(ref.fun, rel=1e-9)


@pytest.mark.parametrize("budget", [BUDGET, Budget(max_evals=1000), Budget(max_iters=5)])
def test_sa_direct_kernel_loop_is_bitwise_the_evaluate_loop(
    budget: Budget, paper_problems: dict, toolchain_or_skip: Any
) -> None:
    # The one-chain hot loop runs its levels in the kernel's C loop; through the bound kernel
    # on buffers of its own (the Python loop a time budget takes), through the compiled
    # evaluate instead, and through the vectorised-chains loop, every proposal, value and
    # decision is the same: the results are bitwise equal (a truncated last level included:
    # 1000 = 7 x 135 + 55).
    from solvers.sa import SAOptions, _anneal

    o = SAOptions()
    timed = dataclasses.replace(budget, max_time_s=1e6)  # never binds
    for scenario in ("paper-s2", "paper-s4"):
        for problem in paper_problems[scenario]:
            lo, hi = problem.bounds
            x0 = problem.start()
            runs = [
                _anneal(problem, x0, lo, hi, b, np.random.default_rng(7), o,
                        vector_chains=vc, direct_kernel=dk)
                for b, vc, dk in ((budget, False, True), (timed, False, True),
                                  (budget, False, False), (budget, True, True))
            ]  # fmt: skip
            fast = runs[0]
            assert fast.extra["evaluator"] == "compiled"

            def stats(r: Any) -> dict:  # the solve that built the kernel also says what it cost
                return {k: v for k, v in r.extra.items() if k not in ("compile_s", "build_s")}

            for other in runs[1:]:
                assert fast.x.tobytes() == other.x.tobytes()
                assert (fast.fun, fast.nfev, fast.nit, fast.status, stats(fast)) == (
                    other.fun, other.nfev, other.nit, other.status, stats(other),
                )  # fmt: skip


@pytest.mark.parametrize("proposal", ["uniform", "normal"])
def test_sa_c_levels_are_bitwise_the_python_loop_across_blocks(
    proposal: str, paper_problems: dict, toolchain_or_skip: Any, monkeypatch: Any
) -> None:
    # The C level loop forms the proposal steps from the block's raw draws; with one level per
    # block of random numbers (a small _BLOCK_NUMBERS) and a random start too, it still makes
    # the Python loop's every decision.
    import solvers.sa as sa

    problem = paper_problems["paper-s4"][0]
    lo, hi = problem.bounds
    x0 = problem.start()
    o = sa.SAOptions(proposal=proposal, start="random")  # type: ignore[arg-type]
    for blocks in (sa._BLOCK_NUMBERS, 500):
        monkeypatch.setattr(sa, "_BLOCK_NUMBERS", blocks)
        for budget in (Budget(max_evals=1760), Budget(max_evals=777)):
            runs = [
                sa._anneal(problem, x0, lo, hi, b, np.random.default_rng(3), o, vector_chains=False)
                for b in (budget, dataclasses.replace(budget, max_time_s=1e6))
            ]
            assert runs[0].x.tobytes() == runs[1].x.tobytes()
            assert (runs[0].fun, runs[0].nit, runs[0].nfev, runs[0].extra["n_calls"]) == (
                runs[1].fun, runs[1].nit, runs[1].nfev, runs[1].extra["n_calls"],
            )  # fmt: skip
            for key in ("acceptance_rate", "uphill_acceptance_rate", "fun_compiled"):
                assert runs[0].extra[key] == runs[1].extra[key]


def test_without_confirmation_fun_is_the_kernels_value(paper_problems: dict, toolchain_or_skip):
    problem = paper_problems["paper-s4"][0]
    fast = solvers.minimize(
        problem, problem.start(), method="sa", budget=BUDGET, rng=3, options={"confirm": False}
    )
    ref = _sa(problem, "compiled", 3, confirm=True)
    assert fast.x.tobytes() == ref.x.tobytes() and fast.fun == ref.extra["fun_compiled"]
    assert fast.fun == fast.extra["fun_compiled"]
    assert fast.fun == pytest.approx(float(problem.evaluate(fast.x[None, :])[0]), rel=RTOL)


def test_a_failed_confirmation_is_a_failed_result(paper_problems: dict, toolchain_or_skip: Any):
    # The search is compiled; the confirming problem.evaluate at the best point sees NaN
    # (patched on the instance, so the problem still passes as a stock AvoidanceProblem).
    problem = paper_problems["paper-s5"][1]
    orig = problem.evaluate

    def evaluate(X: np.ndarray) -> np.ndarray:
        out = orig(X)
        return np.full_like(out, np.nan) if X.shape[0] == 1 else out

    problem.evaluate = evaluate  # type: ignore[method-assign]
    try:
        bad = _sa(problem, "compiled", 0, confirm=True)
    finally:
        del problem.evaluate
    assert not bad.success and bad.status == STATUS_FAILED
    assert "compiled cost gave" in bad.message and bad.extra["evaluator"] == "compiled"
    assert math.isfinite(bad.fun) and bad.fun == bad.extra["fun_compiled"]


@pytest.mark.parametrize(
    ("setup", "reason"),
    [
        ({"AUVOA_COMPILE": "0"}, "disabled by AUVOA_COMPILE"),
        ({"AUVOA_CC": "/bin/false"}, "does not run"),
        ({"AUVOA_CC": "no-such-compiler-auvoa"}, "no C compiler found"),
    ],
)
def test_no_compiler_falls_back_to_numpy_with_the_reason(
    setup: dict, reason: str, paper_problems: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    for k, v in setup.items():
        monkeypatch.setenv(k, v)
    _compiled.clear_cache()
    problem = paper_problems["paper-s3"][0]
    try:
        res = _sa(problem, "compiled", 5)
        ref = _sa(problem, "numpy", 5)
    finally:
        monkeypatch.undo()
        _compiled.clear_cache()
    assert res.extra["evaluator"] == "numpy" and reason in res.extra["evaluator_fallback"]
    assert "fun_compiled" not in res.extra
    assert (res.x.tobytes(), res.fun, res.nfev) == (ref.x.tobytes(), ref.fun, ref.nfev)
    fn, info = compiled_evaluator(Himmelblau())
    assert fn is None and "not a toolkit.cost.AvoidanceProblem" in info["evaluator_fallback"]


def test_a_failing_compiler_is_tried_once_and_reported(
    paper_problems: dict, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    cc = tmp_path / "fakecc"
    log = tmp_path / "calls"
    cc.write_text(
        "#!/bin/sh\n"
        'if [ "$1" = "--version" ]; then echo fakecc 1.0; exit 0; fi\n'
        f'echo run >> "{log}"; echo "kernel.c:1: error: no" >&2; exit 1\n'
    )
    cc.chmod(0o755)
    monkeypatch.setenv("AUVOA_CC", str(cc))
    monkeypatch.setenv("AUVOA_CACHE_DIR", str(tmp_path / "cache"))
    _compiled.clear_cache()
    try:
        problem = paper_problems["paper-s1"][1]
        first = _sa(problem, "compiled", 0)
        second = _sa(paper_problems["paper-s1"][2], "compiled", 0)
    finally:
        monkeypatch.undo()
        _compiled.clear_cache()
    why = first.extra["evaluator_fallback"]
    assert first.extra["evaluator"] == "numpy" and "fakecc failed" in why and "error: no" in why
    assert second.extra["evaluator_fallback"] == why and first.success
    width = _toolchain._native_width()
    assert len(log.read_text().split()) == (1 if width == 1 else 2)  # vector, then scalar C


def test_an_uncreatable_cache_directory_falls_back_to_a_private_temporary_one(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("AUVOA_CACHE_DIR", str(blocker / "cache"))
    path = _compiled.cache_dir()
    assert path.is_dir() and blocker not in path.parents
    assert (path.stat().st_mode & 0o777) == 0o700 and path.name != "auvoa-kernels"
    assert _compiled.cache_dir() == path  # one per process, not one per kernel


def test_other_problems_keep_their_own_evaluate(paper_problems: dict) -> None:
    class Doubled(AvoidanceProblem):
        def evaluate(self, X: np.ndarray) -> np.ndarray:
            return 2.0 * super().evaluate(X)

    p = paper_problems["paper-s1"][0]
    doubled = Doubled(p.context, p.cost, p.decision)
    with pytest.raises(CompileUnavailable, match="overrides evaluate"):
        kernel_for(doubled)
    res = _sa(doubled, "compiled", 1)
    assert res.extra["evaluator"] == "numpy" and "overrides" in res.extra["evaluator_fallback"]
    h = solvers.minimize(Himmelblau(), np.zeros(2), rng=2)
    assert h.extra["evaluator"] == "numpy" and h.success
    with pytest.raises(ValueError, match="evaluator"):
        solvers.SAOptions(evaluator="numba")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="confirm"):
        solvers.SAOptions(confirm="yes")  # type: ignore[arg-type]


# ------------------------------------------------------------------ the caches

_CHILD = """
import json, sys
from studies.bench.planner import situation
from solvers._compiled import kernel_for
planner, _ = situation({m}, 5, solver_options={{"evaluator": "numpy"}})
k = kernel_for(planner.last_problem)
x = planner.last_problem.start()[None, :]
print(json.dumps({{"compile_s": k.compile_s, "path": str(k.path),
                  "J": float(k(x, k.pack(planner.last_problem))[0])}}))
"""


def _children(m: int, n: int, cache: Path) -> list[dict]:
    import json

    env = {**os.environ, "AUVOA_CACHE_DIR": str(cache)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CHILD.format(m=m)],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(n)
    ]
    outs = []
    for pr in procs:
        out, err = pr.communicate(timeout=300)
        assert pr.returncode == 0, err[-2000:]
        outs.append(json.loads(out.strip().splitlines()[-1]))
    return outs


def test_processes_compiling_at_once_share_the_disk_cache(
    tmp_path: Path, toolchain_or_skip: Any
) -> None:
    first = _children(3, 2, tmp_path)  # two processes, empty cache, the same kernel
    assert len({o["path"] for o in first}) == 1 and len({o["J"] for o in first}) == 1
    files = sorted(p.name for p in tmp_path.iterdir())
    so = Path(first[0]["path"]).name
    # One cost kernel, no temporary left; beside it the planner step's own kernels (the SCD
    # arithmetic, toolkit.collision._scd_kernel), each signed, once.
    others = sorted(set(files) - {so, so + ".mac", "signing.key"})
    assert {so, so + ".mac", "signing.key"} <= set(files), files
    assert len(others) % 2 == 0 and all(
        a.endswith(".so") and b == a + ".mac" for a, b in zip(others[::2], others[1::2])
    ), files
    (later,) = _children(3, 1, tmp_path)
    assert later["compile_s"] == 0.0 and later["J"] == first[0]["J"]  # loaded, not compiled


def test_a_damaged_cached_kernel_is_built_again(tmp_path: Path, toolchain_or_skip: Any) -> None:
    (first,) = _children(3, 1, tmp_path)
    path = Path(first["path"])
    bad = tmp_path / "damaged"
    bad.write_bytes(b"not a shared object")
    os.replace(bad, path)  # a new file under the cached name (never rewritten in place)
    (again,) = _children(3, 1, tmp_path)
    assert again["path"] == first["path"] and again["compile_s"] > 0.0
    assert again["J"] == first["J"] and path.read_bytes()[:4] == b"\x7fELF"


def test_the_compiler_runs_once_per_structure(
    paper_problems: dict, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, toolchain_or_skip: Any
) -> None:
    monkeypatch.setenv("AUVOA_CACHE_DIR", str(tmp_path))
    _compiled.clear_cache()
    calls = []
    real = subprocess.run

    def counting(cmd: Any, *a: Any, **kw: Any) -> Any:
        if "-shared" in cmd:
            calls.append(cmd)
        return real(cmd, *a, **kw)

    monkeypatch.setattr(_kernel_cache.subprocess, "run", counting)
    try:
        problems = paper_problems["paper-s2"]
        ks = [kernel_for(p) for p in problems]  # three steps of one episode: one structure
        assert len(calls) == 1 and all(k is ks[0] for k in ks) and ks[0].compile_s > 0.0
        for p in problems:
            _sa(p, "compiled", 0)
        assert len(calls) == 1
        _compiled.clear_cache()  # a new process: the disk cache answers
        assert kernel_for(problems[0]).compile_s == 0.0 and len(calls) == 1
    finally:
        monkeypatch.undo()
        _compiled.clear_cache()


def test_non_finite_step_data_is_evaluated_by_numpy(paper_problems: dict, toolchain_or_skip: Any):
    # The kernel's fmin/fmax would turn a NaN radius into a finite value; numpy propagates it,
    # so a step with non-finite data runs on problem.evaluate and the solve fails, as it should.
    from solvers.testing import with_nan_data

    problem = with_nan_data(paper_problems["paper-s4"][0], "radius")
    res = _sa(problem, "compiled", 0)
    assert res.extra["evaluator"] == "numpy" and "non-finite" in res.extra["evaluator_fallback"]
    assert not res.success and res.status == STATUS_FAILED
    with pytest.raises(_compiled.CompileUnavailable, match="non-finite"):
        _compiled.compiled_problem(problem)
