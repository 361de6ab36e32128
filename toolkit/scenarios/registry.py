"""Scenario registry: ids -> validated :class:`ScenarioSpec`, Gymnasium-style ``make``.

Built-in scenario files live in ``toolkit/scenarios/data``; their id is the file's ``id`` key
or, failing that, its stem. ``make(id, **overrides)`` applies dotted overrides
(``{"sensor.noise_std": 0.3, "obstacles.0.radius": 2.0}``) before validation, so an override
is validated exactly like a value in the file.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from toolkit.errors import ConfigError
from toolkit.scenarios.spec import ScenarioSpec, validate

RawLoader = Callable[[], dict[str, Any]]
_REGISTRY: dict[str, tuple[RawLoader, str]] = {}


def register(scenario_id: str, loader: RawLoader, *, source: str = "") -> None:
    """Register a scenario id with a function returning its raw (unvalidated) dict."""
    if scenario_id in _REGISTRY:
        raise ValueError(f"register: scenario id {scenario_id!r} is already registered")
    _REGISTRY[scenario_id] = (loader, source or scenario_id)


def ids() -> list[str]:
    """Registered scenario ids, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning syntax errors into a one-line :class:`ConfigError`."""
    from toolkit.limits import MAX_CONFIG_BYTES

    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(str(p), "<file>", str(p), "is a directory, not a TOML file")
        if p.is_fifo() or p.is_socket():  # opening a FIFO would wait for a writer
            raise ConfigError(str(p), "<file>", str(p), "is a pipe or socket, not a TOML file")
        with p.open("rb") as fh:
            # Read at most one byte past the limit: /dev/zero or a huge file stops here.
            data = fh.read(MAX_CONFIG_BYTES + 1)
        if len(data) > MAX_CONFIG_BYTES:
            raise ConfigError(
                str(p), "<file>", str(p), f"larger than the {MAX_CONFIG_BYTES} byte limit"
            )
        return tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(str(p), "<file>", str(p), "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), "<toml>", "", f"malformed TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "<file>", str(p), f"cannot read: {exc}") from None


def set_dotted(raw: dict[str, Any], key: str, value: Any, source: str = "--set") -> None:
    """Set ``raw[a][b][0][c] = value`` for ``key = "a.b.0.c"`` (lists indexed by integers)."""
    parts = key.split(".")
    node: Any = raw
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(source, key, value, f"no list element {part!r}")
            idx = int(part)
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ConfigError(source, key, value, f"{'.'.join(parts[:i])} is not a table")


def load_raw(name: str) -> tuple[dict[str, Any], str]:
    """Raw dict and source label for a registered id or a path to a TOML file."""
    _load_builtins()
    if name in _REGISTRY:
        loader, source = _REGISTRY[name]
        return copy.deepcopy(loader()), source
    if name.startswith("family:"):  # family:NAME/seed=S/index=I (toolkit.scenarios.families)
        from toolkit.scenarios.families import load_family_raw

        return load_family_raw(name)
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        raw = read_toml(p)
        raw.setdefault("id", p.stem)
        return raw, str(p)
    known = ", ".join(sorted(_REGISTRY))
    raise ConfigError("scenario", "id", name, f"unknown scenario (known: {known}; or a .toml path)")


def make(name: str, overrides: Mapping[str, Any] | None = None, **kw: Any) -> ScenarioSpec:
    """Build a validated scenario from an id or a TOML path, with dotted overrides.

    ``make("paper-s5", {"sensor.noise_std": 0.3})`` and ``make("paper-s5", sensor={"noise_std":
    0.3})`` are equivalent; keyword overrides replace whole top-level entries.
    """
    if not isinstance(name, str | Path):
        raise TypeError(f"make: name must be a scenario id or a TOML path, got {name!r}")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError(
            f"make: overrides must be a mapping of dotted keys, got {type(overrides).__name__}"
        )
    raw, source = load_raw(name)
    raw.update(kw)
    for key, value in (overrides or {}).items():
        set_dotted(raw, key, value)
    return validate(raw, source=source)


_BUILTINS_LOADED = False


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    data = resources.files("toolkit.scenarios") / "data"
    for entry in sorted(data.iterdir(), key=lambda e: e.name):
        if not entry.name.endswith(".toml"):
            continue
        text = entry.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
        sid = raw.get("id", entry.name.removesuffix(".toml"))

        def loader(text: str = text, sid: str = sid) -> dict[str, Any]:
            r = tomllib.loads(text)
            r.setdefault("id", sid)
            return r

        register(sid, loader, source=f"<builtin>/{entry.name}")
    from toolkit.scenarios.families import register_families

    register_families(register)
