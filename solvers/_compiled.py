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
3. The C compiler builds a shared object once per *machine*: the file is cached under
   ``~/.cache/auvoa/compiled`` (``$AUVOA_CACHE_DIR``, else ``$XDG_CACHE_HOME/auvoa/compiled``),
   named by a SHA-256 of the source, the compiler's version and the flags, and written by an
   atomic rename, so concurrent processes (sweep workers) never see a partial file and at
   worst compile the same kernel twice. In-process, kernels are kept per structure.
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
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.optim import FloatArray, Problem

from ._codegen import KERNEL_NAME, UnsupportedOp, kernel_source

__all__ = [
    "CompileUnavailable",
    "CompiledProblem",
    "Kernel",
    "Toolchain",
    "cache_dir",
    "clear_cache",
    "compiled_evaluator",
    "compiled_problem",
    "kernel_for",
    "load_kernel",
    "toolchain",
]

#: Kernels kept per process (least recently used evicted).
_CACHE_SIZE = 64
_BASE_FLAGS = (
    "-shared", "-fPIC", "-O2",
    # errno and FP-exception flags are never read: dropping them lets sqrt inline and selects
    # be branch-free; neither changes a value. No contraction into FMA: the same rounding on
    # every ISA.
    "-fno-math-errno", "-fno-trapping-math", "-ffp-contract=off",
    "-Wl,-z,defs",  # a missing libmvec symbol fails at link time, not at load time
)  # fmt: skip
_ISA_FLAGS = {1: (), 2: (), 4: ("-mavx2", "-mfma"), 8: ("-mavx512f", "-mavx512dq", "-mfma")}
_COMPILE_TIMEOUT_S = 300.0


class CompileUnavailable(RuntimeError):
    """No compiled evaluation for this problem; the message says why."""


@dataclass(frozen=True)
class Toolchain:
    """The C compiler and the SIMD width kernels are built for.

    Attributes
    ----------
    cc : str
        Compiler executable.
    version : str
        First line of ``cc --version`` (part of the cache key).
    width : int
        SIMD lanes: 8 (AVX-512F), 4 (AVX2), 2 (SSE2) or 1 (portable scalar C): the widest
        this CPU runs, unless ``AUVOA_COMPILE_WIDTH`` asks for less.
    """

    cc: str
    version: str
    width: int

    def flags(self, width: int | None = None) -> tuple[str, ...]:
        """Compiler flags for kernels of ``width`` (default: the toolchain's)."""
        return _BASE_FLAGS + _ISA_FLAGS[self.width if width is None else width]

    @staticmethod
    def libs(width: int) -> tuple[str, ...]:
        return ("-lmvec", "-lm") if width > 1 else ("-lm",)


def _enabled() -> str | None:
    """``None`` when compilation is allowed, else the reason it is not."""
    if os.environ.get("AUVOA_COMPILE", "1").strip().lower() in ("0", "no", "false", "off"):
        return "compilation disabled by AUVOA_COMPILE"
    return None


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _native_width() -> int:
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return 1
    flags = _cpu_flags()
    if {"avx512f", "avx512dq", "fma"} <= flags:
        return 8
    return 4 if {"avx2", "fma"} <= flags else 2


@cache
def _toolchain(cc_env: str | None, width_env: str | None) -> Toolchain | str:
    names = [cc_env] if cc_env else ["gcc", "cc", "clang"]
    cc = next((p for p in (shutil.which(n) for n in names) if p), None)
    if cc is None:
        return f"no C compiler found (tried {', '.join(names)})"
    try:
        out = subprocess.run(
            [cc, "--version"], capture_output=True, text=True, timeout=30, check=True
        ).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        return f"C compiler {cc!r} does not run: {exc}"
    native = _native_width()
    if width_env:
        if width_env not in ("1", "2", "4", "8"):
            return f"AUVOA_COMPILE_WIDTH must be 1, 2, 4 or 8, got {width_env!r}"
        width = int(width_env)
        if width > native:
            return f"AUVOA_COMPILE_WIDTH={width} needs a CPU this one is not (native {native})"
    else:
        width = native
    return Toolchain(cc=cc, version=(out.splitlines() or ["?"])[0].strip(), width=width)


def toolchain() -> Toolchain:
    """The compiler and SIMD width for kernels (found once per process: the environment
    variables are read on the first call after import or :func:`clear_cache`).

    Raises
    ------
    CompileUnavailable
        Compilation disabled, or no working C compiler.
    """
    global _TOOLCHAIN
    tc = _TOOLCHAIN
    if tc is None:
        why = _enabled()
        if why:
            tc = why
        else:
            cc_env = os.environ.get("AUVOA_CC") or os.environ.get("CC")
            tc = _toolchain(cc_env, os.environ.get("AUVOA_COMPILE_WIDTH"))
        _TOOLCHAIN = tc
    if isinstance(tc, str):
        raise CompileUnavailable(tc)
    return tc


#: The answer of :func:`toolchain`, read once from the environment (:func:`clear_cache` forgets).
_TOOLCHAIN: Toolchain | str | None = None


def cache_dir() -> Path:
    """Directory of the compiled kernels (created if missing).

    ``$AUVOA_CACHE_DIR``, else ``$XDG_CACHE_HOME/auvoa/compiled``, else
    ``~/.cache/auvoa/compiled``; if that cannot be created (read-only home), a directory
    under the system's temporary directory.
    """
    env = os.environ.get("AUVOA_CACHE_DIR")
    if env:
        path = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "auvoa" / "compiled"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        uid = getattr(os, "getuid", lambda: 0)()
        path = Path(tempfile.gettempdir()) / f"auvoa-compiled-{uid}"
        path.mkdir(parents=True, exist_ok=True)
    return path


def _compile(code: str, tc: Toolchain, width: int) -> tuple[Path, float]:
    """The shared object of ``code`` (cached on disk); returns ``(path, compile seconds)``.

    The compile seconds are 0.0 when the file was already in the cache.
    """
    flags, libs = tc.flags(width), tc.libs(width)
    key = "\0".join((code, tc.version, " ".join(flags), " ".join(libs)))
    digest = hashlib.sha256(key.encode()).hexdigest()[:40]
    try:
        directory = cache_dir()
        so = directory / f"cost-{digest}.so"
        if so.exists():
            return so, 0.0
        return so, _build_file(code, tc, width, so)
    except OSError as exc:
        raise CompileUnavailable(f"cannot write the kernel to the cache: {exc}") from exc


def _build_file(code: str, tc: Toolchain, width: int, so: Path) -> float:
    """Compile ``code`` into ``so`` (atomically); returns the seconds spent."""
    flags, libs = tc.flags(width), tc.libs(width)
    directory = so.parent
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="auvoa-cc-") as work:
        src = Path(work) / "kernel.c"
        src.write_text(code)
        # Built next to its final name (same file system), then renamed atomically: a file
        # is never rewritten in place, which would break processes that have it mapped.
        fd, tmp_name = tempfile.mkstemp(prefix=f".{so.name}.", suffix=".tmp", dir=directory)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            try:
                proc = subprocess.run(
                    [tc.cc, *flags, "-o", str(tmp), str(src), *libs],
                    capture_output=True,
                    text=True,
                    timeout=_COMPILE_TIMEOUT_S,
                )
            except subprocess.TimeoutExpired as exc:
                name = Path(tc.cc).name
                raise CompileUnavailable(f"{name} timed out after {exc.timeout} s") from exc
            except OSError as exc:
                raise CompileUnavailable(f"cannot run {tc.cc!r}: {exc}") from exc
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
                raise CompileUnavailable(
                    f"{Path(tc.cc).name} failed (width {width}): {' | '.join(tail)[:400]}"
                )
            os.chmod(tmp, 0o755)
            os.replace(tmp, so)
        finally:
            if tmp.exists():
                tmp.unlink()
    return time.perf_counter() - t0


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
        _COUNTS["kernels_loaded"] += 1
        if compile_s > 0.0:
            _COUNTS["kernels_compiled"] += 1

    @staticmethod
    def pack(problem: Problem) -> FloatArray:
        """The kernel's parameter vector of ``problem``: ``problem.parameters()``."""
        return problem.parameters()  # type: ignore[attr-defined]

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


def load_kernel(path: Path, symbol: str = KERNEL_NAME) -> Any:
    """The kernel function ``symbol`` of the shared object ``path``, as a ctypes function
    ``(X, rs, cs, B, p, out)`` taking addresses and element strides.

    Raises
    ------
    OSError
        If the file does not load; ``AttributeError`` if it has no ``symbol``.
    """
    fn = getattr(ctypes.CDLL(str(path)), symbol)
    fn.restype = ctypes.c_int
    fn.argtypes = (
        ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_ssize_t, ctypes.c_ssize_t,
        ctypes.c_void_p, ctypes.c_void_p,
    )  # fmt: skip
    return fn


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
    key = (problem.structure_key, tc)  # type: ignore[attr-defined]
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


def _build(problem: Problem, tc: Toolchain) -> Kernel:
    t0 = time.perf_counter()
    try:
        import casadi as ca
    except ImportError as exc:  # pragma: no cover - casadi is a hard dependency
        raise CompileUnavailable(f"casadi is not importable: {exc}") from exc
    graph = problem.compile()  # type: ignore[attr-defined]
    s = graph.key
    # Terms rebuild some subexpressions (e.g. the wrapped first heading change of the rollout
    # and of the heading term); CSE merges them: ~13 % fewer statements, the same values.
    fn = ca.Function("J", [graph.x, graph.p], [ca.cse(graph.expr())])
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
                    s, graph.dim, width, path, compile_s, time.perf_counter() - t0,
                    src.n_row, src.n_segments,
                )  # fmt: skip
            except OSError:
                if compile_s:
                    raise
                path.unlink(missing_ok=True)  # a damaged cached file: build it again, once
                path, compile_s = _compile(src.code, tc, width)
                return Kernel(
                    s, graph.dim, width, path, compile_s, time.perf_counter() - t0,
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
        k.reported = True
        info["compile_s"] = k.compile_s
        info["build_s"] = k.build_s
    return cp.evaluate, info


def clear_cache() -> None:
    """Forget the in-process kernels and failures (the disk cache is kept)."""
    with _LOCK:
        _KERNELS.clear()
        _FAILED.clear()
        _VECTOR_BROKEN.clear()
    global _TOOLCHAIN
    _TOOLCHAIN = None
    _toolchain.cache_clear()
