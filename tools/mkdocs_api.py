"""A mkdocs hook: the API reference pages list every public module of a package.

A line ``<!-- api-modules: PACKAGE -->`` in a page becomes one mkdocstrings block
(``::: module``) per public module of ``PACKAGE`` (every ``.py`` file under it whose path has
no part starting with ``_`` other than ``__init__``), in path order, so a new module appears
in the reference without anyone editing a page, and a module whose docstrings do not render
fails ``mkdocs build --strict``. :func:`public_modules` is the list ``tests/test_docs.py``
checks the built pages against.

A package's ``__init__`` mostly re-exports its submodules' names; it is shown with its
docstring and only what it defines itself (:func:`own_names`), so each object has one place
on the site (the module that defines it), which is where the cross-references point.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("toolkit", "solvers", "studies")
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


def own_names(module: str, root: Path = ROOT) -> list[str]:
    """Public names a module defines itself (functions, classes, assigned names), in order."""
    base = root / module.replace(".", "/")
    path = base / "__init__.py" if base.is_dir() else base.with_suffix(".py")
    names: list[str] = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            found = [node.name]
        elif isinstance(node, ast.Assign):
            found = [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            found = [node.target.id]
        else:
            found = []
        names += [n for n in found if not n.startswith("_") and n not in names]
    return names


def _block(module: str, root: Path = ROOT) -> str:
    opts = ["      show_submodules: false", "      heading_level: 2"]
    if (root / module.replace(".", "/")).is_dir():  # a package: its own names only
        own = own_names(module, root)
        opts.append(f"      members: [{', '.join(own)}]" if own else "      members: false")
    return f"::: {module}\n    options:\n" + "\n".join(opts) + "\n"


def _blocks(package: str) -> str:
    return "\n".join(_block(mod) for mod in public_modules(package))


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    return MARKER.sub(lambda m: _blocks(m.group(1)), markdown)
