"""A mkdocs hook: the API reference pages list every public module of a package.

A line ``<!-- api-modules: PACKAGE -->`` in a page becomes one mkdocstrings block
(``::: module``) per public module of ``PACKAGE`` (every ``.py`` file under it whose path has
no part starting with ``_`` other than ``__init__``), in path order, so a new module appears
in the reference without anyone editing a page, and a module whose docstrings do not render
fails ``mkdocs build --strict``. :func:`public_modules` is the list ``tests/test_docs.py``
checks the built pages against.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^<!-- api-modules: ([a-z_.]+) -->$", re.M)


def public_modules(package: str, root: Path = ROOT) -> list[str]:
    """Dotted names of the public modules of ``package`` (a directory under ``root``)."""
    base = root / package.replace(".", "/")
    out = []
    for f in sorted(base.rglob("*.py")):
        parts = f.relative_to(root).with_suffix("").parts
        if any(p.startswith("_") and p != "__init__" for p in parts) or "__pycache__" in parts:
            continue
        if parts[-1] == "__main__":
            continue
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def _blocks(package: str) -> str:
    return "\n".join(
        f"::: {mod}\n    options:\n      show_submodules: false\n"
        for mod in public_modules(package)
    )


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    return MARKER.sub(lambda m: _blocks(m.group(1)), markdown)
