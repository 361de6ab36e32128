"""TAPF forces (Eq. 4-8, corrected) against hand-computed cases."""

import numpy as np
import pytest

from toolkit.planners.tapf import TapfConfig, attraction_force, repulsion_forces


def test_linear_attraction_is_negative_gradient_of_eq4():
    f = attraction_force(np.array([1.0, 2.0]), np.array([4.0, 6.0]), k_att=2.0, form="linear")
    np.testing.assert_allclose(f, [6.0, 8.0])


def test_unit_and_capped_attraction():
    x, g = np.array([0.0, 0.0]), np.array([3.0, 4.0])
    np.testing.assert_allclose(attraction_force(x, g, k_att=2.0, form="unit"), [1.2, 1.6])
    np.testing.assert_allclose(
        attraction_force(x, g, k_att=1.0, form="capped", cap=2.5), [1.5, 2.0]
    )
    np.testing.assert_allclose(
        attraction_force(x, g, k_att=0.1, form="capped", cap=2.5), [0.3, 0.4]
    )


def test_repulsion_hand_computed():
    # AUV at origin, obstacle 1 m to the +x side, rho_0 = 2: |F| = 5 (1 - 1/2) / 1 = 2.5, towards -x.
    f = repulsion_forces(np.zeros(2), np.array([[1.0, 0.0], [0.0, 3.0]]), k_rep=5.0, rho_0=2.0)
    np.testing.assert_allclose(f[0], [-2.5, 0.0])
    np.testing.assert_allclose(f[1], [0.0, 0.0])  # outside the influence range
    # At rho = 0.5: 5 (2 - 0.5) / 0.25 = 30; the paper's unnormalised form multiplies by rho.
    g = repulsion_forces(np.zeros(2), np.array([[0.0, -0.5]]), k_rep=5.0, rho_0=2.0)
    np.testing.assert_allclose(g[0], [0.0, 30.0])
    p = repulsion_forces(np.zeros(2), np.array([[0.0, -0.5]]), k_rep=5.0, rho_0=2.0, form="paper")
    np.testing.assert_allclose(p[0], [0.0, 15.0])


def test_repulsion_vanishes_at_influence_boundary_and_is_vectorised():
    xo = np.array([[2.0, 0.0], [0.0, 1.9], [-0.1, 0.0]])
    f = repulsion_forces(np.zeros(2), xo, k_rep=5.0, rho_0=2.0)
    assert f.shape == (3, 2)
    np.testing.assert_allclose(f[0], 0.0, atol=1e-15)
    assert f[1, 1] < 0 and f[2, 0] > 0


def test_bad_forms_and_params_raise():
    with pytest.raises(ValueError, match="form"):
        attraction_force(np.zeros(2), np.ones(2), k_att=1.0, form="quadratic")
    with pytest.raises(ValueError, match="rho_0"):
        TapfConfig(rho_0=0.0)
