"""The compiled SCD arithmetic (toolkit.collision._scd_kernel) equals the numpy path bit for bit.

``detect`` with the kernel against ``scd._detect_numpy`` (the reference) on random encounters
and on the edge cases of Eq. (18)-(19): coincident and nested circles, a zone centre on the
line, zones beyond the repulsion radius; every configuration choice (risk-radius variant,
zone steps, repulsion radius, tie break). Equal arrays, not close ones.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolkit.collision import RiskRadiusConfig, ScdConfig, _scd_kernel, detect
from toolkit.collision import scd as scd_mod
from toolkit.native import _toolchain
from toolkit.vehicle import VehicleParams, VehicleState

pytestmark = pytest.mark.skipif(_scd_kernel.kernel() is None, reason="no C compiler")


def _numpy_detect(monkeypatch: pytest.MonkeyPatch, *args, **kwargs):  # type: ignore[no-untyped-def]
    with monkeypatch.context() as mp:
        mp.setattr(_scd_kernel, "kernel", lambda: None)
        return detect(*args, **kwargs)


def _assert_equal(a: scd_mod.ScdResult, b: scd_mod.ScdResult) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
            # The same signed zeros too (-0.0 == 0.0 for assert_array_equal).
            if x.dtype.kind == "f":
                np.testing.assert_array_equal(np.signbit(x), np.signbit(y), err_msg=f.name)
        else:
            assert x == y, f.name


CONFIGS = [
    ScdConfig(),
    ScdConfig(risk_radius=RiskRadiusConfig(variant="trace", safety_margin=0.5)),
    ScdConfig(risk_radius=RiskRadiusConfig(variant="literal", literal_includes_safe_radius=True)),
    ScdConfig(zone_steps="all", repulsion_radius="risk", tie_break="port"),
    ScdConfig(zone_steps="all", d_min=0.5, collinear_tol=0.3),
]


def _encounter(
    rng: np.random.Generator, m: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    start = rng.uniform(-40, 40, size=(m, 1, 2))
    vel = rng.uniform(-3, 3, size=(m, 1, 2))
    pos = start + vel * (0.5 * np.arange(n + 1))[None, :, None]
    a = rng.normal(size=(m, n + 1, 6, 6)) * rng.uniform(0.01, 3.0, size=(m, 1, 1, 1))
    full = a @ a.swapaxes(-1, -2)
    return pos, np.ascontiguousarray(full[..., [0, 3], :][..., [0, 3]]), full


@pytest.mark.parametrize("config", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize("m", [0, 1, 4, 9])
def test_detect_equals_numpy_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch, config: ScdConfig, m: int
) -> None:
    rng = np.random.default_rng(m + 17)
    params = VehicleParams()
    for trial in range(25):
        n = int(rng.integers(1, 9))
        pos, cov, full = _encounter(rng, m, n)
        radii = rng.uniform(0.5, 15.0, size=m)
        auv = VehicleState(x=float(rng.uniform(-5, 5)), y=float(rng.uniform(-5, 5)),
                           psi=float(rng.uniform(-math.pi, math.pi)), v=float(rng.uniform(0, 3)))  # fmt: skip
        cmd = None if trial % 3 == 0 else (float(rng.uniform(-4, 4)), float(rng.uniform(0, 3)))
        kw = {"obstacle_full_cov": full, "command": cmd}
        got = detect(auv, params, 0.5, pos, cov, radii, config, **kw)
        want = _numpy_detect(monkeypatch, auv, params, 0.5, pos, cov, radii, config, **kw)
        _assert_equal(got, want)


def test_edge_cases_equal_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """Coincident and nested circles (the zone is the larger circle), a standing obstacle,
    zone centres on the line (the tie break), a zone beyond its repulsion radius."""
    auv = VehicleState(x=0.0, y=0.0, psi=0.0, v=1.5)
    params = VehicleParams()
    pos = np.zeros((4, 6, 2))
    pos[0] = [[10.0, 0.0]] * 6  # standing on the line: D = 0 and cross = 0
    pos[1, :, 0] = 10.0 + 0.5 * np.arange(6)  # moving along the line
    pos[2] = [[5.0, 30.0]] * 6  # far: beyond its radius
    pos[3, :, 1] = 2.0 + 0.0 * np.arange(6)
    pos[3, :, 0] = 3.0 + 1e-3 * np.arange(6)  # nearly nested circles
    cov = np.zeros((4, 6, 2, 2))
    cov[..., 0, 0] = cov[..., 1, 1] = np.linspace(0.1, 2.0, 6)
    cov[3, :, 0, 0] = cov[3, :, 1, 1] = [0.1, 3.0, 0.1, 3.0, 0.1, 3.0]  # alternately nested
    cov[2, 0, 0, 0] = -1e-18  # a rounding-negative trace: clipped before sqrt
    cov[2, 0, 1, 1] = 0.0
    radii = np.array([2.0, 2.0, 1.0, 0.5])
    for config in [*CONFIGS, ScdConfig(collinear_tol=0.0)]:
        for cmd in (None, (0.0, 1.5), (math.pi / 2, 1.0)):
            got = detect(auv, params, 0.5, pos, cov, radii, config, command=cmd,
                         obstacle_full_cov=np.zeros((4, 6, 6, 6)))  # fmt: skip
            want = _numpy_detect(monkeypatch, auv, params, 0.5, pos, cov, radii, config,
                                 command=cmd, obstacle_full_cov=np.zeros((4, 6, 6, 6)))  # fmt: skip
            _assert_equal(got, want)


def test_compile_disabled_runs_the_numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AUVOA_COMPILE", "0")
    _toolchain.forget()
    try:
        assert _scd_kernel.kernel() is None
        pos = np.zeros((1, 3, 2))
        pos[0, :, 0] = [5.0, 4.0, 3.0]
        res = detect(VehicleState(x=0.0, y=0.0, psi=0.0, v=1.0), VehicleParams(), 0.5, pos,
                     np.zeros((1, 3, 2, 2)), np.array([1.0]), ScdConfig())  # fmt: skip
        assert res.any_risk
    finally:
        monkeypatch.delenv("AUVOA_COMPILE")
        _toolchain.forget()
    assert _scd_kernel.kernel() is not None
