"""VecSim / NavVecEnv: agreement with the single-env Simulator, autoreset, determinism, API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import InvalidCommandError
from lidarnav.robot import Command
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D, Lidar2DConfig
from lidarnav.sim.simulator import Simulator
from lidarnav.sim.task import NavTaskConfig, action_to_twist, bin_edges, polar_goal, scan_bins
from lidarnav.sim.vecsim import NavVecEnv, VecSim, _step_all
from lidarnav.world.scene import Scene, Solid

WALL_X = 5.0  # west face of the wall
FAR_GOAL = (1.0, 9.0)


def wall_scene() -> Scene:
    sc = Scene(bounds=(0.0, 0.0, 10.0, 10.0), name="wall")
    sc.add(Solid.circle(1.0, 1.0, 0.2, name="pillar"))
    sc.add(Solid.rect(WALL_X, -5.0, WALL_X + 0.3, 15.0, name="wall"))
    return sc


def lidar_for(c: NavTaskConfig) -> Lidar2D:
    return Lidar2D(
        Lidar2DConfig(fov=c.fov, n_beams=c.n_beams, max_range=c.max_range, mount=Mount(0, 0, c.lidar_height, 0))
    )


def put(vs: VecSim, i: int, pose, goal=FAR_GOAL, scene: int = 0) -> None:
    vs.state[i] = (*pose, 0.0, 0.0)
    vs.goal[i] = goal
    vs.scene_ids[i] = scene
    vs.steps[i] = 0


# -- observations -----------------------------------------------------------------------------
def test_observations_equal_single_env_computation():
    vs = VecSim(4, seed=0, pool_size=2)
    c = vs.config
    assert not vs._glass  # no random draws: the comparison is exact
    rng = np.random.default_rng(5)
    poses, goals, sids = [], [], [0, 1, 1, 0]
    for i, k in enumerate(sids):
        (x, y, yaw), goal = vs.samplers[k].sample(rng, c.min_goal_dist, c.max_goal_dist)
        poses.append((x, y, yaw))
        goals.append(goal)
        put(vs, i, (x, y, yaw), goal, k)
    obs = vs._observe()
    assert obs.shape == (4, c.obs_dim) and obs.dtype == np.float32
    edges = bin_edges(c)
    for i, k in enumerate(sids):
        sim = Simulator(vs.scenes[k], c.robot_config, {"scan": lidar_for(c)}, c.dt, c.goal_radius, record=False)
        scan = sim.reset(poses[i], goals[i])["scan"]
        bins = scan_bins(scan.ranges, edges, c.max_range)
        d, a = polar_goal(*poses[i], *goals[i], c.goal_norm)
        assert np.allclose(obs[i, : c.n_bins], bins, atol=1e-5)
        assert obs[i, -2] == pytest.approx(d, abs=1e-5)
        assert obs[i, -1] == pytest.approx(a, abs=1e-5)
        fin = np.isfinite(scan.ranges)
        assert np.array_equal(fin, np.isfinite(vs.last_ranges[i]))
        assert np.allclose(vs.last_ranges[i][fin], scan.ranges[fin], atol=1e-4)
    # different scenes really give different scans
    assert not np.allclose(obs[0, : c.n_bins], obs[1, : c.n_bins])


def test_observations_with_no_returns_equal_single_env():
    scene = wall_scene()
    vs = VecSim(3, seed=0, scenes=[scene])
    c = vs.config
    poses = [(2.0, 5.0, 0.0), (3.0, 3.0, 0.6), (4.0, 8.0, math.pi)]
    for i, p in enumerate(poses):
        put(vs, i, p, goal=(8.5, 1.0))
    obs = vs._observe()
    sim = Simulator(scene, c.robot_config, {"scan": lidar_for(c)}, c.dt, c.goal_radius, record=False)
    for i, p in enumerate(poses):
        scan = sim.reset(p, (8.5, 1.0))["scan"]
        bins = scan_bins(scan.ranges, bin_edges(c), c.max_range)
        assert np.isinf(scan.ranges).any()
        assert np.allclose(obs[i, : c.n_bins], bins, atol=1e-5)
        assert np.allclose(obs[i, -2:], polar_goal(*p, 8.5, 1.0, c.goal_norm), atol=1e-5)
    assert np.any(obs[:, : c.n_bins] == 1.0)


def test_observe_subset_matches_full():
    vs = VecSim(3, seed=1, pool_size=2)
    vs.reset()
    full = vs._observe()
    part = vs._observe(np.array([2, 0]))
    assert np.array_equal(part, full[[2, 0]])


# -- kinematics and collision -----------------------------------------------------------------
def test_kinematics_match_simulator():
    scene = wall_scene()
    vs = VecSim(2, seed=0, scenes=[scene], max_steps=1000)
    c = vs.config
    starts = [(2.0, 3.0, 0.3), (3.0, 7.0, -2.0)]
    for i, p in enumerate(starts):
        put(vs, i, p)
    sims = []
    for p in starts:
        sim = Simulator(scene, c.robot_config, dt=c.dt, goal_tolerance=c.goal_radius)
        sim.reset(p, FAR_GOAL)
        sims.append(sim)
    rng = np.random.default_rng(3)
    for _ in range(12):
        a = rng.uniform(-1, 1, (2, 2))
        _, _, term, trunc, _ = vs.step(a)
        assert not term.any() and not trunc.any()
        v, w = action_to_twist(a, c)
        for i, sim in enumerate(sims):
            st = sim.step(Command(float(v[i]), float(w[i]))).state
            assert vs.state[i, 0] == pytest.approx(st.x, abs=1e-9)
            assert vs.state[i, 1] == pytest.approx(st.y, abs=1e-9)
            assert math.cos(vs.state[i, 2] - st.theta) == pytest.approx(1.0, abs=1e-12)
            assert vs.state[i, 3] == pytest.approx(st.v, abs=1e-12)
            assert vs.state[i, 4] == pytest.approx(st.omega, abs=1e-12)
    moved = np.hypot(vs.state[:, 0] - [2.0, 3.0], vs.state[:, 1] - [3.0, 7.0])
    assert np.all(moved > 0.1)


@pytest.mark.parametrize("robot, yaw", [("p3dx", 0.0), ("jackal", math.radians(30.0))])
def test_collision_stops_at_contact_like_simulator(robot, yaw):
    scene = wall_scene()
    vs = VecSim(1, seed=0, scenes=[scene], robot=robot)
    c = vs.config
    sim = Simulator(scene, c.robot_config, dt=c.dt, goal_tolerance=c.goal_radius)
    sim.reset((3.5, 4.0, yaw), FAR_GOAL)
    state = np.array([[3.5, 4.0, yaw, 0.0, 0.0]])
    active, collided = np.ones(1, bool), np.zeros(1, bool)
    kind, rad, hl, hw = vs._fp
    v, w = action_to_twist(np.array([1.0, 0.0]), c)
    cmd = np.array([[v, w]])
    for _ in range(100):
        _step_all(
            vs.packed.arrays, vs.scene_ids, state, cmd, vs._lim, c.dt, kind, rad, hl, hw, *vs._band, active, collided
        )
        res = sim.step(Command(float(v), float(w)))
        assert collided[0] == res.collided
        if res.collided:
            break
    else:
        raise AssertionError("no collision")
    assert state[0, 0] == pytest.approx(res.state.x, abs=1e-3)
    assert state[0, 1] == pytest.approx(res.state.y, abs=1e-3)
    assert state[0, 3] == 0.0 and state[0, 4] == 0.0
    assert sim.collides(state[0, 0], state[0, 1], state[0, 2]) == -1  # no penetration
    assert sim.collides(state[0, 0], state[0, 1], state[0, 2], margin=1e-3) == 1  # touching


def test_collision_in_step_reports_contact_observation():
    c = NavTaskConfig(n_beams=181, n_bins=21)  # beam 90 points straight ahead
    vs = VecSim(1, c, seed=0, scenes=[wall_scene()])
    put(vs, 0, (3.0, 5.0, 0.0))
    front = int(np.searchsorted(bin_edges(c), 90, side="right") - 1)
    for _ in range(100):
        _, rew, term, trunc, info = vs.step(np.array([[1.0, 0.0]]))
        if term[0]:
            break
        assert not info["collision"][0]
    else:
        raise AssertionError("no collision")
    assert info["collision"][0] and not trunc[0]
    assert rew[0] == c.r_collision
    x_contact = WALL_X - float(info["final_obs"][0, front]) * c.max_range
    assert x_contact == pytest.approx(WALL_X - c.robot_config.radius, abs=1e-3)
    assert x_contact <= WALL_X - c.robot_config.radius + 1e-5


# -- autoreset --------------------------------------------------------------------------------
def test_autoreset_in_same_step():
    scene = wall_scene()
    vs = VecSim(3, seed=0, scenes=[scene], goal_radius=0.3, max_steps=100)
    c = vs.config
    r = c.robot_config.radius
    put(vs, 0, (WALL_X - r - 0.005, 5.0, 0.0))  # collides on its first step
    put(vs, 1, (2.0, 5.0, 0.0), goal=(2.1, 5.0))  # already at its goal
    put(vs, 2, (2.0, 2.0, 0.0))  # keeps going
    vs.steps[:] = [7, 3, 5]
    before = vs.state.copy()
    obs, rew, term, trunc, info = vs.step(np.array([[1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]]))
    assert term.tolist() == [True, True, False]
    assert not trunc.any()
    assert info["collision"].tolist() == [True, False, False]
    assert info["goal_reached"].tolist() == [False, True, False]
    assert rew[0] == c.r_collision and rew[1] == c.r_goal and rew[2] == 0.0
    assert info["final_index"].tolist() == [0, 1]
    assert info["final_obs"].shape == (2, c.obs_dim)
    assert vs.steps.tolist() == [0, 0, 6]
    # ended envs got a new start (at rest) and their returned observation is the new one
    assert not np.allclose(vs.state[:2, :3], before[:2, :3])
    assert np.all(vs.state[:2, 3:] == 0.0)
    assert np.array_equal(vs.state[2], before[2])
    assert np.array_equal(obs[:2], vs._observe(np.array([0, 1])))
    assert not np.allclose(obs[:2], info["final_obs"])
    # the final observation is the one at the end pose: goal distance ~0.1 for env 1
    assert info["final_obs"][1, -2] == pytest.approx(0.1 / c.goal_norm, abs=1e-6)


def test_truncation_at_max_steps():
    vs = VecSim(3, seed=2, pool_size=2, max_steps=3)
    vs.reset()
    still = np.tile([-1.0, 0.0], (3, 1))  # v = 0, ω = 0
    for k in range(1, 3):
        _, _, term, trunc, info = vs.step(still)
        assert not term.any() and not trunc.any() and "final_obs" not in info
        assert vs.steps.tolist() == [k] * 3
    start = vs.state.copy()
    _, _, term, trunc, info = vs.step(still)
    assert trunc.all() and not term.any()
    assert info["final_index"].tolist() == [0, 1, 2]
    assert vs.steps.tolist() == [0, 0, 0]
    assert not np.allclose(vs.state[:, :3], start[:, :3])


def test_termination_wins_over_truncation():
    vs = VecSim(2, seed=0, scenes=[wall_scene()], max_steps=1)
    c = vs.config
    put(vs, 0, (WALL_X - c.robot_config.radius - 0.005, 5.0, 0.0))
    put(vs, 1, (2.0, 2.0, 0.0))
    _, rew, term, trunc, info = vs.step(np.array([[1.0, 0.0], [-1.0, 0.0]]))
    assert term.tolist() == [True, False]
    assert trunc.tolist() == [False, True]
    assert rew[0] == c.r_collision
    assert info["final_index"].tolist() == [0, 1]


# -- determinism and errors -------------------------------------------------------------------
def _rollout(seed: int, n: int = 6):
    vs = VecSim(4, seed=seed, pool_size=2, range_noise=0.02, max_steps=5)
    rng = np.random.default_rng(0)
    out = [vs.reset()]
    for _ in range(n):
        obs, rew, term, trunc, _ = vs.step(rng.uniform(-1, 1, (4, 2)))
        out += [obs, rew, term, trunc]
    return out, vs


def test_determinism_by_seed():
    a, vs = _rollout(4)
    b, _ = _rollout(4)
    d, _ = _rollout(5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], d[0])
    first = vs.reset(seed=4)
    assert np.array_equal(first, a[0])  # reset(seed) restarts the stream


def test_bad_actions_raise():
    vs = VecSim(3, seed=0, pool_size=2)
    vs.reset()
    with pytest.raises(InvalidCommandError):
        vs.step(np.zeros((3, 3)))
    with pytest.raises(InvalidCommandError):
        vs.step(np.zeros((2, 2)))
    with pytest.raises(InvalidCommandError):
        vs.step(np.zeros(6))
    bad = np.zeros((3, 2))
    bad[1, 0] = math.nan
    with pytest.raises(InvalidCommandError, match=r"\[1\]"):
        vs.step(bad)
    bad[1, 0] = math.inf
    with pytest.raises(InvalidCommandError):
        vs.step(bad)
    assert vs.steps.tolist() == [0, 0, 0]


# -- NavVecEnv --------------------------------------------------------------------------------
def test_nav_vec_env_rollout():
    n = 4
    env = NavVecEnv(n, seed=0, pool_size=2)
    space = env.single_observation_space
    obs, info = env.reset(seed=1)
    assert obs.shape == (n, space.shape[0]) and obs.dtype == np.float32
    assert isinstance(info, dict)
    assert env.observation_space.contains(obs)
    assert all(space.contains(o) for o in obs)
    env.action_space.seed(0)
    ended = 0
    for _ in range(40):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == (n, space.shape[0]) and obs.dtype == np.float32
        assert rew.shape == (n,) and term.shape == (n,) and trunc.shape == (n,)
        assert term.dtype == bool and trunc.dtype == bool
        assert np.all(np.isfinite(rew))
        assert all(space.contains(o) for o in obs)
        if "final_obs" in info:
            assert all(space.contains(o) for o in info["final_obs"])
            ended += len(info["final_index"])
        assert np.array_equal(term | trunc, np.isin(np.arange(n), info.get("final_index", [])))
    assert env.single_action_space.shape == (2,)
    obs2, _ = env.reset(seed=1)
    assert obs2.shape == obs.shape
