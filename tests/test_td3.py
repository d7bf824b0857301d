"""TD3 (paper 003, issue 19): networks, delayed-reward buffer, VecEnv adapter, controller, weights, config."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from lidarnav.errors import CheckpointError, ConfigError, InvalidCommandError  # noqa: E402
from lidarnav.planning.base import Goal, Observation, make_controller  # noqa: E402
from lidarnav.sensors.lidar import LaserScan, beam_angles  # noqa: E402
from lidarnav.sim.task import NavTaskConfig, bin_edges, scan_bins  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def actor_file(tmp_path_factory):
    from lidarnav.learning.rl.actor import ActorNet
    from lidarnav.learning.rl.weights import save_actor

    torch.manual_seed(0)
    net = ActorNet(23, (16, 8))
    p = tmp_path_factory.mktemp("td3") / "a.pt"
    save_actor(p, net, NavTaskConfig(), {"config": {"task": {"world_kinds": ["cluttered"]}}})
    return p, net


def test_paper_networks_in_sb3_td3():
    from stable_baselines3 import TD3

    from lidarnav.learning.rl.nets import PaperQ, PaperTD3Policy, actor_from_policy
    from lidarnav.learning.rl.vec_env import SB3VecSim
    from lidarnav.sim.vecsim import VecSim

    env = SB3VecSim(VecSim(2, NavTaskConfig(pool_size=1), seed=0))
    m = TD3(PaperTD3Policy, env, policy_kwargs={"net_arch": [32, 24]}, device="cpu", seed=0, learning_starts=10)
    crit = m.policy.critic
    assert len(crit.q_networks) == 2 and all(isinstance(q, PaperQ) for q in crit.q_networks)
    q = crit.q_networks[0]  # state layer, separate state and action transforms to the second size
    assert (q.state.in_features, q.state.out_features) == (23, 32)
    assert (q.state_t.in_features, q.action_t.in_features, q.out.out_features) == (32, 2, 1)
    obs = torch.rand(5, 23)
    a1, a2 = torch.zeros(5, 2), torch.ones(5, 2)
    assert not torch.allclose(crit.q1_forward(obs, a1), crit.q1_forward(obs, a2))  # Q depends on the action
    q1, q2 = crit(obs, a1)
    assert not torch.allclose(q1, q2)  # two independent critics
    actor = actor_from_policy(m.policy)
    with torch.no_grad():
        ref = m.policy.actor(obs)
        assert torch.allclose(actor(obs), ref)
    assert float(ref.abs().max()) <= 1.0  # tanh outputs


def test_delayed_reward_window():
    from gymnasium import spaces

    from lidarnav.learning.rl.buffer import DelayedRewardReplayBuffer

    ob = spaces.Box(0, 1, (3,), np.float32)
    ac = spaces.Box(-1, 1, (2,), np.float32)
    b = DelayedRewardReplayBuffer(100, ob, ac, device="cpu", n_envs=2, window=3)
    o, a = np.zeros((2, 3), np.float32), np.zeros((2, 2), np.float32)
    # env 0: 1 step, ends (timeout); then 5 steps ending in a collision. env 1: 6 steps, no end
    b.add(o, o, a, np.array([1.0, 1.0]), np.array([True, False]), [{"TimeLimit.truncated": True}, {}])
    for _ in range(4):
        b.add(o, o, a, np.array([1.0, 1.0]), np.array([False, False]), [{}, {}])
    b.add(o, o, a, np.array([-100.0, 1.0]), np.array([True, False]), [{}, {}])
    r0 = b.rewards[:6, 0]
    np.testing.assert_allclose(r0, [1.0, 1.0, 1 - 100 / 4, 1 - 100 / 3, 1 - 100 / 2, -100.0])
    np.testing.assert_allclose(b.rewards[:6, 1], 1.0)  # the other env is untouched
    # an episode shorter than the window updates only its own steps
    b.add(o, o, a, np.array([1.0, 1.0]), np.array([False, False]), [{}, {}])
    b.add(o, o, a, np.array([100.0, 1.0]), np.array([True, False]), [{}, {}])
    np.testing.assert_allclose(b.rewards[5:8, 0], [-100.0, 1 + 100 / 2, 100.0])


def test_sb3_vecenv_terminal_info():
    from lidarnav.learning.rl.vec_env import SB3VecSim
    from lidarnav.sim.vecsim import VecSim

    env = SB3VecSim(VecSim(3, NavTaskConfig(pool_size=2, max_steps=3), seed=1), seed=1)
    obs = env.reset()
    assert obs.shape == (3, 23)
    for _ in range(3):
        obs, rew, dones, infos = env.step(np.zeros((3, 2)))  # v = v_max/2 straight: hits a wall or times out
    assert dones.all()  # everything ended by step 3 at the latest
    for inf in infos:
        if inf:
            assert inf["terminal_observation"].shape == (23,)
            assert inf["outcome"] in ("goal", "collision", "timeout")
            assert inf["TimeLimit.truncated"] == (inf["outcome"] == "timeout")


def test_scan_to_bins_matches_training_bins():
    from lidarnav.learning.rl.controller import scan_to_bins
    from lidarnav.learning.rl.weights import task_meta

    c = NavTaskConfig()
    meta = task_meta(c)
    rng = np.random.default_rng(0)
    r = rng.uniform(0.2, 12.0, 180)
    r[[3, 50]] = np.inf
    ref = scan_bins(r, bin_edges(c), c.max_range)
    got, problem = scan_to_bins(r, beam_angles(c.fov, c.n_beams), meta)
    assert problem is None
    np.testing.assert_allclose(got, ref, rtol=1e-6)
    # a 360-degree scanner mounted backwards: the obstacle at +45 deg (base frame) is found left of centre
    a = beam_angles(2 * math.pi, 360)
    r = np.full(360, np.inf)
    base = (a + 2 * math.pi) % (2 * math.pi) - math.pi  # the base-frame angle of each beam (sensor + 180 deg)
    k = int(np.argmin(np.abs(base - math.pi / 4)))
    r[k] = 1.0
    r[0] = np.nan
    got, problem = scan_to_bins(r, a, meta, mount_yaw=math.pi)
    assert problem is None
    j = int(np.argmin(got))
    u = round((base[k] + math.pi / 2) / math.pi * 179)  # its beam on the training grid (135 of 180 deg)
    assert got[j] == pytest.approx(0.1) and j == int(np.searchsorted(bin_edges(c), u, side="right") - 1) == 15
    # a scanner covering only the front 90 degrees leaves bins without a beam: the robot must stop
    got, problem = scan_to_bins(np.ones(90), np.linspace(-math.pi / 4, math.pi / 4, 90), meta)
    assert got is None and "no valid beam" in problem


def test_td3_controller_safety_and_layout(actor_file):
    path, net = actor_file
    ctl = make_controller("td3", model=str(path), jit=False)
    goal = Goal(5.0, 0.0)
    scan = LaserScan(np.full(360, 3.0, np.float32), beam_angles(2 * math.pi, 360).astype(np.float32), 0.05, 10.0)
    cmd = ctl.act(Observation(t=0.0, pose=(0.0, 0.0, 0.0), scan=scan), goal)
    obs = np.concatenate([np.full(21, 0.3), [0.5, 0.0]]).astype(np.float32)
    with torch.no_grad():
        a = net(torch.from_numpy(obs)[None])[0].numpy()
    assert cmd.v == pytest.approx(0.25 * (a[0] + 1)) and cmd.omega == pytest.approx(float(a[1]))
    far = ctl.act(Observation(t=0.0, pose=(0.0, 0.0, 0.0), scan=scan), Goal(20.0, 0.0))  # pulled in to 5 m
    assert (far.v, far.omega) == (cmd.v, cmd.omega)
    stop = ctl.act(Observation(t=0.0, pose=(math.nan, 0.0, 0.0), scan=scan), goal)
    assert (stop.v, stop.omega) == (0.0, 0.0) and "non-finite pose" in ctl.last_info["stopped"]
    ctl.act(Observation(t=0.0, pose=(0.0, 0.0, 0.0), scan=None), goal)
    assert "no scan" in ctl.last_info["stopped"]
    ctl.act(Observation(t=0.0, pose=(4.9, 0.0, 0.0), scan=scan), goal)
    assert ctl.last_info["stopped"] == "goal reached"
    with pytest.raises(InvalidCommandError, match="23 values"):
        ctl.act_vector(np.zeros(22))
    bad = obs.copy()
    bad[4] = np.nan
    assert ctl.act_vector(bad).v == 0.0 and "non-finite observation" in ctl.last_info["stopped"]
    from lidarnav.learning.rl.controller import TD3Controller

    with pytest.raises(CheckpointError, match="n_bins"):
        TD3Controller(model=str(path), task=NavTaskConfig(n_bins=11), jit=False)
    junk = path.parent / "junk.pt"
    torch.save({"format": "something-else"}, junk)
    with pytest.raises(CheckpointError, match="not a TD3 actor file"):
        TD3Controller(model=str(junk), jit=False)


def test_td3_config_errors(tmp_path):
    from lidarnav.learning.rl.config import load_config

    p = tmp_path / "c.yaml"
    p.write_text("n_envs: 4\nbatch_sise: 3\n")
    with pytest.raises(ConfigError, match="batch_sise"):
        load_config(p)
    p.write_text("val_world_seed: 190000010\n")  # inside the training pool [190000000, 190000200)
    with pytest.raises(ConfigError, match="overlap"):
        load_config(p)
    p.write_text("task: {world_seed: 1000000000}\n")
    with pytest.raises(ConfigError, match="training range"):
        load_config(p)


def test_run_episodes_odometry_is_deterministic():
    from lidarnav.learning.rl.evaluate import run_episodes, summarise_rl
    from lidarnav.sim.realism import realism_for
    from lidarnav.sim.vecsim import VecSim

    def policy(o):  # turn towards the goal bearing, go slow
        return np.column_stack([np.full(len(o), -0.5), np.clip(3 * o[:, -1], -1, 1)])

    out = []
    for loc in ("odometry", "odometry", "ground_truth"):
        sim = VecSim(6, NavTaskConfig(pool_size=2, max_steps=150), seed=3, realism=realism_for("p3dx"))
        out.append(run_episodes(policy, sim, 6, seed=3, localization=loc, odometry_noise=0.02))
    assert out[0] == out[1]
    assert len(out[0]["outcome"]) == 6 and all(o in ("goal", "collision", "timeout") for o in out[0]["outcome"])
    assert max(out[0]["pose_error_max_m"]) > 0 and max(out[2]["pose_error_max_m"]) == 0
    s = summarise_rl([out[0]])
    assert s["episodes"] == 6 and s["success"] + s["collision"] + s["timeout"] == pytest.approx(1.0)


@pytest.mark.slow
def test_train_td3_smoke_and_resume(tmp_path):
    from lidarnav.learning.rl.config import load_config
    from lidarnav.learning.rl.train import train
    from lidarnav.learning.rl.weights import load_actor

    p = tmp_path / "c.yaml"
    p.write_text(
        f"run_dir: {tmp_path / 'run'}\ntask: {{pool_size: 2}}\nn_envs: 4\nnet_arch: [16, 16]\nbatch_size: 16\n"
        "learning_starts: 40\ntotal_steps: 160\nlog_every: 40\nval_every: 80\nval_episodes: 4\nval_pool_size: 2\n"
        "checkpoint_every: 80\ndelayed_reward_window: 10\n"
    )
    row = train(load_config(p), progress=False, echo=lambda s: None)
    assert int(row["env_steps"]) == 160
    net, meta = load_actor(tmp_path / "run" / "best.pt")
    assert meta["n_bins"] == 21 and meta["hidden"] == [16, 16] and meta["train"]["env_steps"] in (80, 160)
    with pytest.raises(CheckpointError, match="already holds a run"):
        train(load_config(p), progress=False)
    row = train(load_config(p, total_steps=240), resume=True, progress=False, echo=lambda s: None)
    assert int(row["env_steps"]) == 240
    lines = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert lines[0].startswith("env_steps,wall_s") and len(lines) == 1 + 6
