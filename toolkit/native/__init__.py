"""Native code of the toolkit: the C toolchain, the private signed kernel cache, loading.

:mod:`toolkit.native._toolchain` (which compiler, which SIMD width, which flags),
:mod:`toolkit.native._kernel_cache` (the private, signed disk cache, security code) and
:mod:`toolkit.native._ffi` (loading a verified file through ``ctypes``). Two kinds of kernel
are built through them: the cost's (:mod:`solvers._compiled`, CasADi-generated C) and the
planner step's hand-written ones (:mod:`toolkit.native._build`: the IMM and the fuzzy lambda
with Eq. 15 of the tracker, the SCD arithmetic). They sit here, below both, so that the
tracker and the SCD model in ``toolkit`` use them without importing ``solvers``.
"""

from toolkit.native._toolchain import CompileUnavailable, Toolchain, toolchain

__all__ = ["CompileUnavailable", "Toolchain", "toolchain"]
