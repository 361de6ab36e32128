"""Scenario files, specs and the id registry."""

from toolkit.scenarios.registry import (
    ids,
    load_raw,
    make,
    read_toml,
    register,
    set_dotted,
    validate,
)
from toolkit.scenarios.spec import AuvSpec, ScenarioSpec, SensorSpec

__all__ = [
    "AuvSpec",
    "ScenarioSpec",
    "SensorSpec",
    "ids",
    "load_raw",
    "make",
    "read_toml",
    "register",
    "set_dotted",
    "validate",
]
