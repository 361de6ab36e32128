"""``position_at(t)`` of every moving-point kind is ``state(t)[0]``, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.motion import Circular, ConstantAcceleration, Piecewise, Segment

KINDS = [
    ConstantAcceleration(position=(1.5, -2.0), velocity=(0.3, 0.7), acceleration=(0.01, -0.02)),
    Piecewise(
        segments=(
            Segment(t_start=0.0, position=(0.0, 0.0), velocity=(1.0, 0.0)),
            Segment(t_start=3.0, position=(3.0, 0.0), velocity=(0.0, 1.0), acceleration=(0.1, 0)),
        )
    ),
    Circular(radius=50.0, phase_deg=90.0, angular_rate_deg_s=-5.7296),
]


@pytest.mark.parametrize("motion", KINDS, ids=lambda m: m.kind)
@pytest.mark.parametrize("t", [0.0, 2.5, np.array([0.0, 0.05, 4.0, 17.3]), np.array([[1.0, 2.0]])])
def test_position_at_is_the_states_position(motion, t):
    got = motion.position_at(t)
    want = motion.state(t)[0]
    assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_state_arrays_stay_writable_copies():
    m = KINDS[0]
    p, v, a = m.state(np.array([1.0, 2.0]))
    for arr in (p, v, a):  # fresh arrays: the cached vectors behind them are not touched
        arr[...] = 99.0
    again = m.state(np.array([1.0]))
    assert again[0][0, 0] == 1.5 + 0.3 + 0.005 and again[2][0, 0] == 0.01


def test_the_simulators_batched_positions_equal_each_points_position_at():
    """run_episode reads its obstacles and target together (toolkit.simulation._Motions): the
    same bytes as each point's position_at, for constant-acceleration points (one pass) and
    for mixed kinds (one call each)."""
    from toolkit.simulation import _Motions

    rng = np.random.default_rng(4)
    ca = [
        ConstantAcceleration(
            position=tuple(rng.uniform(-90, 90, 2)),
            velocity=tuple(rng.uniform(-3, 3, 2)),
            acceleration=tuple(rng.uniform(-0.1, 0.1, 2) * (i % 2)),
        )
        for i in range(7)
    ]
    for points in (ca, ca[:1], [*ca[:2], *KINDS]):
        batch = _Motions(points)
        assert (batch._vec is not None) == all(type(p) is ConstantAcceleration for p in points)
        for t in (np.array([0.0]), np.array([12.5]), 3.7 + 0.5 * np.arange(1, 5) / 4):
            want = np.array([p.position_at(t) for p in points])
            got = batch.positions(t)
            assert got.shape == want.shape and got.tobytes() == want.tobytes()
