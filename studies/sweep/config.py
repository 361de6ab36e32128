"""Study configuration: planners x solvers x scenarios x seeds, with named variants.

A study config is a TOML file validated into :class:`StudyConfig` (unknown keys rejected)::

    name = "smoke"
    planners = ["tapf", "scd-sapf"]        # one default variant per planner (x solvers)
    solvers = ["sa"]                       # for planners that optimise; ignored by the others
    scenarios = [
        "paper-s4",                         # a registered id
        "my/scenario.toml",                 # a scenario file (relative to the config file)
        "family:crossing-port/seed=3/index=7",          # one family case
        { family = "head-on", count = 10, seed = 0 },   # ten family cases
        "family:multi/count=5/seed=1",      # the same, as a string (also on the command line)
    ]
    seeds = 2                              # episode seeds 0, 1 (or a list; see seed_entropy)
    baseline = "tapf"                      # paired differences against this variant
    reading = "primary"                    # reading set of the paper (default; or "none", a file)
    out = "results/smoke.parquet"          # the result store (a path or file:// URL)

    [[variants]]                           # named variants (ablations); added to the above
    name = "no-imm"
    planner = "scd-sapf"
    solver = "sa"
    tracker = { model = "igauss" }
    planner_params = { k_rep = 10.0 }
    solver_options = { L = 50 }
    scenario_overrides = { "sensor.noise_std" = 0.3 }
    sim = { substeps = 10 }

    [[conditions]]                         # optional: every variant runs under each condition
    name = "eq2-current"                   # variant "no-imm" becomes "no-imm@eq2-current"
    scenario_overrides = { "vehicle.plant" = "eq2", "current.speed" = 0.5 }

Every variant is resolved at load time by the run spec (:func:`studies.spec.complete`, the
same resolver and defaults as ``auvoa run``): planner parameters, solver options, tracker
and simulator settings are validated and filled with their defaults, and the reading named
(a variant's own ``reading``, else its ``config`` file's, else the study's), so a variant's
:attr:`Variant.config_hash` names exactly what ran. A variant's ``config`` without a planner
runs the default planner, as ``auvoa run --config`` does. Errors are one-line
:class:`~toolkit.errors.ConfigError` naming the file, the field and the value.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from studies.spec import Settings, stable_hash
from toolkit.errors import MISSING, ConfigError, from_pydantic
from toolkit.limits import MAX_FAMILY_COUNT, MAX_SEED, MAX_SEED_COUNT

#: Default result file name when neither the config nor ``--out`` gives one.
DEFAULT_OUT = "{name}.parquet"
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class FamilyRef(_Model):
    """``count`` cases (``index = 0 .. count - 1``) of a scenario family under ``seed``."""

    family: str
    count: int = Field(ge=1, le=MAX_FAMILY_COUNT)
    seed: int = Field(default=0, ge=0, le=MAX_SEED)


class VariantSpec(_Model):
    """A named configuration of one planner (and solver).

    ``config`` names a run-config file (``auvoa run --config``, ``auvoa tune --export``): its
    ``[planner]``, ``[solver]``, ``[tracker]`` and ``[sim]`` tables are the variant's starting
    point, and the fields given here override them.
    """

    name: str
    planner: str | None = None
    config: str | None = None
    solver: str | None = None
    planner_params: dict[str, Any] = {}
    solver_options: dict[str, Any] = {}
    tracker: dict[str, Any] = {}
    scenario_overrides: dict[str, Any] = {}
    sim: dict[str, Any] = {}
    reading: str | None = None


class ConditionSpec(_Model):
    """A named set of scenario overrides applied to every variant (a robustness axis)."""

    name: str
    description: str = ""
    scenario_overrides: dict[str, Any] = {}


class StudyConfig(_Model):
    """The raw study config (before variants are resolved)."""

    name: str = "study"
    description: str = ""
    planners: list[str] = []
    solvers: list[str] = []
    variants: list[VariantSpec] = []
    conditions: list[ConditionSpec] = []
    scenarios: list[str | FamilyRef] = []
    seeds: int | list[int] = 1
    seed_entropy: int | None = Field(default=None, ge=0, le=MAX_SEED)
    baseline: str | None = None
    out: str | None = None
    tracker: dict[str, Any] = {}
    sim: dict[str, Any] = {}
    reading: str | None = None


@dataclass(frozen=True)
class Variant:
    """A resolved variant: a name and its :class:`studies.spec.Settings` (complete: every
    default filled in, the reading named), so :attr:`config_hash` names exactly what ran."""

    name: str
    settings: Settings

    @property
    def planner(self) -> str:
        return self.settings.planner

    @property
    def solver(self) -> str | None:
        return self.settings.solver

    @property
    def planner_params(self) -> dict[str, Any]:
        return self.settings.planner_params

    @property
    def solver_options(self) -> dict[str, Any]:
        return self.settings.solver_options

    @property
    def tracker(self) -> dict[str, Any]:
        return self.settings.tracker

    @property
    def sim(self) -> dict[str, Any]:
        return self.settings.sim

    @property
    def scenario_overrides(self) -> dict[str, Any]:
        return self.settings.scenario_overrides

    @property
    def reading(self) -> str:
        return self.settings.reading

    def resolved(self) -> dict[str, Any]:
        """The configuration that determines the results (the name is a label, not part)."""
        return self.settings.to_dict()

    @property
    def config_hash(self) -> str:
        return self.settings.config_hash


@dataclass(frozen=True)
class Study:
    """A resolved study: variants, scenario names (expanded), seeds, and where results go."""

    name: str
    description: str
    variants: tuple[Variant, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    seed_entropy: int | None
    baseline: str | None
    out: Path
    source: str

    def to_dict(self) -> dict[str, Any]:
        """The resolved study as plain JSON (recorded in the result file's metadata)."""
        return {
            "name": self.name,
            "description": self.description,
            "variants": [{"name": v.name, **v.resolved()} for v in self.variants],
            "scenarios": list(self.scenarios),
            "seeds": list(self.seeds),
            "seed_entropy": self.seed_entropy,
            "baseline": self.baseline,
            "source": self.source,
        }

    @property
    def study_hash(self) -> str:
        d = self.to_dict()
        d.pop("source")
        return stable_hash(d)


# --------------------------------------------------------------------------- storage URL
def parse_out(value: str, source: str, field: str = "out", base: Path | None = None) -> Path:
    """A result-store location: a local path or ``file://`` URL ending in ``.parquet``."""
    text = str(value)
    m = re.match(r"^([A-Za-z][A-Za-z0-9+.-]*)://(.*)$", text)
    if m:
        scheme, rest = m.group(1).lower(), m.group(2)
        if scheme != "file":
            raise ConfigError(
                source,
                field,
                text,
                f"unsupported storage URL scheme {scheme!r} (use a path or file://)",
            )
        if rest.startswith("localhost/"):
            rest = rest[len("localhost") :]
        if not rest.startswith("/"):
            raise ConfigError(source, field, text, "a file:// URL needs an absolute path")
        text = rest
    p = Path(text)
    if p.suffix != ".parquet":
        raise ConfigError(source, field, value, "the result store must be a .parquet file")
    if base is not None and not p.is_absolute():
        p = base / p
    return p


# --------------------------------------------------------------------------- scenarios
def _family_string(text: str, source: str, field: str) -> list[str] | None:
    """Expand ``family:NAME/count=N[/seed=S]``; None if ``text`` has no ``count``."""
    if not text.startswith("family:") or "/count=" not in text:
        return None
    head, *parts = text.split("/")
    values: dict[str, str] = {}
    for part in parts:
        key, _, v = part.partition("=")
        if key not in ("count", "seed") or key in values or not v.isdigit():
            raise ConfigError(
                source, field, text, "expected family:NAME/count=N[/seed=S] (integers >= 0)"
            )
        values[key] = v
    return _expand_family(
        FamilyRef.model_validate(
            {
                "family": head.removeprefix("family:"),
                "count": int(values["count"]),
                "seed": int(values.get("seed", "0")),
            }
        ),
        source,
        field,
    )


def _expand_family(ref: FamilyRef, source: str, field: str) -> list[str]:
    from toolkit.scenarios.families import expand, family_names

    if ref.family not in family_names():
        raise ConfigError(
            source, field, ref.family, f"unknown family (known: {', '.join(family_names())})"
        )
    return expand(ref.family, seed=ref.seed, count=ref.count)


def expand_scenarios(
    items: Sequence[str | FamilyRef], source: str, base: Path | None = None
) -> list[str]:
    """Scenario names of a study, family references expanded; each is checked to load."""
    from toolkit.scenarios import load_raw

    out: list[str] = []
    for i, item in enumerate(items):
        field = f"scenarios.{i}"
        if isinstance(item, FamilyRef):
            names = _expand_family(item, source, field)
        else:
            try:
                names = _family_string(item, source, field) or [item]
            except ValidationError as exc:
                raise from_pydantic(exc, source, prefix=field) from None
            if (
                base is not None
                and not item.startswith("family:")
                and item.endswith(".toml")
                and not Path(item).is_absolute()
                and (base / item).exists()
            ):
                names = [str(base / item)]
        for name in names:
            try:
                load_raw(name)
            except ConfigError as exc:
                raise ConfigError(source, field, name, exc.reason) from None
            if name in out:
                raise ConfigError(source, field, name, "scenario listed twice")
            out.append(name)
    if not out:
        raise ConfigError(source, "scenarios", [], "empty grid: no scenarios")
    return out


# --------------------------------------------------------------------------- variants
def _resolve_variant(spec: VariantSpec, study: StudyConfig, source: str, field: str) -> Variant:
    from studies.spec import Where, complete

    if not _NAME_RE.match(spec.name):
        raise ConfigError(
            source, f"{field}.name", spec.name, "variant names are letters, digits and _.+-"
        )
    return Variant(
        name=spec.name,
        settings=complete(
            planner=spec.planner,
            solver=spec.solver,
            planner_params=spec.planner_params,
            solver_options=spec.solver_options,
            tracker={**study.tracker, **spec.tracker},
            sim={**study.sim, **spec.sim},
            reading=spec.reading or study.reading,
            scenario_overrides=spec.scenario_overrides,
            where=Where.under(source, f"{field}."),
        ),
    )


def _shorthand_variants(cfg: StudyConfig, source: str) -> list[tuple[VariantSpec, str]]:
    """``planners`` x ``solvers``: named ``PLANNER`` or, with a solver, ``PLANNER+SOLVER``.
    An entry ending in ``.toml`` is a run-config file, a variant named after its stem."""
    from studies.factory import planner_entry

    out = []
    for i, planner in enumerate(cfg.planners):
        field = f"planners.{i}"
        if planner.endswith(".toml"):
            out.append((VariantSpec(name=Path(planner).stem, config=planner), field))
            continue
        if planner_entry(planner, source, field).needs_solver and cfg.solvers:
            out += [
                (VariantSpec(name=f"{planner}+{s}", planner=planner, solver=s), field)
                for s in cfg.solvers
            ]
        else:
            out.append((VariantSpec(name=planner, planner=planner), field))
    return out


def _from_run_config(spec: VariantSpec, source: str, field: str, base: Path | None) -> VariantSpec:
    """Fill a variant from its ``config`` file (``auvoa tune --export``, or one written by
    hand); the variant's own fields take precedence."""
    from studies.spec import SECTIONS, read_run_config

    assert spec.config is not None
    path = Path(spec.config)
    if base is not None and not path.is_absolute():
        path = base / path
    try:
        raw = read_run_config(str(path), allow=(*SECTIONS, "reading"))
    except ConfigError as exc:
        if exc.field in ("<file>", "<toml>"):
            raise ConfigError(source, f"{field}.config", spec.config, exc.reason) from None
        raise
    if raw.get("scenario"):
        raise ConfigError(
            source,
            f"{field}.config",
            spec.config,
            "a variant's run config must not fix the scenario (drop its [scenario] table)",
        )
    planner = dict(raw.get("planner", {}))
    solver = dict(raw.get("solver", {}))
    name = planner.pop("name", None)
    solver_name = solver.pop("name", None)
    if spec.planner is not None and name is not None and spec.planner != name:
        raise ConfigError(
            source, f"{field}.planner", spec.planner, f"{path} is a config of planner {name!r}"
        )
    return spec.model_copy(
        update={
            "config": None,
            "planner": spec.planner or name,
            "solver": spec.solver or solver_name,
            "planner_params": {**planner, **spec.planner_params},
            "solver_options": {**solver, **spec.solver_options},
            "tracker": {**raw.get("tracker", {}), **spec.tracker},
            "sim": {**raw.get("sim", {}), **spec.sim},
            "reading": spec.reading or raw.get("reading"),
        }
    )


def _check_solvers(cfg: StudyConfig, source: str) -> None:
    if not cfg.solvers:
        return
    from studies.factory import PLANNERS, check_solver

    for i, s in enumerate(cfg.solvers):
        check_solver(s, source, f"solvers.{i}")

    named = [p for p in cfg.planners if p in PLANNERS]
    if named and not any(PLANNERS[p].needs_solver for p in named):
        # The same rule as `run --solver` with a planner that takes none.
        raise ConfigError(
            source,
            "solvers",
            cfg.solvers,
            f"no planner in planners ({', '.join(named)}) takes a solver",
        )


def _seeds(cfg: StudyConfig, source: str) -> tuple[int, ...]:
    import numpy as np

    if isinstance(cfg.seeds, int):
        n = cfg.seeds
        if n < 1:
            raise ConfigError(source, "seeds", n, "empty grid: need at least one seed")
        if n > MAX_SEED_COUNT:
            raise ConfigError(source, "seeds", n, f"at most {MAX_SEED_COUNT} seeds")
        if cfg.seed_entropy is None:
            return tuple(range(n))
        state = np.random.SeedSequence(cfg.seed_entropy).generate_state(n, dtype=np.uint32)
        seeds = tuple(int(s) for s in state)
        if len(set(seeds)) != n:  # 32-bit collision: vanishingly rare, but rows must be unique
            raise ConfigError(source, "seed_entropy", cfg.seed_entropy, "drew a repeated seed")
        return seeds
    if not cfg.seeds:
        raise ConfigError(source, "seeds", [], "empty grid: no seeds")
    for i, s in enumerate(cfg.seeds):
        if not 0 <= s <= MAX_SEED:
            # Seeds are stored as signed 64-bit integers (the Parquet column is int64).
            raise ConfigError(source, f"seeds.{i}", s, f"seeds must be in 0..{MAX_SEED}")
    if len(set(cfg.seeds)) != len(cfg.seeds):
        raise ConfigError(source, "seeds", cfg.seeds, "seeds must be distinct")
    if cfg.seed_entropy is not None:
        raise ConfigError(source, "seed_entropy", cfg.seed_entropy, "only with seeds = N")
    return tuple(cfg.seeds)


def _check_scenarios(scenarios: Sequence[str], variants: Sequence[Variant], source: str) -> None:
    """Every scenario validates under every variant's reading and overrides (errors name the
    variant)."""
    from studies.spec import for_scenario

    distinct: dict[str, Variant] = {}
    for v in variants:
        distinct.setdefault(stable_hash([v.scenario_overrides, v.reading]), v)
    for j, name in enumerate(scenarios):
        for v in distinct.values():
            field = (
                f"variants.{v.name}.scenario_overrides"
                if v.scenario_overrides
                else f"scenarios.{j}"
            )
            try:
                for_scenario(v.settings, name, 0, source=source)
            except ConfigError as exc:
                raise ConfigError(
                    source, f"{field}.{exc.field}", exc.value, f"{exc.reason} (scenario {name})"
                ) from None


def resolve_study(
    raw: Mapping[str, Any], *, source: str, base: Path | None = None, out: str | None = None
) -> Study:
    """Validate a raw study dict into a :class:`Study` (``base``: directory of the file)."""
    try:
        cfg = StudyConfig.model_validate(dict(raw))
    except ValidationError as exc:
        raise from_pydantic(exc, source) from None
    if not _NAME_RE.match(cfg.name):
        raise ConfigError(source, "name", cfg.name, "study names are letters, digits and _.+-")
    _check_solvers(cfg, source)
    if cfg.reading is not None:
        from studies.spec import check_reading

        check_reading(cfg.reading, source, "reading")
    specs = _shorthand_variants(cfg, source)
    specs += [(v, f"variants.{i}") for i, v in enumerate(cfg.variants)]
    if not specs:
        raise ConfigError(source, "planners", [], "empty grid: no planners and no variants")
    variants = []
    for spec, field in specs:
        if spec.config is not None:
            spec = _from_run_config(spec, source, field, base)
        elif spec.planner is None:
            raise ConfigError(
                source, f"{field}.planner", MISSING, "a variant needs planner or config"
            )
        variants.append(_resolve_variant(spec, cfg, source, field))
    variants = _apply_conditions(variants, cfg, source)
    names = [v.name for v in variants]
    for i, v in enumerate(variants):
        if names.index(v.name) != i:
            raise ConfigError(source, "variants", v.name, "variant name used twice")
    hashes = [v.config_hash for v in variants]
    for i, h in enumerate(hashes):
        j = hashes.index(h)
        if j != i:
            raise ConfigError(
                source,
                "variants",
                variants[i].name,
                f"same resolved configuration as variant {variants[j].name!r}",
            )
    scenarios = expand_scenarios(cfg.scenarios, source, base)
    _check_scenarios(scenarios, variants, source)
    seeds = _seeds(cfg, source)
    if cfg.baseline is not None:
        match_baseline(cfg.baseline, variants, source)
    out_path = parse_out(out, "--out") if out else None
    if out_path is None:
        out_path = (
            parse_out(cfg.out, source, "out", base)
            if cfg.out
            else Path(DEFAULT_OUT.format(name=cfg.name))
        )
    return Study(
        name=cfg.name,
        description=cfg.description,
        variants=tuple(variants),
        scenarios=tuple(scenarios),
        seeds=seeds,
        seed_entropy=cfg.seed_entropy,
        baseline=cfg.baseline,
        out=out_path,
        source=source,
    )


def _apply_conditions(variants: Sequence[Variant], cfg: StudyConfig, source: str) -> list[Variant]:
    """Every variant under every condition, named ``VARIANT@CONDITION`` (none: unchanged)."""
    if not cfg.conditions:
        return list(variants)
    names = [c.name for c in cfg.conditions]
    for i, c in enumerate(cfg.conditions):
        if not _NAME_RE.match(c.name):
            raise ConfigError(
                source,
                f"conditions.{i}.name",
                c.name,
                "condition names are letters, digits and _.+-",
            )
        if names.index(c.name) != i:
            raise ConfigError(source, f"conditions.{i}.name", c.name, "condition name used twice")
    return [
        dataclasses.replace(
            v,
            name=f"{v.name}@{c.name}",
            settings=dataclasses.replace(
                v.settings, scenario_overrides={**v.scenario_overrides, **c.scenario_overrides}
            ),
        )
        for v in variants
        for c in cfg.conditions
    ]


def match_baseline(name: str, variants: Sequence[Variant], source: str) -> Variant:
    """The variant named ``name``, or the only variant of planner ``name``."""
    for v in variants:
        if v.name == name:
            return v
    by_planner = [v for v in variants if v.planner == name]
    if len(by_planner) == 1:
        return by_planner[0]
    reason = (
        f"ambiguous: planner {name!r} has variants {[v.name for v in by_planner]}"
        if by_planner
        else f"no such variant (variants: {', '.join(v.name for v in variants)})"
    )
    raise ConfigError(source, "baseline", name, reason)


def load_study(path: str | Path, *, out: str | None = None, **overrides: Any) -> Study:
    """Read and resolve a study config file; ``overrides`` replace its top-level keys."""
    from toolkit.scenarios import read_toml

    p = Path(path)
    raw = read_toml(p)
    raw.update({k: v for k, v in overrides.items() if v is not None})
    return resolve_study(raw, source=str(p), base=p.parent, out=out)


def split_list(text: str | None) -> list[str] | None:
    """``"a,b, c"`` -> ``["a", "b", "c"]`` (None stays None)."""
    if text is None:
        return None
    return [t.strip() for t in text.split(",") if t.strip()]
