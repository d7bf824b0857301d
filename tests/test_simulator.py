"""Simulator: contact bisection, exact arcs, limits, events, trajectory, errors and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, InvalidCommandError, SpawnError
from lidarnav.robot import Command, RobotConfig, preset
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D, Lidar2DConfig
from lidarnav.sim.simulator import Event, Simulator
from lidarnav.world.scene import Scene, Solid

WALL_X = 5.0  # west face of the wall
TOL = 1e-3


def wall_scene() -> Scene:
    """A 10 x 10 m field with a far pillar (solid 0) and a wall whose west face is x = WALL_X (solid 1)."""
    sc = Scene(bounds=(0.0, 0.0, 10.0, 10.0), name="wall")
    sc.add(Solid.circle(1.0, 1.0, 0.2, name="pillar"))
    sc.add(Solid.rect(WALL_X, -5.0, WALL_X + 0.2, 15.0, name="east_wall"))
    return sc


def open_scene() -> Scene:
    sc = Scene(bounds=(-50.0, -50.0, 50.0, 50.0), name="open")
    sc.add(Solid.circle(45.0, 45.0, 0.5, name="far_pillar"))
    return sc


def fast_robot() -> RobotConfig:
    return RobotConfig("fast", max_v=5.0, min_v=-5.0, max_omega=5.0, max_acc=1e6, max_alpha=1e6)


def rect_corners(x: float, y: float, th: float, hl: float, hw: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    local = np.array([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]])
    return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])


def drive_until_collision(sim: Simulator, cmd: Command, max_steps: int = 200):
    for _ in range(max_steps):
        res = sim.step(cmd)
        if res.collided:
            return res
    raise AssertionError("the robot never collided")


# -- contact ----------------------------------------------------------------------------------
def test_circle_stops_in_contact_with_wall():
    sim = Simulator(wall_scene(), "p3dx", dt=0.1)
    r = sim.robot.radius
    sim.reset((3.0, 5.0, 0.0))
    res = drive_until_collision(sim, Command(1.0, 0.0))
    st = res.state
    assert res.collided and sim.collided and res.done
    assert res.contact_solid == 1
    assert abs(st.x - (WALL_X - r)) < TOL
    assert st.x <= WALL_X - r + 1e-9  # no penetration
    assert st.y == pytest.approx(5.0, abs=1e-12) and st.theta == pytest.approx(0.0, abs=1e-12)
    assert st.v == 0.0 and st.omega == 0.0
    assert sim.collides(st.x, st.y, st.theta) == -1
    assert sim.collides(st.x, st.y, st.theta, margin=TOL) == 1
    coll = [e for e in sim.events if e.kind == "collision"]
    assert len(coll) == 1
    assert isinstance(coll[0], Event)
    assert coll[0].info["solid"] == 1
    assert coll[0].t == pytest.approx(st.t)
    assert coll[0].info["x"] == pytest.approx(st.x)


def test_rect_footprint_stops_in_contact_at_30_degrees():
    sim = Simulator(wall_scene(), "jackal", dt=0.1)
    cfg = preset("jackal")
    hl, hw = 0.5 * cfg.length, 0.5 * cfg.width
    th0 = math.radians(30.0)
    sim.reset((3.0, 4.0, th0))
    res = drive_until_collision(sim, Command(1.5, 0.0))
    st = res.state
    assert res.collided and res.contact_solid == 1
    assert st.theta == pytest.approx(th0, abs=1e-12)
    # the robot moved along its heading only
    assert (st.y - 4.0) == pytest.approx(math.tan(th0) * (st.x - 3.0), abs=1e-9)
    front = rect_corners(st.x, st.y, st.theta, hl, hw)[:, 0].max()
    assert front <= WALL_X + 1e-9  # no penetration
    assert WALL_X - front < TOL  # touching
    # analytic contact: the foremost corner reaches the face
    reach = hl * math.cos(th0) + hw * math.sin(th0)
    assert st.x == pytest.approx(WALL_X - reach, abs=TOL)
    assert sim.collides(st.x, st.y, st.theta) == -1
    assert sim.collides(st.x, st.y, st.theta, margin=TOL) == 1
    assert [e.kind for e in sim.events] == ["collision"]


def test_robot_stays_put_after_collision_until_reset():
    sim = Simulator(wall_scene(), "p3dx", dt=0.1)
    sim.reset((4.0, 5.0, 0.0))
    res = drive_until_collision(sim, Command(1.0, 0.0))
    x, y, th, t = res.state.x, res.state.y, res.state.theta, res.state.t
    for k in range(1, 6):
        again = sim.step(Command(-0.3, 1.0))  # even a command away from the wall is ignored
        assert again.collided
        assert (again.state.x, again.state.y, again.state.theta) == (x, y, th)
        assert again.state.v == 0.0 and again.state.omega == 0.0
        assert again.state.t == pytest.approx(t + k * 0.1)
    assert sum(e.kind == "collision" for e in sim.events) == 1
    sim.reset((4.0, 5.0, math.pi))
    assert not sim.collided and sim.events == []
    moved = sim.step(Command(1.0, 0.0))
    assert not moved.collided
    assert moved.state.x < 4.0


# -- kinematics -------------------------------------------------------------------------------
def test_constant_twist_follows_analytic_circle():
    sim = Simulator(open_scene(), fast_robot(), dt=0.1)
    x0, y0, th0 = 1.0, -2.0, 0.3
    v, w = 1.0, 0.5
    R = v / w
    sim.reset((x0, y0, th0))
    n = 60
    for _ in range(n):
        res = sim.step(Command(v, w))
    assert res.state.v == v and res.state.omega == w
    cx, cy = x0 - R * math.sin(th0), y0 + R * math.cos(th0)
    t = n * 0.1
    phi = th0 + w * t
    assert res.state.x == pytest.approx(cx + R * math.sin(phi), abs=1e-9)
    assert res.state.y == pytest.approx(cy - R * math.cos(phi), abs=1e-9)
    dth = (res.state.theta - phi + math.pi) % (2 * math.pi) - math.pi
    assert abs(dth) < 1e-9
    tr = sim.trajectory
    assert np.allclose(np.hypot(tr[:, 1] - cx, tr[:, 2] - cy), R, atol=1e-9)


def test_acceleration_limits_ramp_linearly():
    cfg = preset("p3dx")
    dt = 0.1
    sim = Simulator(open_scene(), cfg, dt=dt)
    sim.reset((0.0, 0.0, 0.0))
    v_cmd, w_cmd = 0.8, 1.0
    x = 0.0
    for k in range(1, 16):
        res = sim.step(Command(v_cmd, w_cmd))
        v_exp = min(k * cfg.max_acc * dt, v_cmd)
        w_exp = min(k * cfg.max_alpha * dt, w_cmd)
        assert res.state.v == pytest.approx(v_exp, abs=1e-12)
        assert res.state.omega == pytest.approx(w_exp, abs=1e-12)
    sim.reset((0.0, 0.0, 0.0))
    for k in range(1, 12):
        res = sim.step(Command(v_cmd, 0.0))
        x += min(k * cfg.max_acc * dt, v_cmd) * dt
        assert res.state.x == pytest.approx(x, abs=1e-12)
        if k < 8:
            assert res.state.a == pytest.approx(cfg.max_acc, abs=1e-9)
        elif k > 8:
            assert res.state.a == pytest.approx(0.0, abs=1e-9)


def test_velocity_limits_clip_command():
    cfg = preset("p3dx")
    sim = Simulator(open_scene(), cfg.with_(max_acc=1e6, max_alpha=1e6), dt=0.1)
    sim.reset((0.0, 0.0, 0.0))
    res = sim.step(Command(10.0, -10.0))
    assert res.state.v == pytest.approx(cfg.max_v)
    assert res.state.omega == pytest.approx(-cfg.max_omega)
    res = sim.step(Command(-10.0, 0.0))
    assert res.state.v == pytest.approx(cfg.min_v)


# -- goal and trajectory ----------------------------------------------------------------------
def test_goal_event_within_tolerance():
    sim = Simulator(open_scene(), "p3dx", dt=0.1, goal_tolerance=0.3)
    sim.reset((0.0, 0.0, 0.0), goal=(2.0, 0.0))
    prev = sim.goal_distance()
    assert prev == pytest.approx(2.0)
    for _ in range(100):
        res = sim.step(Command(0.5, 0.0))
        d = sim.goal_distance()
        if res.reached_goal:
            break
        assert d > 0.3
        prev = d
    else:
        raise AssertionError("goal never reached")
    assert d <= 0.3 < prev
    assert res.done and not res.collided
    goals = [e for e in sim.events if e.kind == "goal"]
    assert len(goals) == 1
    assert goals[0].t == pytest.approx(res.t)
    assert goals[0].info["distance"] == pytest.approx(d)
    sim.step(Command(0.0, 0.0))  # still inside the tolerance: no second event
    assert sum(e.kind == "goal" for e in sim.events) == 1


def test_trajectory_records_every_state():
    dt = 0.05
    sim = Simulator(open_scene(), "p3dx", dt=dt)
    sim.reset((1.0, 2.0, 0.5))
    states = [sim.state]
    for k in range(25):
        states.append(sim.step(Command(0.4, 0.3 * math.sin(k))).state)
    tr = sim.trajectory
    assert tr.shape == (26, 6)
    assert np.allclose(tr[:, 0], np.arange(26) * dt)
    assert np.all(np.diff(tr[:, 0]) > 0)
    expect = np.array([[s.t, s.x, s.y, s.theta, s.v, s.omega] for s in states])
    assert np.allclose(tr, expect, atol=1e-12)
    assert tr[0, 1:4].tolist() == [1.0, 2.0, 0.5]
    sim.reset((0.0, 0.0, 0.0))
    assert sim.trajectory.shape == (1, 6)
    quiet = Simulator(open_scene(), "p3dx", dt=dt, record=False)
    quiet.reset((0.0, 0.0, 0.0))
    quiet.step(Command(0.4, 0.0))
    assert quiet.trajectory.shape == (0, 6)


# -- errors -----------------------------------------------------------------------------------
def test_spawn_inside_solid_names_it():
    sc = wall_scene()
    sc.add(Solid.box(7.5, 7.5, 1.0, 1.0, name="crate_A", material="wood"))
    sim = Simulator(sc, "p3dx")
    with pytest.raises(SpawnError, match="crate_A"):
        sim.reset((7.5, 7.5, 0.0))
    with pytest.raises(SpawnError, match="east_wall"):
        sim.reset((WALL_X - 0.1, 5.0, 0.0))  # centre free, footprint overlaps the wall


def test_spawn_outside_bounds():
    sim = Simulator(wall_scene(), "p3dx")
    with pytest.raises(SpawnError, match="outside"):
        sim.reset((-1.0, 5.0, 0.0))
    with pytest.raises(SpawnError):
        sim.reset((2.0, 10.5, 0.0))
    with pytest.raises(SpawnError):
        Simulator(Scene(bounds=(0, 0, 5, 5)), "p3dx").reset()  # no pose and no start region


def test_bad_commands_raise():
    sim = Simulator(wall_scene(), "p3dx")
    sim.reset((2.0, 5.0, 0.0))
    with pytest.raises(InvalidCommandError):
        sim.step((math.nan, 0.0))
    with pytest.raises(InvalidCommandError):
        sim.step((0.1, math.inf))
    with pytest.raises(InvalidCommandError):
        sim.step(Command(0.1, math.nan))
    with pytest.raises(InvalidCommandError):
        sim.step((0.1, 0.2, 0.3))
    with pytest.raises(InvalidCommandError):
        sim.step(0.5)
    assert sim.state.t == 0.0  # nothing was applied


@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan, math.inf])
def test_bad_dt_raises(dt):
    with pytest.raises(ConfigError):
        Simulator(wall_scene(), "p3dx", dt=dt)


# -- determinism ------------------------------------------------------------------------------
def _noisy_sim(scene) -> Simulator:
    lidar = Lidar2D(
        Lidar2DConfig(n_beams=90, max_range=8.0, noise_std=0.05, dropout=0.1, mount=Mount(0, 0, 0.3, 0), seed=None)
    )
    return Simulator(scene, "p3dx", {"scan": lidar}, dt=0.1)


def test_same_seeds_same_observations():
    scene = wall_scene()
    a, b, c = _noisy_sim(scene), _noisy_sim(scene), _noisy_sim(scene)
    oa = a.reset((2.0, 5.0, 0.2), goal=(8.0, 8.0), seed=7)
    ob = b.reset((2.0, 5.0, 0.2), goal=(8.0, 8.0), seed=7)
    oc = c.reset((2.0, 5.0, 0.2), goal=(8.0, 8.0), seed=8)
    assert np.array_equal(oa["scan"].ranges, ob["scan"].ranges)
    assert not np.array_equal(oa["scan"].ranges, oc["scan"].ranges)
    rng = np.random.default_rng(0)
    for _ in range(10):
        cmd = Command(float(rng.uniform(0, 0.5)), float(rng.uniform(-1, 1)))
        ra, rb = a.step(cmd), b.step(cmd)
        assert np.array_equal(ra.observation["scan"].ranges, rb.observation["scan"].ranges)
        assert (ra.state.x, ra.state.y, ra.state.theta) == (rb.state.x, rb.state.y, rb.state.theta)
    # the noise is real: a noise-free scan at the same pose differs
    clean = Simulator(scene, "p3dx", {"scan": Lidar2D(Lidar2DConfig(n_beams=90, max_range=8.0))})
    clean_ranges = clean.reset((2.0, 5.0, 0.2))["scan"].ranges
    noisy_ranges = oa["scan"].ranges
    both = np.isfinite(clean_ranges) & np.isfinite(noisy_ranges)
    assert both.sum() > 20
    assert np.abs(clean_ranges[both] - noisy_ranges[both]).max() > 0.01
    assert np.isinf(noisy_ranges[np.isfinite(clean_ranges)]).any()  # dropouts
