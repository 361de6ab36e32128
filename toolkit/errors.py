"""Error types with messages a researcher can act on.

Every user-facing validation failure is a :class:`ConfigError` (a ``ValueError``) whose message
names the source (file or argument), the field and the bad value on one line. The CLI prints
that line and exits with status 2.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator, Mapping
from typing import Any


class ConfigError(ValueError):
    """Invalid configuration or scenario input.

    Parameters
    ----------
    source : str
        Where the input came from: a file path, ``"--set"``, or an argument name.
    field : str
        Dotted path of the offending field (``"auv.tau_v"``, ``"obstacles.0.radius"``).
    value : Any
        The offending value (``repr`` is shown), or ``MISSING``.
    reason : str
        What is wrong with it.
    """

    def __init__(self, source: str, field: str, value: Any, reason: str) -> None:
        self.source = source
        self.field = field
        self.value = value
        self.reason = reason
        shown = "missing" if value is MISSING else f"value {_short(value)}"
        where = f"{source}: " if source else ""
        super().__init__(f"{where}field '{field}': {shown}: {reason}")


class ReportedError(Exception):
    """A failure already reported to the user on stderr (by a worker process, in one line).

    The CLI prints nothing more and exits with :attr:`status`.
    """

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


MISSING: Any = _Missing()


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def from_pydantic(exc: Any, source: str, prefix: str = "") -> ConfigError:
    """Turn the first error of a ``pydantic.ValidationError`` into a :class:`ConfigError`."""
    err, tags = _pick_error(exc.errors())
    loc = [str(p) for p in err.get("loc", ()) if not _is_tag(p)]
    # Discriminated unions add the tag name to the location; drop it.
    # Obstacles gather their motion fields under `motion`; files write them flat.
    loc = [p for p in loc if p not in {"constant-acceleration", "piecewise", "circular", "motion"}]
    field = ".".join([prefix, *loc] if prefix else loc) or "<root>"
    kind = err.get("type", "")
    if len(tags) > 1:  # every member of a union refused the value at this same place
        return ConfigError(source, field, err.get("input"), f"expected {' or '.join(tags)}")
    if kind == "missing":
        return ConfigError(source, field, MISSING, "required field")
    if kind == "extra_forbidden":
        return ConfigError(source, field, err.get("input"), "unknown key")
    msg = err.get("msg", "invalid")
    msg = msg.removeprefix("Value error, ")
    # Model-level validators name their field as "@name=value reason" (see scenarios.spec).
    m = re.match(r"^@([\w.]+)=(\S+) (.*)$", msg)
    if m:
        name = m.group(1) if field == "<root>" else f"{field}.{m.group(1)}"
        return ConfigError(source, name, _Raw(m.group(2)), m.group(3))
    return ConfigError(source, field, err.get("input"), msg)


#: Location parts pydantic adds for the members of a union (``int``, ``list[int]``, a model's
#: class name) or for validators; they are not keys the user wrote.
_TAG_RE = re.compile(r"^(function-.*|[a-z]+\[.*\]|str|int|float|bool|none|[A-Z][A-Za-z0-9]*)$")


def _is_tag(part: Any) -> bool:
    return isinstance(part, str) and bool(_TAG_RE.match(part))


def _pick_error(errors: list[Any]) -> tuple[Any, list[str]]:
    """The error to report and, when union members tie, the members' tags.

    A value refused by every member of a union (``str | FamilyRef``) gives one error per
    member. The member that got furthest into the value (``scenarios.0.count``, not
    ``scenarios.0.str``) says what is wrong; if none got further than the others, the
    report lists what was expected (``int or list[int]``).
    """
    first = errors[0]
    loc = list(first.get("loc", ()))
    cut = next((i for i, p in enumerate(loc) if _is_tag(p) and not p.startswith("function-")), None)
    if cut is None:
        return first, []
    root = loc[:cut]
    same = [e for e in errors if list(e.get("loc", ()))[:cut] == root]

    def depth(e: Any) -> int:
        return sum(not _is_tag(p) for p in e.get("loc", ()))

    deepest = max(depth(e) for e in same)
    best = [e for e in same if depth(e) == deepest]
    if len(best) == 1 or deepest > len(root):
        return best[0], []
    tags = [str(e["loc"][cut]) for e in best if len(e["loc"]) > cut]
    return best[0], list(dict.fromkeys(tags))


class _Raw:
    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


@contextlib.contextmanager
def blame_flags(flags: Mapping[str, str]) -> Iterator[None]:
    """Re-attribute a :class:`ConfigError` to the command-line flag that set its field.

    Front ends merge flags into a config file's keys before validating; an error in a key the
    user gave as a flag (``planners`` from ``--planners``) should name the flag, not the file.
    ``flags`` maps top-level keys to flag names.
    """
    try:
        yield
    except ConfigError as exc:
        head = exc.field.split(".", 1)[0]
        if head in flags and exc.source != flags[head]:
            raise ConfigError(flags[head], exc.field, exc.value, exc.reason) from None
        raise
