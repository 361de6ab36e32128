"""The planner step's hand-written C kernels, loaded together.

:func:`load_step_kernels` builds (once per machine, through the private signed cache of
:mod:`toolkit.native`) or loads the kernels an episode's step uses: the IMM horizon and update
of the ``imm-igauss`` bank (:mod:`toolkit.tracking._imm_kernel`), its fuzzy lambda with
Eq. (15) (:mod:`toolkit.tracking._igauss_kernel`) and the SCD arithmetic
(:mod:`toolkit.collision._scd_kernel`). Each is otherwise loaded on first use; calling this
first moves that work (finding the compiler, reading and verifying the cached libraries) to a
moment of the caller's choosing, e.g. a forkserver before it forks workers
(:mod:`studies.sweep.server_warm`). The numbers do not depend on whether it was called.
"""

from __future__ import annotations

__all__ = ["load_step_kernels"]


def load_step_kernels() -> dict[str, str | None]:
    """Load every step kernel into this process: ``{name: None}`` for each loaded, or the
    reason it cannot be (compilation disabled by ``AUVOA_COMPILE=0``, no compiler); those
    steps run their numpy paths, as they would have anyway."""
    from toolkit.collision import _scd_kernel
    from toolkit.native import CompileUnavailable
    from toolkit.native._build import functions
    from toolkit.tracking import _igauss_kernel, _imm_kernel

    loaders = {
        "IMM": _imm_kernel._functions,
        "I-Gauss": lambda: functions("I-Gauss", _igauss_kernel._text(), _igauss_kernel._SIGNATURES),
        "SCD": lambda: functions("SCD", _scd_kernel._text(), _scd_kernel._SIGNATURES),
    }
    out: dict[str, str | None] = {}
    for name, load in loaders.items():
        try:
            load()
            out[name] = None
        except CompileUnavailable as exc:
            out[name] = str(exc)
    return out
