"""Integration guards of the Eq. (2) plant (issue 26 item 4, issue 27): a step too coarse is
refused before the run naming the fields and the largest stable step; a diverged state ends
the episode as "diverged" with finite metrics; hull coefficients are validated."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from studies.factory import make_planner
from toolkit import plant as plant_mod
from toolkit.identification import identify_eq1, planner_params, reachable_speed
from toolkit.plant import (
    HULLS,
    REMUS100,
    Eq2Plant,
    PlantDiverged,
    VehicleModelSpec,
    stable_step,
    step_error,
    strip_crossflow,
)
from toolkit.scenarios import make
from toolkit.simulation import SimConfig, run_episode
from toolkit.vehicle import VehicleParams, VehicleState


def test_coarse_step_is_refused_before_the_run_naming_fields_and_bound() -> None:
    spec = make("paper-s1", {"vehicle.plant": "eq2", "dt": 2.0, "vehicle.rk4_steps": 1})
    pl, _, _ = make_planner("tapf")
    with pytest.raises(ValueError) as exc:
        run_episode(spec, pl, seed=0, sim=SimConfig(substeps=1))
    msg = str(exc.value)
    assert "\n" not in msg
    for word in ("dt", "sim.substeps", "vehicle.rk4_steps", "largest stable step"):
        assert word in msg
    limit, _ = stable_step(spec.vehicle, spec.auv.params)
    assert f"{limit:.3g} s" in msg


def test_cli_exits_2_with_one_line_for_the_issue_command() -> None:
    cmd = [sys.executable, "-m", "studies.cli", "run", "paper-s1", "--planner", "tapf",
           "--set", "vehicle.plant=eq2", "--set", "dt=1", "--set", "sim.substeps=1",
           "--set", "vehicle.rk4_steps=1"]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1
    assert "sim.substeps" in p.stderr and "largest stable step" in p.stderr


def test_the_bound_is_the_stability_edge() -> None:
    """Just below the bound the straight run and a hard turn stay finite; well above it the
    same experiment diverges."""
    spec = VehicleModelSpec(plant="eq2", rk4_steps=1)
    params = VehicleParams(max_speed=2.0)
    limit, _ = stable_step(spec, params)

    def run(hc: float) -> bool:
        p = Eq2Plant(params, spec)
        p.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=2.0))
        try:
            for k in range(int(120 / hc)):
                p.advance(math.pi * (k // int(20 / hc) % 2), 2.0, k * hc, hc, 1)
        except PlantDiverged:
            return False
        return True

    assert run(0.9 * limit)
    assert not run(2.5 * limit)
    assert step_error(spec, params, 0.9 * limit, 1) is None
    assert step_error(spec, params, 1.1 * limit, 1) is not None
    assert step_error(VehicleModelSpec(), params, 100.0, 1) is None  # Eq. 1: no bound


def test_diverged_episode_is_its_own_outcome_with_finite_metrics(monkeypatch) -> None:
    # A step issue 26 found diverging (an OverflowError at dt = 1 through the CLI), with the
    # step guard lifted.
    import toolkit.simulation as sim_mod

    monkeypatch.setattr(sim_mod, "step_error", lambda *a: None)
    spec = make("paper-s1", {"vehicle.plant": "eq2", "dt": 2.0, "vehicle.rk4_steps": 1})
    pl, _, _ = make_planner("tapf")
    ep = run_episode(spec, pl, seed=0, sim=SimConfig(substeps=1))
    m = ep.metrics
    assert m.diverged and not m.collision and not m.success and not m.captured
    assert ep.diverged and "diverged" in ep.diverged
    json.dumps(m.to_dict(), allow_nan=False)  # no NaN reaches a JSON document
    for v in m.to_dict().values():
        if isinstance(v, float):
            assert math.isfinite(v)
    for col in ep.rows.values():
        assert np.all(np.isfinite(col))


@pytest.mark.parametrize(
    ("change", "word"),
    [
        ({"m": -30.48}, "m must be > 0"),
        ({"Iz": 0.0}, "Iz must be > 0"),
        ({"N_uudr": 0.0}, "N_uudr must be non-zero"),
        ({"max_rudder": -0.2}, "max_rudder must be > 0"),
        ({"Y_vv": math.nan}, "Y_vv must be finite"),
        ({"Y_vd": 40.0}, "positive definite"),
    ],
)
def test_bad_hull_coefficients_are_refused(change: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        dataclasses.replace(REMUS100, **change)


def test_coefficient_sets_state_their_source_and_strip_theory_numbers() -> None:
    assert set(HULLS) == {"remus100", "remus100-strip", "remus100-fossen"}
    for h in HULLS.values():
        assert h.source
    yvv, nrr = strip_crossflow(1.6, 0.19, plant_mod.CD_CROSSFLOW_CIRCLE)
    assert yvv == pytest.approx(-196.1, abs=0.1) and nrr == pytest.approx(-28.9, abs=0.1)
    f = HULLS["remus100-fossen"]
    # Fossen's mass matrix diagonal (u, v, r): 31.9 / 60.5 / 7.45.
    assert np.allclose(np.diag(f.mass_matrix), [31.87, 60.47, 7.45], atol=0.01)


def test_identification_commands_only_reachable_speeds() -> None:
    """paper-s3 asks 2.6 m/s; the 10 N thrust limit tops the hull out at 2.484 m/s."""
    spec = make("paper-s3", {"vehicle.plant": "eq2"})
    top = reachable_speed(spec.vehicle, spec.auv.params)
    assert top == pytest.approx(2.4845, abs=1e-3)
    fit = identify_eq1(spec.vehicle, spec.auv.params)
    assert all(r.command < top for r in fit.responses if r.kind == "speed")
    assert max(fit.rms[:2]) < 0.1
    assert planner_params(spec.vehicle, spec.auv.params).max_speed == pytest.approx(top)


def test_huge_max_speed_identifies_finitely() -> None:
    spec = make("paper-s1", {"vehicle.plant": "eq2", "auv.max_speed": 1e6})
    p = planner_params(spec.vehicle, spec.auv.params)
    assert all(math.isfinite(v) for v in (p.tau_v, p.tau_psi, p.max_yaw_rate, p.max_speed))


def test_run_episode_validates_its_arguments() -> None:
    spec = make("paper-s4")
    pl, _, _ = make_planner("tapf")
    with pytest.raises(TypeError, match="planner"):
        run_episode(spec, None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="scenario"):
        run_episode(None, pl)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="sim"):
        run_episode(spec, pl, sim={"substeps": 2})  # type: ignore[arg-type]
