"""Imported by the process executor's forkserver, last of its preload list
(:func:`studies.sweep.executors.preload_for`), and nowhere else.

A forkserver only imports its preload list before it forks the pool's workers. Importing this
module there also does, once, what each worker would otherwise do on its first episode: parse
the built-in scenarios (``toolkit.scenarios``: fourteen TOML files) and find the C toolchain
and load the planner step's compiled kernels (:func:`toolkit.kernels.load_step_kernels`, which
runs the compiler's ``--version`` in a subprocess and verifies the cached libraries). The
workers inherit the result by fork: about 30 CPU-ms less a worker on its first episode
(``docs/performance.md``). Nothing here changes a number. A failure here is left to the
worker, which meets it again on its first episode and reports it there; the server goes on.
"""

from __future__ import annotations


def _warm() -> None:
    import contextlib

    with contextlib.suppress(Exception):
        from toolkit.scenarios import registry

        registry.ids()  # parses the built-in scenario files
    with contextlib.suppress(Exception):
        from toolkit.kernels import load_step_kernels

        load_step_kernels()


_warm()
