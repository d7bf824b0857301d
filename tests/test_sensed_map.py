"""The robot's own costmap (navigation/costmap_layers.py): marking, ray-traced clearing, unknown space, static
layer; and the rule that no evaluation gives the robot the true world's map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.navigation.costmap_layers import SensedMap, SensedMapConfig
from lidarnav.planning.costmap import LETHAL_OBSTACLE, NO_INFORMATION
from lidarnav.robot import RobotState
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D
from lidarnav.sensors.raycast import packed_for
from lidarnav.world.grid import OccupancyGrid, rasterize
from lidarnav.world.scene import Scene, Solid


def scene() -> Scene:
    sc = Scene(bounds=(-5.0, -5.0, 5.0, 5.0))
    sc.add(Solid.rect(2.0, -1.0, 2.4, 1.0, name="box"))
    sc.add(Solid.circle(-2.0, 2.0, 0.3, name="post"))
    return sc


def scan_at(sc, x, y, th, n=720):
    lidar = Lidar2D(n_beams=n, max_range=10.0, mount=Mount(0, 0, 0.3, 0), seed=0)
    return lidar.read(packed_for(sc), 0, RobotState(x, y, th))


def test_marks_what_the_beams_hit_and_nothing_they_did_not_see():
    sc = scene()
    m = SensedMap(SensedMapConfig(resolution=0.05), bounds=(-4, -4, 4, 4))
    s = scan_at(sc, 0.0, 0.0, 0.0)
    m.update((0.0, 0.0, 0.0), s.ranges, s.angles, s.range_min, s.range_max)
    occ = m.obstacles
    truth = rasterize(sc, 0.05, (0.0, 1.0), mode="touch")
    # every marked cell is within one cell of a true obstacle cell
    ys, xs = np.nonzero(occ)
    wx = m.grid.origin[0] + (xs + 0.5) * 0.05
    wy = m.grid.origin[1] + (ys + 0.5) * 0.05
    tix = np.floor((wx - truth.origin[0]) / 0.05).astype(int)
    tiy = np.floor((wy - truth.origin[1]) / 0.05).astype(int)
    near = np.zeros(len(xs), bool)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            jx, jy = np.clip(tix + dx, 0, truth.data.shape[1] - 1), np.clip(tiy + dy, 0, truth.data.shape[0] - 1)
            near |= truth.data[jy, jx]
    assert len(xs) > 50 and near.all()
    # the back face of the box was never seen: unknown, and so is the space behind it
    ix, iy = m.costmap().world_to_cell(2.6, 0.0)
    assert m.costmap().cost[iy, ix] == NO_INFORMATION
    # the space between robot and box is known free
    ix, iy = m.costmap().world_to_cell(1.0, 0.0)
    assert m.costmap().cost[iy, ix] == 0


def test_ray_traced_clearing_removes_an_obstacle_that_moved_away():
    sc = scene()
    m = SensedMap(bounds=(-4, -4, 4, 4))
    s = scan_at(sc, 0.0, 0.0, 0.0)
    m.update((0.0, 0.0, 0.0), s.ranges, s.angles, s.range_min, s.range_max)
    cm = m.costmap()
    ix0, iy0 = cm.world_to_cell(1.9, -0.5)
    ix1, iy1 = cm.world_to_cell(2.1, 0.5)
    face = (slice(iy0, iy1 + 1), slice(ix0, ix1 + 1))
    assert m.obstacles[face].sum() >= 15  # the box's front face
    gone = Scene(bounds=sc.bounds)
    gone.add(Solid.circle(-2.0, 2.0, 0.3))
    s2 = scan_at(gone, 0.0, 0.0, 0.0)
    for _ in range(5):
        m.update((0.0, 0.0, 0.0), s2.ranges, s2.angles, s2.range_min, s2.range_max)
    assert not m.obstacles[face].any()


def test_unknown_space_is_plannable_by_default_and_lethal_on_request():
    m = SensedMap(bounds=(0, 0, 2, 2))
    cm = m.costmap()
    assert cm.passable.all() and (cm.cost == NO_INFORMATION).all()
    m2 = SensedMap(SensedMapConfig(unknown_policy="lethal"), bounds=(0, 0, 2, 2))
    assert not m2.costmap().passable.any()


def test_grid_grows_to_what_the_scan_reaches():
    sc = scene()
    m = SensedMap(SensedMapConfig(margin=0.5), bounds=(-0.5, -0.5, 0.5, 0.5))
    x0, x1, _, _ = m.grid.extent
    assert x1 < 2.0
    s = scan_at(sc, 0.0, 0.0, 0.0)
    m.update((0.0, 0.0, 0.0), s.ranges, s.angles, s.range_min, s.range_max)
    assert m.grid.extent[1] > 2.0 and m.obstacles.any()


def test_static_layer_keeps_its_obstacles_and_sensing_adds_to_it():
    data = np.zeros((40, 40), bool)
    data[:, 30] = True  # a wall at x = 1.5 m the task's map knows
    static = OccupancyGrid(data, 0.05, (0.0, 0.0))
    m = SensedMap(static=static)
    sc = Scene(bounds=(-1.0, -1.0, 3.0, 3.0))
    sc.add(Solid.circle(0.5, 1.0, 0.1))  # a new obstacle the map does not have
    s = scan_at(sc, 0.5, 0.2, math.pi / 2)
    m.update((0.5, 0.2, math.pi / 2), s.ranges, s.angles, s.range_min, s.range_max)
    cm = m.costmap()
    ix, iy = cm.world_to_cell(1.52, 1.0)
    assert cm.cost[iy, ix] == LETHAL_OBSTACLE  # static wall kept though no beam hit it
    ix, iy = cm.world_to_cell(0.5, 0.91)
    assert cm.cost[iy, ix] == LETHAL_OBSTACLE  # the sensed post
    i0, j0 = cm.world_to_cell(0.01, 0.01)
    i1, j1 = cm.world_to_cell(1.99, 1.99)
    assert not cm.unknown[j0 : j1 + 1, i0 : i1 + 1].any()  # the given map knows every cell it covers
    assert cm.unknown.any()  # beyond it, what no beam reached is unknown


def test_bad_inputs_are_config_errors():
    from lidarnav.errors import ConfigError

    m = SensedMap()
    with pytest.raises(ConfigError):
        m.update((math.nan, 0.0, 0.0), [1.0], [0.0])
    with pytest.raises(ConfigError):
        m.update((0.0, 0.0, 0.0), [1.0, 2.0], [0.0])
    with pytest.raises(ConfigError):
        SensedMap(static=OccupancyGrid(np.zeros((2, 2), bool), 0.1, (0, 0)))  # resolution mismatch


def test_no_evaluation_path_gives_the_robot_the_true_map(monkeypatch):
    """BARN trials, the classic navigator of the paper-000 evaluation and a default Navigator never rasterise
    the true scene for the robot's knowledge (Costmap.from_scene is the privileged path)."""
    from lidarnav.eval import barn
    from lidarnav.eval.il_eval import ILEvalConfig, make_episodes, run_episode
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.planning.costmap import Costmap

    calls = []

    def spy(*a, **k):
        calls.append(1)
        raise AssertionError("Costmap.from_scene called on an evaluation path")

    monkeypatch.setattr(Costmap, "from_scene", classmethod(lambda cls, *a, **k: spy()))
    sc = Scene(bounds=(0.0, 0.0, 6.0, 4.0))
    sc.add(Solid.rect(2.5, 0.0, 3.0, 2.5))
    nav = Navigator(sc, "p3dx", NavigatorConfig(realism=True, time_limit=30.0))
    res = nav.run((1.0, 1.0, 0.0), Goal(5.0, 1.0))
    assert res.map == "sensed" and res.localization == "scan_matching" and res.realism
    cfg = barn.barn_config("dwa", time_limit=2.0)
    assert cfg.map == "sensed" and cfg.realism and cfg.localization == "scan_matching"
    ep = make_episodes(["corridor"], 1, 0, ILEvalConfig(max_leg=4.0))[0]
    rec = run_episode(ep, None, ILEvalConfig(max_leg=4.0, time_base=3.0, time_per_m=0.0))
    assert rec["outcome"] in ("success", "timeout", "stopped", "collision")
    assert not calls
    # the privileged map is still there for experts and comparisons, and only when asked for
    with pytest.raises(AssertionError):
        Navigator(sc, "p3dx", NavigatorConfig(map="true"))


def pallet_scene() -> Scene:
    """A corridor with a 0.14 m pallet in the way: lower than a 0.2 m planar scan, the P3-DX's body hits it."""
    sc = Scene(bounds=(-1.0, -2.0, 9.0, 2.0))
    sc.add(Solid.rect(-1.0, -2.0, 9.0, -1.8))
    sc.add(Solid.rect(-1.0, 1.8, 9.0, 2.0))
    sc.add(Solid.rect(3.5, -0.6, 4.3, 0.4, z_max=0.14, name="pallet"))
    for x in (1.0, 2.7, 5.2, 6.9, 8.3):  # wall pillars: features for the scan matcher along the corridor
        sc.add(Solid.rect(x, 1.5, x + 0.3, 1.8))
        sc.add(Solid.rect(x + 0.4, -1.8, x + 0.7, -1.5))
    return sc


def test_voxel_layer_keeps_a_pallet_the_planar_scan_flies_over():
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = pallet_scene()
    m = SensedMap(bounds=(-1, -2, 9, 2))
    planar = scan_at(sc, 0.0, 0.0, 0.0)
    pose = RobotState(1.0, 0.0, 0.0)
    sweep = Lidar3D(Lidar3DConfig(mount=Mount(0, 0, 0.6, 0), seed=0)).read(packed_for(sc), 0, pose)
    m.update_cloud((1.0, 0.0, 0.0), 0.6, sweep.range_image, sweep.elevations, sweep.azimuths, (0.05, 0.5))
    cm = m.costmap()
    i0, j0 = cm.world_to_cell(3.5, -0.6)
    i1, j1 = cm.world_to_cell(4.3, 0.4)
    assert m.obstacles[j0 : j1 + 1, i0 : i0 + 2].sum() >= 10  # the near face of the pallet, seen from 2.5 m
    # the planar scan at 0.2 m passes over the pallet many times: the voxels at pallet height stay occupied
    for _ in range(10):
        m.update((0.0, 0.0, 0.0), planar.ranges, planar.angles, planar.range_min, planar.range_max)
    assert m.obstacles[j0 : j1 + 1, i0 : i0 + 2].sum() >= 10
    # and the floor in front of it, seen by the downward rays, is known free
    ix, iy = cm.world_to_cell(2.5, 0.0)
    assert not m.obstacles[iy, ix] and not m.unknown[iy, ix]


@pytest.mark.parametrize("lidar3d", [False, True])
def test_navigator_with_the_vlp16_avoids_a_low_pallet(lidar3d):
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    nav = Navigator(pallet_scene(), "p3dx", NavigatorConfig(realism=True, time_limit=40.0, lidar3d=lidar3d), 3)
    res = nav.run((0.0, 0.0, 0.0), Goal(7.5, 0.0))
    if lidar3d:
        assert res.success and not res.collided, res.reason
    else:
        assert res.collided  # the planar scan alone never saw it


def test_a_given_map_is_the_static_layer_and_the_first_plan_uses_it():
    """With the map a task provides (map="given") the first route already goes around a wall the robot cannot see
    yet; with its own scans only, the first route runs through the unseen wall (unknown space is plannable)."""
    from lidarnav.navigation.costmap_layers import given_map
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = Scene(bounds=(0.0, 0.0, 10.0, 6.0))
    sc.add(Solid.rect(2.0, 2.6, 2.2, 3.4))  # a screen in front of the robot hides ...
    sc.add(Solid.rect(6.0, 0.0, 6.2, 4.5))  # ... a wall across most of the room
    start, goal = (1.0, 3.0, 0.0), Goal(9.0, 3.0)

    def first_route(cfg, **kw):
        nav = Navigator(sc, "p3dx", cfg, 0, **kw)
        nav.sim.reset(start, (goal.x, goal.y))
        nav._new_map(start[:2], goal)
        nav.sense(nav.sim.observe()["scan"], reset=True)
        res = nav.plan(start[:2], goal)
        assert res.success
        return res.path

    sensed = first_route(NavigatorConfig(realism=False))
    static, unknown = given_map(sc, 0.05, (0.02, 0.5))
    given = first_route(NavigatorConfig(map="given", realism=False), static_map=static, static_unknown=unknown)
    assert sensed[:, 1].max() < 4.3  # straight through where the wall is
    assert given[:, 1].max() > 4.7  # around its end (4.5 m + the inscribed radius)
    with pytest.raises(Exception, match="static_map"):
        Navigator(sc, "p3dx", NavigatorConfig(map="given"))
