"""The five planners and the protocol they share.

* ``Planner``: the protocol (:mod:`toolkit.planners.base`), an
  :class:`~toolkit.planners.base.Observation` in, a :class:`~toolkit.planners.base.Command`
  out;
* ``ScdSapfPlanner``: SCD-SAPF, the paper's method (:mod:`toolkit.planners.scd_sapf`);
* ``TapfPlanner``: the TAPF baseline (:mod:`toolkit.planners.tapf`);
* ``VoPlanner``: velocity obstacles (:mod:`toolkit.planners.vo`);
* ``DwaPlanner``: the dynamic window approach (:mod:`toolkit.planners.dwa`);
* ``SbmpcPlanner``: scenario-based MPC (:mod:`toolkit.planners.sbmpc`).

Each planner comes with its pydantic config (``ScdSapfConfig``, ...). The names are
imported on first use (``from toolkit.planners import DwaPlanner`` loads only the DWA
module and the protocol), so importing the package costs nothing.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toolkit.planners.base import Command, Observation, Planner, TrackView
    from toolkit.planners.dwa import DwaConfig, DwaPlanner
    from toolkit.planners.sbmpc import SbmpcConfig, SbmpcPlanner
    from toolkit.planners.scd_sapf import ScdSapfConfig, ScdSapfPlanner
    from toolkit.planners.tapf import TapfConfig, TapfPlanner
    from toolkit.planners.vo import VoConfig, VoPlanner

_WHERE = {
    "Planner": "base",
    "Observation": "base",
    "Command": "base",
    "TrackView": "base",
    "ScdSapfPlanner": "scd_sapf",
    "ScdSapfConfig": "scd_sapf",
    "TapfPlanner": "tapf",
    "TapfConfig": "tapf",
    "VoPlanner": "vo",
    "VoConfig": "vo",
    "DwaPlanner": "dwa",
    "DwaConfig": "dwa",
    "SbmpcPlanner": "sbmpc",
    "SbmpcConfig": "sbmpc",
}

__all__ = [
    "Command",
    "DwaConfig",
    "DwaPlanner",
    "Observation",
    "Planner",
    "SbmpcConfig",
    "SbmpcPlanner",
    "ScdSapfConfig",
    "ScdSapfPlanner",
    "TapfConfig",
    "TapfPlanner",
    "TrackView",
    "VoConfig",
    "VoPlanner",
]


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'toolkit.planners' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"toolkit.planners.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
