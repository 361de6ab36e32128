"""The worker side of the dask executor: the episode code is imported once per worker process.

:class:`PreloadEpisodeCode` is a ``distributed`` worker plugin that the executor registers on
every worker of the cluster (``Client.register_plugin``); it imports
:data:`studies.sweep.executors.PRELOAD` when the worker joins, so tasks find numpy, CasADi and
the simulator already imported and the first episode on a worker is not slower than the rest.
``dask worker --preload studies.sweep.dask_worker`` does the same at worker start-up.
Imported only by the dask executor (``distributed`` is imported here).
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

#: How many times this worker process imported the episode code (1 after the first set-up),
#: and which hook did it (``"plugin"`` or ``"preload"``).
IMPORTS = 0
IMPORTED_BY: str | None = None


def preload(by: str) -> None:
    """Import the episode code (a no-op once it is imported)."""
    global IMPORTS, IMPORTED_BY
    from studies.sweep.executors import PRELOAD

    if all(m in sys.modules for m in PRELOAD):
        return
    for m in PRELOAD:
        importlib.import_module(m)
    IMPORTS += 1
    IMPORTED_BY = by


class PreloadEpisodeCode(WorkerPlugin):
    """Imports the episode code on each worker when it joins the cluster, and hands it what
    the client already worked out for the tasks (``warm``:
    :func:`studies.sweep.tasks.warm_state`, e.g. the readings' derived speeds)."""

    name = "auvoa-preload-episode-code"

    def __init__(self, warm: dict[str, Any] | None = None) -> None:
        self.warm = dict(warm or {})

    def setup(self, worker: Any) -> None:
        quiet_cleanup()
        preload("plugin")
        if self.warm:
            from studies.sweep.tasks import seed_warm_state

            seed_warm_state(self.warm)


def dask_setup(worker: Any) -> None:
    """The hook ``dask worker --preload studies.sweep.dask_worker`` calls."""
    preload("preload")


def quiet_cleanup() -> None:
    """No error lines from dask's removal of a worker's scratch directory at exit: the local
    executor removes its private scratch directory whole when the cluster closes, and a
    worker still shutting down would log one error per missing file."""
    import logging

    logging.getLogger("distributed.diskutils").setLevel(logging.CRITICAL + 1)
