"""Filter consistency (issue item 11): NEES and NIS on motion drawn from the model itself.

For each model the truth is simulated with the model's own discrete dynamics and process
noise (``x' = Phi x + w``, ``w ~ N(0, Q)``, ``z = x_p + v``, ``v ~ N(0, R)``), with the
initial state drawn from the filter's own prior, so the filter is exactly matched. Over
``R`` independent runs the run-averaged NEES at step ``k`` satisfies
``R * ANEES_k ~ chi2(R * d)`` (d = 2n for two axes), and likewise ANIS with ``m = 2``; the
innovations are white, so the grand total of NIS over runs and steps is ``chi2(R * K * m)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from toolkit.tracking import kalman as K
from toolkit.tracking import models as M

RUNS, STEPS, DT, R_MEAS = 200, 100, 0.5, 0.09


def _simulate(
    model: M.DiscreteModel, q_filter_scale: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-averaged NEES and NIS per step ``(STEPS,)`` each, and all NIS values."""
    rng = np.random.default_rng(seed)
    n = model.n
    m0 = np.zeros(n)
    m0[1] = 1.0
    p0 = np.diag([1.0, 0.5, 0.2][:n])
    chol_q = np.linalg.cholesky(model.q)
    chol_p0 = np.linalg.cholesky(p0)
    h = M.position_measurement(n)
    r = np.full((1, 1), R_MEAS)
    # Batch (RUNS, 2 axes): every run is a 2D track of two independent axes.
    truth = m0 + rng.standard_normal((RUNS, 2, n)) @ chol_p0.T
    state = K.GaussianState(
        np.broadcast_to(m0, (RUNS, 2, n)).copy(), np.broadcast_to(p0, (RUNS, 2, n, n)).copy()
    )
    anees, anis, all_nis = np.empty(STEPS), np.empty(STEPS), np.empty((STEPS, RUNS))
    q_filter = q_filter_scale * model.q
    for k in range(STEPS):
        z = truth[..., :1] + np.sqrt(R_MEAS) * rng.standard_normal((RUNS, 2, 1))
        res = K.update(state, z, h, r)
        state = res.state
        nees = K.nees(state, truth).sum(axis=-1)  # (RUNS,): chi2(2n)
        nis = K.nis(res.innovation, res.innovation_cov).sum(axis=-1)  # (RUNS,): chi2(2)
        anees[k], anis[k], all_nis[k] = nees.mean(), nis.mean(), nis
        truth = truth @ model.phi.T + rng.standard_normal((RUNS, 2, n)) @ chol_q.T
        state = K.predict(state, model, q=q_filter)
    return anees, anis, all_nis


def _interval(dof_per_run: int, runs: int, p: float = 0.95) -> tuple[float, float]:
    lo, hi = stats.chi2.ppf([(1 - p) / 2, (1 + p) / 2], dof_per_run * runs)
    return lo / runs, hi / runs


MODELS = [
    M.constant_velocity(DT, 0.05),
    M.constant_acceleration(DT, 0.01),
    M.singer(DT, 0.3, 0.2),
]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_nees_and_nis_inside_95_percent_chi_square_intervals(model: M.DiscreteModel) -> None:
    anees, anis, all_nis = _simulate(model, 1.0, seed=11)
    lo, hi = _interval(2 * model.n, RUNS)
    inside_nees = np.mean((anees >= lo) & (anees <= hi))
    lo_s, hi_s = _interval(2, RUNS)
    inside_nis = np.mean((anis >= lo_s) & (anis <= hi_s))
    # Each step is inside with probability 0.95; 0.88 of 100 steps is ~3 sd below that.
    assert inside_nees >= 0.88, inside_nees
    assert inside_nis >= 0.88, inside_nis
    lo_t, hi_t = _interval(2, RUNS * STEPS)
    assert lo_t <= all_nis.mean() <= hi_t
    assert lo <= anees.mean() <= hi  # the time average too (it is within the per-step band)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_mismatched_process_noise_is_detected(model: M.DiscreteModel) -> None:
    # The check can fail: a filter that assumes a tenth of the true process noise is
    # overconfident, and its NEES leaves the interval.
    anees, _, all_nis = _simulate(model, 0.1, seed=12)
    _, hi = _interval(2 * model.n, RUNS)
    assert np.mean(anees > hi) > 0.5
    assert all_nis.mean() > _interval(2, RUNS * STEPS)[1]
