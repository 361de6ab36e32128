"""Loading a signed cache's shared objects through ``ctypes``.

Only a file the signed cache wrote is loaded (:func:`toolkit.native._kernel_cache._open_verified`);
on Linux the very descriptor that was checked is loaded (``/proc/self/fd``), and each library
is kept open for the life of the process, known by its (device, inode).
"""

from __future__ import annotations

import ctypes
import os
import threading
from pathlib import Path
from typing import Any

from ._kernel_cache import _open_verified

__all__ = ["load_verified", "loaded_libraries"]


#: Loaded kernel libraries by (device, inode), each with the descriptor it was loaded from.
_LIBS: dict[tuple[int, int], tuple[Any, int]] = {}
_LIB_LOCK = threading.Lock()


def load_verified(path: Path) -> Any:
    """The ctypes library of the verified file ``path`` (:func:`_open_verified`).

    On Linux it is loaded from the checked descriptor (``/proc/self/fd/N``), which then stays
    open for the life of the process: glibc knows a loaded library by the name it was opened
    under, so a descriptor number reused for another file would be answered with the old
    library; the open descriptor also keeps the inode, so (device, inode) names one library.
    """
    fd = _open_verified(path)
    st = os.fstat(fd)
    ident = (st.st_dev, st.st_ino)
    with _LIB_LOCK:
        got = _LIBS.get(ident)
        if got is not None:
            os.close(fd)
            return got[0]
        proc = f"/proc/self/fd/{fd}"
        try:
            lib = ctypes.CDLL(proc if os.path.exists(proc) else str(path))
        except BaseException:
            os.close(fd)
            raise
        _LIBS[ident] = (lib, fd)
        return lib


def loaded_libraries() -> int:
    """Kernel shared objects loaded in this process so far (each kept open; monotone)."""
    with _LIB_LOCK:
        return len(_LIBS)
