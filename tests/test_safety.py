"""The collision monitor (lidarnav.navigation.safety): polygons, approach, fail-safe, memory, closed loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.safety import CollisionMonitor, CollisionMonitorConfig, PolygonConfig, Source
from lidarnav.robot import Command, preset
from lidarnav.sensors import Lidar2D, Mount
from lidarnav.sim.faults import fault
from lidarnav.sim.realism import realism_config
from lidarnav.sim.simulator import Simulator
from lidarnav.world.scene import Scene, Solid

P3DX = preset("p3dx")
JACKAL = preset("jackal")


def _wall(x: float, n: int = 60, y0: float = -1.0, y1: float = 1.0) -> Source:
    ys = np.linspace(y0, y1, n)
    return Source("scan", np.column_stack([np.full(n, x), ys]), 0.0, 360)


def _mon(robot=P3DX, **kw) -> CollisionMonitor:
    """A monitor with the back-up recovery off unless asked (the tests of the zones hold a robot for long)."""
    return CollisionMonitor(robot, CollisionMonitorConfig(**{"recovery_after": 0.0, **kw}))


def test_stop_ahead_but_free_to_back_away_and_turn():
    m = _mon()
    src = [_wall(P3DX.radius + 0.06)]
    assert m.filter(0.0, Command(0.4, 0.0), src) == Command(0.0, 0.0)
    assert m.stats["stop"] >= 1
    back = m.filter(0.0, Command(-0.2, 0.0), src)
    assert back == Command(-0.2, 0.0)
    turn = m.filter(0.0, Command(0.3, 0.8), src)
    assert turn == Command(0.0, 0.8)  # a circle turning in place touches nothing
    assert m.stats["rotation"] >= 1


def test_rectangle_robot_not_allowed_to_swing_its_corner_into_a_wall():
    m = _mon(JACKAL)
    # a wall along the robot's left side, 3 cm from its flank, within the corner's swing
    n = 80
    src = [Source("scan", np.column_stack([np.linspace(-0.4, 0.4, n), np.full(n, 0.5 * JACKAL.width + 0.03)]),
                  0.0, 360)]
    out = m.filter(0.0, Command(0.0, 1.0), src)
    assert abs(out.omega) < 1.0


@pytest.mark.parametrize("d", [0.5, 0.7])
def test_slowdown_zone_and_approach_scale_with_distance(d):
    m = _mon()
    out = m.filter(0.0, Command(0.5, 0.0), [_wall(d)])
    assert 0.0 < out.v < 0.5
    far = _mon().filter(0.0, Command(0.5, 0.0), [_wall(3.5)])
    assert far == Command(0.5, 0.0)


def test_approach_slower_when_closer():
    cfg = CollisionMonitorConfig(polygons=(PolygonConfig("A", "approach", footprint_padding=0.05),))
    vs = [CollisionMonitor(P3DX, cfg).filter(0.0, Command(0.5, 0.0), [_wall(x)]).v for x in (0.9, 0.7, 0.5, 0.35)]
    assert all(a > b for a, b in zip(vs, vs[1:], strict=False)), vs
    assert vs[0] == 0.5


@pytest.mark.parametrize(
    "src,why",
    [
        (None, "missing"),
        (Source("scan", np.zeros((0, 2)), 0.0, 0), "no returns (black-out)"),
        (Source("scan", np.array([[3.0, 0.0]]), -1.0, 360), "stale (frozen driver)"),
    ],
)
def test_failsafe_stops(src, why):
    m = _mon()
    assert m.filter(0.0, Command(0.3, 0.2), [src]) == Command(0.0, 0.0), why
    assert m.stats["failsafe"] == 1


def test_points_inside_footprint_are_dropped_and_nan_ignored():
    m = _mon()
    pts = np.array([[0.0, 0.0], [0.05, 0.02], [np.nan, 0.3], [np.inf, 1.0]])
    assert m.filter(0.0, Command(0.3, 0.0), [Source("scan", pts, 0.0, 360)]) == Command(0.3, 0.0)


def test_base_shift_correction_moves_old_points_closer():
    m = _mon(source_timeout=1.0)
    src = [Source("scan", np.array([[1.0, 0.0]] * 5), 0.0, 360)]
    now, _ = m._points_now(0.5, src, (0.4, 0.0))
    np.testing.assert_allclose(now[0], [0.8, 0.0], atol=1e-9)


def test_memory_keeps_what_left_the_field_of_view():
    m = _mon()
    # step 1: a low box seen 1.0 m ahead; step 2 (0.7 m driven): the sensor no longer sees it
    m.filter(0.0, Command(0.0, 0.0), [_wall(1.0, y0=-0.2, y1=0.2)], odom_pose=(0.0, 0.0, 0.0))
    out = m.filter(0.1, Command(0.4, 0.0), [Source("scan", np.array([[5.0, 3.0]] * 20), 0.1, 360)],
                   odom_pose=(0.7, 0.0, 0.0))
    assert out == Command(0.0, 0.0)
    forget = _mon(point_memory=0.0)
    forget.filter(0.0, Command(0.0, 0.0), [_wall(1.0, y0=-0.2, y1=0.2)], odom_pose=(0.0, 0.0, 0.0))
    assert forget.filter(0.1, Command(0.4, 0.0), [Source("scan", np.array([[5.0, 3.0]] * 20), 0.1, 360)],
                         odom_pose=(0.7, 0.0, 0.0)) == Command(0.4, 0.0)


def test_memory_in_both_frames_keeps_an_obstacle_where_either_frame_puts_it():
    """memory_frames "both" (session 22's collision: a drifting estimate moved a remembered glass wall): a wall
    seen once, then the two frames disagree by 0.5 m about where the robot went; with one memory in the estimate's
    frame the wall has moved out of the way, with both it still stops the robot."""
    wall = [_wall(1.0, y0=-0.2, y1=0.2)]
    blind = [Source("scan", np.array([[5.0, 3.0]] * 20), 0.1, 360)]
    one, both = _mon(memory_frames="one"), _mon(memory_frames="both")
    for m in (one, both):
        m.filter(0.0, Command(0.0, 0.0), wall, odom_pose=(0.0, 0.0, 0.0), odom_pose2=(0.0, 0.0, 0.0))
    # 0.7 m driven: the wheels put the wall 0.3 m ahead; the estimate says the robot also slid 0.6 m sideways, so
    # in its frame the wall is off to the side
    args = (0.1, Command(0.4, 0.0), blind)
    assert one.filter(*args, odom_pose=(0.7, 0.6, 0.0), odom_pose2=(0.7, 0.0, 0.0)) == Command(0.4, 0.0)
    assert both.filter(*args, odom_pose=(0.7, 0.6, 0.0), odom_pose2=(0.7, 0.0, 0.0)) == Command(0.0, 0.0)
    # frames that agree count a point once: the same verdicts as one memory
    a, b = _mon(memory_frames="one"), _mon(memory_frames="both")
    for m in (a, b):
        m.filter(0.0, Command(0.0, 0.0), wall, odom_pose=(0.0, 0.0, 0.0), odom_pose2=(0.0, 0.0, 0.0))
    for x in (0.3, 0.7):
        assert a.filter(*args, odom_pose=(x, 0.0, 0.0)) == b.filter(*args, odom_pose=(x, 0.0, 0.0),
                                                                     odom_pose2=(x, 0.0, 0.0))
    assert b.stats == a.stats
    # ... and judge the very same points (dense clutter puts points near every cell's edges: none is dropped)
    seen = {}
    for name, m in (("one", _mon(memory_frames="one")), ("both", _mon(memory_frames="both"))):
        judge, seen[name] = m._judge, []
        m._judge = lambda cmd, pts, *r, _j=judge, _s=seen[name]: (_s.append(pts.copy()), _j(cmd, pts, *r))[1]
        for k, x in enumerate((0.0, 0.1, 0.2)):
            pts = np.random.default_rng(k).uniform((1.2, -0.3), (1.5, 0.3), (300, 2)) - (x, 0.0)  # clutter
            dense = dataclasses.replace(_wall(1.0), points=pts, stamp=0.1 * k)
            m.filter(0.1 * k, Command(0.2, 0.0), [dense], odom_pose=(x, 0.0, 0.0), odom_pose2=(x, 0.0, 0.0))
    assert len(seen["one"]) == 3 and all(np.array_equal(p, q) for p, q in zip(seen["one"], seen["both"], strict=True))
    assert CollisionMonitorConfig().memory_frames == "degraded"  # the default since session 23 (dev seed 800)
    with pytest.raises(ConfigError, match="memory_frames must be one, both or degraded"):
        CollisionMonitorConfig(memory_frames="three")


def test_memory_frames_degraded_counts_the_second_frame_only_while_few_returns_come_back():
    """memory_frames "degraded": the same geometry as above; with a scan that returns 20 of 360 rays (degraded:
    the estimate matches on little) the wheels' frame holds the wall and stops the robot, with every ray back the
    estimate's frame alone judges (as one memory: the wheels may be the ones slipping)."""
    wall = [_wall(1.0, y0=-0.2, y1=0.2)]
    few = [Source("scan", np.array([[5.0, 3.0]] * 20), 0.1, 20, rays=360)]
    many = [Source("scan", np.array([[5.0, 3.0]] * 20), 0.1, 360, rays=360)]
    verdicts = {}
    for mode in ("one", "degraded"):
        for name, src in (("few", few), ("many", many)):
            m = _mon(memory_frames=mode)
            m.filter(0.0, Command(0.0, 0.0), wall, odom_pose=(0.0, 0.0, 0.0), odom_pose2=(0.0, 0.0, 0.0))
            verdicts[mode, name] = m.filter(0.1, Command(0.4, 0.0), src, odom_pose=(0.7, 0.6, 0.0),
                                            odom_pose2=(0.7, 0.0, 0.0))
    assert verdicts["degraded", "few"] == Command(0.0, 0.0)
    assert verdicts["one", "few"].v > 0.0  # degraded mode only slows it: the wall is out of the way in its frame
    assert verdicts["degraded", "many"] == verdicts["one", "many"] == Command(0.4, 0.0)


@pytest.mark.parametrize("v", [0.3, 0.1, 0.015])
def test_no_creeping_into_a_point_already_within_the_approach_padding(v):
    """Seed 800's two lidar_blackout contacts: a learned controller crept at 1.6 cm/s into a desk corner that the
    sparse returns put 2 cm from the footprint; the approach rule's "brought closer by the first step" missed a
    motion that slow (under 1 mm per step). Now a point within the padding that the first
    ``approach_check_travel`` of motion brings closer stops the robot at any speed (the old rule, travel 0: only
    where one 0.05 s step brings it 1 mm closer; from 0.3 m/s the two agree); backing away passes."""
    a = np.linspace(0.0, 0.3, 15)
    c = np.array([0.10, math.sqrt((P3DX.radius + 0.02) ** 2 - 0.10**2)])  # a corner 2 cm off the front-left
    corner = [Source("scan", np.vstack([c + np.column_stack([a, 0 * a]), c + np.column_stack([0 * a, a])]), 0.0, 360)]
    new, old = _mon(allow_rotation=False), _mon(allow_rotation=False, approach_check_travel=0.0)
    assert new.filter(0.0, Command(v, 0.0), corner, twist=(v, 0.0)) == Command(0.0, 0.0)
    crept = old.filter(0.0, Command(v, 0.0), corner, twist=(v, 0.0))
    assert (crept.v > 0.0) == (v < 0.05)  # the old rule: creeping at 1.5 cm/s (under 1 mm closer per step)
    assert _mon().filter(0.0, Command(-0.1, 0.0), corner, twist=(0.0, 0.0)) == Command(-0.1, 0.0)
    with pytest.raises(ConfigError, match="approach_check_travel"):
        CollisionMonitorConfig(approach_check_travel=-0.1)


def test_one_return_at_a_corner_close_by_stops_an_approach():
    """The same contacts, as they were: the desk corner came back as one return 2 cm off the footprint, under the
    approach polygon's min_points (3), so nothing held the robot; a point within ``approach_touch_gap`` that the
    motion brings closer stops it alone (0 = off: the old verdict); one 5 cm away still needs company."""
    def one_point(gap):
        return [Source("scan", np.array([[0.10, math.sqrt((P3DX.radius + gap) ** 2 - 0.10**2)]]), 0.0, 360)]
    cmd = Command(0.3, 0.0)
    assert _mon(allow_rotation=False).filter(0.0, cmd, one_point(0.02), twist=(0.3, 0.0)) == Command(0.0, 0.0)
    off = _mon(allow_rotation=False, approach_touch_gap=0.0).filter(0.0, cmd, one_point(0.02), twist=(0.3, 0.0))
    assert off.v > 0.0
    assert _mon(allow_rotation=False).filter(0.0, cmd, one_point(0.05), twist=(0.3, 0.0)).v > 0.0
    with pytest.raises(ConfigError, match="approach_touch_gap"):
        CollisionMonitorConfig(approach_touch_gap=1.0)


def test_config_errors():
    with pytest.raises(ConfigError):
        PolygonConfig("x", "explode")
    with pytest.raises(ConfigError):
        PolygonConfig("x", "stop", points=((0, 0), (1, 0)))
    with pytest.raises(ConfigError, match="unknown collision monitor setting"):
        CollisionMonitorConfig.from_dict({"sauce": 1})
    cfg = CollisionMonitorConfig.from_dict({"polygons": [{"name": "S", "action_type": "stop"}], "source_timeout": 1})
    assert cfg.polygons[0].name == "S"


def _ram_wall(monitor: CollisionMonitor | None, latency: float, v: float = 0.5, lidar_fault: str = "none"
              ) -> tuple[bool, float]:
    """A blind controller driving straight at a wall 2.5 m ahead; (collided, final distance to the wall)."""
    sc = Scene(bounds=(-2.0, -3.0, 6.0, 3.0))
    sc.add(Solid.rect(2.5, -2.0, 2.7, 2.0, material="wall"))
    lid = Lidar2D(n_beams=360, max_range=10.0, noise_std=0.01, mount=Mount(0.0, 0.0, 0.2, 0.0), seed=3,
                  faults=fault(lidar_fault).lidar)
    real = realism_config("p3dx", {"command_latency": latency, "command_jitter": 0.0}, 1)
    sim = Simulator(sc, P3DX, {"scan": lid}, realism=real)
    obs = sim.reset((0.0, 0.0, 0.0))
    for _ in range(120):
        cmd = Command(v, 0.0)
        if monitor is not None:
            src = monitor.sources(obs["scan"], (0.0, 0.0, 0.0))
            cmd = monitor.filter(sim.state.t, cmd, src, (sim.state.v, sim.state.omega), sim.state.pose())
        step = sim.step(cmd)
        obs = step.observation
        if step.collided:
            return True, 0.0
    return False, 2.5 - (sim.state.x + P3DX.radius)


@pytest.mark.parametrize("latency", [0.04, 0.3])
def test_closed_loop_monitor_stops_a_blind_controller(latency):
    hit, _ = _ram_wall(None, latency)
    assert hit
    hit, gap = _ram_wall(_mon(), latency)
    assert not hit and 0.0 < gap < 0.5


def test_sensor_margin_covers_a_lidar_that_reads_long():
    """A LiDAR reading 0.10 m long (the matrix's ``lidar_bias``) with 0.3 s of command latency: without a margin
    the stop box is used up by the bias and the robot hits the wall; a margin above the bias stops it short."""
    hit, _ = _ram_wall(_mon(sensor_margin=0.0, wall_check=False), 0.3, lidar_fault="lidar_bias")
    assert hit
    hit, gap = _ram_wall(_mon(sensor_margin=0.12, wall_check=False), 0.3, lidar_fault="lidar_bias")
    assert not hit and gap > 0.03
    hit, gap_clean = _ram_wall(_mon(sensor_margin=0.12, wall_check=False), 0.3)
    assert not hit and gap_clean > gap + 0.05  # an honest sensor stops it the bias farther away
    # a planar scanner cannot measure its error: unchecked_margin is what the monitor then assumes
    hit, gap_default = _ram_wall(_mon(unchecked_margin=0.12, wall_check=False), 0.3, lidar_fault="lidar_bias")
    assert not hit and gap_default == pytest.approx(gap, abs=0.03)
    # by default the wall ahead measures the bias (a long-reading scan bends a straight wall) and stops it short
    hit, gap_wall = _ram_wall(_mon(), 0.3, lidar_fault="lidar_bias")
    assert not hit and gap_wall > 0.03
    with pytest.raises(ConfigError, match="sensor_margin"):
        _mon(sensor_margin=-0.1)
    with pytest.raises(ConfigError, match="unchecked_margin"):
        _mon(unchecked_margin=float("nan"))


def _sweep(fault_name: str, start=(2.0, 2.0, 0.3)):
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = Scene(bounds=(0.0, 0.0, 8.0, 6.0))
    sc.add(Solid.rect(6.0, 0.0, 6.3, 6.0, material="wall"))  # a wall 4 m ahead, inside the rings' floor ranges
    sc.add(Solid.rect(2.8, 1.6, 3.0, 2.4, z_max=0.3))  # a low box in the lowest ring
    lid = Lidar3D(Lidar3DConfig(mount=Mount(*P3DX.lidar_mount, 0.0), noise_std=0.02, seed=5),
                  faults=fault(fault_name).lidar)
    sim = Simulator(sc, P3DX, {})
    sim.reset(start)
    return lid, lid.read(sim.packed, 0, sim.state)


@pytest.mark.parametrize("name,k,b", [("none", 0.0, 0.0), ("lidar_bias", 0.0, 0.10), ("lidar_scale", 0.05, 0.0)])
def test_floor_range_error_reads_the_calibration_off_the_floor(name, k, b):
    from lidarnav.navigation.safety import floor_range_error

    lid, sw = _sweep(name)
    fit = floor_range_error(sw.range_image, sw.elevations, P3DX.lidar_mount[2])
    assert fit is not None
    assert fit[0] == pytest.approx(k, abs=0.006) and fit[1] == pytest.approx(b, abs=0.015), fit
    # no downward ring sees a floor: no estimate rather than a wrong one
    assert floor_range_error(np.full_like(sw.range_image, 0.5), sw.elevations, P3DX.lidar_mount[2]) is None


@pytest.mark.parametrize("name,grows", [("none", False), ("lidar_bias", True), ("lidar_scale", True)])
def test_floor_check_raises_the_margin_only_for_a_lidar_that_reads_long(name, grows):
    lid, sw = _sweep(name)
    m = _mon(sensor_margin=0.04, unchecked_margin=0.12)
    assert m.margin == 0.12  # nothing measured yet: unchecked_margin
    for i in range(3):
        m.filter(0.1 * i, Command(0.3, 0.0), m.sources(sweep=sw, sweep_mount=lid.mount), odom_pose=(0, 0, 0))
    approach = next(p for p in m.polygons if p.action_type == "approach")
    if grows:  # bias 0.10, or 5 % over the memory's 3 m reach: 0.15
        assert 0.13 <= m.margin <= 0.21 and m.stats["calibration"] == 3
        assert approach.footprint_padding == pytest.approx(0.06 + m.margin)
    else:
        assert m.margin == 0.04 and m.stats["calibration"] == 0
    off = _mon(sensor_margin=0.04, floor_check=False, unchecked_margin=0.12)
    off.filter(0.0, Command(0.3, 0.0), off.sources(sweep=sw, sweep_mount=lid.mount), odom_pose=(0, 0, 0))
    assert off.margin == 0.12  # not measured: the unchecked margin holds
    off = _mon(sensor_margin=0.04, floor_check=False, unchecked_margin=0.0)
    off.filter(0.0, Command(0.3, 0.0), off.sources(sweep=sw, sweep_mount=lid.mount), odom_pose=(0, 0, 0))
    assert off.margin == 0.04


def test_closed_loop_frozen_lidar_stops_the_robot():
    sc = Scene(bounds=(-2.0, -3.0, 6.0, 3.0))
    sc.add(Solid.rect(2.5, -2.0, 2.7, 2.0, material="wall"))
    lid = Lidar2D(n_beams=360, max_range=10.0, mount=Mount(0.0, 0.0, 0.2, 0.0), seed=3,
                  faults=fault("lidar_frozen").lidar)
    sim = Simulator(sc, P3DX, {"scan": lid}, realism=realism_config("p3dx", {}, 1))
    m = _mon()
    obs = sim.reset((0.0, 0.0, 0.0))
    for _ in range(100):
        cmd = m.filter(sim.state.t, Command(0.5, 0.0), m.sources(obs["scan"], (0.0, 0.0, 0.0)),
                       (sim.state.v, sim.state.omega))
        step = sim.step(cmd)
        obs = step.observation
        assert not step.collided
    assert m.stats["failsafe"] > 50
    assert sim.state.x < 1.5 and math.isclose(sim.state.v, 0.0, abs_tol=1e-6)


def test_navigator_monitor_holds_a_controller_that_rams_walls():
    """No controller can bypass the monitor: one that always drives straight at full speed, in the navigator
    (whose recoveries also pass through the monitor), never touches the wall."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import CONTROLLERS, Goal, register_controller

    class Ram:
        def __init__(self, **kw):
            pass

        def reset(self):
            pass

        def act(self, observation, goal):
            return Command(0.5, 0.0)

    if "test-ram" not in CONTROLLERS:
        register_controller("test-ram")(Ram)
    sc = Scene(bounds=(-2.0, -3.0, 8.0, 3.0))
    sc.add(Solid.rect(3.0, -0.6, 3.2, 0.6, material="wall"))  # a wall across the straight line to the goal
    for safety, hit in ((False, True), (True, False)):
        nav = Navigator(sc, "p3dx", NavigatorConfig(controller="test-ram", realism=True, safety=safety,
                                                    time_limit=25.0, progress_timeout=4.0), seed=2)
        res = nav.run((0.0, 0.0, 0.0), Goal(6.0, 0.0))
        assert res.collided is hit, (safety, res.reason)
        if safety:
            assert res.safety_stats["stop"] + res.safety_stats["approach"] > 0
        else:
            assert res.collision_speed_mps > 0.2


def test_degraded_mode_limits_speed_and_counts_sparse_points():
    m = _mon()
    sparse = Source("scan", np.array([[1.0, 0.0]]), 0.0, 30, rays=360)  # 8 % of the rays return
    out = m.filter(0.0, Command(0.5, 0.0), [sparse])
    assert out.v <= 0.15 + 1e-12 and m.stats["degraded"] == 1
    # one point ahead is a contact in degraded mode (three are needed otherwise)
    healthy = Source("scan", np.array([[0.45, 0.0]]), 0.0, 300, rays=360)
    assert _mon().filter(0.0, Command(0.3, 0.0), [healthy]).v == 0.3  # one point: neither contact nor slow-down
    weak = Source("scan", np.array([[0.45, 0.0]]), 0.0, 30, rays=360)
    assert _mon().filter(0.0, Command(0.3, 0.0), [weak]).v < 0.15


def test_no_rotation_while_still_rolling():
    m = _mon()
    src = [_wall(P3DX.radius + 0.06)]
    assert m.filter(0.0, Command(0.3, 0.8), src, twist=(0.2, 0.0)) == Command(0.0, 0.0)
    assert m.filter(0.0, Command(0.3, 0.8), src, twist=(0.0, 0.0)) == Command(0.0, 0.8)


@pytest.mark.parametrize("localization", ["scan_matching", "odometry"])
def test_point_memory_frame_is_the_lidar_odometry_where_the_robot_has_one(localization, monkeypatch):
    """Wheel slip moves remembered points with the wheel odometry's error; the robot's scan matching does not
    slip, so the navigator gives the monitor its pose (wheels only: the wheel odometry's)."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = Scene(bounds=(-2.0, -3.0, 8.0, 3.0))
    room = ((5.0, -2.0, 5.2, 2.0), (-1.5, 2.0, 5.2, 2.2), (-1.5, -2.2, 5.2, -2.0), (-1.7, -2.2, -1.5, 2.2))
    boxes = ((1.0, 1.2, 1.4, 1.6), (2.5, -1.7, 2.8, -1.3), (3.8, 1.0, 4.0, 1.4))  # for the scan matcher to hold on
    for x0, y0, x1, y1 in room + boxes:
        sc.add(Solid.rect(x0, y0, x1, y1, material="wall"))
    nav = Navigator(sc, "p3dx", NavigatorConfig(realism=True, safety=True, time_limit=12.0, localization=localization,
                                                realism_params={"slip_v_std": 0.2, "slip_noise": 0.05}), seed=4)
    seen = []
    orig = CollisionMonitor.filter

    def spy(self, t, command, sources, twist=(0.0, 0.0), odom_pose=None, odom_pose2=None):
        seen.append((odom_pose, tuple(nav.localizer.pose), tuple(nav.odom.pose)))
        assert np.allclose(odom_pose2, nav.odom.pose)  # the second frame, for memory_frames "both": the wheels'
        return orig(self, t, command, sources, twist, odom_pose, odom_pose2)

    monkeypatch.setattr(CollisionMonitor, "filter", spy)
    nav.run((0.0, 0.0, 0.0), Goal(3.5, 0.0))
    assert len(seen) > 10
    frame, loc, wheels = seen[-1]
    assert np.allclose(frame, loc if localization == "scan_matching" else wheels)
    if localization == "scan_matching":
        assert not np.allclose(loc, wheels, atol=1e-3)  # the two differ, so the test tells them apart


def test_a_low_box_out_of_the_lidars_sight_is_not_forgotten_while_the_robot_waits_beside_it():
    """A 0.2 m box seen from 2 m (VLP-16 at 0.6 m: its lowest ring passes over the box within 1.5 m), then the
    robot waits beside it longer than ``point_memory``: the box stays remembered (it cannot be seen again from
    there); a tall post the LiDAR could see but no longer does is forgotten after ``point_memory``."""
    view = (0.0, 0.0, P3DX.lidar_mount[2], math.tan(math.radians(15.0)))
    box = np.column_stack([np.full(20, 2.0), np.linspace(-0.2, 0.2, 20)])
    post = np.array([[2.0, 1.5]] * 5)
    first = Source("cloud", np.concatenate([box, post]), 0.0, 20000, 28800,
                   heights=np.concatenate([np.full(20, 0.2), np.full(5, 1.0)]), view=view)
    m = _mon(point_memory=10.0, blind_memory=60.0)
    m.filter(0.0, Command(0.0, 0.0), [first], odom_pose=(0.0, 0.0, 0.0))
    far = Source("cloud", np.array([[8.0, 3.0]] * 20), 0.0, 20000, 28800, heights=np.full(20, 1.0), view=view)
    for t in np.arange(1.0, 30.0, 1.0):  # the robot drove up to the box (9 cm gap), then waits
        far = dataclasses.replace(far, stamp=float(t))
        out = m.filter(float(t), Command(0.3, 0.0), [far], odom_pose=(1.65, 0.0, 0.0))
    assert out == Command(0.0, 0.0)  # the box is still there for the monitor
    mem_xy = m._memory[:, :2]
    assert np.any(np.hypot(mem_xy[:, 0] - 2.0, mem_xy[:, 1]) < 0.1)
    assert not np.any(np.hypot(mem_xy[:, 0] - 2.0, mem_xy[:, 1] - 1.5) < 0.1)  # the visible post was forgotten
    # after blind_memory it goes too
    short = _mon(point_memory=10.0, blind_memory=15.0)
    short.filter(0.0, Command(0.0, 0.0), [first], odom_pose=(0.0, 0.0, 0.0))
    for t in np.arange(1.0, 30.0, 1.0):
        out = short.filter(float(t), Command(0.3, 0.0), [dataclasses.replace(far, stamp=float(t))],
                           odom_pose=(1.65, 0.0, 0.0))
    assert out == Command(0.3, 0.0)


@pytest.mark.parametrize("gap,v_out", [(0.03, 0.0), (0.05, 0.0), (0.20, None)])
def test_approach_stops_a_robot_already_within_its_padding(gap, v_out):
    """A point already inside the approach padding and brought closer by the command is a contact now: stop,
    not one step's share of the speed (0.5 · 0.05 / 1.2 m/s), which crept on into a glass wall on seed 804."""
    cfg = CollisionMonitorConfig(polygons=(PolygonConfig("A", "approach", footprint_padding=0.06),))
    out = CollisionMonitor(P3DX, cfg).filter(0.0, Command(0.5, 0.0), [_wall(P3DX.radius + gap)])
    if v_out is None:
        assert 0.0 < out.v < 0.5  # farther than the padding: the approach rule slows it
    else:
        assert out.v == v_out
    back = CollisionMonitor(P3DX, cfg).filter(0.0, Command(-0.2, 0.0), [_wall(P3DX.radius + gap)])
    assert back == Command(-0.2, 0.0)  # moving away is always free


@pytest.mark.parametrize("bias", [0.0, 0.1, -0.05, 0.15])
@pytest.mark.parametrize("turn", [0.0, 0.7])
def test_wall_range_bias_on_a_straight_wall(bias, turn):
    """A wall 2 m away seen over ±60° with 1 cm noise: the bias is recovered to 2 cm, whatever the wall's angle."""
    from lidarnav.navigation.safety import wall_range_bias

    rng = np.random.default_rng(3)
    phi = np.radians(np.arange(-60.0, 61.0, 1.0))
    r = 2.0 / np.cos(phi) + bias + rng.normal(0.0, 0.01, phi.size)
    assert wall_range_bias(r, phi + turn) == pytest.approx(bias, abs=0.02)


def test_wall_range_bias_refuses_what_it_cannot_see():
    from lidarnav.navigation.safety import wall_range_bias

    phi = np.radians(np.arange(-60.0, 61.0, 1.0))
    assert wall_range_bias(np.full(phi.size, 2.0), phi) is None  # a round room: no straight wall
    assert wall_range_bias(np.full(phi.size, np.inf), phi) is None  # the open: no returns
    narrow = np.radians(np.arange(0.0, 15.0, 0.5))  # a wall seen over 15 degrees only
    assert wall_range_bias(2.0 / np.cos(narrow) + 0.1, narrow) is None


def _corner(x: float, y0: float, y1: float, stamp: float, n: int = 40) -> Source:
    """A wall piece ahead of the robot, from y0 to y1 (a corner on one side of its nose)."""
    return Source("scan", np.column_stack([np.full(n, x), np.linspace(y0, y1, n)]), stamp, 360)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_backup_recovery_after_being_held_backs_away_turning_the_nose_from_the_obstacle(side):
    """Held by a corner on one side of its nose, at rest, for recovery_after s: the monitor backs up, its nose
    turning away from the corner, until it measured backup_dist; then the controller's command is judged again."""
    m = _mon(recovery_after=1.0, backup_dist=0.2, backup_speed=0.1, backup_turn=0.8)
    y0, y1 = sorted((side * 0.05, side * 0.6))
    x = P3DX.radius + 0.04
    outs = [m.filter(t, Command(0.3, 0.0), [_corner(x, y0, y1, t)]) for t in np.arange(0.0, 1.05, 0.1)]
    assert all(o == Command(0.0, 0.0) for o in outs[:-1])  # held, not yet long enough
    back = outs[-1]
    assert back.v == pytest.approx(-0.1) and back.omega == pytest.approx(-0.8 * side)  # corner left: nose right
    assert m.stats["recovery"] == 1
    t = 1.0
    while t < 3.5:  # the wheels measure the back-up until it has covered 0.2 m (2 s at 0.1 m/s)
        t += 0.1
        out = m.filter(t, Command(0.3, 0.0), [_corner(x + 0.1 * (t - 1.0), y0, y1, t)], twist=(-0.1, back.omega))
        if out.v >= 0:
            break
    assert 2.9 < t < 3.3  # ended once 0.2 m were covered
    assert m.stats["recovery"] == 1


def test_backup_recovery_does_not_back_into_what_is_behind_and_is_off_for_rotations():
    m = _mon(recovery_after=0.5)
    x = P3DX.radius + 0.04
    behind = Source("scan", np.column_stack([np.full(40, -x), np.linspace(-0.5, 0.5, 40)]), 0.0, 360)
    for t in np.arange(0.0, 2.0, 0.1):
        front = _corner(x, -0.5, 0.5, t)
        out = m.filter(t, Command(0.3, 0.0), [front, dataclasses.replace(behind, stamp=t)])
        assert out.v >= 0.0  # boxed in: the back-up is itself stopped
    assert out == Command(0.0, 0.0)
    spin = _mon(recovery_after=0.5)
    for t in np.arange(0.0, 2.0, 0.1):  # a command that only turns is never "held"
        out = spin.filter(t, Command(0.0, 0.5), [_corner(x, -0.5, 0.5, t)])
    assert out == Command(0.0, 0.5) and spin.stats["recovery"] == 0


def test_backup_recovery_config_is_checked_and_the_navigator_turns_it_off():
    with pytest.raises(ConfigError, match="backup_dist"):
        CollisionMonitorConfig(backup_dist=0.0)
    assert CollisionMonitorConfig().recovery_after > 0  # on for a controller with no recovery of its own
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig

    sc = Scene(bounds=(-2.0, -2.0, 2.0, 2.0))
    sc.add(Solid.rect(1.5, -1.0, 1.7, 1.0, material="wall"))
    nav = Navigator(sc, "p3dx", NavigatorConfig(safety=True), seed=0)
    assert nav.monitor.config.recovery_after == 0.0
    nav = Navigator(sc, "p3dx", NavigatorConfig(safety=True, safety_params={"recovery_after": 2.0}), seed=0)
    assert nav.monitor.config.recovery_after == 2.0


def test_navigator_safety_cloud_feeds_the_monitor_only_and_its_floor_check_sees_a_range_bias():
    """safety_cloud: the VLP-16 reaches the monitor (floor check: a 10 cm bias raises the margin) and nothing else
    (no "cloud" observation for the map or the controller); without it a planar-only monitor has no floor fit."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = Scene(bounds=(-3.0, -3.0, 6.0, 3.0))
    for x0, y0, x1, y1 in ((5.0, -2.0, 5.2, 2.0), (-1.5, 2.0, 5.2, 2.2), (-1.5, -2.2, 5.2, -2.0)):
        sc.add(Solid.rect(x0, y0, x1, y1, material="wall"))
    margins = {}
    for cloud in (True, False):
        nav = Navigator(sc, "p3dx", NavigatorConfig(safety=True, safety_cloud=cloud, fault="lidar_bias",
                                                    time_limit=2.0, safety_params={"wall_check": False}), seed=3)
        assert ("safety_cloud" in nav.sim.sensors) is cloud and "cloud" not in nav.sim.sensors
        nav.run((0.0, 0.0, 0.0), Goal(3.0, 0.0))
        margins[cloud] = nav.monitor.margin
    assert margins[True] >= 0.07  # the floor shows the 0.10 m bias
    assert margins[False] == 0.0


def test_the_near_field_depth_camera_sees_a_low_ottoman_the_vlp16_never_saw():
    """A cold start 0.3 m behind a 0.3 m ottoman: the VLP-16 on its 0.6 m mast returns nothing from it (below its
    lowest ring there), so the monitor alone lets the robot drive on; with the bumper depth camera's points it stops.
    A dead camera (no depth) trips the fail-safe."""
    from lidarnav.eval.il_rollout import safety_depth_config
    from lidarnav.navigation.safety import depth_source
    from lidarnav.sensors.depth import DepthCamera, DepthFrame
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = Scene(bounds=(-2.0, -3.0, 8.0, 3.0))
    sc.add(Solid.rect(6.0, -3.0, 6.3, 3.0, material="wall"))
    x_front = P3DX.radius + 0.3
    sc.add(Solid.rect(x_front, -0.4, x_front + 0.5, 0.4, z_max=0.3, material="furniture"))
    sim = Simulator(sc, P3DX, {})
    sim.reset((0.0, 0.0, 0.0))
    lid = Lidar3D(Lidar3DConfig(mount=Mount(*P3DX.lidar_mount, 0.0), noise_std=0.0, seed=1))
    sw = lid.read(sim.packed, 0, sim.state)
    cam = DepthCamera(safety_depth_config(P3DX, 1))
    fr = cam.read(sim.packed, 0, sim.state)
    cmd = Command(0.5, 0.0)
    m = _mon()
    blind = m.filter(0.0, cmd, m.sources(sweep=sw, sweep_mount=lid.mount), odom_pose=(0.0, 0.0, 0.0))
    assert blind.v > 0.3  # the LiDAR alone: nothing ahead within reach
    m2 = _mon()
    src = depth_source(fr, cam, m2.config.min_height, m2.max_z)
    assert len(src.points) > 20 and np.all(src.heights <= 0.31)
    seen = m2.filter(0.0, cmd, [*m2.sources(sweep=sw, sweep_mount=lid.mount), src], odom_pose=(0.0, 0.0, 0.0))
    assert seen.v < blind.v * 0.5 and m2.stats["slowdown"] >= 1  # slowed for the ottoman 0.3 m ahead
    dead = depth_source(DepthFrame(np.zeros_like(fr.depth), fr.stamp), cam, m2.config.min_height, m2.max_z)
    m3 = _mon()
    assert m3.filter(0.0, cmd, [*m3.sources(sweep=sw, sweep_mount=lid.mount), dead]) == Command(0.0, 0.0)
    assert m3.stats["failsafe"] == 1


@pytest.mark.parametrize("v,w", [(0.0, 2.5), (0.5, 1.5), (0.5, 0.0)])
def test_a_turning_robots_sweep_is_moved_point_by_point_to_now(v, w):
    """A VLP-16 sweep takes 0.1 s: each point is moved from its own capture time, so a robot turning at 2.5 rad/s
    sees a wall where it is (sweep_period = 0 takes the sweep as one instant: the wall smears by up to 0.25 rad)."""
    from lidarnav.navigation.safety import cloud_source
    from lidarnav.robot import RobotState
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = Scene(bounds=(-3.0, -3.0, 3.0, 3.0))
    sc.add(Solid.rect(1.2, -3.0, 1.5, 3.0, material="wall"))  # the wall's face at x = 1.2
    lid = Lidar3D(Lidar3DConfig(mount=Mount(*P3DX.lidar_mount, 0.0), noise_std=0.0, seed=1))
    sim = Simulator(sc, P3DX, {})
    sim.reset((0.0, 0.0, 0.0))
    sim.state = RobotState(0.0, 0.0, 0.0, v, w, t=1.0)
    sweep = lid.read(sim.packed, 0, sim.state)
    errs = {}
    for period in (0.1, 0.0):
        m = _mon(sweep_period=period)
        src = cloud_source(sweep, lid.mount, m.config.min_height, m.max_z, sweep_period=period)
        assert (src.lead is None) == (period == 0.0)
        pts, _ = m._points_now(1.0, [src], (v, w))
        face = pts[np.abs(pts[:, 1]) < 1.0]  # the wall ahead, in the base frame at t = 1.0 (the pose is 0, 0, 0)
        errs[period] = float(np.max(np.abs(face[:, 0] - 1.2)))
    assert errs[0.1] < 0.02
    if w:
        assert errs[0.0] > 0.05


def test_shift_to_now_is_the_exact_arc_per_point():
    from lidarnav.navigation.safety import shift_to_now
    from lidarnav.robot import integrate_arc

    rng = np.random.default_rng(3)
    p = rng.uniform(-3, 3, (50, 2))
    age = rng.uniform(0, 0.4, 50)
    for v, w in ((0.4, 0.0), (0.3, 1.7), (-0.2, -2.5)):
        out = shift_to_now(p, age, v, w)
        for i in range(0, 50, 7):
            dx, dy, dth = integrate_arc(0.0, 0.0, 0.0, v, w, float(age[i]))
            cs, sn = math.cos(dth), math.sin(dth)
            ex, ey = p[i, 0] - dx, p[i, 1] - dy
            np.testing.assert_allclose(out[i], [cs * ex + sn * ey, -sn * ex + cs * ey], atol=1e-12)
