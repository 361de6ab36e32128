"""``AvoidanceProblem.command`` (read without a rollout) is the first command of the trajectory."""

import numpy as np
import pytest

from tests.cost.test_backends import DECISIONS, _problem
from toolkit.cost import cost_preset


@pytest.mark.parametrize("kind", sorted(DECISIONS))
def test_command_is_the_first_command_of_the_trajectory(kind: str) -> None:
    prob = _problem(cost_preset("default"), DECISIONS[kind], seed=4)
    lo, hi = prob.bounds
    rng = np.random.default_rng(7)
    for x in lo + (hi - lo) * rng.random((40, prob.dim)):
        traj = prob.trajectory(x)
        want = (float(traj.psi_c[0][0]), float(traj.v_c[0][0]))
        assert prob.command(x) == want
    # the commanded speed is the decision's, not a clipped or integrated state
    assert prob.command(x)[1] == x[1 if kind in ("direct", "sequence") else prob.dim - 1]
