"""Compiled batch evaluation of the SAPF cost (Eq. 20-22): the same cost, as native code.

:meth:`toolkit.cost.AvoidanceProblem.evaluate` runs the cost's term code on numpy arrays: about
70 small numpy calls per batch, ~100 us for one SA level of ``(135, 4)`` on this machine, which
is most of a planner step. This module evaluates the *same* expression graph as native code:

1. :meth:`toolkit.cost.AvoidanceProblem.compile` gives the problem's compiled cost: the
   cost's own parameterisation and terms run on a context whose data fields are CasADi
   symbols, built once per problem *structure*, ``J(x, p)`` with the step's numbers and the
   weights in ``p`` (so a new weight is a new ``p``, never a new kernel).
2. :func:`solvers._codegen.kernel_source` translates the SX algorithm of ``J(x, p)`` into a C
   kernel over a batch of rows, eight rows per AVX-512 vector (four with AVX2, two with SSE2;
   scalar C elsewhere), elementary functions from glibc's libmvec.
3. The C compiler builds a shared object once per *machine*, into a **private** cache
   directory (:func:`cache_dir`: ``$AUVOA_CACHE_DIR``, else ``$XDG_CACHE_HOME/auvoa/kernels``,
   else ``~/.cache/auvoa/kernels``; created 0700; a directory that is not this user's, is open
   to group or others, or is a symbolic link is refused, and compilation then falls back to
   numpy with that reason). The file is named by a SHA-256 of the source, the compiler's
   version and the flags, signed with an HMAC-SHA256 under a per-cache key (``signing.key``,
   0600), and written by atomic renames, so concurrent processes (sweep workers) never see a
   partial file and at worst compile the same kernel twice. Only a file whose signature
   verifies is loaded (:func:`load_kernel`: the checked descriptor itself is loaded); any other
   file under the name is built again over. The cache is capped at :data:`CACHE_MAX_BYTES`
   (least recently used kernels removed after a build). In-process, kernels are kept per
   structure.
4. Each call passes the step's ``p`` (``problem.parameters()``) and a pointer to ``X`` with
   its strides (no copy, no CasADi ``DM`` conversion) through :mod:`ctypes`.

Compilation is synchronous (deterministic: the first step of a new structure on a machine
waits for the compiler, ~0.25 s for M = 3, N = 5, ~3 s for M = 50, N = 20; later processes load
the cached file in ~20 ms). When no compiler works, the cost has an op without translation, or the
problem is not an :class:`~toolkit.cost.AvoidanceProblem` with its stock ``evaluate``,
:func:`compiled_evaluator` says why and the caller keeps ``problem.evaluate``. Set
``AUVOA_COMPILE=0`` to disable compilation; ``AUVOA_COMPILE_WIDTH`` = 1, 2, 4 or 8 forces the
SIMD width (tests), ``AUVOA_CC`` (else ``CC``) the compiler.

Values agree with ``problem.evaluate`` to rounding (~1e-15 relative: the operations are the
same, their order and the elementary-function implementations are not); a row's value does
not depend on the other rows of the batch, and a kernel is deterministic.

This module is the adapter (kernels per structure, :class:`CompiledProblem`); its parts are
:mod:`toolkit.native._toolchain` (step 3's compiler and width), :mod:`toolkit.native._kernel_cache` (the
signed cache of step 3, security code) and :mod:`solvers._ffi` (step 4's loading). Code outside
``solvers`` uses the public :mod:`solvers.kernels`.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, cast

import numpy as np

from toolkit.native import _toolchain
from toolkit.native._kernel_cache import CACHE_MAX_BYTES, _compile, cache_dir
from toolkit.native._toolchain import CompileUnavailable, Toolchain, toolchain
from toolkit.optim import FloatArray, Problem, StructuredProblem

from ._codegen import UnsupportedOp, kernel_source
from ._ffi import load_anneal, load_kernel, loaded_libraries

__all__ = [
    "CACHE_MAX_BYTES",
    "CompileUnavailable",
    "CompiledProblem",
    "Kernel",
    "Toolchain",
    "cache_dir",
    "clear_cache",
    "compiled_evaluator",
    "compiled_problem",
    "cost_function",
    "kernel_counts",
    "kernel_for",
    "load_kernel",
    "loaded_libraries",
    "toolchain",
]

#: Kernels kept per process (least recently used evicted).
_CACHE_SIZE = 64


class Kernel:
    """A loaded batch kernel of one problem structure.

    ``kernel(X, p)`` evaluates ``J`` at each row of ``X`` (B, d) with parameters ``p`` (n_p,) in
    :attr:`layout` order, and returns a new (B,) array; the kernel itself keeps no state, so
    calls from several threads are safe.

    Attributes
    ----------
    key : tuple
        The structure key it was built for (``problem.structure_key``).
    dim : int
        Decision dimension ``d``.
    width : int
        SIMD lanes of the kernel.
    path : pathlib.Path
        The shared object.
    compile_s : float
        Seconds spent in the compiler for it in this process (0.0: loaded from the cache).
    build_s : float
        Seconds from the problem to a loaded kernel (graph, source, compile or load).
    n_row, n_segments : int
        Statements per row and segment functions of the generated code.
    reported : bool
        Whether :func:`compiled_evaluator` has already reported ``compile_s``/``build_s``.
    """

    def __init__(
        self, key: Hashable, dim: int, width: int, path: Path, compile_s: float,
        build_s: float, n_row: int, n_segments: int,
    ) -> None:  # fmt: skip
        self.key = key
        self.dim = dim
        self.width = width
        self.path = path
        self.compile_s = compile_s
        self.build_s = build_s
        self.n_row = n_row
        self.n_segments = n_segments
        self.reported = False
        self._fn = load_kernel(path)
        self._anneal = load_anneal(path)
        _COUNTS["kernels_loaded"] += 1
        if compile_s > 0.0:
            _COUNTS["kernels_compiled"] += 1

    @staticmethod
    def pack(problem: Problem) -> FloatArray:
        """The kernel's parameter vector of ``problem``: ``problem.parameters()``."""
        return cast(StructuredProblem, problem).parameters()

    def __call__(self, X: FloatArray, p: FloatArray) -> FloatArray:
        """``J`` at each row of ``X`` (B, d), parameters ``p`` (n_p,) float64 contiguous."""
        out = np.empty(np.shape(X)[0] if np.ndim(X) == 2 else 0)
        self.run(X, p.ctypes.data, out)
        return out

    def run(self, X: FloatArray, p_address: int, out: FloatArray) -> None:
        """Write ``J`` of each row of ``X`` (B, d) into ``out[:B]`` (float64, contiguous).

        ``p_address`` is the address of the parameter vector (``p.ctypes.data``), which the
        caller keeps alive.
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"compiled evaluate: X must have shape (B, {self.dim}), got {X.shape}")
        B = X.shape[0]
        if B == 0:
            return
        if out.shape[0] < B or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"compiled evaluate: out must be float64 (>= {B},), got {out.shape}")
        rs, cs = X.strides
        if rs % 8 or cs % 8:
            X = np.ascontiguousarray(X)
            rs, cs = X.strides
        self._fn(X.ctypes.data, rs // 8, cs // 8, B, p_address, out.ctypes.data)


_LOCK = threading.Lock()
_KERNELS: OrderedDict[Hashable, Kernel] = OrderedDict()
_FAILED: dict[Hashable, str] = {}
_VECTOR_BROKEN: dict[tuple[str, int], str] = {}
#: Kernels loaded (compiled, or from the disk cache) and compiled in this process.
_COUNTS = {"kernels_compiled": 0, "kernels_loaded": 0}


def kernel_counts() -> dict[str, int]:
    """``{"kernels_compiled": n, "kernels_loaded": n}`` in this process so far (monotone)."""
    return dict(_COUNTS)


def _stock_problem(problem: Problem) -> str | None:
    """``None`` if ``problem`` is an AvoidanceProblem evaluated by the stock numpy code."""
    from toolkit.cost import AvoidanceProblem

    if not isinstance(problem, AvoidanceProblem):
        return f"problem is a {type(problem).__name__}, not a toolkit.cost.AvoidanceProblem"
    if type(problem).evaluate is not AvoidanceProblem.evaluate:
        return f"{type(problem).__name__} overrides evaluate (the compiled cost would differ)"
    return None


def kernel_for(problem: Problem) -> Kernel:
    """The compiled kernel of ``problem``'s structure (built, or loaded from the caches).

    Raises
    ------
    CompileUnavailable
        With the reason when there is none (the reason is remembered per structure).
    """
    why = _stock_problem(problem)
    if why:
        raise CompileUnavailable(why)
    tc = toolchain()
    key = (cast(StructuredProblem, problem).structure_key, tc)  # an AvoidanceProblem (above)
    k = _KERNELS.get(key)
    if k is not None:
        return k
    with _LOCK:
        k = _KERNELS.get(key)
        if k is not None:
            _KERNELS.move_to_end(key)
            return k
        if key in _FAILED:
            raise CompileUnavailable(_FAILED[key])
        try:
            k = _build(problem, tc)
        except CompileUnavailable as exc:
            _FAILED[key] = str(exc)
            raise
        _KERNELS[key] = k
        while len(_KERNELS) > _CACHE_SIZE:
            _KERNELS.popitem(last=False)
        return k


def cost_function(problem: Problem) -> tuple[Any, int]:
    """The CasADi function ``J(x, p)`` the kernel of ``problem``'s structure translates (``p``:
    ``problem.parameters()``), and the decision dimension. For comparisons with CasADi's own
    evaluation and code generation of the same cost (``studies.bench.cost``)."""
    import casadi as ca

    graph = cast(StructuredProblem, problem).compile()
    # Terms rebuild some subexpressions (e.g. the wrapped first heading change of the rollout
    # and of the heading term); CSE merges them: ~13 % fewer statements, the same values.
    fn = ca.Function("J", [graph.x, graph.p], [ca.cse(graph.expr())])
    return fn, int(graph.dim)


def _build(problem: Problem, tc: Toolchain) -> Kernel:
    t0 = time.perf_counter()
    try:
        import casadi  # noqa: F401
    except ImportError as exc:  # pragma: no cover - casadi is a hard dependency
        raise CompileUnavailable(f"casadi is not importable: {exc}") from exc
    graph = cast(StructuredProblem, problem).compile()
    s = graph.key
    fn, dim = cost_function(problem)
    cache_dir()  # a refused cache directory is the reason, not a broken vector ISA
    widths = [tc.width] if tc.width == 1 else [tc.width, 1]
    errors = []
    for width in widths:
        if (tc.cc, width) in _VECTOR_BROKEN:
            errors.append(_VECTOR_BROKEN[(tc.cc, width)])
            continue
        try:
            src = kernel_source(fn, width=width)
        except UnsupportedOp as exc:
            raise CompileUnavailable(str(exc)) from exc
        try:
            path, compile_s = _compile(src.code, tc, width)
            try:
                return Kernel(
                    s, dim, width, path, compile_s, time.perf_counter() - t0,
                    src.n_row, src.n_segments,
                )  # fmt: skip
            except (OSError, CompileUnavailable):
                if compile_s:
                    raise
                path.unlink(missing_ok=True)  # a damaged cached file: build it again, once
                path, compile_s = _compile(src.code, tc, width)
                return Kernel(
                    s, dim, width, path, compile_s, time.perf_counter() - t0,
                    src.n_row, src.n_segments,
                )  # fmt: skip
        except CompileUnavailable as exc:
            errors.append(str(exc))
            if width > 1:  # e.g. no libmvec: remember, and use portable scalar C from now on
                _VECTOR_BROKEN[(tc.cc, width)] = str(exc)
        except OSError as exc:  # the shared object does not load
            errors.append(f"cannot load the compiled kernel: {exc}")
    raise CompileUnavailable("; ".join(errors))


class CompiledProblem:
    """An avoidance problem whose ``evaluate`` is the compiled kernel.

    Satisfies :class:`toolkit.optim.Problem`; every other attribute (``context``, ``cost``,
    ``start``, ``command`` ...) is the wrapped problem's. ``evaluate`` reuses one output
    buffer, so one instance must not be evaluated from two threads at once (the SA builds one
    per solve).

    Attributes
    ----------
    problem : AvoidanceProblem
        The wrapped problem.
    kernel : Kernel
        Its structure's kernel.
    parameters : ndarray, shape (n_p,)
        The step's data, packed for the kernel.
    """

    def __init__(self, problem: Problem, kernel: Kernel) -> None:
        self.problem = problem
        self.kernel = kernel
        self.parameters = kernel.pack(problem)
        if np.count_nonzero(np.isfinite(self.parameters)) != self.parameters.size:
            # C's fmin/fmax (CasADi's) drop a NaN that numpy's minimum/maximum propagate: a
            # corrupted step's data would get a finite kernel value where problem.evaluate
            # gives NaN (and the solve fails, as it should). Such a step runs on numpy.
            raise CompileUnavailable(
                "the step's data (the cost's parameters) has non-finite values: evaluated "
                "with problem.evaluate, which propagates them"
            )
        self._p_address = self.parameters.ctypes.data
        self._buf = np.empty(0)
        self._buf_address = 0

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        return self.problem.bounds

    def evaluate(self, X: FloatArray) -> FloatArray:
        """Objective of each row of ``X`` (B, d) -> (B,), compiled."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.kernel.dim:
            raise ValueError(
                f"compiled evaluate: X must have shape (B, {self.kernel.dim}), got {X.shape}"
            )
        B = X.shape[0]
        if B == 0:
            return np.empty(0)
        if self._buf.shape[0] < B:
            self._buf = np.empty(B)
            self._buf_address = self._buf.ctypes.data
        rs, cs = X.strides
        if rs % 8 or cs % 8:
            X = np.ascontiguousarray(X)
            rs, cs = X.strides
        # The hot path of the SA: addresses of p and of the output buffer are kept.
        self.kernel._fn(X.ctypes.data, rs // 8, cs // 8, B, self._p_address, self._buf_address)
        return self._buf[:B].copy()

    def bound_kernel(self) -> Callable[[int, int, int, int, int], int]:
        """The kernel with this problem's parameters bound, for callers that own fixed buffers.

        ``run(X_address, rs, cs, B, out_address)`` writes ``J`` of the ``B`` rows of the
        float64 matrix at ``X_address`` (row and column strides ``rs``, ``cs`` in elements)
        into the ``B`` float64 at ``out_address``: :meth:`evaluate` without its checks, its
        allocations and its copy (the SA's hot loop, :mod:`solvers.sa`). The caller keeps both
        buffers alive and sized; the values are :meth:`evaluate`'s, bit for bit.
        """
        fn, p_address = self.kernel._fn, self._p_address
        return lambda x, rs, cs, b, out: fn(x, rs, cs, b, p_address, out)

    def bound_anneal(self) -> Callable[..., int]:
        """The kernel's SA level loop (:func:`load_anneal`) with this problem's parameters
        bound: ``run(raw, scale, offset, zero_first, thr, lo, hi, d, L, n_levels, props, buf,
        vals, cur, xbest, state)``, arrays by address (:func:`solvers.sa._levels_in_c` owns
        them)."""
        fn, p_address = self.kernel._anneal, self._p_address

        def run(*args: float) -> int:  # p goes after the sizes, before the buffers
            return int(fn(*args[:11], p_address, *args[11:]))

        return run

    def __getattr__(self, name: str) -> Any:
        return getattr(self.problem, name)


def compiled_problem(problem: Problem) -> CompiledProblem:
    """``problem`` with a compiled ``evaluate`` (for any population solver).

    Raises
    ------
    CompileUnavailable
        With the reason, when there is no compiled evaluation for it.
    """
    return CompiledProblem(problem, kernel_for(problem))


def compiled_evaluator(
    problem: Problem,
) -> tuple[Callable[[FloatArray], FloatArray] | None, dict[str, Any]]:
    """The compiled ``evaluate`` of ``problem`` and what to record, or ``None`` and why.

    Returns
    -------
    evaluate : callable or None
        ``X (B, d) -> (B,)``; ``None`` when there is no compiled evaluation.
    info : dict
        ``{"evaluator": "compiled", "simd_width": W, "compile_s": ...}`` (``compile_s`` only on
        the call that compiled), or ``{"evaluator": "numpy", "evaluator_fallback": reason}``.
    """
    try:
        cp = compiled_problem(problem)
    except CompileUnavailable as exc:
        return None, {"evaluator": "numpy", "evaluator_fallback": str(exc)}
    k = cp.kernel
    info: dict[str, Any] = {"evaluator": "compiled", "simd_width": k.width}
    if not k.reported:  # the solve that built (or loaded) the kernel says what it cost
        with _LOCK:  # once, also when solves in several threads meet the kernel together
            first = not k.reported
            k.reported = True
        if first:
            info["compile_s"] = k.compile_s
            info["build_s"] = k.build_s
    return cp.evaluate, info


def clear_cache() -> None:
    """Forget the in-process kernels and failures (the disk cache is kept)."""
    with _LOCK:
        _KERNELS.clear()
        _FAILED.clear()
        _VECTOR_BROKEN.clear()
    _toolchain.forget()
