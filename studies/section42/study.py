"""Section 4.2 study: prediction error of every tracker on the four motion states (Tables 5-8).

Every model (:data:`MODELS`) tracks every motion state (``motion-1`` .. ``motion-4``, the
paper's Tables 5-8) under ``seeds`` independent measurement-noise draws, with ONE tracker
parameter set for the whole study, :data:`SECTION42_TRACKER`, derived by one stated rule
(:func:`envelope_tracker`) from the motion class's maneuver envelope (:class:`Envelope`),
except the I-Gauss fuzzy lambda (:data:`SECTION42_FUZZY`), chosen once on held-out motions of
that class (:mod:`studies.section42.tune_fuzzy`); never tuned per motion state or on Tables 5-8.
The page (figures, tables, verdicts) is built in
:mod:`studies.section42.page`.

Error definitions (the same as :func:`studies.track.track_motion`; a test checks the two
agree exactly):

- times ``t_k = k dt``, ``k = 0 .. K-1``, ``K = floor(duration / dt) + 1``; measurements
  ``z_k = p(t_k) + v_k``, ``v_k ~ N(0, noise_std^2 I)`` from ``numpy.random.default_rng(seed)``
  (one ``(K, 2)`` draw per seed);
- the ``h``-step prediction error at time ``t_k`` is ``e_k = p_hat(k | k-h) - p(t_k)``, the
  tracker's prediction made after processing ``z_0 .. z_{k-h}``;
- warm-up: the pairs whose prediction is made before ``warmup_s`` are left out
  (``t_{k-h} < warmup_s``); ``warmup_s = 0`` keeps every pair (``track_motion``'s scores);
- per seed and axis, ``RMSE = sqrt(mean_k e_k^2)`` and ``ME = mean_k e_k``; tables give the
  mean over seeds with its Student-t 95 % interval.

All seeds of one (motion, model) cell run as the objects of one batched tracker bank: the
bank's objects are independent, so this equals one run per seed, at a fraction of the cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from toolkit.motion import Circular, ConstantAcceleration, Piecewise
from toolkit.tracking import TrackerConfig, make_tracker

__all__ = [
    "MODELS",
    "MOTIONS",
    "SECTION42_FUZZY",
    "SECTION42_TRACKER",
    "Envelope",
    "ErrorSeries",
    "MotionSetup",
    "envelope_tracker",
    "motion_setup",
    "prediction_errors",
    "run_study",
    "scores",
]

MODELS = ("cv", "ca", "singer", "agauss", "igauss", "imm-igauss")
MOTIONS = ("motion-1", "motion-2", "motion-3", "motion-4")
LABELS = {
    "cv": "CV",
    "ca": "CA",
    "singer": "Singer",
    "agauss": "adaptive Gauss",
    "igauss": "I-Gauss (single)",
    "imm-igauss": "I-Gauss + IMM",
}
COLOURS = {
    "cv": "tab:gray",
    "ca": "tab:blue",
    "singer": "tab:purple",
    "agauss": "tab:orange",
    "igauss": "tab:green",
    "imm-igauss": "tab:red",
}
#: The paper's proposal (Eq. 15 with fuzzy lambda, IMM over alpha) and its single-model ablation.
PROPOSED = ("imm-igauss", "igauss")
#: The models the paper says I-Gauss beats.
COMPARED = ("cv", "ca", "agauss")
RMSE_BAND = (0.0, 1.0)
ME_BAND = (-0.1, 0.1)
HORIZON = 1
HORIZON_N = 5
WARMUP_S = 10.0
CONTINUITY: Literal["restart", "continuous"] = "continuous"


@dataclass(frozen=True, kw_only=True)
class Envelope:
    """Maneuver envelope of the study's motion class, read off Tables 5-8.

    Attributes
    ----------
    a_max : float
        Largest acceleration component (m/s^2): 10 m/s^2, Table 6 (y, 0-200 s).
    tau_m : float
        Maneuver time constant (s): 10 s, the shortest constant-acceleration segment of
        Table 7 (140-150 s) and ``1/omega`` of Table 8's circle (omega = 0.1 rad/s).
    v0_max : float
        Largest initial speed component (m/s): 10 m/s, Table 7 (vy at 0 s).
    dt : float
        Sample time (s) of the ``motion-*`` scenarios.
    """

    a_max: float = 10.0
    tau_m: float = 10.0
    v0_max: float = 10.0
    dt: float = 0.5

    def __post_init__(self) -> None:
        for name in ("a_max", "tau_m", "v0_max", "dt"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


#: The IMM's three manoeuvre frequencies relative to the envelope's ``1 / tau_m``: the
#: ``TrackerConfig.imm_alphas`` defaults' own ratios (0.05 : 0.5 : 2.0 = 0.1 : 1 : 4) about
#: the single-model rule's ``alpha = 1 / tau_m``.
IMM_ALPHA_RATIOS = (0.1, 1.0, 4.0)


def envelope_tracker(env: Envelope) -> dict[str, Any]:
    """``TrackerConfig`` fields from the maneuver envelope: the same rule for every model.

    With ``j = a_max / tau_m`` (the jerk of a full-envelope maneuver) and ``T = dt``:

    - CV (white acceleration, Eq. A2): PSD ``a_max^2 T``, so the velocity may change by
      ``~a_max T`` per sample (Bar-Shalom, Li & Kirubarajan 2001, Sec. 6.2);
    - CA (white jerk, Eq. A12): PSD ``j^2 T``, the acceleration may change by ``~j T`` per
      sample (same rule, one derivative up);
    - Singer, adaptive Gauss, I-Gauss: ``alpha = 1 / tau_m``; the IMM's three I-Gauss modes
      bracket it, ``(0.1, 1, 4) / tau_m`` (:data:`IMM_ALPHA_RATIOS`); Singer's
      ``sigma_a^2 = a_max^2 / 3`` (Singer 1970, uniform maneuver density, no
      probability mass at +-a_max or 0), also the adaptive models' start value
      ``sigma2_init``;
    - adaptive variance floor (Eq. 14/15): ``(j T)^2``, the variance of a one-sample
      acceleration change at the envelope's jerk;
    - initialisation: velocity std ``v0_max``, acceleration std ``a_max / sqrt(3)``;
    - fuzzy lambda: the predicted acceleration is normalised by ``a_max`` (the paper
      normalises it to [0, 1]).

    Every other field keeps its ``TrackerConfig`` default.
    """
    j = env.a_max / env.tau_m
    s2 = env.a_max**2 / 3.0
    return {
        "cv_sigma2": env.a_max**2 * env.dt,
        "ca_sigma2": j**2 * env.dt,
        "singer_alpha": 1.0 / env.tau_m,
        "singer_sigma2": s2,
        "agauss_alpha": 1.0 / env.tau_m,
        "igauss_alpha": 1.0 / env.tau_m,
        "imm_alphas": tuple(r / env.tau_m for r in IMM_ALPHA_RATIOS),
        "sigma2_init": s2,
        "sigma2_floor": (j * env.dt) ** 2,
        "init_velocity_std": env.v0_max,
        "init_acceleration_std": math.sqrt(s2),
        "fuzzy": {"acceleration_scale": env.a_max},
    }


#: The I-Gauss fuzzy lambda (``FuzzyConfig`` fields) of the study: chosen once, on held-out
#: manoeuvring motions of the envelope's class (never Tables 5-8), by
#: ``python -m studies.section42.tune_fuzzy --trials 80 --seed 0`` (best trial, 3 significant
#: digits; docs/tracking.md). It replaces the envelope rule's ``acceleration_scale = a_max``.
SECTION42_FUZZY: dict[str, Any] = {
    "output_levels": [2.88e-4, 7.36e-4, 1.88e-3, 4.80e-3, 1.23e-2],
    "acceleration_scale": 0.123,
    "innovation_scale": 2.37,
    "acceleration_terms": [
        [0.0, 0.0, 0.0, 0.0393],
        [0.0, 0.0393, 0.0393, 0.198],
        [0.0393, 0.198, 0.198, 0.511],
        [0.198, 0.511, 0.511, 1.0],
        [0.511, 1.0, 1.0, 1.0],
    ],
    "innovation_terms": [
        [0.0, 0.0, 0.0, 0.528],
        [0.0, 0.528, 0.528, 0.726],
        [0.528, 0.726, 0.726, 0.876],
        [0.726, 0.876, 0.876, 1.0],
        [0.876, 1.0, 1.0, 1.0],
    ],
}

#: The one tracker parameter set of the study (``TrackerConfig`` overrides), every motion state:
#: the envelope rule with the held-out-tuned fuzzy lambda.
SECTION42_TRACKER: dict[str, Any] = {**envelope_tracker(Envelope()), "fuzzy": SECTION42_FUZZY}

# field -> (rule, the paper's text); values come from the resolved TrackerConfig.


@dataclass(frozen=True, kw_only=True)
class MotionSetup:
    """One motion state as the study runs it: the motion, sample time, span and noise."""

    id: str
    motion: ConstantAcceleration | Piecewise | Circular
    dt: float
    duration: float
    noise_std: float


def motion_setup(
    motion_id: str,
    *,
    continuity: Literal["restart", "continuous"] = CONTINUITY,
    overrides: dict[str, Any] | None = None,
) -> MotionSetup:
    """The scenario ``motion_id`` (e.g. "motion-3") with Tables 6-7 read as ``continuity``.

    ``dt``, the duration (``t_max``: 300 s, Table 8 62 s) and the noise std come from the
    scenario file; a piecewise motion gets ``continuity`` (see ``toolkit.motion.Piecewise``).
    ``overrides`` are dotted scenario overrides (a reading's data corrections, e.g.
    ``{"target.segments.0.acceleration": [0.5, 1.0]}``).
    """
    from toolkit.scenarios import make

    if continuity not in ("restart", "continuous"):
        raise ValueError(f"continuity must be 'restart' or 'continuous', got {continuity!r}")
    spec = make(motion_id, overrides)
    motion = spec.target
    if isinstance(motion, Piecewise):
        motion = Piecewise.model_validate({**motion.model_dump(), "continuity": continuity})
    return MotionSetup(
        id=spec.id,
        motion=motion,
        dt=float(spec.dt),
        duration=float(spec.t_max),
        noise_std=float(spec.sensor.target_std),
    )


@dataclass(frozen=True, kw_only=True, eq=False)
class ErrorSeries:
    """Prediction errors of one model on one motion, for every seed.

    Attributes
    ----------
    motion, model : str
    seeds : tuple of int
    dt : float
        Sample time (s).
    t : numpy.ndarray, shape ``(K,)``, s
    errors : dict of int to numpy.ndarray, each shape ``(K, S, 2)``, m
        ``errors[h][k, s] = p_hat(k | k-h) - p(t_k)`` for seed ``seeds[s]``; NaN for ``k < h``.
    sigma2 : numpy.ndarray or None, shape ``(K, S, 2)`` or ``(K, S, 3, 2)``, m^2/s^4
        Adaptive acceleration variance after step ``k`` (None for fixed-noise models).
    floor : float
        The variance floor of the run (m^2/s^4).
    """

    motion: str
    model: str
    seeds: tuple[int, ...]
    dt: float
    t: np.ndarray
    errors: dict[int, np.ndarray]
    sigma2: np.ndarray | None
    floor: float

    def kept(self, horizon: int, warmup_s: float) -> np.ndarray:
        """Mask ``(K,)`` of the scored times: prediction made at ``t_{k-h} >= warmup_s``."""
        return (np.arange(self.t.size) >= horizon) & (self.t - horizon * self.dt >= warmup_s - 1e-9)

    def floor_fraction(self, warmup_s: float) -> float:
        """Fraction of (step, seed, axis[, mode]) values at the variance floor after warm-up."""
        if self.sigma2 is None:
            return math.nan
        s2 = self.sigma2[self.t >= warmup_s - 1e-9]
        return float(np.mean(s2 <= self.floor * (1 + 1e-9) + 1e-300))


def prediction_errors(
    setup: MotionSetup,
    *,
    model: str,
    seeds: tuple[int, ...] | range,
    horizons: tuple[int, ...] = (HORIZON,),
    tracker_overrides: dict[str, Any] | None = None,
    noise_std: float | None = None,
) -> ErrorSeries:
    """Run one model on one motion for all seeds at once (module docstring).

    Parameters
    ----------
    setup : MotionSetup
    model : str
        ``TrackerConfig.model``.
    seeds : tuple of int
        Noise seeds, one tracked object per seed.
    horizons : tuple of int
        Prediction horizons ``h >= 1`` (steps) to score.
    tracker_overrides : dict, optional
        ``TrackerConfig`` fields (default :data:`SECTION42_TRACKER`).
    noise_std : float, optional
        Measurement noise std per axis (m), >= 0; default the scenario's.
    """
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError(f"seeds must not be empty, got {seeds!r}")
    if not horizons or any(
        not isinstance(h, int) or isinstance(h, bool) or h < 1 for h in horizons
    ):
        raise ValueError(f"horizons must be ints >= 1, got {horizons!r}")
    noise = setup.noise_std if noise_std is None else float(noise_std)
    if not (math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
    overrides = dict(SECTION42_TRACKER if tracker_overrides is None else tracker_overrides)
    if "model" in overrides:
        raise ValueError(f"tracker_overrides must not set 'model', got {overrides['model']!r}")
    config = TrackerConfig(model=model, **overrides)  # type: ignore[arg-type]
    n = math.floor(setup.duration / setup.dt + 1e-9) + 1
    t = setup.dt * np.arange(n)
    truth, _, _ = setup.motion.state(t)
    # The same draw per seed as studies.track.track_motion.
    unit = np.stack([np.random.default_rng(s).normal(0.0, 1.0, size=(n, 2)) for s in seeds], 1)
    z = truth[:, None, :] + unit * noise  # (K, S, 2)
    bank = make_tracker(config, n_objects=len(seeds), dt=setup.dt, noise_std=noise)
    h_max = max(horizons)
    errors = {h: np.full((n, len(seeds), 2), np.nan) for h in horizons}
    adaptive = model in ("agauss", "igauss", "imm-igauss")
    sigma2: list[np.ndarray] = []
    for k in range(n):
        bank.step(z[k])
        if adaptive:
            sigma2.append(np.array(bank.sigma2))  # type: ignore[attr-defined]
        if k + min(horizons) <= n - 1:
            pred = bank.predict(min(h_max, n - 1 - k)).position  # (S, h+1, 2)
            for h in horizons:
                if k + h <= n - 1:
                    errors[h][k + h] = pred[:, h] - truth[k + h]
    return ErrorSeries(
        motion=setup.id,
        model=model,
        seeds=seeds,
        dt=setup.dt,
        t=t,
        errors=errors,
        sigma2=np.asarray(sigma2) if adaptive else None,
        floor=config.sigma2_floor,
    )


def scores(series: ErrorSeries, *, horizon: int, warmup_s: float) -> dict[str, np.ndarray]:
    """Per-seed ``rmse`` and ``me``, each shape ``(S, 2)`` (x, y; m)."""
    e = series.errors[horizon][series.kept(horizon, warmup_s)]  # (k, S, 2)
    if e.shape[0] == 0:
        raise ValueError(f"warmup_s {warmup_s!r} leaves no scored step at horizon {horizon}")
    return {"rmse": np.sqrt(np.mean(e**2, axis=0)), "me": np.mean(e, axis=0)}


def run_study(
    *,
    seeds: int,
    continuity: Literal["restart", "continuous"] = CONTINUITY,
    horizons: tuple[int, ...] = (HORIZON,),
    noise_std: float | None = None,
    models: tuple[str, ...] = MODELS,
    motions: tuple[str, ...] = MOTIONS,
    tracker_overrides: dict[str, Any] | None = None,
    scenario_overrides: dict[str, dict[str, Any]] | None = None,
) -> dict[tuple[str, str], ErrorSeries]:
    """Every model on every motion with seeds ``0 .. seeds-1``.

    ``tracker_overrides`` default to :data:`SECTION42_TRACKER`; ``scenario_overrides`` maps a
    motion id to its dotted scenario overrides (a reading's data corrections).
    """
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
        raise ValueError(f"seeds must be an int >= 1, got {seeds!r}")
    out = {}
    for mid in motions:
        setup = motion_setup(
            mid, continuity=continuity, overrides=(scenario_overrides or {}).get(mid)
        )
        for model in models:
            out[(mid, model)] = prediction_errors(
                setup,
                model=model,
                seeds=range(seeds),
                horizons=horizons,
                noise_std=noise_std,
                tracker_overrides=tracker_overrides,
            )
    return out
