"""Hand-written C kernels of the toolkit, built once per machine and loaded through ctypes.

:func:`functions` compiles a C text through the private, signed kernel cache
(:func:`toolkit.native._kernel_cache._compile`, scalar portable flags), loads the verified file
(:func:`toolkit.native._ffi.load_verified`) and returns the named functions with their
``argtypes`` set; the answer (or the reason there is none) is kept per toolchain and text, so
each process compiles or loads a text at most once. Used by the tracking kernel
(:mod:`toolkit.tracking._imm_kernel`) and the SCD kernel (:mod:`toolkit.collision._scd_kernel`).
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Sequence
from typing import Any

from toolkit.native._ffi import load_verified
from toolkit.native._kernel_cache import _compile
from toolkit.native._toolchain import CompileUnavailable, Toolchain, toolchain

__all__ = ["functions", "pointer"]

_LOCK = threading.Lock()
_LOADED: dict[tuple[Toolchain, str], tuple[Any, ...] | str] = {}


def functions(
    what: str, source: str, signatures: Sequence[tuple[str, Sequence[Any]]]
) -> tuple[Any, ...]:
    """The ctypes functions ``signatures`` (``(symbol, argtypes)``, each returning ``int``) of
    the C text ``source``, compiled through the signed cache.

    Raises
    ------
    CompileUnavailable
        With the reason (``what`` names the kernel in it): compilation disabled, no working
        compiler, a cache that is not private, a build that failed.
    """
    tc = toolchain()
    key = (tc, source)
    got = _LOADED.get(key)
    if got is None:
        with _LOCK:
            got = _LOADED.get(key)
            if got is None:
                try:
                    # Scalar C (width 1): these kernels use no vector math, and the portable
                    # flags give the same numbers on every x86-64.
                    path, _ = _compile(source, tc, 1)
                    lib = load_verified(path)
                    fns = []
                    for symbol, argtypes in signatures:
                        fn = getattr(lib, symbol)
                        fn.restype = ctypes.c_int
                        fn.argtypes = tuple(argtypes)
                        fns.append(fn)
                    got = tuple(fns)
                except (CompileUnavailable, OSError, AttributeError) as exc:
                    got = f"the {what} kernel is unavailable: {exc}"
                _LOADED[key] = got
    if isinstance(got, str):
        raise CompileUnavailable(got)
    return got


def pointer(a: Any) -> int:
    """The data address of a C-contiguous numpy array.

    Through the buffer protocol (``ctypes.c_char.from_buffer``: ~0.5 us) when the array is
    writable and not empty, else ``__array_interface__`` (~3 us; ``a.ctypes.data`` is the same
    number at about the same cost). The caller keeps ``a`` alive for as long as it uses the
    address.
    """
    if a.flags.writeable:
        try:
            return ctypes.addressof(ctypes.c_char.from_buffer(a))
        except (TypeError, ValueError, BufferError):  # empty, or not contiguous
            pass
    return int(a.__array_interface__["data"][0])
