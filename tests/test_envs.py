"""Gymnasium NavEnv: API conformance, observation layout, paper-003 reward, seeding, start/goal sampling."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lidarnav  # noqa: F401  (registers the envs)
from lidarnav.errors import InvalidCommandError
from lidarnav.sensors.lidar import beam_angles
from lidarnav.sim.envs import NavEnv
from lidarnav.sim.simulator import Simulator
from lidarnav.sim.task import (
    TEST_WORLD_SEED,
    TRAIN_WORLD_SEED,
    NavTaskConfig,
    StartGoalSampler,
    bin_edges,
    world_pool,
)
from lidarnav.world.generators import generate
from lidarnav.world.scene import Scene, Solid

IDS = ("lidarnav/Nav-v0", "lidarnav/NavOffice-v0", "lidarnav/NavMixed-v0")
WALL_X = 5.0  # west face of the wall
WALL_Y = (1.0, 9.0)  # its extent in y


def wall_scene() -> Scene:
    sc = Scene(bounds=(0.0, 0.0, 10.0, 10.0), name="wall")
    sc.add(Solid.rect(WALL_X, WALL_Y[0], WALL_X + 0.3, WALL_Y[1], name="wall"))
    return sc


def wall_env(**kw) -> NavEnv:
    return NavEnv(NavTaskConfig(**kw), scenes=[wall_scene()])


def expected_bins(x: float, y: float, yaw: float, c: NavTaskConfig) -> np.ndarray:
    """Analytic per-bin minimum range / max_range against the wall's west face (no return = max_range)."""
    r = np.full(c.n_beams, c.max_range)
    for k, a in enumerate(beam_angles(c.fov, c.n_beams)):
        ca, sa = math.cos(yaw + a), math.sin(yaw + a)
        if ca <= 1e-12:
            continue
        t = (WALL_X - x) / ca
        yh = y + t * sa
        assert min(abs(yh - WALL_Y[0]), abs(yh - WALL_Y[1])) > 1e-3, "beam too close to the wall's end"
        if WALL_Y[0] <= yh <= WALL_Y[1] and t <= c.max_range:
            r[k] = t
    edges = list(bin_edges(c)) + [c.n_beams]
    return np.array([r[edges[b] : edges[b + 1]].min() for b in range(c.n_bins)]) / c.max_range


# -- API --------------------------------------------------------------------------------------
def test_ids_registered_on_import():
    ours = [k for k, spec in gym.envs.registry.items() if "lidarnav" in str(spec.entry_point)]
    assert set(IDS) <= set(ours)
    assert all(k.startswith("lidarnav/") for k in ours)
    for k in IDS:
        assert gym.spec(k).entry_point == "lidarnav.sim.envs:NavEnv"


@pytest.mark.parametrize("env_id", ["lidarnav/Nav-v0", "lidarnav/NavOffice-v0"])
def test_check_env(env_id):
    env = gym.make(env_id, pool_size=2).unwrapped
    assert isinstance(env, NavEnv)
    check_env(env, skip_render_check=True)


def test_office_env_uses_office_worlds():
    env = gym.make("lidarnav/NavOffice-v0", pool_size=2).unwrapped
    assert env.config.world_kinds == ("office", "corridor")
    assert [(s.meta["generator"], s.meta["seed"]) for s in env.scenes] == [("office", 0), ("corridor", 1)]


# -- observation layout -----------------------------------------------------------------------
@pytest.mark.parametrize("pose", [(2.0, 5.0, 0.0), (3.0, 4.0, 0.4), (1.5, 6.0, -0.7)])
def test_bins_match_analytic_wall_distance(pose):
    env = wall_env()
    c = env.config
    obs, info = env.reset(seed=0, options={"start": pose, "goal": (8.0, 2.0)})
    assert obs.shape == (c.n_bins + 2,) and obs.dtype == np.float32
    exp = expected_bins(*pose, c)
    assert np.any(exp < 1.0) and np.any(exp == 1.0)  # both hits and no-returns are checked
    assert np.allclose(obs[: c.n_bins], exp, atol=1e-5)
    assert np.allclose(info["pose"], pose)


@pytest.mark.parametrize(
    "start, goal",
    [
        ((2.0, 5.0, 0.3), (4.0, 6.0)),
        ((2.0, 5.0, 3.0), (1.0, 4.0)),  # bearing wraps through ±π
        ((2.0, 5.0, -2.5), (2.5, 8.0)),
        ((1.0, 1.0, 0.0), (30.0, 1.0)),  # farther than goal_norm: distance clipped to 1
    ],
)
def test_goal_polar_entries(start, goal):
    env = wall_env()
    obs, info = env.reset(options={"start": start, "goal": goal})
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = min(math.hypot(dx, dy) / env.config.goal_norm, 1.0)
    bearing = (math.atan2(dy, dx) - start[2] + math.pi) % (2 * math.pi) - math.pi
    assert obs[-2] == pytest.approx(d, abs=1e-6)
    assert obs[-1] == pytest.approx(bearing / math.pi, abs=1e-6)
    assert info["distance"] == pytest.approx(math.hypot(dx, dy))
    assert np.allclose(info["goal"], goal)


# -- reward and episode end -------------------------------------------------------------------
def test_reward_is_v_minus_abs_omega_while_driving():
    env = wall_env()  # p3dx: max_acc 1.0, max_alpha 2.5, dt 0.1; v_max 0.5, omega_max 1.0
    env.reset(options={"start": (2.0, 5.0, 0.0), "goal": (8.0, 0.5)})
    action = np.array([0.2, -0.5], np.float32)  # target v = 0.3, ω = -0.5
    expect_vw = [(0.1, -0.25), (0.2, -0.5), (0.3, -0.5), (0.3, -0.5)]
    for v, w in expect_vw:
        _, r, term, trunc, info = env.step(action)
        assert env.sim.state.v == pytest.approx(v) and env.sim.state.omega == pytest.approx(w)
        assert r == pytest.approx(v - abs(w), abs=1e-9)
        assert not term and not trunc and not info["collision"] and not info["goal_reached"]


def test_reward_goal_reached():
    env = wall_env(goal_radius=0.3)
    env.reset(options={"start": (2.0, 5.0, 0.0), "goal": (2.6, 5.0)})
    for _ in range(50):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
        assert r == pytest.approx(env.sim.state.v)
    assert term and not trunc
    assert info["goal_reached"] and not info["collision"]
    assert r == env.config.r_goal
    assert info["distance"] <= 0.3


def test_reward_collision():
    env = wall_env()
    env.reset(options={"start": (4.5, 5.0, 0.0), "goal": (1.0, 1.0)})
    for _ in range(50):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert term and not trunc
    assert info["collision"] and not info["goal_reached"]
    assert r == env.config.r_collision
    assert info["pose"][0] == pytest.approx(WALL_X - env.sim.robot.radius, abs=1e-3)


def test_truncation_at_max_steps():
    env = wall_env(max_steps=3)
    env.reset(options={"start": (2.0, 5.0, 0.0), "goal": (8.0, 0.5)})
    still = np.array([-1.0, 0.0])  # v = 0, ω = 0
    out = [env.step(still) for _ in range(3)]
    assert [(o[2], o[3]) for o in out] == [(False, False), (False, False), (False, True)]
    assert all(o[1] == 0.0 for o in out)
    env.reset(options={"start": (2.0, 5.0, 0.0), "goal": (8.0, 0.5)})
    assert env.steps == 0
    assert env.step(still)[3] is False


def test_termination_wins_over_truncation():
    env = wall_env(max_steps=1)
    env.reset(options={"start": (WALL_X - 0.26 - 0.005, 5.0, 0.0), "goal": (1.0, 1.0)})
    _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
    assert info["collision"] and term and not trunc
    assert r == env.config.r_collision


# -- seeding ----------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id, kw", [("lidarnav/Nav-v0", {"range_noise": 0.05}), ("lidarnav/NavOffice-v0", {})])
def test_reset_seed_reproducible(env_id, kw):
    env = gym.make(env_id, pool_size=2, **kw).unwrapped
    o1, i1 = env.reset(seed=11)
    s1 = env.step(np.array([0.5, 0.2]))[0]
    o2, i2 = env.reset(seed=11)
    s2 = env.step(np.array([0.5, 0.2]))[0]
    assert np.array_equal(o1, o2) and np.array_equal(s1, s2)
    assert np.array_equal(i1["pose"], i2["pose"]) and np.array_equal(i1["goal"], i2["goal"])
    assert i1["world"] == i2["world"]
    o3, i3 = env.reset(seed=12)
    assert not np.array_equal(o1, o3)
    assert not (np.array_equal(i1["pose"], i3["pose"]) and np.array_equal(i1["goal"], i3["goal"]))


def test_train_and_test_pools_are_disjoint():
    train = world_pool(NavTaskConfig(pool_size=2, world_seed=TRAIN_WORLD_SEED))
    test = world_pool(NavTaskConfig(pool_size=2, world_seed=TEST_WORLD_SEED))
    from lidarnav.learning.collect import EVAL_SEED_BASE, is_training_seed

    # the test pool lies in the evaluation range that no training collection (any method) can produce
    assert not is_training_seed(TEST_WORLD_SEED) and TEST_WORLD_SEED >= EVAL_SEED_BASE
    assert is_training_seed(TRAIN_WORLD_SEED)
    key = [repr(s.to_dict()["solids"]) for s in train]
    assert key[0] != key[1]
    for s in test:
        assert repr(s.to_dict()["solids"]) not in key
    again = world_pool(NavTaskConfig(pool_size=2, world_seed=TEST_WORLD_SEED))
    assert [repr(s.to_dict()["solids"]) for s in again] == [repr(s.to_dict()["solids"]) for s in test]
    env = NavEnv(NavTaskConfig(pool_size=2, world_seed=TEST_WORLD_SEED))
    assert [repr(s.to_dict()["solids"]) for s in env.scenes] == [repr(s.to_dict()["solids"]) for s in test]


# -- start / goal sampling --------------------------------------------------------------------
def test_start_goal_sampler():
    c = NavTaskConfig()
    robot = c.robot_config
    scene = generate("cluttered", 3)
    sampler = StartGoalSampler(scene, robot, c.clearance)
    sim = Simulator(scene, robot, record=False)
    band = (scene.ground_z + 0.02, scene.ground_z + robot.height)
    grid = scene.occupancy_grid(0.1, band, mode="touch").inflate(robot.bounding_radius + c.clearance)
    rng = np.random.default_rng(0)
    n, in_range = 60, 0
    for _ in range(n):
        (x, y, yaw), (gx, gy) = sampler.sample(rng, c.min_goal_dist, c.max_goal_dist)
        assert -math.pi <= yaw <= math.pi
        assert sim.collides(x, y, yaw) == -1
        assert sim.collides(gx, gy, 0.0) == -1
        assert grid.connected((x, y), (gx, gy))
        in_range += c.min_goal_dist <= math.hypot(gx - x, gy - y) <= c.max_goal_dist
    assert in_range >= 0.9 * n


def test_sampler_stays_in_one_component():
    # two rooms split by a wall: start and goal always end up in the same room
    sc = Scene(bounds=(0.0, 0.0, 8.0, 4.0))
    sc.add(Solid.rect(3.9, -1.0, 4.1, 5.0, name="divider"))
    c = NavTaskConfig()
    sampler = StartGoalSampler(sc, c.robot_config, c.clearance)
    rng = np.random.default_rng(1)
    sides = set()
    for _ in range(40):
        (x, _, _), (gx, _) = sampler.sample(rng, 0.5, 3.0)
        assert (x < 4.0) == (gx < 4.0)
        sides.add(x < 4.0)
    assert sides == {True, False}


# -- errors and rendering ---------------------------------------------------------------------
def test_bad_actions_raise():
    env = wall_env()
    env.reset(options={"start": (2.0, 5.0, 0.0), "goal": (8.0, 0.5)})
    with pytest.raises(InvalidCommandError):
        env.step(np.array([math.nan, 0.0]))
    with pytest.raises(InvalidCommandError):
        env.step(np.array([0.0, math.inf]))
    with pytest.raises(InvalidCommandError):
        env.step(np.array([0.0, 0.1, 0.2]))
    assert env.steps == 0


def test_render_rgb_array():
    env = gym.make("lidarnav/Nav-v0", pool_size=2, render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 10 and frame.shape[1] > 10
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2  # map, robot, goal drawn
    assert gym.make("lidarnav/Nav-v0", pool_size=2).unwrapped.render() is None
