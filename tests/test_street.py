"""The ``street`` world kind (paper 001; stands in for Toronto-3D) and the PLY path a Toronto-3D tile takes."""

from __future__ import annotations

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.io.pointcloud_io import read_cloud, write_cloud
from lidarnav.perception.base import build_stage
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar3D, Mount, packed_for
from lidarnav.sim.simulator import Simulator
from lidarnav.world.generators import GENERATORS, generate, is_connected
from lidarnav.world.io import scene_to_text


@pytest.fixture(scope="module")
def scene():
    return generate("street", 0)


def _names(scene):
    return {s.name.rsplit("_", 1)[0] for s in scene.solids}


def test_registered_seeded_and_byte_identical():
    assert GENERATORS["street"].__name__ == "street"
    a, b, c = (scene_to_text(generate("street", s), "yaml") for s in (3, 3, 4))
    assert a == b and a != c


@pytest.mark.parametrize("seed", [0, 1])
def test_has_every_street_element_and_start_goal_are_connected(seed):
    s = generate("street", seed)
    need = {"building", "sidewalk", "kerb", "car", "car_cabin", "tree_trunk", "tree_canopy", "pole", "bin"}
    assert need <= _names(s), need - _names(s)
    assert is_connected(s) and is_connected(s, mode="touch")
    assert s.meta["params"]["stands_in_for"].startswith("Toronto-3D")
    kerbs = [x for x in s.solids if x.name.startswith("kerb")]
    assert len(kerbs) == 2 and all(abs(k.z_max - 0.15) < 1e-9 for k in kerbs)
    # furniture stands on the sidewalk slab, cars on the road
    assert all(x.z_min == pytest.approx(0.15) for x in s.solids if x.name.startswith(("pole", "tree_trunk", "bin")))
    assert all(x.z_min == 0.0 for x in s.solids if x.name.rsplit("_", 1)[0] == "car")


def test_robot_drives_on_the_road_not_on_the_sidewalk(scene):
    sim = Simulator(scene, "p3dx")
    x, y = scene.start.center
    assert sim.collides(x, y, 0.0) == -1
    side = next(s for s in scene.solids if s.name.startswith("sidewalk"))
    ax0, ay0, ax1, ay1 = side.aabb()
    hit = sim.collides(0.5 * (ax0 + ax1), 0.5 * (ay0 + ay1), 0.0)
    assert hit >= 0 and scene.solids[hit].name.startswith(("sidewalk", "tree", "pole", "bin", "sign"))


def test_vlp16_sees_building_fronts_across_the_street(scene):
    x, y = scene.start.center
    lid = Lidar3D(mount=Mount(0.0, 0.0, 0.6, 0.0))
    cloud = lid.read(packed_for(scene), 0, RobotState(x, y, 0.0)).cloud
    wy = cloud.xyz[:, 1] + y
    high = cloud.xyz[:, 2] + 0.6 > 3.0  # above the cars and trunks: facades, poles, canopies
    bld = [s for s in scene.solids if s.name.startswith("building")]
    south_front = max(s.aabb()[3] for s in bld if s.aabb()[1] == 0.0)
    assert np.sum(high & (wy < south_front + 0.7)) > 50


def test_bad_street_parameters():
    with pytest.raises(ConfigError, match="lane_width 0.5 m leaves no room"):
        generate("street", 0, lane_width=0.5)
    with pytest.raises(ConfigError, match=r"building_height must be \(min, max\)"):
        generate("street", 0, building_height=(9.0, 4.0))
    with pytest.raises(ConfigError, match="parked_fraction must be in"):
        generate("street", 0, parked_fraction=1.5)
    with pytest.raises(ConfigError, match="length >= 20"):
        generate("street", 0, length=10.0)


def test_a_toronto3d_like_ply_tile_runs_through_the_perception_stages(tmp_path):
    """Toronto-3D tiles are binary PLY with x, y, z, colour and scalar fields (intensity, GPS time, label);
    the readers take them and the stages run; a stage that needs a field the tile lacks names it."""
    rng = np.random.default_rng(0)
    n = 3000
    xyz = np.column_stack([rng.uniform(0, 30, n), rng.uniform(0, 20, n), rng.uniform(0, 5, n)]).astype(np.float32)
    xyz[: n // 2, 2] = rng.normal(0.0, 0.02, n // 2)  # road surface
    fields = {
        "scalar_Intensity": rng.uniform(0, 255, n).astype(np.float32),
        "scalar_GPSTime": np.sort(rng.uniform(0, 10, n)).astype(np.float64),
        "scalar_Label": rng.integers(0, 9, n).astype(np.float32),
    }
    path = tmp_path / "L001_tile.ply"
    write_cloud(path, PointCloud(xyz, fields))
    cloud = read_cloud(path)
    assert len(cloud) == n and {"scalar_Intensity", "scalar_GPSTime", "scalar_Label"} <= set(cloud.fields)
    assert np.allclose(cloud.xyz, xyz)
    smooth = build_stage("gaussian_smooth", sigma=0.1)(cloud)
    vox = build_stage("voxel_grid", leaf=0.5)(smooth)
    ground = build_stage("ground_ransac")(vox)
    assert 0 < len(vox) < n and "ground" in ground.fields
    assert ground.fields["ground"][ground.xyz[:, 2] < 0.05].mean() > 0.8
    labels = build_stage("kmeans", k=4)(vox)
    assert len(np.unique(labels.fields["cluster"])) == 4
    with pytest.raises(ConfigError, match="no per-point time field 't'"):
        build_stage("deskew", twist=(1.0, 0.2))(cloud)
