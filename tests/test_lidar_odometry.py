"""The 3D LiDAR odometry localisation mode (lidarnav.navigation.localization, ``lidar_odometry``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.localization import FLOOR_CLEARANCE, Localizer
from lidarnav.robot import preset


def test_lidar_odometry_holds_along_a_street_and_beats_the_wheels():
    """A straight 15 m drive along a generated street with wheel slip: the VLP-16 odometry's estimate stays within
    0.3 m of the truth and closer than the wheels alone; the mode needs the VLP-16."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.world.generators import generate

    scene = generate("street", 3)
    robot = preset("p3dx")
    start = (*scene.start.center, scene.start_yaw or 0.0)
    goal = Goal(start[0] + 15.0 * math.cos(start[2]), start[1] + 15.0 * math.sin(start[2]))
    err = {}
    for loc in ("lidar_odometry", "odometry"):
        cfg = NavigatorConfig(controller="dwa", realism=True, lidar3d=True, localization=loc, time_limit=20.0)
        res = Navigator(scene, robot, cfg, 1).run(start, goal)
        err[loc] = res.estimate_error_m
    assert err["lidar_odometry"] < 0.3 and err["lidar_odometry"] < err["odometry"]
    with pytest.raises(ConfigError, match="lidar3d"):
        NavigatorConfig(localization="lidar_odometry")



def test_floor_points_are_left_out_and_the_mode_needs_a_mount():
    loc = Localizer("lidar_odometry", lidar_mount=(0.0, 0.0, 0.6, 0.0))
    pts = np.array([[2.0, 0.0, -0.6], [2.0, 0.0, -0.6 + FLOOR_CLEARANCE / 2], [2.0, 0.0, 0.0], [3.0, 1.0, 0.5]])
    kept = loc._above_floor(pts)
    assert kept.shape == (2, 3) and np.all(kept[:, 2] >= 0.0)
    with pytest.raises(ConfigError, match="mount"):
        Localizer("lidar_odometry")
