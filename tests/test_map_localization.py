"""Navigation on a given map (issue 22): scan-to-map localisation (map_localization.py), lost localisation stops
the robot, 3D obstacles with line-fit ground removal (obstacles3d.py) into the voxel layer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, SensorError
from lidarnav.navigation.map_localization import LikelihoodField, MapLocalizer, MapMatchConfig, match_to_map
from lidarnav.robot import RobotState
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D
from lidarnav.sensors.raycast import packed_for
from lidarnav.world.grid import rasterize
from lidarnav.world.scene import Scene, Solid


def room() -> Scene:
    sc = Scene(bounds=(0.0, 0.0, 8.0, 6.0))
    for r in ((0, 0, 8, 0.1), (0, 5.9, 8, 6), (0, 0, 0.1, 6), (7.9, 0, 8, 6)):
        sc.add(Solid.rect(*r))
    sc.add(Solid.rect(2.0, 2.0, 2.6, 3.5, name="shelf"))
    sc.add(Solid.circle(5.5, 4.0, 0.3, name="post"))
    sc.add(Solid.rect(5.0, 1.0, 6.5, 1.4, name="block"))
    return sc


def base_points(sc, pose, n=360):
    lidar = Lidar2D(n_beams=n, max_range=10.0, noise_std=0.01, mount=Mount(0, 0, 0.3, 0), seed=1)
    return lidar.read(packed_for(sc), 0, RobotState(*pose)).points()


def test_scan_to_map_match_recovers_an_offset_guess():
    sc = room()
    grid = rasterize(sc, 0.05, (0.0, 1.0), mode="touch")
    field = LikelihoodField(grid, 0.5)
    true = (4.0, 2.5, 0.3)
    pts = base_points(sc, true)
    pose, score = match_to_map(field, pts, (4.15, 2.4, 0.35), MapMatchConfig())
    assert math.hypot(pose[0] - true[0], pose[1] - true[1]) < 0.03
    assert abs(pose[2] - true[2]) < 0.01
    assert score > 0.9
    # the same points against a map of another room score low
    other = Scene(bounds=(0.0, 0.0, 8.0, 6.0))
    other.add(Solid.rect(0, 0, 8, 0.1))
    _, bad = match_to_map(
        LikelihoodField(rasterize(other, 0.05, (0, 1), mode="touch"), 0.5), pts, true, MapMatchConfig()
    )
    assert bad < 0.3


def test_map_localizer_corrects_odometry_and_declares_lost():
    sc = room()
    grid = rasterize(sc, 0.05, (0.0, 1.0), mode="touch")
    loc = MapLocalizer(grid, {"lost_scans": 3, "gain": 1.0})
    true = (4.0, 2.5, 0.3)
    pts = base_points(sc, true)
    # the odometry believes it is 0.12 m / 0.04 rad off; matches pull the estimate onto the truth
    loc.reset(0.0, (4.12, 2.4, 0.34), None, pts)
    for k in range(1, 4):
        loc.update(0.1 * k, (4.12, 2.4, 0.34), pts)
    x, y, th = loc.pose
    assert math.hypot(x - true[0], y - true[1]) < 0.03 and abs(th - true[2]) < 0.01
    assert not loc.lost and loc.score > 0.9
    rng = np.random.default_rng(0)
    junk = rng.uniform(-0.3, 0.3, (100, 2)) + np.array([1.2, 0.0])  # a scan that fits nothing on the map
    for k in range(3):
        loc.update(0.5 + 0.1 * k, (4.12, 2.4, 0.34), junk)
    assert loc.lost and loc.stats["lost_events"] == 1
    with pytest.raises(ConfigError):
        loc.update(1.0, (0, 0, 0), oracle_pose=(0, 0, 0))
    with pytest.raises(ConfigError):
        MapMatchConfig(lost_score=0.9, accept_score=0.5)


def test_map_matching_needs_a_given_map():
    from lidarnav.navigation.navigator import NavigatorConfig

    with pytest.raises(ConfigError, match="given"):
        NavigatorConfig(localization="map_matching")


def test_navigator_on_the_wrong_map_stops_and_says_localisation_lost():
    from lidarnav.navigation.costmap_layers import given_map
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = room()
    wrong = Scene(bounds=(0.0, 0.0, 8.0, 6.0))  # a map of another place: walls only on two sides, shifted
    wrong.add(Solid.rect(0, 3.0, 8, 3.1))
    wrong.add(Solid.rect(3.0, 0, 3.1, 1.0))
    grid, unk = given_map(wrong, 0.05, (0.0, 2.0))
    cfg = NavigatorConfig(map="given", localization="map_matching", time_limit=20.0, map_match={"lost_scans": 5})
    nav = Navigator(sc, "p3dx", cfg, seed=0, static_map=grid, static_unknown=unk)
    res = nav.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    assert res.reason.startswith("localisation lost") and "stopped" in res.reason
    assert not res.success and res.time_s < 5.0
    assert abs(nav.sim.state.v) < 1e-2 and abs(nav.sim.state.omega) < 1e-2
    # the right map: no loss, the goal is reached
    grid, unk = given_map(sc, 0.05, (0.0, 2.0))
    nav = Navigator(sc, "p3dx", cfg, seed=0, static_map=grid, static_unknown=unk)
    res = nav.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
    assert res.success, res.reason
    assert res.estimate_error_m < 0.05


def low_box_scene() -> Scene:
    sc = Scene(bounds=(-2.0, -3.0, 8.0, 3.0))
    sc.add(Solid.rect(-2.0, -3.0, 8.0, -2.8))
    sc.add(Solid.rect(-2.0, 2.8, 8.0, 3.0))
    sc.add(Solid.rect(1.6, -0.2, 1.9, 0.2, z_max=0.08, name="box"))  # under the VLP-16's lowest ring at 0.6 m
    return sc


def test_obstacles3d_removes_ground_and_keeps_a_low_box():
    from lidarnav.navigation.obstacles3d import Obstacles3D
    from lidarnav.sensors.depth import DepthCamera, DepthCameraConfig
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = low_box_scene()
    st = RobotState(0.0, 0.0, 0.0)
    lidar = Lidar3D(Lidar3DConfig(n_azimuth=360, noise_std=0.01, mount=Mount(0, 0, 0.6, 0), seed=0))
    cam = DepthCamera(DepthCameraConfig.d435i(width=106, height=60, mount=Mount(0.3, 0, 0.35, 0), seed=1))
    sweep = lidar.read(packed_for(sc), 0, st)
    depth = cam.read(packed_for(sc), 0, st)
    ob = Obstacles3D(lidar.config.mount, (0.05, 0.5), camera=cam)
    no_mark, pts = ob.process(sweep, depth)
    # the floor returns are ground (no_mark) and none of the obstacle points lies on the floor
    assert no_mark.shape == sweep.range_image.shape
    assert (no_mark & sweep.ground).sum() >= 0.9 * sweep.ground.sum()
    r, a = np.nonzero(no_mark)
    z = 0.6 + sweep.range_image[r, a] * np.sin(sweep.elevations[r])
    assert z.max() < 0.08  # only returns within the tolerance of the floor (a wall's foot at most)
    assert len(pts) and pts[:, 2].min() >= 0.05
    on_box = (np.abs(pts[:, 0] - 1.75) < 0.2) & (np.abs(pts[:, 1]) < 0.25)
    assert on_box.sum() >= 10 and on_box.sum() == len(
        ob.camera_points[(np.abs(ob.camera_points[:, 0] - 1.75) < 0.2) & (np.abs(ob.camera_points[:, 1]) < 0.25)]
    )
    with pytest.raises(SensorError, match="shape"):
        ob.process(sweep, np.zeros((10, 10), np.float32))


def test_voxel_layer_no_mark_and_camera_points():
    from lidarnav.navigation.costmap_layers import SensedMap
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

    sc = low_box_scene()
    sc.add(Solid.rect(4.0, -0.5, 4.4, 0.5, z_max=0.3, name="crate"))
    sweep = Lidar3D(Lidar3DConfig(n_azimuth=720, mount=Mount(0, 0, 0.6, 0), seed=0)).read(
        packed_for(sc), 0, RobotState()
    )
    m = SensedMap(bounds=(-1, -2, 6, 2))
    everything = np.isfinite(sweep.range_image)
    m.update_cloud(
        (0.0, 0.0, 0.0), 0.6, sweep.range_image, sweep.elevations, sweep.azimuths, (0.05, 0.5), no_mark=everything
    )
    assert not m.obstacles.any()  # nothing may be marked, only cleared
    m.update_cloud((0.0, 0.0, 0.0), 0.6, sweep.range_image, sweep.elevations, sweep.azimuths, (0.05, 0.5))
    cm = m.costmap()
    ix, iy = cm.world_to_cell(np.array([4.05]), np.array([0.0]))
    assert m.obstacles[iy[0] - 2 : iy[0] + 3, ix[0] - 1 : ix[0] + 2].any()  # the crate's near face
    bx, by = cm.world_to_cell(np.array([1.75]), np.array([0.0]))
    assert not m.obstacles[by[0], bx[0]]  # the 0.08 m box: no VLP-16 ring reaches it from here
    # camera points mark (one increment per voxel per call, however many points share it); the sweep's rays had
    # cleared that voxel on their way over the box, so it takes a few frames
    assert m.mark_points(np.array([[1.75, 0.0, 0.07], [1.76, 0.0, 0.07], [1.75, 0.0, 0.9]]), (0.05, 0.5)) == 1
    for _ in range(3):
        m.mark_points(np.array([[1.75, 0.0, 0.07]]), (0.05, 0.5))
    assert m.obstacles[by[0], bx[0]]
    with pytest.raises(ConfigError, match="no_mark"):
        m.update_cloud(
            (0.0, 0.0, 0.0),
            0.6,
            sweep.range_image,
            sweep.elevations,
            sweep.azimuths,
            (0.05, 0.5),
            no_mark=np.zeros((2, 2), bool),
        )


def test_camera_rays_clear_a_voxel_trail_and_the_local_memory_lists_voxel_obstacles():
    from lidarnav.navigation.costmap_layers import SensedMap

    m = SensedMap(bounds=(-1, -2, 6, 2))
    band = (0.05, 0.5)
    for _ in range(3):
        m.mark_points(np.array([[2.0, 0.0, 0.1], [3.0, 1.0, 0.2]]), band)  # a person's legs, then they walk on
    near = m.voxel_obstacles_near(0.0, 0.0, 2.5)
    assert len(near) == 1 and abs(near[0, 0] - 2.0) < 0.05  # (3, 1) is 3.2 m away
    # a camera ray from 0.35 m high to the floor at x = 2.9 passes (2.0, 0.0) at 0.12 m: the trail is cleared
    ends = np.array([[2.9, 0.0, 0.0]])
    for _ in range(30):
        m.clear_rays((0.3, 0.0, 0.35), ends, band)
    m2 = SensedMap(bounds=(-1, -2, 6, 2))
    m2.mark_points(np.array([[2.0, 0.0, 0.1]]), band)
    for _ in range(30):  # a ray to x = 3.5 passes 0.16 m high there: above the mark, which stays
        m2.clear_rays((0.3, 0.0, 0.35), np.array([[3.5, 0.0, 0.0]]), band)
    assert len(m2.voxel_obstacles_near(0.0, 0.0, 2.5)) == 1
    assert len(m.voxel_obstacles_near(0.0, 0.0, 2.5)) == 0
    assert len(m.voxel_obstacles_near(3.0, 1.0, 0.5)) == 1  # a voxel no ray crossed stays


def test_recovery_clearing_can_keep_the_voxel_layer():
    from lidarnav.navigation.costmap_layers import SensedMap

    m = SensedMap(bounds=(-2, -2, 2, 2))
    for _ in range(2):
        m.mark_points(np.array([[0.6, 0.0, 0.1]]), (0.05, 0.5))
    m.update((0.0, 0.0, 0.0), np.array([1.0]), np.array([math.pi / 2]))  # a planar return at (0, 1)
    assert m.obstacles.sum() == 2
    m.clear_around(0.0, 0.0, 1.5, keep_voxels=True)
    assert len(m.voxel_obstacles_near(0.0, 0.0, 1.0)) == 1 and m.obstacles.sum() == 1
    m.clear_around(0.0, 0.0, 1.5)
    assert not m.obstacles.any()
