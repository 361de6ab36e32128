"""The "imm-igauss" tracker bank: an IMM over three I-Gauss filters (Section 3.2.1).

Modes differ only in the maneuver frequency ``alpha`` (``TrackerConfig.imm_alphas``). Each
mode is a current-statistical model whose ``sigma_a^2`` per axis follows Eq. (15) from its
own mode-conditioned posterior estimates, with the fuzzy ``lambda`` of its own predicted
acceleration and innovation. The state is the joint ``[x, vx, ax, y, vy, ay]`` per mode:
IMM mixing couples the axes (the spread terms ``d d^T`` have cross-axis entries), so the
per-axis shortcut of the single-model bank would be an approximation here. The mean
acceleration ``a_bar`` of each mode is the acceleration of its mixed initial condition
(the "filtered" convention; "predicted" is not offered for the IMM).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking._igauss_kernel import igauss_kernel
from toolkit.tracking._imm_kernel import imm_kernel
from toolkit.tracking.adaptive import igauss_unchecked
from toolkit.tracking.bank import Estimate, Prediction, TrackerBank, TrackerConfig, _readonly
from toolkit.tracking.fuzzy import FuzzyLambda, normalise_inputs
from toolkit.tracking.imm import (
    IMMHorizon,
    IMMState,
    check_transition,
    imm_horizon,
    imm_predict,
    imm_update,
)

__all__ = ["IMMBank"]

_VEL, _ACC = [1, 4], [2, 5]  # (the positions are [0, 3], sliced as 0::3)
_ACC_OF = np.array([2, 2, 2, 5, 5, 5])  # the acceleration component driving each state entry


class IMMBank(TrackerBank):
    """IMM of three I-Gauss filters for ``M`` objects; see the module docstring.

    Attributes
    ----------
    sigma2 : numpy.ndarray, shape ``(M, 3, 2)``
        Current ``sigma_a^2`` per object, mode and axis (m^2/s^4).
    """

    def __init__(
        self,
        config: TrackerConfig,
        *,
        n_objects: int,
        dt: float,
        noise_std: float,
        object_noise_std: tuple[float, ...] | None = None,
    ) -> None:
        super().__init__(config, n_objects=n_objects, dt=dt, noise_std=noise_std)
        # Per object: max(std, min_measurement_std) of each (a group of banks in one, see
        # toolkit.tracking.bank.TrackerGroup); None: measurement_std for every object.
        self._object_std: tuple[float, ...] | None = None
        if object_noise_std is not None:
            if len(object_noise_std) != n_objects:
                raise ValueError(
                    f"object_noise_std must have {n_objects} entries, got {len(object_noise_std)}"
                )
            self._object_std = tuple(
                max(float(s), config.min_measurement_std) for s in object_noise_std
            )
        if config.mean_acceleration != "filtered":
            raise ValueError(
                f"config.mean_acceleration {config.mean_acceleration!r} is not supported by 'imm-igauss'; "
                "use 'filtered'"
            )
        self.transition = check_transition(config.imm_transition, 3)
        model = M.current_statistical(dt, np.asarray(config.imm_alphas, dtype=float))
        assert model.u is not None
        self._phi = M.block_diag_2d(model.phi)  # (3, 6, 6)
        self._q_unit = model.q_unit  # (3, 3, 3)
        self._u = np.concatenate([model.u, model.u], axis=-1)  # (3, 6)
        self._h = np.zeros((2, 6))
        self._h[0, 0] = self._h[1, 3] = 1.0
        if self._object_std is None:
            self._r = self.measurement_std**2 * np.eye(2)
        else:  # (M, 1, 2, 2): each object's R, broadcast over the modes
            self._r = np.array([[sd**2 * np.eye(2)] for sd in self._object_std]).reshape(
                n_objects, 1, 2, 2
            )
        self._fuzzy = FuzzyLambda(config.fuzzy)
        self.sigma2 = np.full((n_objects, 3, 2), config.sigma2_init)
        self.state: IMMState | None = None
        self._history: list[np.ndarray] = []
        self.last_lambda: np.ndarray | None = None
        self._q_of: tuple[np.ndarray, np.ndarray] | None = None
        # The last prediction horizon (n >= 1) of the current state and sigma2: its first step
        # is the next step()'s IMM prediction, the same arithmetic (see _prior).
        self._horizon: tuple[IMMState, np.ndarray, IMMHorizon] | None = None
        # The compiled IMM (toolkit.tracking._imm_kernel), else None: the numpy path. One
        # path for the bank's life, so its numbers never depend on what a planner read.
        self._kernel = imm_kernel(self.transition, self._phi, self._u, _ACC_OF, self._h)
        # The fuzzy lambda and Eq. (15) in C (toolkit.tracking._igauss_kernel), else None.
        self._adapt = igauss_kernel(
            config.fuzzy, dt=dt, floor=config.sigma2_floor, n=6, vel=(1, 4), acc=(2, 5)
        )

    @property
    def mode_probabilities(self) -> np.ndarray:
        """Posterior mode probabilities ``(M, 3)`` (one column per ``imm_alphas`` entry)."""
        self._check_started()
        assert self.state is not None
        return self.state.probabilities.copy()

    def _q(self) -> np.ndarray:
        """``Q`` per object and mode from ``sigma2``: built once per ``sigma2`` (the step's
        prediction and the planner's ``predict`` share it; ``sigma2`` is replaced, never
        mutated)."""
        hit = self._q_of
        if hit is not None and hit[0] is self.sigma2:
            return hit[1]
        q = self._q_build()
        self._q_of = (self.sigma2, q)
        return q

    def _q_build(self) -> np.ndarray:
        q = np.zeros((self.n_objects, 3, 6, 6))
        q[..., :3, :3] = self.sigma2[..., 0, None, None] * self._q_unit
        q[..., 3:, 3:] = self.sigma2[..., 1, None, None] * self._q_unit
        return q

    def _drift(self, x0: np.ndarray) -> np.ndarray:
        return self._u * x0[..., _ACC_OF]

    def step(self, z: np.ndarray) -> None:
        arr = self._check_z(z)
        c = self.config
        if self.state is None:
            m = self.n_objects
            mean = np.zeros((m, 3, 6))
            mean[..., 0], mean[..., 3] = arr[:, None, 0], arr[:, None, 1]
            if self._object_std is None:
                var = [
                    self.measurement_std**2,
                    c.init_velocity_std**2,
                    c.init_acceleration_std**2,
                ] * 2
                cov = np.broadcast_to(np.diag(var), (m, 3, 6, 6)).copy()
            else:
                cov = np.empty((m, 3, 6, 6))
                for i, sd in enumerate(self._object_std):
                    var = [sd**2, c.init_velocity_std**2, c.init_acceleration_std**2] * 2
                    cov[i] = np.diag(var)
            probs = np.broadcast_to(
                np.asarray(c.imm_initial_probabilities, dtype=float), (m, 3)
            ).copy()
            self.state = IMMState.trusted(K.GaussianState.trusted(mean, cov), probs)
            self._history = [mean]
            self.n_steps = 1
            return
        prior = self._prior()
        if self._kernel is not None:
            res = self._kernel.update(prior, arr, self._r)
        else:
            res = imm_update(prior, arr, self._h, self._r, validate=False)
        self.state = res.state
        post = res.state.modes.mean
        self._history = [*self._history[-2:], post]
        h = self._history
        if self._adapt is not None:
            lam, sigma2 = self._adapt.step(
                prior.modes.mean, res.innovation, res.innovation_cov,
                [h[-1], h[-2], h[-3]] if len(h) >= 3 else None,
            )  # fmt: skip
            self.last_lambda = lam
            if sigma2 is not None:
                self.sigma2 = sigma2
            self.n_steps += 1
            return
        innov = res.innovation  # (M, 3, 2)
        s_diag = res.innovation_cov[..., [0, 1], [0, 1]]
        a_n, r_n = normalise_inputs(prior.modes.mean[..., _ACC], innov, s_diag, c.fuzzy)
        self.last_lambda = self._fuzzy(a_n, r_n)
        if len(h) >= 3:
            self.sigma2 = igauss_unchecked(  # dt, floor: the config; lambda: the engine
                h[-1][..., _VEL],
                h[-2][..., _VEL],
                h[-3][..., _VEL],
                h[-1][..., _ACC],
                h[-2][..., _ACC],
                dt=self.dt,
                lam=self.last_lambda,
                floor=c.sigma2_floor,
            )
        self.n_steps += 1

    def _state_key(self) -> tuple[Any, ...]:
        return (self.n_steps, self.config, self.state, self.sigma2)

    def estimate(self) -> Estimate:
        self._check_started()
        return self._cached("estimate", self._estimate)

    def _estimate(self) -> Estimate:
        state = self.state
        assert state is not None
        # The combined mean as combine() computes it; the covariance when first read.
        mean = (state.probabilities[..., None, :] @ state.modes.mean)[..., 0, :]
        # Basic slices (0::3 is _POS, 1::3 _VEL, 2::3 _ACC): the same copies, without the
        # index arrays' fancy indexing.
        pos = mean[..., 0::3].copy()
        vel = mean[..., 1::3].copy()
        acc = mean[..., 2::3].copy()
        _readonly(pos, vel, acc)

        def position_cov() -> np.ndarray:
            pcov = state.combined().cov[..., 0::3, 0::3].copy()
            pcov.setflags(write=False)
            return pcov

        return Estimate(position=pos, velocity=vel, acceleration=acc, position_cov=position_cov)

    def predict(self, n: int) -> Prediction:
        self._check_started()
        n = self._check_n(n)
        return self._cached(n, lambda: self._predict(n))

    def _prior(self) -> IMMState:
        """IMM steps 1-2 from the current state: the first step of the planner's prediction
        when one was made from this state and its covariances were read (the same operations
        on the same arrays, so bit-identical: ``tests/tracking/test_imm_fast.py``), else
        :func:`imm_predict`."""
        assert self.state is not None
        hz = self._horizon
        if hz is not None and hz[0] is self.state and hz[1] is self.sigma2:
            h = hz[2]
            covs = h.computed_mode_covs()
            if covs is not None:
                return IMMState.trusted(
                    K.GaussianState.trusted(
                        h.mode_means[..., 1, :, :].copy(), covs[..., 1, :, :, :].copy()
                    ),
                    h.probabilities[..., 1, :].copy(),
                )
        if self._kernel is not None:
            h = self._kernel.horizon(self.state, self._q(), 1)
            covs = h.mode_covs()
            return IMMState.trusted(
                K.GaussianState.trusted(h.mode_means[..., 1, :, :], covs[..., 1, :, :, :]),
                h.probabilities[..., 1, :],
            )
        return imm_predict(self.state, self.transition, self._phi, self._q(), self._drift)

    def _predict(self, n: int) -> Prediction:
        """Eq. (16) by :func:`toolkit.tracking.imm.imm_horizon`: the means now, the
        covariances when first read (a target's prediction is read for positions only)."""
        assert self.state is not None
        if self._kernel is not None:
            h = self._kernel.horizon(self.state, self._q(), n)
        else:
            h = imm_horizon(self.state, self.transition, self._phi, self._q(), n, self._drift)
        if n >= 1:
            self._horizon = (self.state, self.sigma2, h)
        means = h.mean()
        pos = means[..., 0::3].copy()
        _readonly(pos, means)

        def covs() -> np.ndarray:
            c = h.cov()
            c.setflags(write=False)
            return c

        def position_cov() -> np.ndarray:
            pcov = covs()[..., 0::3, 0::3].copy()
            pcov.setflags(write=False)
            return pcov

        return Prediction(position=pos, position_cov=position_cov, mean=means, cov=covs)
