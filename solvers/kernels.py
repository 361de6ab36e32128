"""The compiled C kernels of the cost, public: for benchmarks, studies and tools.

The kernels themselves are built and cached by :mod:`solvers._compiled` (the adapter) from its
parts: :mod:`toolkit.native._toolchain` (compiler, SIMD width), :mod:`toolkit.native._kernel_cache` (the
private, signed disk cache), :mod:`solvers._ffi` (loading through ctypes). Code outside
``solvers`` uses these names, never the private modules.
"""

from __future__ import annotations

from ._compiled import (
    CompiledProblem,
    CompileUnavailable,
    Kernel,
    Toolchain,
    cache_dir,
    clear_cache,
    compiled_evaluator,
    compiled_problem,
    cost_function,
    kernel_counts,
    kernel_for,
    toolchain,
)
from ._ffi import loaded_libraries

__all__ = [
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
    "kernel_info",
    "toolchain",
]


def kernel_info() -> dict[str, int]:
    """What this process has done with kernels so far (monotone counts).

    Returns
    -------
    dict
        ``kernels_compiled`` (built by the compiler here), ``kernels_loaded`` (compiled or
        loaded from the disk cache) and ``libraries_loaded`` (shared objects open in the
        process).
    """
    return {**kernel_counts(), "libraries_loaded": loaded_libraries()}
