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
    prov = train_decision(out, timesteps=6, kinds=("office",), seed=3, lidar3d=False, hidden=(16, 16),
                          command="test", echo=lambda *_: None)
    for f in ("model.zip", "decision.pt", "provenance.json"):
        assert (out / f).is_file()
    assert prov["env_steps"] >= 6 and prov["seed"] == 3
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
    assert recs[0]["local_snapshots"] >= 1 and 0 <= recs[0]["local_obstacle_f1"] <= 1  # around the robot, its frame
    # the pan-tilt camera aimed every 0.5 s; an office has no surveyed poles: aimed from the robot's own estimate
    assert recs[0]["aims"] >= 10 and recs[0]["aim_from_landmarks"] == 0.0 and recs[0]["aim_error_deg"] is not None
    with pytest.raises(ConfigError, match="needs --model"):
        evaluate_mrm("dqn", ("office",), 1, lidar3d=False, progress=False)


def test_margin_loss_is_dqfds():
    import torch

    from lidarnav.learning.rl.decision_dqn import margin_loss

    q = torch.tensor([[1.0, 0.5, 0.0], [0.0, 2.0, 1.5]])
    # row 0: demonstrated 0 leads by 0.5 < margin 0.8 -> max(1, 0.5 + 0.8, 0.8) - 1 = 0.3; row 1: demonstrated 2
    # -> max(0.8, 2.8, 1.5) - 1.5 = 1.3
    assert float(margin_loss(q, torch.tensor([0, 2]), 0.8)) == pytest.approx((0.3 + 1.3) / 2)
    assert float(margin_loss(torch.tensor([[3.0, 0.0, 1.0]]), torch.tensor([0]), 0.8)) == 0.0


def test_pretrain_fits_the_demonstrations():
    import torch.nn as nn

    from lidarnav.learning.rl.decision_dqn import pretrain_qnet

    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 5)).astype(np.float32)
    y = np.where(x[:, 0] > 0.5, 2, np.where(x[:, 1] > 0, 1, 0))
    net = nn.Sequential(nn.Linear(5, 32), nn.ReLU(), nn.Linear(32, 3))
    untrained = pretrain_qnet(net, x, y, epochs=0)["agreement"]
    fit = pretrain_qnet(net, x, y, epochs=60, seed=1)
    assert fit["agreement"] >= 0.95 > untrained + 0.2
    with pytest.raises(ConfigError, match="margin"):
        pretrain_qnet(net, x, y, margin=0.0)


def test_train_decision_with_demonstrations_is_dqfd_and_resumes_only_with_the_same_ones(tmp_path, traces):
    from lidarnav.errors import CheckpointError
    from lidarnav.learning.rl.decision_dqn import train_decision

    demos = [traces(tmp_path / "demo.jsonl", n_missions=3, steps=20, rule=lambda f: int(f[0] > 0) + int(f[1] > 1))]
    out = tmp_path / "dqfd"
    prov = train_decision(out, timesteps=10, kinds=("office",), seed=1, lidar3d=False, hidden=(16, 16),
                          echo=lambda *_: None, demos=demos, pretrain_epochs=30)
    dq = prov["config"]["dqfd"]
    assert dq["decisions"] == 60 and dq["pretrain"]["agreement"] > 0.6 and prov["config"]["demos"]
    assert prov["config"]["dqn"]["exploration_initial_eps"] == 0.1
    with pytest.raises(CheckpointError, match="same --demos"):
        train_decision(out, timesteps=12, kinds=("office",), seed=1, lidar3d=False, hidden=(16, 16),
                       echo=lambda *_: None, resume=True)
    prov2 = train_decision(out, timesteps=14, kinds=("office",), seed=1, lidar3d=False, hidden=(16, 16),
                           echo=lambda *_: None, resume=True, demos=demos)
    assert prov2["env_steps"] >= 14 and prov2["config"]["dqfd"]["pretrain"] == dq["pretrain"]
    with pytest.raises(ConfigError, match="lidar_odometry"):
        DecisionEnv(kinds=("office",), lidar3d=False, localization="lidar_odometry")


def test_dqfd_update_carries_the_margin_loss_on_the_demonstrations():
    """With no reward at all, only the demonstrations' margin loss in each TD update can teach the greedy policy
    the demonstrated actions: after a few hundred updates it agrees with them (without it: chance)."""
    import gymnasium as gym
    import torch

    from lidarnav.learning.rl.decision_dqn import _demo_dqn

    class Blank(gym.Env):
        observation_space = gym.spaces.Box(-5, 5, (4,), np.float32)
        action_space = gym.spaces.Discrete(3)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)  # SB3 seeds it: the observations are the same on every run
            return self.np_random.uniform(-5, 5, 4).astype(np.float32), {}

        def step(self, action):
            return self.np_random.uniform(-5, 5, 4).astype(np.float32), 0.0, False, False, {}

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 4)).astype(np.float32)
    y = (x[:, 0] > 0).astype(np.int64) + (x[:, 1] > 0.8).astype(np.int64)
    agree = {}
    for w in (1.0, 0.0):
        m = _demo_dqn()("MlpPolicy", Blank(), learning_starts=10, train_freq=1, gradient_steps=4, batch_size=32,
                        seed=0, device="cpu",
                        policy_kwargs={"net_arch": [32]}, learning_rate=1e-2)
        m.demo_x, m.demo_y, m.demo_weight = x, y, w
        m.learn(total_timesteps=150)
        with torch.no_grad():
            agree[w] = float((m.q_net(torch.from_numpy(x)).argmax(dim=1).numpy() == y).mean())
    assert agree[1.0] >= 0.9 and agree[0.0] < 0.75
