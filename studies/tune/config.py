"""Tuning configuration: search space, suite, objective, storage URL.

A tuning config is TOML (``auvoa tune --config FILE``; flags override it)::

    study = "sa-paper"
    planner = "scd-sapf"
    solver = "sa"
    suite = "paper"                       # or { scenarios = [...], seeds = [...] }
    objective = "weighted"                # or "multi" (NSGA-II, three objectives)
    trials = 100                          # COMPLETE trials wanted in total
    seed = 0                              # sampler seed (each worker derives its own)
    storage = "tune.log"                  # journal file (default), sqlite:///x.db, postgresql://...

    [weights]                             # the weighted objective (docs/tuning.md)
    failure = 1.0
    time = 0.3
    yaw = 0.1

    [base]                                # fixed settings the search space modifies
    planner = { k_rep = 5.0 }
    solver = { L = 110 }
    tracker = { model = "imm-igauss" }

    [[space]]                             # dotted names: section.key[.key...]
    name = "solver.T0"
    low = 0.1
    high = 10.0
    log = true

    [[space]]
    name = "solver.L"
    type = "int"
    low = 20
    high = 200

    [[space]]
    name = "tracker.model"
    choices = ["igauss", "imm-igauss"]

Without ``[[space]]`` the planner's default space is used (:data:`DEFAULT_SPACES`).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from studies.sweep.config import stable_hash
from toolkit.errors import ConfigError, from_pydantic
from toolkit.limits import MAX_SEED, MAX_TRIALS

SECTIONS = ("planner", "solver", "tracker", "sim")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Param(_Model):
    """One search dimension: a float or int range (optionally log), or a categorical."""

    name: str
    type: Literal["float", "int", "categorical"] | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _shape(self) -> Param:
        kind = self.kind
        if kind == "categorical":
            if not self.choices:
                raise ValueError(f"@choices={self.choices!r} a categorical needs choices")
        else:
            if self.low is None or self.high is None:
                raise ValueError(f"@low={self.low!r} a {kind} range needs low and high")
            if not self.low < self.high:
                raise ValueError(f"@low={self.low!r} must be below high ({self.high})")
            if self.log and self.low <= 0:
                raise ValueError(f"@low={self.low!r} a log range needs low > 0")
        return self

    @property
    def kind(self) -> str:
        if self.type is not None:
            return self.type
        return "categorical" if self.choices is not None else "float"

    @property
    def section(self) -> str:
        return self.name.split(".", 1)[0]

    @property
    def key(self) -> str:
        return self.name.split(".", 1)[1] if "." in self.name else ""


class Weights(_Model):
    """Weights of the single objective (each term is a mean over the suite's episodes)."""

    failure: float = Field(default=1.0, ge=0.0)
    time: float = Field(default=0.3, ge=0.0)
    yaw: float = Field(default=0.1, ge=0.0)


class SuiteSpec(_Model):
    """A custom suite: every scenario with every seed."""

    scenarios: list[str] = Field(min_length=1)
    seeds: list[Annotated[int, Field(ge=0, le=MAX_SEED)]] = [0]


class Base(_Model):
    planner: dict[str, Any] = {}
    solver: dict[str, Any] = {}
    tracker: dict[str, Any] = {}
    sim: dict[str, Any] = {}


class TuneFile(_Model):
    study: str | None = None
    planner: str = "scd-sapf"
    solver: str | None = None
    suite: str | SuiteSpec = "paper"
    objective: Literal["weighted", "multi"] = "weighted"
    trials: int = Field(default=50, ge=1, le=MAX_TRIALS)
    seed: int = Field(default=0, ge=0, le=MAX_SEED)
    storage: str | None = None
    weights: Weights = Weights()
    base: Base = Base()
    space: list[Param] = []


#: Default search spaces per planner. SA: the paper's Algorithm 2 schedule; SCD-SAPF: the
#: Eq. (20) cost weights and the fuzzy lambda's input scales (Table 2); TAPF: Eq. (4)-(7) gains.
DEFAULT_SPACES: dict[str, tuple[Param, ...]] = {
    "scd-sapf": (
        Param(name="solver.T0", low=0.1, high=10.0, log=True),
        Param(name="solver.Tf", low=1e-4, high=1e-2, log=True),
        Param(name="solver.cooling", low=0.5, high=0.95),
        Param(name="solver.L", type="int", low=20, high=200, log=True),
        Param(name="tracker.fuzzy.acceleration_scale", low=0.2, high=5.0, log=True),
        Param(name="tracker.fuzzy.innovation_scale", low=1.0, high=6.0),
        Param(name="planner.cost.weights.risk", low=1.0, high=100.0, log=True),
        Param(name="planner.cost.weights.heading", low=0.01, high=10.0, log=True),
        Param(name="planner.cost.weights.speed", low=0.05, high=5.0, log=True),
        Param(name="planner.cost.weights.goal", low=0.05, high=5.0, log=True),
        Param(name="planner.cost.weights.approach", low=0.0, high=30.0),
    ),
    "tapf": (
        Param(name="planner.k_att", low=0.2, high=5.0, log=True),
        Param(name="planner.k_rep", low=0.5, high=50.0, log=True),
        Param(name="planner.rho_0", low=1.0, high=8.0),
    ),
    # The baselines of docs/planners.md: horizon, widening and the terms each one weighs.
    "vo": (
        Param(name="planner.horizon_s", low=2.0, high=20.0, log=True),
        Param(name="planner.safety.margin", low=0.0, high=2.0),
        Param(name="planner.safety.sqrt_scale", low=0.0, high=4.0),
    ),
    "dwa": (
        Param(name="planner.n_steps", type="int", low=6, high=30),
        Param(name="planner.weights.heading", low=0.1, high=5.0, log=True),
        Param(name="planner.weights.clearance", low=0.05, high=5.0, log=True),
        Param(name="planner.weights.velocity", low=0.05, high=5.0, log=True),
        Param(name="planner.clearance_cap", low=1.0, high=8.0),
        Param(name="planner.yaw_rate_cap", low=0.2, high=1.5),
        Param(name="planner.safety.margin", low=0.0, high=2.0),
    ),
    "sbmpc": (
        Param(name="planner.n_steps", type="int", low=40, high=100),
        Param(name="planner.k_coll", low=2.0, high=200.0, log=True),
        Param(name="planner.kappa", low=0.3, high=30.0, log=True),
        Param(name="planner.close_distance", low=2.0, high=20.0),
        Param(name="planner.k_p", low=0.5, high=10.0, log=True),
        Param(name="planner.k_chi", low=0.2, high=5.0, log=True),
        Param(name="planner.safety.margin", low=0.0, high=2.0),
    ),
}

_STUDY_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class TuneConfig:
    """A resolved tuning run (everything but the worker count and ``--resume``)."""

    study: str
    planner: str
    solver: str | None
    suite: str
    episodes: tuple[tuple[str, int], ...]
    objective: str
    trials: int
    seed: int
    storage: str
    weights: Weights
    base: Base
    space: tuple[Param, ...]

    def identity(self) -> dict[str, Any]:
        """What must match when a study is resumed (not trials, seed, storage)."""
        return {
            "planner": self.planner,
            "solver": self.solver,
            "episodes": [list(e) for e in self.episodes],
            "objective": self.objective,
            "weights": self.weights.model_dump(),
            "base": self.base.model_dump(),
            "space": [p.model_dump() for p in self.space],
        }

    @property
    def identity_hash(self) -> str:
        return stable_hash(self.identity())

    def to_json(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "suite": self.suite,
            "trials": self.trials,
            "seed": self.seed,
            "storage": redact_storage(self.storage),
            **self.identity(),
        }

    def settings(self, params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
        """Base settings with trial parameters applied: ``{"planner": {...}, "solver": ...}``."""
        from toolkit.scenarios import set_dotted

        out = {s: copy.deepcopy(getattr(self.base, s)) for s in SECTIONS}
        # A list element (tracker.fuzzy.output_levels.2) needs the whole list: such sections
        # start from their complete defaults.
        for section in {n.split(".", 1)[0] for n in params if _indexed(n)}:
            out[section] = self.complete(section, out[section])
        for name, value in params.items():
            section, _, key = name.partition(".")
            set_dotted(out[section], key, value, "trial")
        return out

    def complete(self, section: str, values: Mapping[str, Any]) -> dict[str, Any]:
        """``values`` of a section with every default filled in (``None`` values dropped)."""
        from dataclasses import asdict

        if section == "planner":
            from studies.factory import validate_planner_params

            full = validate_planner_params(self.planner, values, "tune").model_dump(mode="json")
        elif section == "solver":
            import solvers

            full = asdict(solvers.make_options(self.solver or "sa", dict(values)))
        elif section == "tracker":
            from toolkit.tracking import TrackerConfig

            full = TrackerConfig.model_validate(dict(values)).model_dump(mode="json")
        else:
            from toolkit.simulation import SimConfig

            full = SimConfig.model_validate(dict(values)).model_dump(mode="json")
        return _drop_none(full)


def _indexed(name: str) -> bool:
    return any(part.isdigit() for part in name.split("."))


def _drop_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [_drop_none(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- storage URLs
_USERINFO = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*://)([^/?#@]*)@")
_QUERY_PASSWORD = re.compile(r"([?&]password=)[^&#]*", re.IGNORECASE)


def redact_storage(url: str) -> str:
    """``url`` with its password replaced by ``***`` (in the user info or a ``password=`` query
    parameter), for messages, logs and files: ``postgresql://u:***@host/db``. A journal path or
    a URL without a password is returned unchanged."""
    text = str(url)
    m = _USERINFO.match(text)
    if m and ":" in m.group(2):
        user = m.group(2).split(":", 1)[0]
        text = f"{m.group(1)}{user}:***@{text[m.end() :]}"
    return _QUERY_PASSWORD.sub(r"\1***", text)


def parse_storage(url: str, source: str = "--storage") -> tuple[str, str]:
    """``(kind, target)``: ``("journal", path)`` or ``("rdb", url)``.

    A plain path or ``file://`` URL is an Optuna journal file; ``sqlite:///...`` and
    ``postgresql[+driver]://...`` go to ``optuna.storages.RDBStorage`` unchanged. Any other
    scheme is a :class:`ConfigError`.
    """
    text = str(url)
    m = re.match(r"^([A-Za-z][A-Za-z0-9+.-]*)://", text)
    if not m:
        if not text.strip():
            raise ConfigError(source, "storage", text, "empty storage")
        return "journal", text
    scheme = m.group(1).lower()
    if scheme == "file":
        rest = text[len("file://") :]
        if not rest.startswith("/"):
            raise ConfigError(source, "storage", text, "a file:// URL needs an absolute path")
        return "journal", rest
    if scheme == "sqlite":
        return "rdb", text
    if scheme == "postgresql" or scheme.startswith("postgresql+"):
        return "rdb", text
    raise ConfigError(
        source,
        "storage",
        redact_storage(text),
        f"unsupported storage URL scheme {scheme!r} "
        "(use a journal file path, file://, sqlite:/// or postgresql://)",
    )


def default_storage(study: str) -> str:
    return f"{study}.optuna.log"


# --------------------------------------------------------------------------- resolution
def _check_space(cfg: TuneFile, space: tuple[Param, ...], source: str) -> None:
    names = [p.name for p in space]
    for i, p in enumerate(space):
        if p.section not in SECTIONS or not p.key:
            raise ConfigError(
                source,
                f"space.{i}.name",
                p.name,
                f"must be SECTION.KEY with SECTION one of {', '.join(SECTIONS)}",
            )
        if names.index(p.name) != i:
            raise ConfigError(source, f"space.{i}.name", p.name, "parameter listed twice")
        if p.section == "solver" and cfg.planner != "scd-sapf" and not _needs_solver(cfg.planner):
            raise ConfigError(
                source, f"space.{i}.name", p.name, f"planner {cfg.planner!r} takes no solver"
            )


def _needs_solver(planner: str) -> bool:
    from studies.factory import PLANNERS

    return PLANNERS[planner].needs_solver


def _probe(cfg: TuneConfig, source: str) -> None:
    """Build every component at the low end, middle and high end of the space: a bad name or
    an impossible range fails here, not in trial 37."""
    from studies.factory import make_planner
    from toolkit.simulation import SimConfig
    from toolkit.tracking import TrackerConfig

    def value(p: Param, where: float) -> Any:
        if p.kind == "categorical":
            assert p.choices is not None
            return p.choices[min(int(where * len(p.choices)), len(p.choices) - 1)]
        assert p.low is not None and p.high is not None
        v = p.low + where * (p.high - p.low)
        return round(v) if p.kind == "int" else v

    for where in (0.0, 0.5, 1.0):
        params = {p.name: value(p, where) for p in cfg.space}
        try:
            s = cfg.settings(params)
        except ConfigError as exc:
            raise ConfigError(source, "space", exc.field, exc.reason) from None
        try:
            make_planner(
                cfg.planner,
                s["planner"],
                solver=cfg.solver,
                solver_options=s["solver"],
                source=source,
            )
        except ConfigError as exc:
            raise ConfigError(source, exc.field, exc.value, exc.reason) from None
        for section, model in (("tracker", TrackerConfig), ("sim", SimConfig)):
            try:
                model.model_validate(s[section])
            except ValidationError as exc:
                raise from_pydantic(exc, source, prefix=section) from None


def resolve_tune(
    raw: Mapping[str, Any], *, source: str, base_dir: Path | None = None
) -> TuneConfig:
    """Validate a raw tuning dict (file contents with flag overrides applied)."""
    from studies.factory import DEFAULT_SOLVER, PLANNERS
    from studies.tune.suites import suite_episodes

    try:
        cfg = TuneFile.model_validate(dict(raw))
    except ValidationError as exc:
        raise from_pydantic(exc, source) from None
    if cfg.planner not in PLANNERS:
        raise ConfigError(
            source, "planner", cfg.planner, f"unknown planner (known: {', '.join(PLANNERS)})"
        )
    solver = cfg.solver
    if PLANNERS[cfg.planner].needs_solver:
        import solvers

        solver = solver or DEFAULT_SOLVER
        if solver not in solvers.available():
            raise ConfigError(
                source,
                "solver",
                solver,
                f"unknown solver (known: {', '.join(solvers.available())})",
            )
    elif solver is not None:
        raise ConfigError(source, "solver", solver, f"planner {cfg.planner!r} takes no solver")
    space = tuple(cfg.space) or DEFAULT_SPACES.get(cfg.planner, ())
    if not space:
        raise ConfigError(source, "space", [], f"no default space for {cfg.planner!r}: give one")
    _check_space(cfg, space, source)
    suite_name, episodes = suite_episodes(cfg.suite, source)
    study = cfg.study or f"{cfg.planner}-{suite_name}-{cfg.objective}"
    if not _STUDY_RE.match(study):
        raise ConfigError(source, "study", study, "study names are letters, digits and _.+-")
    storage = cfg.storage or default_storage(study)
    kind, target = parse_storage(storage, source)
    if kind == "journal" and base_dir is not None and not Path(target).is_absolute():
        storage = str(base_dir / target) if cfg.storage else storage
    out = TuneConfig(
        study=study,
        planner=cfg.planner,
        solver=solver,
        suite=suite_name,
        episodes=episodes,
        objective=cfg.objective,
        trials=cfg.trials,
        seed=cfg.seed,
        storage=storage,
        weights=cfg.weights,
        base=cfg.base,
        space=space,
    )
    _probe(out, source)
    return out


def load_tune(path: str | Path | None, *, overrides: Mapping[str, Any] | None = None) -> TuneConfig:
    """A tuning config from a file (or none) with flag ``overrides`` (None values ignored)."""
    from toolkit.scenarios import read_toml

    raw: dict[str, Any] = {}
    source, base_dir = "tune", None
    if path is not None:
        p = Path(path)
        raw, source, base_dir = read_toml(p), str(p), p.parent
    raw.update({k: v for k, v in (overrides or {}).items() if v is not None})
    return resolve_tune(raw, source=source, base_dir=base_dir)
