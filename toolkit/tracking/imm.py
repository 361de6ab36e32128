"""Interacting multiple model estimator (Blom & Bar-Shalom 1988; the paper's ref. [23]).

Section 3.2.1 ("Adaptive alpha") runs three I-Gauss filters with different maneuver
frequencies in an IMM. One cycle, for modes ``i, j = 1..r`` and Markov transition matrix
``p_ij = P(mode j at k | mode i at k-1)`` (rows sum to 1):

1. mixing: ``c_j = sum_i p_ij mu_i``, ``w_ij = p_ij mu_i / c_j``,
   ``x0_j = sum_i w_ij x_i``, ``P0_j = sum_i w_ij (P_i + (x_i - x0_j)(x_i - x0_j)^T)``;
2. mode-matched prediction from ``(x0_j, P0_j)`` with mode ``j``'s model;
3. mode-matched Kalman update, likelihood ``L_j = N(r_j; 0, S_j)``;
4. ``mu_j = L_j c_j / sum_l L_l c_l`` (computed in the log domain);
5. output: the moment-matched mixture ``x = sum_j mu_j x_j``,
   ``P = sum_j mu_j (P_j + (x_j - x)(x_j - x)^T)``.

Everything is vectorised: the mode axis sits just before the state axis (means
``(..., r, n)``, covariances ``(..., r, n, n)``, probabilities ``(..., r)``) and all modes,
objects and axes go through each step in one call.

Models of different state size (e.g. CV with CA) share one common state by the embedding of
:func:`embed_model`: a model that lacks a component has zero rows and columns for it in
``Phi``, so that component is reset to 0 at each prediction and carries the fixed variance
``pad_variance`` (default 0: the mode asserts the missing component is exactly 0). The
model's own components are then predicted exactly as the smaller model would, because a
zero column means the missing component never feeds them, and the Kalman update leaves a
component with zero cross-covariance unchanged. Mixing into a larger mode then sees the
smaller mode's estimate with that component 0 (variance ``pad_variance``); mixing into the
smaller mode carries the larger modes' value, which its next prediction discards.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from toolkit.tracking.kalman import _ADJ_SIGN, GaussianState, _eye, _inv_small, check_covariance

__all__ = [
    "IMMHorizon",
    "IMMState",
    "IMMUpdate",
    "check_transition",
    "combine",
    "embed_model",
    "imm_horizon",
    "imm_predict",
    "imm_predict_n",
    "imm_update",
    "mix",
]


def check_transition(transition: Any, r: int | None = None) -> np.ndarray:
    """Validate a Markov transition matrix ``(r, r)``: entries >= 0, rows summing to 1."""
    p = np.asarray(transition, dtype=float)
    if p.ndim != 2 or p.shape[0] != p.shape[1] or (r is not None and p.shape[0] != r):
        want = f"({r}, {r})" if r is not None else "(r, r)"
        raise ValueError(f"transition must have shape {want}, got {p.shape}")
    if (
        not np.all(np.isfinite(p))
        or np.any(p < 0)
        or not np.allclose(p.sum(axis=1), 1.0, atol=1e-9)
    ):
        raise ValueError(f"transition must be >= 0 with rows summing to 1, got {p!r}")
    return p


@dataclass(frozen=True, slots=True, eq=False)
class IMMState:
    """Mode-conditioned estimates and mode probabilities.

    Attributes
    ----------
    modes : GaussianState
        Mean ``(..., r, n)``, covariance ``(..., r, n, n)``.
    probabilities : numpy.ndarray, shape ``(..., r)``
        Mode probabilities ``mu_j`` (>= 0, summing to 1 over the last axis).
    """

    modes: GaussianState
    probabilities: np.ndarray

    def __post_init__(self) -> None:
        mu = np.asarray(self.probabilities, dtype=float)
        if self.modes.mean.ndim < 2 or mu.shape != self.modes.mean.shape[:-1]:
            raise ValueError(
                f"probabilities must have shape {self.modes.mean.shape[:-1]} (batch + (r,)), got {mu.shape}"
            )
        if (
            not np.all(np.isfinite(mu))
            or np.any(mu < 0)
            or not np.allclose(mu.sum(axis=-1), 1.0, atol=1e-9)
        ):
            raise ValueError(f"probabilities must be >= 0 and sum to 1, got {mu!r}")
        object.__setattr__(self, "probabilities", mu)

    @classmethod
    def trusted(cls, modes: GaussianState, probabilities: np.ndarray) -> IMMState:
        """Build without validation (internal hot paths)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "modes", modes)
        object.__setattr__(obj, "probabilities", probabilities)
        return obj

    def combined(self) -> GaussianState:
        """The moment-matched output estimate (step 5), mean ``(..., n)``."""
        return combine(self.modes, self.probabilities)


class IMMUpdate(NamedTuple):
    """Result of :func:`imm_update`.

    Attributes
    ----------
    state : IMMState
        Posterior mode-conditioned estimates and mode probabilities.
    innovation : numpy.ndarray, shape ``(..., r, m)``
        Mode-matched innovations.
    innovation_cov : numpy.ndarray, shape ``(..., r, m, m)``
    log_likelihood : numpy.ndarray, shape ``(..., r)``
        ``log N(r_j; 0, S_j)``.
    """

    state: IMMState
    innovation: np.ndarray
    innovation_cov: np.ndarray
    log_likelihood: np.ndarray


def _outer(d: np.ndarray) -> np.ndarray:
    return d[..., :, None] * d[..., None, :]


def combine(modes: GaussianState, weights: np.ndarray) -> GaussianState:
    """Moment-matched mixture: ``x = sum_j w_j x_j``, ``P = sum_j w_j (P_j + d_j d_j^T)``.

    Parameters
    ----------
    modes : GaussianState
        Mean ``(..., r, n)``, covariance ``(..., r, n, n)``.
    weights : numpy.ndarray, shape ``(..., r)``
        Mixture weights summing to 1.
    """
    x = (weights[..., None, :] @ modes.mean)[..., 0, :]
    d = modes.mean - x[..., None, :]
    spread = modes.cov + _outer(d)
    n = x.shape[-1]
    p = (weights[..., None, :] @ spread.reshape((*spread.shape[:-2], n * n)))[..., 0, :]
    return GaussianState.trusted(x, p.reshape((*p.shape[:-1], n, n)))


def mix(state: IMMState, transition: np.ndarray) -> tuple[GaussianState, np.ndarray]:
    """IMM interaction (step 1): mixed initial conditions and predicted mode probabilities.

    Parameters
    ----------
    state : IMMState
        Posterior at ``k-1``: mean ``(..., r, n)``, probabilities ``(..., r)``.
    transition : numpy.ndarray, shape ``(r, r)``
        ``p_ij``, rows summing to 1 (validated by the callers that take user input).

    Returns
    -------
    mixed : GaussianState
        ``(x0_j, P0_j)``, mean ``(..., r, n)``.
    c_bar : numpy.ndarray, shape ``(..., r)``
        Predicted mode probabilities ``c_j = sum_i p_ij mu_i``.
    """
    wt, c_bar = _mixing_weights(state.probabilities, transition)
    x = state.modes.mean  # (..., i, n)
    x0 = wt @ x  # (..., j, n)
    return GaussianState.trusted(x0, _mixed_cov(wt, x, x0, state.modes.cov)), c_bar


def _mixing_weights(mu: np.ndarray, transition: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 1's weights ``w (..., j, i) = p_ij mu_i / c_j`` and ``c_bar (..., j)``."""
    joint = mu[..., :, None] * transition  # (..., i, j) = p_ij mu_i
    c_bar = np.add.reduce(joint, axis=-2)
    safe = np.where(c_bar > 0, c_bar, 1.0)
    return (joint / safe[..., None, :]).swapaxes(-1, -2), c_bar  # (..., j, i) = w_ij


def _mixed_cov(wt: np.ndarray, x: np.ndarray, x0: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Step 1's ``P0_j = sum_i w_ij (P_i + d_ij d_ij^T)``, ``d_ij = x_i - x0_j``."""
    n = x.shape[-1]
    d = x[..., None, :, :] - x0[..., :, None, :]  # (..., j, i, n)
    # sum_i w_ij (P_i + d_ij d_ij^T) as one matmul over the flattened n x n entries.
    spread = cov[..., None, :, :, :] + _outer(d)  # (..., j, i, n, n)
    flat = spread.reshape((*spread.shape[:-2], n * n))  # (..., j, i, n*n)
    p0 = (wt[..., :, None, :] @ flat)[..., 0, :]  # (..., j, n*n)
    return p0.reshape((*p0.shape[:-1], n, n))


def imm_predict(
    state: IMMState,
    transition: np.ndarray,
    phi: np.ndarray,
    q: np.ndarray,
    drift: Callable[[np.ndarray], np.ndarray] | None = None,
) -> IMMState:
    """IMM steps 1-2: mix, then predict every mode with its own model.

    Parameters
    ----------
    state : IMMState
        Posterior at ``k-1``.
    transition : numpy.ndarray, shape ``(r, r)``
    phi : numpy.ndarray, shape ``(..., r, n, n)``
        Per-mode transition matrices (e.g. ``(r, n, n)`` shared by all objects).
    q : numpy.ndarray, shape ``(..., r, n, n)``
        Per-mode process noise.
    drift : callable, optional
        ``drift(x0) -> (..., r, n)``: known input term from the mixed means (the
        current-statistical ``U a_bar`` with ``a_bar`` the mixed acceleration).

    Returns
    -------
    IMMState
        Mode-conditioned priors at ``k`` with probabilities ``c_bar``.
    """
    mixed, c_bar = mix(state, transition)
    x0, p0 = mixed.mean, mixed.cov
    phit = phi.swapaxes(-1, -2)
    x = (x0[..., None, :] @ phit)[..., 0, :]
    if drift is not None:
        x = x + drift(x0)
    p = phi @ p0 @ phit
    p += q
    return IMMState.trusted(GaussianState.trusted(x, p), c_bar)


def imm_update(prior: IMMState, z: Any, H: Any, R: Any, *, validate: bool = True) -> IMMUpdate:
    """IMM steps 3-4: mode-matched Joseph-form updates and mode probabilities.

    Parameters
    ----------
    prior : IMMState
        Mode-conditioned priors (mean ``(..., r, n)``) and predicted probabilities ``c_bar``.
    z : array_like, shape ``(..., m)``
        Measurements (shared by all modes).
    H : array_like, shape ``(m, n)`` or ``(..., r, m, n)``
    R : array_like, shape ``(m, m)`` or ``(..., r, m, m)``
    validate : bool
        Check shapes and ``R``.
    """
    z = np.asarray(z, dtype=float)
    h = np.asarray(H, dtype=float)
    r = np.asarray(R, dtype=float)
    x, p = prior.modes.mean, prior.modes.cov
    n = x.shape[-1]
    if validate:
        if h.ndim < 2 or h.shape[-1] != n:
            raise ValueError(f"H must have shape (..., m, {n}), got {h.shape}")
        if z.ndim < 1 or z.shape[-1] != h.shape[-2] or not np.all(np.isfinite(z)):
            raise ValueError(f"z must be finite with shape (..., {h.shape[-2]}), got {z.shape}")
        if r.shape[-2:] != (h.shape[-2],) * 2:
            raise ValueError(
                f"R must have shape (..., {h.shape[-2]}, {h.shape[-2]}), got {r.shape}"
            )
        check_covariance("R", r)
    ht = h.swapaxes(-1, -2)
    innov = z[..., None, :] - (h @ x[..., :, None])[..., 0]  # (..., r, m)
    pht = p @ ht
    s = h @ pht + r
    m = innov.shape[-1]
    det = None
    if m == 2:  # _inv_small's closed form, its determinant kept for the likelihood
        det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
        s_inv = s[..., ::-1, ::-1].swapaxes(-1, -2) * (_ADJ_SIGN / det[..., None, None])
    else:
        s_inv = _inv_small(s)
    k = pht @ s_inv
    x_new = x + (k @ innov[..., :, None])[..., 0]
    a = _eye(n) - k @ h
    p_new = a @ p @ a.swapaxes(-1, -2)
    p_new += k @ r @ k.swapaxes(-1, -2)
    p_new += p_new.swapaxes(-1, -2).copy()
    p_new *= 0.5
    nis = np.add.reduce(innov * (s_inv @ innov[..., :, None])[..., 0], axis=-1)
    if m == 1:
        logdet = np.log(s[..., 0, 0])
    elif det is not None:
        logdet = np.log(det)
    else:
        logdet = np.linalg.slogdet(s)[1]
    loglik = -0.5 * (nis + logdet + m * np.log(2.0 * np.pi))
    with np.errstate(divide="ignore"):
        logpost = np.log(prior.probabilities) + loglik
    logpost -= np.maximum.reduce(logpost, axis=-1, keepdims=True)
    post = np.exp(logpost)
    post /= np.add.reduce(post, axis=-1, keepdims=True)
    state = IMMState.trusted(GaussianState.trusted(x_new, p_new), post)
    return IMMUpdate(state, innov, s, loglik)


def imm_predict_n(
    state: IMMState,
    transition: np.ndarray,
    phi: np.ndarray,
    q: np.ndarray,
    n_steps: int,
    drift: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (16) for the IMM: ``n_steps`` IMM predictions without measurements.

    Each step mixes with the Markov chain and predicts every mode (:func:`imm_predict`), so
    the mode probabilities follow ``mu <- mu P``; the output is the moment-matched mixture.
    Computed by :func:`imm_horizon` (the same arithmetic, bit for bit).

    Returns
    -------
    means : numpy.ndarray, shape ``batch + (n_steps + 1, n)``
        Combined means, index 0 the combined posterior.
    covs : numpy.ndarray, shape ``batch + (n_steps + 1, n, n)``
    probabilities : numpy.ndarray, shape ``batch + (n_steps + 1, r)``
    """
    h = imm_horizon(state, transition, phi, q, n_steps, drift)
    return h.mean(), h.cov(), h.probabilities


class IMMHorizon:
    """The ``n_steps`` IMM predictions of :func:`imm_horizon`, combined on demand.

    The mode means and probabilities are computed on construction (they never depend on
    the covariances); the mode covariances only when :meth:`cov` is first called (a
    target's prediction needs positions only).

    Attributes
    ----------
    mode_means : numpy.ndarray, shape ``batch + (K, r, n)``
        Mode-conditioned means at steps ``0..n_steps`` (``K = n_steps + 1``).
    probabilities : numpy.ndarray, shape ``batch + (K, r)``
        Mode probabilities at those steps.
    """

    __slots__ = (
        "_cov", "_cov0", "_mean", "_mix", "_mode_covs", "_phi", "_q", "mode_means", "probabilities",
    )  # fmt: skip

    def __init__(
        self,
        mode_means: np.ndarray,
        probabilities: np.ndarray,
        cov0: np.ndarray,
        mixing: list[tuple[np.ndarray, np.ndarray]],
        phi: np.ndarray,
        q: np.ndarray,
    ) -> None:
        self.mode_means = mode_means
        self.probabilities = probabilities
        self._cov0 = cov0
        self._mix = mixing
        self._phi = phi
        self._q = q
        self._mean: np.ndarray | None = None
        self._cov: np.ndarray | None = None
        self._mode_covs: np.ndarray | None = None

    @classmethod
    def computed(
        cls,
        mode_means: np.ndarray,
        probabilities: np.ndarray,
        mode_covs: np.ndarray,
        mean: np.ndarray,
        cov: np.ndarray,
    ) -> IMMHorizon:
        """A horizon whose covariances and combination are already computed (the compiled
        IMM, :mod:`toolkit.tracking._imm_kernel`)."""
        obj = cls(mode_means, probabilities, mode_covs[..., 0, :, :, :], [], mode_covs, mode_covs)
        obj._mode_covs = mode_covs
        obj._mean = mean
        obj._cov = cov
        return obj

    def mode_covs(self) -> np.ndarray:
        """Mode-conditioned covariances ``batch + (K, r, n, n)`` (computed once): the
        recursion of :func:`imm_predict` (mixing spread, ``Phi P0 Phi^T + Q``)."""
        if self._mode_covs is None:
            self._mode_covs = self._recursion()
        return self._mode_covs

    def computed_mode_covs(self) -> np.ndarray | None:
        """:meth:`mode_covs` if already computed, else None (never computes)."""
        return self._mode_covs

    def _recursion(self) -> np.ndarray:
        xs = self.mode_means
        k = xs.shape[-3]
        n = xs.shape[-1]
        covs = np.empty((*xs.shape, n))
        covs[..., 0, :, :, :] = p = self._cov0
        if k == 1:
            return covs
        phi = self._phi
        phit = phi.swapaxes(-1, -2)
        # The spreads d d^T of every step's mixing in one pass (the means are all known):
        # the same elementwise products as _mixed_cov's, step by step.
        x0s = np.stack([x0 for _, x0 in self._mix], axis=-3)  # (..., K-1, j, n)
        spreads = _outer(xs[..., :-1, None, :, :] - x0s[..., :, :, None, :])
        nn = (*xs.shape[:-3], xs.shape[-2], xs.shape[-2], n * n)  # (..., j, i, n*n)
        for j in range(1, k):
            wt = self._mix[j - 1][0]
            flat = (p[..., None, :, :, :] + spreads[..., j - 1, :, :, :, :]).reshape(nn)
            p0 = (wt[..., :, None, :] @ flat)[..., 0, :]
            p = phi @ p0.reshape((*p0.shape[:-1], n, n)) @ phit
            p += self._q
            covs[..., j, :, :, :] = p
        return covs

    def mean(self) -> np.ndarray:
        """Combined means ``batch + (K, n)``: ``x = sum_j mu_j x_j`` per step."""
        if self._mean is None:
            self._mean = (self.probabilities[..., None, :] @ self.mode_means)[..., 0, :]
        return self._mean

    def cov(self) -> np.ndarray:
        """Combined covariances ``batch + (K, n, n)``, step 5 of the module docstring."""
        if self._cov is None:
            x = self.mean()
            d = self.mode_means - x[..., None, :]
            spread = self.mode_covs() + _outer(d)
            n = x.shape[-1]
            w = self.probabilities[..., None, :]
            p = (w @ spread.reshape((*spread.shape[:-2], n * n)))[..., 0, :]
            self._cov = p.reshape((*p.shape[:-1], n, n))
        return self._cov


def imm_horizon(
    state: IMMState,
    transition: np.ndarray,
    phi: np.ndarray,
    q: np.ndarray,
    n_steps: int,
    drift: Callable[[np.ndarray], np.ndarray] | None = None,
) -> IMMHorizon:
    """:func:`imm_predict_n` with the covariances left for later (:class:`IMMHorizon`).

    The same arithmetic as ``n_steps`` calls of :func:`imm_predict` and one
    :func:`combine` per step, bit for bit (``tests/tracking/test_imm_fast.py``), in fewer
    array operations: the means and probabilities first (they do not depend on the
    covariances), the covariance recursion only on demand, and the combination of all steps
    in one batched product.
    """
    if not isinstance(n_steps, int | np.integer) or n_steps < 0:
        raise ValueError(f"n_steps must be an int >= 0, got {n_steps!r}")
    x, mu = state.modes.mean, state.probabilities
    k = int(n_steps) + 1
    xs = np.empty((*x.shape[:-2], k, *x.shape[-2:]))
    mus = np.empty((*mu.shape[:-1], k, mu.shape[-1]))
    xs[..., 0, :, :] = x
    mus[..., 0, :] = mu
    phit = phi.swapaxes(-1, -2)
    mixing: list[tuple[np.ndarray, np.ndarray]] = []
    if k == 1:
        return IMMHorizon(xs, mus, state.modes.cov, mixing, phi, q)
    # The mode probabilities first (they depend on nothing else), then every step's mixing
    # weights in one pass: _mixing_weights' operations, elementwise, on the stacked steps.
    joints = []
    for j in range(1, k):
        joint = mu[..., :, None] * transition  # (..., i, j) = p_ij mu_i
        mu = np.add.reduce(joint, axis=-2)
        mus[..., j, :] = mu
        joints.append(joint)
    c_bar = mus[..., 1:, :]
    safe = np.where(c_bar > 0, c_bar, 1.0)
    wts = (np.stack(joints, axis=-3) / safe[..., None, :]).swapaxes(-1, -2)  # (..., K-1, j, i)
    for j in range(1, k):
        wt = wts[..., j - 1, :, :]
        x0 = wt @ x
        x = (x0[..., None, :] @ phit)[..., 0, :]
        if drift is not None:
            x = x + drift(x0)
        xs[..., j, :, :] = x
        mixing.append((wt, x0))
    return IMMHorizon(xs, mus, state.modes.cov, mixing, phi, q)


def embed_model(
    phi: np.ndarray,
    q: np.ndarray,
    index: Sequence[int],
    n_common: int,
    *,
    pad_variance: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Embed a smaller model in the IMM's common state (module docstring).

    Parameters
    ----------
    phi, q : numpy.ndarray, shape ``(..., n, n)``
        The model's own transition and process noise.
    index : sequence of int
        Positions of the model's ``n`` components in the common state, e.g. ``(0, 1)`` for
        CV ``[p, v]`` inside ``[p, v, a]``, or ``(0, 1, 3, 4)`` for 2D CV inside the joint
        ``[x, vx, ax, y, vy, ay]``.
    n_common : int
        Common state dimension.
    pad_variance : float
        Variance (>= 0) given to each missing component at every prediction.

    Returns
    -------
    phi_e, q_e : numpy.ndarray, shape ``(..., n_common, n_common)``
    """
    idx = np.asarray(index, dtype=int)
    phi = np.asarray(phi, dtype=float)
    q = np.asarray(q, dtype=float)
    n = phi.shape[-1]
    if (
        idx.shape != (n,)
        or len(set(idx.tolist())) != n
        or np.any(idx < 0)
        or np.any(idx >= n_common)
    ):
        raise ValueError(
            f"index must list {n} distinct positions in [0, {n_common}), got {index!r}"
        )
    if not np.isfinite(pad_variance) or pad_variance < 0:
        raise ValueError(f"pad_variance must be finite and >= 0, got {pad_variance!r}")
    batch = phi.shape[:-2]
    phi_e = np.zeros((*batch, n_common, n_common))
    q_e = np.zeros((*batch, n_common, n_common))
    phi_e[..., idx[:, None], idx[None, :]] = phi
    q_e[..., idx[:, None], idx[None, :]] = q
    missing = np.setdiff1d(np.arange(n_common), idx)
    q_e[..., missing, missing] = pad_variance
    return phi_e, q_e
