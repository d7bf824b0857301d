"""The pan-tilt camera's frames into the robot's 3D map (lidarnav.navigation.pantilt_mapping, issue 20)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.navigator import Navigator, NavigatorConfig
from lidarnav.navigation.pantilt_mapping import PanTiltMapConfig
from lidarnav.planning.base import Goal
from lidarnav.robot import RobotState
from lidarnav.sensors import PanTiltCamera, packed_for
from lidarnav.world.scene import Scene, Solid


def _scene():
    sc = Scene(bounds=(0.0, 0.0, 10.0, 6.0))
    # a table top 0.3-0.45 m above the floor, 2.5 m ahead: above the planar scan (0.2 m), below the robot's top
    sc.add(Solid.rect(3.4, 2.4, 4.2, 3.6, 0.3, 0.45, "wall", "table"))
    return sc


def _sensed(cfg, steps=6):
    nav = Navigator(_scene(), "p3dx", cfg, 0)
    start, goal = (1.0, 3.0, 0.0), Goal(9.0, 3.0)
    nav.sim.reset(start, (goal.x, goal.y))
    nav._goal_xy = (goal.x, goal.y)
    nav._new_map(start[:2], goal)
    nav.sense(nav.sim.observe()["scan"], reset=True)
    for _ in range(steps):  # the robot stands; the frames come every aim period
        nav.sim.state = RobotState(1.0, 3.0, 0.0, t=nav.sim.state.t + 0.5)
        nav.sense(nav.sim.observe()["scan"])
    return nav


def _table_cells(nav) -> int:
    g = nav.sensed.grid
    res = nav.sensed.config.resolution
    xs = (np.arange(g.data.shape[1]) + 0.5) * res + g.origin[0]
    ys = (np.arange(g.data.shape[0]) + 0.5) * res + g.origin[1]
    inside = ((xs[None, :] > 3.4) & (xs[None, :] < 4.2)) & ((ys[:, None] > 2.4) & (ys[:, None] < 3.6))
    return int((nav.sensed.obstacles & inside).sum())


def test_the_frames_map_a_table_the_planar_scan_passes_under():
    off = _sensed(NavigatorConfig(realism=False))
    on = _sensed(NavigatorConfig(realism=False, pantilt=True, pantilt_params={"depth_noise": 0.0}))
    assert _table_cells(off) == 0  # the planar scan at 0.2 m passes under it
    assert _table_cells(on) >= 8 and on.pantilt.frames >= 3 and on.pantilt.points_marked > 0  # measured 13
    # nothing marked where there is nothing (the floor, below min_height, is not an obstacle)
    free = on.sensed.obstacles.copy()
    g, res = on.sensed.grid, on.sensed.config.resolution
    x0, y0 = g.origin
    i0, i1 = int((1.5 - y0) / res), int((2.2 - y0) / res)
    j0, j1 = int((1.5 - x0) / res), int((3.2 - x0) / res)
    assert not free[i0:i1, j0:j1].any()
    assert on.pantilt.aimer.log and all(r["source"] == "robot estimate" for r in on.pantilt.aimer.log)  # no poles


def test_base_points_land_on_the_walls_at_any_pan_and_tilt():
    sc = Scene(bounds=(-10.0, -10.0, 10.0, 10.0))
    sc.add(Solid.rect(2.0, -5.0, 2.2, 5.0, 0.0, 2.0, "wall"))
    sc.add(Solid.rect(-5.0, 3.0, 5.0, 3.2, 0.0, 2.0, "wall"))
    cam = PanTiltCamera()
    for pan, tilt in ((0.0, 0.0), (30.0, -10.0), (80.0, 5.0)):
        cam.command(math.radians(pan), math.radians(tilt))
        cam.advance(100.0)
        _, depth = cam.render_at(packed_for(sc), 0, RobotState(0.0, 0.0, 0.0))
        p = cam.base_points(depth, 2)
        on = (np.abs(p[:, 0] - 2.0) < 1e-6) | (np.abs(p[:, 1] - 3.0) < 1e-6) | (np.abs(p[:, 2]) < 1e-6)
        assert len(p) == 80 * 60 and on.all()
        assert len(cam.base_points(depth, 2, max_range=1.0)) < len(p)
    with pytest.raises(Exception, match="shape"):
        cam.base_points(np.zeros((3, 3)))


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError, match="stride"):
        PanTiltMapConfig(stride=0)
    with pytest.raises(ConfigError, match="sensed"):
        NavigatorConfig(pantilt=True, map="true")


def test_the_truth_of_the_same_sensors_holds_the_table_and_scores_the_whole_map():
    from lidarnav.eval.map_detection import score_maps, truth_map
    from lidarnav.eval.map_detection3d import truth_map_3d, whole_map

    sc = _scene()
    sc.add(Solid.rect(6.0, 1.0, 6.2, 5.0, 0.0, 1.0, "wall", "wall"))  # a wall behind the table
    cfg = NavigatorConfig(realism=False, lidar3d=True, ground_segmentation=True, pantilt=True,
                          lidar3d_params={"noise_std": 0.0}, pantilt_params={"depth_noise": 0.0})
    nav = Navigator(sc, "p3dx", cfg, 0)
    start, goal = (1.0, 3.0, 0.0), Goal(9.0, 3.0)
    nav.sim.reset(start, (goal.x, goal.y))
    nav._goal_xy = (goal.x, goal.y)
    nav._new_map(start[:2], goal)
    obs = nav.sim.observe()
    nav.sense(obs["scan"], reset=True, cloud=obs.get("cloud"))
    rows = [[0.0, 1.0, 3.0, 0.0]]
    for _ in range(6):
        nav.sim.state = RobotState(1.0, 3.0, 0.0, t=nav.sim.state.t + 0.5)
        obs = nav.sim.observe()
        nav.sense(obs["scan"], cloud=obs.get("cloud"))
        rows.append([nav.sim.state.t, 1.0, 3.0, 0.0])
    tr = np.array(rows)
    bounds = (1.0, 3.0, 9.0, 3.0)
    planar = truth_map(sc, tr, nav.lidar, nav.sensed.config, bounds)
    t3 = truth_map_3d(sc, tr, nav, bounds, frames=nav.pantilt.frame_log)
    assert len(nav.pantilt.frame_log) >= 3
    table = lambda m: _table_cells(SimpleNamespace(sensed=m))  # noqa: E731
    assert table(planar) == 0 and table(t3) >= 8  # only the truth of the same sensors holds the table
    s = score_maps(whole_map(nav.sensed), whole_map(t3))
    assert s["obstacle"]["f1"] > 0.9  # a noise-free robot standing at the true pose: its map is the truth's
    # not lenient: the same map placed 0.15 m off (a drifted estimate) scores far lower (measured 0.987 -> 0.434)
    g = nav.sensed.grid
    moved = SimpleNamespace(config=nav.sensed.config, grid=SimpleNamespace(origin=(g.origin[0] + 0.15, g.origin[1]),
                            data=g.data), obstacles=nav.sensed.obstacles, unknown=nav.sensed.unknown)
    assert score_maps(moved, whole_map(t3))["obstacle"]["f1"] < 0.6
    with pytest.raises(ConfigError, match="VLP-16"):
        truth_map_3d(sc, tr, _sensed(NavigatorConfig(realism=False), steps=0), bounds)
