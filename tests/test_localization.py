"""The robot's pose estimate (navigation/localization.py): odometry interpolation, the odom->map correction, scan
matching of delayed scans against keyframes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.localization import Localizer
from lidarnav.planning.dwa import scan_points_base
from lidarnav.robot import Command, preset
from lidarnav.sensors import Lidar2D, Mount, WheelOdometry
from lidarnav.sensors.proprio import WheelOdometryConfig
from lidarnav.sim.realism import RealismConfig
from lidarnav.sim.simulator import Simulator
from lidarnav.world.scene import Scene, Solid


def room() -> Scene:
    sc = Scene(bounds=(-1.0, -1.0, 9.0, 7.0))
    for rect in ((-1.0, -1.0, 9.0, -0.8), (-1.0, 6.8, 9.0, 7.0), (-1.0, -1.0, -0.8, 7.0), (8.8, -1.0, 9.0, 7.0)):
        sc.add(Solid.rect(*rect))
    for x, y, r in ((2.0, 4.0, 0.3), (5.0, 1.5, 0.4), (6.5, 5.0, 0.25), (3.5, 2.5, 0.2)):
        sc.add(Solid.circle(x, y, r))
    return sc


def test_odom_at_interpolates_and_modes_are_checked():
    loc = Localizer("odometry")
    loc.reset(0.0, (0.0, 0.0, 0.0))
    loc.update(1.0, (1.0, 2.0, 0.5))
    with pytest.raises(ConfigError):  # an estimating mode takes no true pose
        loc.update(1.1, (1.0, 2.0, 0.5), oracle_pose=(1.0, 2.0, 0.5))
    assert np.allclose(loc.odom_at(0.5), (0.5, 1.0, 0.25))
    assert np.allclose(loc.odom_at(-1.0), (0.0, 0.0, 0.0)) and np.allclose(loc.odom_at(5.0), (1.0, 2.0, 0.5))
    assert loc.pose == pytest.approx((1.0, 2.0, 0.5))
    with pytest.raises(ConfigError):
        Localizer("gps")
    gt = Localizer("ground_truth")
    with pytest.raises(ConfigError):
        gt.reset(0.0, (0, 0, 0))
    gt.reset(0.0, (0, 0, 0), start_pose=(3.0, 4.0, 1.0))
    assert gt.pose == (3.0, 4.0, 1.0)


def test_the_start_pose_is_given_and_odometry_moves_from_it():
    loc = Localizer("odometry")
    loc.reset(0.0, (10.0, 10.0, 0.0), start_pose=(1.0, 1.0, math.pi / 2))  # odometry frame != map frame
    loc.update(1.0, (11.0, 10.0, 0.0))  # 1 m forward in the odometry frame
    assert loc.pose == pytest.approx((1.0, 2.0, math.pi / 2), abs=1e-12)


def _drive(mode: str, scan_delay: float):
    r = preset("p3dx")
    lidar = Lidar2D(n_beams=360, max_range=10.0, noise_std=0.01, mount=Mount(0, 0, 0.3, 0), seed=1)
    # a 6 % wheel radius error: the odometry overestimates every metre
    odom = WheelOdometry(WheelOdometryConfig(slip_std=0.01, wheel_radius_error=0.06, robot=r, seed=2))
    real = RealismConfig(scan_delay=scan_delay, seed=3)
    sim = Simulator(room(), r, {"scan": lidar, "odom": odom}, dt=0.1, realism=real)
    obs = sim.reset((0.5, 0.5, 0.0))
    loc = Localizer(mode)
    m = lidar.mount
    pts = scan_points_base(obs["scan"], (m.x, m.y, m.yaw))
    loc.reset(0.0, odom.pose, None, pts, obs["scan"].t)
    cmds = [Command(0.6, 0.0)] * 90 + [Command(0.3, 0.5)] * 30 + [Command(0.6, 0.0)] * 40
    for c in cmds:
        step = sim.step(c)
        scan = step.observation["scan"]
        loc.update(step.state.t, odom.pose, scan_points_base(scan, (m.x, m.y, m.yaw)), scan.t)
    st = sim.state
    return math.hypot(loc.pose[0] - st.x, loc.pose[1] - st.y), loc


@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_scan_matching_corrects_odometry_with_delayed_scans(delay):
    err_odom, _ = _drive("odometry", delay)
    err_sm, loc = _drive("scan_matching", delay)
    assert err_odom > 0.2  # the radius error (6 %) and the slip over ~8 m
    assert err_sm < 0.05 and err_sm < 0.25 * err_odom
    assert loc.stats["matches"] > 100 and loc.stats["failed"] < 0.1 * loc.stats["matches"]


def test_the_vlp16_ring_is_deskewed_with_the_measured_twist():
    """A robot turning at 1.5 rad/s smears a 0.1 s VLP-16 sweep by 0.15 rad; the scan matcher's ring, deskewed
    with the twist, matches the sweep a still robot would take at the stamp's pose."""
    from lidarnav.eval.il_eval import _planar_points
    from lidarnav.robot import RobotState
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
    from lidarnav.sensors.raycast import packed_for
    from lidarnav.slam.icp2d import ReferenceScan, match_scans

    sc = room()
    packed = packed_for(sc)
    lidar = Lidar3D(Lidar3DConfig(mount=Mount(0.0, 0.0, 0.6, 0.0), seed=0))
    ring = int(np.argmin(np.abs(lidar.elevations)))
    moving = RobotState(4.0, 3.0, 0.3, 0.4, 1.5)
    still = RobotState(4.0, 3.0, 0.3, 0.0, 0.0)
    ref = _planar_points(lidar.read(packed, 0, still), lidar, ring)
    sweep = lidar.read(packed, 0, moving)
    raw = _planar_points(sweep, lidar, ring)
    fixed = _planar_points(sweep, lidar, ring, twist=(0.4, 1.5))
    r = ReferenceScan(ref)
    e_raw = match_scans(r, raw, (0.0, 0.0, 0.0))
    e_fix = match_scans(r, fixed, (0.0, 0.0, 0.0))
    assert e_fix.mean_error < 0.3 * e_raw.mean_error
    assert abs(e_fix.pose[2]) < 0.01 and np.hypot(*e_fix.pose[:2]) < 0.02
