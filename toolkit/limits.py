"""Upper bounds on what a user may set: finite but absurd values are refused at validation.

Each bound is far beyond any sensible run (the paper's scenarios take at most a few thousand
steps) and well below where memory, time or floating point give out. Validation names the
field and the bound; nothing starts that would exhaust memory, overflow or run without end.
"""

from __future__ import annotations

#: Seeds (episode, family, sampler): they are stored as signed 64-bit integers (Parquet int64).
MAX_SEED = 2**63 - 1
#: Simulation steps of one episode, ``t_max / dt``.
MAX_STEPS = 200_000
#: True-vehicle sub-intervals per step (``sim.substeps``) and per planner step.
MAX_SUBSTEPS = 1_000
#: Planner prediction horizon ``N`` and ``auvoa track --horizon``, in steps.
MAX_HORIZON = 1_000
#: Optimiser budget of one planning step (cost evaluations or iterations), and its wall time, s.
MAX_EVALS = 1_000_000
MAX_STEP_TIME_S = 600.0
#: Sensor noise standard deviation, m: ten kilometres swamps every scenario; its square
#: must stay finite through the Kalman filters.
MAX_NOISE_STD = 1e4
#: Tracker settings: a standard deviation (m, m/s, m/s^2) up to MAX_NOISE_STD, a variance or
#: noise density up to its square, a maneuver frequency up to 1e4 1/s (a 0.1 ms maneuver).
MAX_TRACKER_VARIANCE = MAX_NOISE_STD**2
MAX_RATE = 1e4
#: Size of a TOML file read as a config or scenario (``--config /dev/zero`` stops here).
MAX_CONFIG_BYTES = 4 * 2**20
#: Cases of a scenario family written or expanded at once.
MAX_FAMILY_COUNT = 100_000
#: Episode seeds of a study given as a count (``seeds = N``, ``--seeds N``).
MAX_SEED_COUNT = 100_000
#: Tuning trials, and worker processes of ``compare`` and ``tune``.
MAX_TRIALS = 1_000_000
MAX_WORKERS = 1_024
