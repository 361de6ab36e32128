"""A griffe extension: the Sphinx roles of the docstrings as mkdocstrings cross-references.

The docstrings name other objects the Sphinx way (``:class:`TrackerBank```, ``:func:`~x.y```,
``:mod:``, ``:meth:``, ``:attr:``, ``:data:``, ``:exc:``, ``:obj:``) and write inline maths
as ``:math:`...```; mkdocstrings renders Markdown and would show the roles as typed. Loaded by
the mkdocstrings Python handler (``mkdocs.yml``: ``extensions``), this rewrites each
docstring once its package is loaded:

* a role naming an object of ``toolkit``, ``solvers`` or ``studies`` becomes an autorefs
  cross-reference ``[`name`][full.path]``; the name is resolved in the docstring's own scope
  (its module's imports and members, as Python would), ``~`` keeps only the last part. A
  target the site does not render makes ``mkdocs build --strict`` fail (autorefs reports it),
  so a renamed or removed object cannot leave a dead link behind;
* a role naming a private object (a ``_`` part), or one outside the three packages (numpy,
  scipy), becomes plain code;
* a role naming an object with no docstring (which mkdocstrings does not render) links to
  the nearest enclosing object that has one (``:attr:`Variant.config_hash``` to ``Variant``);
* a role whose name resolves nowhere is reported as a warning (``--strict`` fails on it) and
  shown as plain code; a dotted name outside the three packages (``scipy.optimize.x``) is
  plain code;
* ``:math:`x``` becomes ``$x$`` (KaTeX, through ``pymdownx.arithmatex``).

It also reads Sphinx's attribute doc comments, ``#:`` lines above a module or class
attribute (or after it on its line), as that attribute's docstring, so the constants the
docstrings point to (``:data:`CAPABILITIES```) are rendered and can be linked.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import griffe

PACKAGES = ("toolkit", "solvers", "studies")
ROOT = Path(__file__).resolve().parents[1]
ROLE = re.compile(r":(?:py:)?(class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")
MATH = re.compile(r":math:`([^`]+)`")
logger = griffe.get_logger("griffe_sphinx_roles")


def _ours(path: str) -> bool:
    return path.split(".", 1)[0] in PACKAGES


def _resolve(obj: griffe.Object, name: str) -> str | None:
    """The full path ``name`` means in ``obj``'s scope, or None."""
    if _ours(name):
        return name
    head, _, rest = name.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            base = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError, KeyError):
            base = None
        if base is not None:
            return f"{base}.{rest}" if rest else base
        scope = scope.parent
    return None


def _private(path: str) -> bool:
    return any(p.startswith("_") and p != "__init__" for p in path.split("."))


_OTHERS: dict[str, griffe.Module] = {}


def _lookup(obj: griffe.Object, path: str) -> Any:
    """The object at ``path``: from ``obj``'s collection, or from the other package loaded
    on its own (a reference from ``solvers`` into ``toolkit`` before toolkit is loaded)."""
    try:
        return obj.modules_collection[path]
    except KeyError:
        pass
    head = path.split(".", 1)[0]
    if head not in _OTHERS:
        _OTHERS[head] = griffe.load(head, search_paths=[str(ROOT)], resolve_aliases=False)
    return _OTHERS[head][path.split(".", 1)[1]] if "." in path else _OTHERS[head]


def _rendered(obj: griffe.Object, path: str) -> str:
    """``path`` as rendered: where an alias (a package's re-export) points, and the nearest
    enclosing object with a docstring when the object has none (mkdocstrings skips it)."""
    try:
        t: Any = _lookup(obj, path)
        if t.is_alias:
            t = t.final_target
    except Exception:  # no such object, or an unresolvable alias: keep it (autorefs reports it)
        return path
    while not t.has_docstrings and t.parent is not None and not t.is_module:
        t = t.parent
    return str(t.path)


def _members_named(module: griffe.Module, name: str) -> list[str]:
    """Paths of the members called ``name`` of the classes defined in ``module``."""
    return [
        str(c.members[name].path)
        for c in module.classes.values()
        if not c.is_alias and name in c.members
    ]


def rewrite(obj: griffe.Object, text: str) -> str:
    """``text`` (a docstring of ``obj``) with its roles turned into Markdown."""

    def role(m: re.Match[str]) -> str:
        kind, tilde, target = m.group(1), m.group(2), m.group(3).strip()
        name = target.removesuffix("()")
        shown = (name.rsplit(".", 1)[-1] if tilde else name) + (
            "()" if kind in ("func", "meth") and not target.endswith("()") else ""
        )
        path = _resolve(obj, name)
        if path is None and "." not in name:
            # Sphinx's fallback: a method or attribute of one of the module's classes.
            hits = _members_named(obj.module, name)
            if len(hits) > 1:
                return f"`{shown}`"  # "each model's state()": no single target
            path = hits[0] if hits else None
        if path is None:
            if "." not in name and not _private(obj.path):
                logger.warning(f"{obj.path}: :{kind}:`{target}` names nothing that resolves")
            return f"`{shown}`"
        if not _ours(path) or _private(path):
            return f"`{shown}`"
        return f"[`{shown}`][{_rendered(obj, path)}]"

    text = ROLE.sub(role, text)
    return MATH.sub(lambda m: f"${m.group(1)}$", text)


def _doc_comment(obj: griffe.Object, lines: dict[str, list[str]]) -> str | None:
    """The ``#:`` comment documenting attribute ``obj`` (above it, or after it on its line)."""
    if obj.lineno is None or obj.filepath is None or isinstance(obj.filepath, list):
        return None
    key = str(obj.filepath)
    if key not in lines:
        try:
            lines[key] = Path(key).read_text().splitlines()
        except OSError:
            lines[key] = []
    src = lines[key]
    i = obj.lineno - 1
    if not 0 <= i < len(src):
        return None
    if "#: " in src[i]:
        return src[i].split("#: ", 1)[1].strip()
    out = []
    j = i - 1
    while j >= 0 and src[j].strip().startswith("#:"):
        out.append(src[j].strip()[2:].strip())
        j -= 1
    return "\n".join(reversed(out)) or None


def _walk(obj: griffe.Object, seen: set[str], lines: dict[str, list[str]]) -> None:
    if obj.path in seen:
        return
    seen.add(obj.path)
    if obj.is_attribute and obj.docstring is None:
        doc = _doc_comment(obj, lines)
        if doc:
            obj.docstring = griffe.Docstring(doc, lineno=obj.lineno, parent=obj)
    for member in obj.members.values():
        if not member.is_alias:
            _walk(member, seen, lines)  # type: ignore[arg-type]


def _rewrite_all(obj: griffe.Object, seen: set[str]) -> None:
    if obj.path in seen:
        return
    seen.add(obj.path)
    if obj.docstring is not None and ":" in obj.docstring.value:
        obj.docstring.value = rewrite(obj, obj.docstring.value)
    for member in obj.members.values():
        if not member.is_alias:
            _rewrite_all(member, seen)  # type: ignore[arg-type]


class SphinxRoles(griffe.Extension):
    """Rewrite the roles of every docstring of a package once the package is loaded (names
    resolve against the whole package, imports included)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        _walk(pkg, set(), {})  # first every doc comment, so links can find them
        _rewrite_all(pkg, set())
