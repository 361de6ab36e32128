"""``toolkit.planners`` exports the five planners, their configs and the protocol, lazily."""

from __future__ import annotations

import subprocess
import sys

import toolkit.planners as tp


def test_every_planner_is_exported_and_is_the_module_s_own():
    from toolkit.planners import dwa, sbmpc, scd_sapf, tapf, vo

    for mod, names in [
        (scd_sapf, ("ScdSapfPlanner", "ScdSapfConfig")),
        (tapf, ("TapfPlanner", "TapfConfig")),
        (vo, ("VoPlanner", "VoConfig")),
        (dwa, ("DwaPlanner", "DwaConfig")),
        (sbmpc, ("SbmpcPlanner", "SbmpcConfig")),
    ]:
        for name in names:
            assert name in tp.__all__ and getattr(tp, name) is getattr(mod, name)
    assert tp.Planner is tp.base.Planner
    assert isinstance(tp.DwaPlanner(), tp.Planner)


def test_importing_the_package_loads_no_planner():
    code = (
        "import sys, toolkit.planners as tp; "
        "assert not any(m.startswith('toolkit.planners.') for m in sys.modules), sys.modules; "
        "tp.VoPlanner; assert 'toolkit.planners.vo' in sys.modules; "
        "assert 'toolkit.planners.scd_sapf' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unknown_name_is_an_attribute_error():
    import pytest

    with pytest.raises(AttributeError, match="Nope"):
        tp.Nope  # noqa: B018
