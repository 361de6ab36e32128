"""Held-out manoeuvring motions for choosing the I-Gauss fuzzy parameters (never Tables 5-8).

The fuzzy lambda's memberships, output levels and input scales are not in the paper (Figure 5
is missing). They are chosen once, by :mod:`studies.section42.tune_fuzzy`, on the motions
drawn here, and only then is the Section 4.2 study (the paper's Tables 5-8) run with them.

The motion class is the one :data:`studies.section42.study.SECTION42_TRACKER` is derived
from, the :class:`~studies.section42.study.Envelope` (``v0_max``, ``tau_m``), with the three
kinds of the ``maneuvering`` scenario family (:mod:`toolkit.scenarios.families`) drawn at
that envelope's scale instead of the AUV's:

- ``turn``: two constant-velocity legs at a speed ``U(0.1, 1) v0_max``, the second turned by
  ``+-U(30, 90)`` deg at ``t_s ~ U(0.3, 0.7) duration`` (the velocity jumps, the position is
  continuous);
- ``accelerating``: constant acceleration of magnitude ``U(0.1, 1) v0_max / tau_m`` in a
  uniform direction, from a velocity of ``U(0, 0.5) v0_max`` in another;
- ``circular``: speed ``U(0.1, 1) v0_max`` at an angular rate ``U(0.2, 1) / tau_m``
  (either sense), so the centripetal acceleration is at most ``v0_max / tau_m``.

``v0_max / tau_m`` (1 m/s^2) is the acceleration that changes the speed by the envelope's
largest speed within one manoeuvre time constant. Every motion lasts :data:`DURATION_S`,
is sampled at the envelope's ``dt`` and measured with the Section 4.2 scenarios' noise
(:data:`NOISE_STD`), and is scored exactly as the study scores Tables 5-8
(:func:`studies.section42.study.scores`: 1-step prediction RMSE after a 10 s warm-up).

Draws are seeded by ``numpy.random.SeedSequence([HELDOUT_SEED, index])``; the noise seeds
of the held-out runs (:data:`NOISE_SEEDS`) start at 1000, apart from the study's 0..19.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from studies.section42.study import Envelope, MotionSetup
from toolkit.motion import Circular, ConstantAcceleration, Piecewise

__all__ = ["DURATION_S", "HELDOUT_SEED", "KINDS", "NOISE_SEEDS", "NOISE_STD", "heldout_motions"]

KINDS = ("turn", "accelerating", "circular")
#: Entropy of the held-out draws (fixed before any run).
HELDOUT_SEED = 4242
#: Span of every held-out motion (s).
DURATION_S = 120.0
#: Measurement noise std per axis (m): the ``motion-*`` scenarios' ``sensor.noise_std``.
NOISE_STD = 0.5
#: Noise seeds of the held-out runs (the study uses 0 .. seeds - 1).
NOISE_SEEDS = (1000, 1001, 1002)


def _unit(angle: float) -> tuple[float, float]:
    return (math.cos(angle), math.sin(angle))


def _draw(rng: np.random.Generator, kind: str, env: Envelope) -> Any:
    if kind == "turn":
        speed = rng.uniform(0.1, 1.0) * env.v0_max
        h1 = rng.uniform(-math.pi, math.pi)
        h2 = h1 + (1.0 if rng.uniform() < 0.5 else -1.0) * math.radians(rng.uniform(30.0, 90.0))
        t_s = round(float(rng.uniform(0.3, 0.7) * DURATION_S / env.dt)) * env.dt
        v1 = tuple(speed * c for c in _unit(h1))
        p_s = (v1[0] * t_s, v1[1] * t_s)
        return Piecewise(
            segments=(
                {"t_start": 0.0, "position": (0.0, 0.0), "velocity": v1},
                {"t_start": t_s, "position": p_s, "velocity": tuple(speed * c for c in _unit(h2))},
            ),
            continuity="restart",
        )
    if kind == "accelerating":
        a = rng.uniform(0.1, 1.0) * env.v0_max / env.tau_m
        v0 = rng.uniform(0.0, 0.5) * env.v0_max
        ua, uv = _unit(rng.uniform(-math.pi, math.pi)), _unit(rng.uniform(-math.pi, math.pi))
        return ConstantAcceleration(
            position=(0.0, 0.0),
            velocity=(v0 * uv[0], v0 * uv[1]),
            acceleration=(a * ua[0], a * ua[1]),
        )
    speed = rng.uniform(0.1, 1.0) * env.v0_max
    omega = (1.0 if rng.uniform() < 0.5 else -1.0) * rng.uniform(0.2, 1.0) / env.tau_m
    return Circular(
        radius=speed / abs(omega),
        phase_deg=math.degrees(rng.uniform(-math.pi, math.pi)),
        angular_rate_deg_s=math.degrees(omega),
    )


def heldout_motions(n_per_kind: int = 4, *, seed: int = HELDOUT_SEED) -> list[MotionSetup]:
    """``n_per_kind`` motions of each kind in :data:`KINDS`, ids ``heldout-KIND-I``.

    Parameters
    ----------
    n_per_kind : int
        Motions per kind, >= 1.
    seed : int
        Entropy of the draws, >= 0; motion ``j`` (kinds interleaved) uses
        ``default_rng(SeedSequence([seed, j]))``.
    """
    for name, v in (("n_per_kind", n_per_kind), ("seed", seed)):
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if name == "n_per_kind" else 0):
            raise ValueError(
                f"{name} must be an int >= {1 if name == 'n_per_kind' else 0}, got {v!r}"
            )
    env = Envelope()
    out = []
    for j in range(n_per_kind * len(KINDS)):
        kind = KINDS[j % len(KINDS)]
        rng = np.random.default_rng(np.random.SeedSequence([seed, j]))
        out.append(
            MotionSetup(
                id=f"heldout-{kind}-{j // len(KINDS)}",
                motion=_draw(rng, kind, env),
                dt=env.dt,
                duration=DURATION_S,
                noise_std=NOISE_STD,
            )
        )
    return out
