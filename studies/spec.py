"""One run spec: everything an episode depends on, resolved once, by one resolver.

Every front end builds a :class:`RunSpec` here and runs it with :func:`run`: ``auvoa run``
(:func:`resolve`), every variant and condition of ``auvoa compare`` (:func:`complete` per
variant, :func:`for_scenario` per task), every trial of ``auvoa tune`` and its ``--export``
(:func:`complete` over the trial's parameters), and the Python API (:func:`resolve` +
:func:`run`). Nothing else fills in defaults, so the same scenario, planner and seed give the
same episode whichever command runs them.

The one set of defaults (:data:`DEFAULTS`):

* planner ``scd-sapf`` (the paper's method), solver ``sa`` (its Algorithm 2) for planners
  that optimise;
* tracker ``imm-igauss``: the paper's state-tracking system (Section 3.2.1, IMM over three
  I-Gauss filters with the fuzzy lambda); every other tracker setting at its default;
* reading ``primary``: the reproduction's primary reading set of the paper
  (``studies/configs/readings/primary.toml``). ``none`` runs the scenario file as written.

Precedence, lowest first: defaults < the reading set < a run-config file (TOML) <
command-line flags (``--planner``, ``--solver``, ``--reading``) < ``--set key=value`` < a
tuning trial's parameters. ``--set`` keys are routed by their first part: ``planner.NAME``,
``solver.NAME``, ``tracker.NAME``, ``sim.NAME``; anything else is a scenario field
(``dt``, ``sensor.noise_std``, ``obstacles.0.radius``).

A run-config file is TOML with optional tables ``[scenario]`` (overrides, nested or dotted),
``[planner]`` (``name`` plus parameters), ``[solver]`` (``name`` plus options), ``[tracker]``
and ``[sim]``, and optional top-level ``seed`` and ``reading``; the ``config.toml`` that
``auvoa run --out`` writes and the file ``auvoa tune --export`` writes are such files and
replay their run exactly (every setting complete, the reading named).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from toolkit.errors import ConfigError, from_pydantic
from toolkit.scenarios.spec import ScenarioSpec

#: The sections of a run-config file, and its top-level keys.
SECTIONS = ("scenario", "planner", "solver", "tracker", "sim")
CONFIG_KEYS = (*SECTIONS, "seed", "reading")

DEFAULT_PLANNER = "scd-sapf"
DEFAULT_SOLVER = "sa"
DEFAULT_TRACKER: dict[str, Any] = {"model": "imm-igauss"}
DEFAULT_READING = "primary"
#: ``--reading`` values besides a file: the primary set, and the scenario files as written.
READING_NAMES = ("primary", "none")
#: The one set of defaults every command starts from.
DEFAULTS: dict[str, Any] = {
    "planner": DEFAULT_PLANNER,
    "solver": DEFAULT_SOLVER,
    "tracker": DEFAULT_TRACKER,
    "reading": DEFAULT_READING,
}


# --------------------------------------------------------------------------- small helpers
def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"x"``) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: Sequence[str]) -> list[tuple[str, Any]]:
    """``["a.b=1", ...]`` -> ``[("a.b", 1), ...]``; a malformed item is a ConfigError."""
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


def drop_none(obj: Any) -> Any:
    """``obj`` without ``None`` values in its dicts (TOML has no null)."""
    if isinstance(obj, dict):
        return {k: drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [drop_none(v) for v in obj]
    return obj


def stable_hash(obj: Any) -> str:
    """SHA-256 (hex, 16 chars) of the canonical JSON of ``obj``."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _options_dict(options: Any) -> dict[str, Any]:
    if is_dataclass(options) and not isinstance(options, type):
        return asdict(options)
    if isinstance(options, BaseModel):
        return options.model_dump(mode="json")
    return dict(options)


# --------------------------------------------------------------------------- readings
@functools.lru_cache(maxsize=16)
def reading_set(reading: str) -> Any:
    """The :class:`studies.reproduce.readings.ReadingSet` of a ``--reading`` value (None: none)."""
    if reading == "none":
        return None
    from studies.reproduce.readings import load_reading, primary_reading

    return primary_reading() if reading == "primary" else load_reading(reading)


def check_reading(reading: Any, source: str, field: str = "reading") -> str:
    """A valid reading label: ``primary``, ``none`` or a reading file that loads."""
    if not isinstance(reading, str) or not reading:
        raise ConfigError(source, field, reading, "a reading is 'primary', 'none' or a TOML file")
    try:
        reading_set(reading)
    except ConfigError as exc:
        if exc.field in ("<file>", "<toml>"):
            raise ConfigError(source, field, reading, exc.reason) from None
        raise
    return reading


# --------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Settings:
    """Everything a run depends on but its scenario and seed: a sweep variant, a tuning trial.

    ``planner_params``, ``solver_options``, ``tracker`` and ``sim`` are *complete* (every
    default filled in) JSON-compatible dicts, so :attr:`config_hash` names exactly what ran.
    ``scenario_overrides`` are dotted scenario fields applied over the reading's.
    """

    planner: str
    solver: str | None
    planner_params: dict[str, Any]
    solver_options: dict[str, Any]
    tracker: dict[str, Any]
    sim: dict[str, Any]
    reading: str
    scenario_overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def tracker_model(self) -> str:
        return str(self.tracker["model"])

    def to_dict(self) -> dict[str, Any]:
        return {
            "planner": self.planner,
            "solver": self.solver,
            "planner_params": self.planner_params,
            "solver_options": self.solver_options,
            "tracker": self.tracker,
            "scenario_overrides": self.scenario_overrides,
            "sim": self.sim,
            "reading": self.reading,
        }

    @property
    def config_hash(self) -> str:
        return stable_hash(self.to_dict())

    def run_config(self) -> dict[str, Any]:
        """These settings as a run-config document (``auvoa run --config`` replays them)."""
        doc: dict[str, Any] = {
            "reading": self.reading,
            "planner": {"name": self.planner, **self.planner_params},
        }
        if self.solver is not None:
            doc["solver"] = {"name": self.solver, **self.solver_options}
        doc["tracker"] = self.tracker
        doc["sim"] = self.sim
        if self.scenario_overrides:
            doc["scenario"] = dict(self.scenario_overrides)
        return drop_none(doc)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class RunSpec:
    """One episode, fully resolved: settings, the validated scenario and the seed."""

    settings: Settings
    scenario_name: str
    scenario: ScenarioSpec
    seed: int
    source: str = "spec"

    def run_config(self) -> dict[str, Any]:
        """The run as a run-config document, scenario and seed included."""
        doc = self.settings.run_config()
        doc["scenario"] = drop_none(self.scenario.model_dump(mode="json"))
        return {"seed": self.seed, **doc}


@dataclass(frozen=True)
class Where:
    """Where each setting came from, for one-line errors: ``(source, field)`` per part."""

    planner: tuple[str, str] = ("--planner", "planner")
    solver: tuple[str, str] = ("--solver", "solver")
    planner_params: tuple[str, str] = ("--set", "planner")
    solver_options: tuple[str, str] = ("--set", "solver")
    tracker: tuple[str, str] = ("--set", "tracker")
    sim: tuple[str, str] = ("--set", "sim")
    reading: tuple[str, str] = ("--reading", "reading")

    @classmethod
    def under(cls, source: str, prefix: str) -> Where:
        """Every part in one file under one field prefix (``variants.0.``)."""
        return cls(
            planner=(source, f"{prefix}planner"),
            solver=(source, f"{prefix}solver"),
            planner_params=(source, f"{prefix}planner"),
            solver_options=(source, f"{prefix}solver_options"),
            tracker=(source, f"{prefix}tracker"),
            sim=(source, f"{prefix}sim"),
            reading=(source, f"{prefix}reading"),
        )


def complete(
    *,
    planner: str | None = None,
    solver: str | None = None,
    planner_params: Mapping[str, Any] | None = None,
    solver_options: Mapping[str, Any] | None = None,
    tracker: Mapping[str, Any] | None = None,
    sim: Mapping[str, Any] | None = None,
    reading: str | None = None,
    scenario_overrides: Mapping[str, Any] | None = None,
    where: Where = Where(),
) -> Settings:
    """Validate partial settings and fill every default: the one place that does.

    ``None`` takes the default (:data:`DEFAULTS`); ``tracker`` is applied over
    :data:`DEFAULT_TRACKER`; the reading's planner parameters go below ``planner_params``.
    Every error is a one-line :class:`ConfigError` naming the part's place in ``where``.
    """
    from studies.factory import check_solver, planner_entry, validate_planner_params
    from toolkit.simulation import SimConfig
    from toolkit.tracking import TrackerConfig

    name = planner or DEFAULT_PLANNER
    entry = planner_entry(name, *where.planner)
    label = check_reading(reading or DEFAULT_READING, *where.reading)
    rs = reading_set(label)
    params = {**(rs.planner_params(name) if rs is not None else {}), **(planner_params or {})}
    psrc, pfield = where.planner_params
    try:
        pcfg = validate_planner_params(name, params, psrc)
    except ConfigError as exc:
        head = pfield.rsplit(".", 1)[0] + "." if "." in pfield else ""
        raise ConfigError(psrc, f"{head}{exc.field}", exc.value, exc.reason) from None
    except ImportError as exc:
        raise ConfigError(*where.planner, name, f"planner not available ({exc})") from None
    options: dict[str, Any] = {}
    if entry.needs_solver:
        import solvers

        solver = check_solver(solver or DEFAULT_SOLVER, *where.solver)
        osrc, ofield = where.solver_options
        try:
            options = _options_dict(solvers.make_options(solver, dict(solver_options or {})))
        except (ValueError, TypeError) as exc:
            raise ConfigError(
                osrc, ofield, dict(solver_options or {}), str(exc).splitlines()[0]
            ) from None
    elif solver is not None:
        raise ConfigError(*where.solver, solver, f"planner {name!r} takes no solver")
    elif solver_options:
        key = next(iter(solver_options))
        osrc, ofield = where.solver_options
        raise ConfigError(
            osrc, f"{ofield}.{key}", solver_options[key], f"planner {name!r} takes no solver"
        )
    tsrc, tfield = where.tracker
    try:
        tr = TrackerConfig.model_validate({**DEFAULT_TRACKER, **dict(tracker or {})})
    except ValidationError as exc:
        raise from_pydantic(exc, tsrc, prefix=tfield) from None
    ssrc, sfield = where.sim
    try:
        sm = SimConfig.model_validate(dict(sim or {}))
    except ValidationError as exc:
        raise from_pydantic(exc, ssrc, prefix=sfield) from None
    return Settings(
        planner=name,
        solver=solver if entry.needs_solver else None,
        planner_params=drop_none(pcfg.model_dump(mode="json")),
        solver_options=drop_none(options),
        tracker=drop_none(tr.model_dump(mode="json")),
        sim=drop_none(sm.model_dump(mode="json")),
        reading=label,
        scenario_overrides=dict(scenario_overrides or {}),
    )


def apply_params(settings: Settings, params: Mapping[str, Any], source: str = "trial") -> Settings:
    """``settings`` with dotted trial parameters (``planner.k_rep``, ``tracker.fuzzy.x``,
    ``solver.L``, ``sim.substeps``) applied on top, validated again."""
    from toolkit.scenarios import set_dotted

    parts = {
        "planner": copy.deepcopy(settings.planner_params),
        "solver": copy.deepcopy(settings.solver_options),
        "tracker": copy.deepcopy(settings.tracker),
        "sim": copy.deepcopy(settings.sim),
    }
    for name, value in params.items():
        section, _, key = name.partition(".")
        if section not in parts or not key:
            raise ConfigError(
                source,
                name,
                value,
                "must be SECTION.KEY with SECTION planner, solver, tracker or sim",
            )
        set_dotted(parts[section], key, value, source)
    return complete(
        planner=settings.planner,
        solver=settings.solver,
        planner_params=parts["planner"],
        solver_options=parts["solver"] if settings.solver is not None else None,
        tracker=parts["tracker"],
        sim=parts["sim"],
        reading=settings.reading,
        scenario_overrides=settings.scenario_overrides,
        where=Where(
            planner=(source, "planner"),
            solver=(source, "solver"),
            planner_params=(source, "planner"),
            solver_options=(source, "solver"),
            tracker=(source, "tracker"),
            sim=(source, "sim"),
            reading=(source, "reading"),
        ),
    )


def scenario_raw(
    name: str, settings: Settings, source: str = "scenario"
) -> tuple[dict[str, Any], str]:
    """The raw scenario dict of ``name`` under the settings' reading and overrides, and its
    source label (``FILE (with overrides)`` when anything changed it)."""
    from toolkit.scenarios import load_raw, set_dotted

    raw, src = load_raw(name)
    rs = reading_set(settings.reading)
    changed = bool(settings.scenario_overrides)
    if rs is not None:
        for k, v in rs.scenario_overrides(name).items():
            set_dotted(raw, k, v, "--reading")
            changed = True
    for k, v in settings.scenario_overrides.items():
        set_dotted(raw, k, v, source)
    return raw, f"{src} (with overrides)" if changed else src


def for_scenario(
    settings: Settings, scenario: str, seed: int, *, source: str = "scenario"
) -> RunSpec:
    """The :class:`RunSpec` of ``settings`` on ``scenario`` with ``seed`` (validated)."""
    from toolkit.scenarios import validate

    raw, src = scenario_raw(scenario, settings, source)
    spec = validate(raw, source=src)
    why = spec.episode_error()
    if why:
        raise ConfigError(src, "capture_radius", spec.capture_radius, why)
    return RunSpec(settings=settings, scenario_name=scenario, scenario=spec, seed=seed)


# --------------------------------------------------------------------------- the resolver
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


def read_run_config(path: str, *, allow: Sequence[str] = CONFIG_KEYS) -> dict[str, Any]:
    """A run-config file, its top-level keys and tables checked."""
    from toolkit.scenarios import read_toml

    cfg = read_toml(path)
    for key, value in cfg.items():
        if key not in allow:
            known = ", ".join(k for k in allow if k not in ("seed", "reading"))
            extra = [k for k in ("seed", "reading") if k in allow]
            raise ConfigError(
                str(path),
                key,
                value,
                f"unknown section (known: {known}"
                + (f", and {', '.join(extra)})" if extra else ")"),
            )
        if key in SECTIONS and not isinstance(value, Mapping):
            raise ConfigError(str(path), key, value, "must be a table")
    return cfg


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and "." not in k:
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def resolve(
    scenario: str,
    *,
    planner: str | None = None,
    solver: str | None = None,
    reading: str | None = None,
    config_file: str | None = None,
    sets: Sequence[str] = (),
    seed: int | None = None,
) -> RunSpec:
    """Resolve one run from a scenario, a run-config file, flags and ``--set`` overrides.

    ``seed`` None takes the config file's ``seed`` (or 0); ``reading`` None the file's
    ``reading`` (or ``primary``). Every error is a one-line :class:`ConfigError` naming the
    flag, file or field and the value.
    """
    cfg: dict[str, Any] = {}
    src = "--config"
    if config_file:
        cfg = read_run_config(config_file)
        src = str(config_file)
    file_seed = _config_seed(cfg, src)
    sc = _section(cfg, "scenario", src)
    pl = _section(cfg, "planner", src)
    so = _section(cfg, "solver", src)
    tr = _section(cfg, "tracker", src)
    sm = _section(cfg, "sim", src)
    file_planner = pl.pop("name", None)
    file_solver = so.pop("name", None)
    where = {
        "planner": ("--planner", "planner")
        if planner or file_planner is None
        else (src, "planner.name"),
        "solver": ("--solver", "solver") if solver or file_solver is None else (src, "solver.name"),
        "reading": ("--reading", "reading")
        if reading or "reading" not in cfg
        else (src, "reading"),
        "planner_params": (src, "planner"),
        "solver_options": (src, "solver"),
        "tracker": (src, "tracker"),
        "sim": (src, "sim"),
    }
    scenario_sets: set[str] = set()
    scen = _flatten(sc)
    file_pl = dict(pl)  # the file's own planner values: a bad one is the file's, not --set's
    for key, value in parse_sets(sets):
        head, _, rest = key.partition(".")
        if head in ("planner", "solver", "tracker", "sim") and rest:
            target = {"planner": pl, "solver": so, "tracker": tr, "sim": sm}[head]
            from toolkit.scenarios import set_dotted

            set_dotted(target, rest, value, "--set")
            if head == "planner":
                file_pl.pop(rest.split(".", 1)[0], None)
            where[{"planner": "planner_params", "solver": "solver_options"}.get(head, head)] = (
                "--set",
                head,
            )
        else:
            scen[key] = value
            scenario_sets.add(key)
    if config_file and file_pl and where["planner_params"][0] == "--set":
        from studies.factory import planner_entry, validate_planner_params

        name = planner or file_planner or DEFAULT_PLANNER
        planner_entry(name, *where["planner"])  # an unknown name is named as written
        validate_planner_params(name, file_pl, src)
    settings = complete(
        planner=planner or file_planner,
        solver=solver or file_solver,
        planner_params=pl,
        solver_options=so,
        tracker=tr,
        sim=sm,
        reading=reading or cfg.get("reading"),
        scenario_overrides=scen,
        where=Where(**where),
    )
    try:
        spec = for_scenario(
            settings, scenario, seed if seed is not None else (file_seed or 0), source="--set"
        )
    except ConfigError as exc:
        # Blame the user's own words: the --set or the config key that set the field.
        if exc.field in scenario_sets:
            raise ConfigError("--set", exc.field, exc.value, exc.reason) from None
        if exc.field == "t_max" and "dt" in scenario_sets:  # the step count t_max / dt
            raise ConfigError("--set", "dt", scen.get("dt"), exc.reason) from None
        if exc.field in scen or any(exc.field.startswith(f"{k}.") for k in scen):
            raise ConfigError(src, f"scenario.{exc.field}", exc.value, exc.reason) from None
        raise
    return RunSpec(
        settings=spec.settings,
        scenario_name=spec.scenario_name,
        scenario=spec.scenario,
        seed=spec.seed,
        source=src,
    )


# --------------------------------------------------------------------------- the runner
def build(spec: RunSpec | Settings) -> tuple[Any, str | None]:
    """The planner of a spec (with its minimiser) and the solver name it runs."""
    from studies.factory import make_planner

    s = spec.settings if isinstance(spec, RunSpec) else spec
    pl, _, solver = make_planner(
        s.planner, s.planner_params, solver=s.solver, solver_options=s.solver_options
    )
    return pl, solver


def run(spec: RunSpec, *, wrap: Any = None) -> tuple[Any, dict[str, Any]]:
    """Simulate one episode of ``spec``: the episode and its metrics dict.

    The metrics name the solver, the tracker model and the reading the episode ran under.
    ``wrap``: called on the built planner; the episode runs the planner it returns (the
    animation's prediction recorder).
    """
    from toolkit.simulation import SimConfig, run_episode
    from toolkit.tracking import TrackerConfig

    s = spec.settings
    planner, solver = build(spec)
    if wrap is not None:
        planner = wrap(planner)
    ep = run_episode(
        spec.scenario,
        planner,
        tracker_config=TrackerConfig.model_validate(s.tracker),
        seed=spec.seed,
        sim=SimConfig.model_validate(s.sim),
    )
    metrics = ep.metrics.with_solver(solver).to_dict()
    metrics["tracker"] = s.tracker_model
    metrics["reading"] = s.reading
    return ep, metrics


def run_config_toml(spec: RunSpec, extra: Mapping[str, Any] | None = None) -> str:
    """The resolved run as TOML (``auvoa run --config`` replays it, seed and reading included)."""
    import tomli_w

    header = "".join(f"# {k} = {v}\n" for k, v in (extra or {}).items())
    return header + tomli_w.dumps(spec.run_config())
