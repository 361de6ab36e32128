"""The C toolchain of the compiled kernels: which compiler, which SIMD width, which flags.

Found once per process (:func:`toolchain`) from the environment: ``AUVOA_COMPILE=0`` disables
compilation, ``AUVOA_CC`` (else ``CC``) names the compiler, ``AUVOA_COMPILE_WIDTH`` = 1, 2, 4
or 8 forces the SIMD width (tests); the widest width this CPU runs otherwise. Shared by the
cost's kernels (:mod:`solvers._compiled`) and the planner step's kernels (:mod:`toolkit.native._build`).
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
from dataclasses import dataclass
from functools import cache

__all__ = ["CompileUnavailable", "Toolchain", "forget", "toolchain"]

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


def forget() -> None:
    """Forget the toolchain found (the environment is read again on the next call)."""
    global _TOOLCHAIN
    _TOOLCHAIN = None
    _toolchain.cache_clear()
