"""Objective suites: the episodes every trial runs (the same ones for every trial).

* ``paper``: the five paper scenarios, seed 0, and the noisy scenario 5 with seeds 0-2
  (8 episodes).
* ``families-small``: case 0 of every scenario family under family seed 0, episode seed 0
  (8 episodes; ``docs/studies.md``).
* ``smoke``: scenario 4, seed 0 (1 episode; for tests and trying a setup).

Fixed episodes and seeds (common random numbers) make trials comparable: two parameter sets
differ in their objective only through their parameters.
"""

from __future__ import annotations

from typing import Any

from toolkit.errors import ConfigError

SUITES: dict[str, tuple[tuple[str, int], ...]] = {
    "paper": (
        ("paper-s1", 0),
        ("paper-s2", 0),
        ("paper-s3", 0),
        ("paper-s4", 0),
        ("paper-s5", 0),
        ("paper-s5-noisy", 0),
        ("paper-s5-noisy", 1),
        ("paper-s5-noisy", 2),
    ),
    "smoke": (("paper-s4", 0),),
}


#: The families of ``families-small``: the eight the baselines' documented tuning ran on
#: (docs/planners.md). ``accelerating-crossing``, added later as a held-out stress family, is
#: not in it, so that those tuning runs stay reproducible.
SMALL_FAMILIES = (
    "head-on", "crossing-port", "crossing-starboard", "overtaking", "overtaken", "multi",
    "maneuvering", "noisy",
)  # fmt: skip


def _families_small() -> tuple[tuple[str, int], ...]:
    from toolkit.scenarios.families import case_id

    return tuple((case_id(name, 0, 0), 0) for name in SMALL_FAMILIES)


def suite_names() -> list[str]:
    return [*SUITES, "families-small"]


def suite_episodes(suite: Any, source: str) -> tuple[str, tuple[tuple[str, int], ...]]:
    """``(name, ((scenario, seed), ...))`` of a suite name or a ``SuiteSpec``."""
    from toolkit.scenarios import load_raw

    if isinstance(suite, str):
        if suite == "families-small":
            return suite, _families_small()
        if suite not in SUITES:
            raise ConfigError(
                source, "suite", suite, f"unknown suite (known: {', '.join(suite_names())})"
            )
        return suite, SUITES[suite]
    if not suite.seeds:
        raise ConfigError(source, "suite.seeds", [], "a suite needs at least one seed")
    episodes = []
    for i, name in enumerate(suite.scenarios):
        try:
            load_raw(name)
        except ConfigError as exc:
            raise ConfigError(source, f"suite.scenarios.{i}", name, exc.reason) from None
        from toolkit.scenarios import make

        try:
            why = make(name).episode_error()  # the rule of run and compare
        except ConfigError as exc:
            # The nested file is named first: the field is that file's (issue 27).
            where = f"{exc.source or name} (suite.scenarios.{i} of {source})"
            raise ConfigError(where, exc.field, exc.value, exc.reason) from None
        if why:
            raise ConfigError(source, f"suite.scenarios.{i}", name, why)
        for j, seed in enumerate(suite.seeds):
            if seed < 0:
                raise ConfigError(source, f"suite.seeds.{j}", seed, "seeds must be >= 0")
            episodes.append((name, int(seed)))
    return "custom", tuple(episodes)
