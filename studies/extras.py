"""Optional dependencies: which ``pip install 'auvoa[EXTRA]'`` provides a missing module.

A plain ``pip install auvoa`` has everything ``run``, ``compare``, ``tune`` and ``track`` need;
the peers that ``auvoa bench`` measures against come with the ``bench`` extra. When a command
meets a missing optional module, the CLI prints one line naming the extra to install
(:func:`missing_extra_message`) instead of a ``ModuleNotFoundError`` traceback.
"""

from __future__ import annotations

import importlib.util
import sys

#: Import name of an optional module -> (its distribution on PyPI, the extra that installs it).
#: ``tests/studies/test_cli_newuser.py`` checks this against ``pyproject.toml``.
OPTIONAL_MODULES: dict[str, tuple[str, str]] = {
    "skfuzzy": ("scikit-fuzzy", "bench"),
    "filterpy": ("filterpy", "bench"),
    "stonesoup": ("stonesoup", "bench"),
    "networkx": ("networkx", "bench"),
}


def extra_for(module: str | None) -> str | None:
    """The extra that provides ``module`` (a dotted name is looked up by its top package)."""
    if not module:
        return None
    entry = OPTIONAL_MODULES.get(module.partition(".")[0])
    return entry[1] if entry else None


def missing_extra_message(command: str, module: str | None) -> str | None:
    """The one-line message for a missing optional module, or None if it is not optional."""
    extra = extra_for(module)
    if extra is None:
        return None
    return (
        f"auvoa {command} needs the {extra} extra: pip install 'auvoa[{extra}]' "
        f"(module {module!r} is not installed)"
    )


def _importable(module: str) -> bool:
    if module in sys.modules:
        return sys.modules[module] is not None  # None: imports of it are blocked
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def missing_modules(extra: str) -> list[str]:
    """The modules of ``extra`` that cannot be imported here (none is imported)."""
    return [m for m, (_, e) in OPTIONAL_MODULES.items() if e == extra and not _importable(m)]
