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


def test_train_decision_writes_weights_the_dqn_decider_loads(tmp_path):
    """A tiny run: the files, the provenance, a resume that refuses a missing run, and ``eval 3dmrm --decider
    dqn`` driving with the trained Q-network (decision accuracy against the oracle recorded)."""
    from lidarnav.errors import CheckpointError
    from lidarnav.eval.mrm import evaluate_mrm
    from lidarnav.learning.rl.decision_dqn import QDecider, load_qnet, train_decision

    out = tmp_path / "dqn"
    prov = train_decision(out, timesteps=12, kinds=("office",), seed=3, lidar3d=False, hidden=(16, 16),
                          command="test", echo=lambda *_: None)
    for f in ("model.zip", "decision.pt", "provenance.json"):
        assert (out / f).is_file()
    assert prov["env_steps"] >= 12 and prov["seed"] == 3
    net, meta = load_qnet(out)
    assert meta["hidden"] == [16, 16] and meta["obs_dim"] == 8 + 16 + 3
    QDecider(out / "decision.pt")
    with pytest.raises(CheckpointError, match="already holds"):
        (out / "log.csv").write_text("episode\n")
        train_decision(out, timesteps=12, kinds=("office",), lidar3d=False, echo=lambda *_: None)
    with pytest.raises(CheckpointError, match="does not exist"):
        train_decision(tmp_path / "none", timesteps=12, kinds=("office",), lidar3d=False, resume=True)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not torch")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_qnet(bad)
    s, recs = evaluate_mrm("dqn", ("office",), 1, seed=2, lidar3d=False, progress=False, model=out)
    assert s["episodes"] == 1 and recs[0]["decisions"] >= 1 and recs[0]["decision_accuracy"] is not None
    with pytest.raises(ConfigError, match="needs --model"):
        evaluate_mrm("dqn", ("office",), 1, lidar3d=False, progress=False)
