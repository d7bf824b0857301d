"""VecSim under real conditions (the realism layer of sim/realism.py): step-by-step agreement with the
single-robot Simulator's realism step, the scan cast from the delayed pose, command latency, determinism by
seed, collision and autoreset under realism; and realism=None left exactly as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_vecsim import FAR_GOAL, WALL_X, lidar_for, wall_scene  # the same wall world and scanner

from lidarnav.errors import ConfigError
from lidarnav.robot import Command, preset
from lidarnav.sim.realism import RealismConfig, realism_for
from lidarnav.sim.simulator import Simulator
from lidarnav.sim.task import NavTaskConfig, action_to_twist, polar_goal
from lidarnav.sim.vecsim import NavVecEnv, VecSim, _step_all

ZERO_NOISE = dict(command_jitter=0.0, slip_noise=0.0, slip_v_std=0.0, yaw_slip_std=0.0)
AHEAD = 90  # with 181 beams over 180°, beam 90 points straight ahead


# -- realism None: the ideal path, unchanged ------------------------------------------------------
def test_realism_none_is_the_unchanged_ideal_path():
    scene = wall_scene()
    starts = [(2.0, 3.0, 0.3), (3.0, 7.0, -2.0)]
    default = VecSim(2, seed=0, scenes=[scene], max_steps=1000)
    explicit = VecSim(2, seed=0, scenes=[scene], max_steps=1000, realism=None)
    c = default.config
    for vs in (default, explicit):
        for i, p in enumerate(starts):
            vs.place(i, p, FAR_GOAL)
    sims = []
    for p in starts:
        sim = Simulator(scene, c.robot_config, dt=c.dt, goal_tolerance=c.goal_radius)
        sim.reset(p, FAR_GOAL)
        sims.append(sim)
    ref = default.state.copy()  # stepped by the pre-realism kernel directly
    kind, rad, hl, hw = default._fp
    rng = np.random.default_rng(3)
    for _ in range(15):
        a = rng.uniform(-1, 1, (2, 2))
        out_d = default.step(a)
        out_e = explicit.step(a)
        v, w = action_to_twist(a, c)
        _step_all(
            default.packed.arrays, default.scene_ids, ref, np.column_stack([v, w]), default._lim, c.dt,
            kind, rad, hl, hw, *default._band, np.ones(2, bool), np.zeros(2, bool),
        )  # fmt: skip
        assert np.array_equal(default.state, ref)  # bit-identical to the ideal kernel
        assert np.array_equal(explicit.state, default.state)
        assert all(np.array_equal(x, y) for x, y in zip(out_d[:4], out_e[:4], strict=True))
        assert np.array_equal(default.wheel_v, default.state[:, 3])  # no slip: the wheels are the body
        assert np.array_equal(default.wheel_omega, default.state[:, 4])
        assert not out_d[2].any() and not out_d[3].any()
        for i, sim in enumerate(sims):
            st = sim.step(Command(float(v[i]), float(w[i]))).state
            assert default.state[i, 0] == pytest.approx(st.x, abs=1e-9)
            assert default.state[i, 1] == pytest.approx(st.y, abs=1e-9)
            assert math.cos(default.state[i, 2] - st.theta) == pytest.approx(1.0, abs=1e-12)
            assert default.state[i, 3] == pytest.approx(st.v, abs=1e-12)
            assert default.state[i, 4] == pytest.approx(st.omega, abs=1e-12)
    assert not hasattr(default, "scan_pose") and default.commands_in_flight.tolist() == [0, 0]


# -- agreement with the single-robot Simulator ---------------------------------------------------
def _robot(name: str):
    if name == "p3dx-wheel-limit":
        return preset("p3dx").with_(max_wheel_speed=8.0)  # (1 m/s ± 0.19 m · 1.5 rad/s) / 0.0975 m > 8 rad/s
    return preset(name)


@pytest.mark.parametrize(
    "robot, latency, scan_delay, tau",
    [("p3dx", 0.04, 0.033, 0.1), ("jackal", 0.25, 0.235, 0.1), ("p3dx-wheel-limit", 0.0, 0.0, 0.0)],
)
def test_poses_and_scans_match_simulator_with_realism(robot, latency, scan_delay, tau):
    rc = RealismConfig(command_latency=latency, scan_delay=scan_delay, motor_tau=tau, yaw_slip_mean=0.1, **ZERO_NOISE)
    scene = wall_scene()
    c = NavTaskConfig(robot=_robot(robot), v_max=1.0, omega_max=1.5, n_beams=181, max_steps=1000)
    vs = VecSim(2, c, seed=0, scenes=[scene], realism=rc)
    ideal = VecSim(2, c, seed=0, scenes=[scene])
    starts = [(1.5, 5.0, 0.2), (3.0, 7.5, -2.0)]
    sims = []
    for i, p in enumerate(starts):
        vs.place(i, p, FAR_GOAL)
        ideal.place(i, p, FAR_GOAL)
        sim = Simulator(scene, c.robot_config, {"scan": lidar_for(c)}, c.dt, c.goal_radius, record=False, realism=rc)
        sim.reset(p, FAR_GOAL)
        sims.append(sim)
    assert np.allclose(vs.slip, [1.0, 0.9])
    r = c.robot_config
    rng = np.random.default_rng(7)
    max_wheel = 0.0
    for k in range(30):
        a = rng.uniform(-1, 1, (2, 2))
        obs, _, term, trunc, _ = vs.step(a)
        ideal.step(a)
        assert not term.any() and not trunc.any()
        v, w = action_to_twist(a, c)
        for i, sim in enumerate(sims):
            res = sim.step(Command(float(v[i]), float(w[i])))
            st = res.state
            assert not res.collided
            assert vs.state[i, 0] == pytest.approx(st.x, abs=1e-6), k
            assert vs.state[i, 1] == pytest.approx(st.y, abs=1e-6), k
            assert math.cos(vs.state[i, 2] - st.theta) == pytest.approx(1.0, abs=1e-12)
            assert vs.state[i, 3] == pytest.approx(st.v, abs=1e-6)
            assert vs.state[i, 4] == pytest.approx(st.omega, abs=1e-6)
            assert vs.wheel_v[i] == pytest.approx(st.wheel_v, abs=1e-6)
            assert vs.wheel_omega[i] == pytest.approx(st.wheel_omega, abs=1e-6)
            assert vs.state[i, 4] == pytest.approx(0.9 * vs.wheel_omega[i], abs=1e-12)  # systematic yaw slip
            scan = res.observation["scan"].ranges
            fin = np.isfinite(scan)
            assert np.array_equal(fin, np.isfinite(vs.last_ranges[i]))
            assert np.allclose(vs.last_ranges[i][fin], scan[fin], atol=1e-4)  # cast from the same delayed pose
            d, b = polar_goal(st.x, st.y, st.theta, *FAR_GOAL, c.goal_norm)  # goal from the true current pose
            assert obs[i, -2] == pytest.approx(d, abs=1e-5) and obs[i, -1] == pytest.approx(b, abs=1e-5)
            wl, wr = r.wheel_speeds(vs.wheel_v[i], vs.wheel_omega[i])
            max_wheel = max(max_wheel, abs(wl), abs(wr))
    # the realism layer really acted: the robots ended elsewhere than the ideal arcs take them
    assert np.all(np.hypot(*(vs.state[:, :2] - ideal.state[:, :2]).T) > 0.02)
    if r.max_wheel_speed is not None:
        assert max_wheel == pytest.approx(r.max_wheel_speed, abs=1e-9)  # the wheel-speed limit was reached


# -- delayed scan ---------------------------------------------------------------------------------
def test_scan_is_cast_from_the_pose_scan_delay_ago():
    rc = realism_for("p3dx").with_(scan_delay=0.2)  # longer than dt: reaches back two steps
    c = NavTaskConfig(n_beams=181, v_max=1.0, max_steps=1000)
    vs = VecSim(3, c, seed=0, scenes=[wall_scene()], realism=rc)
    starts = [(0.8, 3.0, 0.0), (1.3, 5.0, 0.0), (1.6, 7.0, 0.0)]
    for i, p in enumerate(starts):
        obs0 = vs.place(i, p, FAR_GOAL)
        assert vs.last_ranges[i, AHEAD] == pytest.approx(WALL_X - p[0], abs=1e-9)  # at start: the start pose
        assert obs0[AHEAD * c.n_bins // c.n_beams] == pytest.approx((WALL_X - p[0]) / c.max_range, abs=1e-6)
    xs = [vs.state[:, 0].copy()]
    front = 10  # the bin holding beam 90
    for k in range(1, 21):
        obs, _, term, _, _ = vs.step(np.tile([1.0, 0.0], (3, 1)))
        assert not term.any()
        xs.append(vs.state[:, 0].copy())
        if k >= 2:
            seen = vs.last_ranges[:, AHEAD]
            assert np.allclose(seen, WALL_X - xs[k - 2], atol=1e-6), k
            assert np.allclose(obs[:, front] * c.max_range, WALL_X - xs[k - 2], atol=1e-5)
            assert np.allclose(vs.scan_pose[:, 0], xs[k - 2], atol=1e-9)
    assert np.all(vs.state[:, 3] > 0.95)  # driving at ~1 m/s
    assert np.all(WALL_X - xs[-1] < seen - 0.18)  # the current pose is ~0.2 m closer than the scan says
    d, b = polar_goal(*vs.state[:, :3].T, *FAR_GOAL, c.goal_norm)  # the goal part is from the true pose
    assert np.allclose(obs[:, -2], d, atol=1e-6) and np.allclose(obs[:, -1], b, atol=1e-6)


# -- latency ----------------------------------------------------------------------------------------
def test_latency_holds_the_robot_until_the_command_arrives():
    scene = wall_scene()
    starts = [(1.5, 5.0, 0.3), (2.0, 8.0, -1.0)]
    full = np.tile([1.0, 0.0], (2, 1))
    late = VecSim(2, seed=0, scenes=[scene], realism=RealismConfig(command_latency=0.25, command_jitter=0.0))
    for i, p in enumerate(starts):
        late.place(i, p, FAR_GOAL)
    for k in range(2):
        late.step(full)
        assert np.array_equal(late.state[:, :3], np.array(starts)), k
        assert np.all(late.state[:, 3:] == 0.0) and np.all(late.wheel_v == 0.0)
        assert late.commands_in_flight.tolist() == [k + 1, k + 1]
    late.step(full)  # the first command acts from t = 0.25
    assert np.all(np.hypot(*(late.state[:, :2] - np.array(starts)[:, :2]).T) > 1e-4)
    assert np.all(late.wheel_v > 0.0)
    assert late.commands_in_flight.tolist() == [2, 2]
    prompt = VecSim(2, seed=0, scenes=[scene], realism=RealismConfig(command_latency=0.04, command_jitter=0.0))
    for i, p in enumerate(starts):
        prompt.place(i, p, FAR_GOAL)
    prompt.step(full)
    assert np.all(np.hypot(*(prompt.state[:, :2] - np.array(starts)[:, :2]).T) > 1e-4)


# -- determinism ------------------------------------------------------------------------------------
def _rollout(seed: int, realism: RealismConfig | None, n: int = 15):
    vs = VecSim(4, seed=seed, pool_size=2, max_steps=6, realism=realism)
    rng = np.random.default_rng(0)
    first = vs.reset()
    out = [first, vs.state.copy()]
    slips = [vs.slip.copy()] if realism is not None else []
    for _ in range(n):
        obs, rew, term, trunc, _ = vs.step(rng.uniform(-1, 1, (4, 2)))
        out += [obs, rew, term, trunc, vs.state.copy(), vs.wheel_v, vs.wheel_omega]
        if realism is not None:
            slips.append(vs.slip.copy())
    return out, slips, vs


def test_same_seed_same_trajectories_other_seed_other_slip():
    rc = realism_for("jackal")  # jitter, slip per episode and per substep all on
    a, sa, vs = _rollout(4, rc)
    b, sb, _ = _rollout(4, rc)
    d, sd, _ = _rollout(5, rc)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert all(np.array_equal(x, y) for x, y in zip(sa, sb, strict=True))
    assert not np.allclose(sa[0], sd[0])  # other seed: other floors
    assert len({tuple(s[0]) for s in sa}) > 1  # autoresets (max_steps=6) drew new slip
    assert not np.allclose(a[-3], d[-3])
    for part in ("slip_noise", "command_jitter"):  # each noise is really applied
        quiet, _, _ = _rollout(4, rc.with_(**{part: 0.0}))
        assert not np.allclose(a[-3], quiet[-3]), part
    ideal, _, _ = _rollout(4, None)
    assert np.array_equal(a[1], ideal[1])  # realism draws from its own stream: same starts and goals
    first = vs.reset(seed=4)
    assert np.array_equal(first, a[0]) and np.array_equal(vs.slip, sa[0])  # reset(seed) restarts both streams


# -- collision and autoreset --------------------------------------------------------------------------
@pytest.mark.parametrize("robot, yaw", [("p3dx", 0.0), ("jackal", math.radians(30.0))])
def test_collision_under_realism_rests_at_contact_and_autoreset_clears_the_queue(robot, yaw):
    rc = realism_for(robot).with_(command_latency=0.25)  # commands are in flight at the contact
    scene = wall_scene()
    c = NavTaskConfig(robot=robot, v_max=1.0, n_beams=181, max_steps=1000)
    vs = VecSim(1, c, seed=0, scenes=[scene], realism=rc)
    vs.place(0, (3.0, 5.0, yaw), FAR_GOAL)
    slip_before = vs.slip.copy()
    sim = Simulator(scene, c.robot_config, dt=c.dt)
    for _ in range(100):
        in_flight = vs.commands_in_flight[0]
        _, rew, term, trunc, info = vs.step(np.array([[1.0, 0.0]]))
        if term[0]:
            break
        assert not info["collision"][0]
    else:
        raise AssertionError("no collision")
    assert in_flight >= 2
    assert info["collision"][0] and not info["goal_reached"][0] and not trunc[0]
    assert rew[0] == c.r_collision
    x, y, th, v, w = info["final_state"][0]
    assert v == 0.0 and w == 0.0
    assert sim.collides(x, y, th) == -1  # no penetration
    assert sim.collides(x, y, th, margin=1e-3) == 1  # touching the wall
    if robot == "p3dx":
        assert x == pytest.approx(WALL_X - c.robot_config.radius, abs=1e-3)
    # the new episode: at rest, nothing in flight, history from its start, new floor
    assert vs.commands_in_flight.tolist() == [0]
    assert np.all(vs.wheel == 0.0) and np.all(vs.state[0, 3:] == 0.0) and vs.clock[0] == 0.0
    assert np.array_equal(vs.scan_pose[0], vs.state[0, :3])
    assert not np.array_equal(vs.slip, slip_before)
    start = vs.state[0, :3].copy()
    for _ in range(5):  # the old episode's full-speed commands must not arrive in this one
        _, _, term, _, _ = vs.step(np.array([[-1.0, 0.0]]))  # v = 0, ω = 0
        assert not term[0]
        assert np.array_equal(vs.state[0, :3], start)
        assert np.array_equal(vs.scan_pose[0], start)
        assert vs.wheel_v[0] == 0.0 and vs.wheel_omega[0] == 0.0


def test_autoreset_of_a_moving_robot_starts_the_new_episode_at_rest():
    rc = RealismConfig(command_latency=0.25, command_jitter=0.0)
    vs = VecSim(2, seed=0, scenes=[wall_scene()], max_steps=8, realism=rc)
    vs.place(0, (1.5, 5.0, 0.3), FAR_GOAL)
    vs.place(1, (2.0, 8.0, -1.0), FAR_GOAL)
    for _ in range(7):
        vs.step(np.tile([1.0, 0.5], (2, 1)))
    assert np.all(vs.wheel_v > 0.1) and np.all(vs.commands_in_flight == 2)
    _, _, term, trunc, info = vs.step(np.tile([1.0, 0.5], (2, 1)))  # truncated while driving
    assert trunc.all() and not term.any() and np.all(info["final_state"][:, 3] > 0.1)
    start = vs.state[:, :3].copy()
    assert np.all(vs.state[:, 3:] == 0.0) and np.all(vs.wheel == 0.0) and np.all(vs.commands_in_flight == 0)
    for _ in range(4):
        vs.step(np.tile([-1.0, 0.0], (2, 1)))  # v = 0, ω = 0: no motion left over from the last episode
        assert np.array_equal(vs.state[:, :3], start)


# -- API ----------------------------------------------------------------------------------------------
def test_nav_vec_env_passes_realism_through():
    rc = realism_for("p3dx")
    env = NavVecEnv(2, seed=0, pool_size=1, realism=rc)
    assert env.sim.realism is rc
    obs, _ = env.reset(seed=1)
    env.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.all(np.isfinite(rew))
    assert env.sim.clock.min() > 0.0
    assert NavVecEnv(2, seed=0, pool_size=1).sim.realism is None
    with pytest.raises(ConfigError):
        VecSim(2, seed=0, pool_size=1, realism={"command_latency": 0.1})
