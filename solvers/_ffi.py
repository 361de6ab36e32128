"""Loading the compiled kernels through :mod:`ctypes` (the FFI of :mod:`solvers._compiled`).

Only a file the signed cache wrote is loaded (:func:`toolkit.native._kernel_cache._open_verified`); on
Linux the very descriptor that was checked is loaded (``/proc/self/fd``), and each library is
kept open for the life of the process, known by its (device, inode).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

from toolkit.native._ffi import load_verified as _load_verified
from toolkit.native._ffi import loaded_libraries

from ._codegen import KERNEL_NAME

__all__ = ["load_anneal", "load_kernel", "loaded_libraries"]


def load_kernel(path: Path, symbol: str = KERNEL_NAME) -> Any:
    """The kernel function ``symbol`` of the cached shared object ``path``, as a ctypes
    function ``(X, rs, cs, B, p, out)`` taking addresses and element strides.

    Only a file this cache wrote is loaded (:func:`_open_verified`); on Linux the very
    descriptor that was checked is loaded (``/proc/self/fd``).

    Raises
    ------
    CompileUnavailable
        If the file is not one this cache wrote.
    OSError
        If the file does not load; ``AttributeError`` if it has no ``symbol``.
    """
    fn = getattr(_load_verified(path), symbol)
    fn.restype = ctypes.c_int
    fn.argtypes = (
        ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_ssize_t, ctypes.c_ssize_t,
        ctypes.c_void_p, ctypes.c_void_p,
    )  # fmt: skip
    return fn


def load_anneal(path: Path, symbol: str = KERNEL_NAME + "_anneal") -> Any:
    """The SA level loop beside the kernel of the cached shared object ``path``
    (:data:`solvers._codegen._ANNEAL`), as a ctypes function of addresses, sizes and numbers:
    ``(raw, scale, offset, zero_first, thr, lo, hi, d, L, n_levels, props, p, buf, vals, cur,
    xbest, state)``. Loaded as :func:`load_kernel` loads the kernel."""
    fn = getattr(_load_verified(path), symbol)
    fn.restype = ctypes.c_int
    ptr, size = ctypes.c_void_p, ctypes.c_ssize_t
    fn.argtypes = (
        ptr, ptr, ctypes.c_double, size, ptr, ptr, ptr, size, size, size, size,
        ptr, ptr, ptr, ptr, ptr, ptr,
    )  # fmt: skip
    return fn
