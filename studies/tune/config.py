"""Tuning configuration: search space, suite, objective, storage URL.

A tuning config is TOML (``auvoa tune --config FILE``; flags override it)::

    study = "sa-paper"
    planner = "scd-sapf"
    solver = "sa"
    reading = "primary"                   # reading set of the paper (or "none", a file)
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

Without ``[[space]]`` the default space is what the registry declares (:func:`default_space`):
the solver's ``SEARCH_SPACE`` (when the planner takes one), then the planner's. Every trial is
a :class:`studies.spec.Settings` built by the run spec's resolver from ``[base]``, the planner,
solver and ``reading`` (default ``primary``) with the same defaults as ``auvoa run`` (tracker
imm-igauss), and ``--export`` writes it complete, reading named.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from studies.redact import redact_url as redact_storage  # the one redaction (studies.redact)
from studies.spec import Settings, stable_hash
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
    reading: str | None = None
    suite: str | SuiteSpec = "paper"
    objective: Literal["weighted", "multi"] = "weighted"
    trials: int = Field(default=50, ge=1, le=MAX_TRIALS)
    seed: int = Field(default=0, ge=0, le=MAX_SEED)
    storage: str | None = None
    weights: Weights = Weights()
    base: Base = Base()
    space: list[Param] = []


def default_space(planner: str, solver: str | None) -> tuple[Param, ...]:
    """``tune``'s default space: what the registry declares for the solver (when the planner
    takes one) and the planner (``SEARCH_SPACE`` of their modules), validated."""
    from studies.factory import search_space

    out = []
    for raw in search_space(planner, solver):
        try:
            out.append(Param.model_validate(raw))
        except ValidationError as exc:
            raise from_pydantic(exc, f"SEARCH_SPACE of {planner}/{solver}") from None
    return tuple(out)


_STUDY_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class TuneConfig:
    """A resolved tuning run (everything but the worker count and ``--resume``).

    ``base_settings`` is the run spec every trial starts from (:func:`studies.spec.complete`
    over ``[base]``, the planner, solver and reading: the same defaults as ``auvoa run``);
    a trial is :meth:`trial_settings`, the base with the trial's parameters applied.
    """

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
    reading: str = "primary"
    base_settings: Settings | None = None

    def identity(self) -> dict[str, Any]:
        """What must match when a study is resumed (not trials, seed, storage)."""
        return {
            "planner": self.planner,
            "solver": self.solver,
            "reading": self.reading,
            "episodes": [list(e) for e in self.episodes],
            "objective": self.objective,
            "weights": self.weights.model_dump(),
            "base": self.base.model_dump(),
            "space": [p.model_dump() for p in self.space],
        }

    @property
    def identity_hash(self) -> str:
        return stable_hash(self.identity())

    @property
    def tracker(self) -> str:
        """The base tracker model (a trial may tune ``tracker.model``)."""
        return self._base().tracker_model

    def to_json(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "suite": self.suite,
            "trials": self.trials,
            "seed": self.seed,
            "storage": redact_storage(self.storage),
            "tracker": self.tracker,
            **self.identity(),
        }

    def _base(self) -> Settings:
        if self.base_settings is not None:
            return self.base_settings
        return base_settings(self.planner, self.solver, self.base, self.reading, "tune")

    def trial_settings(self, params: Mapping[str, Any]) -> Settings:
        """The run spec of a trial: the base settings with ``params`` applied, validated."""
        from studies.spec import apply_params

        return apply_params(self._base(), params, "trial")

    def settings(self, params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
        """A trial's complete sections: ``{"planner": {...}, "solver": ..., "tracker", "sim"}``."""
        s = self.trial_settings(params)
        return {
            "planner": s.planner_params,
            "solver": s.solver_options,
            "tracker": s.tracker,
            "sim": s.sim,
        }

    def export_doc(self, params: Mapping[str, Any]) -> dict[str, Any]:
        """A trial as a run config: every setting complete and the reading named, so
        ``auvoa run --config`` (and a compare variant) replays the trial exactly."""
        return self.trial_settings(params).run_config()


def base_settings(
    planner: str, solver: str | None, base: Base, reading: str | None, source: str
) -> Settings:
    """The run spec of ``[base]`` (the settings a trial's parameters modify)."""
    from studies.spec import Where, complete

    return complete(
        planner=planner,
        solver=solver,
        planner_params=base.planner,
        solver_options=base.solver,
        tracker=base.tracker,
        sim=base.sim,
        reading=reading,
        where=Where(
            planner=(source, "planner"),
            solver=(source, "solver"),
            planner_params=(source, "base.planner"),
            solver_options=(source, "base.solver"),
            tracker=(source, "base.tracker"),
            sim=(source, "base.sim"),
            reading=(source, "reading"),
        ),
    )


def distributions(cfg: TuneConfig) -> dict[str, Any]:
    """Optuna distributions of the search space (every worker asks with all of them)."""
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    out: dict[str, Any] = {}
    for p in cfg.space:
        if p.kind == "categorical":
            out[p.name] = CategoricalDistribution(p.choices or [])
        elif p.kind == "int":
            assert p.low is not None and p.high is not None
            step = int(p.step) if p.step and not p.log else 1
            out[p.name] = IntDistribution(int(p.low), int(p.high), log=p.log, step=step)
        else:
            assert p.low is not None and p.high is not None
            out[p.name] = FloatDistribution(
                p.low, p.high, log=p.log, step=None if p.log else p.step
            )
    return out


# --------------------------------------------------------------------------- storage URLs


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
    if scheme == "sqlite" or scheme == "postgresql" or scheme.startswith("postgresql+"):
        from studies.tune.rdb import check_rdb_url

        return "rdb", check_rdb_url(text, source)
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
    from studies.factory import planner_entry

    names = [p.name for p in space]
    needs_solver = planner_entry(cfg.planner, source).needs_solver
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
        if p.section == "solver" and not needs_solver:
            raise ConfigError(
                source, f"space.{i}.name", p.name, f"planner {cfg.planner!r} takes no solver"
            )


def _probe(cfg: TuneConfig, source: str) -> None:
    """Build every component at the low end, middle and high end of the space: a bad name or
    an impossible range fails here, not in trial 37."""
    from studies.spec import build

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
            build(cfg.trial_settings(params))
        except ConfigError as exc:
            raise ConfigError(source, exc.field, exc.value, exc.reason) from None


def resolve_tune(
    raw: Mapping[str, Any], *, source: str, base_dir: Path | None = None
) -> TuneConfig:
    """Validate a raw tuning dict (file contents with flag overrides applied)."""
    from studies.tune.suites import suite_episodes

    try:
        cfg = TuneFile.model_validate(dict(raw))
    except ValidationError as exc:
        raise from_pydantic(exc, source) from None
    base = base_settings(cfg.planner, cfg.solver, cfg.base, cfg.reading, source)
    solver = base.solver
    space = tuple(cfg.space) or default_space(cfg.planner, solver)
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
        reading=base.reading,
        base_settings=base,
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
    flags = {k: v for k, v in (overrides or {}).items() if v is not None}
    raw.update(flags)
    # A relative journal path in the file is the file's (beside it); one given as a flag is the
    # user's, relative to the working directory like every other path on the command line.
    if "storage" in flags:
        base_dir = None
    return resolve_tune(raw, source=source, base_dir=base_dir)
