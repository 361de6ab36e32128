"""Resolve a run's full configuration from a scenario, a ``--config`` file and ``--set`` overrides.

Precedence, lowest first: defaults < ``--config FILE`` < command-line flags (``--planner``,
``--solver``) < ``--set key=value``. ``--set`` keys are routed by their first part:

* ``planner.NAME=…`` planner parameters, ``solver.NAME=…`` solver options,
  ``tracker.NAME=…`` tracker settings, ``sim.NAME=…`` simulator settings;
* anything else is a scenario field (``dt``, ``sensor.noise_std``, ``obstacles.0.radius``).

A config file is TOML with optional tables ``[scenario]`` (overrides, nested or dotted),
``[planner]`` (``name`` plus parameters), ``[solver]`` (``name`` plus options), ``[tracker]``
and ``[sim]``, and an optional top-level ``seed`` (``--seed`` overrides it); the
``config.toml`` that ``auvoa run --out`` writes is such a file and reproduces the run, seed
included.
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

#: What ``auvoa run`` uses unless told otherwise: the primary reproduction's planner and
#: tracker (the paper's state-tracking system, Section 3.2.1: IMM over three I-Gauss filters).
DEFAULT_PLANNER = "scd-sapf"
DEFAULT_TRACKER: dict[str, Any] = {"model": "imm-igauss"}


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
    """A fully resolved run: validated scenario and the raw sections that build the rest.

    ``seed`` is the config file's top-level ``seed`` (None if it has none; ``--seed`` wins).
    """

    scenario: ScenarioSpec
    planner: str
    planner_params: dict[str, Any]
    solver: str | None
    solver_options: dict[str, Any]
    tracker: BaseModel
    sim: SimConfig
    source: str
    seed: int | None = None


def _section(cfg: Mapping[str, Any], name: str, source: str) -> dict[str, Any]:
    v = cfg.get(name, {})
    if not isinstance(v, Mapping):
        raise ConfigError(source, name, v, "must be a table")
    return dict(v)


def _config_seed(cfg: Mapping[str, Any], source: str) -> int | None:
    from toolkit.limits import MAX_SEED

    if "seed" not in cfg:
        return None
    seed = cfg["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(source, "seed", seed, f"must be an integer in 0..{MAX_SEED}")
    return seed


def check_planner_solver(
    planner: tuple[str, str, str],
    solver: tuple[str | None, str, str],
    options: Mapping[str, Any],
    options_source: str,
) -> None:
    """The rules every front end applies to a planner and its solver.

    ``planner`` and ``solver`` are ``(name, source, field)``: where the user wrote them
    (``("tapf", "--planner", "planner")``, ``("nope", "run.toml", "solver.name")``). An
    unknown planner or solver, a solver or solver options for a planner that takes none,
    and an unknown or invalid solver option are each a :class:`ConfigError` naming that place.
    """
    from studies.factory import DEFAULT_SOLVER, PLANNERS

    name, psrc, pfield = planner
    if name not in PLANNERS:
        raise ConfigError(psrc, pfield, name, f"unknown planner (known: {', '.join(PLANNERS)})")
    sname, ssrc, sfield = solver
    if not PLANNERS[name].needs_solver:
        if sname is not None:
            raise ConfigError(ssrc, sfield, sname, f"planner {name!r} takes no solver")
        if options:
            key = next(iter(options))
            raise ConfigError(
                options_source, f"solver.{key}", options[key], f"planner {name!r} takes no solver"
            )
        return
    import solvers

    sname = sname or DEFAULT_SOLVER
    if sname not in solvers.available():
        raise ConfigError(
            ssrc, sfield, sname, f"unknown solver (known: {', '.join(solvers.available())})"
        )
    try:
        solvers.make_options(sname, dict(options))
    except (ValueError, TypeError) as exc:
        raise ConfigError(
            options_source, "solver", dict(options), str(exc).splitlines()[0]
        ) from None


def resolve(
    scenario: str,
    *,
    planner: str | None = None,
    solver: str | None = None,
    config_file: str | None = None,
    sets: Sequence[str] = (),
    default_planner: str = DEFAULT_PLANNER,
    reading: Any = None,
) -> Resolved:
    """Resolve everything a run needs; every error is a one-line :class:`ConfigError`.

    Without a planner (flag or ``[planner] name``) the run uses ``default_planner``; the tracker
    starts from :data:`DEFAULT_TRACKER`, which ``[tracker]`` and ``--set tracker.*`` override.
    ``reading`` (a :class:`studies.reproduce.readings.ReadingSet`) applies its scenario
    overrides and planner parameters below the config file, flags and ``--set``.
    """
    from toolkit.tracking import TrackerConfig

    cfg: dict[str, Any] = {}
    src = "--config"
    if config_file:
        cfg = read_toml(config_file)
        src = str(config_file)
        unknown = [k for k in cfg if k not in (*SECTIONS, "seed")]
        if unknown:
            raise ConfigError(
                src,
                unknown[0],
                cfg[unknown[0]],
                f"unknown section (known: {', '.join(SECTIONS)}, and seed)",
            )
    seed = _config_seed(cfg, src)
    sc = _section(cfg, "scenario", src)
    pl = _section(cfg, "planner", src)
    so = _section(cfg, "solver", src)
    tr = {**DEFAULT_TRACKER, **_section(cfg, "tracker", src)}
    sm = _section(cfg, "sim", src)

    file_planner = pl.pop("name", None)
    file_solver = so.pop("name", None)
    if planner:
        pwhere = (planner, "--planner", "planner")
    elif file_planner is not None:
        pwhere = (file_planner, src, "planner.name")
    else:
        pwhere = (default_planner, "--planner", "planner")
    if solver:
        swhere: tuple[str | None, str, str] = (solver, "--solver", "solver")
    else:
        swhere = (file_solver, src, "solver.name")
    options_from = src if so else "--set"

    raw, scen_source = load_raw(scenario)
    from_reading = False
    if reading is not None:
        pl = {**reading.planner_params(pwhere[0]), **pl}
        for k, v in reading.scenario_overrides(scenario).items():
            set_dotted(raw, k, v, "--reading")
            from_reading = True
    raw = deep_merge(raw, {k: v for k, v in sc.items() if "." not in k})
    for k, v in sc.items():
        if "." in k:
            set_dotted(raw, k, v, src)
    scenario_sets: set[str] = set()
    file_pl = dict(pl)  # before --set: a bad value here is the config file's (issue 27)
    for key, value in parse_sets(sets):
        head, _, rest = key.partition(".")
        if head in ("planner", "solver", "tracker", "sim") and rest:
            target = {"planner": pl, "solver": so, "tracker": tr, "sim": sm}[head]
            set_dotted(target, rest, value, "--set")
            if head == "planner":
                file_pl.pop(rest.split(".", 1)[0], None)
            if head == "solver":
                options_from = "--set"
        else:
            set_dotted(raw, key, value, "--set")
            scenario_sets.add(key)
    check_planner_solver(pwhere, swhere, so, options_from)
    if config_file and file_pl:
        from studies.factory import validate_planner_params

        validate_planner_params(pwhere[0], file_pl, src)
    spec_source = (
        scen_source
        if not sets and not sc and not from_reading
        else f"{scen_source} (with overrides)"
    )
    try:
        spec = validate(raw, source=spec_source)
    except ConfigError as exc:
        # Blame the user's own words: the --set or the config key that set the field.
        if exc.field in scenario_sets:
            raise ConfigError("--set", exc.field, exc.value, exc.reason) from None
        if exc.field == "t_max" and "dt" in scenario_sets:  # the step count t_max / dt
            raise ConfigError("--set", "dt", raw.get("dt"), exc.reason) from None
        if exc.field in sc or any(exc.field.startswith(f"{k}.") for k in sc):
            raise ConfigError(src, f"scenario.{exc.field}", exc.value, exc.reason) from None
        raise
    why = spec.episode_error()
    if why:
        raise ConfigError(spec_source, "capture_radius", spec.capture_radius, why)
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
        planner=pwhere[0],
        planner_params=pl,
        solver=swhere[0],
        solver_options=so,
        tracker=tracker,
        sim=sim,
        source=src,
        seed=seed,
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
    header = "".join(f"# {k} = {v}\n" for k, v in extra.items())
    # The seed is a key, not a comment: `auvoa run SCENARIO --config D/config.toml` repeats
    # the run exactly (`--seed` still overrides it).
    return header + tomli_w.dumps({"seed": seed, **_drop_none(doc)})
