"""``toolkit.env``: the episode as a Gymnasium environment passes Gymnasium's own checker,
is seeded only through ``reset(seed=...)``, and a wrapped planner drives exactly the episode
``run_episode`` gives for the same seed."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from studies.factory import make_planner  # noqa: E402
from toolkit.env import ENV_ID, AvoidanceEnv, PlannerPolicy, Reward  # noqa: E402
from toolkit.planners import DwaPlanner, VoPlanner  # noqa: E402
from toolkit.scenarios import make  # noqa: E402
from toolkit.simulation import run_episode  # noqa: E402


def test_gymnasium_env_checker_passes():
    env = AvoidanceEnv("paper-s5-noisy")
    check_env(env, skip_render_check=True)
    env.close()


def test_registered_and_made_by_id():
    env = gym.make(ENV_ID, scenario="paper-s1")
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs["obstacles"].shape == (len(make("paper-s1").obstacles), 7)
    env.close()


def _drive(env, policy, seed):
    obs, info = env.reset(seed=seed)
    policy.reset()
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        total, n = total + r, n + 1
        if term or trunc:
            return info["episode"], total, n, term


@pytest.mark.parametrize(
    ("scenario", "planner", "seed"),
    [
        ("paper-s5-noisy", lambda: VoPlanner(), 4),
        ("paper-s3", lambda: DwaPlanner(), 0),
        ("paper-s1", lambda: make_planner("scd-sapf")[0], 1),
    ],
)
def test_a_wrapped_planner_gives_run_episode_s_episode(scenario, planner, seed):
    env = AvoidanceEnv(scenario)
    ep, total, n, term = _drive(env, PlannerPolicy(planner(), env), seed)
    ref = run_episode(make(scenario), planner(), seed=seed)
    assert ep.rows.keys() == ref.rows.keys()
    for k in ref.rows:
        np.testing.assert_array_equal(ep.rows[k], ref.rows[k], err_msg=k)
    for k in ("success", "captured", "collision", "tracking_time_s", "min_clearance_m",
              "max_yaw_rate_radps", "path_length_m", "steps"):  # fmt: skip
        assert getattr(ep.metrics, k) == getattr(ref.metrics, k), k
    assert n == ref.metrics.steps
    # The reward: progress to the target, a time cost, the success bonus at the end.
    if ref.metrics.success:
        assert term and total > Reward().success


def test_seeded_only_by_reset():
    env = AvoidanceEnv("paper-s5-noisy")
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["obstacles"], c["obstacles"])  # a noisy sensor: another draw
    # Without a seed the episode seed comes from the generator reset(seed=...) seeded.
    env.reset(seed=5)
    s1 = env.reset()[1]["seed"]
    env.reset(seed=5)
    assert env.reset()[1]["seed"] == s1
    env.close()


def test_step_after_the_end_and_bad_arguments():
    env = AvoidanceEnv("paper-s1")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="progress"):
        Reward(progress=-1.0)
    with pytest.raises(ValueError, match="not a planner"):
        PlannerPolicy(object(), env)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="AvoidanceEnv"):
        PlannerPolicy(VoPlanner(), object())
    # An unfinished episode is ended by a new reset and by close (no thread left behind).
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.reset(seed=0)
    env.close()
    import threading

    assert not [t for t in threading.enumerate() if t.name == "auvoa-env-episode"]


def test_the_gym_page_s_code_runs_as_written(capsys):
    """docs/gym.md's two Python blocks (a random episode, then a planner as a policy)."""
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "gym.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, re.S)
    assert len(blocks) == 2
    ns: dict = {"__name__": "__gym_page__"}
    for code in blocks:
        exec(compile(code, "gym.md", "exec"), ns)
    assert "EpisodeMetrics(" in capsys.readouterr().out
    assert ns["terminated"] or ns["truncated"]
    assert ns["info"]["episode"].planner == "gym-policy"
