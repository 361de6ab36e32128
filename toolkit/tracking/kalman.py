"""Kalman filter, Eq. (A25)-(A31): immutable Gaussian states, predict, Joseph-form update.

States are :class:`GaussianState` objects (mean ``(..., n)``, covariance ``(..., n, n)``)
with any leading batch shape; :func:`predict` and :func:`update` return new states and
broadcast over the batch, so one call filters many objects. For the paper's uncoupled 2D
models the fast layout puts the axis in the batch: mean ``(M, 2, n)``, covariance
``(M, 2, n, n)``, a scalar position measurement per axis (``H`` of shape ``(1, n)``). This is
exact, not an approximation: with block-diagonal ``Phi``, ``Q``, ``H``, ``R`` and initial
covariance the filter's covariance stays block-diagonal, and each block evolves on its own.
:func:`to_joint` / :func:`from_joint` convert to and from the joint ``[x, vx, ax, y, vy, ay]``
layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Any, NamedTuple

import numpy as np

from toolkit.tracking.models import DiscreteModel

__all__ = [
    "GaussianState",
    "UpdateResult",
    "from_joint",
    "log_likelihood",
    "nees",
    "nis",
    "predict",
    "predict_arrays",
    "predict_n",
    "predict_update",
    "to_joint",
    "update",
]

_SYM_RTOL = 1e-9
_GEMM_MIN = 8  # batch size from which a shared Phi is applied by reshaped GEMMs
_PSD_RTOL = 1e-9


def check_covariance(name: str, cov: np.ndarray) -> None:
    """Raise ValueError unless ``cov`` (..., n, n) is finite, symmetric and PSD (to rtol 1e-9)."""
    if cov.ndim < 2 or cov.shape[-1] != cov.shape[-2]:
        raise ValueError(f"{name} must have shape (..., n, n), got {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} must be finite, got {cov!r}")
    scale = np.max(np.abs(cov), axis=(-2, -1), initial=0.0)
    asym = np.max(np.abs(cov - np.swapaxes(cov, -1, -2)), axis=(-2, -1), initial=0.0)
    if np.any(asym > _SYM_RTOL * scale):
        raise ValueError(
            f"{name} must be symmetric, got asymmetry {float(np.max(asym)):.3g} in {cov!r}"
        )
    eig = np.linalg.eigvalsh(cov)
    if np.any(eig[..., 0] < -_PSD_RTOL * np.maximum(scale, np.finfo(float).tiny)):
        raise ValueError(
            f"{name} must be positive semi-definite, got eigenvalue {float(np.min(eig)):.3g}"
        )


@dataclass(frozen=True, slots=True, eq=False)
class GaussianState:
    """A batch of Gaussian state estimates.

    Attributes
    ----------
    mean : numpy.ndarray, shape ``(..., n)``
        State means (per-axis state ``[p, v, a]`` in m, m/s, m/s^2 for the paper's models).
    cov : numpy.ndarray, shape ``(..., n, n)``
        Covariances; validated finite, symmetric and positive semi-definite.
    """

    mean: np.ndarray
    cov: np.ndarray
    # Internal: for states made by the small-batch paths, one array ``(..., L)`` whose rows
    # start ``[mean (n), cov row-major (n*n)]`` and end with a constant 1.0; ``mean`` and
    # ``cov`` are views of it. :func:`predict` then runs as one affine matrix product.
    _packed: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float)
        cov = np.asarray(self.cov, dtype=float)
        if mean.ndim < 1:
            raise ValueError(f"mean must have shape (..., n), got {mean.shape}")
        if not np.all(np.isfinite(mean)):
            raise ValueError(f"mean must be finite, got {mean!r}")
        if cov.shape != mean.shape + mean.shape[-1:]:
            raise ValueError(
                f"cov must have shape {mean.shape + mean.shape[-1:]} to match mean {mean.shape}, got {cov.shape}"
            )
        check_covariance("cov", cov)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cov", cov)

    @classmethod
    def trusted(cls, mean: np.ndarray, cov: np.ndarray) -> GaussianState:
        """Build without validation: for internal hot paths whose outputs are PSD by construction."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "mean", mean)
        object.__setattr__(obj, "cov", cov)
        object.__setattr__(obj, "_packed", None)
        return obj

    @classmethod
    def _from_packed(cls, buf: np.ndarray, n: int) -> GaussianState:
        """Views ``mean``, ``cov`` of a packed ``(..., L)`` array (layout: see ``_packed``)."""
        obj = object.__new__(cls)
        d = n + n * n
        mean: np.ndarray
        cov: np.ndarray
        if buf.ndim == 2:  # explicit slices: ``...`` indexing costs more
            mean, cov = buf[:, :n], buf[:, n:d].reshape(buf.shape[0], n, n)
        elif buf.ndim == 3:  # (M, 2, L): the tracker bank's layout
            mean, cov = buf[:, :, :n], buf[:, :, n:d].reshape(buf.shape[0], buf.shape[1], n, n)
        else:
            mean = buf[..., :n]
            cov = buf[..., n:d].reshape((*buf.shape[:-1], n, n))
        setattr_ = object.__setattr__
        setattr_(obj, "mean", mean)
        setattr_(obj, "cov", cov)
        setattr_(obj, "_packed", buf)
        return obj

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.mean.shape[-1])

    def __getitem__(self, index: Any) -> GaussianState:
        """Index the batch dimensions (never the state dimension)."""
        return GaussianState.trusted(self.mean[index], self.cov[index])


class UpdateResult(NamedTuple):
    """Result of :func:`update`: unpacks as ``state, innovation, innovation_cov``.

    Attributes
    ----------
    state : GaussianState
        Posterior ``x(k|k)``, ``P(k|k)`` (Eq. (A26), (A30)).
    innovation : numpy.ndarray, shape ``(..., m)``
        ``r(k) = z(k) - H x(k|k-1)`` (Eq. (A31)).
    innovation_cov : numpy.ndarray, shape ``(..., m, m)``
        ``S(k) = H P(k|k-1) H^T + R``.
    """

    state: GaussianState
    innovation: np.ndarray
    innovation_cov: np.ndarray


def predict_arrays(
    mean: np.ndarray,
    cov: np.ndarray,
    phi: np.ndarray,
    q: np.ndarray,
    drift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One prediction on raw arrays, Eq. (A27) and (A29), no validation.

    ``x' = Phi x + drift``, ``P' = Phi P Phi^T + Q`` (symmetric to rounding; :func:`update`
    and :func:`predict_n` symmetrise exactly).

    Parameters
    ----------
    mean : numpy.ndarray, shape ``(..., n)``
    cov : numpy.ndarray, shape ``(..., n, n)``
    phi : numpy.ndarray, shape ``(..., n, n)``
    q : numpy.ndarray, shape ``(..., n, n)``
    drift : numpy.ndarray, shape ``(..., n)``, optional
        Known input term, e.g. ``U a_bar`` of the current-statistical model.
    """
    # ndarray methods and operators: np.swapaxes/np.matmul cost ~1 us of dispatch each here.
    phit = phi.mT
    if phi.ndim == 2 and cov.ndim > 2 and cov.size >= _GEMM_MIN * phi.size:
        # One Phi for a large batch: two reshaped GEMMs instead of a stack of tiny matmuls
        # (4x faster for 200 3x3 blocks; slower for a handful). Y = P Phi^T, and since P is
        # symmetric, Y^T Phi^T = Phi P Phi^T.
        n = phi.shape[-1]
        m = (mean.reshape(-1, n) @ phit).reshape(mean.shape)
        y = (cov.reshape(-1, n) @ phit).reshape(cov.shape)
        p = (y.swapaxes(-1, -2).reshape(-1, n) @ phit).reshape(cov.shape)
    else:
        m = mean @ phit if phi.ndim == 2 else (mean[..., None, :] @ phit)[..., 0, :]
        p = phi @ cov @ phit
    if drift is not None:
        m = m + drift
    if q.ndim <= 2 or q.shape == p.shape:
        p += q  # p is a fresh array here
    else:
        p = p + q
    return m, p


def _drift(model: DiscreteModel, mean: np.ndarray, a_bar: Any) -> np.ndarray | None:
    if model.u is None:
        if a_bar is not None:
            raise ValueError(
                f"a_bar is only used by the current-statistical model, not {model.name!r}"
            )
        return None
    ab = mean[..., 2] if a_bar is None else np.asarray(a_bar, dtype=float)
    return model.u * ab[..., None]


def predict(
    state: GaussianState,
    model: DiscreteModel,
    *,
    sigma2: Any = None,
    q: Any = None,
    a_bar: Any = None,
) -> GaussianState:
    """Predict one step, Eq. (A27) and (A29): ``x(k|k-1)``, ``P(k|k-1)``.

    Parameters
    ----------
    state : GaussianState
        ``x(k-1|k-1)``: mean ``(..., n)``, covariance ``(..., n, n)``, ``n == model.n``.
    model : DiscreteModel
        Per-axis model (its ``phi`` broadcasts against the state's batch shape).
    sigma2 : array_like, optional
        Variance parameter per batch element, shape broadcastable to ``state.mean.shape[:-1]``
        (e.g. the adaptive ``sigma_a^2`` of Eq. (14)/(15) per object and axis); default the
        model's own.
    q : array_like, optional
        Process-noise covariance ``(..., n, n)`` used as is (overrides ``sigma2``).
    a_bar : array_like, optional
        Mean acceleration (m/s^2) of the current-statistical model, shape
        ``state.mean.shape[:-1]``; default the state's acceleration component (the current
        estimate, as in the current-statistical model).

    Returns
    -------
    GaussianState
        The prior at the next sample time.

    Notes
    -----
    A posterior from the small-batch path of :func:`update` carries its mean and covariance
    in one packed row per filter; at the model's default ``Q``, without drift, its prediction
    is the one product ``[x', vec P', 1] = [x, vec P, ..., 1] T`` with ``T`` holding
    ``Phi``, ``Phi kron Phi`` and ``vec Q`` (the same Eq. (A27)/(A29), equal to rounding).
    """
    if state.mean.shape[-1] != model.phi.shape[-1]:
        raise ValueError(
            f"state has dimension {state.mean.shape[-1]} but model {model.name!r} has {model.n}"
        )
    if state._packed is not None and sigma2 is None and q is None and a_bar is None:
        prior = _predict_packed(state._packed, model)
        if prior is not None:
            return prior
    if q is not None:
        qq = np.asarray(q, dtype=float)
    else:
        qq = model.q if sigma2 is None else model.noise(sigma2)
    m, p = predict_arrays(state.mean, state.cov, model.phi, qq, _drift(model, state.mean, a_bar))
    return GaussianState.trusted(m, p)


# Affine one-step maps of packed states, keyed by (id(model), packed width); the entry holds
# the model, so its id cannot be reused while cached.
_AFFINE: dict[tuple[int, int], tuple[DiscreteModel, np.ndarray | None]] = {}
_AFFINE_MAX = 256


def _affine_transition(model: DiscreteModel, width: int) -> np.ndarray | None:
    """``T`` with ``[x', vec P', 1] = [x, vec P, ..., 1] @ T`` for ``model`` at default ``Q``.

    Eq. (A27)/(A29) as one linear map of the packed row: ``x' = Phi x`` and, in row-major
    ``vec``, ``vec(Phi P Phi^T) = (Phi kron Phi) vec P``, plus ``vec Q`` from the constant
    1.0 column. Columns between ``vec P`` and that 1.0 get zero rows. ``None`` when the
    model has a drift, a batch of ``Phi`` or a batched ``Q``.
    """
    key = (id(model), width)
    hit = _AFFINE.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    phi, q = model.phi, model.q
    n = phi.shape[-1]
    d = n + n * n
    t: np.ndarray | None = None
    if model.u is None and phi.ndim == 2 and q.shape == (n, n) and width > d:
        t = np.zeros((width, d + 1))
        t[:n, :n] = phi.T
        t[n:d, n:d] = np.kron(phi, phi).T
        t[-1, n:d] = q.reshape(-1)
        t[-1, d] = 1.0
        t.setflags(write=False)
    if len(_AFFINE) >= _AFFINE_MAX:
        _AFFINE.clear()
    _AFFINE[key] = (model, t)
    return t


def _predict_packed(buf: np.ndarray, model: DiscreteModel) -> GaussianState | None:
    """:func:`predict` at the model's default ``Q`` of a packed state: one matrix product."""
    t = _affine_transition(model, buf.shape[-1])
    if t is None:
        return None
    return GaussianState._from_packed(buf @ t, model.phi.shape[-1])


def _check_update_args(state: GaussianState, z: np.ndarray, h: np.ndarray, r: np.ndarray) -> None:
    n = state.mean.shape[-1]
    if h.ndim < 2 or h.shape[-1] != n:
        raise ValueError(f"H must have shape (..., m, {n}), got {h.shape}")
    m = h.shape[-2]
    if z.ndim < 1 or z.shape[-1] != m:
        raise ValueError(f"z must have shape (..., {m}) to match H {h.shape}, got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError(f"z must be finite, got {z!r}")
    if r.shape[-2:] != (m, m):
        raise ValueError(f"R must have shape (..., {m}, {m}), got {r.shape}")
    check_covariance("R", r)
    try:
        np.broadcast_shapes(state.mean.shape[:-1], z.shape[:-1], h.shape[:-2], r.shape[:-2])
    except ValueError:
        raise ValueError(
            f"batch shapes do not broadcast: state {state.mean.shape[:-1]}, z {z.shape[:-1]}, "
            f"H {h.shape[:-2]}, R {r.shape[:-2]}"
        ) from None


_ADJ_SIGN = np.array([[1.0, -1.0], [-1.0, 1.0]])


def _inv_small(s: np.ndarray) -> np.ndarray:
    """Inverse of ``(..., m, m)`` matrices: closed forms for m = 1, 2 (no LAPACK call overhead)."""
    m = s.shape[-1]
    if m == 1:
        return 1.0 / s
    if m == 2:
        det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
        return s[..., ::-1, ::-1].swapaxes(-1, -2) * (_ADJ_SIGN / det[..., None, None])
    return np.linalg.inv(s)


@cache
def _eye(n: int) -> np.ndarray:
    e = np.eye(n)
    e.setflags(write=False)
    return e


@cache
def _e0(n: int) -> np.ndarray:
    e = np.zeros((1, n))
    e[0, 0] = 1.0
    e.setflags(write=False)
    return e


@cache
def _position_constants(n: int) -> tuple[list[float], np.ndarray, np.ndarray]:
    """``H = [[1, 0, ...]]`` as a list (to recognise it), ``I`` and ``H`` (read-only)."""
    return [1.0] + [0.0] * (n - 1), _eye(n), _e0(n)


# Per-dimension constants of the position fast path, looked up without a function call.
_POSITION = {n: _position_constants(n) for n in (2, 3)}


def _unit_row(n: int) -> list[float]:
    c = _POSITION.get(n)
    return (c if c is not None else _position_constants(n))[0]


def update(state: GaussianState, z: Any, H: Any, R: Any, *, validate: bool = True) -> UpdateResult:
    """Measurement update, Eq. (A26), (A28), (A30), (A31), with the Joseph-form covariance.

    ``r = z - H x``, ``S = H P H^T + R``, ``K = P H^T S^-1`` (A28), ``x' = x + K r`` (A26),
    ``P' = (I - K H) P (I - K H)^T + K R K^T``: the Joseph form of (A30), which equals
    ``(I - K H) P`` for the optimal gain but stays symmetric positive semi-definite under
    rounding (it is a sum of two congruences of PSD matrices). The result is symmetrised.

    The per-axis position measurement ``H = [[1, 0, ...]]`` (shape ``(1, n)``, the paper's
    layout) takes a fast path that reads ``P H^T`` and ``H P H^T`` as slices of ``P``
    instead of running matrix products; it computes the same Joseph form (equal to the
    general path to rounding). Up to eight filters (e.g. one or a few objects with two
    axes) it runs in plain float arithmetic, where numpy's ~1 us per call would dominate;
    the posterior it returns then predicts in a single matrix product (see
    :func:`predict`). Inputs are never modified.

    Parameters
    ----------
    state : GaussianState
        Prior ``x(k|k-1)``: mean ``(..., n)``, covariance ``(..., n, n)``.
    z : array_like, shape ``(..., m)``
        Measurements (m).
    H : array_like, shape ``(..., m, n)``
        Measurement matrix.
    R : array_like, shape ``(..., m, m)``
        Measurement-noise covariance (m^2), symmetric PSD, ``H P H^T + R`` invertible.
    validate : bool
        Check shapes, finiteness and ``R``; internal callers that built the arguments pass
        ``False``.

    Returns
    -------
    UpdateResult
        ``(state, innovation, innovation_cov)``.
    """
    z = np.asarray(z, dtype=float)
    h = np.asarray(H, dtype=float)
    r = np.asarray(R, dtype=float)
    if validate:
        _check_update_args(state, z, h, r)
    x, p = state.mean, state.cov
    if h.ndim == 2 and h.shape[0] == 1 and h.tolist()[0] == _unit_row(x.shape[-1]):
        return _update_position(x, p, z, r, state._packed)
    return _update_general(x, p, z, h, r)


_SMALL_ROWS = 8  # batches of at most this many filters take the scalar position update


def _update_position(
    x: np.ndarray,
    p: np.ndarray,
    z: np.ndarray,
    r: np.ndarray,
    packed: np.ndarray | None = None,
) -> UpdateResult:
    """:func:`update` for ``H = [[1, 0, ...]]``: small batches by scalar arithmetic
    (:func:`_update_position_small`), others by :func:`_update_position_arrays`."""
    n = x.shape[-1]
    if 0 < x.size <= _SMALL_ROWS * n and n in _SMALL_KERNELS:
        res = _update_position_small(x, p, z, r, packed)
        if res is not None:
            return res
    return _update_position_arrays(x, p, z, r)


def _joseph_rows_3(
    rows: list[list[float]], zs: list[list[float]], rs: list[float]
) -> list[list[float]]:
    """Scalar Joseph update of ``n = 3`` filters (see :func:`_update_position_small`)."""
    out = []
    for row, (zz,), rr in zip(rows, zs, rs, strict=True):
        x0, x1, x2, p00, p01, p02, p10, p11, p12, p20, p21, p22 = row[:12]
        s = p00 + rr
        k0, k1, k2 = p00 / s, p10 / s, p20 / s
        e = zz - x0
        # B = A P with A = I - K H: b_ij = p_ij - k_i p_0j.
        b00, b01, b02 = p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02
        b10, b11, b12 = p10 - k1 * p00, p11 - k1 * p01, p12 - k1 * p02
        b20, b21, b22 = p20 - k2 * p00, p21 - k2 * p01, p22 - k2 * p02
        # C = B A^T + K R K^T: c_ij = b_ij - b_i0 k_j + (k_i r) k_j; then (C + C^T) / 2.
        q0, q1, q2 = k0 * rr, k1 * rr, k2 * rr
        c00 = b00 - b00 * k0 + q0 * k0
        c11 = b11 - b10 * k1 + q1 * k1
        c22 = b22 - b20 * k2 + q2 * k2
        c01 = (b01 - b00 * k1 + q0 * k1 + (b10 - b10 * k0 + q1 * k0)) * 0.5
        c02 = (b02 - b00 * k2 + q0 * k2 + (b20 - b20 * k0 + q2 * k0)) * 0.5
        c12 = (b12 - b10 * k2 + q1 * k2 + (b21 - b20 * k1 + q2 * k1)) * 0.5
        out.append(
            [x0 + k0 * e, x1 + k1 * e, x2 + k2 * e,
             c00, c01, c02, c01, c11, c12, c02, c12, c22, e, s, 1.0]
        )  # fmt: skip
    return out


def _joseph_rows_2(
    rows: list[list[float]], zs: list[list[float]], rs: list[float]
) -> list[list[float]]:
    """Scalar Joseph update of ``n = 2`` filters (see :func:`_update_position_small`)."""
    out = []
    for row, (zz,), rr in zip(rows, zs, rs, strict=True):
        x0, x1, p00, p01, p10, p11 = row[:6]
        s = p00 + rr
        k0, k1 = p00 / s, p10 / s
        e = zz - x0
        b00, b01 = p00 - k0 * p00, p01 - k0 * p01
        b10, b11 = p10 - k1 * p00, p11 - k1 * p01
        q0, q1 = k0 * rr, k1 * rr
        c00 = b00 - b00 * k0 + q0 * k0
        c11 = b11 - b10 * k1 + q1 * k1
        c01 = (b01 - b00 * k1 + q0 * k1 + (b10 - b10 * k0 + q1 * k0)) * 0.5
        out.append([x0 + k0 * e, x1 + k1 * e, c00, c01, c01, c11, e, s, 1.0])
    return out


_SMALL_KERNELS = {2: _joseph_rows_2, 3: _joseph_rows_3}


def _update_position_small(
    x: np.ndarray,
    p: np.ndarray,
    z: np.ndarray,
    r: np.ndarray,
    packed: np.ndarray | None,
) -> UpdateResult | None:
    """Position update of a few filters in plain float arithmetic (numpy call overhead,
    ~1 us an operation, dominates a handful of 3x3 blocks); ``None`` if ``z`` or ``R`` do not
    have the plain shapes ``(..., 1)`` and ``(1, 1)`` or ``(..., 1, 1)``.

    Still the Joseph form, not ``(I - K H) P``: ``A = I - K H`` differs from ``I`` only in
    its first column (``-K``, ``1 - k_0`` on the diagonal), so ``(A P)_ij = p_ij - k_i p_0j``
    and ``(B A^T)_ij = b_ij - b_i0 k_j`` are exactly the matrix products with the products
    by the known zeros and ones of ``A`` left out; ``K R K^T`` is added to that congruence
    and the sum symmetrised, as in :func:`_update_general` (agreement to rounding is pinned
    in tests/tracking). The outputs are views of one packed array (see
    ``GaussianState._packed``), which :func:`predict` maps in one product.
    """
    n = x.shape[-1]
    batch = x.shape[:-1]
    if z.shape[:-1] != batch or z.shape[-1] != 1:
        return None
    n_rows = x.size // n
    if r.size == 1:
        rs = [r.item()] * n_rows
    elif r.shape[:-2] == batch and r.shape[-2:] == (1, 1):
        rs = r.reshape(-1).tolist()
    else:
        return None
    flat = len(batch) == 1
    if packed is not None:
        rows = (packed if flat else packed.reshape(n_rows, packed.shape[-1])).tolist()
    else:
        xs = (x if flat else x.reshape(n_rows, n)).tolist()
        rows = [a + b for a, b in zip(xs, p.reshape(n_rows, n * n).tolist(), strict=True)]
    buf = np.array(_SMALL_KERNELS[n](rows, (z if flat else z.reshape(n_rows, 1)).tolist(), rs))
    d = n + n * n
    if flat:
        return UpdateResult(
            GaussianState._from_packed(buf, n), buf[:, d : d + 1], buf[:, d + 1 : d + 2, None]
        )
    buf = buf.reshape((*batch, d + 3))
    return UpdateResult(
        GaussianState._from_packed(buf, n), buf[..., d : d + 1], buf[..., d + 1 : d + 2, None]
    )


def _update_position_arrays(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
) -> UpdateResult:
    """:func:`update` for ``H = [[1, 0, ...]]``: ``P H^T = P[:, :1]``, ``H P H^T = P[:1, :1]``.

    ``I - K H`` is the identity with ``K`` subtracted from its first column; the Joseph
    form ``A P A^T + K R K^T`` and the symmetrisation are then formed exactly as in
    :func:`_update_general`, so both agree to rounding (pinned in tests/tracking).
    """
    s = p[..., :1, :1] + r  # S = H P H^T + R, (..., 1, 1)
    k = p[..., :, :1] / s  # K = P H^T / S, (..., n, 1)
    kt = k.mT
    innov = z - x[..., :1]
    x_new = x + kt[..., 0, :] * innov
    n = x.shape[-1]
    c = _POSITION.get(n)
    _, eye, e0 = c if c is not None else _position_constants(n)
    a = eye - k * e0
    p_new = a @ p @ a.mT
    p_new += (k * r) * kt
    out = p_new + p_new.mT
    out *= 0.5
    return UpdateResult(GaussianState.trusted(x_new, out), innov, s)


def _update_general(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray
) -> UpdateResult:
    """:func:`update` for any ``H``: the reference path (matrix products throughout)."""
    ht = h.swapaxes(-1, -2)
    innov = z - (x @ ht if h.ndim == 2 else (h @ x[..., :, None])[..., 0])
    pht = p @ ht
    s = h @ pht + r
    if h.shape[-2] == 1:
        # Scalar measurement: S^-1 is a division and K H, K R K^T are outer products, which
        # numpy broadcasts faster than it runs tiny matmuls.
        k = pht / s
        x_new = x + k[..., 0] * innov
        a = _eye(x.shape[-1]) - k * h
        krk = (k * r) * k.swapaxes(-1, -2)
    else:
        k = pht @ _inv_small(s)
        x_new = x + (k @ innov[..., :, None])[..., 0]
        a = _eye(x.shape[-1]) - k @ h
        krk = k @ r @ k.swapaxes(-1, -2)
    p_new = a @ p @ a.swapaxes(-1, -2) + krk
    p_new = p_new + p_new.swapaxes(-1, -2)
    p_new *= 0.5
    return UpdateResult(GaussianState.trusted(x_new, p_new), innov, s)


def predict_update(
    state: GaussianState,
    model: DiscreteModel,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    *,
    sigma2: Any = None,
    a_bar: Any = None,
) -> tuple[GaussianState, UpdateResult]:
    """One filter cycle, :func:`predict` then :func:`update`, without validation.

    The same arithmetic as ``update(predict(state, model, sigma2=sigma2, a_bar=a_bar), z, H,
    R, validate=False)`` (Eq. (A26)-(A31), Joseph form), in one call for the tracker bank's
    per-sample step: it skips the argument conversion and checks of the two public calls,
    so the arguments must already be float arrays of matching shapes.

    Parameters
    ----------
    state : GaussianState
        ``x(k-1|k-1)``: mean ``(..., n)``, covariance ``(..., n, n)``.
    model : DiscreteModel
        Per-axis model, ``model.n == n``.
    z : numpy.ndarray, shape ``(..., m)``
        Measurements (m).
    H : numpy.ndarray, shape ``(..., m, n)``
        Measurement matrix (``[[1, 0, ...]]`` takes the fast position path of :func:`update`).
    R : numpy.ndarray, shape ``(..., m, m)``
        Measurement-noise covariance (m^2).
    sigma2, a_bar : array_like, optional
        As in :func:`predict`.

    Returns
    -------
    prior : GaussianState
        ``x(k|k-1)``, ``P(k|k-1)``.
    result : UpdateResult
        Posterior, innovation and innovation covariance, as from :func:`update`.
    """
    packed = state._packed
    prior = None
    if packed is not None and sigma2 is None and a_bar is None:
        prior = _predict_packed(packed, model)
    if prior is None:
        qq = model.q if sigma2 is None else model.noise(sigma2)
        drift = None if model.u is None and a_bar is None else _drift(model, state.mean, a_bar)
        m, p = predict_arrays(state.mean, state.cov, model.phi, qq, drift)
        prior = GaussianState.trusted(m, p)
    m, p = prior.mean, prior.cov
    if H.ndim == 2 and H.shape[0] == 1 and H.tolist()[0] == _unit_row(m.shape[-1]):
        return prior, _update_position(m, p, z, R, prior._packed)
    return prior, _update_general(m, p, z, H, R)


def nis(innovation: np.ndarray, innovation_cov: np.ndarray) -> np.ndarray:
    """Normalised innovation squared ``r^T S^-1 r``.

    Parameters
    ----------
    innovation : numpy.ndarray, shape ``(..., m)``
    innovation_cov : numpy.ndarray, shape ``(..., m, m)``

    Returns
    -------
    numpy.ndarray, shape ``(...)``; chi-square with ``m`` degrees of freedom for a consistent filter.
    """
    sol = np.matmul(_inv_small(innovation_cov), innovation[..., None])[..., 0]
    return np.einsum("...i,...i->...", innovation, sol)


def nees(state: GaussianState, truth: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared ``(x - x_true)^T P^-1 (x - x_true)``.

    Parameters
    ----------
    state : GaussianState
        Estimates, mean ``(..., n)``, covariance ``(..., n, n)`` (positive definite).
    truth : numpy.ndarray, shape ``(..., n)``
        True states.

    Returns
    -------
    numpy.ndarray, shape ``(...)``; chi-square with ``n`` degrees of freedom for a consistent filter.
    """
    e = state.mean - np.asarray(truth, dtype=float)
    sol = np.linalg.solve(state.cov, e[..., None])[..., 0]
    return np.einsum("...i,...i->...", e, sol)


def log_likelihood(innovation: np.ndarray, innovation_cov: np.ndarray) -> np.ndarray:
    """Gaussian log-likelihood of the innovation, ``log N(r; 0, S)``, shape ``(...)``."""
    m = innovation.shape[-1]
    _sign, logdet = np.linalg.slogdet(innovation_cov)
    return -0.5 * (nis(innovation, innovation_cov) + logdet + m * np.log(2.0 * np.pi))


def predict_n(
    state: GaussianState,
    phi: np.ndarray,
    q: np.ndarray,
    n_steps: int,
    drift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """N-step prediction, Eq. (16): means and covariances at steps ``0..N`` in one call.

    ``x_{j+1} = Phi x_j + drift``, ``P_{j+1} = Phi P_j Phi^T + Q`` from ``x_0, P_0 = state``,
    with ``Phi``, ``Q`` and ``drift`` held fixed over the horizon (for the current-statistical
    model ``drift = U a_bar`` with ``a_bar`` frozen at the current estimate, so the mean
    follows the constant-acceleration extrapolation).

    Parameters
    ----------
    state : GaussianState
        Current estimates, mean ``(..., n)``, covariance ``(..., n, n)`` (e.g. ``(M, 2, 3)``
        for ``M`` obstacles with two axes).
    phi : numpy.ndarray, shape ``(..., n, n)``
    q : numpy.ndarray, shape ``(..., n, n)``
    n_steps : int
        Horizon ``N >= 0``.
    drift : numpy.ndarray, shape ``(..., n)``, optional

    Returns
    -------
    means : numpy.ndarray, shape ``batch + (N + 1, n)``
        Index 0 is the current estimate.
    covs : numpy.ndarray, shape ``batch + (N + 1, n, n)``
    """
    if not isinstance(n_steps, int | np.integer) or n_steps < 0:
        raise ValueError(f"n_steps must be an int >= 0, got {n_steps!r}")
    mean, cov = state.mean, state.cov
    n = mean.shape[-1]
    batch = mean.shape[:-1]
    if cov.shape[:-2] == batch and phi.shape[:-2] in ((), batch) and q.shape[:-2] in ((), batch):
        # Nothing broadcasts (a tracker bank's call): the arrays themselves, which have the
        # memory layout broadcast_to's views would have, so every product is the same.
        m, p = mean, cov
    else:
        batch = np.broadcast_shapes(batch, phi.shape[:-2], q.shape[:-2])
        m = np.broadcast_to(mean, (*batch, n))
        p = np.broadcast_to(cov, (*batch, n, n))
    means = np.empty((*batch, n_steps + 1, n))
    covs = np.empty((*batch, n_steps + 1, n, n))
    # Step j of every batch entry is a plain index on the axis before the state axes.
    means_j = means.reshape(-1, n_steps + 1, n).swapaxes(0, 1)
    covs_j = covs.reshape(-1, n_steps + 1, n, n).swapaxes(0, 1)
    flat = (-1, n)
    means_j[0] = m.reshape(flat)
    covs_j[0] = p.reshape(-1, n, n)
    for j in range(1, n_steps + 1):
        m, p = predict_arrays(m, p, phi, q, drift)
        means_j[j] = m.reshape(flat)
        covs_j[j] = p.reshape(-1, n, n)
    covs = 0.5 * (covs + covs.swapaxes(-1, -2))
    return means, covs


def to_joint(state: GaussianState) -> GaussianState:
    """Per-axis layout ``(..., 2, n)`` -> joint ``(..., 2n)`` ``[x, vx, ax, y, vy, ay]``."""
    if state.mean.ndim < 2 or state.mean.shape[-2] != 2:
        raise ValueError(f"state must have per-axis mean shape (..., 2, n), got {state.mean.shape}")
    n = state.mean.shape[-1]
    mean = state.mean.reshape((*state.mean.shape[:-2], 2 * n))
    cov = np.zeros((*state.mean.shape[:-2], 2 * n, 2 * n))
    cov[..., :n, :n] = state.cov[..., 0, :, :]
    cov[..., n:, n:] = state.cov[..., 1, :, :]
    return GaussianState.trusted(mean, cov)


def from_joint(state: GaussianState) -> GaussianState:
    """Joint ``(..., 2n)`` -> per-axis ``(..., 2, n)``, dropping the cross-axis covariance.

    Exact when the joint covariance is block-diagonal (a Kalman filter on uncoupled axes);
    an approximation otherwise (e.g. after IMM mixing).
    """
    d = state.mean.shape[-1]
    if d % 2:
        raise ValueError(f"state must have an even dimension 2n, got {d}")
    n = d // 2
    mean = state.mean.reshape((*state.mean.shape[:-1], 2, n))
    cov = np.stack([state.cov[..., :n, :n], state.cov[..., n:, n:]], axis=-3)
    return GaussianState.trusted(mean, cov)
