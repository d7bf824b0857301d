"""The decision environment of paper 001's mission (lidarnav.learning.rl.decision_env, issue 20)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.learning.rl.decision_env import DecisionEnv, DecisionRewardConfig


def _env(**kw):
    return DecisionEnv(kinds=("office",), lidar3d=False, **kw)


def test_gymnasium_env_checker_passes():
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = _env()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    env.close()


def test_an_episode_is_one_mission_with_the_documented_reward():
    env = _env(reward={"w_coverage": 0.0, "w_near": 0.0, "w_time": 0.0, "goal_bonus": 10.0})
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and info["world_seed"] < 10**9  # a training world
    d0 = math.hypot(env._goal.x - env.nav.sim.state.x, env._goal.y - env.nav.sim.state.y)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(0)
        total += r
        n += 1
        if term or trunc:
            break
    assert term and info["success"] and n > 3
    st = env.nav.sim.state
    d1 = math.hypot(env._goal.x - st.x, env._goal.y - st.y)
    assert total == pytest.approx(d0 - d1 + 10.0, abs=1e-6)  # progress telescopes, plus the goal bonus
    assert {b for _, b, _ in env.nav.decisions} == {"normal"}
    env.close()


def test_close_stops_a_mission_in_flight_and_step_needs_reset():
    env = _env()
    env.reset(seed=1)
    env.step(1)
    th = env._thread
    env.close()
    assert th is not None and not th.is_alive()
    with pytest.raises(ConfigError, match="before reset"):
        env.step(0)


def test_sb3_dqn_learns_on_it_for_a_few_decisions():
    from stable_baselines3 import DQN

    env = _env()
    model = DQN("MlpPolicy", env, learning_starts=8, train_freq=4, batch_size=8, buffer_size=200, seed=0,
                policy_kwargs={"net_arch": [32, 32]}, device="cpu")
    model.learn(total_timesteps=24)
    a, _ = model.predict(np.zeros(env.observation_space.shape, np.float32), deterministic=True)
    assert int(a) in (0, 1, 2)
    env.close()


@pytest.mark.parametrize("kw", [{"w_progress": -1.0}, {"near": math.nan}])
def test_reward_config_checks(kw):
    with pytest.raises(ConfigError):
        DecisionRewardConfig(**kw)
