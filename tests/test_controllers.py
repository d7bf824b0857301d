"""Local controllers: DWA (window, admissibility, scan hygiene, safety stops, closed loop), regulated pure
pursuit (L-shaped path, rotate to heading, collision stop) and the PID / wheel-speed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Controller, Goal, Observation, make_controller
from lidarnav.planning.dwa import DWA, DWAConfig, dynamic_window, scan_points_base
from lidarnav.planning.dwa_kernels import _polyline_distance
from lidarnav.planning.pid import PID, FirstOrderMotors, WheelPIDController, step_response
from lidarnav.planning.pure_pursuit import RegulatedPurePursuit, RegulatedPurePursuitConfig, carrot_on_path
from lidarnav.robot import Command, preset
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import LaserScan, Lidar2D
from lidarnav.sim.simulator import Simulator
from lidarnav.world import generators
from lidarnav.world.scene import Scene, Solid

ANGLES = (-np.pi + np.arange(360) * (2 * np.pi / 360)).astype(np.float32)


# -- helpers ----------------------------------------------------------------------------------
def room(obstacle: bool = False, wall_at: float | None = None) -> Scene:
    """An 8 x 6 m walled room; optionally a 0.8 x 1.2 m box in the middle of the start-goal line, or a
    wall across the whole room at x = wall_at."""
    sc = Scene(bounds=(0.0, 0.0, 8.0, 6.0), name="room")
    for r in ((0, 0, 8, 0.1), (0, 5.9, 8, 6), (0, 0, 0.1, 6), (7.9, 0, 8, 6)):
        sc.add(Solid.rect(*r))
    if obstacle:
        sc.add(Solid.box(4.0, 3.0, 0.8, 1.2, material="obstacle"))
    if wall_at is not None:
        sc.add(Solid.rect(wall_at, 0.0, wall_at + 0.2, 6.0))
    return sc


def scan_of(ranges) -> LaserScan:
    return LaserScan(np.asarray(ranges, dtype=np.float32), ANGLES, 0.05, 12.0)


def wall_scan(distance: float) -> LaserScan:
    """A 360-beam scan of an infinite wall x = distance in the LiDAR frame (inf elsewhere)."""
    c = np.cos(ANGLES.astype(float))
    r = np.where(c > 1e-3, distance / np.maximum(c, 1e-3), np.inf)
    r[r > 12.0] = np.inf
    return scan_of(r)


def drive(ctrl, scene, start, goal: Goal, limit: float = 40.0, path=None, lidar_z: float = 0.2, dt: float = 0.1):
    """Closed loop in the Simulator with a 360-beam 2D LiDAR at the base origin; returns (sim, result, infos)."""
    lidar = Lidar2D(n_beams=360, max_range=8.0, mount=Mount(0.0, 0.0, lidar_z, 0.0))
    sim = Simulator(scene, "p3dx", {"lidar": lidar}, dt=dt)
    ob = sim.reset(start, (goal.x, goal.y))
    ctrl.reset()
    infos = []
    res = None
    for _ in range(int(round(limit / dt))):
        st = sim.state
        obs = Observation(st.t, (st.x, st.y, st.theta), (st.v, st.omega), ob["lidar"], 0.0, (0.0, 0.0, 0.0), path)
        cmd = ctrl.act(obs, goal)
        assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
        infos.append(dict(ctrl.last_info))
        res = sim.step(cmd)
        ob = res.observation
        if res.done:
            break
    return sim, res, infos


# -- registry and configuration ---------------------------------------------------------------
def test_registry_builds_every_controller():
    dwa = make_controller("dwa", robot="p3dx", max_vel_x=0.8)
    pp = make_controller("pure-pursuit", robot="turtlebot3")
    wheel = make_controller("pid-wheel", robot="p3dx", inner="dwa")
    assert isinstance(dwa, DWA) and isinstance(pp, RegulatedPurePursuit) and isinstance(wheel, WheelPIDController)
    for c in (dwa, pp, wheel):
        assert isinstance(c, Controller)
    assert dwa.config.max_vel_x == 0.8
    assert dwa.config.max_vel_theta == preset("p3dx").max_omega  # filled from the robot
    assert pp.config.max_angular_vel == preset("turtlebot3").max_omega
    with pytest.raises(ConfigError, match="unknown"):
        make_controller("no-such-controller")


def test_configs_from_dict_and_yaml(tmp_path):
    cfg = DWAConfig.from_dict({"max_rot_vel": 1.5, "acc_lim_th": 2.0, "vx_samples": 10, "alpha": 0.7})
    assert (cfg.max_vel_theta, cfg.acc_lim_theta, cfg.vx_samples, cfg.heading_bias) == (1.5, 2.0, 10, 0.7)
    with pytest.raises(ConfigError, match="unknown parameter"):
        DWAConfig.from_dict({"max_vel_xx": 1.0})
    with pytest.raises(ConfigError, match="sim_time"):
        DWAConfig(sim_time=-1.0)
    with pytest.raises(ConfigError, match="vx_samples"):
        DWAConfig(vx_samples=0)
    y = tmp_path / "dwa.yaml"
    y.write_text("DWAPlannerROS:\n  max_vel_x: 0.7\n  sim_time: 2.0\n  vth_samples: 12\n")
    d = DWA(y, robot="p3dx")
    assert (d.config.max_vel_x, d.config.sim_time, d.config.vth_samples) == (0.7, 2.0, 12)
    assert d.samples((0.0, 0.0)).shape == (20 * 12, 2)
    p = tmp_path / "rpp.yaml"
    p.write_text("desired_linear_vel: 0.3\nlookahead_time: 2.0\n")
    rpp = RegulatedPurePursuitConfig.from_yaml(p)
    assert rpp.desired_linear_vel == 0.3 and rpp.lookahead_time == 2.0
    assert DWAConfig.from_dict(DWAConfig().to_dict()) == DWAConfig()


# -- DWA pieces -------------------------------------------------------------------------------
@pytest.mark.parametrize("twist", [(0.0, 0.0), (0.5, 0.3), (1.2, -2.6), (-0.1, 1.0), (5.0, 9.0)])
def test_dynamic_window_respects_acceleration_limits(twist):
    d = DWA(robot="p3dx", min_vel_x=-0.3)
    c = d.config
    dt = 1.0 / c.controller_frequency
    S = d.samples(twist)
    assert S.shape == (c.vx_samples * c.vth_samples, 2)
    v0 = min(max(twist[0], c.min_vel_x), c.max_vel_x)
    w0 = min(max(twist[1], -c.max_vel_theta), c.max_vel_theta)
    eps = 1e-12
    assert np.all(np.abs(S[:, 0] - v0) <= c.acc_lim_x * dt + eps)  # eq. 8
    assert np.all(np.abs(S[:, 1] - w0) <= c.acc_lim_theta * dt + eps)
    assert np.all((S[:, 0] >= c.min_vel_x - eps) & (S[:, 0] <= c.max_vel_x + eps))  # eq. 7
    assert np.all(np.abs(S[:, 1]) <= c.max_vel_theta + eps)
    v_lo, v_hi, w_lo, w_hi = dynamic_window(c, *twist)
    assert S[:, 0].min() == pytest.approx(v_lo) and S[:, 0].max() == pytest.approx(v_hi)
    assert S[:, 1].min() == pytest.approx(w_lo) and S[:, 1].max() == pytest.approx(w_hi)
    if w_lo <= 0.0 <= w_hi:
        assert np.any(S[:, 1] == 0.0)  # driving straight is always one of the samples


def test_dwa_command_stays_in_the_window():
    d = DWA(robot="p3dx")
    goal = Goal(5.0, 0.0)
    for twist in [(0.0, 0.0), (0.8, 0.5), (1.2, 0.0)]:
        cmd = d.act(Observation(0.0, (0.0, 0.0, 0.0), twist, wall_scan(11.0)), goal)
        v_lo, v_hi, w_lo, w_hi = d.last_info["window"]
        assert v_lo - 1e-12 <= cmd.v <= v_hi + 1e-12 and w_lo - 1e-12 <= cmd.omega <= w_hi + 1e-12
    assert d.last_info["mode"] == "dwa" and d.last_info["n_admissible"] == 400


@pytest.mark.parametrize("reject", [True, False])
@pytest.mark.parametrize("distance", [0.5, 0.8, 1.2, 2.0])
@pytest.mark.parametrize("v0", [0.3, 0.8, 1.2])
def test_admissible_velocities_can_stop_before_a_wall_ahead(distance, v0, reject):
    """Every admissible (v, ω) (so the chosen one) can brake to a stop on its arc before touching a wall
    across the robot's way: |v|·Δt + v²/(2a) <= free arc length, hence v <= sqrt(2·dist·a) (eq. 9)."""
    d = DWA(robot="p3dx", reject_collisions=reject)
    c = d.config
    r_c = c.footprint_radius + c.footprint_padding
    ev = d.evaluate(scan_points_base(wall_scan(distance)), (v0, 0.0), (10.0, 0.0))
    S, adm = ev["samples"], ev["admissible"]
    # free arc length to the wall x = distance - r_c, exactly, on a fine time grid
    t = np.linspace(0.0, 20.0, 20001)
    for (v, w), ok in zip(S, adm, strict=True):
        if not ok or v <= 0:
            continue
        a = w * t
        x = v * t * np.sinc(a / np.pi)
        touch = np.nonzero(x >= distance - r_c)[0]
        if touch.size == 0:
            continue  # this arc never reaches the wall
        s_free = v * t[touch[0]]
        assert v * c.period + v * v / (2 * c.acc_lim_x) <= s_free + 0.02, (v, w, s_free)
        assert v <= math.sqrt(2 * s_free * c.acc_lim_x) + 1e-9
    if adm.any():
        k = int(np.argmax(ev["score"]))
        assert adm[k]


def test_dwa_never_hits_a_wall_across_the_room():
    """The goal lies behind a wall spanning the room: DWA must never touch it (it may stop or turn)."""
    sim, res, infos = drive(DWA(robot="p3dx"), room(wall_at=5.0), (1.0, 3.0, 0.0), Goal(7.0, 3.0), limit=20.0)
    assert not res.collided
    tr = sim.trajectory
    assert tr[:, 1].max() < 5.0 - sim.robot.radius
    assert any(i.get("mode") == "dwa" for i in infos)


@pytest.mark.parametrize("behavior", ["rotate", "stop"])
def test_no_admissible_velocity_recovers_and_says_why(behavior):
    """At full speed 0.5 m from a wall, every pair in the window hits it before it can stop."""
    d = DWA(robot="p3dx", recovery_behavior=behavior)
    goal = Goal(5.0, 1.0)
    cmd = d.act(Observation(0.0, (0.0, 0.0, 0.0), (1.2, 0.0), wall_scan(0.5)), goal)
    info = d.last_info
    assert info["n_admissible"] == 0 and info["mode"] == "recovery"
    assert "no admissible" in info["reason"] and info["recovery"] == behavior
    assert cmd.v == 0.0
    if behavior == "rotate":
        assert cmd.omega != 0.0 and abs(cmd.omega) <= d.config.acc_lim_theta * d.config.period + 1e-12
    else:
        assert cmd == Command(0.0, 0.0)


@pytest.mark.parametrize("params", [{"use_navigation_function": False}, {"normalize": True}])
def test_dwa_variants_cross_the_open_room(params):
    sim, res, _ = drive(DWA(robot="p3dx", **params), room(), (1.0, 3.0, 0.0), Goal(7.0, 3.0), limit=15.0)
    assert res.reached_goal and not res.collided


@pytest.mark.parametrize(
    "ranges",
    [
        np.full(360, np.nan),
        np.full(360, np.inf),
        np.where(np.arange(360) % 2 == 0, np.nan, 1.0),
        np.where(np.arange(360) % 3 == 0, np.inf, np.where(np.arange(360) % 3 == 1, np.nan, 0.9)),
        np.where(np.arange(360) % 5 == 0, -np.inf, 2.0),
        np.full(360, 0.01),  # below range_min: dropped
    ],
)
def test_nan_and_inf_readings_never_reach_the_score(ranges):
    scan = scan_of(ranges)
    pts = scan_points_base(scan, (0.1, -0.05, 0.3))
    assert np.isfinite(pts).all()
    r = np.asarray(ranges, dtype=float)
    assert pts.shape[0] == int((np.isfinite(r) & (r >= 0.05) & (r < 12.0)).sum())
    for ctrl in (DWA(robot="p3dx"), RegulatedPurePursuit(robot="p3dx")):
        obs = Observation(0.0, (0.0, 0.0, 0.0), (0.3, 0.1), scan, 0.0, (0.1, -0.05, 0.3), np.array([[0, 0], [3, 0]]))
        cmd = ctrl.act(obs, Goal(3.0, 0.0))
        assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
    d = DWA(robot="p3dx")
    d.act(Observation(0.0, (0.0, 0.0, 0.0), (0.3, 0.1), scan), Goal(3.0, 0.0))
    assert np.all(np.isfinite(d.last_scores[d.last_scores > -np.inf]))


def test_nan_twist_and_nan_angles_give_finite_commands():
    angles = ANGLES.copy()
    angles[::7] = np.nan
    scan = LaserScan(np.full(360, 1.5, np.float32), angles, 0.05, 12.0)
    d = DWA(robot="p3dx")
    cmd = d.act(Observation(0.0, (0.0, 0.0, 0.0), (math.nan, math.inf), scan), Goal(3.0, 0.0))
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
    assert d.last_info["n_points"] <= 360 - len(range(0, 360, 7))


@pytest.mark.parametrize("name", ["dwa", "pure-pursuit"])
def test_missing_or_stale_scan_stops(name):
    ctrl = make_controller(name, robot="p3dx")
    goal = Goal(3.0, 0.0)
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    ok = ctrl.act(Observation(0.0, (0.0, 0.0, 0.0), (0.5, 0.0), wall_scan(5.0), 0.05, path=path), goal)
    assert ok.v > 0.0 and "stopped" not in ctrl.last_info
    cases = [
        (Observation(0.1, (0.0, 0.0, 0.0), (0.5, 0.0), None, 0.0, path=path), "no scan"),
        (Observation(0.2, (0.0, 0.0, 0.0), (0.5, 0.0), wall_scan(5.0), 1.0, path=path), "stale"),
        (Observation(0.3, (0.0, 0.0, 0.0), (0.5, 0.0), wall_scan(5.0), math.nan, path=path), "stale"),
        (Observation(0.4, (math.nan, 0.0, 0.0), (0.5, 0.0), wall_scan(5.0), 0.0, path=path), "pose"),
    ]
    for obs, why in cases:
        assert ctrl.act(obs, goal) == Command(0.0, 0.0)
        assert why in ctrl.last_info["stopped"]


@pytest.mark.parametrize("name", ["dwa", "pure-pursuit"])
def test_goal_reached_turns_to_the_goal_yaw_then_stops(name):
    ctrl = make_controller(name, robot="p3dx")
    goal = Goal(1.0, 1.0, yaw=math.pi / 2, yaw_tolerance=0.05)
    scan = wall_scan(5.0)
    cmd = ctrl.act(Observation(0.0, (1.05, 0.95, 0.0), (0.0, 0.0), scan), goal)
    assert cmd.v == 0.0 and cmd.omega > 0.0 and ctrl.last_info["mode"] == "rotate_to_goal"
    # latched: a small drift out of the tolerance does not restart the approach
    cmd = ctrl.act(Observation(0.1, (1.2, 1.0, 1.0), (0.0, cmd.omega), scan), goal)
    assert cmd.v == 0.0 and cmd.omega > 0.0
    cmd = ctrl.act(Observation(0.2, (1.05, 0.95, math.pi / 2 - 0.01), (0.0, 0.2), scan), goal)
    assert cmd == Command(0.0, 0.0)
    if name == "dwa":  # stopped goal check: in tolerance but still turning at 0.2 rad/s is not reached yet
        assert ctrl.last_info["mode"] == "stopping" and not ctrl.last_info["goal_reached"]
    cmd = ctrl.act(Observation(0.3, (1.05, 0.95, math.pi / 2 - 0.01), (0.0, 0.0), scan), goal)
    assert cmd == Command(0.0, 0.0) and ctrl.last_info["goal_reached"]
    ctrl.reset()
    cmd = ctrl.act(Observation(0.0, (1.0, 1.0, 2.0), (0.0, 0.0), scan), Goal(1.0, 1.1))  # no yaw: just stop
    assert cmd == Command(0.0, 0.0)


def test_lidar_mount_moves_the_points():
    scan = scan_of(np.where(np.abs(ANGLES) < 1e-6, 2.0, np.inf))
    assert scan_points_base(scan, (0.0, 0.0, 0.0)) == pytest.approx(np.array([[2.0, 0.0]]))
    assert scan_points_base(scan, (-0.1, 0.2, math.pi / 2)) == pytest.approx(np.array([[-0.1, 2.2]]))


def test_dwa_step_is_deterministic_and_within_limits():
    """Its time is measured by benchmarks/bench_controllers.py and bench_budgets.py (a speed goal is not a test)."""
    d = DWA(robot="p3dx")
    rng = np.random.default_rng(0)
    scan = scan_of(rng.uniform(0.6, 4.0, 360))
    obs = Observation(0.0, (0.0, 0.0, 0.0), (0.8, 0.2), scan)
    goal = Goal(6.0, 1.0)
    a, b = d.act(obs, goal), d.act(obs, goal)
    assert (a.v, a.omega) == (b.v, b.omega)
    r = preset("p3dx")
    assert -r.max_v - 1e-9 <= a.v <= r.max_v + 1e-9 and abs(a.omega) <= r.max_omega + 1e-9


# -- DWA closed loop --------------------------------------------------------------------------
def test_dwa_crosses_an_open_room():
    sim, res, infos = drive(DWA(robot="p3dx"), room(), (1.0, 3.0, 0.0), Goal(7.0, 3.0), limit=15.0)
    assert res.reached_goal and not res.collided
    assert res.t < 10.0


def test_dwa_drives_around_a_single_obstacle():
    sim, res, infos = drive(DWA(robot="p3dx"), room(obstacle=True), (1.0, 3.0, 0.0), Goal(7.0, 3.0), limit=25.0)
    assert res.reached_goal and not res.collided
    assert res.t < 20.0
    assert np.abs(sim.trajectory[:, 2] - 3.0).max() > 0.6  # it went around, not through


def test_dwa_follows_a_local_goal_on_the_path():
    """With a global path around the obstacle, the targets are points on it ahead of the robot."""
    path = np.array([[1.0, 3.0], [2.5, 3.0], [3.2, 4.5], [4.8, 4.5], [5.5, 3.0], [7.0, 3.0]])
    sim, res, infos = drive(
        DWA(robot="p3dx"), room(obstacle=True), (1.0, 3.0, 0.0), Goal(7.0, 3.0), limit=25.0, path=path
    )
    assert res.reached_goal and not res.collided
    targets = np.array([i["target"] for i in infos if "target" in i])
    assert _polyline_distance(targets[:, 0], targets[:, 1], path).max() < 1e-6
    assert sim.trajectory[:, 2].max() > 3.8  # it took the path's (northern) side


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_dwa_reaches_the_goal_in_a_cluttered_world(seed):
    # a 2D LiDAR sees only what spans its height: no 0.1-0.3 m "low" obstacles here
    sc = generators.generate("cluttered", seed, low_fraction=0.0)
    start = (*sc.start.center, sc.start_yaw or 0.0)
    sim, res, infos = drive(DWA(robot="p3dx"), sc, start, Goal(*sc.goal.center), limit=40.0)
    assert res.reached_goal and not res.collided, (seed, sim.goal_distance(), infos[-1])
    assert res.t < 30.0


# -- pure pursuit -----------------------------------------------------------------------------
L_PATH = np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 5.0]])


@pytest.mark.parametrize("dense", [False, True])
def test_pure_pursuit_follows_an_l_shaped_path(dense):
    path = L_PATH
    if dense:
        path = np.vstack([np.linspace(L_PATH[i], L_PATH[i + 1], 100, endpoint=False) for i in range(2)] + [L_PATH[-1:]])
    sim, res, infos = drive(RegulatedPurePursuit(robot="p3dx"), room(), (1.0, 1.0, 0.0), Goal(6.0, 5.0), 40.0, path)
    assert res.reached_goal and not res.collided
    tr = sim.trajectory
    xte = _polyline_distance(tr[:, 1], tr[:, 2], L_PATH)
    assert xte.max() < 0.15
    assert np.sqrt(np.mean(xte**2)) < 0.05
    assert tr[:, 4].max() <= 0.5 + 1e-9  # desired_linear_vel
    assert any(i.get("curvature", 0.0) > 0.5 and i["v_regulated"] < 0.5 for i in infos)  # slowed for the turn


def test_pure_pursuit_rotates_to_heading_when_the_path_turns_behind():
    pp = RegulatedPurePursuit(robot="p3dx")
    path = np.array([[0.0, 0.0], [-3.0, 0.0]])
    cmd = pp.act(Observation(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), wall_scan(5.0), path=path), Goal(-3.0, 0.0))
    assert cmd.v == 0.0 and abs(cmd.omega) > 0.0 and pp.last_info["mode"] == "rotate_to_heading"


def test_pure_pursuit_stops_before_an_obstacle_on_the_path():
    pp = RegulatedPurePursuit(robot="p3dx")
    path = np.array([[0.0, 0.0], [4.0, 0.0]])
    cmd = pp.act(Observation(0.0, (0.0, 0.0, 0.0), (0.5, 0.0), wall_scan(0.6), path=path), Goal(4.0, 0.0))
    assert cmd == Command(0.0, 0.0) and "collision ahead" in pp.last_info["stopped"]
    pp.reset()
    cmd = pp.act(Observation(0.0, (0.0, 0.0, 0.0), (0.5, 0.0), wall_scan(0.8), path=path), Goal(4.0, 0.0))
    assert 0.0 < cmd.v < 0.5  # free, but slowed by proximity to the wall


def test_carrot_on_path_interpolates():
    p, seg = carrot_on_path(L_PATH, 0, 5.5, 1.0, 1.0)
    assert seg == 1 and p == pytest.approx([6.0, 1.0 + math.sqrt(0.75)])
    p, seg = carrot_on_path(L_PATH, 1, 6.0, 4.8, 1.0)  # from the closest segment on
    assert p == pytest.approx(L_PATH[-1])


# -- PID --------------------------------------------------------------------------------------
def _overshoot_and_settling(t, y, target=1.0, band=0.02):
    out = np.nonzero(np.abs(y - target) > band * abs(target))[0]
    settle = t[out[-1] + 1] if out.size and out[-1] + 1 < t.size else (0.0 if not out.size else math.inf)
    return (y.max() - target) / target, settle


def test_pid_step_response_converges_without_large_overshoot():
    tau = 0.2
    for gains in (dict(kp=2.0, ki=10.0), dict(kp=3.0, ki=12.0, kd=0.05, derivative_filter_tau=0.01)):
        t, y = step_response(PID(**gains), tau, dt=0.005, duration=3.0)
        overshoot, settle = _overshoot_and_settling(t, y)
        assert overshoot < 0.05 and settle < 1.0 and abs(y[-1] - 1.0) < 1e-3


def test_pid_anti_windup_limits_overshoot_under_saturation():
    sat = dict(kp=2.0, ki=20.0, output_min=-1.2, output_max=1.2)
    t, y_aw = step_response(PID(**sat), 0.3, duration=4.0)
    t, y_wind = step_response(PID(**sat, anti_windup=False), 0.3, duration=4.0)
    ov_aw, settle_aw = _overshoot_and_settling(t, y_aw)
    ov_wind, _ = _overshoot_and_settling(t, y_wind)
    assert ov_aw < 0.05 < ov_wind
    assert settle_aw < 2.0


def test_pid_clamps_and_derivative_on_measurement():
    pid = PID(kp=1.0, ki=100.0, integral_limit=0.5)
    for _ in range(100):
        pid.update(10.0, 0.0, 0.1)
    assert pid.integral == pytest.approx(0.5)
    pid = PID(kp=1.0, output_min=-2.0, output_max=2.0)
    assert pid.update(10.0, 0.0, 0.1) == 2.0 and pid.update(-10.0, 0.0, 0.1) == -2.0
    on_meas, on_err = PID(kp=1.0, kd=1.0), PID(kp=1.0, kd=1.0, derivative_on_measurement=False)
    for p in (on_meas, on_err):
        p.update(0.0, 0.0, 0.01)
    assert on_meas.update(1.0, 0.0, 0.01) == pytest.approx(1.0)  # no kick from the setpoint step
    assert on_err.update(1.0, 0.0, 0.01) == pytest.approx(101.0)
    assert math.isfinite(on_meas.update(1.0, math.nan, 0.01))
    with pytest.raises(ConfigError):
        PID(kp=-1.0)


def test_wheel_pid_tracks_a_twist_through_lagged_motors():
    robot = preset("p3dx")
    target = (0.6, 0.8)
    dt = 0.02

    def run(loop: bool):
        ctrl = WheelPIDController(robot="p3dx")
        motors = FirstOrderMotors(tau=0.15, gain=0.8)  # slow motors that reach only 80 % of their command
        out = []
        for _ in range(int(3.0 / dt)):
            if loop:
                v, w = ctrl.update(target, motors.speeds, dt)
            else:
                v, w = target
            motors.step(robot.wheel_speeds(v, w), dt)
            out.append(robot.twist_from_wheels(*motors.speeds))
        return np.array(out)

    closed, open_ = run(True), run(False)
    t = dt * np.arange(1, closed.shape[0] + 1)
    for k, tgt in enumerate(target):
        overshoot, settle = _overshoot_and_settling(t, closed[:, k], tgt, band=0.02)
        assert overshoot < 0.10 and settle < 1.5
        assert abs(closed[-1, k] - tgt) < 0.005 * tgt
        assert abs(open_[-1, k] - tgt) > 0.15 * tgt  # without the loop the gain error stays


def test_wheel_pid_as_a_controller():
    ctrl = WheelPIDController(robot="p3dx")
    obs = Observation(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), extra={"target_twist": (0.5, 0.0), "wheel_speeds": (0, 0)})
    cmd = ctrl.act(obs, Goal(3.0, 0.0))
    assert cmd.v > 0.5 and abs(cmd.omega) < 1e-9  # feed-forward plus a push against the error
    wrapped = make_controller("pid-wheel", robot="p3dx", inner="dwa")
    stop = wrapped.act(Observation(0.0, (0.0, 0.0, 0.0), (0.3, 0.0), None), Goal(3.0, 0.0))
    assert stop == Command(0.0, 0.0) and "no scan" in wrapped.last_info["stopped"]
    moving = wrapped.act(Observation(0.1, (0.0, 0.0, 0.0), (0.3, 0.0), wall_scan(6.0)), Goal(3.0, 0.0))
    assert moving.v > 0.0
    with pytest.raises(ConfigError):
        WheelPIDController(robot="p3dx").act(Observation(0.0, (0.0, 0.0, 0.0)), Goal(1.0, 0.0))
