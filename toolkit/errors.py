"""Error types with messages a researcher can act on.

Every user-facing validation failure is a :class:`ConfigError` (a ``ValueError``) whose message
names the source (file or argument), the field and the bad value on one line. The CLI prints
that line and exits with status 2.
"""

from __future__ import annotations

import re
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


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


MISSING: Any = _Missing()


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def from_pydantic(exc: Any, source: str, prefix: str = "") -> ConfigError:
    """Turn the first error of a ``pydantic.ValidationError`` into a :class:`ConfigError`."""
    err = exc.errors()[0]
    loc = [str(p) for p in err.get("loc", ()) if not str(p).startswith("function-")]
    # Discriminated unions add the tag name to the location; drop it.
    # Obstacles gather their motion fields under `motion`; files write them flat.
    loc = [p for p in loc if p not in {"constant-acceleration", "piecewise", "circular", "motion"}]
    field = ".".join([prefix, *loc] if prefix else loc) or "<root>"
    kind = err.get("type", "")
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


class _Raw:
    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text
