"""Paper 004's mapping run (issue 22): crawler + VLP-16 + depth camera through a warehouse, LiDAR odometry,
loop closures in GTSAM, 3D voxel map and a ROS 2D map that keeps the depth camera's low obstacles."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.cli import app
from lidarnav.errors import ConfigError, WorldFileError
from lidarnav.eval.mapbuild import (
    SCENES,
    MapBuildConfig,
    Recording,
    _grid,
    _preprocess,
    _preprocess_stages,
    _sensors,
    build_map,
    make_scene,
    map_quality,
    mapping_route,
    record,
)
from lidarnav.io.pointcloud_io import read_cloud
from lidarnav.robot import RobotState, preset
from lidarnav.sensors.raycast import packed_for
from lidarnav.slam.posegraph3d import se2_to_T
from lidarnav.world.importers import load_ros_map
from lidarnav.world.scene import Scene, Solid


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    res = CliRunner().invoke(app, ["map", "build", "--world", "warehouse", "--seed", "0", "--scene", "small",
                                   "--fast", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.output.strip().splitlines()[-1])


def test_cli_writes_the_maps_and_a_json_last_line(cli_run):
    out, s = cli_run
    assert {"seconds", "map_iou", "ate_m"} <= set(s)
    assert s["seconds"] > 0 and s["downsample"] is True and s["scene"] == "small"
    for name in ("map.ply", "map.yaml", "map.pgm", "map.png", "trajectory.csv", "summary.json"):
        assert (out / name).is_file(), name
    cloud = read_cloud(out / "map.ply")
    assert len(cloud) == s["map_voxels"] > 1000
    # the ROS map loads back (map_server semantics) and covers the warehouse
    ros = load_ros_map(out / "map.yaml")
    assert len(ros.solids) > 10
    assert json.loads((out / "summary.json").read_text())["map_iou"] == s["map_iou"]


def test_map_quality_and_trajectory_of_the_fast_run(cli_run):
    _, s = cli_run
    assert s["loops"] >= 3  # the route returns to its start and re-enters the west lane
    assert s["ate_m"] < 0.25 and s["ate_m"] < 0.2 * s["ate_odometry_m"]  # far better than the slipping tracks
    assert s["map_iou"] > 0.35 and s["precision_1cell"] > 0.85 and s["recall_1cell"] > 0.75


def test_no_downsample_keeps_more_points_and_maps_as_well():
    cfg = MapBuildConfig.fast()
    rec = record(cfg)
    on = build_map(rec, cfg).summary()
    off = build_map(rec, replace(cfg, downsample=False)).summary()
    assert off["points_per_keyframe"] > 2 * on["points_per_keyframe"]
    assert off["map_iou"] > 0.3 and off["ate_m"] < 0.3


@pytest.mark.parametrize("scene, seed", [("small", 0), ("medium", 1), ("large", 2)])
def test_route_drives_every_aisle_end_to_end_and_closes_the_loop(scene, seed):
    robot = preset("crawler")
    sc = make_scene(MapBuildConfig(scene=scene, seed=seed), robot)
    route = mapping_route(sc, robot)
    assert np.hypot(*(route[0] - route[-1])) < 1.6  # back at the start
    shelves = [s.aabb() for s in sc.solids if s.material == "shelf"]
    rows = sorted({(round(b[1], 3), round(b[3], 3)) for b in shelves})
    x0, x1 = min(b[0] for b in shelves), max(b[2] for b in shelves)
    for (_, a), (b, _) in zip(rows[:-1], rows[1:], strict=True):  # every aisle between shelf rows, all along
        inside = (route[:, 1] > a) & (route[:, 1] < b) & (route[:, 0] > x0) & (route[:, 0] < x1)
        assert inside.any() and np.ptp(route[inside, 0]) > 0.95 * (x1 - x0)


def test_scenes_differ_greatly():
    sizes = [SCENES[k]["size"][0] * SCENES[k]["size"][1] for k in ("small", "medium", "large")]
    assert sizes[0] < 0.5 * sizes[1] and sizes[1] < 0.6 * sizes[2]
    assert SCENES["large"]["n_pallets"] > 4 * SCENES["small"]["n_pallets"]


def test_a_low_box_near_the_robot_enters_the_2d_map_through_the_depth_camera():
    """A 0.1 m box 1 m ahead is under the VLP-16's lowest ring: only the depth camera's points mark it."""
    cfg = MapBuildConfig()
    robot = preset("crawler")
    scene = Scene(bounds=(-6.0, -6.0, 6.0, 6.0))
    scene.add(Solid.rect(0.9, -0.3, 1.3, 0.3, 0.0, 0.10, "pallet"))
    scene.add(Solid.rect(4.0, -5.0, 4.3, 5.0, 0.0, 2.0, "wall"))
    lidar, cam = _sensors(cfg, robot)
    st = RobotState(0.0, 0.0, 0.0)
    packed = packed_for(scene)
    rec = Recording(scene, robot, lidar, cam, np.zeros((1, 3)), np.zeros((1, 3)),
                    [lidar.read(packed, 0, st).cloud.xyz], [cam.read(packed, 0, st).depth], np.zeros((2, 2)), 0.0)
    m = lidar.mount
    _, _, obst, obst_lidar = _preprocess(rec, cfg, 0, _preprocess_stages(cfg, m.z),
                                         se2_to_T(m.x, m.y, m.yaw, m.z))
    on_box = (np.abs(obst[:, 0] - 1.1) < 0.3) & (np.abs(obst[:, 1]) < 0.4)
    assert on_box.sum() > 20
    assert not ((np.abs(obst_lidar[:, 0] - 1.1) < 0.3) & (np.abs(obst_lidar[:, 1]) < 0.4)).any()
    T = [np.eye(4)]
    g, gl = _grid([obst], T, scene.bounds, cfg), _grid([obst_lidar], T, scene.bounds, cfg)
    lo = g.world_to_cell(np.array([[0.85, -0.35]]))[0]
    hi = g.world_to_cell(np.array([[1.35, 0.35]]))[0]

    def occupied(grid):
        return int((grid.trinary()[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] == 1).sum())

    assert occupied(g) >= 4 and occupied(gl) == 0  # cells along the box's front edge
    assert map_quality(scene, g, cfg)["recall_1cell"] > map_quality(scene, gl, cfg)["recall_1cell"]


def test_bad_inputs_name_the_field(tmp_path, cli_run):
    out, _ = cli_run
    with pytest.raises(ConfigError, match="world must be 'warehouse'"):
        MapBuildConfig(world="office")
    with pytest.raises(ConfigError, match="scene"):
        MapBuildConfig(scene="huge")
    with pytest.raises(ConfigError, match="obstacle_band"):
        MapBuildConfig(obstacle_band=(0.5, 0.1))
    # a map file that does not parse: the error names the file and the field
    bad = tmp_path / "map.yaml"
    bad.write_text((out / "map.yaml").read_text().replace("resolution: 0.1", "resolution: fine"))
    (tmp_path / "map.pgm").write_bytes((out / "map.pgm").read_bytes())
    with pytest.raises(WorldFileError, match="resolution"):
        load_ros_map(bad)
    res = CliRunner().invoke(app, ["map", "build", "--world", "office", "--out", str(tmp_path / "x"), "--json"])
    assert res.exit_code == 2 and "warehouse" in res.output
