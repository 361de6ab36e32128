"""Fuzzy variance coefficient lambda of Eq. (15): a vectorised Mamdani engine for Table 2.

Inputs (Section 3.2.1): the current predicted acceleration and the Kalman innovation, both
normalised to [0, 1] (:func:`normalise_inputs`):

- ``a_n = clip(|a(k|k-1)| / acceleration_scale, 0, 1)`` (the paper normalises the
  acceleration to [0, 1] without saying by what; ``acceleration_scale`` is that constant);
- ``r_n = clip(|r(k)| / sqrt(S(k)) / innovation_scale, 0, 1)``: the innovation in units of
  its predicted standard deviation, so that one rule base serves any sensor noise, with
  ``innovation_scale = 3`` mapping a 3-sigma innovation to 1.

Each input has five terms {VS, S, M, B, VB} with trapezoidal memberships ``(a, b, c, d)``
(a triangle when ``b == c``; a shoulder when ``a == b`` or ``c == d``). Rule ``(i, j)`` fires
with strength ``min(mu_i(a_n), mu_j(r_n))`` (Mamdani AND) and its consequent term's
activation is the largest strength among the rules that conclude it (max accumulation).

Defuzzification (the paper: "the weighted average method"):

- ``"weighted-average"`` (default): ``lambda = sum_c W_c l_c / sum_c W_c``, ``W_c`` the
  activation of output term ``c`` and ``l_c`` its level (the peak of its triangle);
- ``"centroid"``: the exact centre of gravity of ``max_c min(W_c, tri_c(lambda))``. The
  aggregate is piecewise linear with kinks only at triangle vertices and at intersections of
  the lines that make up the clipped triangles, so evaluating it at all those candidate
  points and integrating segment by segment is exact (no universe discretisation).

Figure 5 (the membership functions) is missing from the paper's text, so every membership
and output level is a parameter of :class:`FuzzyConfig` (tuned later by Optuna).
"""

from __future__ import annotations

import ctypes
import functools
import itertools
from functools import cached_property
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = ["TABLE_2", "TERMS", "FuzzyConfig", "FuzzyLambda", "normalise_inputs"]

TERMS = ("VS", "S", "M", "B", "VB")

# Table 2 (rows: acceleration term, columns: innovation term), as parsed in paper-notes.md.
TABLE_2: tuple[tuple[str, ...], ...] = (
    ("S", "M", "B", "VB", "VB"),
    ("S", "M", "B", "B", "M"),
    ("VS", "S", "M", "M", "M"),
    ("VS", "S", "M", "S", "S"),
    ("VS", "S", "M", "S", "S"),
)

Trapezoid = tuple[float, float, float, float]
_UNIFORM: tuple[Trapezoid, ...] = (
    (0.0, 0.0, 0.0, 0.25),
    (0.0, 0.25, 0.25, 0.5),
    (0.25, 0.5, 0.5, 0.75),
    (0.5, 0.75, 0.75, 1.0),
    (0.75, 1.0, 1.0, 1.0),
)


class FuzzyConfig(BaseModel):
    """Parameters of the fuzzy lambda engine (all tunable).

    Attributes
    ----------
    acceleration_terms, innovation_terms : five trapezoids ``(a, b, c, d)``, ``a <= b <= c <= d``
        Memberships of VS, S, M, B, VB on the normalised input in [0, 1]. Default: the
        uniform triangular partition with peaks at 0, 0.25, 0.5, 0.75, 1 (shoulders at the ends).
    output_levels : five floats, non-decreasing
        ``lambda`` at the peak of VS..VB (s^2, see :mod:`toolkit.tracking.adaptive`). Default
        ``(0.04, 0.07, 0.10, 0.13, 0.16)`` around a neutral 0.1: a sweep of constant lambda on
        slow maneuvering tracks (T = 0.5 s, 0.1 m noise) put the best 5-step prediction near
        0.1, and lambda = 1 floods Eq. (15) with differentiated noise (docs/tracking.md).
    output_half_widths : five floats > 0
        Half-widths of the symmetric output triangles ``(l - w, l, l + w)`` (centroid only);
        default 0.03, the level spacing (a partition of unity between the peaks).
    rules : 5 x 5 term names
        Consequent for (acceleration term, innovation term); default :data:`TABLE_2`.
    defuzzification : ``"weighted-average"`` or ``"centroid"``
    acceleration_scale : float
        m/s^2 that maps to a normalised acceleration of 1, > 0.
    innovation_scale : float
        Innovation, in predicted standard deviations, that maps to 1, > 0.
    fallback : float
        ``lambda`` returned when no rule fires (only possible with memberships that leave gaps).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    acceleration_terms: tuple[Trapezoid, Trapezoid, Trapezoid, Trapezoid, Trapezoid] = _UNIFORM  # type: ignore[assignment]
    innovation_terms: tuple[Trapezoid, Trapezoid, Trapezoid, Trapezoid, Trapezoid] = _UNIFORM  # type: ignore[assignment]
    output_levels: tuple[float, float, float, float, float] = (0.04, 0.07, 0.10, 0.13, 0.16)
    output_half_widths: tuple[float, float, float, float, float] = (0.03, 0.03, 0.03, 0.03, 0.03)
    rules: tuple[tuple[str, ...], ...] = TABLE_2
    defuzzification: Literal["weighted-average", "centroid"] = "weighted-average"
    acceleration_scale: float = Field(default=1.0, gt=0.0, le=1e6)
    innovation_scale: float = Field(default=3.0, gt=0.0, le=1e6)
    fallback: float = 0.1

    @field_validator("acceleration_terms", "innovation_terms")
    @classmethod
    def _ordered(cls, terms: tuple[Trapezoid, ...]) -> tuple[Trapezoid, ...]:
        for name, t in zip(TERMS, terms, strict=True):
            if not t[0] <= t[1] <= t[2] <= t[3]:
                raise ValueError(f"term {name} must satisfy a <= b <= c <= d, got {t}")
        return terms

    @field_validator("output_levels")
    @classmethod
    def _increasing(cls, levels: tuple[float, ...]) -> tuple[float, ...]:
        if any(b < a for a, b in itertools.pairwise(levels)):
            raise ValueError(f"output_levels must be non-decreasing (VS..VB), got {levels}")
        return levels

    @field_validator("output_half_widths")
    @classmethod
    def _positive(cls, widths: tuple[float, ...]) -> tuple[float, ...]:
        if any(w <= 0 for w in widths):
            raise ValueError(f"output_half_widths must be > 0, got {widths}")
        return widths

    @model_validator(mode="after")
    def _rules_shape(self) -> FuzzyConfig:
        if len(self.rules) != 5 or any(len(row) != 5 for row in self.rules):
            raise ValueError(f"rules must be 5 x 5, got {self.rules}")
        bad = {c for row in self.rules for c in row} - set(TERMS)
        if bad:
            raise ValueError(f"rules may only use {TERMS}, got {sorted(bad)}")
        return self


def normalise_inputs(
    acceleration: Any, innovation: Any, innovation_var: Any, config: FuzzyConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised engine inputs ``(a_n, r_n)`` in [0, 1] (see the module docstring).

    Parameters
    ----------
    acceleration : array_like
        Predicted acceleration ``a(k|k-1)`` (m/s^2), any shape.
    innovation : array_like
        Innovation ``r(k)`` (m), same shape.
    innovation_var : array_like
        Its predicted variance ``S(k)`` (m^2), same shape, > 0.
    config : FuzzyConfig
    """
    a = np.abs(np.asarray(acceleration, dtype=float)) * (1.0 / config.acceleration_scale)
    r = np.abs(np.asarray(innovation, dtype=float)) / (
        np.sqrt(np.asarray(innovation_var, dtype=float)) * config.innovation_scale
    )
    return np.minimum(a, 1.0), np.minimum(r, 1.0)


# Slope standing in for a vertical (shoulder) edge: membership goes from 0 to 1 within 1e-12
# of the vertex, which keeps the evaluation branch-free (two fused affine maps and a clip).
_VERTICAL_SLOPE = 1e12


_CENTROID_SIGNATURES = (
    ("auvoa_fuzzy_centroid", (ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                              ctypes.c_void_p)),
)  # fmt: skip


@functools.cache
def _centroid_text() -> str:
    from importlib import resources

    return resources.files("toolkit.tracking").joinpath("_fuzzy_kernel.c").read_text()


def _edge_coefficients(terms: tuple[Trapezoid, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Slopes and offsets ``(3, 5)`` of the rising edge, falling edge and plateau (``y = 1``)
    of five trapezoids: ``membership = max(0, min_e(s_e x + t_e))``."""
    t = np.asarray(terms, dtype=float)
    a, b, c, d = t.T
    rv, fv = b == a, d == c
    s_rise = np.where(rv, _VERTICAL_SLOPE, 1.0 / np.where(rv, 1.0, b - a))
    s_fall = np.where(fv, _VERTICAL_SLOPE, 1.0 / np.where(fv, 1.0, d - c))
    # A vertical edge is 1 at its vertex: rise = 1 + big (x - a), fall = 1 + big (d - x).
    t_rise = np.where(rv, 1.0, 0.0) - a * s_rise
    t_fall = np.where(fv, 1.0, 0.0) + d * s_fall
    return np.stack([s_rise, -s_fall, np.zeros(5)]), np.stack([t_rise, t_fall, np.ones(5)])


class FuzzyLambda:
    """Mamdani engine for Table 2, vectorised over any batch shape.

    Parameters
    ----------
    config : FuzzyConfig
    compiled : bool, optional
        With the centroid defuzzification, compute ``lambda`` in the compiled kernel
        (``toolkit/tracking/_fuzzy_kernel.c``: the same arithmetic, one call for any batch;
        equal to the numpy path to rounding). Default (None): when it is available (not with
        ``AUVOA_COMPILE=0`` or without a C compiler); False: always numpy; True: raise
        ``toolkit.native.CompileUnavailable`` if it is not. The weighted average (the
        paper's) always runs in numpy. :meth:`activations` is numpy in every case.

    Examples
    --------
    >>> engine = FuzzyLambda(FuzzyConfig())
    >>> round(float(engine(0.0, 0.0)), 12)  # VS acceleration, VS innovation -> S
    0.07
    """

    def __init__(self, config: FuzzyConfig | None = None, *, compiled: bool | None = None) -> None:
        self.config = config if config is not None else FuzzyConfig()
        self._compiled = compiled
        cfg = self.config
        sa, ta = _edge_coefficients(cfg.acceleration_terms)
        sr, tr = _edge_coefficients(cfg.innovation_terms)
        self._slope = np.stack([sa, sr])  # (input, edge, term)
        self._offset = np.stack([ta, tr])
        index = {name: i for i, name in enumerate(TERMS)}
        consequent = np.array([[index[c] for c in row] for row in cfg.rules]).reshape(25)
        self._consequent = consequent  # output term of each rule, row-major (i * 5 + j)
        # mask[r, c] = 1 if rule r concludes output term c.
        self._mask = (consequent[:, None] == np.arange(5)[None, :]).astype(float)
        # Rules sorted by consequent and the start of each term's run, for maximum.reduceat.
        order = np.argsort(consequent, kind="stable")
        counts = np.bincount(consequent, minlength=5)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._groups = (order, starts) if np.all(counts > 0) else None
        self._levels = np.asarray(cfg.output_levels, dtype=float)
        self._ones = np.ones(5)
        self._centroid = cfg.defuzzification == "centroid"

    def __getstate__(self) -> dict[str, Any]:  # the loaded kernel stays in its process
        state = dict(self.__dict__)
        state.pop("_centroid_kernel", None)
        return state

    def activations(self, a_n: Any, r_n: Any) -> np.ndarray:
        """Output-term activations ``W_c``, shape ``broadcast(a_n, r_n).shape + (5,)``.

        Parameters
        ----------
        a_n, r_n : array_like
            Normalised acceleration and innovation in [0, 1] (values outside are clipped).
        """
        # ufunc.reduce and elementwise ops throughout: np.max/np.min/np.clip/np.stack add
        # microseconds of dispatch each, which dominates at the batch sizes of a tracker step.
        if isinstance(a_n, float | int) and isinstance(r_n, float | int):  # np.float64 too
            return self._activations_one(a_n, r_n)
        a = np.asarray(a_n, dtype=float)
        r = np.asarray(r_n, dtype=float)
        if a.ndim == 0 and r.ndim == 0:
            return self._activations_one(float(a), float(r))
        else:
            if a.shape != r.shape:
                a, r = np.broadcast_arrays(a, r)
            x = np.minimum(np.maximum(np.stack((a, r), axis=-1), 0.0), 1.0)
        lines = x[..., :, None, None] * self._slope + self._offset  # (..., input, line, term)
        mu = np.maximum(np.minimum.reduce(lines, axis=-2), 0.0)  # (..., input, term)
        w = np.minimum(mu[..., 0, :, None], mu[..., 1, None, :]).reshape((*mu.shape[:-2], 25))
        if self._groups is not None:  # every output term concludes some rule: segmented max
            return np.maximum.reduceat(w[..., self._groups[0]], self._groups[1], axis=-1)
        return np.maximum.reduce(w[..., :, None] * self._mask, axis=-2)

    def _activations_one(self, a: float, r: float) -> np.ndarray:
        """:meth:`activations` of one input pair: the same arithmetic, in fewer NumPy calls."""
        x = np.array([min(max(float(a), 0.0), 1.0), min(max(float(r), 0.0), 1.0)])
        lines = x[:, None, None] * self._slope  # (input, line, term)
        lines += self._offset
        mu = np.minimum.reduce(lines, axis=1)
        np.maximum(mu, 0.0, out=mu)
        w = np.minimum(mu[0][:, None], mu[1]).ravel()
        if self._groups is not None:
            return np.maximum.reduceat(w[self._groups[0]], self._groups[1])
        return np.maximum.reduce(w[:, None] * self._mask, axis=0)

    def __call__(self, a_n: Any, r_n: Any) -> np.ndarray:
        """``lambda`` for normalised inputs, shape ``broadcast(a_n, r_n).shape``."""
        if self._centroid and (kernel := self._centroid_kernel) is not None:
            return self._centroid_compiled(kernel, a_n, r_n)
        act = self.activations(a_n, r_n)
        if self._centroid:
            return self._centroid_of(act)
        total = act @ self._ones
        num = act @ self._levels
        if act.ndim == 1:  # one input: plain float arithmetic beats np.where's dispatch
            return np.asarray(num / total if total > 0 else self.config.fallback)
        ok = total > 0
        return np.where(ok, num / np.where(ok, total, 1.0), self.config.fallback)

    @cached_property
    def _centroid_constants(self) -> dict[str, Any]:
        lv = self._levels
        w = np.asarray(self.config.output_half_widths, dtype=float)
        lo, hi = float(np.min(lv - w)), float(np.max(lv + w))
        # The 10 sloped edges y = s x + t of the output triangles. With the flat cuts
        # y = W_c, their pairwise intersections and the triangle vertices are every kink the
        # aggregate can have; the edge-edge ones and the vertices do not depend on the input.
        s = np.concatenate([1.0 / w, -1.0 / w])
        t = np.concatenate([-(lv - w) / w, (lv + w) / w])
        i, j = np.triu_indices(s.size, 1)
        ds = s[i] - s[j]
        keep = ds != 0
        x_ss = (t[j][keep] - t[i][keep]) / ds[keep]
        cand = np.concatenate([x_ss, lv - w, lv, lv + w])
        fixed = np.unique(cand[(cand >= lo) & (cand <= hi)])
        return {
            "lo": lo,
            "hi": hi,
            "inv_s": 1.0 / s,
            "t_over_s": t / s,
            "fixed": fixed,
            "s_edges": np.stack([1.0 / w, -1.0 / w])[:, :, None],  # (edge, term, 1)
            "t_edges": np.stack([-(lv - w) / w, (lv + w) / w])[:, :, None],
        }

    @cached_property
    def _centroid_kernel(self) -> tuple[Any, np.ndarray, int] | None:
        """``(function, constants, their address)`` of the compiled centroid, or None."""
        if self._compiled is False:
            return None
        from toolkit.native import CompileUnavailable
        from toolkit.native._build import functions, pointer

        try:
            fn = functions("fuzzy centroid", _centroid_text(), _CENTROID_SIGNATURES)[0]
        except CompileUnavailable as exc:
            if self._compiled:
                msg = f"FuzzyLambda(compiled=True): the fuzzy centroid kernel is unavailable: {exc}"
                if "fuzzy centroid" in str(exc):
                    msg = f"FuzzyLambda(compiled=True): {exc}"
                raise CompileUnavailable(msg) from None
            return None
        k = self._centroid_constants
        cst = np.concatenate([
            self._slope.ravel(), self._offset.ravel(), self._consequent.astype(float),
            [self.config.fallback, k["fixed"].size], k["inv_s"], k["t_over_s"],
            k["s_edges"].ravel(), k["t_edges"].ravel(), k["fixed"],
        ])  # fmt: skip
        return fn, cst, pointer(cst)

    def _centroid_compiled(
        self, kernel: tuple[Any, np.ndarray, int], a_n: Any, r_n: Any
    ) -> np.ndarray:
        from toolkit.native._build import pointer

        fn, _, cst_p = kernel  # the tuple keeps the constants alive
        if isinstance(a_n, float | int) and isinstance(r_n, float | int):  # np.float64 too
            buf = np.array((a_n, r_n, 0.0))
            p = pointer(buf)
            fn(1, cst_p, p, p + 8, p + 16)
            return buf[2:].reshape(())
        a, r = np.broadcast_arrays(np.asarray(a_n, dtype=float), np.asarray(r_n, dtype=float))
        a, r = np.ascontiguousarray(a), np.ascontiguousarray(r)
        out = np.empty(a.shape)
        if out.size:
            fn(out.size, cst_p, pointer(a), pointer(r), pointer(out))
        return out

    @cached_property
    def _centroid_one_constants(self) -> tuple[np.ndarray, ...]:
        k = self._centroid_constants
        return k["inv_s"], k["t_over_s"], k["fixed"], k["s_edges"], k["t_edges"]

    def _centroid_one(self, act: np.ndarray) -> np.ndarray:
        """:meth:`_centroid_of` for one input (``act`` of shape ``(5,)``): the same arithmetic
        on the same points in the same order, so bit for bit the same value, in fewer and
        cheaper NumPy calls (no broadcast of the fixed knots, in-place sort and updates)."""
        inv_s, t_over_s, fixed, s_edges, t_edges = self._centroid_one_constants
        x_sf = act[:, None] * inv_s
        x_sf -= t_over_s
        pts = np.concatenate((fixed, x_sf.ravel()))
        pts.sort()
        lines = pts * s_edges  # (edge, term, point)
        lines += t_edges
        tri = np.minimum(lines[0], lines[1])
        np.minimum(tri, act[:, None], out=tri)
        f = np.maximum.reduce(tri, axis=0)
        np.maximum(f, 0.0, out=f)
        p_hi, p_lo = pts[1:], pts[:-1]
        dx = p_hi - p_lo
        ysum = f[1:] + f[:-1]
        xy = pts * f
        mom = (p_hi + p_lo) * ysum
        mom += xy[1:] + xy[:-1]
        area2, moment6 = dx @ ysum, dx @ mom
        return np.asarray(moment6 / (3.0 * area2) if area2 > 0 else self.config.fallback)

    def _centroid_of(self, act: np.ndarray) -> np.ndarray:
        if act.ndim == 1:
            return self._centroid_one(act)
        k = self._centroid_constants
        batch = act.shape[:-1]
        # Cut c meets sloped edge e at x = (W_c - t_e) / s_e, (..., 5 * 10). Points outside the
        # support need no clipping: f is 0 there and the support's ends are fixed knots.
        x_sf = (act[..., :, None] * k["inv_s"] - k["t_over_s"]).reshape((*batch, 50))
        pts = np.sort(
            np.concatenate([np.broadcast_to(k["fixed"], (*batch, k["fixed"].size)), x_sf], axis=-1),
            axis=-1,
        )
        # Memberships laid out (..., edge, term, point) so that reductions run over rows.
        tri = np.minimum.reduce(pts[..., None, None, :] * k["s_edges"] + k["t_edges"], axis=-3)
        f = np.maximum(np.maximum.reduce(np.minimum(tri, act[..., :, None]), axis=-2), 0.0)
        # Exact integrals of the piecewise-linear f: on [x1, x2] the area is dx (y1 + y2) / 2
        # and the first moment dx ((x1 + x2)(y1 + y2) + x1 y1 + x2 y2) / 6.
        dx = pts[..., 1:] - pts[..., :-1]
        ysum = f[..., 1:] + f[..., :-1]
        xy = pts * f
        mom = (pts[..., 1:] + pts[..., :-1]) * ysum + (xy[..., 1:] + xy[..., :-1])
        if batch:
            area2 = np.add.reduce(dx * ysum, axis=-1)
            moment6 = np.add.reduce(dx * mom, axis=-1)
        else:  # one input: dot products and float arithmetic
            area2, moment6 = dx @ ysum, dx @ mom
            return np.asarray(moment6 / (3.0 * area2) if area2 > 0 else self.config.fallback)
        ok = area2 > 0
        return np.where(ok, moment6 / (3.0 * np.where(ok, area2, 1.0)), self.config.fallback)
