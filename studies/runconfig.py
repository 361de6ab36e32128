"""Resolve a run's full configuration from a scenario, a ``--config`` file and ``--set`` overrides.

Precedence, lowest first: defaults < ``--config FILE`` < command-line flags (``--planner``,
``--solver``) < ``--set key=value``. ``--set`` keys are routed by their first part:

* ``planner.NAME=…`` planner parameters, ``solver.NAME=…`` solver options,
  ``tracker.NAME=…`` tracker settings, ``sim.NAME=…`` simulator settings;
* anything else is a scenario field (``dt``, ``sensor.noise_std``, ``obstacles.0.radius``).

A config file is TOML with optional tables ``[scenario]`` (overrides, nested or dotted),
``[planner]`` (``name`` plus parameters), ``[solver]`` (``name`` plus options), ``[tracker]``
and ``[sim]``; the ``config.toml`` that ``auvoa run --out`` writes is such a file and
reproduces the run.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from toolkit.errors import ConfigError, from_pydantic
from toolkit.scenarios import load_raw, read_toml, set_dotted, validate
from toolkit.scenarios.spec import ScenarioSpec
from toolkit.simulation import SimConfig

SECTIONS = ("scenario", "planner", "solver", "tracker", "sim")


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"x"``) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: Sequence[str]) -> list[tuple[str, Any]]:
    out = []
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", item, item, "expected key=value")
        out.append((key.strip(), parse_value(value.strip())))
    return out


def deep_merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive dict merge; lists and scalars in ``over`` replace those in ``base``."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


@dataclass(frozen=True)
class Resolved:
    """A fully resolved run: validated scenario and the raw sections that build the rest."""

    scenario: ScenarioSpec
    planner: str
    planner_params: dict[str, Any]
    solver: str | None
    solver_options: dict[str, Any]
    tracker: BaseModel
    sim: SimConfig
    source: str


def _section(cfg: Mapping[str, Any], name: str, source: str) -> dict[str, Any]:
    v = cfg.get(name, {})
    if not isinstance(v, Mapping):
        raise ConfigError(source, name, v, "must be a table")
    return dict(v)


def resolve(
    scenario: str,
    *,
    planner: str | None = None,
    solver: str | None = None,
    config_file: str | None = None,
    sets: Sequence[str] = (),
    default_planner: str = "tapf",
    reading: Any = None,
) -> Resolved:
    """Resolve everything a run needs; every error is a one-line :class:`ConfigError`.

    ``reading`` (a :class:`studies.reproduce.readings.ReadingSet`) applies its scenario
    overrides and planner parameters below the config file, flags and ``--set``.
    """
    from toolkit.tracking import TrackerConfig

    cfg: dict[str, Any] = {}
    src = "--config"
    if config_file:
        cfg = read_toml(config_file)
        src = str(config_file)
        unknown = [k for k in cfg if k not in SECTIONS]
        if unknown:
            raise ConfigError(
                src, unknown[0], cfg[unknown[0]], f"unknown section (known: {', '.join(SECTIONS)})"
            )
    sc = _section(cfg, "scenario", src)
    pl = _section(cfg, "planner", src)
    so = _section(cfg, "solver", src)
    tr = _section(cfg, "tracker", src)
    sm = _section(cfg, "sim", src)

    planner_name = planner or pl.pop("name", None) or default_planner
    pl.pop("name", None)
    solver_name = solver or so.pop("name", None)
    so.pop("name", None)

    raw, scen_source = load_raw(scenario)
    from_reading = False
    if reading is not None:
        pl = {**reading.planner_params(planner_name), **pl}
        for k, v in reading.scenario_overrides(scenario).items():
            set_dotted(raw, k, v, "--reading")
            from_reading = True
    raw = deep_merge(raw, {k: v for k, v in sc.items() if "." not in k})
    for k, v in sc.items():
        if "." in k:
            set_dotted(raw, k, v, src)
    for key, value in parse_sets(sets):
        head, _, rest = key.partition(".")
        if head in ("planner", "solver", "tracker", "sim") and rest:
            target = {"planner": pl, "solver": so, "tracker": tr, "sim": sm}[head]
            set_dotted(target, rest, value, "--set")
        else:
            set_dotted(raw, key, value, "--set")
    spec = validate(
        raw,
        source=scen_source
        if not sets and not sc and not from_reading
        else f"{scen_source} (with overrides)",
    )
    try:
        tracker = TrackerConfig.model_validate(tr)
    except ValidationError as exc:
        raise from_pydantic(exc, src if not sets else "--set", prefix="tracker") from None
    try:
        sim = SimConfig.model_validate(sm)
    except ValidationError as exc:
        raise from_pydantic(exc, src if not sets else "--set", prefix="sim") from None
    return Resolved(
        scenario=spec,
        planner=planner_name,
        planner_params=pl,
        solver=solver_name,
        solver_options=so,
        tracker=tracker,
        sim=sim,
        source=src,
    )


def _drop_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [_drop_none(v) for v in obj]
    return obj


def resolved_config_toml(
    res: Resolved, planner_cfg: BaseModel, solver: str | None, seed: int, extra: Mapping[str, Any]
) -> str:
    """The fully resolved configuration as TOML (``auvoa run --config`` accepts it)."""
    import tomli_w

    doc: dict[str, Any] = {
        "scenario": res.scenario.model_dump(mode="json"),
        "planner": {"name": res.planner, **planner_cfg.model_dump(mode="json")},
        "tracker": res.tracker.model_dump(mode="json"),
        "sim": res.sim.model_dump(mode="json"),
    }
    if solver is not None:
        doc["solver"] = {"name": solver, **res.solver_options}
    header = "".join(f"# {k} = {v}\n" for k, v in {"seed": seed, **extra}.items())
    return header + tomli_w.dumps(_drop_none(doc))
